"""``[cameras]``: the camera tables checked once, and the cube's reference markers.

:func:`camera_table` refuses an unknown key or sub-table anywhere under ``[cameras]``,
whichever backend is in use (``record`` stores these tables, and ``extract`` reads the
reference markers from the recording); the virtual and RealSense cameras are built from it by
:mod:`pipeline.rig.camera_setup` and :mod:`pipeline.cameras.realsense`.

The cube's reference markers are a fact of the cube's build, like a calibration target's
geometry: ArUco markers fixed to its walls at known cube-frame poses. ``extract`` registers
the cameras on them and the virtual cameras render them; both read them with
:func:`load_reference_markers`, from the params file or from the parameters a recording stores.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from pipeline.cameras.marker import MarkerPose
from pipeline.config.keys import default, keys_of, tables_of
from pipeline.config.tables import check_keys, rig_table, section
from pipeline.errors import ConfigError

__all__ = [
    "CAMERA_KEYS",
    "CAMERA_TABLES",
    "REFERENCE_MARKERS_KEYS",
    "REFERENCE_MARKER_KEYS",
    "camera_table",
    "cube_side",
    "load_reference_markers",
    "marker_dictionary",
    "vector3",
]

CAMERA_KEYS = keys_of("cameras")
"""The keys of ``[cameras]`` itself."""
CAMERA_TABLES: dict[str, tuple[str, ...]] = {
    name: keys_of(f"cameras.{name}") + tables_of(f"cameras.{name}") for name in tables_of("cameras")
}
"""The keys (and arrays of tables) of each sub-table ``[cameras.NAME]`` (of each entry of
``[[cameras.poses]]``)."""
REFERENCE_MARKERS_KEYS = keys_of("cameras.reference_markers") + ("markers",)
"""The keys (and the array of tables) of ``[cameras.reference_markers]``."""
REFERENCE_MARKER_KEYS = keys_of("cameras.reference_markers.markers")
"""The keys of each entry of ``[cameras.reference_markers] markers``."""


def _entries(value: Any) -> list[tuple[int, dict[str, Any]]]:
    """The tables of an array of tables, numbered (a malformed entry is its reader's to name)."""
    items = value if isinstance(value, list) else []
    return [(i, e) for i, e in enumerate(items) if isinstance(e, dict)]


def camera_table(params: dict[str, Any]) -> dict[str, Any]:
    """The ``[cameras]`` table of ``params``, once it and every table under it are checked.

    Raises:
        ConfigError: The table is missing, or it or a table under it has an unknown key or
            sub-table (the message names the table, the unknown names and the known ones).
    """
    cam = section(params, "cameras")
    check_keys(cam, CAMERA_KEYS, "cameras", tables=CAMERA_TABLES)
    for name in ("scene", "noise", "reference_markers", "realsense"):
        if name in cam:
            check_keys(section(params, f"cameras.{name}"), CAMERA_TABLES[name], f"cameras.{name}")
    for i, pose in _entries(cam.get("poses")):
        check_keys(pose, CAMERA_TABLES["poses"], f"[[cameras.poses]] #{i}")
    for i, marker in _entries(cam.get("reference_markers", {}).get("markers")):
        check_keys(marker, REFERENCE_MARKER_KEYS, f"[cameras.reference_markers] markers[{i}]")
    return cam


def cube_side(params: dict[str, Any]) -> float:
    """The inside side of the cube ``[rig.cube] side`` [m] (0 when absent: refused by the scene)."""
    return float(rig_table(params, "cube").get("side", 0.0))


def marker_dictionary(params: dict[str, Any]) -> str:
    """The ArUco dictionary of every marker, ``[rig.markers] dictionary``."""
    return str(rig_table(params, "markers").get("dictionary", default("rig.markers", "dictionary")))


def vector3(
    table: dict[str, Any], key: str, where: str, default: Sequence[float] | None = None
) -> np.ndarray:
    """``table[key]`` as a vector of 3 finite numbers, shape (3,).

    Raises:
        ConfigError: Missing (and no default), not 3 numbers, or not finite.
    """
    value = table.get(key, default)
    arr = np.asarray(value, dtype=float) if value is not None else None
    if arr is None or arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ConfigError(f"{where}: {key} must be 3 numbers [x, y, z], got {value!r}")
    return arr


def load_reference_markers(params: dict[str, Any], check: bool = True) -> tuple[MarkerPose, ...]:
    """The cube's reference markers (cube-frame poses) from ``[cameras.reference_markers]``.

    Args:
        params: Parsed params.toml, or the parameters a recording stores.
        check: Refuse unknown keys in ``[cameras.reference_markers]`` and its entries (off for
            a recording's stored copy).

    Raises:
        ConfigError: Missing table, unknown key, malformed entry or repeated id.
    """
    table = section(params, "cameras.reference_markers")
    entries = table.get("markers", [])
    if check:
        check_keys(table, REFERENCE_MARKERS_KEYS, "cameras.reference_markers")
        for i, marker in enumerate(entries if isinstance(entries, list) else []):
            if isinstance(marker, dict):
                check_keys(
                    marker, REFERENCE_MARKER_KEYS, f"[cameras.reference_markers] markers[{i}]"
                )
    size = float(table.get("size", 0.0))
    if not size > 0 or not entries:
        raise ConfigError(
            "[cameras.reference_markers] needs size > 0 [m] and a non-empty markers list"
        )
    out = []
    for i, e in enumerate(entries):
        where = f"[cameras.reference_markers] markers[{i}]"
        try:
            out.append(
                MarkerPose(
                    int(e["id"]),
                    vector3(e, "center", where),
                    vector3(e, "normal", where),
                    vector3(e, "x_axis", where),
                    size,
                )
            )
        except (KeyError, TypeError) as err:
            raise ConfigError(f"{where}: needs id, center, normal, x_axis; got {e!r}") from err
        m = out[-1]
        if (
            abs(np.linalg.norm(m.normal) - 1) > 1e-6
            or abs(np.linalg.norm(m.x_axis) - 1) > 1e-6
            or abs(m.normal @ m.x_axis) > 1e-6
        ):
            raise ConfigError(
                f"{where}: normal and x_axis must be orthogonal unit vectors, got {m.normal.tolist()}, {m.x_axis.tolist()}"
            )
    ids = [m.id for m in out]
    if len(set(ids)) != len(ids):
        raise ConfigError(f"[cameras.reference_markers] ids must be distinct, got {ids}")
    return tuple(sorted(out, key=lambda m: m.id))
