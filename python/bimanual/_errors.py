"""Exception types of bimanual.

Every error bimanual raises is a :class:`BimanualError`; each also subclasses the built-in
exception a Python user would reach for (``ValueError`` for bad values, ``TypeError`` for
wrong types, ``RuntimeError`` for a simulation that fails, ``OSError`` for files), so
``except ValueError`` keeps working.
"""

from __future__ import annotations

__all__ = [
    "BimanualError",
    "ModelError",
    "ArgumentError",
    "ShapeError",
    "NonFiniteError",
    "LimitError",
    "ArgumentTypeError",
    "IkError",
    "ScenarioError",
    "SimulationError",
    "LogError",
    "LogExistsError",
    "OutOfMemoryError",
]


class BimanualError(Exception):
    """Base class of every bimanual error."""


class ModelError(BimanualError, ValueError):
    """A robot description (URDF, D-H table, arm selection) is invalid; the message names the
    element."""


class ArgumentError(BimanualError, ValueError):
    """An argument has a wrong value; the message names the argument."""


class ShapeError(ArgumentError):
    """An array argument has the wrong shape or length."""


class NonFiniteError(ArgumentError):
    """An argument contains NaN or infinity."""


class LimitError(ArgumentError):
    """A joint value lies outside its limits.

    Attributes: ``joint`` (name), ``value_rad``, ``lower_rad``, ``upper_rad``.
    """

    joint: str
    value_rad: float
    lower_rad: float
    upper_rad: float


class ArgumentTypeError(BimanualError, TypeError):
    """An argument has the wrong type (e.g. text where numbers are expected)."""


class IkError(BimanualError, ValueError):
    """Inverse kinematics did not reach the target within tolerance.

    Attributes: ``residual_m`` and ``residual_rad`` (best residual found), ``iterations``.
    """

    residual_m: float
    residual_rad: float
    iterations: int


class ScenarioError(BimanualError, ValueError):
    """A scenario file or name is invalid; the message names the key."""


class SimulationError(BimanualError, RuntimeError):
    """A run failed: diverged, lost the payload, or exceeded a health threshold.

    Attributes: ``time_s`` (when, s; None for a run refused before it starts) and ``arm`` (the
    arm whose joints, hand or controller failed, or None: the payload, the closed chain, or
    before the run). A health violation also carries ``quantity`` (e.g. ``"tracking_error_m"``,
    ``"residual_rad"``), ``value`` and ``threshold`` (SI units). ``log_path`` says where the
    log went, if one was being written.
    """

    time_s: float | None = None
    arm: str | None = None


class LogError(BimanualError, OSError):
    """An MCAP log could not be written or read."""


class LogExistsError(LogError, FileExistsError):
    """The log file exists and ``overwrite`` was not given."""


class OutOfMemoryError(BimanualError, MemoryError):
    """Memory for what was asked (a batch, a long run's record) could not be reserved."""
