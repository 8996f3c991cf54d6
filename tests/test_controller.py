"""bimanual.Controller in the user's own loop: the same controller bimanual.run drives."""

import sys

import numpy as np
import pytest

import bimanual


@pytest.mark.parametrize("level", ["position", "velocity", "acceleration"])
def test_stepping_the_controller_reproduces_a_kinematic_run_bit_for_bit(level):
    r = bimanual.run("paper-rmrc", level=level, progress=False)
    c = bimanual.Controller("paper-rmrc", level=level)
    c.reset(c.initial_q)
    np.testing.assert_array_equal(c.grasp, r.grasp)
    dt = c.period_s
    for k in range(len(r) - 1):
        # The kinematic engine's measured joints are the last command: feed them back.
        command = c.step(k * dt, q=r.q[k], qd=r.qd[k])
        if k % 997 == 0 or k == len(r) - 2:
            np.testing.assert_array_equal(command.q, r.q_cmd[k + 1])
            np.testing.assert_array_equal(command.qd, r.qd_cmd[k + 1])
    np.testing.assert_array_equal(command.qdd, r.qdd_cmd[-1])


def test_without_measurements_it_closes_on_its_own_command():
    c = bimanual.Controller("paper-rmac", level="acceleration")
    c.reset(c.initial_q)
    r = bimanual.run("paper-rmac", level="acceleration", progress=False)
    for k in range(200):
        command = c.step(k * c.period_s)
    np.testing.assert_array_equal(command.q, r.q_cmd[200])
    left = command.arm("left")
    assert left["q"].shape == (7,) and left["sigma_min"] > 0.1 and not left["velocity_saturated"]


def test_streaming_an_online_target_follows_it():
    """Teleoperation: a payload target given each period instead of the scenario's motion."""
    c = bimanual.Controller("paper-rmrc", level="velocity")
    c.reset(c.initial_q)
    start = bimanual.Scenario.load("paper-rmrc").start_pose
    robot = bimanual.Robot.humanoid()
    v = np.array([0.02, 0.0, 0.0, 0.0, 0.0, 0.0])     # 2 cm/s along x
    for k in range(1000):
        t = k * c.period_s
        pose = start.copy()
        pose[0, 3] += v[0] * t
        command = c.step(t, payload_pose=pose, payload_twist=v)
    # After 1 s both hands carry the payload 2 cm along x: each hand's pose through the grasp.
    want = start.copy()
    want[0, 3] += 0.02
    for i, arm in enumerate(("left", "right")):
        hand = robot.arm(arm).fk(command.arm(arm)["q"])
        np.testing.assert_allclose(hand @ np.linalg.inv(c.grasp[i]), want, atol=1e-6)


def test_bad_use_is_a_typed_error_naming_the_argument():
    c = bimanual.Controller("paper-rmrc", level="velocity")
    with pytest.raises(bimanual.ArgumentError, match="call reset"):
        c.step(0.0)
    q0 = c.initial_q
    c.reset(q0)
    with pytest.raises(bimanual.ArgumentError, match=r"time went backwards, from 0.0 s \(the last step or reset\) to -1.0 s"):
        c.step(-1.0)  # before the reset time
    c.step(0.5)
    with pytest.raises(bimanual.ArgumentError, match="time went backwards"):
        c.step(0.4)
    with pytest.raises(bimanual.ShapeError, match=r"q\[.left.\]"):
        c.step(0.6, q={"left": np.zeros(6), "right": q0["right"]})
    with pytest.raises(bimanual.NonFiniteError):
        c.step(0.6, q={"left": np.full(7, np.nan), "right": q0["right"]})
    # An array of the wrong shape is told the shape it needs (a review: "(N, 7)").
    for bad, got in ((np.zeros((2, 6)), r"\(2, 6\)"), (np.zeros(14), r"\(14,\)")):
        with pytest.raises(bimanual.ShapeError, match=rf"q: expected shape \(2, 7\) \(arms .*\), got {got}"):
            c.step(0.6, q=bad)
    with pytest.raises(bimanual.ArgumentError, match='not "middle"'):
        c.reset({"middle": q0["left"], "right": q0["right"]})
    # Hands that do not hold the grasp are an error, unless the grasp is taken from them.
    off = {"left": q0["left"] + 0.05, "right": q0["right"]}
    with pytest.raises(bimanual.ArgumentError, match="from its grasp"):
        c.reset(off)
    c.reset(off, regrasp=True)
    assert repr(c).startswith("Controller(level='velocity'")


def test_step_into_writes_the_same_command_into_the_callers_arrays_without_new_ones():
    import tracemalloc

    a = bimanual.Controller("paper-rmac", level="acceleration")
    b = bimanual.Controller("paper-rmac", level="acceleration")
    a.reset(a.initial_q)
    b.reset(b.initial_q)
    q, qd, qdd = np.zeros((2, 7)), np.zeros((2, 7)), np.zeros((2, 7))
    measured_q = np.array([a.initial_q["left"], a.initial_q["right"]])
    measured_qd = np.zeros((2, 7))
    for k in range(50):
        t = k * a.period_s
        a.step_into(t, q, qd, qdd, q=measured_q, qd=measured_qd)
        cmd = b.step(t, q=measured_q, qd=measured_qd)
        np.testing.assert_array_equal(q, cmd.q)
        np.testing.assert_array_equal(qdd, cmd.qdd)
        measured_q[:], measured_qd[:] = q, qd
    # The loop itself creates no arrays: Python-level allocations stay flat over 1000 calls.
    tracemalloc.start()
    before = tracemalloc.take_snapshot()
    for k in range(50, 1050):
        a.step_into(k * a.period_s, q, qd, qdd, q=measured_q, qd=measured_qd)
    after = tracemalloc.take_snapshot()
    tracemalloc.stop()
    grown = sum(s.size_diff for s in after.compare_to(before, "filename") if s.size_diff > 0)
    assert grown < 10_000, f"{grown} bytes allocated over 1000 step_into calls"
    with pytest.raises(bimanual.ShapeError, match=r"q_out: expected shape \(2, 7\), got \(2, 6\)"):
        a.step_into(2.0, np.zeros((2, 6)), qd)
    with pytest.raises(bimanual.ArgumentError, match="C-contiguous"):
        a.step_into(2.0, np.zeros((7, 2)).T, qd)
    frozen = np.zeros((2, 7))
    frozen.flags.writeable = False
    with pytest.raises(bimanual.ArgumentError, match=r"^qd_out: must be writable \(it is read-only"):
        a.step_into(2.0, q, frozen)
    # A refused output costs no period (a review: the controller stepped, then the write
    # failed, and the command was lost): the same instant steps now, and only once.
    a.step_into(2.0, q, qd)
    with pytest.raises(bimanual.ArgumentError, match=r"t_s: 2.0 s was stepped already"):
        a.step_into(2.0, q, qd)
    # Times print in shortest form (a review: 1e300 came out as 301 digits).
    with pytest.raises(bimanual.ArgumentError, match=r"time went backwards, from 2.0 s \(the last step or reset\) to -1e300 s"):
        a.step_into(-1e300, q, qd)
    # One array for two outputs would get the rates over the angles: refused before stepping.
    with pytest.raises(bimanual.ArgumentError, match="q_out and qd_out: share memory"):
        a.step_into(2.001, q, q)
    with pytest.raises(bimanual.ArgumentError, match="qd_out and qdd_out: share memory"):
        a.step_into(2.001, q, qd, qd)
    both = np.zeros((4, 7))
    with pytest.raises(bimanual.ArgumentError, match="q_out and qd_out: share memory"):
        a.step_into(2.001, both[:2], both[1:3])
    a.step_into(2.001, both[:2], both[2:])  # adjacent halves of one buffer are fine


def test_step_into_reads_measured_joints_by_logical_index_whatever_their_strides():
    a = bimanual.Controller("paper-rmrc", level="velocity", feedback="measured")
    b = bimanual.Controller("paper-rmrc", level="velocity", feedback="measured")
    a.reset(a.initial_q)
    b.reset(b.initial_q)
    q_c = np.array([a.initial_q["left"], a.initial_q["right"]]) + 1e-4
    q_f = np.asfortranarray(q_c)
    out_a, out_b, qd = np.zeros((2, 7)), np.zeros((2, 7)), np.zeros((2, 7))
    a.step_into(0.0, out_a, qd.copy(), q=q_f, qd=np.asfortranarray(qd))
    b.step_into(0.0, out_b, qd.copy(), q=q_c, qd=qd)
    np.testing.assert_array_equal(out_a, out_b)


def test_measured_joints_outside_their_limits_are_reported_not_clamped():
    # The wrist jumps past its limit, further than the health limits allow: turn the check off.
    off = {key: float("inf") for key in ("max_tracking_error_m", "max_tracking_error_rad", "max_residual_m", "max_residual_rad")}
    c = bimanual.Controller("paper-rmrc", level="velocity", feedback="measured", health=off)
    c.reset(c.initial_q)
    q = np.array([c.initial_q["left"], c.initial_q["right"]])
    lower, upper = bimanual.Robot.humanoid().arm("left").limits.T
    q[0, 6] = upper[6] + 0.01          # the left wrist 0.01 rad past its limit
    command = c.step(0.0, q=q)
    assert command.arm("left")["measured_outside_limits"] == ["left_j7"]
    assert command.arm("right")["measured_outside_limits"] == []
    assert c.step(0.001).arm("left")["measured_outside_limits"] == []   # own state: none to report
    # A measured rate above the speed limit is reported too (a review: 1e6 rad/s went unsaid).
    speed = bimanual.Robot.humanoid().arm("right").velocity_limits
    qd = np.zeros((2, 7))
    qd[1, 2] = -1.01 * speed[2]
    command = c.step(0.002, q=np.array([c.initial_q["left"], c.initial_q["right"]]), qd=qd)
    assert command.arm("right")["measured_over_speed_limit"] == ["right_j3"]
    assert command.arm("left")["measured_over_speed_limit"] == []


def test_the_command_reports_the_hand_targets_and_the_measured_pose_error():
    c = bimanual.Controller("paper-rmrc", level="velocity", feedback="measured")
    c.reset(c.initial_q)
    robot = bimanual.Robot.humanoid()
    desired = c.trajectory.sample(0.25)
    grasp = bimanual.Grasp(c.grasp)
    hands = grasp.resolve(desired["pose"], desired["velocity"], desired["acceleration"])
    for k in range(249):
        c.step(k * c.period_s)
    # Measured left joints 2e-4 rad off: the pose error is the target minus the measured hand.
    last = c.step(0.25 - c.period_s)
    q = {arm: last.arm(arm)["q"] for arm in c.arm_names}
    q["left"] = q["left"] + 2e-4
    command = c.step(0.25, q=q)
    for i, arm in enumerate(c.arm_names):
        a = command.arm(arm)
        np.testing.assert_allclose(a["target_pose"], hands["pose"][i], atol=1e-15)
        np.testing.assert_allclose(a["target_twist"], hands["twist"][i], atol=1e-15)
        np.testing.assert_allclose(a["target_accel"], hands["accel"][i], atol=1e-15)
        hand = robot.arm(arm).fk(q[arm])
        dp = a["target_pose"][:3, 3] - hand[:3, 3]
        np.testing.assert_allclose(a["pose_error"][:3], dp, atol=1e-15)
    assert np.linalg.norm(command.arm("left")["pose_error"][:3]) > 5e-5
    assert np.linalg.norm(command.arm("right")["pose_error"][:3]) < 1e-5


def test_measured_hands_far_from_the_command_are_an_error_naming_the_arm():
    c = bimanual.Controller("paper-rmrc", level="velocity")
    c.reset(c.initial_q)
    c.step(0.0)
    off = {"left": c.initial_q["left"], "right": c.initial_q["right"] + np.r_[0.05, np.zeros(6)]}
    with pytest.raises(bimanual.SimulationError, match=r"measured q: far from the command.*right arm") as e:
        c.step(0.001, q=off)
    assert e.value.quantity.startswith("tracking_error") and e.value.arm == "right"
    # Loosened limits let the same state through.
    loose = bimanual.Controller("paper-rmrc", level="velocity", health={"max_tracking_error_m": 1.0,
                                "max_tracking_error_rad": 1.0, "max_residual_m": 1.0, "max_residual_rad": 1.0})
    loose.reset(loose.initial_q)
    loose.step(0.0, q=off)


def test_a_streamed_target_can_start_anywhere_the_hands_hold_the_payload():
    c = bimanual.Controller("paper-rmrc", level="velocity")
    robot = bimanual.Robot.humanoid()
    q = c.initial_q
    here = c.scenario.start_pose.copy()
    here[2, 3] += 0.05                     # where the payload really is: 5 cm higher
    q_up = {arm: robot.arm(arm).ik(here @ c.grasp[i], q[arm])
            for i, arm in enumerate(c.arm_names)}
    with pytest.raises(bimanual.ArgumentError, match="from its grasp"):
        c.reset(q_up)                      # not where the scenario's motion has it at t = 0
    c.reset(q_up, payload_pose=here)       # the same grasp, the payload where it is
    command = c.step(0.0, payload_pose=here)
    np.testing.assert_allclose(command.arm("left")["pose_error"], 0.0, atol=1e-9)
    np.testing.assert_allclose(command.q[0], q_up["left"], atol=1e-9)


def test_control_settings_by_their_scenario_keys():
    # The paper's open loop written as settings: zero gains, Euler, no null space.
    keys = {"velocity_kp_per_s": 0.0, "discretization": "euler", "null_space": "none"}
    c = bimanual.Controller("paper-rmrc", level="velocity", control=keys)
    c.reset(c.initial_q)
    r = bimanual.run("paper-rmrc", level="velocity", open_loop=True, progress=False)
    for k in range(300):
        command = c.step(k * c.period_s)
    np.testing.assert_array_equal(command.q, r.q_cmd[300])
    with pytest.raises(bimanual.ArgumentError, match=r'control\["velocity_kp"\]: "velocity_kp" is not a control setting'):
        bimanual.Controller("paper-rmrc", control={"velocity_kp": 1.0})
    with pytest.raises(bimanual.ArgumentError, match="must be ≥ 0"):
        bimanual.Controller("paper-rmrc", control={"null_gain": -1.0})
    with pytest.raises(bimanual.ArgumentTypeError, match="control: expected a dict"):
        bimanual.Controller("paper-rmrc", control=[("null_gain", 1.0)])


def test_a_streamed_target_that_jumps_away_is_an_error_not_a_broken_chain():
    """Found by review: a target 5 m off let velocity saturation open the commanded chain."""
    c = bimanual.Controller("paper-rmrc", level="velocity")
    c.reset(c.initial_q)
    here = c.trajectory.sample(0.0)["pose"]
    c.step(0.0, payload_pose=here)
    far = here.copy()
    far[0, 3] += 5.0
    with pytest.raises(bimanual.SimulationError, match="the command would leave the hands off their target or their grasp"):
        for k in range(1, 2000):
            c.step(k * c.period_s, payload_pose=far)
    # A refused step leaves no trace, not even on the clock (a review: the next step at an
    # earlier time than the refused one was "time went backwards").
    c.step(k * c.period_s - 0.5 * c.period_s, payload_pose=c.trajectory.sample(0.0)["pose"])


def test_ctrl_c_in_a_log_block_stays_ctrl_c_when_closing_the_log_fails(tmp_path):
    # A sample the log cannot hold stops it; finishing then fails. That failure used to replace
    # the KeyboardInterrupt leaving the block, so a loop's Ctrl-C handler never ran (a review).
    c = bimanual.Controller("paper-rmrc", level="velocity")
    c.reset(c.initial_q)
    bad = c.trajectory.sample(0.0)["pose"].copy()
    bad[0, 3] = 1e200
    with pytest.raises(KeyboardInterrupt) as caught:
        with c.open_log(tmp_path / "ki.mcap") as log:
            log.write(0.0, c.initial_q)
            # The write that cannot be logged says so at once (a review: it was silent until
            # close, and so was every write after it).
            with pytest.raises(bimanual.LogError, match=r"at t = 0.001 s the actual payload position \[0\] \(= 1e200\) cannot be logged"):
                log.write(0.001, c.initial_q, payload_pose=bad)
            with pytest.raises(bimanual.LogError, match="the log stopped earlier: at t = 0.001 s"):
                log.write(0.002, c.initial_q)
            raise KeyboardInterrupt
    notes = getattr(caught.value, "__notes__", [])
    if sys.version_info >= (3, 11):
        assert any("closing the log failed" in n and "1e200" in n for n in notes), notes
    # Without an exception in flight the failure is raised.
    with pytest.raises(bimanual.LogError, match="1e200"):
        with c.open_log(tmp_path / "plain.mcap") as log:
            log.write(0.0, c.initial_q)
            log.write(0.001, c.initial_q, payload_pose=bad)
    # `info` says the log stopped, and how much it holds (a review: it said "complete" only).
    text = bimanual.logs.info(tmp_path / "ki.mcap")
    assert "the log stopped at t = 0.001 s the actual payload position [0] (= 1e200)" in text, text
    # Of the three samples the loop wrote (a review: "1 of 1", the refused ones not counted).
    assert "it holds 1 of 3 samples" in text, text


def test_a_log_of_arms_with_different_joint_counts_is_refused_not_mixed(tmp_path):
    # 6 + 8 joints split evenly into 2 x 7 and read_log mixed the arms' joints (a review).
    text = bimanual.assets.path("robots/humanoid.urdf", directory=tmp_path).read_text()
    text = text.replace('<joint name="right_ft_joint" type="fixed">',
                        '<joint name="right_ft_joint" type="revolute"><axis xyz="0 0 1"/>'
                        '<limit lower="-3" upper="3" effort="10" velocity="3"/>')
    robot = bimanual.Robot.from_urdf_string(text, arms={"left": ("torso", "left_tool"), "right": ("torso", "right_tool")},
                                           locked={"left_j7": 0.0})
    assert [len(robot.arm(a).joint_names) for a in ("left", "right")] == [6, 8]
    c = bimanual.Controller("paper-rmrc", robot=robot, level="velocity")
    c.reset(c.initial_q)
    path = tmp_path / "uneven.mcap"
    with c.open_log(path) as log:
        for k in range(5):
            log.write(k * c.period_s, c.initial_q)
    from bimanual.logs import read_log

    with pytest.raises(bimanual.LogError, match="different joint counts \\(6 and 8 joints\\)"):
        read_log(path)


def test_a_loop_writes_the_same_log_a_run_does_and_an_interrupt_leaves_it_readable(tmp_path):
    from bimanual.logs import read_log

    c = bimanual.Controller("paper-rmrc", level="velocity")
    c.reset(c.initial_q)
    path = tmp_path / "loop.mcap"
    commands, velocities = [], []
    with c.open_log(path) as log:
        for k in range(200):
            command = c.step(k * c.period_s)
            log.write((k + 1) * c.period_s, command.q, command.qd)
            commands.append(command.q)
            velocities.append(command.qd)
    data = read_log(path)
    assert data.result["status"] == "complete" and data.run["engine"] == "your loop"
    np.testing.assert_array_equal(data.q, np.array(commands))
    np.testing.assert_array_equal(data.qd, np.array(velocities))
    np.testing.assert_allclose(data.time_s, (np.arange(200) + 1) * c.period_s, atol=1e-9)
    # Never over an existing file; time must go forward.
    with pytest.raises(bimanual.LogExistsError):
        c.open_log(path)
    other = c.open_log(tmp_path / "other.mcap")
    other.write(0.5, commands[0])
    with pytest.raises(bimanual.ArgumentError, match="forward in time"):
        other.write(0.5, commands[0])
    with pytest.raises(bimanual.ArgumentTypeError, match="status: expected str, got int"):
        other.close(status=5)
    with pytest.raises(bimanual.ArgumentError, match=r"status: a control character \('\\0'\)"):
        other.close(status="done\0")
    other.close()
    # Ctrl-C in the loop: the with block closes the log, marked interrupted, readable.
    with pytest.raises(KeyboardInterrupt):
        with c.open_log(tmp_path / "cut.mcap") as log:
            for k in range(50):
                log.write(1.0 + k * c.period_s, commands[k])
            raise KeyboardInterrupt
    cut = read_log(tmp_path / "cut.mcap")
    assert cut.result["status"].startswith("interrupted: KeyboardInterrupt") and len(cut.time_s) == 50
    # The exception's text is the status on one line, control characters escaped (a review: a
    # newline and an ESC went into the log raw).
    with pytest.raises(ValueError):
        with c.open_log(tmp_path / "bad.mcap") as log:
            log.write(1.0, commands[0])
            raise ValueError("line one\nline two\x1b[31m red")
    assert read_log(tmp_path / "bad.mcap").result["status"] == "interrupted: ValueError: line one\\nline two\\u{1b}[31m red"


def test_a_loop_that_gives_no_velocities_logs_none_rather_than_zeros(tmp_path):
    # A review: without qd the log held velocities of exactly 0 rad/s, a made-up measurement
    # that Foxglove plotted and read_log returned as data.
    from mcap_protobuf.decoder import DecoderFactory
    from mcap.reader import make_reader

    from bimanual.logs import read_log

    c = bimanual.Controller("paper-rmrc", level="velocity")
    c.reset(c.initial_q)
    path = tmp_path / "angles.mcap"
    with c.open_log(path) as log:
        for k in range(20):
            log.write(k * c.period_s, c.step(k * c.period_s).q)
    data = read_log(path)
    assert data.qd.shape == data.q.shape == (20, 2, 7)
    assert np.isnan(data.qd).all() and np.isfinite(data.q).all()
    # As Foxglove sees it: each joint's velocity field is absent, not zero.
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        _, _, _, msg = next(reader.iter_decoded_messages(topics=["/joint_states"]))
    assert len(msg.joints) == 14
    assert all(j.HasField("position") and not j.HasField("velocity") for j in msg.joints)


def test_a_streamed_loop_logs_the_target_it_follows(tmp_path):
    # A review: the log's desired payload was the scenario's motion whatever the controller
    # followed, so a loop holding a streamed target still logged a 44 mm tracking error.
    from bimanual.logs import read_log

    c = bimanual.Controller("paper-rmrc", level="velocity")
    with pytest.raises(bimanual.ArgumentError, match="open_log: call reset"):
        c.open_log(tmp_path / "early.mcap")
    hold = c.trajectory.start_pose
    c.reset(c.initial_q, payload_pose=hold)
    with c.open_log(tmp_path / "held.mcap") as log:
        for k in range(3000):
            t = k * c.period_s
            command = c.step(t, payload_pose=hold)
            log.write(t, command.q, command.qd)
        # Between steps the streamed target is unknown: it must be given.
        with pytest.raises(bimanual.ArgumentError, match="payload_desired: the controller follows a streamed target"):
            log.write(t + 0.5 * c.period_s, command.q)
        log.write(t + 0.5 * c.period_s, command.q, payload_desired=hold)
    data = read_log(tmp_path / "held.mcap")
    # 3001 writes; the payload group at its default 100 Hz keeps every 10th and the last.
    np.testing.assert_array_equal(data.payload_desired, np.repeat(hold[None], 301, axis=0))
    assert data.payload_time_s[-1] == pytest.approx(2999.5 * c.period_s, abs=1e-9)
    # The hands hold the payload where it is asked: the logged error is the controller's.
    assert np.abs(data.payload_actual[:, :3, 3] - hold[:3, 3]).max() < 1e-9


def test_a_log_closed_before_its_first_sample_reads_as_no_samples(tmp_path):
    # A review: such a log (a loop that failed before its first write) was finished and indexed
    # but read_log and plot refused it, so its metadata could not be read.
    from bimanual.logs import read_log

    c = bimanual.Controller("paper-rmrc", level="velocity")
    c.reset(c.initial_q)
    c.open_log(tmp_path / "none.mcap").close()
    data = read_log(tmp_path / "none.mcap")
    assert data.q.shape == data.qd.shape == (0, 2, 7) and data.time_s.shape == (0,)
    assert data.payload_desired.shape == (0, 4, 4)
    assert data.joint_names[0] == "left_j1" and len(data.joint_names) == 14
    assert data.result["status"] == "complete" and data.result["samples"] == "0"


def _speed_limits() -> np.ndarray:
    robot = bimanual.Robot.humanoid()
    return np.array([robot.arm(name).velocity_limits for name in ("left", "right")])


#: Health limits all off: a test that drives the arms past them measures instead.
NO_HEALTH = {k: float("inf") for k in ("max_residual_m", "max_residual_rad", "max_tracking_error_m", "max_tracking_error_rad")}


def _stream(c, speed_m_s, periods, robot=None):
    """Steps `c` (reset first) after a payload target moving along x at `speed_m_s`; yields each
    command and the closed-chain residual [Δp; Δθ] of the hands it commands."""
    robot = robot or bimanual.Robot.humanoid()
    grasp = bimanual.Grasp(c.grasp)
    start = c.trajectory.start_pose
    for k in range(periods):
        pose = start.copy()
        pose[0, 3] += speed_m_s * k * c.period_s
        cmd = c.step(k * c.period_s, payload_pose=pose, payload_twist=[speed_m_s, 0, 0, 0, 0, 0])
        hands = np.array([robot.arm(a).fk(cmd.arm(a)["q"]) for a in c.arm_names])
        yield cmd, grasp.residual(hands)


def test_an_rmac_command_never_moves_a_joint_faster_than_its_limit():
    # A review: a glitched velocity reading (1e4 rad/s), a reset at 1e6 rad/s or a streamed twist
    # of 1e6 m/s gave a command whose q was radians from the last one after a 1 ms period,
    # while its q̇ was limited: q followed the unlimited acceleration.
    limits = _speed_limits()
    c = bimanual.Controller("paper-rmrc", level="acceleration", feedback="measured")
    q0 = np.array([c.initial_q[n] for n in c.arm_names])
    dt = c.period_s

    def moved(cmd, q_before):
        return np.abs(np.asarray(cmd.q) - q_before) / (limits * dt)

    c.reset(q0)
    c.step(0.0, q=q0, qd=np.zeros((2, 7)))
    spike = np.zeros((2, 7))
    spike[0, 0] = 1e4
    before = np.array(c.step(0.001, q=q0, qd=np.zeros((2, 7))).q)
    cmd = c.step(0.002, q=before, qd=spike)
    assert moved(cmd, before).max() <= 1 + 1e-9
    assert np.all(np.abs(cmd.qd) <= limits * (1 + 1e-12))

    # Every joint at its speed limit opens the chain within one period: the command is refused
    # before it is given; with the grasp check off it keeps to the limits.
    c.reset(q0, qd=np.full((2, 7), 1e6))
    with pytest.raises(bimanual.SimulationError, match="closed-chain residual"):
        c.step(0.0)
    off = float("inf")
    loose = bimanual.Controller("paper-rmrc", level="acceleration", feedback="measured",
                                health={"max_residual_m": off, "max_residual_rad": off,
                                        "max_tracking_error_m": off, "max_tracking_error_rad": off})
    loose.reset(q0, qd=np.full((2, 7), 1e6))
    cmd = loose.step(0.0)
    assert moved(cmd, q0).max() <= 1 + 1e-9

    # A streamed twist of 1e6 m/s leaves the hands 1000 m behind: refused, and within the
    # limits when the checks are off.
    pose = c.trajectory.sample(0.0)["pose"]
    for controller in (c, loose):
        controller.reset(q0, payload_pose=pose)
        controller.step(0.0, payload_pose=pose)
        before = np.array(controller.step(0.001, payload_pose=pose).q)
        if controller is c:
            with pytest.raises(bimanual.SimulationError, match="tracking error"):
                c.step(0.002, payload_pose=pose, payload_twist=[1e6, 0, 0, 0, 0, 0])
        else:
            cmd = loose.step(0.002, payload_pose=pose, payload_twist=[1e6, 0, 0, 0, 0, 0])
            assert moved(cmd, before).max() <= 1 + 1e-9


def test_a_huge_time_is_written_short_in_the_error():
    # A review: t = 1e300 s was printed with four decimals, 306 digits (now as 1.0000e300).
    c = bimanual.Controller("paper-rmrc")
    c.reset(c.initial_q)
    with pytest.raises(bimanual.SimulationError, match=r"at t = 1\.0000e300 s") as info:
        c.step(1e300)
    assert len(str(info.value)) < 400


@pytest.mark.parametrize(("level", "keyword"), [("velocity", "payload_twist"), ("acceleration", "payload_accel")])
def test_an_overflowing_streamed_target_is_refused_and_the_command_stands(level, keyword):
    # A review: a finite but enormous streamed target (1e200) returned NaN commands without an
    # error, and every later step then failed naming q, which the caller never passed.
    c = bimanual.Controller("paper-rmrc", level=level)
    q0 = np.stack([c.initial_q[a] for a in c.arm_names])
    hold = c.trajectory.start_pose
    c.reset(q0, payload_pose=hold)
    with pytest.raises(bimanual.SimulationError, match="command came out non-finite .* previous command stands"):
        c.step(0.0, payload_pose=hold, **{keyword: np.full(6, 1e200)})
    command = c.step(0.0, payload_pose=hold)
    assert np.isfinite(command.q).all() and np.isfinite(command.qd).all()
    np.testing.assert_allclose(command.q, q0, atol=1e-12)


def test_a_refused_log_write_changes_nothing(tmp_path):
    # A review: a write at a time beyond the log's range was refused but remembered as the last
    # time, so every later write "went backwards", and the file's end time and sample count
    # named the refused write.
    from bimanual.logs import read_log

    c = bimanual.Controller("paper-rmrc", level="velocity")
    c.reset(c.initial_q)
    path = tmp_path / "refused.mcap"
    with c.open_log(path) as log:
        log.write(0.0, c.initial_q)
        for bad_t in (2e9, 1e300):
            with pytest.raises(bimanual.ArgumentError, match=r"between 0 and 1e9 s, got (2e9|1e300) s"):
                log.write(bad_t, c.initial_q)
        log.write(0.001, c.initial_q)
        with pytest.raises(bimanual.ArgumentError, match=r"forward in time, got 0\.001 s after 0\.001 s"):
            log.write(0.001, c.initial_q)
    data = read_log(path)
    np.testing.assert_allclose(data.time_s, [0.0, 0.001], atol=1e-12)
    assert data.result["samples"] == "2" and data.result["end_time_s"] == "0.001"


@pytest.mark.parametrize("level", ["velocity", "acceleration"])
def test_a_command_that_would_open_the_chain_is_refused_before_it_is_given(level):
    # A review: with a streamed 1 m/s target the command that opened the chain past 2.5 mm was
    # returned, and only the next step raised. Every command returned now holds the grasp, and
    # the one that would leave the target (or the grasp) is refused.
    robot = bimanual.Robot.humanoid()
    c, twin = (bimanual.Controller("paper-rmrc", level=level) for _ in range(2))
    for controller in (c, twin):
        controller.reset(controller.initial_q)
    grasp = bimanual.Grasp(c.grasp)
    start = c.trajectory.start_pose
    twist = np.array([1.0, 0, 0, 0, 0, 0])

    def target(k):
        pose = start.copy()
        pose[0, 3] += k * c.period_s
        return pose

    with pytest.raises(bimanual.SimulationError, match="the command would leave the hands off") as info:
        for k in range(300):
            cmd = c.step(k * c.period_s, payload_pose=target(k), payload_twist=twist)
            hands = np.array([robot.arm(a).fk(cmd.arm(a)["q"]) for a in c.arm_names])
            r = grasp.residual(hands)
            assert np.linalg.norm(r[:3]) <= 2.5e-3 and np.linalg.norm(r[3:]) <= np.radians(0.25)
    assert 20 < k and info.value.time_s == pytest.approx((k + 1) * c.period_s)
    # The refused step left no trace: taken again, and by a twin that never took it, it is
    # refused with the same numbers.
    for j in range(k):
        twin.step(j * c.period_s, payload_pose=target(j), payload_twist=twist)
    for controller in (c, twin):
        with pytest.raises(bimanual.SimulationError) as again:
            controller.step(k * c.period_s, payload_pose=target(k), payload_twist=twist)
        assert str(again.value) == str(info.value)


def test_a_position_level_command_keeps_its_rates_within_the_speed_limits():
    # A review: q kept to the limits, but the q̇ commanded with it reached 1.67 times them.
    limits = _speed_limits()
    c = bimanual.Controller("paper-rmrc", level="position")
    c.reset(c.initial_q)
    flagged = 0
    for cmd, _ in _stream(c, 1.0, 30):
        assert np.all(np.abs(cmd.qd) <= limits * (1 + 1e-12))
        flagged += cmd.arm("left")["velocity_saturated"]
    assert flagged > 0


def test_steps_less_than_a_quarter_period_apart_are_refused():
    # A review: t_s + 1e-12 was accepted and commanded a whole period: 59 such steps ran the
    # joints 2.4e-3 rad ahead of the target.
    c = bimanual.Controller("paper-rmrc", level="velocity")
    c.reset(c.initial_q)
    c.step(0.0)
    for dt in (1e-12, 0.24 * c.period_s):
        with pytest.raises(bimanual.ArgumentError, match=r"t_s: .* is only .* s after the last step \(0\.0 s\)"):
            c.step(dt)
    c.step(0.25 * c.period_s)  # a jittery loop: one tick early ...
    c.step(0.7 * c.period_s)  # ... and the next late by 0.3 of a period and early by 0.25
    c.step(3.0 * c.period_s)  # a late one


@pytest.mark.parametrize("sns", [False, True])
def test_both_arms_slow_down_together_when_one_arm_is_slower(sns):
    # A review: each arm slowed down for its own speed limits, so an arm with slower joints lagged
    # the other and the commanded chain opened by 94 mm. Now the arm slowed less is stepped
    # again with the other's factor. Measured: 0.000 mm with or without saturation in the null
    # space.
    import re

    text = bimanual.assets.text("robots/humanoid.urdf")
    slow = lambda m: re.sub(r'velocity="([0-9.]+)"', lambda v: f'velocity="{float(v.group(1)) * 0.3}"', m.group(0))  # noqa: E731
    text = re.sub(r'<joint name="right_j\d"[^>]*>.*?</joint>', slow, text, flags=re.S)
    tips = re.findall(r'<joint name="(left|right)_tool_joint".*?<child link="([^"]+)"', text, re.S)
    robot = bimanual.Robot.from_urdf_string(text, arms={side: ("torso", link) for side, link in tips})
    c = bimanual.Controller("paper-rmrc", robot=robot, level="velocity", health=NO_HEALTH,
                            control={"saturate_in_null_space": sns})
    c.reset(c.initial_q)
    worst, slowed = 0.0, 0
    for cmd, residual in _stream(c, 0.6, 300, robot):
        left, right = (cmd.arm(a) for a in c.arm_names)
        assert left["slowdown"] == right["slowdown"]
        slowed += left["slowdown"] > 1.0
        worst = max(worst, np.linalg.norm(residual[:3]))
    assert slowed > 100
    assert worst * 1e3 < 0.001


@pytest.mark.parametrize("level, bound_mm", [("velocity", 0.001), ("acceleration", 0.01)])
def test_saturation_in_the_null_space_keeps_the_commanded_chain_closed(level, bound_mm):
    # A review: with saturation in the null space a 1 m/s target opened the commanded chain by
    # 6 mm (RMRC) and 17 mm (RMAC) in 120 periods. The cause: fixing the elbow at its speed limit
    # leaves a J_W that cannot change the reach, and without damping it still factored, by
    # rounding, into rates that missed the task by far. Such a set is now refused. Measured:
    # 0.0003 mm and 0.003 mm, as without saturation in the null space.
    c = bimanual.Controller("paper-rmrc", level=level, health=NO_HEALTH)
    c.reset(c.initial_q)
    steps = list(_stream(c, 1.0, 120))
    worst = max(np.linalg.norm(r[:3]) for _, r in steps)
    assert sum(cmd.arm("left")["velocity_saturated"] for cmd, _ in steps) > 50
    assert worst * 1e3 < bound_mm
