"""Robot.from_urdf options: locked joints, tool offsets, limit overrides, Jacobians of named
frames; checked against Pinocchio on the same URDF and against finite differences."""

import numpy as np
import pytest

import bimanual
from robots import ARMS_TALOS, CARRY_TALOS, talos_urdf
from test_robots import write_scenario

pin = pytest.importorskip("pinocchio")

TORSO = {"torso_1_joint": 0.25, "torso_2_joint": -0.1}
FROM_BASE = {"left": ("base_link", "arm_left_7_link"), "right": ("base_link", "arm_right_7_link")}


def pin_placement(urdf, q_by_joint, frame, base="base_link"):
    """``base_from_frame`` (4x4) by Pinocchio with the named joints at the given angles."""
    model = pin.buildModelFromUrdf(str(urdf))
    data = model.createData()
    q = pin.neutral(model)
    for name, value in q_by_joint.items():
        q[model.joints[model.getJointId(name)].idx_q] = value
    pin.framesForwardKinematics(model, data, q)
    at = lambda f: data.oMf[model.getFrameId(f)]  # noqa: E731
    return (at(base).inverse() * at(frame)).homogeneous


def test_locked_torso_joints_are_fixed_at_their_angle_everywhere():
    robot = bimanual.Robot.from_urdf(talos_urdf(), arms=FROM_BASE, locked=TORSO)
    arm = robot.arm("left")
    assert arm.dof == 7 and "torso_1_joint" not in arm.joint_names
    q = np.array(CARRY_TALOS["initial_q_left"])
    want = pin_placement(talos_urdf(), {**TORSO, **dict(zip(arm.joint_names, q))}, "arm_left_7_link")
    np.testing.assert_allclose(arm.fk(q), want, atol=1e-12)
    # The edited model is what the physics and the logs get: the torso joints are fixed there.
    assert '<joint name="torso_1_joint" type="fixed">' in robot.urdf.replace("'", '"')
    with pytest.raises(bimanual.ModelError, match="joint 'nope'"):
        bimanual.Robot.from_urdf(talos_urdf(), arms=FROM_BASE, locked={"nope": 0.0})


def test_a_locked_torso_scenario_runs_from_the_base_link(tmp_path):
    """Both arms from base_link would share the torso joints; locked, they are one rigid base."""
    text = write_scenario(tmp_path, talos_urdf(), ARMS_TALOS, CARRY_TALOS).read_text()
    text = text.replace('base_link = "torso_2_link"', 'base_link = "base_link"')
    text += "[robot.locked_deg]\ntorso_1_joint = 0.0\ntorso_2_joint = 0.0\n"
    # torso_2_link is 0.0722 m above base_link with the torso at 0 (tests/robots.py).
    text = text.replace("position_mm = [400, 0, 50]", "position_mm = [400, 0, 122.2]")
    text = text.replace("position_mm = [400, 0, 100]", "position_mm = [400, 0, 172.2]")
    path = tmp_path / "locked.toml"
    path.write_text(text)
    r = bimanual.run(str(path), level="velocity", progress=False)
    assert max(r.summary().max_position_error_mm) < 1e-6
    unlocked = path.with_name("unlocked.toml")
    unlocked.write_text(text.split("[robot.locked_deg]")[0])
    # The message says how to lock them without editing the URDF (it said "make them fixed in
    # the URDF", against docs/robots.md).
    with pytest.raises(bimanual.ArgumentError, match=r"share the movable joint\(s\) torso_1_joint, torso_2_joint: .*"
                       r'locked=\{"torso_1_joint": 0.0, "torso_2_joint": 0.0\}\), or \[robot.locked_deg\]'):
        bimanual.run(str(unlocked), level="velocity", progress=False)


def test_tool_offset_moves_the_tool_and_its_jacobian():
    offset = np.eye(4)
    offset[:3, 3] = [0.0, 0.0, -0.12]  # 12 cm along the tip's -z: between TALOS's fingers
    robot = bimanual.Robot.from_urdf(talos_urdf(), arms=ARMS_TALOS, tip_from_tool={"left": offset})
    plain = bimanual.Robot.from_urdf(talos_urdf(), arms=ARMS_TALOS)
    q = np.array(CARRY_TALOS["initial_q_left"])
    np.testing.assert_allclose(robot.arm("left").fk(q), plain.arm("left").fk(q) @ offset, atol=1e-15)
    assert robot.arm("left").tool_frame == "left_tool" and robot.arm("right").tool_frame == "arm_right_7_link"
    # Linear rows against central differences of the tool position (error O(h²) ≈ 1e-10).
    j, h = robot.arm("left").jacobian(q), 1e-6
    for i in range(7):
        dq = np.zeros(7)
        dq[i] = h
        fd = (robot.arm("left").fk(q + dq)[:3, 3] - robot.arm("left").fk(q - dq)[:3, 3]) / (2 * h)
        np.testing.assert_allclose(j[:3, i], fd, atol=1e-9)
    with pytest.raises(bimanual.ArgumentError, match='no arm "middle"'):
        bimanual.Robot.from_urdf(talos_urdf(), arms=ARMS_TALOS, tip_from_tool={"middle": offset})


def test_limit_overrides_replace_the_urdf_limits():
    robot = bimanual.Robot.from_urdf(talos_urdf(), arms=ARMS_TALOS, limits={"arm_left_4_joint": (-2.0, -0.5)})
    np.testing.assert_array_equal(robot.arm("left").limits[3], [-2.0, -0.5])
    with pytest.raises(bimanual.ModelError, match="not an interval"):
        bimanual.Robot.from_urdf(talos_urdf(), arms=ARMS_TALOS, limits={"arm_left_4_joint": (1.0, -1.0)})


def test_frame_jacobian_of_a_named_frame_matches_pinocchio():
    """TALOS's gripper base link is fixed below arm_left_7_link: its Jacobian, in the chain
    base's axes at the frame's origin, is Pinocchio's LOCAL_WORLD_ALIGNED frame Jacobian."""
    robot = bimanual.Robot.from_urdf(talos_urdf(), arms=ARMS_TALOS)
    arm = robot.arm("left")
    frame = next(f for f in arm.fixed_frames if f.startswith("gripper_left") and "base" in f)
    q = np.array(CARRY_TALOS["initial_q_left"])
    j = arm.frame_jacobian(frame, q)
    model = pin.buildModelFromUrdf(str(talos_urdf()))
    data = model.createData()
    qp = pin.neutral(model)
    for name, value in zip(arm.joint_names, q):
        qp[model.joints[model.getJointId(name)].idx_q] = value
    pin.computeJointJacobians(model, data, qp)
    pin.framesForwardKinematics(model, data, qp)
    jp = pin.getFrameJacobian(model, data, model.getFrameId(frame), pin.LOCAL_WORLD_ALIGNED)
    cols = [model.joints[model.getJointId(n)].idx_v for n in arm.joint_names]
    # torso_2_link is parallel to the world with the torso joints at 0.
    np.testing.assert_allclose(j, jp[:, cols], atol=1e-12)
    with pytest.raises(bimanual.ArgumentError, match="no frame"):
        arm.frame_jacobian("nope", q)


def test_the_base_and_tool_frames_are_frames_by_name_too(rng):
    # A review: with tip_from_tool the arm's tool_frame ("left_tool") was not a name frame_pose
    # took, and a D-H arm listed no frames at all ("it has " and nothing).
    tool = np.eye(4)
    tool[:3, 3] = [0.0, 0.0, 0.12]
    arm = bimanual.Robot.from_urdf(talos_urdf(), arms=ARMS_TALOS, tip_from_tool={"left": tool}).arm("left")
    dh = bimanual.Arm.from_dh([[0.3, 0.0, 0.0, 0.0], [0.25, 0.0, 0.0, 0.0]], tool=tool)
    for a in (arm, dh):
        q = rng.uniform(-0.5, 0.5, a.dof)
        assert a.tool_frame in a.fixed_frames and a.base_frame in a.fixed_frames
        np.testing.assert_array_equal(a.frame_pose(a.tool_frame, q), a.fk(q))
        np.testing.assert_allclose(a.frame_jacobian(a.tool_frame, q), a.jacobian(q), atol=1e-15)
        np.testing.assert_array_equal(a.frame_pose(a.base_frame, q), np.eye(4))
        assert not a.frame_jacobian(a.base_frame, q).any()
        with pytest.raises(bimanual.ArgumentError, match=rf"no frame \"nope\"; it has .*{a.tool_frame}"):
            a.frame_pose("nope", q)
    assert dh.fixed_frames == ["base", "tool"]


def test_option_mistakes_are_errors_naming_the_joint():
    with pytest.raises(bimanual.ModelError, match="locked at 10, outside its limits"):
        bimanual.Robot.from_urdf(talos_urdf(), arms=FROM_BASE, locked={"torso_1_joint": 10.0, "torso_2_joint": 0.0})
    with pytest.raises(bimanual.ModelError, match="both locked and given limits"):
        bimanual.Robot.from_urdf(talos_urdf(), arms=ARMS_TALOS, locked={"arm_left_4_joint": -1.0},
                                 limits={"arm_left_4_joint": (-2.0, -0.5)})
    with pytest.raises(bimanual.ModelError, match="on no arm's chain"):
        bimanual.Robot.from_urdf(talos_urdf(), arms=ARMS_TALOS, limits={"leg_left_1_joint": (0.0, 1.0)})
    with pytest.raises(bimanual.ModelError, match="needs a name"):
        bimanual.Robot.from_urdf(talos_urdf(), arms={"": ARMS_TALOS["left"], "right": ARMS_TALOS["right"]})
    text = open(talos_urdf()).read().replace('name="arm_left_3_joint"', 'name="arm_left_2_joint"')
    with pytest.raises(bimanual.ModelError, match="joint 'arm_left_2_joint': is defined more than once"):
        bimanual.Robot.from_urdf_string(text, arms=ARMS_TALOS)


def test_a_five_joint_arm_loads_for_kinematics_but_checks_and_runs_refuse_it(tmp_path):
    five = {"left": ("torso_2_link", "arm_left_5_link"), "right": ("torso_2_link", "arm_right_5_link")}
    robot = bimanual.Robot.from_urdf(talos_urdf(), arms=five)
    assert robot.arm("left").dof == 5
    scenario = write_scenario(tmp_path, talos_urdf(), ARMS_TALOS, CARRY_TALOS)
    for call in (lambda: bimanual.Scenario.load(str(scenario)).check(robot),
                 lambda: bimanual.run(str(scenario), robot=robot, progress=False)):
        with pytest.raises(bimanual.ArgumentError, match="has 5 joints; the controllers drive arms of 6 to 12"):
            call()


def _humanoid_from_file(directory, extra=""):
    urdf = bimanual.assets.path("robots/humanoid.urdf", directory=directory)
    text = bimanual.Scenario.load("paper-rmrc").text + f'''
[robot]
urdf = "{urdf}"
[robot.arms.left]
base_link = "torso"
tip_link = "left_tool"
[robot.arms.right]
base_link = "torso"
tip_link = "right_tool"
{extra}'''
    path = directory / "humanoid-file.toml"
    path.write_text(text)
    return path


def test_the_humanoid_is_recognised_by_what_it_is_not_by_its_joint_names(tmp_path):
    # A review: any 7-joint arm named left_j1..left_j7 got the humanoid's start-posture seed
    # (no search); with a tighter left_j7 limit that seed is out of range and the run refused.
    # The humanoid's own URDF, loaded as a user's file, still starts where the built-in one does.
    builtin = bimanual.run("paper-rmrc", record="summary", progress=False)
    same = bimanual.run(str(_humanoid_from_file(tmp_path)), record="full", progress=False)
    np.testing.assert_array_equal(same.q[0], bimanual.run("paper-rmrc", progress=False).q[0])
    assert same.summary().max_position_error_mm == builtin.summary().max_position_error_mm
    # The same names on a different arm (a limit changed): the multi-start search finds a start.
    tighter = bimanual.run(str(_humanoid_from_file(tmp_path, "[robot.limits_deg]\nleft_j7 = [-80, 80]\n")),
                           progress=False)
    assert abs(tighter.q[0, 0, 6]) <= np.radians(80) and max(tighter.summary().max_position_error_mm) < 1e-6
