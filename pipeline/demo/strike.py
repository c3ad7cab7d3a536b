"""The ball task on the virtual rig: see a ball, solve tip IK toward it, drive the motors, measure.

Per ball (``softik demo strike``):

1. **Place.** A random whole-step command inside the bundle's motor box gives a point p the
   tip marker (the bundle's tip, its last marker) really reaches; the ball is put one radius
   beyond it, along the direction the tip moved from its rest position, so its surface touches
   p and it does not overlap the finger at rest (such draws are redrawn). This is the world
   acting, so it uses the simulator.
2. **See.** The finger rests at α = 0; one frame per camera is captured with the ball in view,
   and :func:`~pipeline.demo.ball.detect_ball` finds its centre ĉ in the cube frame with the
   camera poses estimated from the reference markers at the start of the episode
   (:mod:`pipeline.demo.cameras`, extract's registration). Nothing here reads the simulator.
3. **Solve.** The tip goal is the point of the ball's surface facing the tip: ĉ − r u, u the
   unit vector from the bundle's predicted rest tip to ĉ; ``IKBundle.solve_tip`` gives whole
   steps. Higher-order bundles are solved with the ``"best"`` region policy: the selector tree
   is grown on whole shapes and is no guide for a tip-only goal.
4. **Strike.** The command goes to the virtual motor board over its serial line, exactly as a
   controller would send it; the board reports the settled positions.
5. **Measure.** The simulator at the board's physical positions (slack included) gives the tip marker's true
   position; the miss is its distance to the ball's surface, | ‖tip − c‖ − r |, and a hit is a
   miss of at most ``hit_mm``.

Before the first ball the motors are homed from the images as ``record`` homes them
(:mod:`pipeline.record.homing`, ``[record] home``), so the bundle's commands count from the
same taut points its recording did.

Every ball's frames, detection, commands and result are written to one MCAP episode
(:mod:`pipeline.demo.episode`).

The demo is built and measured for the two-tendon finger of params.toml (:data:`STRIKE_MOTORS`):
its tip is the bundle's last marker and its ball placement was tuned on that finger's planar
reach. Another robot (the three-tendon finger of params-three.toml) is refused in one line.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline._io import sha256_file
from pipeline._progress import progress_bar
from pipeline.config.keys import default
from pipeline.config.params import Params
from pipeline.errors import CameraError, ConfigError
from pipeline.evaluate.targets import check_bundle_matches

__all__ = [
    "STRIKE_MOTORS",
    "StrikeConfig",
    "Strike",
    "StrikeRun",
    "place_ball",
    "run_strikes",
]

STRIKE_MOTORS = 2
"""The number of motors (tendons) of the one robot the demo supports."""
HOMING_FRAMES = 1_000_000  # frame number of homing's first look (the episode's frames count from 0)


@dataclass(frozen=True)
class StrikeConfig:
    """The ``[demo.strike]`` table.

    Attributes:
        radius: Ball radius [m].
        color: Ball albedo, linear RGB in [0, 255] (the finger is orange; the ball must differ).
        seed: Seed of the ball placements.
        hit_mm: A strike hits when the tip ends within this distance of the ball's surface [mm].
        clearance: Smallest gap between the ball and the finger at rest [m].
        chroma_tolerance: Colour segmentation tolerance (see :class:`~pipeline.demo.ball.BallLook`).
    """

    radius: float = default("demo.strike", "radius")
    color: tuple[float, float, float] = default("demo.strike", "color")
    seed: int = default("demo.strike", "seed")
    hit_mm: float = default("demo.strike", "hit_mm")
    clearance: float = default("demo.strike", "clearance")
    chroma_tolerance: float = default("demo.strike", "chroma_tolerance")

    def __post_init__(self) -> None:
        object.__setattr__(self, "color", tuple(float(v) for v in self.color))
        if not (self.radius > 0 and self.hit_mm > 0 and self.clearance >= 0):
            raise ConfigError(
                f"[demo.strike] radius and hit_mm must be > 0 and clearance >= 0; got {self.radius}, {self.hit_mm}, {self.clearance}"
            )


@dataclass(frozen=True, eq=False)
class Strike:
    """One ball.

    Attributes:
        ball: Ball number.
        center: True ball centre [m], shape (3,).
        detected: Detected centre [m], shape (3,); NaN when the ball was not found.
        goal: Tip goal [m], shape (3,); NaN when not found.
        alpha: Command sent [steps], shape (P,) (home when not found).
        tip: Tip marker reached [m], shape (3,).
        miss_mm: Tip to ball surface [mm].
        hit: miss_mm <= hit_mm.
    """

    ball: int
    center: np.ndarray
    detected: np.ndarray
    goal: np.ndarray
    alpha: np.ndarray
    tip: np.ndarray
    miss_mm: float
    hit: bool

    @property
    def detection_error_mm(self) -> float:
        """Distance between the detected and the true centre [mm]."""
        return float(np.linalg.norm(self.detected - self.center) * 1e3)


@dataclass(frozen=True, eq=False)
class StrikeRun:
    """An episode of strikes.

    Attributes:
        strikes: One per ball.
        out: The MCAP episode written.
        hit_mm: The hit threshold [mm].
        home: The taut points homing found, in the board's power-on steps, shape (P,)
            (``()`` when ``[record] home`` is off): every command counted from them.
    """

    strikes: tuple[Strike, ...]
    out: Path
    hit_mm: float
    home: tuple[int, ...] = ()

    @property
    def success_rate(self) -> float:
        """Fraction of balls hit."""
        return float(np.mean([s.hit for s in self.strikes]))

    def summary(self) -> dict[str, float]:
        """Hits, success rate, miss and detection error statistics [mm]."""
        miss = np.array([s.miss_mm for s in self.strikes])
        det = np.array([s.detection_error_mm for s in self.strikes])
        det = det[np.isfinite(det)]
        return {
            "balls": len(self.strikes),
            "hits": int(sum(s.hit for s in self.strikes)),
            "success_rate": self.success_rate,
            "miss_median_mm": float(np.median(miss)),
            "miss_max_mm": float(miss.max()),
            "detection_median_mm": float(np.median(det)) if det.size else float("nan"),
            "detection_max_mm": float(det.max()) if det.size else float("nan"),
        }


def place_ball(
    finger: Any,
    tip_id: int,
    box: tuple[np.ndarray, np.ndarray],
    rng: np.random.Generator,
    config: StrikeConfig,
) -> np.ndarray:
    """A ball centre [m] whose surface touches a point the tip marker reaches (see the module docstring)."""
    rest = finger.solve(np.zeros(len(box[0])))
    p0, body = rest.marker(tip_id).center, rest.positions
    lo, hi = np.ceil(box[0]).astype(np.int64), np.floor(box[1]).astype(np.int64)
    reach = config.radius + float(rest.radius.max()) + config.clearance
    for _ in range(1000):
        p = finger.solve(rng.integers(lo, hi + 1)).marker(tip_id).center
        d = p - p0
        if np.linalg.norm(d) < 1e-6:
            continue
        c = p + config.radius * d / np.linalg.norm(d)
        markers = np.stack([m.center for m in rest.markers])
        if np.min(np.linalg.norm(np.concatenate([body, markers]) - c, axis=1)) >= reach:
            return c
    raise ConfigError(
        "could not place a ball clear of the resting finger in 1000 draws; lower [demo.strike] radius or clearance"
    )


def run_strikes(
    bundle_path: str | os.PathLike[str],
    out: str | os.PathLike[str],
    params: Params,
    balls: int = 1,
    *,
    seed: int | None = None,
    quiet: bool = True,
) -> StrikeRun:
    """Strike ``balls`` balls with the bundle on the virtual rig; write the episode to ``out``.

    Args:
        bundle_path: The IK bundle.
        out: The MCAP episode to write.
        params: The parameters (``[rig.*]``, ``[cameras*]``, ``[serial]``, ``[record]``,
            ``[extract*]``, ``[demo.strike]``).
        balls: Number of balls.
        seed: Override ``[demo.strike] seed``.
        quiet: No progress bar.

    Raises:
        BundleError: Missing or tampered bundle, or one of another robot.
        ConfigError: Not the virtual rig, or bad ``[demo.strike]``.
        SerialError: The motor board failed.
    """
    from pipeline.demo.ball import BallLook, detect_ball
    from pipeline.demo.cameras import register_cameras
    from pipeline.demo.episode import BALL_TOPIC, STRIKE_TOPIC, Episode
    from pipeline.record.rig import open_rig
    from pipeline.rig.finger import load_finger
    from pipeline.rig.scene import Ball
    from pipeline.runtime.bundle import IKBundle

    if balls < 1:
        raise ConfigError(f"--balls must be >= 1; got {balls}")
    config = params.strike_config(seed=seed)
    finger = load_finger(params.rig)
    if finger.motors.count != STRIKE_MOTORS:
        raise ConfigError(
            f"softik demo strike drives the two-tendon finger (P = {STRIKE_MOTORS}) only; these params "
            f"describe a robot with P = {finger.motors.count} motors: run it with params.toml and its bundle"
        )
    # tip goals leave most of the shape out: the selector tree, grown on whole shapes, is no guide
    bundle = IKBundle.load(bundle_path, policy="best")
    ids = [int(i) for i in bundle.marker_ids]
    check_bundle_matches(finger, ids, bundle.manifest, str(bundle_path))
    tip_id = ids[-1]
    look = BallLook(
        radius=config.radius, color=config.color, chroma_tolerance=config.chroma_tolerance
    )
    rng = np.random.default_rng(config.seed)
    box = (bundle.lower, bundle.upper)
    rig = open_rig(params)
    try:
        if not rig.virtual:
            raise ConfigError(
                "softik demo strike places a virtual ball: it needs the virtual rig ([serial] and [cameras] backend = 'virtual')"
            )
        scenes = {id(c.scene): c.scene for c in rig.cameras}.values()
        cfg = params.record_config()
        episode = Episode(len(rig.cameras), cfg.color_format, cfg.jpeg_quality)
        homed: tuple[int, ...] = ()
        if cfg.home:  # as record does: every command then counts from home
            from pipeline.record.homing import home as home_motors

            marks = finger.spec.markers
            homing = home_motors(rig, cfg, list(marks.ids), marks.dictionary, HOMING_FRAMES)
            homed = tuple(int(v) for v in homing.offsets)
        home = np.zeros(bundle.n_motors)
        frame_no = 0

        def capture(t_ns: int) -> list[Any]:
            nonlocal frame_no
            rig.observe(frame_no)
            frame_no += 1
            frames = [c.capture() for c in rig.cameras]
            episode.frames(t_ns, frames)
            return frames

        def move(t_ns: int, k: int, alpha: np.ndarray) -> np.ndarray:
            rig.board.move_to(alpha)
            positions = rig.board.wait_settled()
            episode.command(t_ns, k, alpha, positions)
            return positions

        move(0, -1, home)
        poses = register_cameras([[f] for f in capture(1)], params)
        rest_tip = bundle.predict(home)[-3:]
        strikes = []
        with progress_bar(quiet) as bar:
            step = bar.task("balls", balls)
            for k in range(balls):
                center = place_ball(finger, tip_id, box, rng, config)
                move(Episode.time(k + 1, 0), k, home)
                for scene in scenes:
                    scene.set_ball(Ball(center, config.radius, config.color))
                frames = capture(Episode.time(k + 1, 1))
                nan = np.full(3, np.nan)
                try:
                    det = detect_ball(frames, poses, look)
                    found = det.center
                    episode.event(
                        BALL_TOPIC,
                        Episode.time(k + 1, 2),
                        {
                            "ball": k,
                            "center": found.tolist(),
                            "rms_mm": det.rms_mm,
                            "pixels": np.nan_to_num(det.pixels, nan=-1.0).tolist(),
                        },
                    )
                    u = (found - rest_tip) / np.linalg.norm(found - rest_tip)
                    goal = found - config.radius * u
                    alpha = bundle.solve_tip(goal, round_steps=True).alpha
                except CameraError:
                    found, goal, alpha = nan, nan, home
                positions = move(Episode.time(k + 1, 3), k, alpha)
                capture(Episode.time(k + 1, 4))
                tip = rig.solve(rig.virtual_board.physical_positions()).marker(tip_id).center
                miss = abs(float(np.linalg.norm(tip - center)) - config.radius) * 1e3
                hit = bool(np.isfinite(found).all() and miss <= config.hit_mm)
                strikes.append(
                    Strike(
                        k, center, found, goal, np.asarray(positions, dtype=float), tip, miss, hit
                    )
                )
                episode.event(STRIKE_TOPIC, Episode.time(k + 1, 5), {
                    "ball": k, "goal": np.nan_to_num(goal).tolist(), "alpha": [int(v) for v in positions],
                    "tip": tip.tolist(), "ball_center": center.tolist(), "miss_mm": miss, "hit": hit,
                })  # fmt: skip
                for scene in scenes:
                    scene.set_ball(None)
                step()
        run = StrikeRun(tuple(strikes), Path(out), config.hit_mm, homed)
        episode.write(out, {
            "config": asdict(config), "balls": balls, "bundle": Path(bundle_path).name,
            "bundle_sha256": sha256_file(bundle_path), "summary": run.summary(),
            "robot_seed": finger.ground_truth.seed, "cameras": len(rig.cameras),
            "home": list(homed),
        })  # fmt: skip
        return run
    finally:
        rig.close()
