"""The cube's reference markers, read from ``[cameras.reference_markers]``.

They are a fact of the cube's build, like a calibration target's geometry: ArUco markers fixed
to its walls at known cube-frame poses. ``extract`` registers the cameras on them and the
virtual cameras render them; both read them here, from the params file or from the parameters
a recording stores.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from pipeline.cameras.marker import MarkerPose
from pipeline.config import check_keys, keys_of, section
from pipeline.errors import ConfigError

__all__ = ["REFERENCE_MARKERS_KEYS", "REFERENCE_MARKER_KEYS", "load_reference_markers", "vector3"]

REFERENCE_MARKERS_KEYS = keys_of("cameras.reference_markers") + ("markers",)
"""The keys (and the array of tables) of ``[cameras.reference_markers]``."""
REFERENCE_MARKER_KEYS = keys_of("cameras.reference_markers.markers")
"""The keys of each entry of ``[cameras.reference_markers] markers``."""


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
