"""The learning cube: the robot (virtual finger), its cameras and its motor board."""

from pipeline.rig.state import FingerState, MarkerPose

__all__ = ["FingerState", "MarkerPose"]
