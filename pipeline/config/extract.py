"""``[extract]``: extraction settings from ``params.toml`` and the rig description stored in
the recording, parsed once into an :class:`ExtractConfig`.

The ``[extract]`` tables give the algorithm settings. What the rig *is* (the robot's marker
ids and printed size, the reference markers' cube-frame poses) comes from the parameters the
recording was made with, stored in its metadata by ``softik record``; the current params file
is the fallback. These are facts of the cube's build, like a calibration target's geometry;
nothing here comes from the simulator's state.
"""

from __future__ import annotations

import json
import tomllib
from collections.abc import Mapping
from typing import Any, NamedTuple

from pipeline.config.cameras import load_reference_markers
from pipeline.config.frozen import frozen, thawed
from pipeline.config.keys import choices, default, keys_of
from pipeline.config.tables import check_keys, from_table, rig_table, section
from pipeline.errors import ConfigError
from pipeline.extract.body import Body
from pipeline.extract.centerline import CenterlineConfig
from pipeline.extract.detect import DetectConfig
from pipeline.extract.fusion import FusionConfig
from pipeline.extract.markers3d import Marker3DConfig
from pipeline.extract.registration import RegistrationConfig
from pipeline.extract.tasks import Settings
from pipeline.recording.index import RecordingIndex

__all__ = [
    "EXTRACT_KEYS",
    "EXTRACT_TABLES",
    "MODES",
    "ExtractConfig",
    "recorded_params",
    "settings_from_params",
]

MODES = choices("extract", "mode")

EXTRACT_KEYS = keys_of("extract")
"""The keys of ``[extract]`` itself."""
EXTRACT_TABLES: dict[str, type] = {
    "detect": DetectConfig,
    "markers": Marker3DConfig,
    "fusion": FusionConfig,
    "registration": RegistrationConfig,
    "centerline": CenterlineConfig,
}
"""The sub-tables ``[extract.NAME]``: each one's keys are its config's fields, each one a
field of :class:`~pipeline.extract.tasks.Settings`."""


class ExtractConfig(NamedTuple):
    """What the extract stage runs with.

    Attributes:
        mode: ``markers`` or ``centerline``.
        batch: Samples per parallel task.
        settings: Everything a task needs besides the recording.
        recorded: What the table records (and hashes), read-only
            (:func:`~pipeline.config.frozen.frozen`): ``[extract]`` as given and the rig facts read from the recording (marker sizes by
            marker id, reference markers); :attr:`params` is a fresh copy. Not JSON text, as
            :class:`~pipeline.config.fit.FitTable` keeps, since JSON would turn the integer
            marker ids into strings and sort them as strings (10 before 2).
    """

    mode: str
    batch: int
    settings: Settings
    recorded: Mapping[str, Any]

    @property
    def params(self) -> dict[str, Any]:
        """A fresh copy of :attr:`recorded`: what the table records, as dicts and lists."""
        return thawed(self.recorded)


def recorded_params(index: RecordingIndex) -> dict[str, Any] | None:
    """The parameters stored in the recording's metadata, if any."""
    for record in index.metadata.values():
        if not isinstance(record, dict) or "params" not in record:
            continue
        value = record["params"]
        if isinstance(value, dict):
            return value
        if isinstance(value, str):
            for parse in (json.loads, tomllib.loads):
                try:
                    return parse(value)
                except ValueError:
                    continue
    return None


def _rig(p: dict[str, Any], stored: bool) -> tuple[dict[int, float], str, tuple, Body | None]:
    """Marker sizes, their ArUco dictionary, reference markers and the robot's body from a rig
    description.

    A description a recording stores is read as it is: it is immutable, and keys that the
    recording's own version ignored must not make it unreadable now.
    """
    mk = section(p, "rig.markers") if stored else rig_table(p, "markers")
    try:
        sizes = {int(i): float(mk["size"]) for i in mk["ids"]}
    except (KeyError, TypeError, ValueError) as e:
        raise ConfigError(f"[rig.markers] needs ids (a list of ints) and size [m] ({e})") from e
    dictionary = str(mk.get("dictionary", default("rig.markers", "dictionary")))
    return sizes, dictionary, tuple(load_reference_markers(p, check=not stored)), _body(p)


def _body(p: dict[str, Any]) -> Body | None:
    """The robot's base, radius and colour and the cube's inside, if the description has them."""
    try:
        finger, scene = p["rig"]["finger"], p["cameras"]["scene"]
        side = float(p["rig"]["cube"]["side"])
        size = [side, side, side]
        return Body(
            base=tuple(float(v) for v in finger["mount_position"]),
            length=float(finger["length"]),
            radius=0.5 * float(finger["diameter"]),
            color=tuple(float(v) for v in scene["finger_color"]),
            cube_lower=(-size[0] / 2, -size[1] / 2, 0.0),
            cube_upper=(size[0] / 2, size[1] / 2, size[2]),
        )
    except (KeyError, TypeError, ValueError, IndexError):
        return None


def settings_from_params(
    params: dict[str, Any], index: RecordingIndex | None = None
) -> ExtractConfig:
    """The extraction settings for a recording: (mode, batch, settings, the params to record).

    Raises:
        ConfigError: A table is missing or malformed, or has an unknown key or sub-table.
    """
    ext = section(params, "extract")
    check_keys(ext, EXTRACT_KEYS, "extract", tables=EXTRACT_TABLES)
    mode = str(ext.get("mode", default("extract", "mode")))
    if mode not in MODES:
        raise ConfigError(f"extract.mode must be one of {list(MODES)}, got {mode!r}")
    batch = int(ext.get("batch", default("extract", "batch")))
    if batch < 1:
        raise ConfigError(f"extract.batch must be >= 1, got {batch}")
    stored = (recorded_params(index) if index is not None else None) or None
    sizes, dictionary, refs, body = _rig(
        params if stored is None else stored, stored=stored is not None
    )

    tables = {
        name: from_table(cls, ext.get(name, {}), f"extract.{name}")
        for name, cls in EXTRACT_TABLES.items()
    }
    settings = Settings(
        finger_sizes=sizes,
        references=refs,
        dictionary=dictionary,
        registration_samples=int(
            ext.get("registration_samples", default("extract", "registration_samples"))
        ),
        body=body,
        **tables,
    )
    if mode == "centerline" and body is None:
        raise ConfigError(
            "centerline mode needs [rig.finger] mount_position and diameter, [rig.cube] side and [cameras.scene] finger_color"
        )
    record = {
        "extract": ext,
        "rig": {
            "markers": {i: s for i, s in sorted(sizes.items())},
            "references": [
                [m.id, m.center.tolist(), m.normal.tolist(), m.x_axis.tolist(), m.size]
                for m in refs
            ],
        },
    }
    return ExtractConfig(mode, batch, settings, frozen(record))
