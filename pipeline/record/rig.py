"""The rig a recording drives: a connected motor board, the cameras, and on the virtual rig the
simulated world between them.

On a real cube the motors move the robot and the cameras see it. On the virtual rig the same
host driver moves the virtual board's motors over a pseudo-terminal; before frames are captured
the simulated finger is solved at the motors' *physical* positions (what the board's motion
produced, not what was commanded, in the board's power-on steps, minus the instance's taut
points: the simulator counts from taut tendons) and handed to the virtual cameras, whose noise
is seeded by frame number, so frame n is the same whether or not the recording was resumed.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from pipeline.config.params import Params
from pipeline.config.rig_cameras import CameraConfig
from pipeline.errors import ConfigError
from pipeline.recording import layout
from pipeline.rig.board import BoardConfig, CubeBoard, Faults, SoftikBoard, VirtualBoard, open_board

__all__ = ["Rig", "open_rig", "check_rig_config", "refuse_playback"]


class Rig:
    """A connected learning cube.

    Args:
        board: A connected host driver.
        cameras: Objects with ``serial``, ``intrinsics``, ``depth_scale``, ``capture()`` and
            ``close()`` (virtual cameras also have ``set_finger_state`` and ``seek``).
        config: The board's configuration.
        virtual_board: The emulated board (virtual rig only).
        solve: The simulated robot: motor positions [steps] to a finger state (virtual rig only).
        show: Hands a finger state to the virtual cameras (virtual rig only).
    """

    def __init__(
        self,
        board: SoftikBoard | CubeBoard,
        cameras: Sequence[Any],
        config: BoardConfig,
        virtual_board: VirtualBoard | None = None,
        solve: Callable[[np.ndarray], Any] | None = None,
        show: Callable[[Any], None] | None = None,
    ) -> None:
        self.board = board
        self.cameras = list(cameras)
        self.config = config
        self.virtual_board = virtual_board
        self.solve = solve
        self.show = show

    @property
    def virtual(self) -> bool:
        """True on the virtual rig (timestamps then come from the simulation clock)."""
        return self.virtual_board is not None

    def observe(self, first_frame: int) -> None:
        """Make the cameras see the robot as it stands now; their next frame is ``first_frame``."""
        if self.virtual_board is not None and self.solve is not None and self.show is not None:
            self.show(self.solve(self.virtual_board.physical_positions()))
        for cam in self.cameras:
            if hasattr(cam, "seek"):
                cam.seek(first_frame)

    def description(self) -> dict[str, Any]:
        """What the metadata records about the rig (nothing that changes between runs)."""
        c = self.config
        info = self.board.info
        board: dict[str, Any] = {
            "protocol": c.protocol,
            "backend": c.backend,
            "firmware": list(info.firmware) if info else None,
        }
        if c.protocol == "learning-cube":
            board["cube_firmware"] = c.cube_firmware
        if c.backend == "port":
            board["port"] = c.port
        cams = []
        for i, cam in enumerate(self.cameras):
            intr = cam.intrinsics
            cams.append(
                {
                    "name": layout.camera_name(i),
                    "serial": str(cam.serial),
                    "depth_scale": float(cam.depth_scale),
                    "intrinsics": intr.to_dict() if hasattr(intr, "to_dict") else dict(vars(intr)),
                    "frame_id": layout.frame_id(i),
                    "topics": {
                        "color": layout.color_topic(i),
                        "depth": layout.depth_topic(i),
                        "camera_info": layout.info_topic(i),
                    },
                }
            )
        motors = {
            "count": c.n_motors,
            "min_steps": c.min_steps.tolist(),
            "max_steps": c.max_steps.tolist(),
            "max_speed": c.max_speed.tolist(),
            "acceleration": c.acceleration.tolist(),
        }
        return {"virtual": self.virtual, "board": board, "motors": motors, "cameras": cams}

    def close(self) -> None:
        """Close the board's port, the cameras and the virtual board."""
        try:
            self.board.close()
            for cam in self.cameras:
                cam.close()
        finally:
            if self.virtual_board is not None:
                self.virtual_board.close()


def _physics(finger: Any) -> Callable[[np.ndarray], Any]:
    """The finger's state at the board's physical positions [steps] (power-on counts), shape (P,).

    A tendon is slack until its motor passes the instance's taut point, so the simulator (which
    counts from taut tendons) is solved at ``positions - taut``. The board enforces the motor
    limits in its own counts, not the simulator: its limits are widened by the taut points.
    """
    from dataclasses import replace

    from pipeline.rig.finger import VirtualFinger

    taut = finger.ground_truth.taut_steps()  # (P,) power-on steps
    m = finger.motors
    room = int(np.max(np.abs(taut))) + (max(m.max_steps) - min(m.min_steps))
    wide = replace(
        m,
        min_steps=tuple(v - room for v in m.min_steps),
        max_steps=tuple(v + room for v in m.max_steps),
    )
    physical = VirtualFinger(finger.spec.with_(motors=wide), finger.solver, finger.ground_truth)
    return lambda positions: physical.solve(np.asarray(positions, dtype=np.int64) - taut)


def refuse_playback(cameras: CameraConfig) -> None:
    """Refuse RealSense recordings as cameras: their frames cannot follow the motors.

    Raises:
        ConfigError: ``[cameras.realsense] playback`` lists files.
    """
    if cameras.realsense is not None and cameras.realsense.playback:
        raise ConfigError(
            "[cameras.realsense] playback cannot be recorded: a recording's frames cannot follow "
            "the motors; remove playback to record with live cameras (softik rig snapshot replays files)"
        )


def check_rig_config(params: Params) -> BoardConfig:
    """Check the rig's configuration without connecting anything; returns the board's.

    Record calls this before it creates anything on disk, so a bad setting never leaves a
    parts folder behind.

    Raises:
        ConfigError: A bad ``[serial]`` or ``[cameras]`` setting, or backends that do not match.
    """
    config = params.board
    cam_backend = params.cameras.backend
    if (config.backend == "virtual") != (cam_backend == "virtual"):
        raise ConfigError(
            f"[serial] backend {config.backend!r} and [cameras] backend {cam_backend!r} do not match: "
            "the virtual cameras see the virtual board's finger, real cameras a real robot; make both virtual or both real"
        )
    return config


def open_rig(params: Params, seed: int | None = None, faults: Faults | None = None) -> Rig:
    """Connect the configured rig (virtual by default).

    Args:
        params: The parameters (``[serial]``, ``[cameras*]``, ``[rig.*]``), ``--cameras``
            already applied to ``[cameras] count``.
        seed: Rig instance: the robot's perturbation and the sensor noise; None: from params.
        faults: Faults to inject on the virtual board's line (tests).

    Raises:
        SerialError, CameraError, ConfigError: The board or a camera cannot be set up.
    """
    from pipeline.rig.camera_setup import load_cameras, show_finger
    from pipeline.rig.finger import load_finger

    refuse_playback(params.cameras)
    config = check_rig_config(params)
    virtual_board = None
    if config.backend == "virtual":
        line = params.virtual_line
        virtual_board = VirtualBoard(
            config.n_motors,
            protocol=config.protocol,
            max_speed=config.max_speed,
            acceleration=config.acceleration,
            time_scale=line.time_scale,
            boot_delay=line.boot_delay,
            faults=faults,
            cube_firmware=config.cube_firmware,
        )
        virtual_board.start()
    try:
        board = open_board(config, virtual_board.path if virtual_board else None)
    except BaseException:
        if virtual_board is not None:
            virtual_board.close()
        raise
    try:
        finger = load_finger(params.rig, seed=seed) if virtual_board else None
        cameras = load_cameras(params.cameras, seed=seed)
    except BaseException:
        board.close()
        if virtual_board is not None:
            virtual_board.close()
        raise
    return Rig(
        board,
        cameras,
        config,
        virtual_board,
        solve=_physics(finger) if finger is not None else None,
        show=lambda state: show_finger(cameras, state),
    )
