"""Homing: find each tendon's taut point from the camera images, as the learning cube's host does.

At power-on a stepper's position counter reads 0 wherever the shaft stands, and a tendon tied
to its pulley is slack by an unknown amount. The seed system's host finds the taut point of
each motor from the colour images before a sweep: it steps the motor up ``step`` (100) at a
time until the image changes, then bisects the last interval down to ``resolution`` (2) steps.
:func:`home` does the same from camera frames only, never from the simulator:

* a *look* moves the motors, lets them settle, captures one colour frame per camera and
  detects the finger's ArUco markers; the image *changed* when some marker centre seen in
  both looks moved by more than ``threshold_px`` from the reference look (every motor at its
  power-on position) in some camera;
* each motor is homed in turn with the others at their power-on positions (their tendons slack,
  so only the homed tendon can move the finger); the taut point is the lowest position found
  changed, within ``resolution`` steps of the highest found unchanged;
* the motors then stand at their taut points and :meth:`set_zero` makes the board's counters
  read 0 there: from then on every motor position counts steps from home.

Under gravity the hanging finger stretches a little, so a tendon engages a few steps before
its taut point on the stress-free finger; the image threshold adds a step or two the other
way. On the virtual rig both stay within the 5 steps the tests allow.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.errors import RecordingError
from pipeline.record.config import RecordConfig
from pipeline.record.rig import Rig

__all__ = ["Homing", "check_rehomed", "find_taut", "home"]


@dataclass(frozen=True)
class Homing:
    """What homing found.

    Attributes:
        offsets: Each motor's taut point in the board's power-on steps, shape (P,): home.
        looks: Frames per camera it compared.
    """

    offsets: np.ndarray
    looks: int

    def __post_init__(self) -> None:
        a = np.asarray(self.offsets, dtype=np.int64).reshape(-1)
        a.setflags(write=False)
        object.__setattr__(self, "offsets", a)

    def to_json(self) -> dict[str, Any]:
        """JSON-ready: the offsets and how many looks found them."""
        return {"offsets": [int(v) for v in self.offsets], "looks": self.looks}


class _Eyes:
    """Marker centres [px] per camera from one colour frame each, frame numbers counted from ``first``."""

    def __init__(self, rig: Rig, cfg: RecordConfig, ids: list[int], dictionary: str, first: int):
        from pipeline.extract.detect import DetectConfig, MarkerDetector

        self.rig, self.cfg, self.ids = rig, cfg, frozenset(ids)
        self.detect = MarkerDetector(DetectConfig(), dictionary)
        self.frame, self.looks = first, 0

    def __call__(self, alpha: np.ndarray) -> list[dict[int, np.ndarray]]:
        self.rig.board.move_to(alpha)
        self.rig.board.wait_settled()
        if not self.rig.virtual:
            time.sleep(self.cfg.settle_time)
        self.rig.observe(self.frame)
        self.frame += 1
        self.looks += 1
        seen = []
        for cam in self.rig.cameras:
            found = self.detect(cam.capture().color, ids=self.ids)
            seen.append(
                {int(i): q.mean(axis=0) for i, q in zip(found.ids, found.corners, strict=True)}
            )
        return seen


def _moved(ref: list[dict[int, np.ndarray]], now: list[dict[int, np.ndarray]]) -> float:
    """The largest shift of a marker centre seen in both looks [px]; NaN when none is."""
    shifts = [
        float(np.linalg.norm(now_c[i] - ref_c[i]))
        for ref_c, now_c in zip(ref, now, strict=True)
        for i in ref_c
        if i in now_c
    ]
    return max(shifts) if shifts else float("nan")


def find_taut(
    changed: Callable[[int], bool], start: int, top: int, cfg: RecordConfig, motor: int
) -> int:
    """The lowest position where ``changed`` holds, to ``home_resolution`` steps [steps].

    Steps up ``home_step`` at a time from ``start`` (where the image has not changed) until it
    has, then bisects the last interval.

    Args:
        changed: Whether the image at a position [steps] differs from the one at ``start``.
        start: The motor's position before homing [steps].
        top: Its upper limit [steps].
        cfg: ``[record]``: ``home_step`` and ``home_resolution``.
        motor: The motor's index, for the message.

    Raises:
        RecordingError: Nothing changed up to ``top``.
    """
    lo, hi = start, None
    while hi is None:
        probe = min(lo + cfg.home_step, top)
        if probe <= lo:
            raise RecordingError(
                f"homing motor {motor}: the image did not change up to its limit of {top} "
                "steps; check that its tendon is tied to the finger, or raise [rig.motors] max_steps"
            )
        if changed(probe):
            hi = probe
        else:
            lo = probe
    while hi - lo > cfg.home_resolution:
        mid = (lo + hi) // 2
        if changed(mid):
            hi = mid
        else:
            lo = mid
    return hi


def home(
    rig: Rig, cfg: RecordConfig, marker_ids: list[int], dictionary: str, first_frame: int
) -> Homing:
    """Home every motor (see the module docstring); the board's counters then read 0 at home.

    Args:
        rig: The connected rig, motors at their power-on positions (counters 0).
        cfg: ``[record]``: ``home_step``, ``home_resolution``, ``home_threshold_px``.
        marker_ids: The finger's marker ids.
        dictionary: Their ArUco dictionary.
        first_frame: Frame number of the first look (virtual cameras' noise is seeded by it).

    Raises:
        RecordingError: No finger marker in view, or a motor that moves nothing up to its
            upper limit.
        SerialError: The board failed.
    """
    eyes = _Eyes(rig, cfg, marker_ids, dictionary, first_frame)
    rest = np.asarray(rig.board.wait_settled(), dtype=np.int64)  # (P,) power-on positions
    ref = eyes(rest)
    if not any(ref):
        raise RecordingError(
            "homing sees none of the finger's markers "
            f"{sorted(marker_ids)} at power-on; check the cameras and the lighting"
        )
    top = np.asarray(rig.config.max_steps, dtype=np.int64)
    offsets = rest.copy()
    for i in range(rest.size):

        def changed(position: int, i: int = i) -> bool:
            alpha = rest.copy()
            alpha[i] = position
            shift = _moved(ref, eyes(alpha))
            if not np.isfinite(shift):
                raise RecordingError(
                    f"homing motor {i}: the finger's markers left every camera's view at "
                    f"{position} steps; check the cameras"
                )
            return shift > cfg.home_threshold_px

        offsets[i] = find_taut(changed, int(rest[i]), int(top[i]), cfg, i)
    rig.board.move_to(offsets)
    rig.board.wait_settled()
    rig.board.set_zero()
    return Homing(offsets, eyes.looks)


def check_rehomed(before: dict[str, Any] | None, now: Homing, tolerance: int, where: str) -> None:
    """Refuse a resumed recording whose taut points moved by more than ``tolerance`` steps.

    Args:
        before: The homing stored when the recording started (``Homing.to_json``), or None.
        now: This run's homing.
        tolerance: Largest allowed change per motor [steps].
        where: The unfinished recording's folder, for the message.

    Raises:
        RecordingError: A taut point moved further, or the motor count differs.
    """
    if before is None:
        return
    old = np.asarray(before.get("offsets", []), dtype=np.int64)
    if old.shape != now.offsets.shape or np.any(np.abs(now.offsets - old) > tolerance):
        raise RecordingError(
            f"homing found taut points {now.offsets.tolist()} steps, but {where} was recorded "
            f"homed at {old.tolist()} (more than {tolerance} steps apart: a tendon slipped or was "
            "re-tied); fix the rig, or pass --force to record again"
        )
