"""Type stubs of the Rust extension module ``bimanual._core``."""

from os import PathLike
from typing import Any, Final, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

__version__: Final[str]
#: The IK settings' defaults (``tol``, ``max_iters``, ``restarts``, ``seed``), from Rust.
IK_DEFAULTS: Final[dict[str, float | int]]

FloatArray = NDArray[np.float64]

class IkResult:
    """Result of :meth:`Arm.ik_result`."""

    @property
    def q(self) -> FloatArray:
        """Joint angles (rad), shape (n,)."""
    @property
    def residual_m(self) -> float: ...
    @property
    def residual_rad(self) -> float: ...
    @property
    def iterations(self) -> int: ...
    @property
    def restarts(self) -> int: ...

class Arm:
    """A serial arm: revolute joints from a base frame to a tool frame (m, rad)."""

    @staticmethod
    def from_dh(
        rows: ArrayLike,
        *,
        base: ArrayLike | None = None,
        tool: ArrayLike | None = None,
        limits: ArrayLike | None = None,
        convention: str = "standard",
        joint_names: list[str] | None = None,
    ) -> Arm: ...
    @property
    def dof(self) -> int: ...
    @property
    def name(self) -> str | None: ...
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def limits(self) -> FloatArray:
        """(n, 2) [lower, upper] in rad."""
    @property
    def velocity_limits(self) -> FloatArray: ...
    @property
    def effort_limits(self) -> FloatArray: ...
    @property
    def base_frame(self) -> str: ...
    @property
    def tool_frame(self) -> str: ...
    @property
    def fixed_frames(self) -> list[str]:
        """Every named frame rigidly attached to one of the arm's links: each link's own frame, the
        fixed children of the URDF (a sensor, a camera) and the arm's base and tool frames
        (``base_frame``, ``tool_frame``); the names ``frame_pose`` and ``frame_jacobian`` take."""
    def fk(self, q: ArrayLike) -> FloatArray:
        """``base_from_tool``, 4x4."""
    def frames(self, q: ArrayLike) -> FloatArray:
        """Link frames in the base frame, (n, 4, 4)."""
    def frame_pose(self, name: str, q: ArrayLike) -> FloatArray: ...
    def frame_jacobian(self, name: str, q: ArrayLike) -> FloatArray:
        """(6, n) Jacobian of a frame fixed to the arm, base axes, at that frame's origin."""
    def jacobian(self, q: ArrayLike, *, frame: str = "base") -> FloatArray:
        """(6, n), linear over angular rows, reference point at the tool origin."""
    def jacobian_dot(self, q: ArrayLike, qd: ArrayLike, *, frame: str = "base") -> FloatArray: ...
    def bias_acceleration(self, q: ArrayLike, qd: ArrayLike) -> FloatArray:
        """``J̇ q̇``, (6,)."""
    def twist(self, q: ArrayLike, qd: ArrayLike) -> FloatArray:
        """``J q̇``, (6,)."""
    def manipulability(self, q: ArrayLike) -> float: ...
    def singular_values(self, q: ArrayLike) -> FloatArray: ...
    def ik(
        self,
        pose: ArrayLike,
        q0: ArrayLike,
        *,
        tol: float = 1e-10,
        rot_tol: float | None = None,
        max_iters: int = 100,
        restarts: int = 20,
        seed: int = 0x5EED1C0D,
    ) -> FloatArray: ...
    def ik_result(
        self,
        pose: ArrayLike,
        q0: ArrayLike,
        *,
        tol: float = 1e-10,
        rot_tol: float | None = None,
        max_iters: int = 100,
        restarts: int = 20,
        seed: int = 0x5EED1C0D,
    ) -> IkResult: ...
    def fk_batch(self, Q: ArrayLike) -> FloatArray:
        """(N, 4, 4)."""
    def jacobian_batch(self, Q: ArrayLike, *, frame: str = "base") -> FloatArray:
        """(N, 6, n)."""

class Robot:
    """Named arms sharing one base frame."""

    @staticmethod
    def humanoid() -> Robot: ...
    @staticmethod
    def from_urdf(
        path: str | PathLike[str],
        *,
        arms: dict[str, tuple[str, str]],
        tip_from_tool: dict[str, ArrayLike] | None = None,
        locked: dict[str, float] | None = None,
        limits: dict[str, tuple[float, float]] | None = None,
    ) -> Robot: ...
    @staticmethod
    def from_urdf_string(
        text: str,
        *,
        arms: dict[str, tuple[str, str]],
        tip_from_tool: dict[str, ArrayLike] | None = None,
        locked: dict[str, float] | None = None,
        limits: dict[str, tuple[float, float]] | None = None,
    ) -> Robot: ...
    def arm(self, name: str) -> Arm: ...
    def __getitem__(self, key: str) -> Arm: ...
    @property
    def notes(self) -> list[str]:
        """What loading changed in the model (joints locked because they ride on an arm)."""
    @property
    def arm_names(self) -> list[str]: ...
    @property
    def name(self) -> str: ...
    @property
    def root_frame(self) -> str: ...
    @property
    def urdf(self) -> str | None: ...

class Scenario:
    """Payload, desired motion, grasp, initial posture and control settings of a run."""

    @staticmethod
    def load(name_or_path: str | PathLike[str]) -> Scenario: ...
    @staticmethod
    def from_string(text: str, *, source: str = "<string>") -> Scenario: ...
    @staticmethod
    def builtin_names() -> list[str]: ...
    @property
    def name(self) -> str: ...
    @property
    def description(self) -> str: ...
    @property
    def source(self) -> str:
        """The file path, built-in name or ``from_string`` source that errors name."""
    @property
    def text(self) -> str: ...
    @property
    def default_level(self) -> str | None: ...
    @property
    def duration_s(self) -> float: ...
    @property
    def control_rate_hz(self) -> float: ...
    @property
    def orientation(self) -> str: ...
    @property
    def start_pose(self) -> FloatArray: ...
    @property
    def end_pose(self) -> FloatArray: ...
    @property
    def payload(self) -> dict[str, Any]: ...
    @property
    def simulation(self) -> dict[str, Any]:
        """The file's ``[simulation]`` settings (``gravity_m_s2``, ``substeps``, ...), None where absent."""
    @property
    def grasp_frames(self) -> FloatArray | None:
        """``payload_from_hand`` of the left and right grasps, (2, 4, 4); None for ``from_hands``."""
    @property
    def grasp_kind(self) -> str:
        """``"side_faces"``, ``"from_hands"`` or ``"given"``."""
    @property
    def arms(self) -> tuple[str, str] | None:
        """Arms holding the payload's left and right side, or None (``"left"``, ``"right"``)."""
    def sample(self, t_s: ArrayLike) -> dict[str, FloatArray]: ...
    @property
    def trajectory(self) -> PayloadTrajectory:
        """The payload's desired motion as a :class:`PayloadTrajectory`."""
    @staticmethod
    def from_hands(
        robot: Robot,
        q: dict[str, ArrayLike],
        *,
        times_s: ArrayLike,
        poses: ArrayLike,
        size_m: ArrayLike,
        mass_kg: float,
        inertia_kg_m2: ArrayLike,
        arms: tuple[str, str] | None = None,
        name: str = "from-hands",
        hold_s: float = 0.0,
        control_rate_hz: float = 1000.0,
        urdf: str | PathLike[str] | None = None,
    ) -> Scenario:
        """A scenario gripping the payload where ``robot``'s hands are at ``q``, moving through ``poses``."""
    def to_toml(self) -> str: ...
    def with_values(self, values: dict[str, Any]) -> Scenario:
        """This scenario with keys set by their dotted names (``{"payload.mass_kg": 5.0}``), validated."""
    def check(self, robot: Robot | None = None, *, arms: tuple[str, str] | None = None) -> dict[str, Any]:
        """IK along both hands' paths: per-arm joint margin, σ_min and first unreachable time."""

class Command:
    """What one :meth:`Controller.step` commands for the coming control period."""

    @property
    def t_s(self) -> float: ...
    @property
    def arm_names(self) -> list[str]: ...
    @property
    def q(self) -> FloatArray:
        """(2, n) joint angles (rad) for the END of the period, ``t_s + period_s``; both arms must have n joints."""
    @property
    def qd(self) -> FloatArray:
        """(2, n) joint rates (rad/s): RMRC holds it over the period, RMAC and RMPC give it at the end."""
    @property
    def qdd(self) -> FloatArray:
        """(2, n) joint accelerations (rad/s²) over the period."""
    def arm(self, name: str) -> dict[str, Any]:
        """One arm's ``q``, ``qd``, ``qdd``, ``sigma_min``, ``damping``, saturation flags and
        ``slowdown`` (the speed limits' factor, both arms alike),
        ``measured_outside_limits``, ``measured_over_speed_limit``, the resolved hand target at ``t_s`` (``target_pose``,
        ``target_twist``, ``target_accel``) and ``pose_error`` [Δp; Δθ] (m, rad) against it."""

class Controller:
    """The coordinated dual-arm controller, stepped from your own loop."""

    def __init__(
        self,
        scenario: Scenario | str | PathLike[str],
        *,
        robot: Robot | None = None,
        level: str | None = None,
        arms: tuple[str, str] | None = None,
        feedback: str | None = None,
        control_rate_hz: float | None = None,
        health: Mapping[str, float] | None = None,
        control: Mapping[str, Any] | None = None,
    ) -> None: ...
    @property
    def arm_names(self) -> list[str]: ...
    @property
    def dofs(self) -> tuple[int, int]: ...
    @property
    def level(self) -> str: ...
    @property
    def period_s(self) -> float: ...
    @property
    def initial_q(self) -> dict[str, FloatArray]: ...
    @property
    def scenario(self) -> Scenario: ...
    @property
    def trajectory(self) -> PayloadTrajectory: ...
    @property
    def grasp(self) -> FloatArray:
        """(2, 4, 4) ``payload_from_hand``; ``Grasp(controller.grasp)`` for the grasp functions."""
    def reset(
        self,
        q: ArrayLike | dict[str, ArrayLike],
        qd: ArrayLike | dict[str, ArrayLike] | None = None,
        t_s: float = 0.0,
        *,
        regrasp: bool = False,
        payload_pose: ArrayLike | None = None,
    ) -> None: ...
    def step(
        self,
        t_s: float,
        q: ArrayLike | dict[str, ArrayLike] | None = None,
        qd: ArrayLike | dict[str, ArrayLike] | None = None,
        *,
        payload_pose: ArrayLike | None = None,
        payload_twist: ArrayLike | None = None,
        payload_accel: ArrayLike | None = None,
    ) -> Command: ...
    def open_log(
        self,
        path: str | PathLike[str] | None = None,
        *,
        overwrite: bool = False,
        tf_rate_hz: float | None = None,
        log_rate_hz: Mapping[str, float | None] | None = None,
        live: bool = False,
        live_host: str | None = None,
        live_port: int | None = None,
        compression: str = "zstd",
    ) -> ControllerLog:
        """An MCAP log of this loop (the file ``run(log=...)`` writes) and/or a live view of it
        (``live=True``); open it after :meth:`reset`. ``compression``: the file's chunk
        compression, ``"zstd"``, ``"lz4"`` or ``"none"``. ``log_rate_hz`` and ``tf_rate_hz``
        keep every round(control rate / rate)-th write, so they assume one write per control
        period (:attr:`period_s`); the defaults are :func:`bimanual.run`'s (joints every write,
        the payload topics 100 Hz, ``/tf`` 50 Hz), and every group takes the last write."""
    def step_into(
        self,
        t_s: float,
        q_out: FloatArray,
        qd_out: FloatArray,
        qdd_out: FloatArray | None = None,
        *,
        q: FloatArray | None = None,
        qd: FloatArray | None = None,
    ) -> None: ...

class ControllerLog:
    """An MCAP log written from your own loop; a context manager (closes, "interrupted" on an exception)."""

    @property
    def path(self) -> str | None: ...
    @property
    def live_port(self) -> int | None: ...
    def write(
        self,
        t_s: float,
        q: ArrayLike | dict[str, ArrayLike],
        qd: ArrayLike | dict[str, ArrayLike] | None = None,
        *,
        payload_pose: ArrayLike | None = None,
        payload_desired: ArrayLike | None = None,
    ) -> None:
        """One sample: measured joints (rad; ``qd`` rad/s, without it no velocities are logged, read
        back as NaN), the payload pose (default: where the hands
        hold it) and the desired one (default: the controller's target at ``t_s``, streamed or
        the scenario's; a streamed session writing at a time it did not step at must give it)."""
    def close(self, status: str = "complete") -> str | None:
        """Finishes the file and moves it into place, stops the live view; returns the file's path
        (None for a live view only)."""
    def __enter__(self) -> ControllerLog: ...
    def __exit__(self, kind: object = None, value: object = None, _traceback: object = None) -> bool: ...

class PayloadTrajectory:
    """A payload's desired motion (root frame): pose, twist [v; ω] and acceleration [a; α]."""

    @staticmethod
    def quintic(
        start_pose: ArrayLike, end_pose: ArrayLike, duration_s: float, *, orientation: str = "euler_xyz"
    ) -> PayloadTrajectory:
        """Point to point along a quintic (at rest at both ends); ``orientation``: ``"euler_xyz"`` or ``"geodesic"``."""
    @staticmethod
    def waypoints(times_s: ArrayLike, poses: ArrayLike) -> PayloadTrajectory:
        """Through (K, 4, 4) ``poses`` at (K,) ``times_s`` (the first 0), C² smooth, at rest at both ends."""
    @property
    def duration_s(self) -> float: ...
    @property
    def start_pose(self) -> FloatArray: ...
    @property
    def end_pose(self) -> FloatArray: ...
    def sample(self, t_s: ArrayLike) -> dict[str, FloatArray]:
        """``pose`` (S + (4, 4)), ``velocity`` (S + (6,)) and ``acceleration`` (S + (6,)) at times of shape S."""

class Grasp:
    """Two hands rigidly holding one payload: closed-chain resolution and grasp-matrix functions."""

    def __init__(self, payload_from_hand: ArrayLike) -> None: ...
    @staticmethod
    def from_poses(payload_pose: ArrayLike, hand_poses: ArrayLike) -> Grasp:
        """The grasp of hands at ``hand_poses`` (2, 4, 4) on a payload at ``payload_pose`` (root frame)."""
    @property
    def payload_from_hand(self) -> FloatArray: ...
    def resolve(
        self, payload_pose: ArrayLike, payload_twist: ArrayLike | None = None, payload_accel: ArrayLike | None = None
    ) -> dict[str, FloatArray]:
        """Each hand's ``pose`` (2, 4, 4), ``twist`` (2, 6) and ``accel`` (2, 6) for the payload's motion."""
    def payload_pose(self, hand_poses: ArrayLike) -> FloatArray:
        """The payload pose (4x4) the hands hold: the midpoint of both hands' estimates."""
    def residual(self, hand_poses: ArrayLike) -> FloatArray:
        """Closed-chain residual [Δp; Δθ] (m, rad) in the left-side hand's frame."""
    def grasp_matrix(self, payload_pose: ArrayLike) -> FloatArray:
        """G (6, 12): stacked hand wrenches (about their grasp points) to the net wrench about the payload origin."""
    def share_load(self, payload_pose: ArrayLike, wrench: ArrayLike) -> FloatArray:
        """(2, 6) hand wrenches on the payload making ``wrench`` with no internal part (G⁺ w)."""
    def internal_wrench(self, payload_pose: ArrayLike, hand_wrenches: ArrayLike) -> dict[str, Any]:
        """``per_hand`` (2, 6) = (I − G⁺G) h, ``squeeze_n`` (½ (f₁ − f₂)·e₁₂: positive when the hands
        press the payload together, negative when they pull it apart), ``force_norm_n``, ``moment_norm_nm``."""

def payload_wrench(
    mass_kg: float,
    inertia_kg_m2: ArrayLike,
    payload_pose: ArrayLike,
    payload_twist: ArrayLike | None = None,
    payload_accel: ArrayLike | None = None,
    *,
    gravity_m_s2: ArrayLike = (0.0, 0.0, -9.81),
) -> FloatArray:
    """The wrench [f; m] (about the payload origin, root axes) the hands must apply together;
    ``inertia_kg_m2`` about the centre of mass (the payload origin) in PAYLOAD axes."""

class ArmController:
    """One arm's resolved-motion controller (RMPC/RMRC/RMAC) following a hand target."""

    def __init__(
        self,
        arm: Arm,
        q0: ArrayLike,
        *,
        level: str = "velocity",
        feedback: str = "commanded",
        discretization: str = "midpoint",
        null_space: str = "joint_centring",
        velocity_kp_per_s: float | None = None,
        acceleration_kp_per_s2: float | None = None,
        acceleration_kd_per_s: float | None = None,
        null_gain: float | None = None,
        null_damping_per_s: float | None = None,
        null_ramp_s: float | None = None,
        saturate_in_null_space: bool = True,
    ) -> None: ...
    @property
    def dof(self) -> int: ...
    @property
    def level(self) -> str: ...
    @property
    def command(self) -> dict[str, FloatArray]:
        """The current command ``q``, ``qd``, ``qdd``."""
    def reset(self, q: ArrayLike, qd: ArrayLike | None = None) -> None: ...
    def step(
        self,
        target_pose: ArrayLike,
        q: ArrayLike | None = None,
        qd: ArrayLike | None = None,
        *,
        dt_s: float,
        target_twist: ArrayLike | None = None,
        target_accel: ArrayLike | None = None,
    ) -> dict[str, Any]:
        """One period of ``dt_s`` toward the hand target (arm base frame): ``q`` (end of the period),
        ``qd``, ``qdd``, ``pose_error``, ``sigma_min``, ``damping``, saturation flags, ``ik_iterations``.
        With ``feedback="measured"`` ``q`` (and at acceleration level ``qd``) are required."""

class Simulation:
    """A run in progress (used by :func:`bimanual.run`)."""

    def __init__(
        self,
        robot: Robot | None,
        scenario: Scenario,
        *,
        level: str,
        engine: str = "kinematic",
        control_rate_hz: float | None = None,
        open_loop: bool = False,
        feedback: str | None = None,
        feedforward: bool | None = None,
        physics_rate_hz: float | None = None,
        substeps: int | None = None,
        pgs_iterations: int | None = None,
        log: str | PathLike[str] | None = None,
        overwrite: bool = False,
        log_tf_rate_hz: float | None = None,
        log_rate_hz: Mapping[str, float | None] | None = None,
        log_compression: str = "zstd",
        live: bool = False,
        live_host: str | None = None,
        live_port: int | None = None,
        realtime: bool = False,
        strict: bool = True,
        health: Mapping[str, float] | None = None,
        record: str = "full",
        record_rate_hz: float | None = None,
        arms: tuple[str, str] | None = None,
        gravity_m_s2: ArrayLike | None = None,
        effort_scale: float | None = None,
        joint_stiffness_nm_per_rad: ArrayLike | None = None,
        joint_damping_nms_per_rad: ArrayLike | None = None,
    ) -> None: ...
    def advance(self, steps: int) -> int:
        """Runs up to ``steps`` control periods; returns how many ran. A failure (a
        ``SimulationError``) ends the simulation: a later call raises ``SimulationError``
        saying so, and the result stops at the failure."""
    @property
    def live_port(self) -> int | None:
        """The TCP port of the live view (None without one)."""
    @property
    def steps_done(self) -> int: ...
    @property
    def steps_total(self) -> int: ...
    @property
    def done(self) -> bool: ...
    def take_result(self) -> dict[str, Any]:
        """The record so far as NumPy arrays, with the run's metadata and summary. It can be
        taken once and ends the simulation (``advance`` then raises ``SimulationError``)."""
    def finish_log(self, status: str = "complete") -> str | None: ...
    @property
    def time_s(self) -> float: ...

def asset_text(name: str) -> str: ...
def asset_names() -> list[str]: ...
def recover_log(partial: str | PathLike[str], output: str | PathLike[str], overwrite: bool = False) -> dict[str, Any]:
    """Recovers an unfinished log into a complete MCAP; keys ``output``, ``messages``, ``chunks``,
    ``start_s``, ``end_s``, ``dropped_bytes``, ``bad_chunks``, ``was_complete``, ``damaged_outside_chunks``."""
def check_log(path: str | PathLike[str]) -> None:
    """Checks a finished log's data and summary section CRCs; a LogError if they do not match."""
def read_log(path: str | PathLike[str], topics: list[str] | None = None) -> dict[str, Any]:
    """A log's columns (``bimanual.logs.read_log`` builds its ``LogData`` from them)."""
