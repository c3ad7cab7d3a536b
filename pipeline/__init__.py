"""softik: data-driven inverse kinematics for soft robots.

The package is a pipeline of stages (record, extract, fit, validate, export) over a learning
cube, real or virtual. Importing ``pipeline`` loads nothing heavy, so that
``pipeline.runtime`` stays numpy-only.
"""

from pipeline.errors import SoftIKError

__all__ = ["SoftIKError", "__version__"]

__version__ = "0.1.0"
