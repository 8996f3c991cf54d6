"""Runs on the Rapier engine: accuracy with feed-forward, what feed-forward buys, internal
force, sensors, determinism and failure reports."""

import numpy as np
import pytest

import bimanual

SCENARIOS = ["paper-rmpc", "paper-rmrc", "paper-rmac"]
LEVELS = ["position", "velocity", "acceleration"]
G = 9.81


@pytest.fixture(scope="module")
def runs():
    out = {}
    for s in SCENARIOS:
        for lv in LEVELS:
            out[(s, lv, True)] = bimanual.run(s, level=lv, engine="rapier", progress=False)
        out[(s, "position", False)] = bimanual.run(s, level="position", engine="rapier", feedforward=False, progress=False)
    return out


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("level", LEVELS)
def test_feedforward_tracking_and_squeeze(runs, scenario, level):
    """Measured over the nine runs (weld solved directly): position within 3.3e-4 mm, angles
    2.3e-5 deg, peak squeeze 0.0031 N; the bounds are about three times that."""
    r = runs[(scenario, level, True)]
    s = r.summary()
    assert max(s.max_position_error_mm) <= 1e-3, s.max_position_error_mm
    assert max(s.max_euler_xyz_error_deg) <= 1e-4, s.max_euler_xyz_error_deg
    assert s.internal["peak_squeeze_n"] <= 0.01, s.internal["peak_squeeze_n"]
    assert s.internal["torque_saturated_steps"] == [0, 0]
    assert r.physics["feedforward"] is True


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_without_feedforward_the_arms_sag_like_the_paper_saw(runs, scenario):
    """PD servos alone sag under the payload by millimetres (the paper's RMPC z error was
    4.566 mm); feed-forward removes almost all of it."""
    off = runs[(scenario, "position", False)].summary()
    on = runs[(scenario, "position", True)].summary()
    assert 1.0 < off.max_position_error_mm[2] < 20.0
    assert max(off.max_position_error_mm) > 100 * max(on.max_position_error_mm)


def test_wrist_sensors_and_hand_wrenches_balance_the_payload(runs):
    r = runs[("paper-rmac", "acceleration", True)]
    m = 10.0
    k = len(r) - 1  # at rest at the end
    f = r.on_payload[k, :, :3].sum(axis=0)
    np.testing.assert_allclose(f, [0, 0, m * G], atol=1e-3)
    sensors = r.wrench_torso[k, :, :3].sum(axis=0)
    np.testing.assert_allclose(sensors, [0, 0, (m + 2 * 1.0) * G], atol=1e-3)
    # The same wrench in sensor axes: rotate back with the sensor frame orientation.
    robot = bimanual.Robot.humanoid()
    for i, name in enumerate(r.arm_names):
        R = robot.arm(name).frame_pose(f"{name}_ft_sensor", r.q[k, i])[:3, :3]
        np.testing.assert_allclose(R @ r.wrench_sensor[k, i, :3], r.wrench_torso[k, i, :3], atol=1e-9)
        np.testing.assert_allclose(R @ r.wrench_sensor[k, i, 3:], r.wrench_torso[k, i, 3:], atol=1e-9)
    # During the motion the hands' net force is what accelerates the payload: m (a − g).
    t = r.time_s
    p = r.payload_actual[:, :3, 3]
    acc = np.gradient(np.gradient(p, t, axis=0), t, axis=0)
    net = r.on_payload[:, :, :3].sum(axis=1)
    mid = slice(1000, 9000)
    # m·a itself is at most 0.12 N here, so the tolerance must be well below that: measured
    # residual 1.2e-4 N (finite-difference accelerations of the logged path; 0.003 N when first
    # measured, with the payload on two welds).
    assert np.abs(m * acc[mid]).max() > 0.05
    np.testing.assert_allclose(net[mid], m * (acc[mid] - [0, 0, -G]), atol=5e-4)


def test_internal_force_is_reported(runs):
    r = runs[("paper-rmrc", "velocity", True)]
    s = r.summary()
    assert r.squeeze_n.shape == (len(r),) and r.internal_force_n.shape == (len(r),)
    assert s.internal["peak_squeeze_n"] == pytest.approx(np.abs(r.squeeze_n).max())
    assert s.internal["rms_internal_force_n"] == pytest.approx(np.sqrt(np.mean(r.internal_force_n**2)))
    assert "|squeeze force| (N)" in str(s)
    # The weld closes to 2.1e-9 (m and rad) on this run.
    assert r.weld_error.shape == (len(r), 2, 2) and r.weld_error.max() < 1e-8


@pytest.mark.parametrize("scenario, level", [("paper-rmpc", "position"), ("paper-rmrc", "velocity"),
                                             ("paper-rmac", "acceleration")])
def test_with_feedforward_the_hands_do_not_squeeze_the_payload(scenario, level):
    """The feed-forward splits the payload's wrench with no internal part, and the loop closes
    exactly (one weld against the multibody dynamics), so what internal force remains is the
    servos' tracking error. Measured peak: 0.0026, 0.0023, 0.0036 N and 0.0014, 0.0019,
    0.0029 N·m (0.0086, 0.0125, 0.0104 N with the weld by 8 Gauss–Seidel iterations, 0.30-0.45 N
    with two welds)."""
    s = bimanual.run(scenario, level=level, engine="rapier", progress=False).summary()
    assert s.internal["peak_internal_force_n"] <= 0.015
    assert s.internal["peak_internal_moment_nm"] <= 0.01


def test_measured_feedback_makes_rmacs_arms_fight_but_not_rmrcs():
    """Closing RMAC's loop on each arm's measured pose and velocity squeezes the payload; RMRC's
    on measured poses does not, because with the weld solved exactly both hands measure poses of
    one rigid payload (with Gauss–Seidel at 8 iterations it did: 1.2–1.4 N RMS, a solver
    artefact). Measured: RMAC 15–31 N RMS against 0.002 N commanded; RMRC 0.0045 N."""
    meas = bimanual.run("paper-rmrc", level="acceleration", engine="rapier", feedback="measured", progress=False).summary()
    cmd = bimanual.run("paper-rmrc", level="acceleration", engine="rapier", progress=False).summary()
    assert meas.internal["rms_internal_force_n"] > 1000 * cmd.internal["rms_internal_force_n"]
    rmrc = bimanual.run("paper-rmrc", level="velocity", engine="rapier", feedback="measured", progress=False).summary()
    assert rmrc.internal["rms_internal_force_n"] < 0.02
    assert max(rmrc.max_position_error_mm) < 1e-5


def test_rapier_runs_are_deterministic():
    a = bimanual.run("paper-rmpc", level="velocity", engine="rapier", control_rate_hz=500, progress=False)
    b = bimanual.run("paper-rmpc", level="velocity", engine="rapier", control_rate_hz=500, progress=False)
    assert np.array_equal(a.q, b.q) and np.array_equal(a.wrench_sensor, b.wrench_sensor)
    assert np.array_equal(a.payload_actual, b.payload_actual)


@pytest.mark.parametrize("physics", [{"substeps": 2}, {"substeps": 4}, {"physics_rate_hz": 3000, "substeps": 2}])
def test_substeps_track_the_joint_commands_as_one_step_does(physics):
    # Rapier's substeps all see the spring target a physics step sets; the engine holds the mean
    # of the substeps' own targets. Holding the period's end instead made the joints lead their
    # commands by (n − 1)/(2n) of a period's motion: measured 0.2501 and 0.3750 of q̇*·dt at 2 and
    # 4 substeps, 5.1e-5 and 7.7e-5 rad, and the payload 0.0094 and 0.014 mm off its path. Now:
    # lead 0.0003 of q̇*·dt, at most 9.4e-7 rad (one step per period: 8.7e-7), the payload
    # 0.00014 mm off.
    r = bimanual.run("paper-rmac", level="acceleration", engine="rapier", progress=False, **physics)
    dt = r.time_s[1] - r.time_s[0]
    lag, motion = (r.q - r.q_cmd)[200:].ravel(), (r.qd_cmd[200:] * dt).ravel()
    lead = np.dot(lag, motion) / np.dot(motion, motion)
    assert abs(lead) <= 0.002, lead
    assert np.abs(lag).max() <= 2e-6
    error = r.payload_desired[:, :3, 3] - r.payload_actual[:, :3, 3]
    assert np.abs(error).max() <= 0.0005e-3


def test_physics_settings_and_errors():
    r = bimanual.run("paper-rmpc", level="position", engine="rapier", physics_rate_hz=2000, substeps=1, pgs_iterations=8, progress=False)
    assert r.physics["physics_rate_hz"] == 2000 and r.physics["pgs_iterations"] == 8
    with pytest.raises(bimanual.ArgumentError, match="whole multiple"):
        bimanual.run("paper-rmpc", engine="rapier", physics_rate_hz=1500, progress=False)
    with pytest.raises(bimanual.ArgumentError, match="only applies to engine=\"rapier\""):
        bimanual.run("paper-rmpc", feedforward=False, progress=False)
    with pytest.raises(bimanual.ArgumentError, match="feedback"):
        bimanual.run("paper-rmpc", engine="rapier", feedback="psychic", progress=False)


def test_a_payload_the_arms_cannot_hold_stops_the_run():
    text = bimanual.Scenario.load("paper-rmpc").text.replace("mass_kg = 10.0", "mass_kg = 150.0")
    heavy = bimanual.Scenario.from_string(text, source="heavy.toml")
    with pytest.raises(bimanual.SimulationError) as info:
        bimanual.run(heavy, level="position", engine="rapier", progress=False)
    # It cannot even hold still: the static torques say so before the world is built.
    assert info.value.time_s is None
    assert "beyond its effort limit" in str(info.value) and "cannot hold it" in str(info.value)



def test_a_payload_lost_during_the_motion_stops_the_run_with_time_and_cause():
    # 45 kg is holdable at rest (the static check passes) but not through a 0.2 s motion.
    text = (bimanual.Scenario.load("paper-rmac").text.replace("mass_kg = 10.0", "mass_kg = 45.0")
            .replace("duration_s = 10.0", "duration_s = 0.2"))
    with pytest.raises(bimanual.SimulationError) as info:
        bimanual.run(bimanual.Scenario.from_string(text), level="position", engine="rapier", progress=False)
    assert 0 < info.value.time_s < 0.2
    # The health policy sees the payload sag past its tracking threshold before it is lost.
    assert info.value.quantity == "tracking_error_m" and info.value.threshold == 0.02
    assert "torque limit" in str(info.value)


@pytest.mark.parametrize("kwargs, name, exc", [({"substeps": -1}, "substeps", bimanual.ArgumentError),
                                               ({"pgs_iterations": 0}, "pgs_iterations", bimanual.ArgumentError),
                                               ({"substeps": 1.5}, "substeps", bimanual.ArgumentTypeError),
                                               ({"substeps": 2**64}, "substeps", bimanual.ArgumentError)])
def test_physics_counts_must_be_whole_positive_numbers(kwargs, name, exc):
    with pytest.raises(exc, match=f"{name}: expected a whole number"):
        bimanual.run("paper-rmpc", engine="rapier", progress=False, **kwargs)


def test_each_arms_trace_has_its_feed_forward_torques(runs):
    # A review: the (K, 2, n) error for arms of unequal joint counts sent users to
    # result.arm(name).joint_feedforward, which did not exist.
    r = runs[("paper-rmrc", "velocity", True)]
    for i, name in enumerate(r.arm_names):
        np.testing.assert_array_equal(r.arm(name).joint_feedforward, r.joint_feedforward[:, i])
    assert bimanual.run("paper-rmrc", level="velocity", progress=False).arm("left").joint_feedforward is None


def test_commands_that_open_the_chain_stop_a_rapier_run_as_they_stop_a_kinematic_one(tmp_path):
    # A review: a 7-joint Panda and a 6-joint one (its wrist locked) walked into the 6-joint
    # arm's wrist singularity. The damped commands opened the chain; the kinematic engine
    # stopped, while on Rapier the weld held the hands together and the arms fought through the
    # payload with 45 N, silently. The commanded hands are now checked on Rapier too.
    from robots import dual_panda_urdf

    urdf = dual_panda_urdf(tmp_path)
    text = f"""name = "dual-panda"
level = "velocity"
[robot]
urdf = "{urdf}"
[robot.arms.left]
base_link = "base"
tip_link = "left_panda_hand_tcp"
[robot.arms.right]
base_link = "base"
tip_link = "right_panda_hand_tcp"
[robot.locked_deg]
right_panda_joint7 = 0.0
[payload]
size_m = [0.3, 0.3, 0.3]
mass_kg = 2.0
inertia_kg_m2 = [0.03, 0.03, 0.03]
[trajectory]
duration_s = 4.0
start = {{ position_mm = [500, 0, 350], euler_xyz_deg = [0, 0, 0] }}
end = {{ position_mm = [550, 50, 450], euler_xyz_deg = [10, -10, 20] }}
[grasp]
kind = "side_faces"
"""
    scenario = bimanual.Scenario.from_string(text, source=str(tmp_path / "panda.toml"))
    stopped = {}
    with pytest.warns(UserWarning):  # the fingers are locked (a note)
        for engine in ("kinematic", "rapier"):
            with pytest.raises(bimanual.SimulationError) as info:
                bimanual.run(scenario, engine=engine, progress=False)
            stopped[engine] = info.value
    kinematic, rapier = stopped["kinematic"], stopped["rapier"]
    assert kinematic.quantity == "residual_m" and rapier.quantity == "command_residual_m"
    assert rapier.time_s == kinematic.time_s and rapier.value == pytest.approx(kinematic.value, rel=1e-9)
    assert "commanded closed-chain residual (position)" in str(rapier)
