"""The numpy-only IK runtime: load a bundle, predict shapes, solve inverse kinematics.

Importing this package loads numpy and the standard library, nothing else.
"""

__all__: list[str] = []
