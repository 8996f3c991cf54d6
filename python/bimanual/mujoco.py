"""An independent MuJoCo model ("twin") of the humanoid holding a welded payload.

The twin is the independent check of the Rapier co-simulation: the MJCF is written here from
the bundled URDF text (``bimanual.assets.text("robots/humanoid.urdf")``, parsed with
:mod:`xml.etree`, not with MuJoCo's URDF import, which fuses fixed links), the payload is a free
body welded to both tool frames, and each arm joint is driven by a PD servo plus a feed-forward
torque.

Frames and units: SI throughout (m, rad, s, kg, N, N·m). The MuJoCo world frame *is* the torso
frame (x forward, y left, z up); the torso is fixed at the world origin. Poses are 4x4
homogeneous transforms ``a_from_b``. Arm arrays are (2, 7): row 0 the left arm, row 1 the right
arm, columns joints 1..7, always mapped by joint name (``left_j1`` .. ``right_j7``).

Model layout:

- one body per URDF link that has an ``<inertial>`` (jointless if its parent joint is fixed);
  massless links (``<side>_base``, ``<side>_ft_sensor``, ``<side>_tool``) become sites, named
  after the link, on the nearest body above them;
- the hand ``<side>_hand`` is its own jointless child body of ``<side>_link7`` whose frame is the
  F/T sensor frame; it carries the site ``<side>_ft`` and the sensors ``<side>_ft_force`` /
  ``<side>_ft_torque``, which read the wrench that link 7 exerts on the hand subtree (hand plus
  whatever is welded to it), in the sensor frame's axes, about the sensor origin;
- the payload is a free body with sites ``payload_left`` / ``payload_right`` at the grasp frames,
  welded (``<equality><weld>``) to the ``<side>_tool`` sites;
- per arm joint three actuators, ``<joint>_pos`` (kp), ``<joint>_vel`` (kv) and ``<joint>_ff``
  (motor), so the joint torque is ``kp (q* - q) + kv (qd* - qd) + tau_ff``.

MuJoCo is a test extra (``pip install bimanual[test]``); it is imported when a model is built.

>>> import numpy as np, bimanual
>>> from bimanual.mujoco import MujocoTwin
>>> r = bimanual.run("paper-rmpc", level="position", progress=False)
>>> twin = MujocoTwin(scenario="paper-rmpc", q0=r.q[0], grasp=r.grasp, kp=5000.0, kv=100.0)
>>> z = np.zeros((2, 7))
>>> twin.step(r.q[0], z, z)
>>> twin.wrench_torso.shape
(2, 6)
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import assets
from ._core import Robot, Scenario

if TYPE_CHECKING:  # pragma: no cover
    import mujoco as _mujoco_t

__all__ = ["build_mjcf", "MujocoTwin", "SIDES", "GRAVITY_M_S2"]

FloatArray = NDArray[np.float64]

SIDES: tuple[str, str] = ("left", "right")
"""Arm order of every (2, ...) array: row 0 left, row 1 right."""

GRAVITY_M_S2: float = 9.81
"""Gravity magnitude of the model; gravity points along the torso's -z."""

_URDF_ASSET = "robots/humanoid.urdf"
_ROOT_LINK = "torso"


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


def _per_joint(name: str, value: ArrayLike | None, default: float | None = None) -> FloatArray:
    """A scalar, (14,) or (2, 7) per-joint parameter as a (2, 7) float array."""
    if value is None:
        if default is None:
            raise ValueError(f"{name} is required")
        value = default
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        a = np.full((2, 7), float(a))
    elif a.size == 14:
        a = a.reshape(2, 7)
    else:
        raise ValueError(f"{name} must be a scalar, (14,) or (2, 7) array, got shape {a.shape}")
    ok = ~np.isnan(a) if name == "effort_limit" else np.isfinite(a)  # inf = no effort limit
    if not np.all(ok):
        raise ValueError(f"{name} must be finite")
    return a


def _as_scenario(scenario: Scenario | str) -> Scenario:
    return scenario if isinstance(scenario, Scenario) else Scenario.load(scenario)


def _payload_params(scenario: Scenario) -> tuple[FloatArray, float, FloatArray]:
    p = scenario.payload
    size = np.asarray(p["size_m"], dtype=float).reshape(3)
    mass = float(p["mass_kg"])
    inertia = np.asarray(p["inertia_kg_m2"], dtype=float).reshape(3, 3)
    return size, mass, inertia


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
    else:  # meshes and others are not used by the humanoid
        return None
    attrs.update(_pose_attrs(_origin(visual.find("origin"))))
    if rgba is not None:
        attrs["rgba"] = rgba
    return ET.Element("geom", attrs)


def _inertial_from_urdf(inertial: ET.Element) -> ET.Element:
    """MJCF ``<inertial>``: mass, COM and the inertia about the COM rotated into link axes."""
    mass = float(inertial.find("mass").get("value"))  # type: ignore[union-attr]
    T = _origin(inertial.find("origin"))
    i = inertial.find("inertia")
    assert i is not None
    g = lambda k: float(i.get(k, "0"))  # noqa: E731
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
    return ET.Element("inertial", {"pos": _fmt(T[:3, 3]), "mass": repr(mass), "fullinertia": _fmt(full)})


def build_mjcf(
    *,
    scenario: Scenario | str,
    q0: ArrayLike,
    grasp: ArrayLike,
    kp: ArrayLike,
    kv: ArrayLike,
    timestep_s: float = 1e-3,
    weld_solref: Sequence[float] = (0.002, 1.0),
    weld_solimp: Sequence[float] | None = None,
    effort_limit: ArrayLike | None = None,
) -> str:
    """The MJCF text of the humanoid with the scenario's payload welded to both tools.

    Args:
        scenario: a :class:`bimanual.Scenario` or a scenario name/path; only its ``payload``
            (``size_m`` (3,) m, ``mass_kg`` kg, ``inertia_kg_m2`` (3, 3) about the COM in the
            payload frame) is used.
        q0: (2, 7) initial joint angles (rad), rows left/right. Written to the keyframe ``q0``.
        grasp: (2, 4, 4) ``payload_from_hand`` (hand = tool frame) of the left and right grasp.
            The payload starts at ``torso_from_payload = FK_left(q0[0]) @ inv(grasp[0])``; the
            weld sites ``payload_left`` / ``payload_right`` sit at ``grasp[0]`` / ``grasp[1]``.
        kp: position gain (N·m/rad), scalar, (14,) or (2, 7).
        kv: velocity gain (N·m·s/rad), scalar, (14,) or (2, 7).
        timestep_s: integrator step (s); the integrator is ``implicitfast``.
        weld_solref: ``(timeconst_s, dampratio)`` of both welds (MuJoCo clamps timeconst to at
            least 2 timesteps).
        weld_solimp: optional ``solimp`` of both welds, ``(dmin, dmax, width_m[, midpoint,
            power])``; default MuJoCo's (0.9, 0.95, 0.001, 0.5, 2). The static stiffness of a
            soft weld is ``k d / ((1 - d) A)`` (A the weld's effective inverse inertia), so the
            default d = 0.9 leaves the welds' rotation compliant (about 1.6e-3 rad under the
            ~10 N·m each hand carries in the paper's hold). d near 1 is stiffer but, at
            dt = 1 ms with the light wrist links, unstable (seen with (0.99, 0.999, 0.001)).
        effort_limit: optional per-joint bound (N·m) on the feed-forward motor (``forcerange``
            of ``<joint>_ff``); default unlimited. The PD actuators are never clamped.

    Returns:
        The MJCF document as a string (``<compiler angle="radian">``; world frame = torso).
    """
    sc = _as_scenario(scenario)
    q0a = np.asarray(q0, dtype=float).reshape(2, 7)
    grasp_a = np.asarray(grasp, dtype=float).reshape(2, 4, 4)
    kp_a = _per_joint("kp", kp)
    kv_a = _per_joint("kv", kv)
    eff_a = None if effort_limit is None else _per_joint("effort_limit", effort_limit)
    if timestep_s <= 0.0 or not math.isfinite(timestep_s):
        raise ValueError("timestep_s must be positive")
    solref = [float(v) for v in weld_solref]
    if len(solref) != 2:
        raise ValueError("weld_solref must be (timeconst_s, dampratio)")
    solimp = None if weld_solimp is None else [float(v) for v in weld_solimp]
    if solimp is not None and not 3 <= len(solimp) <= 5:
        raise ValueError("weld_solimp must have 3 to 5 numbers")
    size, mass, inertia = _payload_params(sc)

    urdf = ET.fromstring(assets.text(_URDF_ASSET))
    materials = {
        m.get("name"): m.find("color").get("rgba")  # type: ignore[union-attr]
        for m in urdf.findall("material")
        if m.find("color") is not None
    }
    links = {link.get("name"): link for link in urdf.findall("link")}
    children: dict[str, list[ET.Element]] = {}
    for joint in urdf.findall("joint"):
        children.setdefault(joint.find("parent").get("link"), []).append(joint)  # type: ignore[union-attr]

    root = ET.Element("mujoco", {"model": urdf.get("name", "humanoid") + "_twin"})
    # Radians (MJCF defaults to degrees); inertias only from the <inertial> elements.
    ET.SubElement(root, "compiler", {"angle": "radian", "autolimits": "true", "inertiafromgeom": "false"})
    option = {
        "timestep": repr(float(timestep_s)),
        "gravity": f"0 0 {-GRAVITY_M_S2!r}",
        "integrator": "implicitfast",
    }
    ET.SubElement(root, "option", option)
    worldbody = ET.SubElement(root, "worldbody")

    arm_joints: list[str] = []  # in MJCF (qpos) order

    def link_rgba(link: ET.Element, visual: ET.Element) -> str | None:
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
        inertial = link.find("inertial")
        jtype = "fixed" if joint is None else joint.get("type")
        if jtype not in ("fixed", "revolute"):
            raise ValueError(f"joint type {jtype!r} of the joint to {link_name!r} is not supported")
        if inertial is None and jtype == "revolute":
            raise ValueError(f"link {link_name!r} moves but has no mass")
        if inertial is None and parent_body is not worldbody:
            # A massless frame: a site on the nearest body above it.
            add_site(parent_body, link_name, T_body_link)
            body, T_body = parent_body, T_body_link
        else:
            body = ET.SubElement(parent_body, "body", {"name": link_name, **_pose_attrs(T_body_link)})
            T_body = np.eye(4)
            if jtype == "revolute":
                assert joint is not None
                axis_el = joint.find("axis")
                axis_txt = "1 0 0" if axis_el is None else axis_el.get("xyz", "1 0 0")  # URDF default: x
                axis = np.array([float(v) for v in axis_txt.split()])
                limit = joint.find("limit")
                if limit is None:
                    raise ValueError(f"revolute joint {joint.get('name')!r} has no <limit>")
                name = joint.get("name")
                ET.SubElement(
                    body,
                    "joint",
                    {
                        "name": name,
                        "type": "hinge",
                        "axis": _fmt(axis / np.linalg.norm(axis)),
                        "range": _fmt([float(limit.get("lower")), float(limit.get("upper"))]),
                        "damping": "0",
                        "armature": "0",
                        "frictionloss": "0",
                    },
                )
                arm_joints.append(name)  # type: ignore[arg-type]
            if inertial is not None:
                body.append(_inertial_from_urdf(inertial))
            for k, visual in enumerate(link.findall("visual")):
                geom = _geom_from_urdf(visual, f"{link_name}_geom{k}", link_rgba(link, visual))
                if geom is not None:
                    body.append(geom)
            if link_name.endswith("_hand"):
                side = link_name[: -len("_hand")]
                # The F/T sensor site is the hand body's own frame (the hand is attached at the
                # sensor frame by an identity fixed joint); the sensors read link7 -> hand.
                add_site(body, f"{side}_ft", np.eye(4), 0.012)
        for child_joint in children.get(link_name, []):
            child = child_joint.find("child").get("link")  # type: ignore[union-attr]
            T_child = T_body @ _origin(child_joint.find("origin"))
            add_link(body, child, T_child, child_joint)  # type: ignore[arg-type]

    # Torso: a static body at the world origin (world frame = torso frame).
    add_link(worldbody, _ROOT_LINK, np.eye(4), None)

    # Check the hands are attached at the sensor frame, as the sensor site assumes.
    parent_of = {j.find("child").get("link"): j for j in urdf.findall("joint")}  # type: ignore[union-attr]
    for side in SIDES:
        hj = parent_of.get(f"{side}_hand")
        if (
            hj is None
            or hj.get("type") != "fixed"
            or hj.find("parent").get("link") != f"{side}_ft_sensor"  # type: ignore[union-attr]
            or not np.array_equal(_origin(hj.find("origin")), np.eye(4))
        ):
            raise ValueError(f"{side}_hand must hang from {side}_ft_sensor by an identity fixed joint")

    # Payload: free body at FK_left(q0[0]) @ inv(grasp[0]).
    left = Robot.humanoid().arm("left")
    torso_from_payload = left.fk(q0a[0]) @ _inv(grasp_a[0])
    payload = ET.SubElement(worldbody, "body", {"name": "payload", **_pose_attrs(torso_from_payload)})
    ET.SubElement(payload, "freejoint", {"name": "payload_free"})
    full = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
    ET.SubElement(payload, "inertial", {"pos": "0 0 0", "mass": repr(mass), "fullinertia": _fmt(full)})
    box = {"name": "payload_geom", "type": "box", "size": _fmt(size / 2.0), "contype": "0", "conaffinity": "0"}
    ET.SubElement(payload, "geom", {**box, "rgba": "0.35 0.75 0.35 0.6", "group": "1"})
    for i, side in enumerate(SIDES):
        add_site(payload, f"payload_{side}", grasp_a[i], 0.012)

    equality = ET.SubElement(root, "equality")
    for side in SIDES:
        weld = {"name": f"{side}_grasp", "site1": f"{side}_tool", "site2": f"payload_{side}"}
        weld["solref"] = _fmt(solref)
        if solimp is not None:
            weld["solimp"] = _fmt(solimp)
        ET.SubElement(equality, "weld", weld)

    expected = [f"{side}_j{i}" for side in SIDES for i in range(1, 8)]
    if sorted(arm_joints) != sorted(expected):
        raise ValueError(f"URDF joints {arm_joints} are not {expected}")

    actuator = ET.SubElement(root, "actuator")
    for s, side in enumerate(SIDES):
        for i in range(7):
            j = f"{side}_j{i + 1}"
            ET.SubElement(actuator, "position", {"name": f"{j}_pos", "joint": j, "kp": repr(float(kp_a[s, i]))})
            ET.SubElement(actuator, "velocity", {"name": f"{j}_vel", "joint": j, "kv": repr(float(kv_a[s, i]))})
            motor = {"name": f"{j}_ff", "joint": j, "gear": "1"}
            if eff_a is not None and math.isfinite(eff_a[s, i]):
                lim = abs(float(eff_a[s, i]))
                motor["forcerange"] = _fmt([-lim, lim])
            ET.SubElement(actuator, "motor", motor)

    sensor = ET.SubElement(root, "sensor")
    for side in SIDES:
        ET.SubElement(sensor, "force", {"name": f"{side}_ft_force", "site": f"{side}_ft"})
        ET.SubElement(sensor, "torque", {"name": f"{side}_ft_torque", "site": f"{side}_ft"})

    # Keyframe q0: arm joints in MJCF order, then the payload's free joint (pos, quat w x y z).
    q_by_name = {f"{side}_j{i + 1}": q0a[s, i] for s, side in enumerate(SIDES) for i in range(7)}
    qpos = [q_by_name[n] for n in arm_joints]
    qpos += list(torso_from_payload[:3, 3]) + list(_quat_from_matrix(torso_from_payload[:3, :3]))
    ET.SubElement(ET.SubElement(root, "keyframe"), "key", {"name": "q0", "qpos": _fmt(qpos)})

    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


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
    """The humanoid and its welded payload simulated by MuJoCo.

    Built from the same arguments as :func:`build_mjcf`. Arm arrays are (2, 7), rows left/right,
    mapped to MuJoCo by joint name. All quantities are in the torso (= MuJoCo world) frame
    unless stated otherwise.

    Timing of the readings: after :meth:`step`, ``q``, ``qd``, ``payload_pose`` and ``time_s``
    are the state at the end of the step, while ``wrench_sensor`` / ``wrench_torso`` are the
    sensor values MuJoCo computed during that step, i.e. the wrench that acted over the step
    (evaluated at the step's initial state with the step's controls), the same convention as
    an impulse-based engine reporting impulse / dt.

    Attributes:
        model: the ``mujoco.MjModel``.
        data: the ``mujoco.MjData``.
        mjcf: the MJCF text the model was compiled from.
    """

    def __init__(
        self,
        *,
        scenario: Scenario | str,
        q0: ArrayLike,
        grasp: ArrayLike,
        kp: ArrayLike,
        kv: ArrayLike,
        timestep_s: float = 1e-3,
        weld_solref: Sequence[float] = (0.002, 1.0),
        weld_solimp: Sequence[float] | None = None,
        effort_limit: ArrayLike | None = None,
    ) -> None:
        mujoco = _import_mujoco()
        self._mj = mujoco
        self._scenario = _as_scenario(scenario)
        self._q0 = np.asarray(q0, dtype=float).reshape(2, 7).copy()
        self._grasp = np.asarray(grasp, dtype=float).reshape(2, 4, 4).copy()
        self.mjcf: str = build_mjcf(
            scenario=self._scenario,
            q0=self._q0,
            grasp=self._grasp,
            kp=kp,
            kv=kv,
            timestep_s=timestep_s,
            weld_solref=weld_solref,
            weld_solimp=weld_solimp,
            effort_limit=effort_limit,
        )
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

        names = [[f"{side}_j{i + 1}" for i in range(7)] for side in SIDES]
        joints = np.array([[jid(n) for n in row] for row in names])
        self._qadr = m.jnt_qposadr[joints]  # (2, 7)
        self._dadr = m.jnt_dofadr[joints]  # (2, 7)
        self._act_pos = np.array([[aid(f"{n}_pos") for n in row] for row in names])
        self._act_vel = np.array([[aid(f"{n}_vel") for n in row] for row in names])
        self._act_ff = np.array([[aid(f"{n}_ff") for n in row] for row in names])
        free = jid("payload_free")
        self._payload_qadr = int(m.jnt_qposadr[free])
        self._payload_dadr = int(m.jnt_dofadr[free])
        self.payload_body: int = mujoco.mj_name2id(m, obj.mjOBJ_BODY, "payload")
        # sensordata indices of [force; torque] per arm, (2, 6)
        self._wrench_idx = np.array(
            [
                np.r_[sensor_adr(f"{side}_ft_force") + np.arange(3), sensor_adr(f"{side}_ft_torque") + np.arange(3)]
                for side in SIDES
            ]
        )
        self._ft_site = np.array([mujoco.mj_name2id(m, obj.mjOBJ_SITE, f"{side}_ft") for side in SIDES])
        self._key_q0 = mujoco.mj_name2id(m, obj.mjOBJ_KEY, "q0")
        self._torso_from_payload0 = Robot.humanoid().arm("left").fk(self._q0[0]) @ _inv(self._grasp[0])
        self.reset()

    # ---------------------------------------------------------------------------------------

    def reset(self) -> None:
        """Back to q0 at rest: arms at ``q0``, payload at ``FK_left(q0[0]) @ inv(grasp[0])``,
        zero velocities, time 0, servo targets ``q0``, zero feed-forward and zero
        ``xfrc_applied``; then ``mj_forward`` so the readings describe this state."""
        mj, m, d = self._mj, self.model, self.data
        mj.mj_resetDataKeyframe(m, d, self._key_q0)
        # Set by name as well (independent of the keyframe's qpos order).
        d.qpos[self._qadr] = self._q0
        T = self._torso_from_payload0
        a = self._payload_qadr
        d.qpos[a : a + 3] = T[:3, 3]
        d.qpos[a + 3 : a + 7] = _quat_from_matrix(T[:3, :3])
        d.qvel[:] = 0.0
        d.ctrl[:] = 0.0
        d.ctrl[self._act_pos] = self._q0
        d.xfrc_applied[:] = 0.0
        mj.mj_forward(m, d)

    def set_controls(self, q_cmd: ArrayLike, qd_cmd: ArrayLike, tau_ff: ArrayLike) -> None:
        """Set the servo targets ``q_cmd`` (rad), ``qd_cmd`` (rad/s) and feed-forward torques
        ``tau_ff`` (N·m), each (2, 7), without stepping."""
        d = self.data
        d.ctrl[self._act_pos] = np.asarray(q_cmd, dtype=float).reshape(2, 7)
        d.ctrl[self._act_vel] = np.asarray(qd_cmd, dtype=float).reshape(2, 7)
        d.ctrl[self._act_ff] = np.asarray(tau_ff, dtype=float).reshape(2, 7)

    def step(self, q_cmd: ArrayLike, qd_cmd: ArrayLike, tau_ff: ArrayLike) -> None:
        """One ``mj_step`` with joint torque ``kp (q_cmd - q) + kv (qd_cmd - qd) + tau_ff``.

        Args:
            q_cmd: (2, 7) joint position targets (rad).
            qd_cmd: (2, 7) joint velocity targets (rad/s).
            tau_ff: (2, 7) feed-forward joint torques (N·m).
        """
        self.set_controls(q_cmd, qd_cmd, tau_ff)
        self._mj.mj_step(self.model, self.data)

    def simulate(self, q_cmd: ArrayLike, qd_cmd: ArrayLike, tau_ff: ArrayLike) -> dict[str, FloatArray]:
        """Run K steps with per-step controls and record after each step.

        Args:
            q_cmd, qd_cmd, tau_ff: (K, 2, 7) arrays (rad, rad/s, N·m).

        Returns:
            ``time_s`` (K,) s, ``q`` (K, 2, 7) rad, ``qd`` (K, 2, 7) rad/s,
            ``payload_pose`` (K, 4, 4) torso_from_payload, ``wrench_sensor`` (K, 2, 6) and
            ``wrench_torso`` (K, 2, 6) [force N; torque N·m] (see the class docstring for their
            timing).
        """
        qc = np.asarray(q_cmd, dtype=float)
        qdc = np.asarray(qd_cmd, dtype=float)
        tf = np.asarray(tau_ff, dtype=float)
        if qc.ndim != 3 or qc.shape[1:] != (2, 7) or qdc.shape != qc.shape or tf.shape != qc.shape:
            raise ValueError(f"q_cmd, qd_cmd, tau_ff must all be (K, 2, 7); got {qc.shape}, {qdc.shape}, {tf.shape}")
        K = qc.shape[0]
        out = {
            "time_s": np.empty(K),
            "q": np.empty((K, 2, 7)),
            "qd": np.empty((K, 2, 7)),
            "payload_pose": np.empty((K, 4, 4)),
            "wrench_sensor": np.empty((K, 2, 6)),
            "wrench_torso": np.empty((K, 2, 6)),
        }
        for k in range(K):
            self.step(qc[k], qdc[k], tf[k])
            out["time_s"][k] = self.data.time
            out["q"][k] = self.q
            out["qd"][k] = self.qd
            out["payload_pose"][k] = self.payload_pose
            ws = self.wrench_sensor
            out["wrench_sensor"][k] = ws
            out["wrench_torso"][k] = self._rotate(ws)
        return out

    # ---------------------------------------------------------------------------------------

    @property
    def arm_qpos_adr(self) -> NDArray[np.intp]:
        """(2, 7) indices into ``data.qpos`` of ``left_j1..7`` / ``right_j1..7``."""
        return self._qadr.copy()

    @property
    def arm_dof_adr(self) -> NDArray[np.intp]:
        """(2, 7) indices into ``data.qvel`` (and ``qacc``, ``qfrc_*``) of the arm joints."""
        return self._dadr.copy()

    @property
    def time_s(self) -> float:
        """Simulated time (s) since :meth:`reset`."""
        return float(self.data.time)

    @property
    def q(self) -> FloatArray:
        """Arm joint angles (rad), (2, 7)."""
        return self.data.qpos[self._qadr].copy()

    @property
    def qd(self) -> FloatArray:
        """Arm joint velocities (rad/s), (2, 7)."""
        return self.data.qvel[self._dadr].copy()

    @property
    def payload_pose(self) -> FloatArray:
        """``torso_from_payload`` (4, 4) of the free payload body."""
        a = self._payload_qadr
        qp = self.data.qpos
        return _pose_from_pos_quat(qp[a : a + 3], qp[a + 3 : a + 7], self._mj)

    @property
    def payload_twist(self) -> FloatArray:
        """Payload [linear velocity of its origin (m/s), torso axes; angular velocity (rad/s),
        payload axes] (6,), MuJoCo's free-joint ``qvel`` convention."""
        a = self._payload_dadr
        return self.data.qvel[a : a + 6].copy()

    @property
    def wrench_sensor(self) -> FloatArray:
        """(2, 6) [force (N); torque (N·m)] that link 7 exerts on the hand subtree (hand plus
        the welded payload), in each F/T sensor frame's axes, torque about the sensor origin."""
        return self.data.sensordata[self._wrench_idx]

    def _rotate(self, w: FloatArray) -> FloatArray:
        # After mj_step, site_xmat still holds the kinematics of the step's initial state, which
        # is the state the sensors were evaluated at (after mj_forward both are current).
        R = self.data.site_xmat[self._ft_site].reshape(2, 3, 3)
        return np.einsum("sij,skj->ski", R, w.reshape(2, 2, 3)).reshape(2, 6)

    @property
    def wrench_torso(self) -> FloatArray:
        """:attr:`wrench_sensor` with its axes rotated to the torso frame (still about the sensor
        origin), (2, 6) [force (N); torque (N·m)]."""
        return self._rotate(self.wrench_sensor)

    @property
    def sensor_poses(self) -> FloatArray:
        """``torso_from_<side>_ft_sensor`` (2, 4, 4) at the state the sensors were evaluated at
        (after :meth:`step` that is the step's initial state, MuJoCo's ``site_xpos/xmat``)."""
        d = self.data
        T = np.tile(np.eye(4), (2, 1, 1))
        T[:, :3, :3] = d.site_xmat[self._ft_site].reshape(2, 3, 3)
        T[:, :3, 3] = d.site_xpos[self._ft_site]
        return T

    def __repr__(self) -> str:
        m = self.model
        return (
            f"MujocoTwin(scenario={self._scenario.name!r}, nq={m.nq}, nv={m.nv}, nu={m.nu}, "
            f"dt={m.opt.timestep!r} s, payload={float(m.body_mass[self.payload_body])!r} kg, "
            f"t={self.time_s:.6f} s)"
        )
