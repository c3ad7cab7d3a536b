"""Trapezoidal stepper motion: how long a move takes and where a motor is meanwhile.

Each motor accelerates at ``a`` to its cruise speed ``v``, cruises, and decelerates at ``a`` to
stop on the target (a triangle when the move is too short to reach ``v``), as AccelStepper and
most stepper drivers do. Motors move independently; a move ends when the slowest one arrives.
The virtual board uses this to emulate motion, the recorder's simulation clock to know how much
simulated time a move takes.
"""

from __future__ import annotations

import numpy as np

__all__ = ["move_duration", "positions_at"]


def _durations(distance: np.ndarray, speed: np.ndarray, accel: np.ndarray) -> np.ndarray:
    d = np.abs(distance).astype(float)
    full = d >= speed**2 / accel
    return np.where(full, d / speed + speed / accel, 2.0 * np.sqrt(d / accel))


def move_duration(
    start: np.ndarray, target: np.ndarray, speed: np.ndarray, accel: np.ndarray
) -> float:
    """Time until every motor has arrived [s].

    Args:
        start: Positions at the start [steps], shape (P,).
        target: Target positions [steps], shape (P,).
        speed: Cruise speeds [steps/s], shape (P,).
        accel: Accelerations [steps/s²], shape (P,).
    """
    d = np.asarray(target, float) - np.asarray(start, float)
    return float(
        np.max(_durations(d, np.asarray(speed, float), np.asarray(accel, float)), initial=0.0)
    )


def positions_at(
    t: float, start: np.ndarray, target: np.ndarray, speed: np.ndarray, accel: np.ndarray
) -> np.ndarray:
    """Motor positions ``t`` seconds after the move began [steps], rounded to whole steps, shape (P,)."""
    start, target = np.asarray(start, float), np.asarray(target, float)
    v, a = np.asarray(speed, float), np.asarray(accel, float)
    d = np.abs(target - start)
    total = _durations(target - start, v, a)
    v_peak = np.minimum(v, np.sqrt(d * a))  # cruise speed actually reached
    t_acc = v_peak / a
    t = np.clip(t, 0.0, total)
    t_dec = np.maximum(t - (total - t_acc), 0.0)  # time spent decelerating so far
    travelled = (
        0.5 * a * np.minimum(t, t_acc) ** 2
        + v_peak * np.clip(t - t_acc, 0.0, None)
        - 0.5 * a * t_dec**2
    )
    travelled = np.where(t >= total, d, np.minimum(travelled, d))
    return np.rint(start + np.sign(target - start) * travelled).astype(np.int64)
