"""The learning cube: the robot (virtual finger), its cameras and its motor board."""

from pipeline.rig.finger import GroundTruth, VirtualFinger, load_finger
from pipeline.rig.markers import MarkerLayout
from pipeline.rig.motors import MotorSpec
from pipeline.rig.spec import FingerSpec, SolverSettings
from pipeline.rig.state import FingerState, MarkerPose

__all__ = [
    "FingerSpec",
    "FingerState",
    "GroundTruth",
    "MarkerLayout",
    "MarkerPose",
    "MotorSpec",
    "SolverSettings",
    "VirtualFinger",
    "load_finger",
]
