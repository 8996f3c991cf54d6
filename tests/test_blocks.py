"""The controller's building blocks on their own: payload trajectories, the grasp (closed-chain
resolution and grasp-matrix algebra), the payload's required wrench and the single-arm
controller, each checked against closed forms, finite differences or numpy."""

import numpy as np
import pytest

import bimanual
from bimanual import ArmController, Grasp, PayloadTrajectory, payload_wrench


def rot(axis, angle):
    c, s = np.cos(angle), np.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


def pose(R=np.eye(3), p=(0.0, 0.0, 0.0)):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


def log_so3(R):
    angle = np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))
    if angle < 1e-12:
        return np.zeros(3)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return w * angle / (2 * np.sin(angle))


def skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


START = pose(rot(2, 0.1), (0.6, 0.0, 0.27))
END = pose(rot(0, 0.4) @ rot(1, -0.3) @ rot(2, 0.8), (0.8, 0.2, 0.05))
GRASP = np.stack([pose(rot(0, -np.pi / 2), (0.01, 0.2, -0.02)), pose(rot(0, np.pi / 2), (0.0, -0.2, 0.03))])


# --- PayloadTrajectory -------------------------------------------------------------------------


def test_quintic_position_follows_the_closed_form_and_rests_at_both_ends():
    tr = PayloadTrajectory.quintic(START, END, 2.0)
    for t in (0.0, 0.3, 1.0, 1.7, 2.0):
        tau = t / 2.0
        s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
        np.testing.assert_allclose(tr.sample(t)["pose"][:3, 3], START[:3, 3] + s * (END[:3, 3] - START[:3, 3]), atol=1e-15)
    for t in (0.0, 2.0, 3.0):
        np.testing.assert_allclose(tr.sample(t)["velocity"], 0.0, atol=1e-15)
    np.testing.assert_allclose(tr.sample(5.0)["pose"], END, atol=1e-14)
    np.testing.assert_allclose(tr.start_pose, START, atol=1e-15)
    assert tr.duration_s == 2.0 and repr(tr) == "PayloadTrajectory(quintic, duration_s=2)"


@pytest.mark.parametrize("make", ["quintic_euler", "quintic_geodesic", "waypoints"])
def test_twist_and_acceleration_are_the_derivatives_of_the_pose(make):
    mid = pose(rot(1, 0.5) @ rot(2, 2.0), (0.7, -0.1, 0.2))
    tr = {
        "quintic_euler": lambda: PayloadTrajectory.quintic(START, END, 2.0),
        "quintic_geodesic": lambda: PayloadTrajectory.quintic(START, END, 2.0, orientation="geodesic"),
        "waypoints": lambda: PayloadTrajectory.waypoints([0.0, 0.8, 2.0], np.stack([START, mid, END])),
    }[make]()
    h = 1e-5
    for t in np.linspace(0.1, 1.9, 7):
        a, b, c = (tr.sample(x) for x in (t - h, t, t + h))
        v = (c["pose"][:3, 3] - a["pose"][:3, 3]) / (2 * h)
        w = log_so3(c["pose"][:3, :3] @ a["pose"][:3, :3].T) / (2 * h)   # root frame
        np.testing.assert_allclose(b["velocity"], np.r_[v, w], atol=1e-8)
        acc = (c["velocity"] - a["velocity"]) / (2 * h)
        np.testing.assert_allclose(b["acceleration"], acc, atol=1e-7)


def test_waypoints_pass_through_their_poses_and_keep_turning_past_180_degrees():
    poses = np.stack([pose(rot(2, a), (0.5 + 0.1 * k, 0.0, 0.3)) for k, a in enumerate((0.0, 2.5, 5.0))])
    tr = PayloadTrajectory.waypoints(np.array([0.0, 1.0, 2.0]), poses)
    for k, t in enumerate((0.0, 1.0, 2.0)):
        np.testing.assert_allclose(tr.sample(t)["pose"], poses[k], atol=1e-12)
    # From 2.5 rad to 5.0 rad about z the path goes on turning positively (not back through 0).
    assert all(tr.sample(t)["velocity"][5] > 0 for t in np.linspace(0.05, 1.95, 20))
    assert tr.sample(np.zeros((3, 2)))["pose"].shape == (3, 2, 4, 4)


def test_a_scenario_trajectory_is_the_scenario_motion():
    s = bimanual.Scenario.load("paper-rmrc")
    t = np.linspace(0, s.duration_s, 11)
    for key in ("pose", "velocity", "acceleration"):
        np.testing.assert_array_equal(s.trajectory.sample(t)[key], s.sample(t)[key])


def test_bad_trajectories_are_typed_errors():
    with pytest.raises(bimanual.ArgumentError, match="duration_s"):
        PayloadTrajectory.quintic(START, END, 0.0)
    with pytest.raises(bimanual.ArgumentError, match="orientation"):
        PayloadTrajectory.quintic(START, END, 1.0, orientation="slerp")
    with pytest.raises(bimanual.ArgumentError, match=r"poses\[1\]: not a rigid transform"):
        PayloadTrajectory.waypoints([0.0, 1.0], np.stack([START, 2 * END]))
    with pytest.raises(bimanual.ShapeError, match="2 poses for 3 times_s"):
        PayloadTrajectory.waypoints([0.0, 1.0, 2.0], np.stack([START, END]))
    with pytest.raises(bimanual.ArgumentError, match="waypoints"):
        PayloadTrajectory.waypoints([0.0, 0.0], np.stack([START, END]))
    with pytest.raises(bimanual.NonFiniteError):
        PayloadTrajectory.quintic(START, END, 1.0).sample(np.nan)


# --- Grasp: the closed chain -------------------------------------------------------------------


def test_resolved_hands_are_rigidly_attached_and_their_motion_is_rigid_body_kinematics():
    g = Grasp(GRASP)
    tr = PayloadTrajectory.quintic(START, END, 2.0)
    h = 1e-5
    for t in (0.4, 1.0, 1.6):
        m = tr.sample(t)
        hands = g.resolve(m["pose"], m["velocity"], m["acceleration"])
        np.testing.assert_allclose(hands["pose"], m["pose"] @ GRASP, atol=1e-15)
        a, c = (tr.sample(x) for x in (t - h, t + h))
        pa, pc = (g.resolve(x["pose"], x["velocity"])["pose"] for x in (a, c))
        for i in range(2):
            v = (pc[i, :3, 3] - pa[i, :3, 3]) / (2 * h)
            w = log_so3(pc[i, :3, :3] @ pa[i, :3, :3].T) / (2 * h)
            np.testing.assert_allclose(hands["twist"][i], np.r_[v, w], atol=1e-8)
            ta, tc = (g.resolve(x["pose"], x["velocity"], x["acceleration"])["twist"][i] for x in (a, c))
            np.testing.assert_allclose(hands["accel"][i], (tc - ta) / (2 * h), atol=1e-7)


def test_payload_pose_and_residual_read_the_chain_back_from_the_hands():
    g = Grasp.from_poses(START, START @ GRASP)
    np.testing.assert_allclose(g.payload_from_hand, GRASP, atol=1e-15)
    hands = END @ GRASP
    np.testing.assert_allclose(g.payload_pose(hands), END, atol=1e-14)
    np.testing.assert_allclose(g.residual(hands), 0.0, atol=1e-14)
    # The right-side hand 3 mm off along the left-side hand's x axis: the residual (the grasp's
    # relative pose minus the actual one) is [-3 mm, 0, 0; 0].
    moved = hands.copy()
    moved[1, :3, 3] += 0.003 * hands[0, :3, 0]
    np.testing.assert_allclose(g.residual(moved), [-0.003, 0, 0, 0, 0, 0], atol=1e-12)
    # The payload estimate is the midpoint: half the offset.
    np.testing.assert_allclose(g.payload_pose(moved)[:3, 3], END[:3, 3] + 0.0015 * hands[0, :3, 0], atol=1e-12)


# --- Grasp: wrenches ---------------------------------------------------------------------------


def test_grasp_matrix_sums_hand_wrenches_about_the_payload_origin():
    g = Grasp(GRASP)
    G = g.grasp_matrix(END)
    assert G.shape == (6, 12)
    rng = np.random.default_rng(3)
    h = rng.normal(size=(2, 6))
    points = (END @ GRASP)[:, :3, 3]
    f = h[0, :3] + h[1, :3]
    m = h[0, 3:] + h[1, 3:] + sum(np.cross(points[i] - END[:3, 3], h[i, :3]) for i in range(2))
    np.testing.assert_allclose(G @ h.reshape(12), np.r_[f, m], atol=1e-14)


def test_load_sharing_makes_the_wrench_with_no_internal_part_and_squeeze_is_measured():
    g = Grasp(GRASP)
    w = np.array([1.0, -2.0, 98.1, 0.3, -0.1, 0.2])
    shared = g.share_load(END, w)
    np.testing.assert_allclose(g.grasp_matrix(END) @ shared.reshape(12), w, atol=1e-12)
    internal = g.internal_wrench(END, shared)
    assert internal["force_norm_n"] < 1e-12 and abs(internal["squeeze_n"]) < 1e-12
    # Pressing 5 N towards each other along the line between the grasp points: 5 N of squeeze,
    # all of it internal.
    points = (END @ GRASP)[:, :3, 3]
    e12 = (points[1] - points[0]) / np.linalg.norm(points[1] - points[0])
    press = np.array([np.r_[5 * e12, 0, 0, 0], np.r_[-5 * e12, 0, 0, 0]])
    internal = g.internal_wrench(END, shared + press)
    assert internal["squeeze_n"] == pytest.approx(5.0, abs=1e-12)
    np.testing.assert_allclose(internal["per_hand"], press, atol=1e-12)


def test_payload_wrench_is_newton_euler():
    I_body = np.array([[0.2, 0.01, 0.0], [0.01, 0.3, 0.02], [0.0, 0.02, 0.4]])
    twist = np.array([0.1, 0.2, -0.3, 0.5, -0.4, 0.3])
    accel = np.array([1.0, -0.5, 2.0, 0.7, 0.2, -0.6])
    w = payload_wrench(4.0, I_body, END, twist, accel, gravity_m_s2=[0.0, 0.0, -9.81])
    R = END[:3, :3]
    I = R @ I_body @ R.T
    omega, alpha = twist[3:], accel[3:]
    np.testing.assert_allclose(w[:3], 4.0 * (accel[:3] - [0, 0, -9.81]), atol=1e-13)
    np.testing.assert_allclose(w[3:], I @ alpha + np.cross(omega, I @ omega), atol=1e-14)
    np.testing.assert_allclose(payload_wrench(2.0, I_body, START), [0, 0, 2 * 9.81, 0, 0, 0], atol=1e-14)


def test_bad_grasps_and_wrenches_are_typed_errors():
    with pytest.raises(bimanual.ShapeError, match=r"\(2, 4, 4\)"):
        Grasp(GRASP[:1])
    with pytest.raises(bimanual.ArgumentError, match="coincide"):
        Grasp(np.stack([GRASP[0], GRASP[0]]))
    g = Grasp(GRASP)
    with pytest.raises(bimanual.ShapeError, match="hand_wrenches"):
        g.internal_wrench(END, np.zeros((3, 6)))
    with pytest.raises(bimanual.NonFiniteError):
        g.share_load(END, [np.nan, 0, 0, 0, 0, 0])
    with pytest.raises(bimanual.ArgumentError, match="symmetric"):
        payload_wrench(1.0, [[1, 0.5, 0], [0, 1, 0], [0, 0, 1]], END)
    with pytest.raises(bimanual.ArgumentError, match="mass_kg"):
        payload_wrench(-1.0, np.eye(3), END)


# --- ArmController -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def left():
    return bimanual.Robot.humanoid().arm("left")


Q0 = np.array([0.3, -0.4, 0.2, -1.2, 0.1, 0.5, -0.2])


def test_rmrc_first_step_is_the_pose_error_times_the_gain_through_the_jacobian(left):
    c = ArmController(left, Q0, level="velocity", velocity_kp_per_s=20.0)
    target = left.fk(Q0)
    target[:3, 3] += [0.002, -0.001, 0.003]
    r = c.step(target, dt_s=0.001)
    # J q̇ = K_p e whatever the null-space term adds (it lies in J's null space).
    np.testing.assert_allclose(left.jacobian(Q0) @ r["qd"], 20.0 * np.r_[0.002, -0.001, 0.003, 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(r["q"], Q0 + 0.001 * r["qd"], atol=1e-15)
    assert r["sigma_min"] > 0.05 and r["damping"] == 0.0 and not r["velocity_saturated"]


@pytest.mark.parametrize("level", ["position", "velocity", "acceleration"])
def test_each_level_follows_a_moving_hand_target(left, level):
    c = ArmController(left, Q0, level=level)
    start = left.fk(Q0)
    v = np.array([0.05, 0.0, -0.03, 0.0, 0.0, 0.2])     # 5 cm/s, 3 cm/s and 0.2 rad/s about z
    dt = 0.001
    for k in range(1000):
        t = k * dt
        target = start.copy()
        target[:3, 3] += v[:3] * t
        target[:3, :3] = rot(2, v[5] * t) @ start[:3, :3]
        r = c.step(target, dt_s=dt, target_twist=v)
    want = start.copy()
    want[:3, 3] += v[:3] * 1.0
    want[:3, :3] = rot(2, 0.2) @ start[:3, :3]
    # The command for t = 1 s; RMAC's start-up transient (the target starts moving at once, the
    # arm at rest) has died out to ~1e-8 by then (critically damped at 20 rad/s).
    np.testing.assert_allclose(left.fk(r["q"]), want, atol=1e-7)


def test_arm_controller_errors_name_the_argument(left):
    with pytest.raises(bimanual.ShapeError):
        ArmController(left, np.zeros(6))
    with pytest.raises(bimanual.LimitError):
        ArmController(left, np.full(7, 10.0))
    with pytest.raises(bimanual.ArgumentError, match="level"):
        ArmController(left, Q0, level="jerk")
    with pytest.raises(bimanual.ArgumentError, match="velocity_kp_per_s"):
        ArmController(left, Q0, velocity_kp_per_s=-1.0)
    c = ArmController(left, Q0)
    with pytest.raises(bimanual.ArgumentError, match="dt_s"):
        c.step(left.fk(Q0), dt_s=0.0)
    with pytest.raises(bimanual.ArgumentError, match="qd: give q"):
        c.step(left.fk(Q0), qd=np.zeros(7), dt_s=0.001)
    with pytest.raises(bimanual.NonFiniteError):
        c.step(left.fk(Q0), q=np.full(7, np.nan), dt_s=0.001)
    c.reset(Q0 + 0.01)
    np.testing.assert_array_equal(c.command["q"], Q0 + 0.01)
    assert repr(c) == "ArmController(level='velocity', dof=7, tool='left_tool')"


def test_review_findings_measured_feedback_needs_measurements_and_inertia_is_physical(left):
    c = ArmController(left, Q0, feedback="measured")
    with pytest.raises(bimanual.ArgumentError, match="pass q"):
        c.step(left.fk(Q0), dt_s=0.001)
    a = ArmController(left, Q0, level="acceleration", feedback="measured")
    with pytest.raises(bimanual.ArgumentError, match="qd: the acceleration level"):
        a.step(left.fk(Q0), Q0, dt_s=0.001)
    # pose_error is the target minus the hand where the feedback closes.
    target = left.fk(Q0)
    target[:3, 3] += [0.001, 0.0, -0.002]
    r = c.step(target, Q0, np.zeros(7), dt_s=0.001)
    np.testing.assert_allclose(r["pose_error"], [0.001, 0.0, -0.002, 0, 0, 0], atol=1e-15)
    for bad in (-np.eye(3), np.diag([1.0, 1.0, 5.0])):
        with pytest.raises(bimanual.ArgumentError, match="not a rigid body's"):
            payload_wrench(1.0, bad, END)


def test_grasp_inputs_have_exact_shapes_and_say_so():
    g = Grasp(GRASP)
    for bad in (np.ones(12), np.ones((3, 6))):
        with pytest.raises(bimanual.ShapeError, match=r"hand_wrenches: expected shape \(2, 6\)"):
            g.internal_wrench(END, bad)
    with pytest.raises(bimanual.ShapeError, match=r"hand_poses: expected shape \(2, 4, 4\)"):
        g.residual(np.stack([END, END, END]))
    # Any memory layout reads the same.
    hands = END @ GRASP
    np.testing.assert_array_equal(g.residual(hands[::-1][::-1]), g.residual(np.asfortranarray(hands)))


def test_an_impossible_sample_is_an_out_of_memory_error():
    """The outputs are made before the input is read (review: 1e9 real times took 25 s to be
    refused); a zero-stride view stands in for a huge input without the memory."""
    tr = PayloadTrajectory.quintic(START, END, 1.0)
    times = np.broadcast_to(0.0, (10**6, 10**6))        # 1e12 times, no memory behind them
    with pytest.raises(bimanual.OutOfMemoryError):
        tr.sample(times)


def test_arm_controller_refuses_a_period_its_gains_are_unstable_at(left):
    # A review: Controller checks K_p Δt ≤ 2 at its control rate, ArmController took any dt_s,
    # and its error grew every period (2 mm → 16.5 mm in 40 steps at K_p Δt = 2.5).
    c = ArmController(left, Q0, level="velocity", velocity_kp_per_s=50.0, null_space="none")
    target = left.fk(Q0)
    target[:3, 3] += [0.002, 0.0, 0.0]
    with pytest.raises(bimanual.ArgumentError, match=r"^dt_s = 0\.05 s: the gain velocity_kp_per_s = 50 breaks "
                       r"K_p Δt ≤ 2 .* lower it to at most 40 or step with dt_s ≤ 0\.04 s"):
        c.step(target, dt_s=0.05)
    # At the bound it converges: the error shrinks every period (K_p Δt = 1.6 here).
    errors = []
    for _ in range(40):
        r = c.step(target, dt_s=0.032)
        errors.append(np.linalg.norm(left.fk(r["q"])[:3, 3] - target[:3, 3]))
    assert errors[-1] < 1e-9 and all(b <= a * 0.61 for a, b in zip(errors[:10], errors[1:11])), errors[:11]
    a = ArmController(left, Q0, level="acceleration", null_space="none")
    with pytest.raises(bimanual.ArgumentError, match=r"^dt_s = 0\.2 s: the gain acceleration_kd_per_s"):
        a.step(target, dt_s=0.2)


def _straight_arm():
    """Seven joints in a line (axes z y y z y z y, 0.25 m apart), ±2.9 rad, 1.5 rad/s."""
    def link(n):
        return (f'<link name="{n}"><inertial><mass value="1"/>'
                '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>')
    axes = ["0 0 1", "0 1 0", "0 1 0", "0 0 1", "0 1 0", "0 0 1", "0 1 0"]
    body = link("base") + "".join(link(f"l{i}") for i in range(1, 8)) + link("tool")
    for i, ax in enumerate(axes, 1):
        parent = "base" if i == 1 else f"l{i - 1}"
        body += (f'<joint name="j{i}" type="revolute"><parent link="{parent}"/><child link="l{i}"/>'
                 f'<origin xyz="0 0 {0.1 if i == 1 else 0.25}"/><axis xyz="{ax}"/>'
                 '<limit lower="-2.9" upper="2.9" velocity="1.5" effort="50"/></joint>')
    body += '<joint name="tj" type="fixed"><parent link="l7"/><child link="tool"/><origin xyz="0 0 0.1"/></joint>'
    return bimanual.Robot.from_urdf_string(f'<robot name="straight">{body}</robot>', arms={"a": ("base", "tool")}).arm("a")


@pytest.mark.parametrize("level", ["velocity", "acceleration"])
def test_saturation_in_the_null_space_never_does_worse_than_the_uniform_slow_down(level):
    # A review: a reachable target 1.65 m away, far beyond what the speed limits allow in one
    # period, made saturation in the null space (the default) fix joints at their limits with
    # a task no set of joints could meet; the rates reversed at full speed every period and the
    # hand was still 0.91 m off after 10 s, where the uniform slow-down converges in 4 s. It now
    # fixes joints only while the remaining ones can meet the whole task.
    arm = _straight_arm()
    target = np.eye(4)
    target[:3, 3] = [0.5, 0.5, 0.2]
    final = {}
    for sns in (True, False):
        c = bimanual.ArmController(arm, np.zeros(7), level=level, saturate_in_null_space=sns)
        previous, reversals = np.zeros(7), 0
        for k in range(4000):
            cmd = c.step(target, dt_s=0.001)
            reversals += k > 2 and np.abs(cmd["qd"] - previous).max() > 1.0
            previous = cmd["qd"]
        # The hand's distance from the target by the arm's own FK of the commanded angles.
        final[sns] = np.linalg.norm(arm.fk(cmd["q"])[:3, 3] - target[:3, 3])
        # Measured: 2 (velocity) and 7 (acceleration) periods with a rate change above 1 rad/s
        # with saturation in the null space, none without; before the fix 2656 and 1223.
        assert reversals <= (20 if sns else 0), f"{level}, sns={sns}: {reversals} rate reversals"
    # Measured after 4 s: 1.9e-13 / 1.9e-13 m (velocity), 3.1e-11 / 5.4e-11 m (acceleration).
    assert final[True] < 1e-9 and final[False] < 1e-9, final


def test_saturation_in_the_null_space_meets_the_task_when_the_elbow_reaches_its_speed_limit(left):
    # A review: when the elbow reached its speed limit, saturation in the null space fixed it and
    # solved the task with the other six joints, which cannot change the reach; undamped, that
    # set still factored, by rounding, into accelerations whose hand acceleration was 300 and
    # 447 rad/s² off the task's (about 9 m/s²). Every step's hand acceleration now stays at the
    # task's size.
    q0 = bimanual.Controller("paper-rmrc").initial_q["left"]
    c = ArmController(left, q0, level="acceleration")
    start = left.fk(q0)
    v, dt = np.array([1.0, 0, 0, 0, 0, 0]), 0.001
    previous, saturated = None, 0
    for k in range(80):
        target = start.copy()
        target[:3, 3] += v[:3] * k * dt
        r = c.step(target, dt_s=dt, target_twist=v, target_accel=np.zeros(6))
        if previous is not None:
            q, qd, qdd = previous["q"], previous["qd"], r["qdd"]
            q_mid, qd_mid = q + qd * dt / 2 + qdd * dt * dt / 8, qd + qdd * dt / 2
            hand_accel = left.jacobian(q_mid) @ qdd + left.jacobian_dot(q_mid, qd_mid) @ qd_mid
            assert np.linalg.norm(hand_accel) < 50.0, (k, hand_accel)
        saturated += r["velocity_saturated"]
        previous = r
    assert saturated > 20
