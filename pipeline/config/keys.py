"""The declaration of every ``params.toml`` key: its type, shape, range or choices, unit and default.

This is the one place a parameter's kind is written. :func:`pipeline.config.check.check_values`
checks a loaded file against it (one line per bad value, naming the table, the key, the value
given and what is allowed), the readers of each table take their key lists from it
(:func:`keys_of`, :func:`tables_of`), the stages' config dataclasses take their defaults from it
(:func:`default`), and a test checks the shipped ``params.toml`` against it. What each key
means is commented in ``params.toml``; docs/params.md says how to add one.

A key is :data:`REQUIRED` when no reader has a default for it. Shapes: ``()`` one value;
``(3,)`` three; ``(None,)`` a list of any length; ``(MOTORS,)`` one per tendon (the length of
``[rig.tendons] offsets``); ``(MOTORS, 2)`` pairs; ``per_motor_or_one`` accepts either one
value or one per tendon. An array of tables (``[[cameras.poses]]``, ``markers = [{...}]``) is
declared under its dotted name; each entry is checked against it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pipeline.cameras.aruco import ARUCO_DICTIONARIES
from pipeline.cameras.camera import DISTORTION_MODELS
from pipeline.recording.layout import COLOR_FORMATS, DEPTH_FORMATS
from pipeline.runtime.bundle import DEFAULT_TOLERANCE_MM
from pipeline.runtime.partition import PARTITIONS

__all__ = [
    "MOTORS",
    "REQUIRED",
    "Key",
    "DECLARATION",
    "ARRAYS",
    "MOVED",
    "choices",
    "default",
    "keys_of",
    "tables_of",
]

MOTORS = "P"
"""Shape symbol: one value per tendon (motor), as many as ``[rig.tendons] offsets`` has."""


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()
"""The default of a key that must be given."""


@dataclass(frozen=True)
class Key:
    """One key of a params table.

    Attributes:
        kind: ``int``, ``float`` (an int is accepted), ``bool`` or ``str``; for lists, the type
            of each element. A bool is never accepted as a number.
        unit: The unit, e.g. ``"m"``, ``"steps/s"``; ``""`` for a pure number or a name.
        default: The value used when the key is absent, or :data:`REQUIRED`.
        shape: ``()`` for one value, else the list's shape (see the module docstring).
        low: Smallest allowed value (of each element), or None.
        high: Largest allowed value, or None.
        open_low: ``low`` itself is not allowed (a value must be above it).
        choices: The allowed values of a name (of each element), or ``()`` for any.
        per_motor_or_one: One value or one per motor.
    """

    kind: type
    unit: str = ""
    default: Any = REQUIRED
    shape: tuple[Any, ...] = ()
    low: float | None = None
    high: float | None = None
    open_low: bool = False
    choices: tuple[Any, ...] = ()
    per_motor_or_one: bool = False

    def allowed(self) -> str:
        """What the key accepts, in words: ``an integer >= 2``, ``one of ['jpeg', 'png']``."""
        noun = {int: "an integer", float: "a number", bool: "true or false", str: "a string"}[
            self.kind
        ]
        if self.choices:
            noun = f"one of {list(self.choices)}"
        bounds = []
        if self.low is not None:
            bounds.append(f"{'>' if self.open_low else '>='} {self.low:g}")
        if self.high is not None:
            bounds.append(f"<= {self.high:g}")
        if bounds:
            noun += " " + " and ".join(bounds)
        if self.unit:
            noun += f" [{self.unit}]"
        if self.per_motor_or_one:
            return f"{noun}, or a list of them (one per motor)"
        if not self.shape:
            return noun
        if len(self.shape) == 2:
            return f"one [{self.shape[1]} numbers] list per motor, each element {noun}"
        n = self.shape[0]
        if n is None:
            return f"a list, each value {noun}"
        if n == MOTORS:
            return f"one value per motor, each {noun}"
        return f"a list of {n} values, each {noun}"


def _k(kind: type, unit: str = "", default: Any = REQUIRED, **kw: Any) -> Key:
    return Key(kind, unit, default, **kw)


_POS = {"low": 0.0, "open_low": True}  # > 0
_NONNEG = {"low": 0.0}  # >= 0
_PROB = {"low": 0.0, "high": 1.0}
_VEC3 = {"shape": (3,)}
_INTRINSICS = {
    "fx": _k(float, "px", 500.0, **_POS),
    "fy": _k(float, "px", 500.0, **_POS),
    "ppx": _k(float, "px", None),  # None: the image centre, (width - 1) / 2
    "ppy": _k(float, "px", None),
    "distortion": _k(str, "", "none", choices=DISTORTION_MODELS),
    "coeffs": _k(float, "", (0.0, 0.0, 0.0, 0.0, 0.0), shape=(5,)),
}

DECLARATION: dict[str, dict[str, Key]] = {
    "rig": {},
    "rig.cube": {"side": _k(float, "m", **_POS)},
    "rig.finger": {
        "length": _k(float, "m", **_POS),
        "diameter": _k(float, "m", **_POS),
        "young": _k(float, "Pa", **_POS),
        "poisson": _k(float, "", low=-1.0, high=0.5),
        "density": _k(float, "kg/m^3", **_POS),
        "gravity": _k(float, "m/s^2", **_NONNEG),
        "mount_position": _k(float, "m", **_VEC3),
        "mount_d3": _k(float, "", **_VEC3),
        "mount_d1": _k(float, "", **_VEC3),
    },
    "rig.tendons": {
        "offsets": _k(float, "m", shape=(MOTORS, 2)),
        "ends": _k(float, "m", shape=(MOTORS,), **_POS),
        "twist": _k(float, "rad/m", shape=(MOTORS,)),
        "stiffness": _k(float, "N/m", shape=(MOTORS,), **_POS),
    },
    "rig.motors": {
        "steps_per_rev": _k(int, "steps/rev", low=1),
        "microsteps": _k(int, "", low=1),
        "pulley_radius": _k(float, "m", **_POS),
        "min_steps": _k(int, "steps", shape=(MOTORS,), high=0),
        "max_steps": _k(int, "steps", shape=(MOTORS,), low=0),
    },
    "rig.markers": {
        "dictionary": _k(str, "", "DICT_4X4_50", choices=ARUCO_DICTIONARIES),
        "ids": _k(int, "", shape=(None,), low=0),
        "size": _k(float, "m", **_POS),
        "standoff": _k(float, "m", **_NONNEG),
        "stations": _k(float, "m", shape=(None,), **_NONNEG),
        "faces": _k(float, "deg", (), shape=(None,)),  # (): every marker on +d2 (90 deg)
    },
    "rig.instance": {
        "seed": _k(int, "", low=0),
        "stiffness_segments": _k(int, "", low=1),
        "stiffness_spread": _k(float, "", **_PROB),
        "offset_spread": _k(float, "m", **_NONNEG),
        "rest_curvature": _k(float, "rad/m", **_NONNEG),
        "mount_tilt_deg": _k(float, "deg", **_NONNEG),
        "mount_shift": _k(float, "m", **_NONNEG),
        "slack": _k(float, "m", 0.003, **_NONNEG),
    },
    "rig.solver": {
        "steps": _k(int, "", 24, low=1),
        "tol": _k(float, "", 1e-9, **_POS),
        "max_iter": _k(int, "", 40, low=1),
        "anchor_spacing": _k(int, "steps", 100, low=1),
    },
    "cameras": {
        "backend": _k(str, "", "virtual", choices=("virtual", "realsense")),
        "count": _k(int, "", 2, low=1, high=4),
        "width": _k(int, "px", 640, low=1),
        "height": _k(int, "px", 480, low=1),
        "fps": _k(int, "Hz", 30, low=1),
        "depth_scale": _k(float, "m", 1e-4, **_POS),
        "min_reference_markers": _k(int, "", 3, low=0),
        "seed": _k(int, "", 0, low=0),
        **_INTRINSICS,
    },
    "cameras.scene": {
        "finger_color": _k(float, "", (235.0, 140.0, 80.0), **_VEC3, low=0.0, high=255.0),
        "light": _k(float, "", (0.3, -1.0, 1.2), **_VEC3),
        "ambient": _k(float, "", 0.45, **_PROB),
    },
    "cameras.noise": {
        "enabled": _k(bool, "", True),
        "depth_k": _k(float, "1/m", 0.0024, **_NONNEG),
        "invalid_random": _k(float, "", 0.002, **_PROB),
        "invalid_edge": _k(float, "", 0.5, **_PROB),
        "flying": _k(float, "", 0.3, **_PROB),
        "edge_threshold": _k(float, "m", 0.01, **_NONNEG),
        "grazing_deg": _k(float, "deg", 80.0, low=0.0, high=90.0),
        "blur_sigma": _k(float, "px", 0.5, **_NONNEG),
        "exposure_sigma": _k(float, "", 0.02, **_NONNEG),
        "shot_gain": _k(float, "", 0.3, **_NONNEG),
        "read_noise": _k(float, "DN", 1.0, **_NONNEG),
        "jitter_px": _k(float, "px", 0.0, **_NONNEG),
    },
    "cameras.poses": {
        "serial": _k(str, "", None),  # None: virtual-I
        "position": _k(float, "m", **_VEC3),
        "look_at": _k(float, "m", **_VEC3),
        "up": _k(float, "", (0.0, 0.0, 1.0), **_VEC3),
        **_INTRINSICS,
    },
    "cameras.reference_markers": {"size": _k(float, "m", **_POS)},
    "cameras.reference_markers.markers": {
        "id": _k(int, "", low=0),
        "center": _k(float, "m", **_VEC3),
        "normal": _k(float, "", **_VEC3),
        "x_axis": _k(float, "", **_VEC3),
    },
    "cameras.realsense": {
        "serials": _k(str, "", (), shape=(None,)),
        "sync": _k(bool, "", True),
        "timeout": _k(float, "s", 5.0, **_POS),
        "playback": _k(str, "", (), shape=(None,)),
    },
    "serial": {
        "backend": _k(str, "", "virtual", choices=("virtual", "port")),
        "port": _k(str, "", "/dev/ttyACM0"),
        "protocol": _k(str, "", "softik", choices=("softik", "learning-cube")),
        "baud": _k(int, "bit/s", None, **_POS),
        "timeout": _k(float, "s", 0.2, **_POS),
        "retries": _k(int, "", 5, low=0),
        "ready_timeout": _k(float, "s", 3.0, **_POS),
        "move_timeout": _k(float, "s", 60.0, **_POS),
        "poll_interval": _k(float, "s", 0.002, **_POS),
        # None: the learning-cube firmware's fixed 300 and 150; softik needs both given
        "max_speed": _k(float, "steps/s", None, per_motor_or_one=True, **_POS),
        "acceleration": _k(float, "steps/s^2", None, per_motor_or_one=True, **_POS),
        "cube_firmware": _k(str, "", "2M", choices=("2M", "3M", "3M_path")),
        "boot_wait": _k(float, "s", 2.0, **_POS),
    },
    "serial.virtual": {
        "time_scale": _k(float, "", 200.0, **_POS),
        "boot_delay": _k(float, "s", 0.5, **_NONNEG),
    },
    "record": {
        "grid": _k(int, "levels per motor", 19, low=0),
        "random": _k(int, "samples", 40, low=0),
        "plan_seed": _k(int, "", 0, low=0),
        "plan": _k(str, "", "grid", choices=("grid", "sobol", "adaptive")),
        "budget": _k(int, "samples", None, low=1),  # None: absent (sobol and adaptive need it)
        # adaptive only; None: half the budget (rounded up)
        "first_batch": _k(int, "samples", None, low=1),
        "rounds": _k(int, "", 2, low=1),  # adaptive only: placements after the first batch
        "frames": _k(int, "per camera", 1, low=1),
        "settle_time": _k(float, "s", 0.2, **_NONNEG),
        "color_format": _k(str, "", "jpeg", choices=COLOR_FORMATS),
        "jpeg_quality": _k(int, "", 95, low=1, high=100),
        "depth_format": _k(str, "", "png", choices=DEPTH_FORMATS),
        "chunk_size": _k(int, "bytes", 4 << 20, low=1024),
        "sweep_min": _k(int, "steps", (), shape=(None,)),
        "sweep_max": _k(int, "steps", (), shape=(None,)),
        "home": _k(bool, "", True),
        "home_step": _k(int, "steps", 100, low=1),
        "home_resolution": _k(int, "steps", 2, low=1),
        "home_threshold_px": _k(float, "px", 0.5, **_POS),
        "home_tolerance": _k(int, "steps", 5, low=0),
    },
    "extract": {
        "mode": _k(str, "", "markers", choices=("markers", "centerline")),
        "batch": _k(int, "samples", 8, low=1),
        "registration_samples": _k(int, "samples", 3, low=1),
    },
    "extract.detect": {
        "refine_window": _k(int, "px", 3, low=1),
        "refine_iterations": _k(int, "", 50, low=1),
        "refine_accuracy": _k(float, "px", 0.01, **_POS),
        "min_perimeter_rate": _k(float, "", 0.03, **_POS),
        "edge_refine": _k(bool, "", True),
        "threshold_window_min": _k(int, "px", 7, low=3),
        "threshold_window_max": _k(int, "px", 7, low=3),
        "threshold_window_step": _k(int, "px", 10, low=1),
    },
    "extract.markers": {
        "shrink": _k(float, "", 0.8, low=0.0, high=1.0, open_low=True),
        "min_depth_pixels": _k(int, "", 12, low=1),
        "mad_k": _k(float, "", 3.0, **_POS),
        "corner_sigma_px": _k(float, "px", 0.15, **_POS),
        "depth_floor_m": _k(float, "m", 1e-4, **_NONNEG),
        "min_depth_m": _k(float, "m", 0.05, **_NONNEG),
        "max_depth_m": _k(float, "m", 3.0, **_POS),
    },
    "extract.fusion": {
        "mad_k": _k(float, "", 3.0, **_POS),
        "floor_m": _k(float, "m", 0.002, **_NONNEG),
    },
    "extract.registration": {
        "min_markers": _k(int, "", 1, low=1),
        "warn_markers": _k(int, "", 3, low=1),
        "max_reprojection_px": _k(float, "px", 0.5, **_POS),
        "max_depth_residual_m": _k(float, "m", 0.002, **_POS),
        "corner_sigma_px": _k(float, "px", 0.15, **_POS),
        "depth_sigma_m": _k(float, "m", 0.0005, **_POS),
    },
    "extract.centerline": {
        "stations": _k(int, "", 12, low=2),
        "wall_margin_m": _k(float, "m", 0.01, **_NONNEG),
        "chroma_tolerance": _k(float, "", 0.06, **_POS),
        "min_brightness": _k(float, "", 120.0, **_NONNEG),
        "degree": _k(int, "", 4, low=1),
        "stride": _k(int, "px", 2, low=1),
        "iterations": _k(int, "", 5, low=1),
    },
    "fit": {
        "ridge": _k(float, "", 0.0, **_NONNEG),
        "borrow": _k(str, "", "none", choices=("none", "nearest", "margin")),
        "margin": _k(float, "normalised alpha", 0.05, **_NONNEG),
        "seed": _k(int, "", 0, low=0),
        "selector": _k(bool, "", True),
        "min_leaf": _k(int, "samples", 0, low=0),
    },
    "validate": {
        "folds": _k(int, "", 5, low=2),
        "seed": _k(int, "", 0, low=0),
        "orders": _k(int, "", (1, 2, 3, 4, 5), shape=(None,), low=1),
        "partitions": _k(str, "", PARTITIONS, shape=(None,), choices=PARTITIONS),
        "regions": _k(
            int,
            "",
            (1, 3, 5, 7, 9, 13, 17, 23, 33, 46, 64, 84, 109, 138, 170, 207),
            shape=(None,),
            low=1,
        ),
        "ik_samples": _k(int, "", 0, low=0),
        "ik_samples_iterative": _k(int, "", 10, low=0),
        "select_by": _k(str, "", "forward_mean_mm", choices=("forward_mean_mm", "ik_alpha_error")),
        "select_orders": _k(int, "", (1,), shape=(None,), low=1),
        "targets": _k(str, "", ("samples", "spline"), shape=(None,), choices=("samples", "spline")),
        "peers": _k(str, "", ("rbf", "gp"), shape=(None,), choices=("rbf", "gp")),
    },
    "export": {"reach_tolerance_mm": _k(float, "mm", DEFAULT_TOLERANCE_MM, **_POS)},
    "evaluate": {
        "targets": _k(int, "", 200, low=1),
        "seed": _k(int, "", 0, low=0),
        "global_order": _k(int, "", 5, low=1),
        "oracle_step": _k(int, "steps", 8, low=1),
        "oracle_iterations": _k(int, "", 6, low=0),
        "oracle_polish": _k(int, "", 20, low=0),
        "model_grid": _k(int, "", 9, low=2),
        "model_starts": _k(int, "", 2, low=1),
    },
    "evaluate.gap": {
        "scales": _k(float, "", (0.0, 0.5, 1.0, 2.0), shape=(None,), low=0.0),
        "grid": _k(int, "levels per motor", 7, low=2),
        "random": _k(int, "samples", 0, low=0),
        "order": _k(int, "", 1, low=1),
        "partition": _k(str, "", "tree", choices=("grid", "kmeans", "tree")),
        "regions": _k(int, "", 16, low=1),
        "target": _k(str, "", "spline", choices=("samples", "spline")),
        "targets": _k(int, "", 100, low=1),
    },
    "demo": {},
    "demo.strike": {
        "radius": _k(float, "m", 0.010, **_POS),
        "color": _k(float, "", (40.0, 190.0, 70.0), **_VEC3, low=0.0, high=255.0),
        "seed": _k(int, "", 0, low=0),
        "hit_mm": _k(float, "mm", 5.0, **_POS),
        "clearance": _k(float, "m", 0.004, **_NONNEG),
        "chroma_tolerance": _k(float, "", 0.08, **_POS),
    },
    "compute": {
        "workers": _k(int, "", 0, low=0),
        "scheduler": _k(str, "", ""),
        "retries": _k(int, "", 2, low=0),
        "connect_timeout": _k(float, "s", 5.0, **_POS),
        "worker_wait": _k(float, "s", 60.0, **_POS),
    },
}
"""Every table (dotted name) and its keys."""

MOVED: dict[str, dict[str, str]] = {
    "cameras": {"dictionary": "rig.markers"},
    "extract.detect": {"dictionary": "rig.markers"},
}
"""Keys that moved to another table, by the table they left: a params file that still sets
one is refused in one line naming the new home (``[cameras] dictionary`` was a second copy of
the markers' dictionary, and one of the copies was silently ignored)."""

ARRAYS = ("cameras.poses", "cameras.reference_markers.markers")
"""The tables that are arrays of tables: each entry is checked as the table."""


def keys_of(table: str) -> tuple[str, ...]:
    """The keys of ``[table]``, in declaration order."""
    return tuple(DECLARATION[table])


def tables_of(table: str) -> tuple[str, ...]:
    """The sub-tables (and arrays of tables) directly under ``[table]``; ``""`` is the top level."""
    prefix = f"{table}." if table else ""
    return tuple(
        name[len(prefix) :]
        for name in DECLARATION
        if name.startswith(prefix) and "." not in name[len(prefix) :]
    )


def choices(table: str, key: str) -> tuple[Any, ...]:
    """The declared allowed values of ``[table] key`` (a protocol, a mode, ...)."""
    return DECLARATION[table][key].choices


def default(table: str, key: str) -> Any:
    """The declared default of ``[table] key`` (for a config dataclass field).

    Raises:
        KeyError: The key is undeclared, or it has no default (it is required).
    """
    value = DECLARATION[table][key].default
    if value is REQUIRED:
        raise KeyError(f"[{table}] {key} has no default: it is required")
    return value
