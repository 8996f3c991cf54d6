"""The MuJoCo twin built from other robots' URDFs: a dual UR5 (6 joints per arm), TALOS and
Baxter (7) from example-robot-data, each from the same scenario file a Rapier run used, and
driven by that run's commands.

Skips when MuJoCo or example-robot-data is not installed.
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from conftest import random_q

mujoco = pytest.importorskip("mujoco")

import bimanual  # noqa: E402
from bimanual.mujoco import SIDES, MujocoTwin, build_mjcf  # noqa: E402
from robots import (ARMS_BAXTER, ARMS_DUAL_UR5, ARMS_TALOS, CARRY_BAXTER, CARRY_DUAL_UR5,  # noqa: E402
                    CARRY_TALOS, baxter_urdf, dual_ur5_urdf, talos_urdf)
from test_robots import fixed_subtree_mass, write_scenario  # noqa: E402

G = 9.81
MASS_KG = 2.0
SETTLE_STEPS = 200
"""Rapier holds the initial posture for settle_s = 0.2 s (its default) at 1 kHz before t = 0."""

ROBOTS = {
    "dual_ur5": (dual_ur5_urdf, ARMS_DUAL_UR5, CARRY_DUAL_UR5),
    "talos": (lambda _: talos_urdf(), ARMS_TALOS, CARRY_TALOS),
    "baxter": (lambda _: baxter_urdf(), ARMS_BAXTER, CARRY_BAXTER),
}

WELD_SOLREF = {"baxter": (0.004, 1.0)}
"""Baxter's welds get twice the default time constant (0.002 s = 2 steps): when this was set
(aa87447), the twin's replay of the carry with the default went unstable at t = 3.2 s (the w2
joints oscillated, 0.43 rad and 2 kN off Rapier by the end), and with 0.004 s it stayed within
1.7e-4 rad of Rapier throughout. The replay of today's commands (which do not depend on the
engine) stays within 1.7e-4 rad of Rapier with either, at every level; 0.004 s moves the
static wrenches from 1.6e-5 N off Rapier to 1.1e-4 N."""

# Tolerances, a few times above what was measured (velocity level, 1 kHz, 2 kg payload):
#
#                        dual_ur5   talos     baxter
# static force (N)       9.2e-6     5.5e-5    1.11e-4   (sensor axes the same to 1e-6)
# static torque (N·m)    3.8e-6     4.7e-6    1.73e-5
# settled q (rad)        3.5e-9     2.4e-8    2.8e-7
# run: max |Δq| (rad)    1.12e-4    1.36e-4   1.69e-4
# run: max |Δq̇| (rad/s)  8.7e-5     1.31e-4   1.37e-4
# run: payload (mm)      0.020      0.020     0.020
# run: wrench force (N)  3.4e-3     6.0e-3    1.3e-3
# run: wrench torque     4.9e-4     1.1e-3    3.7e-4
#
# (The position and acceleration levels gave the same numbers to within 10 %, Baxter's run
# torque to within 25 %.) When this table was first written (aa87447, the payload then on two
# welds by Gauss–Seidel) the static rows read 1.62e-3, 1.09e-4, 1.62e-3 N, 6.91e-4, 1.86e-5,
# 1.21e-3 N·m and 2.7e-7, 4.0e-8, 1.2e-6 rad.
STATIC_FORCE_N = {"dual_ur5": 4e-5, "talos": 2e-4, "baxter": 5e-4}
STATIC_TORQUE_NM = {"dual_ur5": 1.5e-5, "talos": 2e-5, "baxter": 8e-5}
SETTLED_Q_RAD = {"dual_ur5": 1.5e-8, "talos": 1e-7, "baxter": 1e-6}
RUN_Q_RAD = 5e-4
RUN_QD_RAD_S = 5e-4
RUN_PAYLOAD_M = 0.1e-3
RUN_FORCE_N = 0.02
RUN_TORQUE_NM = 5e-3


@dataclass
class Case:
    name: str
    scenario: Path
    urdf: Path
    arms: dict
    carry: dict
    run: bimanual.RunResult
    twin: MujocoTwin
    hold: dict  # the twin's settle, SETTLE_STEPS samples
    replay: dict  # the twin's replay of the run's commands, samples 1..K-1


def replay(run, scenario, **kw):
    """The twin of a Rapier run, from the same scenario file, driven as Rapier was.

    Rapier builds its world at the initial posture (``q_cmd[0]``) at rest with unloaded welds
    and holds it for SETTLE_STEPS before t = 0 with the feed-forward of t = 0; the twin does the
    same ("hold"). Then it replays the run's commands: the commands for the step that ends at
    sample k are recorded at sample k, so sample k of Rapier pairs with step k - 1 of the
    replay. Same gains, gravity and arms as the run."""
    gains = [[np.asarray(run.physics[key][a]) for a in run.arm_names]
             for key in ("joint_stiffness_nm_per_rad", "joint_damping_nms_per_rad")]
    twin = MujocoTwin(scenario=str(scenario), q0=run.q_cmd[0], grasp=run.grasp, kp=gains[0], kv=gains[1],
                      arms=run.arm_names, gravity_m_s2=run.physics["gravity_m_s2"], **kw)
    q0, ff0 = run.q_cmd[0], run.joint_feedforward[0]
    k = SETTLE_STEPS
    hold = twin.simulate(np.broadcast_to(q0, (k, *q0.shape)), np.zeros((k, *q0.shape)),
                         np.broadcast_to(ff0, (k, *ff0.shape)))
    out = twin.simulate(run.q_cmd[1:], run.qd_cmd[1:], run.joint_feedforward[1:])
    return twin, hold, out


@pytest.fixture(scope="module", params=list(ROBOTS))
def case(request, tmp_path_factory):
    name = request.param
    make, arms, carry = ROBOTS[name]
    directory = tmp_path_factory.mktemp(name)
    urdf = Path(make(directory))  # skips without example-robot-data
    scenario = write_scenario(directory, urdf, arms, carry, mass_kg=MASS_KG)
    run = bimanual.run(str(scenario), level="velocity", engine="rapier", progress=False)
    twin, hold, out = replay(run, scenario, weld_solref=WELD_SOLREF.get(name, (0.002, 1.0)))
    return Case(name, scenario, directory / urdf.name, arms, carry, run, twin, hold, out)


def body_id(model, name):
    i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
    assert i >= 0, name
    return i


def rigid_mass(model, body):
    """Mass of ``body`` and every body welded below it (no joint in between)."""
    total, todo = 0.0, [body]
    while todo:
        b = todo.pop()
        total += model.body_mass[b]
        todo += [c for c in range(model.nbody) if model.body_parentid[c] == b and c != b and model.body_jntnum[c] == 0]
    return total


def test_the_twin_is_the_scenario_files_robot(case):
    twin, m = case.twin, case.twin.model
    robot = bimanual.Robot.from_urdf(case.urdf, arms=case.arms)
    assert twin.robot.name == robot.name and twin.arm_names == ["left", "right"]
    n = robot.arm("left").dof
    assert twin.dofs == (n, n) and twin.q.shape == (2, n)
    # Only the arm joints and the payload's free joint: nothing else of the URDF moves.
    assert m.nq == 2 * n + 7 and m.nv == 2 * n + 6 and m.nu == 3 * 2 * n and m.neq == 2
    assert twin.joint_names == [robot.arm(a).joint_names for a in ("left", "right")]
    # None of these robots has a <arm>_ft_sensor link: the sensor is the tip link.
    assert twin.sensor_links == [tip for _, tip in (case.arms["left"], case.arms["right"])]
    # World frame = the chains' root link, fixed at the origin.
    root = body_id(m, robot.root_frame)
    assert m.body_parentid[root] == 0 and m.body_jntnum[root] == 0
    np.testing.assert_array_equal(m.body_pos[root], 0.0)
    np.testing.assert_array_equal(m.opt.gravity, [0.0, 0.0, -G])
    # Left out, as Rapier leaves them out: upstream of the root and everything not below an arm.
    # Movable joints below an arm but on neither chain (grippers, fingers) are locked when the
    # robot loads, so they are fixed joints here and their links count (as in Rapier).
    omitted = {"dual_ur5": set(),
               "talos": {"torso_1_joint", "torso_2_joint", "head_1_joint", "leg_left_1_joint"},
               "baxter": {"torso_t0", "head_pan"}}
    assert omitted[case.name] <= set(twin.omitted_joints)
    if case.name == "dual_ur5":
        assert twin.omitted_joints == ()
    for link in twin.omitted_links:
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, link) < 0
    # The same model whether the robot comes from the scenario file or is passed in.
    q0, grasp = case.run.q_cmd[0], case.run.grasp
    assert build_mjcf(scenario=str(case.scenario), q0=q0, grasp=grasp, kp=1.0, kv=1.0) == build_mjcf(
        scenario=bimanual.Scenario.load(str(case.scenario)), robot=robot, arms=("left", "right"), q0=q0,
        grasp=grasp, kp=1.0, kv=1.0)


def test_link_masses_are_rapiers_composites_and_the_hand_is_the_tip_and_what_is_fixed_below(case):
    twin, m = case.twin, case.twin.model
    for side, arm in zip(SIDES, twin.arm_names):
        a = twin.robot.arm(arm)
        for joint in a.joint_names:
            b = m.jnt_bodyid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, joint)]
            link = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)
            # Each chain body moves its link and everything fixed to it: Rapier's composite.
            chains = [j for arm_name in twin.arm_names for j in twin.robot.arm(arm_name).joint_names]
            assert rigid_mass(m, b) == pytest.approx(fixed_subtree_mass(case.urdf, link, chains), rel=1e-12, abs=1e-15)
        hand = body_id(m, twin.hand_bodies[SIDES.index(side)])
        assert twin.hand_bodies[SIDES.index(side)] == a.tool_frame
        assert m.body_subtreemass[hand] == pytest.approx(fixed_subtree_mass(case.urdf, a.tool_frame), abs=1e-12)
        ft = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{side}_ft")
        assert m.site_bodyid[ft] == hand
        np.testing.assert_array_equal(m.site_pos[ft], 0.0)


def test_site_poses_equal_bimanual_kinematics(case, rng):
    """Tool sites against Arm.fk, F/T sites against Arm.frame_pose and the link bodies against
    Arm.frames, 200 random q within the limits."""
    twin = case.twin
    m, d = twin.model, twin.data
    arms = [twin.robot.arm(a) for a in twin.arm_names]
    Q = [random_q(a, rng, 200) for a in arms]
    links = [[m.jnt_bodyid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in a.joint_names] for a in arms]
    err = 0.0
    for k in range(200):
        q = np.stack([Q[0][k], Q[1][k]])
        d.qpos[twin.arm_qpos_adr] = q
        mujoco.mj_kinematics(m, d)
        tool, ft = twin.tool_poses, twin.sensor_poses
        for i, a in enumerate(arms):
            err = max(err, np.abs(tool[i] - a.fk(q[i])).max(),
                      np.abs(ft[i] - a.frame_pose(twin.sensor_links[i], q[i])).max())
            for b, T in zip(links[i], a.frames(q[i])):
                err = max(err, np.abs(d.xpos[b] - T[:3, 3]).max(), np.abs(d.xmat[b].reshape(3, 3) - T[:3, :3]).max())
    # Seen: 1.0e-15 (UR5), 8.9e-16 (TALOS), 1.4e-15 (Baxter).
    assert err <= 1e-12, err
    twin.reset()


def test_static_wrist_wrenches_agree_with_rapier(case):
    """Rapier's first sample (t = 0, after its settle) against the twin after the same settle."""
    r, hold = case.run, case.hold
    ours, theirs = r.wrench_torso[0], hold["wrench_torso"][-1]
    assert np.abs(ours[:, :3] - theirs[:, :3]).max() <= STATIC_FORCE_N[case.name], (ours, theirs)
    assert np.abs(ours[:, 3:] - theirs[:, 3:]).max() <= STATIC_TORQUE_NM[case.name], (ours, theirs)
    ours_s, theirs_s = r.wrench_sensor[0], hold["wrench_sensor"][-1]
    assert np.abs(ours_s[:, :3] - theirs_s[:, :3]).max() <= STATIC_FORCE_N[case.name]
    assert np.abs(ours_s[:, 3:] - theirs_s[:, 3:]).max() <= STATIC_TORQUE_NM[case.name]
    # Both sensors carry the payload and their hands (TALOS's: 1.52 kg each).
    hands = sum(fixed_subtree_mass(case.urdf, tip) for _, tip in case.arms.values())
    assert theirs[:, 2].sum() == pytest.approx((MASS_KG + hands) * G, abs=2e-3)
    # The twin has settled: over its last 50 steps the wrenches moved by 7e-6 (UR5), 2.4e-4
    # (TALOS) and 6.1e-4 (Baxter) N or N·m.
    assert np.abs(hold["wrench_torso"][-1] - hold["wrench_torso"][-50]).max() <= 3e-3
    # And to the same posture as Rapier.
    assert np.abs(hold["q"][-1] - r.q[0]).max() <= SETTLED_Q_RAD[case.name]


def test_joint_states_follow_rapier_through_the_carry(case):
    r, mj = case.run, case.replay
    assert np.abs(mj["q"] - r.q[1:]).max() <= RUN_Q_RAD
    assert np.abs(mj["qd"] - r.qd[1:]).max() <= RUN_QD_RAD_S
    assert np.abs(mj["payload_pose"][:, :3, 3] - r.payload_actual[1:, :3, 3]).max() <= RUN_PAYLOAD_M
    d = mj["wrench_torso"] - r.wrench_torso[1:]
    assert np.abs(d[..., :3]).max() <= RUN_FORCE_N
    assert np.abs(d[..., 3:]).max() <= RUN_TORQUE_NM
    # The carry did move: 50 mm up.
    assert r.payload_actual[-1, 2, 3] - r.payload_actual[0, 2, 3] == pytest.approx(0.05, abs=1e-4)


def test_arms_named_otherwise_are_mapped_by_name(tmp_path):
    """The scenario's left_arm / right_arm name the arms; sites and sensors stay left/right."""
    urdf = dual_ur5_urdf(tmp_path)
    path = write_scenario(tmp_path, urdf, ARMS_DUAL_UR5, CARRY_DUAL_UR5, names=("b", "a"), sides=("b", "a"))
    q0 = [CARRY_DUAL_UR5["initial_q_left"], CARRY_DUAL_UR5["initial_q_right"]]
    grasp = [CARRY_DUAL_UR5["payload_from_hand_left"], CARRY_DUAL_UR5["payload_from_hand_right"]]
    twin = MujocoTwin(scenario=str(path), q0=q0, grasp=grasp, kp=1000.0, kv=10.0)
    assert twin.arm_names == ["b", "a"]
    robot = bimanual.Robot.from_urdf(urdf, arms={"a": ARMS_DUAL_UR5["right"], "b": ARMS_DUAL_UR5["left"]})
    np.testing.assert_allclose(twin.tool_poses[0], robot.arm("b").fk(q0[0]), atol=1e-12)
    np.testing.assert_allclose(twin.tool_poses[1], robot.arm("a").fk(q0[1]), atol=1e-12)
    # Both welds closed at the start.
    P = twin.payload_pose
    for i in range(2):
        np.testing.assert_allclose(P @ grasp[i], twin.tool_poses[i], atol=1e-12)
    # A Scenario object cannot tell where its relative URDF is.
    with pytest.raises(ValueError, match="relative to its file"):
        MujocoTwin(scenario=bimanual.Scenario.load(str(path)), q0=q0, grasp=grasp, kp=1.0, kv=1.0)


def test_arms_of_different_joint_counts_take_lists(tmp_path):
    """TALOS with the right arm ending at its link 6: 7 + 6 joints; arm_right_7_joint and the
    right hand are then on no chain and left out."""
    urdf = talos_urdf()
    robot = bimanual.Robot.from_urdf(urdf, arms={"left": ("torso_2_link", "arm_left_7_link"),
                                                 "right": ("torso_2_link", "arm_right_6_link")})
    scenario = write_scenario(tmp_path, urdf, ARMS_TALOS, CARRY_TALOS)
    q0 = [CARRY_TALOS["initial_q_left"], CARRY_TALOS["initial_q_right"][:6]]
    P = robot.arm("left").fk(q0[0]) @ np.linalg.inv(CARRY_TALOS["payload_from_hand_left"])
    grasp = [CARRY_TALOS["payload_from_hand_left"], np.linalg.inv(P) @ robot.arm("right").fk(q0[1])]
    twin = MujocoTwin(scenario=str(scenario), robot=robot, q0=q0, grasp=grasp,
                      kp=[np.full(7, 3000.0), np.full(6, 3000.0)], kv=30.0, effort_limit=np.full(13, 50.0))
    assert twin.dofs == (7, 6) and twin.model.nq == 13 + 7
    # Below the 6-joint arm's tip, joint 7 and the gripper are locked at 0, not left out.
    assert not {"arm_right_7_joint", "gripper_right_joint"} & set(twin.omitted_joints)
    assert "arm_right_7_joint" in robot.notes[0]
    assert "arm_left_7_joint" not in twin.omitted_joints
    q = twin.q
    assert isinstance(q, list) and [a.shape for a in q] == [(7,), (6,)]
    np.testing.assert_array_equal(np.concatenate(q), np.concatenate(q0))
    np.testing.assert_allclose(twin.tool_poses[1], robot.arm("right").fk(q0[1]), atol=1e-12)
    # Per-arm lists, or one flat array of 13, for the controls.
    twin.step(q0, [np.zeros(7), np.zeros(6)], np.zeros(13))
    K = 5
    out = twin.simulate([np.tile(q0[0], (K, 1)), np.tile(q0[1], (K, 1))], np.zeros((K, 13)), np.zeros((K, 13)))
    assert [a.shape for a in out["q"]] == [(K, 7), (K, 6)] and out["wrench_torso"].shape == (K, 2, 6)
    with pytest.raises(ValueError, match="7 and 6 joints"):
        twin.step(np.zeros((2, 7)), np.zeros(13), np.zeros(13))
    with pytest.raises(ValueError, match="7 and 6 joints"):
        MujocoTwin(scenario=str(scenario), robot=robot, q0=np.zeros((2, 7)), grasp=grasp, kp=1.0, kv=1.0)


def test_the_humanoid_is_the_default_robot(robot):
    r = bimanual.run("paper-rmpc", level="position", progress=False)
    default = build_mjcf(scenario="paper-rmpc", q0=r.q[0], grasp=r.grasp, kp=5000.0, kv=100.0)
    given = build_mjcf(scenario="paper-rmpc", robot=robot, arms=("left", "right"), q0=list(r.q[0]), grasp=r.grasp,
                       kp=5000.0, kv=100.0)
    assert default == given
