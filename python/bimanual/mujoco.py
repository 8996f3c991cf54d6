"""An independent MuJoCo model ("twin") of a dual-arm robot holding a welded payload.

The twin is the independent check of the Rapier co-simulation: the MJCF is written here from
the robot's URDF text (:attr:`bimanual.Robot.urdf`; by default the built-in humanoid's,
``bimanual.assets.text("robots/humanoid.urdf")``), parsed with :mod:`xml.etree`, not with
MuJoCo's URDF import (which fuses fixed links and keeps every joint), the payload is a free body
welded to both tool frames, and each arm joint is driven by a PD servo plus a feed-forward
torque.

Frames and units: SI throughout (m, rad, s, kg, N, N·m). The MuJoCo world frame *is* the root
frame of the two arm chains (their common ``base_frame``, :attr:`bimanual.Robot.root_frame`:
``torso`` on the humanoid), which is fixed at the world origin; gravity is
``gravity_m_s2`` in that frame, by default the scenario's ``[simulation] gravity_m_s2``, else
9.81 m/s² along its −z, as in the Rapier engine.
Poses are 4x4 homogeneous transforms ``a_from_b``. Arm arrays are per arm, arms in
:data:`SIDES` order: row 0 the arm holding the payload's left side, row 1 the right one. When
both arms have n joints they are (2, n) arrays (the humanoid: (2, 7)); arms of different joint
counts take a list of two 1-D arrays (or one flat (n0 + n1,) array) and the twin returns lists
of two arrays. Columns follow each arm's ``joint_names`` and are always mapped to MuJoCo by
joint name.

What the model contains (the same mechanics the Rapier engine builds):

- the chains' root link, a static body at the world origin, and everything rigidly attached to
  it by fixed joints (static too, so without effect on the physics);
- one body per link of the two chains, with a hinge for each chain joint (the range is the
  arm's ``limits``, i.e. the URDF's; ``continuous`` joints unlimited; the hinge is named after
  the URDF joint), plus, as jointless child bodies, every link fixed to a
  chain link: MuJoCo then moves each chain link with the composite mass of it and its fixed
  children, which is the composite inertial Rapier gives the link's body;
- links without mass (no ``<inertial>``, or mass and inertia all zero) become sites named after
  the link on the nearest body above them, except the wrist sensor link (below);
- joints that ride on an arm off its chain (a gripper's fingers) arrive already locked (fixed)
  in the robot's URDF (:meth:`Robot.from_urdf` locks them at 0, or where ``locked=`` says), so
  their links count in the hand's mass, as in Rapier;
- left out: every link upstream of the root (e.g. TALOS's legs and torso joints, Baxter's
  ``base``) and every movable joint that is on neither chain and not carried by an arm,
  together with the whole subtree below it (a head, another limb): Rapier drops them too, so
  for the physics they are massless. They are listed in :attr:`MujocoTwin.omitted_joints` and,
  as comments, in the MJCF. URDF
  ``<dynamics>`` damping/friction, ``<collision>``, meshes and transmissions are ignored (the
  visual boxes, cylinders and spheres become contact-free geoms);
- the wrist F/T sensor of each side: the sensor link is ``sensor_frames[i]`` if given, else the
  ``sensor_frame`` of the scenario's ``[robot.arms.<arm>]``, else ``<arm>_ft_sensor`` if the
  chain has it, else the arm's tip link (Rapier's rule). The "hand" is the sensor link plus
  everything fixed below it. The sensor link is a body of its own (massless if it has no mass)
  carrying the site ``<side>_ft`` at its origin, and the sensors ``<side>_ft_force`` /
  ``<side>_ft_torque`` read the wrench the rest of the arm exerts on that hand subtree (hand
  plus whatever is welded to it), in the sensor frame's axes, about its origin. If the tip link
  is itself the last moving link (TALOS), the hand is that whole link and the reading includes
  the joint's torque, as Rapier's does. A massless sensor link whose only child is fixed at its
  origin and has mass (the humanoid's ``<side>_ft_sensor`` → ``<side>_hand``) stays a site and
  that child is the hand body carrying ``<side>_ft``;
- the site ``<side>_tool`` at the arm's tool frame (``Arm.tool_frame``, the tip link, which must
  be the sensor link or fixed below it); the payload is a free body with sites
  ``payload_left`` / ``payload_right`` at the grasp frames, welded (``<equality><weld>``) to
  the ``<side>_tool`` sites;
- per arm joint three actuators, ``<joint>_pos`` (kp), ``<joint>_vel`` (kv) and ``<joint>_ff``
  (motor), so the joint torque is ``kp (q* - q) + kv (qd* - qd) + tau_ff``.

Site, sensor and weld names use the side (``left`` / ``right``, :data:`SIDES`), whatever the
arms are called; joints, actuators and link bodies use the URDF names.

MuJoCo is a test extra (``pip install bimanual[test]``); it is imported when a model is built.

>>> import numpy as np, bimanual
>>> from bimanual.mujoco import MujocoTwin
>>> r = bimanual.run("paper-rmpc", level="position", progress=False)
>>> twin = MujocoTwin(scenario="paper-rmpc", q0=r.q[0], grasp=r.grasp, kp=5000.0, kv=100.0)
>>> z = np.zeros((2, 7))
>>> twin.step(r.q[0], z, z)
>>> twin.wrench_torso.shape
(2, 6)

Another robot: the scenario file's ``[robot]`` table is read when ``scenario`` is a path
(``robot=`` and ``arms=`` may also be given explicitly)::

    r = bimanual.run("carry.toml", level="velocity", engine="rapier", progress=False)
    twin = MujocoTwin(scenario="carry.toml", q0=r.q[0], grasp=r.grasp, kp=..., kv=...)
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._core import Grasp, Robot, Scenario
from ._errors import ArgumentError, ArgumentTypeError, BimanualError, ModelError, NonFiniteError, ShapeError

if TYPE_CHECKING:  # pragma: no cover
    import mujoco as _mujoco_t

try:
    import tomllib as _toml
except ImportError:  # pragma: no cover - Python 3.10
    try:
        import tomli as _toml  # type: ignore[no-redef]
    except ImportError:
        _toml = None  # type: ignore[assignment]

__all__ = ["build_mjcf", "MujocoTwin", "SIDES", "GRAVITY_M_S2"]

FloatArray = NDArray[np.float64]

ArmArrays = Union[FloatArray, list[FloatArray]]
"""A per-arm value: a (2, n) (or (K, 2, n)) array when both arms have n joints, else a list of
two arrays, one per arm in :data:`SIDES` order."""

SIDES: tuple[str, str] = ("left", "right")
"""Arm order of every per-arm array: row 0 the arm holding the payload's left side, row 1 the
right one."""

GRAVITY_M_S2: float = 9.81
"""Default gravity magnitude of the model; gravity points along the root frame's -z."""


def _import_mujoco() -> Any:
    try:
        import mujoco
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "bimanual.mujoco needs the MuJoCo Python bindings: pip install mujoco "
            "(or pip install 'bimanual[test]')"
        ) from exc
    return mujoco


# --------------------------------------------------------------------------------------------
# Small rigid-body helpers (numpy, no MuJoCo)
# --------------------------------------------------------------------------------------------


def _rpy_matrix(rpy: Sequence[float]) -> FloatArray:
    """URDF fixed-axis roll-pitch-yaw: R = Rz(yaw) · Ry(pitch) · Rx(roll)."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    return rz @ ry @ rx


def _quat_from_matrix(R: FloatArray) -> FloatArray:
    """Unit quaternion (w, x, y, z), w >= 0, of a rotation matrix (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif R[0, 0] >= R[1, 1] and R[0, 0] >= R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif R[1, 1] >= R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    qa = np.array(q)
    qa /= np.linalg.norm(qa)
    return -qa if qa[0] < 0.0 else qa


def _transform(xyz: Sequence[float], R: FloatArray) -> FloatArray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(xyz, dtype=float)
    return T


def _inv(T: FloatArray) -> FloatArray:
    Ti = np.eye(4)
    Ti[:3, :3] = T[:3, :3].T
    Ti[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return Ti


def _fmt(values: ArrayLike) -> str:
    """Numbers written with full double precision (repr round-trips exactly)."""
    return " ".join(repr(float(v)) for v in np.ravel(values))


def _pose_attrs(T: FloatArray) -> dict[str, str]:
    return {"pos": _fmt(T[:3, 3]), "quat": _fmt(_quat_from_matrix(T[:3, :3]))}


def _origin(elem: ET.Element | None) -> FloatArray:
    """The 4x4 transform of a URDF ``<origin xyz rpy>`` element (identity if absent)."""
    if elem is None:
        return np.eye(4)
    xyz = [float(v) for v in elem.get("xyz", "0 0 0").split()]
    rpy = [float(v) for v in elem.get("rpy", "0 0 0").split()]
    return _transform(xyz, _rpy_matrix(rpy))


# --------------------------------------------------------------------------------------------
# Per-arm arrays
# --------------------------------------------------------------------------------------------


def _flat_arms(
    name: str,
    value: Any,
    dofs: tuple[int, int],
    *,
    batch: bool = False,
    scalar: bool = True,
    check: str = "finite",
) -> FloatArray:
    """A per-arm value as one flat array: (n0 + n1,) (``batch``: (K, n0 + n1)), arm 0 first.

    Accepted: a scalar (if ``scalar``, not with ``batch``); a list or tuple of two arrays of
    (n_i,) (``batch``: (K, n_i)); a flat (n0 + n1,) ((K, n0 + n1)) array; and when n0 = n1 = n a
    (2, n) ((K, 2, n)) array. ``check``: "finite", "not_nan" (inf allowed) or "none".
    """
    n0, n1 = dofs
    total = n0 + n1
    out: FloatArray | None = None
    if isinstance(value, (list, tuple)) and len(value) == 2:
        try:
            parts = [np.asarray(v, dtype=float) for v in value]
        except (TypeError, ValueError):
            parts = []
        if len(parts) == 2:
            if not batch and parts[0].shape == (n0,) and parts[1].shape == (n1,):
                out = np.concatenate(parts)
            elif (
                batch
                and parts[0].ndim == 2
                and parts[1].ndim == 2
                and parts[0].shape == (len(parts[0]), n0)
                and parts[1].shape == (len(parts[0]), n1)
            ):
                out = np.concatenate(parts, axis=1)
    if out is None:
        try:
            a = np.asarray(value, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ArgumentTypeError(f"{name}: not a per-arm array for arms of {n0} and {n1} joints") from exc
        if not batch:
            if a.ndim == 0 and scalar:
                out = np.full(total, float(a))
            elif a.shape == (total,):
                out = a.copy()
            elif n0 == n1 and a.shape == (2, n0):
                out = a.reshape(total).copy()
        else:
            if a.ndim == 2 and a.shape[1] == total:
                out = a.copy()
            elif n0 == n1 and a.ndim == 3 and a.shape[1:] == (2, n0):
                out = a.reshape(len(a), total).copy()
        if out is None:
            if batch:
                forms = [f"(K, {total})", "a list of two (K, n_i) arrays"] + ([f"(K, 2, {n0})"] if n0 == n1 else [])
            else:
                forms = [f"({total},)", "a list of two (n_i,) arrays"] + ([f"(2, {n0})"] if n0 == n1 else [])
            if scalar and not batch:
                forms.insert(0, "a scalar")
            raise ShapeError(
                f"{name} must be {', '.join(forms)} for arms of {n0} and {n1} joints, got shape {a.shape}"
            )
    ok = {"finite": np.isfinite, "not_nan": lambda x: ~np.isnan(x), "none": lambda x: np.ones_like(x, bool)}[check]
    if not np.all(ok(out)):
        raise NonFiniteError(f"{name} must be finite" if check == "finite" else f"{name} must not be NaN")
    return out


def _nonnegative(name: str, values: FloatArray, unit: str) -> FloatArray:
    if np.any(values < 0):
        raise ArgumentError(f"{name} must be at least 0 {unit}, got {values.min():g}")
    return values


def _checked_grasp(grasp: ArrayLike) -> tuple[FloatArray, Grasp]:
    """``grasp`` ((2, 4, 4) ``payload_from_hand``) checked by :class:`bimanual.Grasp` (shape,
    finite, rigid, two distinct grasp points), as an array and as that ``Grasp``."""
    try:
        checked = Grasp(grasp)
    except BimanualError as exc:  # Grasp names its argument payload_from_hand; here it is grasp
        text = str(exc)
        name = "payload_from_hand"
        raise type(exc)("grasp" + text[len(name):] if text.startswith(name) else f"grasp: {text}") from exc
    return np.asarray(checked.payload_from_hand, dtype=float), checked


def _pack(flat: NDArray[Any], dofs: tuple[int, int]) -> Any:
    """Inverse of :func:`_flat_arms` on the last axis: (..., 2, n) when both arms have n joints,
    else a list of two (..., n_i) arrays."""
    n0, n1 = dofs
    if n0 == n1:
        return flat.reshape(flat.shape[:-1] + (2, n0))
    return [flat[..., :n0], flat[..., n0:]]


def _as_scenario(scenario: Scenario | str | os.PathLike[str]) -> Scenario:
    return scenario if isinstance(scenario, Scenario) else Scenario.load(scenario)


def _payload_params(scenario: Scenario) -> tuple[FloatArray, float, FloatArray]:
    p = scenario.payload
    size = np.asarray(p["size_m"], dtype=float).reshape(3)
    mass = float(p["mass_kg"])
    inertia = np.asarray(p["inertia_kg_m2"], dtype=float).reshape(3, 3)
    return size, mass, inertia


# --------------------------------------------------------------------------------------------
# Which robot, which arms, which sensor links
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Side:
    side: str  # "left" / "right"
    arm: str  # the arm's name in the robot
    joints: tuple[str, ...]
    tip: str  # the tip link (the arm's tool frame)
    sensor: str  # the wrist sensor link
    limits: FloatArray  # (n, 2) rad, the robot's (which may override the URDF's)
    tip_from_tool: FloatArray  # 4x4, identity unless the robot puts the tool off the tip link


def _robot_table(sc: Scenario) -> dict[str, Any] | None:
    """The scenario's ``[robot]`` table ({} if none; None if it has one but there is no TOML
    parser: Python 3.10 without ``tomli``)."""
    if "robot" not in sc.text:
        return {}
    if _toml is None:  # pragma: no cover - Python 3.10 without tomli
        return None
    try:
        table = _toml.loads(sc.text).get("robot", {})
    except _toml.TOMLDecodeError:  # pragma: no cover - the scenario parsed in Rust already
        return {}
    return table if isinstance(table, dict) else {}


def _resolve(
    scenario_arg: Any,
    sc: Scenario,
    robot: Robot | None,
    arms: Sequence[str] | None,
    sensor_frames: Sequence[str | None] | None,
) -> tuple[Robot, tuple[_Side, _Side]]:
    table = _robot_table(sc)
    if table is None:  # pragma: no cover - Python 3.10 without tomli
        if robot is None or "sensor_frame" in sc.text:
            raise ArgumentError(
                "reading the scenario's [robot] table needs Python 3.11 (tomllib) or tomli; "
                "or pass robot= (and sensor_frames=)"
            )
        table = {}
    if robot is None:
        if "urdf" in table:
            path = Path(str(table["urdf"]))
            if not path.is_absolute():
                if isinstance(scenario_arg, (str, os.PathLike)) and Path(scenario_arg).is_file():
                    path = Path(scenario_arg).parent / path
                else:
                    raise ModelError(
                        f"scenario {sc.name!r} names the URDF {str(path)!r} relative to its file, which is "
                        "not known here: pass the scenario's path, or robot=bimanual.Robot.from_urdf(...)"
                    )
            chains = {n: (str(a["base_link"]), str(a["tip_link"])) for n, a in table.get("arms", {}).items()}
            robot = Robot.from_urdf(path, arms=chains)
        else:  # no [robot] table, or builtin = "humanoid"
            robot = Robot.humanoid()
    if robot.urdf is None:
        raise ModelError("the MuJoCo twin needs a robot loaded from URDF (robot.urdf is None)")
    if arms is None:
        arms = sc.arms
    if arms is None:
        if {"left", "right"} <= set(robot.arm_names):
            arms = SIDES
        else:
            raise ArgumentError(
                f"the robot's arms are {robot.arm_names}: say which holds the payload's left and right "
                "side with arms=(left_arm, right_arm)"
            )
    arms = tuple(str(a) for a in arms)
    if len(arms) != 2 or arms[0] == arms[1]:
        raise ArgumentError(f"arms must name two different arms, got {arms}")
    for a in arms:
        if a not in robot.arm_names:
            raise ArgumentError(f"the robot has arms {robot.arm_names}, not {a!r}")
    if sensor_frames is None:
        sensor_frames = (None, None)
    if len(sensor_frames) != 2:
        raise ArgumentError("sensor_frames must be two link names (or None), left side first")
    sides = []
    file_arms = table.get("arms", {}) if isinstance(table.get("arms", {}), dict) else {}
    for side, name, given in zip(SIDES, arms, sensor_frames):
        arm = robot.arm(name)
        sensor = given or file_arms.get(name, {}).get("sensor_frame")
        if sensor is None:
            conventional = f"{name}_ft_sensor"
            sensor = conventional if conventional in arm.fixed_frames else arm.tool_frame
        # The tool frame is the tip link; should the robot put it elsewhere on the tip link,
        # the offset between the two is read from the robot's own kinematics.
        qz = np.zeros(arm.dof)
        try:
            tip_from_tool = _inv(arm.frame_pose(arm.tool_frame, qz)) @ arm.fk(qz)
        except Exception as exc:  # noqa: BLE001 - the binding's error types vary
            raise ModelError(f"the tool frame {arm.tool_frame!r} of arm {name!r} is not a frame of its chain") from exc
        if np.allclose(tip_from_tool, np.eye(4), rtol=0.0, atol=1e-12):
            tip_from_tool = np.eye(4)
        limits = np.asarray(arm.limits, dtype=float).reshape(arm.dof, 2)
        sides.append(_Side(side, name, tuple(arm.joint_names), arm.tool_frame, str(sensor), limits, tip_from_tool))
    return robot, (sides[0], sides[1])


def _massive(link: ET.Element) -> bool:
    """Whether the URDF link has mass properties (an ``<inertial>`` not all zero)."""
    inertial = link.find("inertial")
    if inertial is None:
        return False
    mass = inertial.find("mass")
    values = [float(mass.get("value", "0"))] if mass is not None else []
    inertia = inertial.find("inertia")
    if inertia is not None:
        values += [float(inertia.get(k, "0")) for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")]
    return any(v != 0.0 for v in values)


def _comment(text: str) -> ET.Element:
    return ET.Comment(" " + text.replace("--", "- -") + " ")


# --------------------------------------------------------------------------------------------
# MJCF
# --------------------------------------------------------------------------------------------


def _geom_from_urdf(visual: ET.Element, name: str, rgba: str | None) -> ET.Element | None:
    geometry = visual.find("geometry")
    if geometry is None or len(geometry) == 0:
        return None
    shape = geometry[0]
    attrs: dict[str, str] = {"name": name, "contype": "0", "conaffinity": "0", "group": "1"}
    if shape.tag == "box":
        size = np.array([float(v) for v in shape.get("size", "").split()])
        attrs.update(type="box", size=_fmt(size / 2.0))
    elif shape.tag == "cylinder":
        # URDF and MuJoCo cylinders both lie along the local z axis; MuJoCo wants half-length.
        attrs.update(
            type="cylinder", size=_fmt([float(shape.get("radius")), float(shape.get("length")) / 2.0])
        )
    elif shape.tag == "sphere":
        attrs.update(type="sphere", size=_fmt([float(shape.get("radius"))]))
    else:  # meshes and others are left out (the humanoid has none)
        return None
    attrs.update(_pose_attrs(_origin(visual.find("origin"))))
    if rgba is not None:
        attrs["rgba"] = rgba
    return ET.Element("geom", attrs)


def _inertial_from_urdf(inertial: ET.Element) -> ET.Element:
    """MJCF ``<inertial>``: mass, COM and the inertia about the COM rotated into link axes."""
    mass_el = inertial.find("mass")
    mass = float(mass_el.get("value", "0")) if mass_el is not None else 0.0
    T = _origin(inertial.find("origin"))
    i = inertial.find("inertia")
    g = lambda k: 0.0 if i is None else float(i.get(k, "0"))  # noqa: E731
    I_c = np.array(
        [
            [g("ixx"), g("ixy"), g("ixz")],
            [g("ixy"), g("iyy"), g("iyz")],
            [g("ixz"), g("iyz"), g("izz")],
        ]
    )
    R = T[:3, :3]
    I_b = R @ I_c @ R.T  # inertia about the COM, in the link (body) axes
    full = [I_b[0, 0], I_b[1, 1], I_b[2, 2], I_b[0, 1], I_b[0, 2], I_b[1, 2]]
    if not np.any(I_b):
        # A point mass (TALOS's F/T links, Baxter's grippers): MuJoCo's fullinertia must be
        # positive definite, a zero diaginertia is accepted.
        return ET.Element("inertial", {"pos": _fmt(T[:3, 3]), "mass": repr(mass), "diaginertia": "0 0 0"})
    return ET.Element("inertial", {"pos": _fmt(T[:3, 3]), "mass": repr(mass), "fullinertia": _fmt(full)})


@dataclass
class _Built:
    """What :func:`_build` made besides the text."""

    mjcf: str
    robot: Robot
    sides: tuple[_Side, _Side]
    dofs: tuple[int, int]
    q0: FloatArray  # flat (n0 + n1,)
    grasp: FloatArray  # (2, 4, 4) payload_from_hand, checked
    root_from_payload: FloatArray
    hand_bodies: tuple[str, str]
    omitted_joints: tuple[str, ...]
    omitted_links: tuple[str, ...]


def build_mjcf(
    *,
    scenario: Scenario | str | os.PathLike[str],
    q0: ArrayLike | Sequence[ArrayLike],
    grasp: ArrayLike,
    kp: ArrayLike | Sequence[ArrayLike],
    kv: ArrayLike | Sequence[ArrayLike],
    robot: Robot | None = None,
    arms: Sequence[str] | None = None,
    sensor_frames: Sequence[str | None] | None = None,
    timestep_s: float = 1e-3,
    weld_solref: Sequence[float] = (0.002, 1.0),
    weld_solimp: Sequence[float] | None = None,
    effort_limit: ArrayLike | Sequence[ArrayLike] | None = None,
    gravity_m_s2: ArrayLike | None = None,
) -> str:
    """The MJCF text of the robot with the scenario's payload welded to both tools.

    Args:
        scenario: a :class:`bimanual.Scenario` or a scenario name/path. Its ``payload``
            (``size_m`` (3,) m, ``mass_kg`` kg, ``inertia_kg_m2`` (3, 3) about the COM in the
            payload frame) is used and, unless ``robot`` is given, its ``[robot]`` table: a
            ``urdf`` (relative to the scenario file, so ``scenario`` must then be the path) with
            its ``[robot.arms.<name>]`` chains, ``left_arm`` / ``right_arm`` and ``sensor_frame``;
            without a ``[robot]`` table (or with ``builtin = "humanoid"``) the built-in humanoid.
        q0: initial joint angles (rad), per arm (see the module docstring: (2, n), a list of two
            arrays or a flat array). Written to the keyframe ``q0``.
        grasp: (2, 4, 4) ``payload_from_hand`` (hand = tool frame = tip link) of the left and
            right grasp. The payload starts at ``root_from_payload = FK_left(q0[0]) @
            inv(grasp[0])``; the weld sites ``payload_left`` / ``payload_right`` sit at
            ``grasp[0]`` / ``grasp[1]``.
        kp: position gain (N·m/rad), a scalar or per arm.
        kv: velocity gain (N·m·s/rad), a scalar or per arm.
        robot: a :class:`bimanual.Robot` loaded from URDF (``Robot.from_urdf``, or
            ``Robot.humanoid()``); default: the scenario's (above).
        arms: the robot's arms holding the payload's left and right side, in that order;
            default: the scenario's ``left_arm`` / ``right_arm``, else ``("left", "right")``.
        sensor_frames: optional wrist sensor link per side (None entries: the default rule of
            the module docstring).
        timestep_s: integrator step (s); the integrator is ``implicitfast``.
        weld_solref: ``(timeconst_s, dampratio)`` of both welds (MuJoCo clamps timeconst to at
            least 2 timesteps).
        weld_solimp: optional ``solimp`` of both welds, ``(dmin, dmax, width_m[, midpoint,
            power])``; default MuJoCo's (0.9, 0.95, 0.001, 0.5, 2). The static stiffness of a
            soft weld is ``k d / ((1 - d) A)`` (A the weld's effective inverse inertia), so the
            default d = 0.9 leaves the welds' rotation compliant (about 1.6e-3 rad under the
            ~10 N·m each hand carries in the humanoid's paper hold). d near 1 is stiffer but, at
            dt = 1 ms with the light wrist links, unstable (seen with (0.99, 0.999, 0.001)).
            Baxter's light wrists (w2 links of 0.35 kg, grippers of 0.3 kg) were given a softer
            weld, (0.004, 1.0), when a 4 s carry's replay with the default oscillated from
            t = 3.2 s; the carry's present commands replay within 1.7e-4 rad of Rapier with
            either (``tests/test_mujoco_robots.py``).
        effort_limit: optional per-joint bound (N·m) on the feed-forward motor (``forcerange``
            of ``<joint>_ff``), scalar or per arm, inf = none; default unlimited. The PD
            actuators are never clamped.
        gravity_m_s2: (3,) gravitational acceleration in the root frame (m/s²), e.g. a Rapier
            run's ``physics["gravity_m_s2"]``; default the scenario's ``[simulation]
            gravity_m_s2``, else (0, 0, -9.81), as in the Rapier engine.

    Returns:
        The MJCF document as a string (``<compiler angle="radian">``; world frame = the chains'
        root frame).
    """
    return _build(
        scenario=scenario, q0=q0, grasp=grasp, kp=kp, kv=kv, robot=robot, arms=arms,
        sensor_frames=sensor_frames, timestep_s=timestep_s, weld_solref=weld_solref,
        weld_solimp=weld_solimp, effort_limit=effort_limit, gravity_m_s2=gravity_m_s2,
    ).mjcf


def _build(
    *,
    scenario: Any,
    q0: Any,
    grasp: ArrayLike,
    kp: Any,
    kv: Any,
    robot: Robot | None,
    arms: Sequence[str] | None,
    sensor_frames: Sequence[str | None] | None,
    timestep_s: float,
    weld_solref: Sequence[float],
    weld_solimp: Sequence[float] | None,
    effort_limit: Any,
    gravity_m_s2: ArrayLike | None,
) -> _Built:
    sc = _as_scenario(scenario)
    robot, sides = _resolve(scenario, sc, robot, arms, sensor_frames)
    dofs = (len(sides[0].joints), len(sides[1].joints))
    q0f = _flat_arms("q0", q0, dofs, scalar=False)
    grasp_a, grasp_checked = _checked_grasp(grasp)
    kp_f = _nonnegative("kp", _flat_arms("kp", kp, dofs), "N·m/rad")
    kv_f = _nonnegative("kv", _flat_arms("kv", kv, dofs), "N·m·s/rad")
    eff_f = None
    if effort_limit is not None:
        eff_f = _nonnegative("effort_limit", _flat_arms("effort_limit", effort_limit, dofs, check="not_nan"), "N·m")
    try:
        timestep_s = float(timestep_s)
    except (TypeError, ValueError) as exc:
        raise ArgumentTypeError(f"timestep_s: expected a number of seconds, got {timestep_s!r}") from exc
    if not (timestep_s > 0.0 and math.isfinite(timestep_s)):
        raise ArgumentError(f"timestep_s must be a positive number of seconds, got {timestep_s!r}")
    solref = [float(v) for v in weld_solref]
    # MuJoCo's two forms: (timeconst, dampratio) both positive, or (-stiffness, -damping).
    if len(solref) != 2 or not all(math.isfinite(v) for v in solref) or not (
            all(v > 0 for v in solref) or all(v < 0 for v in solref)):
        raise ArgumentError(f"weld_solref must be (timeconst_s, dampratio), both positive (or MuJoCo's "
                            f"(-stiffness, -damping)), got {tuple(solref)}")
    solimp = None if weld_solimp is None else [float(v) for v in weld_solimp]
    if solimp is not None and (not 3 <= len(solimp) <= 5 or not all(math.isfinite(v) for v in solimp)):
        raise ArgumentError(f"weld_solimp must be 3 to 5 finite numbers, got {tuple(solimp)}")
    # The scenario's [simulation] gravity unless given here, as the Rapier engine takes it.
    if gravity_m_s2 is None:
        gravity_m_s2 = sc.simulation["gravity_m_s2"]
    gravity = None
    if gravity_m_s2 is not None:
        gravity = np.asarray(gravity_m_s2, dtype=float)
        if gravity.shape != (3,):
            raise ShapeError(f"gravity_m_s2: expected 3 numbers (m/s², root frame), got shape {gravity.shape}")
        if not np.all(np.isfinite(gravity)):
            raise NonFiniteError("gravity_m_s2 must be finite")
    size, mass, inertia = _payload_params(sc)

    urdf = ET.fromstring(robot.urdf)  # type: ignore[arg-type]
    materials = {
        m.get("name"): m.find("color").get("rgba")  # type: ignore[union-attr]
        for m in urdf.findall("material")
        if m.find("color") is not None
    }
    links = {link.get("name"): link for link in urdf.findall("link")}
    joints_by_name = {j.get("name"): j for j in urdf.findall("joint")}
    children: dict[str, list[ET.Element]] = {}
    parent_joint: dict[str, ET.Element] = {}
    for joint in urdf.findall("joint"):
        children.setdefault(joint.find("parent").get("link"), []).append(joint)  # type: ignore[union-attr]
        parent_joint[joint.find("child").get("link")] = joint  # type: ignore[union-attr,index]
    child_of = lambda j: j.find("child").get("link")  # noqa: E731
    parent_of = lambda j: j.find("parent").get("link")  # noqa: E731
    root_link = robot.root_frame

    # The chain joints, by name -> side index; the chains must not share a joint.
    chain_joint_side: dict[str, int] = {}
    for s, spec in enumerate(sides):
        for j in spec.joints:
            if j in chain_joint_side:
                raise ModelError(f"joint {j!r} is on both arms' chains; the twin needs two separate chains")
            if j not in joints_by_name:
                raise ModelError(f"joint {j!r} of arm {spec.arm!r} is not in the robot's URDF")
            chain_joint_side[j] = s

    def fixed_subtree(link: str) -> list[str]:
        out, k = [link], 0
        while k < len(out):
            out += [child_of(j) for j in children.get(out[k], []) if j.get("type") == "fixed"]
            k += 1
        return out

    # The sensor link of each side: fixed to the arm's last moving link, carrying the tool.
    hand_body_side: dict[str, int] = {}
    for s, spec in enumerate(sides):
        if spec.sensor not in links:
            raise ModelError(f"sensor link {spec.sensor!r} of arm {spec.arm!r} is not in the URDF")
        at = spec.sensor
        while at in parent_joint and parent_joint[at].get("type") == "fixed":
            at = parent_of(parent_joint[at])
        moving = parent_joint.get(at)
        if moving is None or moving.get("name") != spec.joints[-1]:
            raise ModelError(
                f"sensor link {spec.sensor!r} of arm {spec.arm!r} must be fixed to the arm's last moving link "
                f"(the child of {spec.joints[-1]!r})"
            )
        if spec.tip not in links:
            raise ModelError(f"the tool frame {spec.tip!r} of arm {spec.arm!r} is not a link of the URDF")
        if spec.tip not in fixed_subtree(spec.sensor):
            raise ModelError(
                f"the tool {spec.tip!r} of arm {spec.arm!r} must be the sensor link {spec.sensor!r} or fixed "
                "below it (the sensor must carry the payload's load)"
            )
        hand = spec.sensor
        below = children.get(spec.sensor, [])
        if (
            not _massive(links[spec.sensor])
            and parent_joint[spec.sensor].get("type") == "fixed"
            and len(below) == 1
            and below[0].get("type") == "fixed"
            and np.array_equal(_origin(below[0].find("origin")), np.eye(4))
            and _massive(links[child_of(below[0])])
        ):
            # The humanoid's layout: a massless sensor frame whose only child, the hand, sits at
            # its origin. The sensor link stays a site and the hand is the sensor's body.
            hand = child_of(below[0])
        hand_body_side[hand] = s

    root = ET.Element("mujoco", {"model": urdf.get("name", "robot") + "_twin"})
    # Radians (MJCF defaults to degrees); inertias only from the <inertial> elements.
    ET.SubElement(root, "compiler", {"angle": "radian", "autolimits": "true", "inertiafromgeom": "false"})
    option = {
        "timestep": repr(float(timestep_s)),
        "gravity": f"0 0 {-GRAVITY_M_S2!r}" if gravity is None else _fmt(gravity),
        "integrator": "implicitfast",
    }
    ET.SubElement(root, "option", option)
    worldbody = ET.SubElement(root, "worldbody")
    if root_link in parent_joint:
        worldbody.append(
            _comment(f"root {root_link}: the links upstream of it are not modelled (the arms' base is fixed)")
        )

    arm_joints: list[str] = []  # in MJCF (qpos) order
    # A massless link that is a hand body needs a body of its own (it carries the sensor site).
    sides_sensor_bodies = set(hand_body_side)
    placed: dict[str, tuple[ET.Element, FloatArray]] = {}  # link -> (its body, body_from_link)
    site_link: set[str] = set()

    def link_rgba(visual: ET.Element) -> str | None:
        mat = visual.find("material")
        if mat is None:
            return None
        color = mat.find("color")
        return color.get("rgba") if color is not None else materials.get(mat.get("name"))

    def add_site(body: ET.Element, name: str, T: FloatArray, size: float = 0.01) -> None:
        ET.SubElement(body, "site", {"name": name, "size": repr(size), "group": "3", **_pose_attrs(T)})

    def add_link(
        parent_body: ET.Element, link_name: str, T_body_link: FloatArray, joint: ET.Element | None
    ) -> None:
        """Add link ``link_name`` whose frame is ``T_body_link`` in ``parent_body``'s frame."""
        link = links[link_name]
        inertial = link.find("inertial") if _massive(link) else None
        jtype = "fixed" if joint is None else joint.get("type")
        moving = jtype in ("revolute", "continuous")
        if jtype != "fixed" and not moving:  # pragma: no cover - chains have revolute joints only
            raise ModelError(f"joint type {jtype!r} of the joint to {link_name!r} is not supported")
        if moving and not any(_massive(links[n]) for n in fixed_subtree(link_name)):
            raise ModelError(f"link {link_name!r} moves but has no mass (nor has anything fixed to it)")
        own_body = inertial is not None or moving or parent_body is worldbody or link_name in sides_sensor_bodies
        if not own_body:
            # A massless frame: a site on the nearest body above it.
            add_site(parent_body, link_name, T_body_link)
            site_link.add(link_name)
            body, T_body = parent_body, T_body_link
        else:
            body = ET.SubElement(parent_body, "body", {"name": link_name, **_pose_attrs(T_body_link)})
            T_body = np.eye(4)
            if moving:
                assert joint is not None
                axis_el = joint.find("axis")
                axis_txt = "1 0 0" if axis_el is None else axis_el.get("xyz", "1 0 0")  # URDF default: x
                axis = np.array([float(v) for v in axis_txt.split()])
                name = joint.get("name")
                attrs = {"name": name, "type": "hinge", "axis": _fmt(axis / np.linalg.norm(axis))}
                # The range is the robot's (the URDF's unless the robot overrides it); a
                # continuous joint has none.
                spec = sides[chain_joint_side[name]]  # type: ignore[index]
                lower, upper = spec.limits[spec.joints.index(name)]  # type: ignore[arg-type]
                if math.isfinite(lower) and math.isfinite(upper):
                    attrs["range"] = _fmt([lower, upper])
                attrs.update(damping="0", armature="0", frictionloss="0")
                ET.SubElement(body, "joint", attrs)  # type: ignore[arg-type]
                arm_joints.append(name)  # type: ignore[arg-type]
            if inertial is not None:
                body.append(_inertial_from_urdf(inertial))
            for k, visual in enumerate(link.findall("visual")):
                geom = _geom_from_urdf(visual, f"{link_name}_geom{k}", link_rgba(visual))
                if geom is not None:
                    body.append(geom)
            if link_name in hand_body_side:
                # The F/T sensor site is the hand body's own frame; the sensors read the wrench
                # the rest of the arm exerts on the hand subtree.
                add_site(body, f"{SIDES[hand_body_side[link_name]]}_ft", np.eye(4), 0.012)
            if inertial is None and not moving and parent_body is not worldbody:
                # A massless link with a body of its own (a sensor link): its site as well.
                add_site(body, link_name, np.eye(4))
                site_link.add(link_name)
        placed[link_name] = (body, T_body)
        for child_joint in children.get(link_name, []):
            child = child_of(child_joint)
            ctype, cname = child_joint.get("type"), child_joint.get("name")
            if ctype != "fixed" and cname not in chain_joint_side:
                # Not on an arm chain (a head, another limb; fingers arrive locked): left out
                # with everything below it, as the Rapier engine does.
                body.append(_comment(f"omitted: joint {cname} ({ctype}) to {child} and the links below it"))
                continue
            T_child = T_body @ _origin(child_joint.find("origin"))
            add_link(body, child, T_child, child_joint)

    # The root: a static body at the world origin (world frame = root frame).
    add_link(worldbody, root_link, np.eye(4), None)

    missing = [j for j in chain_joint_side if j not in arm_joints]
    if missing:  # pragma: no cover - the chains start at the root
        raise ModelError(f"the chain joints {missing} are not below the root link {root_link!r}")
    if sorted(arm_joints) != sorted(chain_joint_side):
        raise ModelError(f"URDF joints {arm_joints} are not the arms' {sorted(chain_joint_side)}")

    # The tool sites (the humanoid's tool links are massless links already named <side>_tool).
    for spec in sides:
        name = f"{spec.side}_tool"
        exact = np.array_equal(spec.tip_from_tool, np.eye(4))
        if spec.tip == name and spec.tip in site_link:
            if not exact:
                raise ModelError(f"the tool of arm {spec.arm!r} is off its tip link {name!r}, a site of that name")
            continue
        body, T = placed[spec.tip]
        add_site(body, name, T @ spec.tip_from_tool)

    # Payload: free body at FK_left(q0[0]) @ inv(grasp[0]).
    hands = [robot.arm(sides[0].arm).fk(q0f[: dofs[0]]), robot.arm(sides[1].arm).fk(q0f[dofs[0]:])]
    root_from_payload = hands[0] @ _inv(grasp_a[0])
    # The welds hold the hands where q0 puts them: q0 must close the chain the grasp describes.
    residual = grasp_checked.residual(np.stack(hands))
    off_m, off_rad = float(np.linalg.norm(residual[:3])), float(np.linalg.norm(residual[3:]))
    if off_m > 1e-3 or off_rad > 1e-3:
        raise ArgumentError(f"q0: the hands are off the grasp (closed-chain residual {off_m * 1e3:.3g} mm and "
                            f"{np.degrees(off_rad):.3g}°; at most 1 mm and 0.057°)")
    if "payload" in links:
        raise ModelError("the URDF has a link named 'payload', the name of the twin's payload body")
    payload = ET.SubElement(worldbody, "body", {"name": "payload", **_pose_attrs(root_from_payload)})
    ET.SubElement(payload, "freejoint", {"name": "payload_free"})
    full = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
    ET.SubElement(payload, "inertial", {"pos": "0 0 0", "mass": repr(mass), "fullinertia": _fmt(full)})
    box = {"name": "payload_geom", "type": "box", "size": _fmt(size / 2.0), "contype": "0", "conaffinity": "0"}
    ET.SubElement(payload, "geom", {**box, "rgba": "0.35 0.75 0.35 0.6", "group": "1"})
    for i, side in enumerate(SIDES):
        add_site(payload, f"payload_{side}", grasp_a[i], 0.012)

    site_names = [s.get("name") for s in root.iter("site")]
    clashes = sorted({n for n in site_names if site_names.count(n) > 1})  # type: ignore[type-var]
    if clashes:
        raise ModelError(f"site names {clashes} are used twice (a URDF link named like a twin site?)")
    if "payload_free" in chain_joint_side:
        raise ModelError("an arm joint is named 'payload_free', the name of the payload's free joint")

    equality = ET.SubElement(root, "equality")
    for side in SIDES:
        weld = {"name": f"{side}_grasp", "site1": f"{side}_tool", "site2": f"payload_{side}"}
        weld["solref"] = _fmt(solref)
        if solimp is not None:
            weld["solimp"] = _fmt(solimp)
        ET.SubElement(equality, "weld", weld)

    actuator = ET.SubElement(root, "actuator")
    k = 0
    for spec in sides:
        for j in spec.joints:
            ET.SubElement(actuator, "position", {"name": f"{j}_pos", "joint": j, "kp": repr(float(kp_f[k]))})
            ET.SubElement(actuator, "velocity", {"name": f"{j}_vel", "joint": j, "kv": repr(float(kv_f[k]))})
            motor = {"name": f"{j}_ff", "joint": j, "gear": "1"}
            if eff_f is not None and math.isfinite(eff_f[k]):
                lim = abs(float(eff_f[k]))
                motor["forcerange"] = _fmt([-lim, lim])
            ET.SubElement(actuator, "motor", motor)
            k += 1

    sensor = ET.SubElement(root, "sensor")
    for side in SIDES:
        ET.SubElement(sensor, "force", {"name": f"{side}_ft_force", "site": f"{side}_ft"})
        ET.SubElement(sensor, "torque", {"name": f"{side}_ft_torque", "site": f"{side}_ft"})

    # Keyframe q0: arm joints in MJCF order, then the payload's free joint (pos, quat w x y z).
    names = [j for spec in sides for j in spec.joints]
    q_by_name = dict(zip(names, q0f))
    qpos = [q_by_name[n] for n in arm_joints]
    qpos += list(root_from_payload[:3, 3]) + list(_quat_from_matrix(root_from_payload[:3, :3]))
    ET.SubElement(ET.SubElement(root, "keyframe"), "key", {"name": "q0", "qpos": _fmt(qpos)})

    ET.indent(root)
    hand_bodies = tuple(sorted(hand_body_side, key=hand_body_side.__getitem__))
    return _Built(
        mjcf=ET.tostring(root, encoding="unicode"),
        robot=robot,
        sides=sides,
        dofs=dofs,
        q0=q0f,
        grasp=grasp_a,
        root_from_payload=root_from_payload,
        hand_bodies=(hand_bodies[0], hand_bodies[1]),
        omitted_joints=tuple(
            j.get("name") for j in urdf.findall("joint") if child_of(j) not in placed or parent_of(j) not in placed
        ),  # type: ignore[misc]
        omitted_links=tuple(n for n in links if n not in placed),  # type: ignore[misc]
    )


# --------------------------------------------------------------------------------------------
# The twin
# --------------------------------------------------------------------------------------------


def _pose_from_pos_quat(pos: ArrayLike, quat: ArrayLike, mujoco: Any) -> FloatArray:
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=float))
    T = np.eye(4)
    T[:3, :3] = mat.reshape(3, 3)
    T[:3, 3] = pos
    return T


class MujocoTwin:
    """The robot and its welded payload simulated by MuJoCo.

    Built from the same arguments as :func:`build_mjcf` (by default the humanoid; another robot
    from the scenario file's ``[robot]`` table or ``robot=`` / ``arms=``). Arm arrays are per
    arm in :data:`SIDES` order, (2, n) when both arms have n joints (the humanoid: (2, 7)), else
    lists of two arrays; columns follow each arm's :attr:`joint_names`, mapped to MuJoCo by
    name. All quantities are in the root (= MuJoCo world) frame unless stated otherwise.

    Timing of the readings: after :meth:`step`, ``q``, ``qd``, ``payload_pose`` and ``time_s``
    are the state at the end of the step, while ``wrench_sensor`` / ``wrench_torso`` are the
    sensor values MuJoCo computed during that step, i.e. the wrench that acted over the step
    (evaluated at the step's initial state with the step's controls), the same convention as
    an impulse-based engine reporting impulse / dt.

    Attributes:
        model: the ``mujoco.MjModel``.
        data: the ``mujoco.MjData``.
        mjcf: the MJCF text the model was compiled from.
        robot: the :class:`bimanual.Robot` the model was built from.
        arm_names: the robot's arms holding the left and right side, ``[left, right]``.
        dofs: joints per arm, ``(n_left, n_right)``.
        joint_names: per side, the arm's joint names (the column order of arm arrays).
        sensor_links: per side, the URDF link the wrist sensor is at (the hand's root).
        hand_bodies: per side, the MuJoCo body carrying ``<side>_ft``: the sensor link, or the
            humanoid's ``<side>_hand`` (see the module docstring).
        omitted_joints: URDF joints not in the model (upstream of the root, or not on an arm
            chain, or below such a joint), in URDF order.
        omitted_links: URDF links not in the model (massless for the physics, as in Rapier).
    """

    def __init__(
        self,
        *,
        scenario: Scenario | str | os.PathLike[str],
        q0: ArrayLike | Sequence[ArrayLike],
        grasp: ArrayLike,
        kp: ArrayLike | Sequence[ArrayLike],
        kv: ArrayLike | Sequence[ArrayLike],
        robot: Robot | None = None,
        arms: Sequence[str] | None = None,
        sensor_frames: Sequence[str | None] | None = None,
        timestep_s: float = 1e-3,
        weld_solref: Sequence[float] = (0.002, 1.0),
        weld_solimp: Sequence[float] | None = None,
        effort_limit: ArrayLike | Sequence[ArrayLike] | None = None,
        gravity_m_s2: ArrayLike | None = None,
    ) -> None:
        mujoco = _import_mujoco()
        self._mj = mujoco
        self._scenario = _as_scenario(scenario)
        built = _build(
            scenario=scenario,
            q0=q0, grasp=grasp, kp=kp, kv=kv, robot=robot, arms=arms, sensor_frames=sensor_frames,
            timestep_s=timestep_s, weld_solref=weld_solref, weld_solimp=weld_solimp,
            effort_limit=effort_limit, gravity_m_s2=gravity_m_s2,
        )
        self.mjcf: str = built.mjcf
        self.robot: Robot = built.robot
        self.arm_names: list[str] = [s.arm for s in built.sides]
        self.dofs: tuple[int, int] = built.dofs
        self.joint_names: list[list[str]] = [list(s.joints) for s in built.sides]
        self.sensor_links: list[str] = [s.sensor for s in built.sides]
        self.hand_bodies: list[str] = list(built.hand_bodies)
        self.omitted_joints: tuple[str, ...] = built.omitted_joints
        self.omitted_links: tuple[str, ...] = built.omitted_links
        self._q0 = built.q0.copy()  # flat (n0 + n1,)
        self._grasp = built.grasp.copy()
        self._root_from_payload0 = built.root_from_payload
        self.model: _mujoco_t.MjModel = mujoco.MjModel.from_xml_string(self.mjcf)
        self.data: _mujoco_t.MjData = mujoco.MjData(self.model)
        m = self.model
        obj = mujoco.mjtObj

        def jid(name: str) -> int:
            i = mujoco.mj_name2id(m, obj.mjOBJ_JOINT, name)
            if i < 0:
                raise KeyError(name)
            return i

        def aid(name: str) -> int:
            i = mujoco.mj_name2id(m, obj.mjOBJ_ACTUATOR, name)
            if i < 0:
                raise KeyError(name)
            return i

        def sensor_adr(name: str) -> int:
            i = mujoco.mj_name2id(m, obj.mjOBJ_SENSOR, name)
            if i < 0:
                raise KeyError(name)
            return int(m.sensor_adr[i])

        names = [n for row in self.joint_names for n in row]  # flat, arm 0 first
        joints = np.array([jid(n) for n in names])
        self._qadr = m.jnt_qposadr[joints]  # flat (n0 + n1,)
        self._dadr = m.jnt_dofadr[joints]
        self._act_pos = np.array([aid(f"{n}_pos") for n in names])
        self._act_vel = np.array([aid(f"{n}_vel") for n in names])
        self._act_ff = np.array([aid(f"{n}_ff") for n in names])
        free = jid("payload_free")
        self._payload_qadr = int(m.jnt_qposadr[free])
        self._payload_dadr = int(m.jnt_dofadr[free])
        self.payload_body: int = mujoco.mj_name2id(m, obj.mjOBJ_BODY, "payload")
        # sensordata indices of [force; torque] per side, (2, 6)
        self._wrench_idx = np.array(
            [
                np.r_[sensor_adr(f"{side}_ft_force") + np.arange(3), sensor_adr(f"{side}_ft_torque") + np.arange(3)]
                for side in SIDES
            ]
        )
        self._ft_site = np.array([mujoco.mj_name2id(m, obj.mjOBJ_SITE, f"{side}_ft") for side in SIDES])
        self._tool_site = np.array([mujoco.mj_name2id(m, obj.mjOBJ_SITE, f"{side}_tool") for side in SIDES])
        self._key_q0 = mujoco.mj_name2id(m, obj.mjOBJ_KEY, "q0")
        self.reset()

    # ---------------------------------------------------------------------------------------

    def _arms(self, name: str, value: Any, **kw: Any) -> FloatArray:
        return _flat_arms(name, value, self.dofs, **kw)

    def reset(self) -> None:
        """Back to q0 at rest: arms at ``q0``, payload at ``FK_left(q0[0]) @ inv(grasp[0])``,
        zero velocities, time 0, servo targets ``q0``, zero feed-forward and zero
        ``xfrc_applied``; then ``mj_forward`` so the readings describe this state."""
        mj, m, d = self._mj, self.model, self.data
        mj.mj_resetDataKeyframe(m, d, self._key_q0)
        # Set by name as well (independent of the keyframe's qpos order).
        d.qpos[self._qadr] = self._q0
        T = self._root_from_payload0
        a = self._payload_qadr
        d.qpos[a : a + 3] = T[:3, 3]
        d.qpos[a + 3 : a + 7] = _quat_from_matrix(T[:3, :3])
        d.qvel[:] = 0.0
        d.ctrl[:] = 0.0
        d.ctrl[self._act_pos] = self._q0
        d.xfrc_applied[:] = 0.0
        mj.mj_forward(m, d)

    def set_controls(self, q_cmd: Any, qd_cmd: Any, tau_ff: Any) -> None:
        """Set the servo targets ``q_cmd`` (rad), ``qd_cmd`` (rad/s) and feed-forward torques
        ``tau_ff`` (N·m), each per arm ((2, n) or a list of two arrays), without stepping."""
        d = self.data
        d.ctrl[self._act_pos] = self._arms("q_cmd", q_cmd, scalar=False)
        d.ctrl[self._act_vel] = self._arms("qd_cmd", qd_cmd, scalar=False)
        d.ctrl[self._act_ff] = self._arms("tau_ff", tau_ff, scalar=False)

    def step(self, q_cmd: Any, qd_cmd: Any, tau_ff: Any) -> None:
        """One ``mj_step`` with joint torque ``kp (q_cmd - q) + kv (qd_cmd - qd) + tau_ff``.

        Args:
            q_cmd: joint position targets (rad), per arm ((2, n) or a list of two arrays).
            qd_cmd: joint velocity targets (rad/s), per arm.
            tau_ff: feed-forward joint torques (N·m), per arm.
        """
        self.set_controls(q_cmd, qd_cmd, tau_ff)
        self._mj.mj_step(self.model, self.data)

    def simulate(self, q_cmd: Any, qd_cmd: Any, tau_ff: Any) -> dict[str, Any]:
        """Run K steps with per-step controls and record after each step.

        Args:
            q_cmd, qd_cmd, tau_ff: per-step controls (rad, rad/s, N·m): (K, 2, n) arrays when
                both arms have n joints, or lists of two (K, n_i) arrays, or (K, n0 + n1).

        Returns:
            ``time_s`` (K,) s, ``q`` rad and ``qd`` rad/s ((K, 2, n), or lists of two (K, n_i)
            arrays for arms of different joint counts), ``payload_pose`` (K, 4, 4)
            root_from_payload, ``wrench_sensor`` (K, 2, 6) and ``wrench_torso`` (K, 2, 6)
            [force N; torque N·m] (see the class docstring for their timing).
        """
        qc = self._arms("q_cmd", q_cmd, batch=True)
        qdc = self._arms("qd_cmd", qd_cmd, batch=True)
        tf = self._arms("tau_ff", tau_ff, batch=True)
        if qdc.shape != qc.shape or tf.shape != qc.shape:
            raise ShapeError(f"q_cmd, qd_cmd, tau_ff must have the same K; got {len(qc)}, {len(qdc)}, {len(tf)}")
        K, N = qc.shape
        q, qd = np.empty((K, N)), np.empty((K, N))
        out: dict[str, Any] = {
            "time_s": np.empty(K),
            "payload_pose": np.empty((K, 4, 4)),
            "wrench_sensor": np.empty((K, 2, 6)),
            "wrench_torso": np.empty((K, 2, 6)),
        }
        mj, m, d = self._mj, self.model, self.data
        for k in range(K):
            d.ctrl[self._act_pos] = qc[k]
            d.ctrl[self._act_vel] = qdc[k]
            d.ctrl[self._act_ff] = tf[k]
            mj.mj_step(m, d)
            out["time_s"][k] = d.time
            q[k] = d.qpos[self._qadr]
            qd[k] = d.qvel[self._dadr]
            out["payload_pose"][k] = self.payload_pose
            ws = self.wrench_sensor
            out["wrench_sensor"][k] = ws
            out["wrench_torso"][k] = self._rotate(ws)
        out["q"] = _pack(q, self.dofs)
        out["qd"] = _pack(qd, self.dofs)
        return out

    # ---------------------------------------------------------------------------------------

    @property
    def arm_qpos_adr(self) -> Any:
        """Indices into ``data.qpos`` of the arm joints, per arm ((2, n) or a list of two)."""
        return _pack(self._qadr.copy(), self.dofs)

    @property
    def arm_dof_adr(self) -> Any:
        """Indices into ``data.qvel`` (and ``qacc``, ``qfrc_*``) of the arm joints, per arm."""
        return _pack(self._dadr.copy(), self.dofs)

    @property
    def time_s(self) -> float:
        """Simulated time (s) since :meth:`reset`."""
        return float(self.data.time)

    @property
    def q(self) -> ArmArrays:
        """Arm joint angles (rad), per arm ((2, n) or a list of two arrays)."""
        return _pack(self.data.qpos[self._qadr].copy(), self.dofs)

    @property
    def qd(self) -> ArmArrays:
        """Arm joint velocities (rad/s), per arm."""
        return _pack(self.data.qvel[self._dadr].copy(), self.dofs)

    @property
    def payload_pose(self) -> FloatArray:
        """``root_from_payload`` (4, 4) of the free payload body."""
        a = self._payload_qadr
        qp = self.data.qpos
        return _pose_from_pos_quat(qp[a : a + 3], qp[a + 3 : a + 7], self._mj)

    @property
    def payload_twist(self) -> FloatArray:
        """Payload [linear velocity of its origin (m/s), root axes; angular velocity (rad/s),
        payload axes] (6,), MuJoCo's free-joint ``qvel`` convention."""
        a = self._payload_dadr
        return self.data.qvel[a : a + 6].copy()

    @property
    def wrench_sensor(self) -> FloatArray:
        """(2, 6) [force (N); torque (N·m)] that the rest of each arm exerts on its hand subtree
        (hand plus the welded payload), in each F/T sensor frame's axes, torque about the sensor
        origin."""
        return self.data.sensordata[self._wrench_idx]

    def _rotate(self, w: FloatArray) -> FloatArray:
        # After mj_step, site_xmat still holds the kinematics of the step's initial state, which
        # is the state the sensors were evaluated at (after mj_forward both are current).
        R = self.data.site_xmat[self._ft_site].reshape(2, 3, 3)
        return np.einsum("sij,skj->ski", R, w.reshape(2, 2, 3)).reshape(2, 6)

    @property
    def wrench_torso(self) -> FloatArray:
        """:attr:`wrench_sensor` with its axes rotated to the root (MuJoCo world; the humanoid's
        torso) frame, still about the sensor origin, (2, 6) [force (N); torque (N·m)]."""
        return self._rotate(self.wrench_sensor)

    def _site_poses(self, sites: NDArray[np.intp]) -> FloatArray:
        d = self.data
        T = np.tile(np.eye(4), (2, 1, 1))
        T[:, :3, :3] = d.site_xmat[sites].reshape(2, 3, 3)
        T[:, :3, 3] = d.site_xpos[sites]
        return T

    @property
    def sensor_poses(self) -> FloatArray:
        """``root_from_<side>_ft`` (2, 4, 4) at the state the sensors were evaluated at (after
        :meth:`step` that is the step's initial state, MuJoCo's ``site_xpos/xmat``)."""
        return self._site_poses(self._ft_site)

    @property
    def tool_poses(self) -> FloatArray:
        """``root_from_<side>_tool`` (2, 4, 4), the tip frames, from MuJoCo's ``site_xpos/xmat``
        (current after ``mj_kinematics`` / ``mj_forward``; after :meth:`step`, the step's
        initial state)."""
        return self._site_poses(self._tool_site)

    def __repr__(self) -> str:
        m = self.model
        return (
            f"MujocoTwin(scenario={self._scenario.name!r}, robot={self.robot.name!r}, arms={self.arm_names}, "
            f"dofs={self.dofs}, nq={m.nq}, nv={m.nv}, nu={m.nu}, "
            f"dt={m.opt.timestep!r} s, payload={float(m.body_mass[self.payload_body])!r} kg, "
            f"t={self.time_s:.6f} s)"
        )
