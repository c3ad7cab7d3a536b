"""The record stage: sweep the plan on the rig and write every sample to an MCAP recording.

Per sample k: log the ``start`` event and the motor command, command the motors, wait until
they have settled (plus ``settle_time``), log the settled state, capture F frames per camera
(colour, aligned depth, calibration), log the ``end`` event, and write the sample's segment
(:mod:`pipeline.record.segments`). Before the first sample of a run, the motors are homed from
the images (:mod:`pipeline.record.homing`, ``[record] home``): positions then count steps from
each tendon's taut point; the found taut points, in the board's power-on steps, go into the
metadata, and a resumed run re-homes and refuses taut points that moved. On the virtual rig every timestamp comes from the plan's
simulation-clock schedule (:func:`pipeline.record.plan.schedule`) and only deterministic
content is logged (the settled state, not the polls), so the same parameters and seed give a
byte-identical file, resumed or not. A finished recording is never overwritten without
``force``; an unchanged re-run does nothing.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline._io import atomic_write_text, canonical_json
from pipeline._progress import Bar, progress_bar
from pipeline.config import params_hash
from pipeline.config.params import Params
from pipeline.config.record import PARAM_TABLES, spec_params, sweep_box
from pipeline.errors import OutputError, RecordingError, SoftIKError
from pipeline.outputs import claim, os_error_line
from pipeline.record.config import RecordConfig
from pipeline.record.homing import check_rehomed, home
from pipeline.record.plan import Plan, Schedule, build_plan, next_plan, schedule
from pipeline.record.rig import Rig, check_rig_config, open_rig, refuse_playback
from pipeline.record.segments import Parts, merge
from pipeline.recording import layout
from pipeline.recording.images import encode_color, encode_depth
from pipeline.recording.messages import calibration, json_message
from pipeline.recording.metadata import metadata_record, read_spec_hash
from pipeline.recording.writer import Message
from pipeline.rig.board import BoardConfig, Faults
from pipeline.rig.markers import MarkerLayout

__all__ = ["record", "RecordResult"]

_MERGE_SPACE = "the merge needs about twice the recording's size in free space"

HOME_FILE = "home.json"  # the first run's homing, in the unfinished recording's folder


@dataclass(frozen=True)
class RecordResult:
    """What a ``record`` run did.

    Attributes:
        out: The recording.
        samples: Samples in the plan.
        recorded: Samples recorded in this run.
        resumed: Samples found already recorded (from an interrupted run).
        up_to_date: True if the recording existed with the same parameters (nothing done).
        seconds: Wall time of the run [s].
        size: Size of the recording [bytes].
        retried: Serial commands re-sent after line faults.
    """

    out: Path
    samples: int
    recorded: int
    resumed: int
    up_to_date: bool
    seconds: float
    size: int
    retried: int = 0


def _timeline(plan: Plan, cfg: RecordConfig, board: BoardConfig, fps: float) -> Schedule:
    return schedule(plan, board.max_speed, board.acceleration, cfg.settle_time, cfg.frames, fps)


class _Clock:
    """Log times: the plan's schedule on the virtual rig, the wall clock on a real one."""

    def __init__(self, sched: Schedule, virtual: bool) -> None:
        self.sched, self.virtual = sched, virtual

    def __call__(self, what: str, k: int, f: int = 0) -> int:
        if not self.virtual:
            return time.time_ns()
        return int(self.sched.frames[k, f] if what == "frames" else getattr(self.sched, what)[k])


def _sample_messages(
    rig: Rig, plan: Plan, k: int, cfg: RecordConfig, clock: _Clock
) -> list[Message]:
    """Move to sample k, capture it, and return its messages in log order."""
    alpha = plan.alpha[k].tolist()
    event = {"sample": k, "alpha": alpha, "split": plan.split[k], "frames": cfg.frames}
    n_json = len(layout.JSON_SCHEMAS)
    t0 = clock("start", k)
    msgs = [
        Message(0, t0, k, json_message({"event": "start", **event})),
        Message(1, t0, k, json_message({"sample": k, "target": alpha})),
    ]
    rig.board.move_to(plan.alpha[k])
    positions = rig.board.wait_settled()
    msgs.append(
        Message(
            2,
            clock("settled", k),
            k,
            json_message({"sample": k, "positions": positions.tolist(), "moving": False}),
        )
    )
    if not rig.virtual:
        time.sleep(cfg.settle_time)
    rig.observe(k * cfg.frames)
    for f in range(cfg.frames):
        seq = k * cfg.frames + f
        for i, cam in enumerate(rig.cameras):
            frame = cam.capture()
            t = clock("frames", k, f)
            base = n_json + 3 * i
            msgs += [
                Message(
                    base,
                    t,
                    seq,
                    encode_color(frame.color, i, t, cfg.color_format, cfg.jpeg_quality),
                ),
                Message(base + 1, t, seq, encode_depth(frame.depth, i, t, cfg.depth_format)),
                Message(base + 2, t, seq, calibration(frame.intrinsics, i, t)),
            ]
    msgs.append(Message(0, clock("end", k), k, json_message({"event": "end", **event})))
    return msgs


def _metadata(
    manifest: dict[str, Any], rig_desc: dict[str, Any], homing: dict[str, Any] | None = None
) -> dict[str, dict[str, str]]:
    return metadata_record(
        manifest["spec_sha256"],
        rig_desc,
        manifest["params"],
        manifest["plan"],
        _seeds(manifest),
        manifest["record"],
        [c[0] for c in manifest_channels(manifest)],
        homing,
    )


def _seeds(manifest: dict[str, Any]) -> dict[str, Any]:
    """The rig instance actually recorded: robot and sensor-noise seeds (``--seed`` or params)."""
    p, seed = manifest["params"], manifest["seed"]
    robot = p.get("rig", {}).get("instance", {}).get("seed")
    noise = p.get("cameras", {}).get("seed")
    return {"robot": robot if seed is None else seed, "noise": noise if seed is None else seed}


def manifest_channels(manifest: dict[str, Any]) -> list[tuple[str, str, str, str, bytes]]:
    """The channel list of a recording described by ``manifest``."""
    r = manifest["record"]
    return layout.channel_specs(manifest["cameras"], r["color_format"], r["depth_format"])


def record(
    params: Params,
    out: str | Path,
    grid: int | None = None,
    random: int | None = None,
    cameras: int | None = None,
    seed: int | None = None,
    force: bool = False,
    quiet: bool = True,
    faults: Faults | None = None,
    rig_factory: Callable[..., Rig] = open_rig,
) -> RecordResult:
    """Record the plan into ``out`` (resuming an interrupted run of the same parameters).

    Args:
        params: The parameters (:func:`pipeline.config.load`).
        out: The recording to write, ``data/raw/NAME.mcap``.
        grid: Levels per motor (overrides ``[record] grid``).
        random: Random validation samples (overrides ``[record] random``).
        cameras: Number of cameras (overrides ``[cameras] count``).
        seed: Rig instance (robot perturbation and sensor noise); None: from params.
        force: Replace a finished recording, or discard an unfinished one of other parameters.
        quiet: No progress bar.
        faults: Faults to inject on the virtual board's line (tests).
        rig_factory: Connects the rig, ``(params, seed, faults) -> Rig`` (``params``: the
            tables the recording stores, ``--cameras`` applied).

    Raises:
        MotorLimitError: The plan leaves the motor limits (before anything moves).
        RecordingError: ``out`` is a finished recording of other parameters, or the segments are.
        SerialError: The board failed; every finished sample is kept for a resume.
    """
    t_start = time.monotonic()
    out = Path(out)
    eff = params.only(PARAM_TABLES)  # what a recording depends on, and records
    if cameras is not None:
        eff = eff.replace("cameras", count=int(cameras))
    refuse_playback(eff.cameras)
    cfg = eff.record_config(grid=grid, random=random)
    board = check_rig_config(eff)
    lo, hi = sweep_box(board.min_steps, board.max_steps, cfg.sweep_min, cfg.sweep_max, cfg.home)
    adaptive = cfg.plan == "adaptive"
    first = cfg.first_batch_size if adaptive else None
    plan = build_plan(lo, hi, cfg.grid, cfg.random, cfg.plan_seed, cfg.plan, cfg.budget, first)
    plan.check_limits(board.min_steps, board.max_steps)
    extract = params.table("extract") if adaptive else None  # it decides the placements
    content_params = spec_params(eff, board.baud, extract)
    n_cams = eff.cameras.count
    manifest: dict[str, Any] = {
        "layout_version": layout.LAYOUT_VERSION,
        "params": content_params,
        "record": cfg.as_dict(),
        "cameras": n_cams,
        "seed": seed,
        "plan": {
            "samples": len(plan) + (cfg.budget - len(plan) + cfg.random if adaptive else 0),
            "grid": plan.grid,
            "random": cfg.random,
            "plan_seed": plan.seed,
            "motors": plan.motors,
            "sha256": plan.sha256(),  # adaptive: of the first batch, the part known beforehand
            **({"kind": plan.kind, "budget": plan.budget} if plan.kind != "grid" else {}),
            **({"first_batch": first, "rounds": cfg.rounds} if adaptive else {}),
        },
    }
    manifest["spec_sha256"] = params_hash(manifest)

    def result(recorded: int, resumed: int, up_to_date: bool, retried: int = 0) -> RecordResult:
        return RecordResult(
            out,
            manifest["plan"]["samples"],
            recorded,
            resumed,
            up_to_date,
            time.monotonic() - t_start,
            out.stat().st_size,
            retried,
        )

    with claim(out, "record", needs=_MERGE_SPACE):
        grow = (
            (lambda p, data: next_plan(p, lo, hi, cfg.random, cfg.rounds, data))
            if adaptive
            else None
        )
        return _record(
            out,
            plan,
            manifest,
            cfg,
            eff,
            seed,
            force,
            quiet,
            faults,
            rig_factory,
            result,
            grow,
            params,
        )


def _record(
    out: Path,
    plan: Plan,
    manifest: dict[str, Any],
    cfg: RecordConfig,
    eff: Params,
    seed: int | None,
    force: bool,
    quiet: bool,
    faults: Faults | None,
    rig_factory: Callable[..., Rig],
    result: Callable[..., RecordResult],
    grow: Callable[[Plan, Callable[[int], Any]], Plan | None] | None,
    params: Params,
) -> RecordResult:
    """:func:`record` while holding ``out``; ``grow`` extends an adaptive plan once recorded."""
    parts = Parts(out)
    if out.exists() and not force:
        if read_spec_hash(out) == manifest["spec_sha256"]:
            if parts.exists():
                parts.remove()  # leftovers of a crash between the merge and the clean-up
            return result(0, 0, True)
        raise RecordingError(
            f"{out} exists and is not a finished recording of these parameters (other parameters, or damaged); "
            "raw recordings are immutable: "
            "choose another --out, or pass --force to replace it"
        )
    if force and parts.manifest() != json.loads(canonical_json(manifest)):
        parts.remove()  # an unfinished recording of these parameters resumes, even with --force
    done = parts.open(manifest)
    samples = manifest["plan"]["samples"]
    channels = manifest_channels(manifest)
    retried, recorded = 0, 0
    with progress_bar(quiet) as bar:
        try:
            rig_desc = _load_rig_description(parts)
            advance = (
                bar.task("recording", samples, done=len(done)) if len(done) < samples else None
            )
            rig: Rig | None = None
            try:
                while plan is not None:
                    todo = [k for k in range(len(plan)) if k not in done]
                    if todo and rig is None:
                        rig = rig_factory(eff, seed=seed, faults=faults)
                        rig_desc = _check_rig(parts, rig.description(), rig_desc)
                        if cfg.home:  # homing's looks are numbered after every sample's frames
                            _home(rig, parts, cfg, eff.rig.spec.markers, samples * cfg.frames)
                    if todo:
                        timeline = _timeline(plan, cfg, eff.board, eff.cameras.fps)
                        clock = _Clock(timeline, rig.virtual)
                    for k in todo:
                        parts.write(k, channels, _sample_messages(rig, plan, k, cfg, clock))
                        done.add(k)
                        recorded += 1
                        advance()
                    final, plan = (
                        plan,
                        _grown(plan, grow, parts, channels, manifest, rig_desc, params, done, bar),
                    )
            finally:
                if rig is not None:
                    retried = rig.board.retried
                    rig.close()
            plan = final
            if rig_desc is None or (cfg.home and _load_json(parts, HOME_FILE) is None):
                raise RecordingError(
                    f"{parts.folder} has every sample but no rig.json or {HOME_FILE}; "
                    "pass --force to record again"
                )
            merged = bar.task("merging", len(plan))
            merge(
                parts,
                len(plan),
                channels,
                _metadata(
                    {**manifest, "plan": {**manifest["plan"], "sha256": plan.sha256()}},
                    rig_desc,
                    _load_json(parts, HOME_FILE) if cfg.home else None,
                ),
                cfg.chunk_size,
                lambda k: merged(),
            )
        except (SoftIKError, OSError, KeyboardInterrupt) as e:
            kept = len(list(parts.folder.glob("sample-*.mcap")))
            parts.close()
            if isinstance(e, RecordingError):
                raise
            hint = f"{kept} of {samples} samples are kept in {parts.folder}; run the same command again to resume"
            if isinstance(e, KeyboardInterrupt):
                raise KeyboardInterrupt(hint) from e
            if isinstance(e, OSError):
                raise OutputError(
                    f"{os_error_line(out, e, out.exists(), _MERGE_SPACE)} [{hint}]"
                ) from e
            raise type(e)(f"{e} [{hint}]") from e
    parts.remove()
    return result(recorded, len(done) - recorded, False, retried)


def _grown(
    plan: Plan,
    grow: Callable[[Plan, Callable[[int], Any]], Plan | None] | None,
    parts: Parts,
    channels: list[tuple[str, str, str, str, bytes]],
    manifest: dict[str, Any],
    rig_desc: dict[str, Any] | None,
    params: Params,
    done: set[int],
    bar: Bar,
) -> Plan | None:
    """The plan's next step (None: complete), checked against segments already recorded for it.
    The camera data of the samples so far are extracted for the placement under a ``placing``
    task of ``bar``.

    Raises:
        RecordingError: A resumed segment was recorded at other positions than the plan now
            places there (the segments come from another placement).
    """
    if grow is None:
        return None
    from pipeline.record.design import design_data, recorded_alpha

    metadata = _metadata(manifest, rig_desc or {})
    nxt = grow(
        plan,
        lambda n: design_data(
            parts, n, channels, metadata, params, progress=bar.counter("placing", n)
        ),
    )
    if nxt is None:
        return None
    for k in range(len(plan), len(nxt)):
        if k in done and not np.array_equal(recorded_alpha(parts, k, channels), nxt.alpha[k]):
            raise RecordingError(
                f"{parts.path(k)} was recorded at {recorded_alpha(parts, k, channels).tolist()} steps, "
                f"but the adaptive plan places sample {k} at {nxt.alpha[k].tolist()}; "
                "pass --force to record it anew"
            )
    return nxt


def _load_json(parts: Parts, name: str) -> dict[str, Any] | None:
    path = parts.folder / name
    return json.loads(path.read_text()) if path.is_file() else None


def _load_rig_description(parts: Parts) -> dict[str, Any] | None:
    return _load_json(parts, "rig.json")


def _home(rig: Rig, parts: Parts, cfg: RecordConfig, markers: MarkerLayout, first: int) -> None:
    """Home the motors; store the taut points on the first run, check them on a resume.

    Args:
        markers: The robot's markers, which homing watches move.
        first: Frame number of homing's first look (after every sample's frames).
    """
    found = home(rig, cfg, [int(i) for i in markers.ids], markers.dictionary, first)
    before = _load_json(parts, HOME_FILE)
    check_rehomed(before, found, cfg.home_tolerance, str(parts.folder))
    if before is None:
        atomic_write_text(parts.folder / HOME_FILE, canonical_json(found.to_json()) + "\n")


def _check_rig(parts: Parts, now: dict[str, Any], before: dict[str, Any] | None) -> dict[str, Any]:
    """Store the rig description on the first run; later runs must find the same rig."""
    now = json.loads(canonical_json(now))
    if before is None:
        atomic_write_text(parts.folder / "rig.json", canonical_json(now) + "\n")
        return now
    if before != now:
        raise RecordingError(
            f"the rig differs from the one {parts.folder} was started with (cameras, serials or firmware); "
            "reconnect the same rig, or pass --force to start over"
        )
    return before
