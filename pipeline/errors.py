"""The exceptions softik raises.

Every failure that a user can cause or fix is a subclass of :class:`SoftIKError`, so callers
catch one type. Each message says what was wrong and what would be right; the CLI prints it as
one line on stderr and exits with code 1. Third-party errors are wrapped where they enter our
code (``raise ... from e``).

This module imports nothing outside the standard library: the numpy-only runtime uses it.
"""

from __future__ import annotations

__all__ = [
    "SoftIKError",
    "ConfigError",
    "SimulationError",
    "NonConvergenceError",
    "CameraError",
    "SerialError",
    "BoardTimeoutError",
    "ProtocolError",
    "MotorLimitError",
    "RecordingError",
    "ExtractError",
    "TableError",
    "FitError",
    "IKError",
    "BadGoalError",
    "BundleError",
    "CSolverError",
    "ClusterError",
    "OutputError",
]


class SoftIKError(Exception):
    """Root of every error softik raises on purpose."""


class ConfigError(SoftIKError):
    """A parameter in ``params.toml`` or on the command line is missing, malformed or out of range."""


class SimulationError(SoftIKError):
    """The virtual finger could not be simulated."""


class NonConvergenceError(SimulationError):
    """The static boundary-value problem did not converge.

    Attributes:
        alpha: The motor positions that were requested [steps], shape (P,).
        residual: The norm of the boundary residual when the solver stopped.
    """

    def __init__(self, message: str, alpha: object = None, residual: float = float("nan")):
        super().__init__(message)
        self.alpha = alpha
        self.residual = residual


class CameraError(SoftIKError):
    """A camera (virtual or RealSense) is misconfigured or failed to deliver a frame."""


class SerialError(SoftIKError):
    """The motor board on the serial line misbehaved."""


class BoardTimeoutError(SerialError):
    """The motor board did not answer in time (dead board, unplugged cable, wrong port)."""


class ProtocolError(SerialError):
    """The motor board answered something the protocol does not allow."""


class MotorLimitError(SoftIKError):
    """A motor position lies outside the configured limits; nothing was sent to the motors."""


class RecordingError(SoftIKError):
    """An MCAP recording is missing, unreadable, incomplete or inconsistent with the plan."""


class ExtractError(SoftIKError):
    """Shape vectors could not be extracted from a recording."""


class TableError(SoftIKError):
    """A shape table (Parquet or CSV) is malformed."""


class FitError(SoftIKError):
    """A model could not be fitted (too few samples, unknown partition, no observed markers)."""


class IKError(SoftIKError):
    """An inverse-kinematics problem could not be built or solved."""


class BadGoalError(IKError):
    """An IK goal has the wrong length, or holds no finite values, or infinite ones."""


class BundleError(SoftIKError):
    """An IK bundle or model artifact is tampered, truncated, of an unknown version, or unsafe."""


class CSolverError(SoftIKError):
    """The C solver of a bundle could not be generated, written or built (no compiler, wrong bundle)."""


class ClusterError(SoftIKError):
    """The Dask cluster could not be reached or a task failed on a worker."""


class OutputError(SoftIKError):
    """An output was not written: it would replace a file the stage does not own, another run
    is writing it, or the disk refused (full, read-only, a folder in the way)."""
