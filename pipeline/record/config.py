"""The ``[record]`` table: what a recording samples and how it stores it.

:func:`pipeline.config.record.record_from_table` reads the table into a :class:`RecordConfig`.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

from pipeline.config.keys import default
from pipeline.errors import ConfigError
from pipeline.record.plan import PLANS
from pipeline.recording.layout import COLOR_FORMATS, DEPTH_FORMATS

__all__ = ["RecordConfig"]


@dataclass(frozen=True)
class RecordConfig:
    """Plan and storage settings (``[record]`` in ``params.toml``; CLI flags override).

    Attributes:
        grid: Levels per motor of the grid (N^P grid samples); ``plan = "grid"`` only.
        random: Uniform random validation samples after the design samples.
        plan_seed: Seed of the random samples and of the Sobol scramble.
        plan: How the design samples are chosen, one of :data:`~pipeline.record.plan.PLANS`.
        budget: Design samples of a ``plan = "sobol"`` or ``"adaptive"`` (>= 1); None (absent)
            for a grid.
        first_batch: Space-filling samples an adaptive plan records before its first fit;
            None: half the budget, rounded up. ``plan = "adaptive"`` only (refused otherwise).
        rounds: Placements of an adaptive plan after its first batch (each one extracts,
            fits and places an equal share of the rest of the budget). ``plan = "adaptive"``
            only: another value than the default is refused with a grid or Sobol plan.
        frames: Frames captured per camera per sample.
        settle_time: Wait after the motors arrive, before the first frame [s].
        color_format: ``"jpeg"``, ``"png"`` or ``"raw"`` (RawImage rgb8).
        jpeg_quality: JPEG quality, 1..100.
        depth_format: ``"png"`` (16-bit, lossless) or ``"raw"`` (RawImage 16UC1).
        chunk_size: MCAP chunk size of the final file [bytes].
        sweep_min: Lowest position per motor [steps]; empty: home (0) when ``home``, else the
            motor limits (:func:`pipeline.config.record.sweep_box`).
        sweep_max: Highest position per motor [steps]; empty: the motor limits.
        home: Home the motors from the images before the sweep (:mod:`pipeline.record.homing`):
            positions then count steps from each tendon's taut point.
        home_step: Homing's coarse step up [steps].
        home_resolution: Homing bisects down to this many steps.
        home_threshold_px: A marker centre moving more than this [px] changes the image.
        home_tolerance: A resumed recording is refused when a taut point moved more [steps].
    """

    grid: int = default("record", "grid")
    random: int = default("record", "random")
    plan_seed: int = default("record", "plan_seed")
    plan: str = default("record", "plan")
    budget: int | None = default("record", "budget")
    first_batch: int | None = default("record", "first_batch")
    rounds: int = default("record", "rounds")
    frames: int = default("record", "frames")
    settle_time: float = default("record", "settle_time")
    color_format: str = default("record", "color_format")
    jpeg_quality: int = default("record", "jpeg_quality")
    depth_format: str = default("record", "depth_format")
    chunk_size: int = default("record", "chunk_size")
    sweep_min: tuple[int, ...] = default("record", "sweep_min")
    sweep_max: tuple[int, ...] = default("record", "sweep_max")
    home: bool = default("record", "home")
    home_step: int = default("record", "home_step")
    home_resolution: int = default("record", "home_resolution")
    home_threshold_px: float = default("record", "home_threshold_px")
    home_tolerance: int = default("record", "home_tolerance")

    def __post_init__(self) -> None:
        if self.plan not in PLANS:
            raise ConfigError(f"[record] plan must be one of {list(PLANS)}, got {self.plan!r}")
        budget_ok = isinstance(self.budget, int) and not isinstance(self.budget, bool)
        if self.plan != "grid" and not (budget_ok and self.budget >= 1):
            raise ConfigError(
                f'[record] budget must be a whole number >= 1 with plan = "{self.plan}", got {self.budget!r}'
            )
        if self.plan == "grid" and self.budget is not None:
            raise ConfigError(
                f'[record] budget is used by plan = "sobol" or "adaptive" only (a grid has grid^P samples); '
                f'remove budget = {self.budget!r} or set plan = "sobol"'
            )
        if self.plan != "adaptive" and self.first_batch is not None:
            raise ConfigError(
                f'[record] first_batch is used by plan = "adaptive" only, not "{self.plan}"; '
                f'remove first_batch = {self.first_batch!r} or set plan = "adaptive"'
            )
        if self.plan != "adaptive" and self.rounds != default("record", "rounds"):
            raise ConfigError(
                f'[record] rounds is used by plan = "adaptive" only, not "{self.plan}"; '
                f'remove rounds = {self.rounds!r} or set plan = "adaptive"'
            )
        if self.plan == "adaptive":
            first = self.first_batch_size
            if first < 1 or first > self.budget:
                raise ConfigError(
                    f"[record] budget = {self.budget} is smaller than its first_batch = {first}: "
                    "the first batch is part of the budget; raise budget or lower first_batch"
                )
            if self.rounds < 1:
                raise ConfigError(f"[record] rounds must be >= 1, got {self.rounds}")
        if self.grid < 0 or self.random < 0 or self.grid + self.random == 0:
            raise ConfigError(
                f"[record] grid and random must be >= 0 and not both 0, got {self.grid}, {self.random}"
            )
        if self.frames < 1 or self.settle_time < 0:
            raise ConfigError(
                f"[record] frames must be >= 1 and settle_time >= 0 [s], got {self.frames}, {self.settle_time}"
            )
        if self.color_format not in COLOR_FORMATS or self.depth_format not in DEPTH_FORMATS:
            raise ConfigError(
                f"[record] color_format must be one of {COLOR_FORMATS} and depth_format one of {DEPTH_FORMATS}, "
                f"got {self.color_format!r}, {self.depth_format!r}"
            )
        if not 1 <= self.jpeg_quality <= 100 or self.chunk_size < 1024:
            raise ConfigError(
                f"[record] jpeg_quality must be 1..100 and chunk_size >= 1024 bytes, got {self.jpeg_quality}, {self.chunk_size}"
            )
        if self.home_step < 1 or self.home_resolution < 1 or self.home_tolerance < 0:
            raise ConfigError(
                "[record] home_step and home_resolution must be >= 1 and home_tolerance >= 0 [steps], "
                f"got {self.home_step}, {self.home_resolution}, {self.home_tolerance}"
            )
        if not self.home_threshold_px > 0:
            raise ConfigError(
                f"[record] home_threshold_px must be > 0 [px], got {self.home_threshold_px}"
            )
        object.__setattr__(self, "sweep_min", tuple(int(v) for v in self.sweep_min))
        object.__setattr__(self, "sweep_max", tuple(int(v) for v in self.sweep_max))

    @property
    def first_batch_size(self) -> int:
        """Samples of an adaptive plan's first batch: ``first_batch``, or half the budget."""
        if self.first_batch is not None:
            return int(self.first_batch)
        return -(-int(self.budget or 0) // 2)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready fields; a grid plan leaves ``plan`` and ``budget`` out, and only an
        adaptive plan has ``first_batch`` and ``rounds``.

        So a grid (or Sobol) recording's manifest and metadata are those written before Sobol
        (adaptive) plans existed: its bytes, and the resume of its unfinished segments, are
        unchanged.
        """
        left_out = {"first_batch", "rounds"} if self.plan != "adaptive" else set()
        if self.plan == "grid":
            left_out |= {"plan", "budget"}
        out = {
            f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v)
            for f in fields(self)
            if f.name not in left_out
        }
        if self.plan == "adaptive":
            out["first_batch"] = self.first_batch_size
        return out
