"""Demonstrations on the virtual rig: the ball-striking task (``softik demo strike``).

The controller side (registration, ball detection, tip IK, motor commands) sees only camera
frames, the rig's build facts and the bundle; the simulator places the ball and measures the
miss.
"""

from pipeline.demo.ball import BallDetection, BallLook, detect_ball, segment_ball
from pipeline.demo.cameras import register_cameras
from pipeline.demo.strike import Strike, StrikeConfig, StrikeRun, run_strikes

__all__ = [
    "BallDetection",
    "BallLook",
    "Strike",
    "StrikeConfig",
    "StrikeRun",
    "detect_ball",
    "register_cameras",
    "run_strikes",
    "segment_ball",
]
