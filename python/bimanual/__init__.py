"""bimanual: coordinated dual-arm manipulation.

Two arms grasp one payload and form a closed kinematic chain. The payload's desired motion is
resolved into each hand's desired pose, velocity or acceleration, and each arm follows by
inverse kinematics at position (RMPC), velocity (RMRC) or acceleration (RMAC) level.

Units are SI throughout (m, rad, s, N, N·m); poses are 4x4 homogeneous transforms
``a_from_b`` (a point in b maps to a); Jacobians are 6 x n, linear rows over angular rows.

>>> import numpy as np, bimanual
>>> robot = bimanual.Robot.humanoid()
>>> left = robot.arm("left")
>>> T = left.fk(np.zeros(7))          # torso_from_left_tool, 4x4
>>> J = left.jacobian(np.zeros(7))    # (6, 7), torso frame, at the tool origin
"""

from __future__ import annotations

from . import assets, layout, logs
from ._core import (
    Arm,
    ArmController,
    Command,
    Controller,
    ControllerLog,
    Grasp,
    IkResult,
    PayloadTrajectory,
    Robot,
    Scenario,
    __version__,
    payload_wrench,
)
from ._run import ArmTrace, RunResult, Summary, run, scenarios
from ._sweep import Choice, LogUniform, Normal, SweepResult, Uniform, load_study, plot_sweep, sweep
from ._errors import (
    ArgumentError,
    ArgumentTypeError,
    BimanualError,
    IkError,
    LimitError,
    LogError,
    LogExistsError,
    ModelError,
    NonFiniteError,
    OutOfMemoryError,
    ScenarioError,
    ShapeError,
    SimulationError,
)

__all__ = [
    "Arm",
    "IkResult",
    "Robot",
    "Scenario",
    "Controller",
    "Command",
    "ControllerLog",
    "ArmController",
    "Grasp",
    "PayloadTrajectory",
    "payload_wrench",
    "run",
    "scenarios",
    "RunResult",
    "ArmTrace",
    "Summary",
    "sweep",
    "SweepResult",
    "Uniform",
    "LogUniform",
    "Normal",
    "Choice",
    "load_study",
    "plot_sweep",
    "assets",
    "layout",
    "logs",
    "__version__",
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
