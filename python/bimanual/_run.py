"""Running a scenario: :func:`run` and its :class:`RunResult`."""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ._core import Robot, Scenario, Simulation

# Wall time (s) of one call into Rust during run(): how long Ctrl-C and the progress bar wait.
_CHUNK_S = 0.1

__all__ = ["run", "RunResult", "ArmTrace", "Summary", "scenarios"]

def scenarios() -> dict[str, str]:
    """The built-in scenarios: name → description."""
    return {name: Scenario.load(name).description for name in Scenario.builtin_names()}


@dataclass(frozen=True)
class Summary:
    """The paper's table for a run (mm and degrees). ``str(summary)`` prints it."""

    max_position_error_mm: tuple[float, float, float]
    mean_position_error_mm: float
    max_euler_xyz_error_deg: tuple[float, float, float]
    max_euler_zyx_error_deg: tuple[float, float, float]
    max_attitude_error_deg: float
    max_residual_mm: float
    max_residual_deg: float
    velocity_saturated_steps: tuple[int, int]
    position_saturated_steps: tuple[int, int]
    min_sigma: tuple[float, float]
    samples: int
    #: Health thresholds the run exceeded (``strict=False`` runs; a strict run raises at the
    #: first): one dict per quantity and arm with ``quantity`` (e.g. ``"tracking_error_m"``),
    #: ``arm`` (None for the closed chain), ``threshold``, ``first_time_s``, ``first_value``,
    #: ``peak_value``, ``peak_time_s``, ``samples`` and a readable ``message``.
    violations: tuple[dict[str, Any], ...] = ()
    #: Physics engines only, else None: peak and RMS squeeze force, internal force and moment
    #: norms (N, N·m), largest weld opening (m, rad), torque-limited steps per arm.
    internal: dict[str, Any] | None = None
    table: str = field(repr=False, compare=False, default="")

    @classmethod
    def _from(cls, values: Mapping[str, Any], table: str) -> "Summary":
        tup = lambda k: tuple(values[k])  # noqa: E731
        return cls(
            max_position_error_mm=tup("max_position_error_mm"),
            mean_position_error_mm=float(values["mean_position_error_mm"]),
            max_euler_xyz_error_deg=tup("max_euler_xyz_error_deg"),
            max_euler_zyx_error_deg=tup("max_euler_zyx_error_deg"),
            max_attitude_error_deg=float(values["max_attitude_error_deg"]),
            max_residual_mm=float(values["max_residual_mm"]),
            max_residual_deg=float(values["max_residual_deg"]),
            velocity_saturated_steps=tup("velocity_saturated_steps"),
            position_saturated_steps=tup("position_saturated_steps"),
            min_sigma=tup("min_sigma"),
            samples=int(values["samples"]),
            violations=tuple(dict(v) for v in values.get("violations", ())),
            internal=dict(values["internal"]) if values.get("internal") is not None else None,
            table=table,
        )

    def __str__(self) -> str:
        return self.table

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__ if k != "table"}


@dataclass(frozen=True, repr=False)
class ArmTrace:
    """One arm's samples: shape (K, n) joint arrays (n = the arm's joints) in rad, rad/s, rad/s²."""

    name: str
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    q_cmd: np.ndarray
    qd_cmd: np.ndarray
    qdd_cmd: np.ndarray
    #: Smallest singular value of the arm's Jacobian at each step, and the DLS damping used.
    sigma_min: np.ndarray
    damping: np.ndarray
    velocity_saturated: np.ndarray
    position_saturated: np.ndarray
    #: Wrist wrench [f; τ] (N, N·m) at the sensor origin in sensor / torso axes, (K, 6), or None.
    wrench_sensor: np.ndarray | None
    wrench_torso: np.ndarray | None
    #: Actuator torques (N·m), (K, n), or None for the kinematic engine.
    joint_torque: np.ndarray | None
    #: Their feed-forward part (gravity compensation and load sharing, N·m), (K, n), or None.
    joint_feedforward: np.ndarray | None = None

    def __repr__(self) -> str:
        return f"ArmTrace(name={self.name!r}, samples={len(self.q)}, physics={self.wrench_sensor is not None})"


class RunResult:
    """Everything a run recorded, as NumPy arrays (SI units). "Torso" below is the root frame,
    the link both arms start from: the humanoid's torso, or that link of your own robot
    (``docs/robots.md``).

    With ``record="full"`` (the default) samples are taken at t = 0 and after every control
    period (K = steps + 1 rows); ``"decimated"`` keeps about ``record_rate_hz`` of them per
    second (plus the last), ``"summary"`` none (K = 0). The summary and the health checks always
    see every control period.

    Attributes:
        time_s: (K,) sample times.
        dofs: joints of each arm, in ``arm_names`` order.
        q, qd, qdd, q_cmd, qd_cmd, qdd_cmd: (K, 2, n) measured and commanded joint states,
            arms in ``arm_names`` order, when both arms have n joints; with arms of different
            joint counts use ``result.arm(name).q`` ((K, n_arm)), which always works.
        payload_desired, payload_actual: (K, 4, 4) ``torso_from_payload``; the actual pose is
            the physics body for physics engines, the midpoint of both arms' FK otherwise.
        payload_by_arm: (K, 2, 4, 4) the payload pose seen through each arm's FK.
        error: (K, 6) pose error desired − actual ``[Δp (m); Δθ (rad)]``, torso frame.
        residual: (K, 6) closed-chain residual ``[Δp; Δθ]`` of the right hand relative to the
            left against the grasp, in the left hand frame.
        grasp: (2, 4, 4) ``payload_from_hand`` fixed at grasp time.
        scenario, level, engine, control_rate_hz (Hz), open_loop, feedback: what ran.
        arm_names: the arms holding the payload's left and right side, the order of every
            per-arm axis.
        record, record_rate_hz: what was kept of the samples (``"full"``, ``"decimated"``,
            ``"summary"``) and the rate kept (Hz; None for ``"summary"``).
        log_path: where the run's MCAP log is, else None.
        violations: health thresholds the run exceeded (``strict=False``).

    Physics engines only (None for the kinematic engine):

    Attributes:
        physics: the settings used: rates (Hz), substeps, solver settings, ``gravity_m_s2``
            (m/s², torso axes), the joint gains each arm got (N·m/rad, N·m·s/rad), and
            ``sensor_frames``, each arm's wrist sensor frame.
        wrench_sensor: (K, 2, 6) wrist wrench ``[f; τ]`` (N, N·m) the arm exerts on the hand,
            about the sensor origin, in sensor axes (the frame ``physics["sensor_frames"]``
            names).
        wrench_torso: (K, 2, 6) the same wrench, about the sensor origin, in torso axes.
        on_payload: (K, 2, 6) the wrench ``[f; τ]`` (N, N·m) each hand applies to the payload,
            about its grasp point, in torso axes.
        squeeze_n: (K,) squeeze along the line between the grasp points (N, positive =
            pressing together).
        internal_force_n, internal_moment_nm: (K,) norms of the internal force (N) and moment
            (N·m) of the left-side hand's share.
        weld_error: (K, 2, 2) each hand's weld opening (m, rad); the rigid grasp is 0.
        joint_torque, joint_feedforward: (K, 2, n) actuator torques and their feed-forward
            part (N·m).
    """

    def __init__(self, data: dict[str, Any]):
        self._data = data
        self.scenario: str = data["scenario"]
        self.level: str = data["level"]
        self.engine: str = data["engine"]
        self.control_rate_hz: float = data["control_rate_hz"]
        self.open_loop: bool = data["open_loop"]
        self.arm_names: list[str] = list(data["arm_names"])
        self.feedback: str = data["feedback"]
        #: What was kept of the samples: "full", "decimated" or "summary", and the rate kept
        #: (Hz; every k-th control period with k = round(control rate / asked rate); None for
        #: "summary").
        self.record: str = data["record"]
        self.record_rate_hz: float | None = data["record_rate_hz"]
        #: Physics settings used (engine "rapier"), else None: rates, solver settings, gravity,
        #: the joint gains each arm got and ``sensor_frames``, each arm's wrist sensor frame
        #: (the frame of :attr:`wrench_sensor`).
        self.physics: dict[str, Any] | None = data["physics"]
        self.time_s: np.ndarray = data["time_s"]
        #: Joints of each arm, in ``arm_names`` order.
        self.dofs: tuple[int, int] = tuple(data["dofs"])  # type: ignore[assignment]
        for key in ("payload_desired", "payload_actual", "payload_by_arm", "error", "residual", "grasp"):
            setattr(self, key, data[key])
        self._summary = Summary._from(data["summary"], data["summary_table"])
        #: Health thresholds the run exceeded (``strict=False``); see :attr:`Summary.violations`.
        self.violations: tuple[dict[str, Any], ...] = self._summary.violations
        #: Where the run's MCAP log is (``run(..., log=...)``), else None.
        self.log_path: Path | None = None
        has = data["engine"] != "kinematic"
        #: (K, 2, 6) wrist wrench [f; τ] (N, N·m) the arm exerts on the hand at the sensor
        #: origin, in sensor axes and in torso axes; None for the kinematic engine.
        self.wrench_sensor: np.ndarray | None = data["wrench_sensor"] if has else None
        self.wrench_torso: np.ndarray | None = data["wrench_torso"] if has else None
        #: (K, 2, 6) wrench each hand applies to the payload about its grasp point, torso axes.
        self.on_payload: np.ndarray | None = data["on_payload"] if has else None
        self._has_physics = has
        #: (K,) squeeze along the line between the grasp points (N, positive = pressing
        #: together), and the internal force and moment norms (N, N·m).
        self.squeeze_n: np.ndarray | None = data["internal"][:, 0] if has else None
        self.internal_force_n: np.ndarray | None = data["internal"][:, 1] if has else None
        self.internal_moment_nm: np.ndarray | None = data["internal"][:, 2] if has else None
        #: (K, 2, 2) weld opening per hand, (m, rad).
        self.weld_error: np.ndarray | None = data["weld_error"] if has else None

    def _joints(self, key: str) -> np.ndarray:
        """A per-joint field as (K, 2, n); both arms must have n joints."""
        v = self._data[key]
        if v.ndim == 3:
            return v
        from ._errors import ShapeError

        raise ShapeError(f"{key}: the arms have {self.dofs[0]} and {self.dofs[1]} joints, so there is no (K, 2, n) "
                         f"array; use result.arm(name).{key} for one arm's (K, n) array")

    def _arm_joints(self, key: str, i: int) -> np.ndarray:
        """Arm ``i``'s (K, n_i) slice of a per-joint field (a view)."""
        v = self._data[key]
        if v.ndim == 3:
            return v[:, i]
        n0 = self.dofs[0]
        return v[:, :n0] if i == 0 else v[:, n0:]

    # Per-joint fields: (K, 2, n) when both arms have n joints (see the class docstring).
    q = property(lambda self: self._joints("q"), doc="(K, 2, n) measured joint angles (rad).")
    qd = property(lambda self: self._joints("qd"), doc="(K, 2, n) measured joint rates (rad/s).")
    qdd = property(lambda self: self._joints("qdd"), doc="(K, 2, n) joint accelerations (rad/s², differences).")
    q_cmd = property(lambda self: self._joints("q_cmd"), doc="(K, 2, n) commanded joint angles (rad).")
    qd_cmd = property(lambda self: self._joints("qd_cmd"), doc="(K, 2, n) commanded joint rates (rad/s).")
    qdd_cmd = property(lambda self: self._joints("qdd_cmd"), doc="(K, 2, n) commanded accelerations (rad/s²).")

    @property
    def joint_torque(self) -> np.ndarray | None:
        """(K, 2, n) actuator torques (N·m); None for the kinematic engine."""
        return self._joints("joint_torque") if self._has_physics else None

    @property
    def joint_feedforward(self) -> np.ndarray | None:
        """(K, 2, n) the feed-forward part of the torques (N·m); zeros without feed-forward."""
        return self._joints("joint_feedforward") if self._has_physics else None

    def arm(self, name: str) -> ArmTrace:
        """One arm's samples by name (e.g. ``"left"``, ``"right"``), (K, n_arm) joint arrays."""
        if name not in self.arm_names:
            from ._errors import ArgumentError

            raise ArgumentError(f"name: the run has arms {self.arm_names}, not {name!r}")
        i = self.arm_names.index(name)
        d = self._data
        has_wrench = self._has_physics
        j = lambda key: self._arm_joints(key, i)  # noqa: E731
        return ArmTrace(
            name=name,
            q=j("q"), qd=j("qd"), qdd=j("qdd"), q_cmd=j("q_cmd"), qd_cmd=j("qd_cmd"), qdd_cmd=j("qdd_cmd"),
            sigma_min=d["sigma_min"][:, i], damping=d["damping"][:, i],
            velocity_saturated=d["velocity_saturated"][:, i] != 0, position_saturated=d["position_saturated"][:, i] != 0,
            wrench_sensor=d["wrench_sensor"][:, i] if has_wrench else None,
            wrench_torso=d["wrench_torso"][:, i] if has_wrench else None,
            joint_torque=j("joint_torque") if has_wrench else None,
            joint_feedforward=j("joint_feedforward") if has_wrench else None,
        )

    def __getitem__(self, name: str) -> ArmTrace:
        return self.arm(name)

    @property
    def saturation(self) -> dict[str, dict[str, int]]:
        """Control steps with an active speed or position limit, per arm."""
        s = self._summary
        return {n: {"velocity": s.velocity_saturated_steps[i], "position": s.position_saturated_steps[i]}
                for i, n in enumerate(self.arm_names)}

    def summary(self) -> Summary:
        """The paper's table: max |error| per axis (mm, x-y-z and z-y-x Euler deg), mean position
        error, max closed-chain residual."""
        return self._summary

    def __len__(self) -> int:
        return len(self.time_s)

    def __repr__(self) -> str:
        end = f"{self.time_s[-1]:.3f}" if len(self.time_s) else "n/a"
        health = f", violations={len(self.violations)}" if self.violations else ""
        return (f"RunResult(scenario={self.scenario!r}, level={self.level!r}, engine={self.engine!r}, "
                f"samples={len(self)}, duration_s={end}{health})")


def _bar_shows() -> bool:
    """Whether a progress bar would be seen: standard error is a terminal, or this is a
    notebook kernel (tqdm draws a widget there). Into a file or a pipe (a CI log, a batch job's
    output) a bar is hundreds of redrawn lines, so none is drawn (a review)."""
    try:
        if sys.stderr is not None and sys.stderr.isatty():
            return True
    except (AttributeError, ValueError, OSError):  # a replaced or closed stderr
        pass
    return "ipykernel" in sys.modules


class _Progress:
    """tqdm when available, else a one-line text bar on stderr; only where it can be seen."""

    def __init__(self, total: int, description: str, enabled: bool, unit: str = "step"):
        self.total, self.done, self.enabled = total, 0, enabled and total > 0 and _bar_shows()
        self._bar = None
        if self.enabled:
            try:
                from tqdm.auto import tqdm

                self._bar = tqdm(total=total, desc=description, unit=unit, leave=False)
            except ImportError:
                self._description = description

    def update(self, n: int) -> None:
        self.done += n
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.update(n)
        else:
            frac = self.done / self.total
            filled = int(30 * frac)
            sys.stderr.write(f"\r{self._description} [{'#' * filled}{'.' * (30 - filled)}] {100 * frac:5.1f}%")
            sys.stderr.flush()

    def close(self) -> None:
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.close()
        else:
            sys.stderr.write("\r" + " " * 60 + "\r")
            sys.stderr.flush()


def run(
    scenario: str | Scenario,
    *,
    level: str | None = None,
    engine: str = "kinematic",
    feedforward: bool | None = None,
    control_rate_hz: float | None = None,
    physics_rate_hz: float | None = None,
    substeps: int | None = None,
    pgs_iterations: int | None = None,
    feedback: str | None = None,
    open_loop: bool = False,
    robot: Robot | None = None,
    progress: bool = True,
    log: str | os.PathLike[str] | None = None,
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
    gravity_m_s2: Any = None,
    effort_scale: float | None = None,
    joint_stiffness_nm_per_rad: Any = None,
    joint_damping_nms_per_rad: Any = None,
) -> RunResult:
    """Run a scenario: resolve the payload motion into both hands and control the arms.

    Args:
        scenario: a built-in name (``"paper-rmrc"``), a TOML path, or a :class:`Scenario`.
        level: ``"position"``, ``"velocity"`` or ``"acceleration"`` (``"RMPC"``, ``"RMRC"``,
            ``"RMAC"`` accepted too); default: the scenario's own level, else position.
        engine: ``"kinematic"`` (the joints do exactly what is commanded) or ``"rapier"`` (a
            rapier3d-f64 multibody co-simulation with joint PD actuators, the payload held
            rigidly by both hands (a link of the left-side arm, welded to the other hand), and
            wrist force/torque sensors).
        feedforward: (rapier) gravity compensation of the arms plus load sharing of the
            payload through Jᵀ; default on (or the scenario's ``[simulation] feedforward``).
        control_rate_hz: overrides the scenario's control rate.
        physics_rate_hz: (rapier) the physics rate (Hz); default: the control rate (see
            ``docs/physics.md``).
        substeps: (rapier) physics substeps per physics step.
        pgs_iterations: (rapier) solver passes per substep; default 1 (the weld that closes the
            loop is solved exactly in each pass, so more only repeat it).
        feedback: ``"commanded"`` (default) or ``"measured"``: which joint state RMRC/RMAC close
            their Cartesian feedback on (see ``docs/physics.md``).
        open_loop: all feedback gains zero and Euler integration: the paper's pure resolution,
            which shows its integration drift.
        robot: the robot to run on; default: the one the scenario's ``[robot]`` table names,
            else :meth:`Robot.humanoid`.
        arms: the names of the arms that hold the payload's left (+y) and right (−y) side,
            e.g. ``("a", "b")``; default: the scenario's ``[robot] left_arm``/``right_arm``,
            else the arms named ``"left"`` and ``"right"``. Arms are matched by name, never by
            position.
        gravity_m_s2: (rapier) gravitational acceleration in the root frame, default
            ``(0, 0, -9.81)`` (or the scenario's ``[simulation] gravity_m_s2``).
        effort_scale: (rapier) multiplies the URDF effort limits (default 1).
        joint_stiffness_nm_per_rad: (rapier) joint PD stiffness (N·m/rad): one per joint of
            both arms (the first arm's joints first, n0 + n1 values), or, when both arms have n
            joints, n values that both get; default: the built-in humanoid's tuned gains, else
            derived from each joint's effort limit (see ``docs/physics.md``).
        joint_damping_nms_per_rad: (rapier) joint PD damping (N·m·s/rad), given as the
            stiffness is, with the same defaults.
        progress: show a progress bar (on a terminal or in a notebook; none is drawn into a
            file or a pipe).
        log: write an MCAP log of the run here (opens in Foxglove; see ``docs/logging.md``).
            Written from Rust while the run goes, under a temporary name, and moved into place
            at the end; on Ctrl-C or an error what was written is kept as a complete file and
            the exception says where.
        overwrite: replace an existing log file (otherwise :class:`LogExistsError`).
        log_rate_hz: how often each topic group is logged (and served live), in Hz, e.g.
            ``{"joints": 100, "tf": 30}``: ``"joints"`` (``/joint_states``) and ``"wrenches"``
            (``/wrench/*``, ``/internal_force``) every control step by default (None),
            ``"payload"`` (``/payload/*``, ``/tracking_error``) 100 Hz and ``"tf"`` (``/tf``,
            ``/scene``) 50 Hz by default. A group is logged every round(control rate /
            rate)-th step, and every group at the run's last instant.
        log_tf_rate_hz: the same as ``log_rate_hz={"tf": ...}`` (kept from 0.1).
        log_compression: how the log file's chunks are compressed: ``"zstd"`` (the smallest
            files), ``"lz4"`` (larger files, and no less CPU time than zstd) or ``"none"``;
            all three open in Foxglove (see ``docs/logging.md``).
        live: serve the run's topics live over Foxglove's WebSocket protocol while it runs
            (in the Foxglove app: Open connection → Foxglove WebSocket →
            ``ws://127.0.0.1:8765``), with or without ``log``. A client that connects late
            gets the robot description; with nobody connected it costs next to nothing.
        live_host: the interface the live view listens on, an IP address or ``"localhost"``:
            ``"127.0.0.1"`` (this machine only) by default, ``"0.0.0.0"`` for every interface.
        live_port: the live view's port, 8765 by default; 0 picks a free one
            (``sim.live_port`` says which).
        realtime: with ``live``, pace the run to the wall clock (one simulated second per
            second), so the view moves as the motion would; otherwise it runs flat out.
        strict: a run whose tracking error or closed-chain residual exceeds the health
            thresholds raises :class:`SimulationError` (with ``time_s``, ``arm``, ``quantity``,
            ``value``, ``threshold``); with ``strict=False`` it keeps running and the result's
            ``violations`` (and the summary) say what was exceeded, when and how far.
        health: thresholds over the defaults, e.g. ``{"max_tracking_error_m": 0.05}``. Keys:
            ``grasp_tolerance_m`` (1e-3) and ``grasp_tolerance_rad`` (0.1°) for the hands at the
            start; ``max_tracking_error_m`` (0.02), ``max_tracking_error_rad`` (2°),
            ``max_residual_m`` (2.5e-3), ``max_residual_rad`` (0.25°) during the run; ``inf``
            turns a check off. See ``docs/architecture.md``.
        record: ``"full"`` (every sample), ``"decimated"`` (about ``record_rate_hz`` samples per
            second) or ``"summary"`` (none; the summary is still exact): long runs keep
            bounded memory with the last two.
        record_rate_hz: samples per second kept with ``record="decimated"``: every k-th control
            period with k = round(control rate / record_rate_hz); ``result.record_rate_hz`` says
            the rate kept.

    Returns:
        The :class:`RunResult`. The run releases the GIL while it steps; Ctrl-C stops it
        between chunks and raises ``KeyboardInterrupt``.
    """
    if not isinstance(scenario, Scenario):
        if not isinstance(scenario, (str, os.PathLike)):
            from ._errors import ArgumentTypeError

            raise ArgumentTypeError(f"scenario: expected a name, a path or a Scenario, got {type(scenario).__name__}")
        scenario = Scenario.load(scenario)
    if level is None:
        level = scenario.default_level or "position"
    if not isinstance(progress, bool):
        from ._errors import ArgumentTypeError

        raise ArgumentTypeError(f"progress: expected True or False, got {type(progress).__name__}")
    # Every other argument is checked in Rust (one message per mistake, whatever the entry point).
    sim = Simulation(robot, scenario, level=level, engine=engine,
                     control_rate_hz=control_rate_hz, open_loop=open_loop, feedback=feedback,
                     feedforward=feedforward, physics_rate_hz=physics_rate_hz, substeps=substeps,
                     pgs_iterations=pgs_iterations, log=log, overwrite=overwrite,
                     log_tf_rate_hz=log_tf_rate_hz, log_rate_hz=log_rate_hz, log_compression=log_compression,
                     live=live, live_host=live_host,
                     live_port=live_port, realtime=realtime, strict=strict, health=health,
                     record=record, record_rate_hz=record_rate_hz, arms=arms, gravity_m_s2=gravity_m_s2,
                     effort_scale=effort_scale, joint_stiffness_nm_per_rad=joint_stiffness_nm_per_rad,
                     joint_damping_nms_per_rad=joint_damping_nms_per_rad)
    if sim.live_port is not None and progress:
        host = live_host or "127.0.0.1"
        host = f"[{host}]" if ":" in host and not host.startswith("[") else host  # IPv6 in a URL
        print(f"bimanual: live view on ws://{host}:{sim.live_port} "
              "(Foxglove: Open connection → Foxglove WebSocket)", file=sys.stderr, flush=True)
    total = sim.steps_total
    # Steps per call into Rust, where Ctrl-C and the bar wait: sized to about a tenth of a
    # second of work whatever the run's length or pacing (a fixed share of a day-long run was
    # seconds between checks), at most 1/200 of the run.
    most = max(1, total // 200)
    chunk = min(most, 100)
    bar = _Progress(total, f"{scenario.name} {level}", progress)
    try:
        while not sim.done:
            started = time.perf_counter()
            bar.update(sim.advance(chunk))
            elapsed = time.perf_counter() - started
            fits = int(chunk * _CHUNK_S / elapsed) if elapsed > 0 else 2 * chunk
            chunk = max(1, min(most, 2 * chunk, fits))
    except KeyboardInterrupt as exc:
        bar.close()
        path = sim.finish_log(f"interrupted at t = {sim.time_s:.3f} s")
        exc.log_path = path  # type: ignore[attr-defined]
        if path is not None:
            message = f"bimanual: run interrupted at t = {sim.time_s:.3f} s; the log so far is in {path!r}"
            if hasattr(exc, "add_note"):
                exc.add_note(message)
            else:  # Python 3.10
                print(message, file=sys.stderr)
        raise
    except BaseException:
        bar.close()
        # A Rust-side failure has already finished the log; anything else finishes it here.
        try:
            sim.finish_log(f"stopped at t = {sim.time_s:.3f} s by a Python exception")
        except Exception:
            pass
        raise
    bar.close()
    result = RunResult(sim.take_result())
    try:
        path = sim.finish_log("complete")
    except BaseException as exc:
        # The run itself succeeded: keep its result reachable from the error.
        exc.result = result  # type: ignore[attr-defined]
        raise
    result.log_path = None if path is None else Path(path)
    return result
