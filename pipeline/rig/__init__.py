"""The learning cube: the robot (virtual finger), its cameras and its motor board."""

from pipeline.rig.camera import Camera, Intrinsics, RGBDFrame
from pipeline.rig.camera_setup import load_cameras, load_reference_markers, show_finger
from pipeline.rig.finger import GroundTruth, VirtualFinger, load_finger
from pipeline.rig.markers import MarkerLayout
from pipeline.rig.motors import MotorSpec
from pipeline.rig.scene import Scene, aruco_detector
from pipeline.rig.spec import FingerSpec, SolverSettings
from pipeline.rig.state import FingerState, MarkerPose
from pipeline.rig.virtual_camera import CameraPose, VirtualCamera

__all__ = [
    "Camera",
    "CameraPose",
    "FingerSpec",
    "FingerState",
    "GroundTruth",
    "Intrinsics",
    "MarkerLayout",
    "MarkerPose",
    "MotorSpec",
    "RGBDFrame",
    "Scene",
    "SolverSettings",
    "VirtualCamera",
    "VirtualFinger",
    "aruco_detector",
    "load_cameras",
    "load_finger",
    "load_reference_markers",
    "show_finger",
]
