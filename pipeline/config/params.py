"""``params.toml`` parsed once: the :class:`Params` object the edge builds and hands down.

The CLI (or an API caller) reads the file once with :func:`load`, which checks it against the
declaration (:mod:`pipeline.config.keys`), and passes the :class:`Params` it returns to the
stage it runs. A stage never reads a raw table: it asks the object for its typed config
(:attr:`Params.rig`, :attr:`Params.cameras`, :attr:`Params.board`,
:meth:`Params.record_config`, ...), each parsed by its reader in :mod:`pipeline.config` the
first time it is asked for and kept (the object is frozen).

What an artifact records is the tables as given, byte for byte, so the object holds them as
canonical JSON text (:attr:`Params.text`): immutable, picklable (the reality-gap sweep sends
it to worker processes), and :meth:`Params.table` hands out a fresh copy of a table, so no
caller can change what another one sees. A changed set of parameters (``--cameras``, the gap
sweep's scaled instance) is a new object, made here (:meth:`Params.replace`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any

from pipeline._io import canonical_json

if TYPE_CHECKING:
    from pipeline.config.board import VirtualLine
    from pipeline.config.compute import ComputeConfig
    from pipeline.config.evaluate import EvaluateConfig
    from pipeline.config.export import ExportConfig
    from pipeline.config.extract import ExtractConfig
    from pipeline.config.fit import FitTable
    from pipeline.config.rig import RigConfig
    from pipeline.config.rig_cameras import CameraConfig
    from pipeline.demo.strike import StrikeConfig
    from pipeline.evaluate.gap import GapConfig
    from pipeline.models.fit import FitConfig
    from pipeline.record.config import RecordConfig
    from pipeline.recording.index import RecordingIndex
    from pipeline.rig.board.config import BoardConfig
    from pipeline.validate.study import StudyConfig
    from pipeline.validate.summary import Selection

__all__ = ["Params", "load"]


@dataclass(frozen=True, eq=False)
class Params:
    """The parameters a run uses: the tables as given, and each stage's typed config.

    Build one with :func:`load` (the file, checked) or :meth:`Params.of` (tables made in code;
    each config's reader checks its own tables when it is first asked for).

    Attributes:
        text: The tables as canonical JSON (sorted keys, no whitespace): what artifacts record.
        source: The file they were read from, if any.
    """

    text: str
    source: str | None = None

    @classmethod
    def of(cls, tables: Mapping[str, Any], source: str | os.PathLike[str] | None = None) -> Params:
        """The parameters holding ``tables`` (nested dicts, as ``tomllib`` gives them)."""
        return cls(canonical_json(tables), None if source is None else str(source))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Params) and other.text == self.text

    def __hash__(self) -> int:
        return hash(self.text)

    def __getstate__(self) -> dict[str, Any]:  # the typed configs are parsed again, not pickled
        return {"text": self.text, "source": self.source}

    def __setstate__(self, state: dict[str, Any]) -> None:
        object.__setattr__(self, "text", state["text"])
        object.__setattr__(self, "source", state["source"])

    # -- the tables as given ---------------------------------------------------------------

    def tables(self) -> dict[str, Any]:
        """Every table, as a fresh copy of the nested dicts."""
        return json.loads(self.text)

    def table(self, dotted: str) -> dict[str, Any]:
        """A fresh copy of the table ``dotted`` (e.g. ``"fit"``, ``"evaluate.gap"``); ``{}``
        when the file does not have it."""
        node: Any = self.tables()
        for key in dotted.split("."):
            node = node.get(key, {}) if isinstance(node, dict) else {}
        return node if isinstance(node, dict) else {}

    def replace(self, dotted: str, **values: Any) -> Params:
        """These parameters with keys of the table ``dotted`` set (the table made if absent)."""
        tables = self.tables()
        node = tables
        for key in dotted.split("."):
            node = node.setdefault(key, {})
        node.update(values)
        return Params.of(tables, self.source)

    def only(self, names: tuple[str, ...]) -> Params:
        """These parameters with only the top-level tables ``names`` (those present)."""
        tables = self.tables()
        return Params.of({k: tables[k] for k in names if k in tables}, self.source)

    # -- the typed configs (parsed when first asked for, then kept) -------------------------

    @cached_property
    def rig(self) -> RigConfig:
        """The robot: ``[rig.*]`` (nominal finger, reality gap, simulator settings)."""
        from pipeline.config.rig import rig_config

        return rig_config(self.tables())

    @cached_property
    def board(self) -> BoardConfig:
        """The motor board: ``[serial]`` with the limits of ``[rig.motors]``."""
        from pipeline.config.board import board_config

        return board_config(self.tables())

    @cached_property
    def virtual_line(self) -> VirtualLine:
        """How the virtual rig's emulated board runs: ``[serial.virtual]``."""
        from pipeline.config.board import virtual_line

        return virtual_line(self.tables())

    @cached_property
    def cameras(self) -> CameraConfig:
        """The cameras: ``[cameras*]`` with the cube of ``[rig.cube]`` and ``[rig.markers]``."""
        from pipeline.config.rig_cameras import camera_config

        return camera_config(self.tables())

    @cached_property
    def export(self) -> ExportConfig:
        """How a bundle is written: ``[export]``."""
        from pipeline.config.export import export_config

        return export_config(self.table("export"))

    @cached_property
    def fit(self) -> FitTable:
        """The settings every fit shares: ``[fit]``, kept as given (each model records it)."""
        from pipeline.config.fit import fit_table

        return fit_table(self.table("fit"))

    @cached_property
    def gap(self) -> GapConfig:
        """The reality-gap sweep: ``[evaluate.gap]``."""
        from pipeline.config.evaluate import gap_config

        return gap_config(self.table("evaluate.gap"))

    def record_config(self, **overrides: Any) -> RecordConfig:
        """``[record]``, with non-None command-line ``overrides`` (``grid``, ``random``)."""
        from pipeline.config.record import record_config

        return record_config(self.tables(), **overrides)

    def evaluate_config(self, **overrides: Any) -> EvaluateConfig:
        """``[evaluate]``, with non-None command-line ``overrides`` (``targets``, ``seed``)."""
        from pipeline.config.evaluate import evaluate_config

        return evaluate_config(self.table("evaluate"), **overrides)

    def strike_config(self, **overrides: Any) -> StrikeConfig:
        """``[demo.strike]``, with non-None command-line ``overrides`` (``seed``)."""
        from pipeline.config.demo import strike_config

        return strike_config(self.tables(), **overrides)

    def compute_config(self, scheduler: str | None = None) -> ComputeConfig:
        """``[compute]``, with ``--scheduler`` (None: ``[compute] scheduler``)."""
        from pipeline.config.compute import compute_config

        return compute_config(self.tables(), scheduler)

    def fit_config(self, **choice: Any) -> FitConfig:
        """``[fit]`` with the model chosen (``order``, ``partition``, ``regions``, ...)."""
        return self.fit.config(**choice)

    def validate_config(self, **overrides: Any) -> tuple[StudyConfig, Selection]:
        """``[validate]`` over the ``[fit]`` settings, with non-None command-line ``overrides``
        (``folds``, ``orders``, ``partitions``, ``regions``, ``select_orders``)."""
        from pipeline.config.validate import validate_config

        return validate_config(self.table("validate"), self.fit_config(), **overrides)

    def extract_config(self, index: RecordingIndex | None = None) -> ExtractConfig:
        """``[extract*]``, with the rig description the recording ``index`` stores (else
        this file's)."""
        from pipeline.config.extract import settings_from_params

        return settings_from_params(self.tables(), index)


def load(path: str | os.PathLike[str] | None = None) -> Params:
    """Read and check the params file (``path``, else ``$SOFTIK_PARAMS``, else ``./params.toml``).

    Raises:
        ConfigError: The file is missing, not TOML, or holds an undeclared table or key or a
            bad value (one line naming the table, the key, the value and what is allowed).
    """
    from pipeline.config.tables import find_params_file, load_params

    return Params.of(load_params(path), find_params_file(path))
