"""The independent MuJoCo twin (``bimanual.mujoco``): kinematics, mass properties, actuation and
the static balance of the welded payload read by the wrist F/T sensors."""

import numpy as np
import pytest

from conftest import random_q

mujoco = pytest.importorskip("mujoco")

import bimanual  # noqa: E402
from bimanual.mujoco import GRAVITY_M_S2, SIDES, MujocoTwin, build_mjcf  # noqa: E402

G = GRAVITY_M_S2
M_HAND = 1.0  # kg, docs/humanoid.md
HAND_COM_IN_SENSOR = np.array([0.0, 0.0, 0.055])  # m, docs/humanoid.md
KP, KV = 5000.0, 100.0  # N·m/rad, N·m·s/rad


@pytest.fixture(scope="module")
def start():
    """q0 (2, 7) and grasp (2, 4, 4) of the paper's RMPC case, as bimanual.run sets them up."""
    r = bimanual.run("paper-rmpc", level="position", progress=False)
    return r.q[0].copy(), r.grasp.copy()


@pytest.fixture(scope="module")
def scenario():
    return bimanual.Scenario.load("paper-rmpc")


def make_twin(start, **kw):
    q0, grasp = start
    return MujocoTwin(scenario="paper-rmpc", q0=q0, grasp=grasp, kp=kw.pop("kp", KP), kv=kw.pop("kv", KV), **kw)


def obj_id(model, kind, name):
    i = mujoco.mj_name2id(model, kind, name)
    assert i >= 0, name
    return i


def test_mjcf_header_and_joint_ranges(robot, start):
    q0, grasp = start
    xml = build_mjcf(scenario="paper-rmpc", q0=q0, grasp=grasp, kp=KP, kv=KV)
    assert '<compiler angle="radian"' in xml
    assert 'integrator="implicitfast"' in xml
    m = mujoco.MjModel.from_xml_string(xml)
    assert m.opt.timestep == 1e-3
    np.testing.assert_array_equal(m.opt.gravity, [0.0, 0.0, -G])
    assert m.nq == 14 + 7 and m.nv == 14 + 6 and m.nu == 3 * 14 and m.neq == 2
    assert np.all(m.geom_contype == 0) and np.all(m.geom_conaffinity == 0)
    for side in SIDES:
        arm = robot.arm(side)
        for name, lim in zip(arm.joint_names, arm.limits):
            j = obj_id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
            # Radians, not degrees: the ranges are exactly the URDF's.
            np.testing.assert_array_equal(m.jnt_range[j], lim)
            assert m.jnt_limited[j] and m.dof_damping[m.jnt_dofadr[j]] == 0.0
            assert m.dof_armature[m.jnt_dofadr[j]] == 0.0 and m.dof_frictionloss[m.jnt_dofadr[j]] == 0.0


def test_site_poses_equal_bimanual_kinematics(robot, start, rng):
    """Tool and F/T sites after mj_kinematics against Arm.fk / Arm.frame_pose, 200 random q."""
    twin = make_twin(start)
    m, d = twin.model, twin.data
    n = 200
    Q = {side: random_q(robot.arm(side), rng, n) for side in SIDES}
    err = 0.0
    for k in range(n):
        q = np.stack([Q[side][k] for side in SIDES])
        d.qpos[twin.arm_qpos_adr] = q
        mujoco.mj_kinematics(m, d)
        for i, side in enumerate(SIDES):
            arm = robot.arm(side)
            T_ft = arm.frame_pose(f"{side}_ft_sensor", q[i])
            for site, T in ((f"{side}_tool", arm.fk(q[i])), (f"{side}_ft", T_ft), (f"{side}_ft_sensor", T_ft)):
                s = obj_id(m, mujoco.mjtObj.mjOBJ_SITE, site)
                err = max(
                    err,
                    np.abs(d.site_xpos[s] - T[:3, 3]).max(),
                    np.abs(d.site_xmat[s].reshape(3, 3) - T[:3, :3]).max(),
                )
    # Seen: 1.1e-15 (double rounding of the same chain of products).
    assert err <= 1e-9, err


def test_reset_state_and_grasp_consistency(robot, start):
    q0, grasp = start
    twin = make_twin(start)
    np.testing.assert_array_equal(twin.q, q0)
    np.testing.assert_array_equal(twin.qd, np.zeros((2, 7)))
    assert twin.time_s == 0.0
    P = twin.payload_pose
    np.testing.assert_allclose(P, robot.arm("left").fk(q0[0]) @ np.linalg.inv(grasp[0]), atol=1e-14)
    # The right tool meets its payload site too (the grasp was fixed from the arms' FK).
    np.testing.assert_allclose(P @ grasp[1], robot.arm("right").fk(q0[1]), atol=1e-9)
    d = twin.data
    for side in SIDES:
        a = obj_id(twin.model, mujoco.mjtObj.mjOBJ_SITE, f"{side}_tool")
        b = obj_id(twin.model, mujoco.mjtObj.mjOBJ_SITE, f"payload_{side}")
        np.testing.assert_allclose(d.site_xpos[a], d.site_xpos[b], atol=1e-9)
        np.testing.assert_allclose(d.site_xmat[a], d.site_xmat[b], atol=1e-9)
    # The keyframe holds the same state as the by-name reset.
    d2 = mujoco.MjData(twin.model)
    mujoco.mj_resetDataKeyframe(twin.model, d2, obj_id(twin.model, mujoco.mjtObj.mjOBJ_KEY, "q0"))
    np.testing.assert_allclose(d2.qpos, d.qpos, atol=1e-15)
    assert "MujocoTwin(" in repr(twin)


def test_masses_and_inertias_match_urdf(start, scenario):
    import xml.etree.ElementTree as ET

    twin = make_twin(start)
    m = twin.model
    urdf = ET.fromstring(bimanual.assets.text("robots/humanoid.urdf"))
    for link in urdf.findall("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        b = obj_id(m, mujoco.mjtObj.mjOBJ_BODY, link.get("name"))
        assert m.body_mass[b] == pytest.approx(float(inertial.find("mass").get("value")), abs=1e-12)
        np.testing.assert_allclose(
            m.body_ipos[b], [float(v) for v in inertial.find("origin").get("xyz").split()], atol=1e-15
        )
        i = inertial.find("inertia")
        I_urdf = np.array(
            [
                [float(i.get("ixx")), float(i.get("ixy")), float(i.get("ixz"))],
                [float(i.get("ixy")), float(i.get("iyy")), float(i.get("iyz"))],
                [float(i.get("ixz")), float(i.get("iyz")), float(i.get("izz"))],
            ]
        )
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, m.body_iquat[b])
        R = R.reshape(3, 3)
        I_mj = R @ np.diag(m.body_inertia[b]) @ R.T  # the URDF inertials here have rpy = 0
        np.testing.assert_allclose(I_mj, I_urdf, rtol=0, atol=1e-12)
    for side in SIDES:
        # Each arm, link 1 to hand: 13.7 kg (docs/humanoid.md), the hand 1.0 kg of it.
        assert m.body_subtreemass[obj_id(m, mujoco.mjtObj.mjOBJ_BODY, f"{side}_link1")] == pytest.approx(13.7, abs=1e-12)
        hand = obj_id(m, mujoco.mjtObj.mjOBJ_BODY, f"{side}_hand")
        assert m.body_mass[hand] == M_HAND
        assert m.body_parentid[hand] == obj_id(m, mujoco.mjtObj.mjOBJ_BODY, f"{side}_link7")
        assert m.body_jntnum[hand] == 0
    p = obj_id(m, mujoco.mjtObj.mjOBJ_BODY, "payload")
    assert m.body_mass[p] == scenario.payload["mass_kg"] == 10.0
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, m.body_iquat[p])
    R = R.reshape(3, 3)
    np.testing.assert_allclose(R @ np.diag(m.body_inertia[p]) @ R.T, scenario.payload["inertia_kg_m2"], atol=1e-15)
    np.testing.assert_allclose(m.body_ipos[p], 0.0, atol=0)


def test_actuation_is_pd_plus_feed_forward(start, rng):
    """qfrc_actuator = kp (q* - q) + kv (qd* - qd) + tau_ff per joint, with per-joint gains."""
    kp = rng.uniform(100.0, 5000.0, (2, 7))
    kv = rng.uniform(1.0, 100.0, (2, 7))
    twin = make_twin(start, kp=kp, kv=kv, effort_limit=np.full((2, 7), 7.0))
    d = twin.data
    d.qvel[twin.arm_dof_adr] = rng.uniform(-1, 1, (2, 7))
    q_cmd = twin.q + rng.uniform(-0.01, 0.01, (2, 7))
    qd_cmd = rng.uniform(-1, 1, (2, 7))
    tau = rng.uniform(-5.0, 5.0, (2, 7))
    twin.set_controls(q_cmd, qd_cmd, tau)
    mujoco.mj_forward(twin.model, d)
    expected = kp * (q_cmd - twin.q) + kv * (qd_cmd - twin.qd) + tau
    np.testing.assert_allclose(d.qfrc_actuator[twin.arm_dof_adr], expected, rtol=1e-12, atol=1e-9)
    # The effort limit clamps only the feed-forward motor.
    twin.set_controls(q_cmd, qd_cmd, np.full((2, 7), 50.0))
    mujoco.mj_forward(twin.model, d)
    expected = kp * (q_cmd - twin.q) + kv * (qd_cmd - twin.qd) + 7.0
    np.testing.assert_allclose(d.qfrc_actuator[twin.arm_dof_adr], expected, rtol=1e-12, atol=1e-9)


def gravity_feed_forward(twin, m_payload):
    """Joint torques holding the arms (MuJoCo's qfrc_bias at rest) plus each hand carrying half
    the payload's weight as if alone: force f = ½ m g ẑ at the tool, moment (c - p_tool) × f."""
    m, d = twin.model, twin.data
    mujoco.mj_forward(m, d)
    c = d.xipos[twin.payload_body]
    tau = d.qfrc_bias[twin.arm_dof_adr].copy()
    f = np.array([0.0, 0.0, 0.5 * m_payload * G])
    for i, side in enumerate(SIDES):
        s = obj_id(m, mujoco.mjtObj.mjOBJ_SITE, f"{side}_tool")
        jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jp, jr, s)
        tau[i] += (jp.T @ f + jr.T @ np.cross(c - d.site_xpos[s], f))[twin.arm_dof_adr[i]]
    return tau


def balance(twin, m_payload):
    """Sum of the two sensor wrenches in torso axes, force and moment about the payload COM, and
    the expected values from the statics of {hands + payload}:
        Σ F_i = (m_p + 2 m_h) g ẑ − F_ext,
        Σ [τ_i + (p_i − c) × F_i] = Σ_j (h_j − c) × m_h g ẑ − τ_ext
    (F_ext, τ_ext = xfrc_applied at the payload COM c; p_i the sensor origins; h_j the hand COMs).
    All positions are those at which the sensors were evaluated (site_xpos after mj_step)."""
    d = twin.data
    W = twin.wrench_torso
    T = twin.sensor_poses
    c = d.xipos[twin.payload_body].copy()
    F = W[:, :3].sum(axis=0)
    M = sum(W[i, 3:] + np.cross(T[i, :3, 3] - c, W[i, :3]) for i in range(2))
    f_ext, t_ext = d.xfrc_applied[twin.payload_body, :3], d.xfrc_applied[twin.payload_body, 3:]
    F_exp = np.array([0.0, 0.0, (m_payload + 2 * M_HAND) * G]) - f_ext
    hands = [T[i, :3, :3] @ HAND_COM_IN_SENSOR + T[i, :3, 3] for i in range(2)]
    M_exp = sum(np.cross(h - c, [0.0, 0.0, M_HAND * G]) for h in hands) - t_ext
    return F, F_exp, M, M_exp


def settle(twin, q_cmd, tau_ff, steps):
    K = steps
    return twin.simulate(
        np.broadcast_to(q_cmd, (K, 2, 7)), np.zeros((K, 2, 7)), np.broadcast_to(tau_ff, (K, 2, 7))
    )


def momentum_rate(twin):
    """Σ m a and Σ [I α + (com − c) × m a] of {hands, payload} at the evaluated state (gravity
    removed from MuJoCo's accelerations), i.e. by how much the readings may differ from statics."""
    m, d = twin.model, twin.data
    c = d.xipos[twin.payload_body]
    F, M = np.zeros(3), np.zeros(3)
    for name in ("left_hand", "right_hand", "payload"):
        b = obj_id(m, mujoco.mjtObj.mjOBJ_BODY, name)
        acc = np.zeros(6)  # [angular; linear at the body origin], world axes, includes -gravity
        mujoco.mj_objectAcceleration(m, d, mujoco.mjtObj.mjOBJ_BODY, b, acc, 0)
        alpha = acc[:3]
        a = acc[3:] + m.opt.gravity + np.cross(alpha, d.xipos[b] - d.xpos[b])
        R = d.ximat[b].reshape(3, 3)
        F += m.body_mass[b] * a
        M += R @ np.diag(m.body_inertia[b]) @ R.T @ alpha + np.cross(d.xipos[b] - c, m.body_mass[b] * a)
    return F, M


def check_balance(twin, m_p):
    F, F_exp, M, M_exp = balance(twin, m_p)
    dF, dM = momentum_rate(twin)
    # Settled: MuJoCo's sensors come from its RNE with the actual accelerations, so the static
    # balance holds up to the momentum rate of {hands, payload} plus the solver's residual.
    # Seen: |Σ m a| ~ 1e-7 N, |Σ I α + r × m a| ~ 3e-8 N·m. Bounded here, which justifies:
    assert np.abs(dF).max() <= 1e-4 and np.abs(dM).max() <= 1e-4, (dF, dM)
    # Force: 0.5 % of the weight was asked; the argument above allows 1e-3 N. Seen ~1e-7 N.
    assert np.abs(F - F_exp).max() <= min(5e-3 * np.linalg.norm(F_exp), 1e-3), (F, F_exp)
    # Moment about the payload COM, including the hand weights' lever arms: 1e-3 N·m, i.e.
    # 5e-5 of the payload weight times its 0.2 m half-width. Seen ~1e-8 N·m.
    assert np.abs(M - M_exp).max() <= 1e-3, (M, M_exp)
    return F, M


@pytest.mark.parametrize("feed_forward", [False, True], ids=["servos_only", "gravity_ff"])
def test_static_hold_balances_payload_and_external_wrench(start, scenario, feed_forward):
    q0, _ = start
    m_p = scenario.payload["mass_kg"]
    twin = make_twin(start)
    tau = gravity_feed_forward(twin, m_p) if feed_forward else np.zeros((2, 7))
    out = settle(twin, q0, tau, 2000)  # 2 s; the slowest mode decays ~6x per 0.25 s
    assert np.abs(out["qd"][-1]).max() < 1e-6
    F0, M0 = check_balance(twin, m_p)
    W = twin.wrench_torso
    if feed_forward:
        # Gravity compensation removes most of the servo sag: seen 1.0e-3 rad against 1.3e-2 rad
        # without it; what is left comes from the soft welds' rotation (1.6e-3 rad at the ~10 N·m
        # each hand carries), which moves the load split away from the assumed half-half.
        assert np.abs(twin.q - q0).max() < 5e-3
        # Each hand then carries about half (seen 59.8 N and 57.9 N in z).
        assert abs(W[0, 2] - W[1, 2]) < 0.05 * m_p * G
    else:
        assert np.abs(twin.q - q0).max() < 0.05  # servo sag, seen 1.3e-2 rad

    # A known extra wrench on the payload, at its COM, in torso axes.
    f_ext, t_ext = np.array([15.0, -10.0, 25.0]), np.array([2.0, -3.0, 1.5])
    d = twin.data
    d.xfrc_applied[twin.payload_body] = np.r_[f_ext, t_ext]
    out = settle(twin, q0, tau, 3000)
    F1, M1 = check_balance(twin, m_p)
    # The summed reading changes by −F_ext (seen to 2e-7 N); the moment by −τ_ext plus the
    # change of the hand weights' moment as the payload shifts (in M_exp; seen 2e-4 N·m).
    np.testing.assert_allclose(F1 - F0, -f_ext, atol=1e-3)
    np.testing.assert_allclose(M1 - M0, -t_ext, atol=2e-3)
    # The recorded arrays have the documented shapes, and the time advanced.
    assert out["payload_pose"].shape == (3000, 4, 4) and out["wrench_torso"].shape == (3000, 2, 6)
    assert out["wrench_sensor"].shape == (3000, 2, 6) and out["q"].shape == (3000, 2, 7)
    assert out["time_s"][-1] == pytest.approx(5.0, abs=1e-9) == twin.time_s


def test_wrench_torso_is_sensor_wrench_in_torso_axes(start):
    twin = make_twin(start)
    z = np.zeros((2, 7))
    for _ in range(50):
        twin.step(twin.q, z, z)
    Ws, Wt = twin.wrench_sensor, twin.wrench_torso
    R = twin.sensor_poses[:, :3, :3]
    for i in range(2):
        np.testing.assert_allclose(Wt[i, :3], R[i] @ Ws[i, :3], atol=1e-12)
        np.testing.assert_allclose(Wt[i, 3:], R[i] @ Ws[i, 3:], atol=1e-12)
    twin.reset()
    assert twin.time_s == 0.0 and np.all(twin.qd == 0.0)


def test_the_twin_takes_the_scenarios_gravity_unless_given(start):
    # A review: a scenario on Mars ([simulation] gravity_m_s2) got Earth's gravity in the twin,
    # whose wrist forces then disagreed with Rapier's by a factor of 2.6 without a word.
    q0, grasp = start
    mars = bimanual.Scenario.load("paper-rmpc").with_values({"simulation.gravity_m_s2": [0.0, 0.0, -3.71]})
    np.testing.assert_array_equal(mars.simulation["gravity_m_s2"], [0.0, 0.0, -3.71])
    assert bimanual.Scenario.load("paper-rmpc").simulation["gravity_m_s2"] is None
    twin = MujocoTwin(scenario=mars, q0=q0, grasp=grasp, kp=KP, kv=KV)
    np.testing.assert_array_equal(twin.model.opt.gravity, [0.0, 0.0, -3.71])
    twin = MujocoTwin(scenario=mars, q0=q0, grasp=grasp, kp=KP, kv=KV, gravity_m_s2=[0.0, -1.0, 0.0])
    np.testing.assert_array_equal(twin.model.opt.gravity, [0.0, -1.0, 0.0])


def test_bad_twin_arguments_are_typed_errors_naming_them(start):
    # A hostile review: these built a twin (or stepped it) and gave wrong numbers without a word.
    q0, grasp = start
    doubled = grasp * 2
    with pytest.raises(bimanual.ArgumentError, match=r"^grasp\[0\]: not a rigid transform"):
        make_twin((q0, doubled))
    with pytest.raises(bimanual.ShapeError, match=r"^grasp: expected shape \(2, 4, 4\)"):
        make_twin((q0, grasp[0]))
    with pytest.raises(bimanual.ArgumentError, match="kp must be at least 0"):
        make_twin(start, kp=-KP)
    with pytest.raises(bimanual.ArgumentError, match="effort_limit must be at least 0"):
        make_twin(start, effort_limit=-1.0)
    for solref in [(-0.002, 1.0), (float("nan"), 1.0), (0.0, 1.0)]:
        with pytest.raises(bimanual.ArgumentError, match="weld_solref"):
            make_twin(start, weld_solref=solref)
    with pytest.raises(bimanual.ShapeError, match="gravity_m_s2: expected 3 numbers"):
        make_twin(start, gravity_m_s2=[0.0, 0.0])
    off = q0.copy()
    off[0, 0] += 0.05
    with pytest.raises(bimanual.ArgumentError, match="q0: the hands are off the grasp"):
        make_twin((off, grasp))
    twin = make_twin(start)
    bad = q0.copy()
    bad[0, 0] = np.nan
    with pytest.raises(bimanual.NonFiniteError, match="q_cmd must be finite"):
        twin.step(bad, np.zeros_like(q0), np.zeros_like(q0))
    with pytest.raises(bimanual.ShapeError, match="q_cmd must be"):
        twin.step(q0[0], np.zeros_like(q0), np.zeros_like(q0))
