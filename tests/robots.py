"""Robots other than the built-in humanoid, for tests: TALOS, Baxter, a dual UR5 and a dual Panda.

The URDFs come from the ``example-robot-data`` wheel (a cmeel package: no Python module, the
files sit under ``<site-packages>/cmeel.prefix/share/example-robot-data/robots``). Tests that
use them are skipped when it is not installed.

Units: metres, radians. Poses are 4x4 homogeneous transforms; ``a_from_b`` maps coordinates in
frame b to frame a. "Root" is the common base link of the two chains (the arms' ``base_frame``),
x forward, y to the robot's left, z up (gravity along -z).
"""

import copy
import importlib.metadata
import pathlib
import xml.etree.ElementTree as ET

import numpy as np
import pytest

ROBOTS_DIR = "cmeel.prefix/share/example-robot-data/robots"

ARMS_TALOS = {"left": ("torso_2_link", "arm_left_7_link"), "right": ("torso_2_link", "arm_right_7_link")}
ARMS_BAXTER = {"left": ("torso", "left_gripper"), "right": ("torso", "right_gripper")}
ARMS_DUAL_UR5 = {"left": ("base", "left_tool0"), "right": ("base", "right_tool0")}

DUAL_UR5_MOUNT_Y = 0.35
"""The UR5 bases (``<side>_base_link``) sit at y = ±0.35 m in ``base``, unrotated."""


def _robot_file(relative):
    """The installed example-robot-data file ``robots/<relative>``; skips the test if absent."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        pytest.skip("example-robot-data is not installed (pip install example-robot-data)")
    path = pathlib.Path(dist.locate_file(f"{ROBOTS_DIR}/{relative}"))
    if not path.is_file():
        pytest.skip(f"example-robot-data {dist.version} has no {relative}")
    return path


def talos_urdf():
    """TALOS (PAL Robotics), ``talos_reduced.urdf``: URDF root ``base_link``; the arm chains
    start at ``torso_2_link``, after the two torso joints (with those at 0 it is parallel to
    ``base_link``, 0.0722 m above it)."""
    return _robot_file("talos_data/robots/talos_reduced.urdf")


def baxter_urdf():
    """Baxter (Rethink Robotics): URDF root ``base``, joined to ``torso`` by a fixed identity
    joint."""
    return _robot_file("baxter_description/urdf/baxter.urdf")


def ur5_urdf():
    """One UR5 (Universal Robots), ``ur5_robot.urdf``: root ``world``, tool flange ``tool0``."""
    return _robot_file("ur_description/urdf/ur5_robot.urdf")


def panda_urdf():
    """One Franka Panda, ``panda.urdf``: root ``panda_link0``, flange ``panda_link8``, hand TCP
    ``panda_hand_tcp``; the two fingers (the second mimics the first) are off the arm."""
    return _robot_file("panda_description/urdf/panda.urdf")


def _dual_urdf(source, name, arm_base, directory, mount_y):
    """Two copies of the robot in ``source`` on a massless root ``base``, every link and joint
    name (and mimic) prefixed ``left_`` or ``right_``, each copy's ``arm_base`` fixed at
    y = ±``mount_y`` in ``base``, unrotated. Inertials, limits, axes and dynamics are kept;
    visuals, collisions (mesh paths that would not resolve), transmissions, gazebo tags and a
    ``world`` link are dropped. Writes ``<name>.urdf`` into ``directory``; returns its path."""
    src = ET.parse(source).getroot()
    robot = ET.Element("robot", name=name)
    ET.SubElement(robot, "link", name="base")
    for side, y in (("left", mount_y), ("right", -mount_y)):
        for link in src.findall("link"):
            if link.get("name") == "world":
                continue
            new = ET.SubElement(robot, "link", name=f"{side}_{link.get('name')}")
            for inertial in link.findall("inertial"):
                new.append(copy.deepcopy(inertial))
        for joint in src.findall("joint"):
            if joint.find("parent").get("link") == "world":
                continue
            new = ET.SubElement(robot, "joint", name=f"{side}_{joint.get('name')}", type=joint.get("type"))
            for child in joint:
                if child.tag in ("parent", "child"):
                    ET.SubElement(new, child.tag, link=f"{side}_{child.get('link')}")
                elif child.tag == "mimic":
                    mimic = copy.deepcopy(child)
                    mimic.set("joint", f"{side}_{child.get('joint')}")
                    new.append(mimic)
                else:
                    new.append(copy.deepcopy(child))
        mount = ET.SubElement(robot, "joint", name=f"{side}_mount", type="fixed")
        ET.SubElement(mount, "parent", link="base")
        ET.SubElement(mount, "child", link=f"{side}_{arm_base}")
        ET.SubElement(mount, "origin", xyz=f"0 {y!r} 0", rpy="0 0 0")
    directory = pathlib.Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"{name}.urdf"
    ET.indent(robot)
    ET.ElementTree(robot).write(path, encoding="unicode", xml_declaration=True)
    return path


def dual_ur5_urdf(directory):
    """Write ``dual_ur5.urdf`` into ``directory`` and return its path: two UR5s, their
    ``base_link`` at y = +0.35 m (left) and -0.35 m (right) in ``base``, both facing +x (limits
    ±2π, elbow ±π)."""
    return _dual_urdf(ur5_urdf(), "dual_ur5", "base_link", directory, DUAL_UR5_MOUNT_Y)


def dual_panda_urdf(directory):
    """Write ``dual_panda.urdf`` into ``directory`` and return its path: two Pandas, their
    ``panda_link0`` at y = ±0.30 m in ``base``, both facing +x."""
    return _dual_urdf(panda_urdf(), "dual_panda", "panda_link0", directory, 0.30)


def _rot_y(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_z(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _pose(rotation, xyz):
    pose = np.eye(4)
    pose[:3, :3] = rotation
    pose[:3, 3] = xyz
    return pose


def _frozen(values):
    array = np.array(values, dtype=float)
    array.flags.writeable = False
    return array


def _carry(q_left, q_right, payload_xyz, hand_left, hand_right, box_size):
    """A carry configuration: the box's centre at ``payload_xyz`` in the root frame, its axes the
    root's; the hands' tip frames at the centres of its +y (left) and -y (right) faces."""
    half_width = box_size[1] / 2
    return {
        "initial_q_left": _frozen(q_left),
        "initial_q_right": _frozen(q_right),
        "root_from_payload": _frozen(_pose(np.eye(3), payload_xyz)),
        "payload_from_hand_left": _frozen(_pose(hand_left, [0.0, half_width, 0.0])),
        "payload_from_hand_right": _frozen(_pose(hand_right, [0.0, -half_width, 0.0])),
        "box_size_m": _frozen(box_size),
    }


# Each CARRY_* is a dict of read-only arrays: "initial_q_left", "initial_q_right" (rad, the arm's
# joint order), "root_from_payload" (4x4), "payload_from_hand_left", "payload_from_hand_right"
# (4x4, the tip link in the payload frame) and "box_size_m" (x, y, z). The box is 0.3 m wide
# along the root's y axis. The joint angles put each tip frame on root_from_payload @
# payload_from_hand to about 1e-15. At the start every joint is at least 0.59 rad from its
# limits and sigma_min of the 6 x n Jacobian (m and rad rows) is at least 0.15; following
# carry_path by IK from there keeps at least 0.35 rad and 0.14.

CARRY_TALOS = _carry(
    # Upper arms forward and out, elbows bent 96 deg, wrists at the box's side faces 0.40 m in
    # front of and 0.05 m above torso_2_link; fingers (tip -z) forward, turned 0.3 rad inwards.
    # The right arm is the left's mirror image: q_right = q_left * (-1, -1, -1, 1, -1, -1, 1).
    q_left=[-0.8021112681586986, 0.7904740536584645, -0.2120743111127, -1.678235206639578,
            0.835941963051822, 0.725671766959611, -0.09813140704238847],
    q_right=[0.8021112681586986, -0.7904740536584645, 0.2120743111127, -1.678235206639578,
             -0.835941963051822, -0.725671766959611, -0.09813140704238847],
    payload_xyz=[0.40, 0.0, 0.05],
    hand_left=_rot_z(-0.3) @ _rot_y(-np.pi / 2),
    hand_right=_rot_z(0.3) @ _rot_y(-np.pi / 2),
    box_size=[0.3, 0.3, 0.3],
)

CARRY_BAXTER = _carry(
    # Box 0.60 m in front of and 0.20 m above `torso` (0.2 m below the shoulders). Grasp as the
    # humanoid's "side_faces": gripper z into the face, x along the payload's +x.
    # The right arm mirrors the left to 2e-11 rad (q * (-1, 1, -1, 1, -1, 1, -1)); not exactly,
    # as the URDF rounds pi/4 and pi/2.
    q_left=[0.22568540679995974, -0.288758855743316, -0.7508856656249843, 1.5185421345063708,
            -0.5926473304889425, 1.427148798588191, -2.3771772218179783],
    q_right=[-0.22568540680218052, -0.2887588557448352, 0.7508856656024003, 1.5185421345017416,
             0.5926473304731446, 1.4271487985868392, 2.3771772218257885],
    payload_xyz=[0.60, 0.0, 0.20],
    hand_left=np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),
    hand_right=np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]),
    box_size=[0.3, 0.3, 0.3],
)

CARRY_DUAL_UR5 = _carry(
    # Box 0.50 m in front of and 0.35 m above `base`. Both flanges: z forward (+x), x up, y to
    # the right, so y points into the left face and out of the right one (with z into the faces
    # the right arm, mounted 0.35 m out, would sit at its wrist singularity). Elbows up, wrists
    # not flipped. The two UR5s are identical, not mirror images, so their angles differ.
    q_left=[-0.6844806936617349, -1.42152995891949, 1.5874480734692098, -0.16591811453992672,
            0.8863156331380582, 1.5707963267948966],
    q_right=[0.20862816906912388, -1.4215299589186585, 1.5874480734682426, -0.16591811453979083,
             1.7794244958689172, 1.5707963267948966],
    payload_xyz=[0.50, 0.0, 0.35],
    hand_left=np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]]),
    hand_right=np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]]),
    box_size=[0.3, 0.3, 0.3],
)


def carry_path(root_from_payload, t_s, duration_s=2.0, lift_m=0.05, turn_rad=np.radians(10.0)):
    """The test carry motion: ``root_from_payload`` at times ``t_s`` (s), shape (len, 4, 4).

    Over ``duration_s`` the payload rises ``lift_m`` along the root's z and turns ``turn_rad``
    about its own z axis, both along the quintic 10u³ - 15u⁴ + 6u⁵ (u = t / duration); held
    after.
    """
    poses = []
    for t in np.atleast_1d(t_s):
        u = min(max(t / duration_s, 0.0), 1.0)
        s = 10 * u**3 - 15 * u**4 + 6 * u**5
        pose = np.array(root_from_payload, dtype=float)
        pose[2, 3] += lift_m * s
        pose[:3, :3] = pose[:3, :3] @ _rot_z(turn_rad * s)
        poses.append(pose)
    return np.array(poses)
