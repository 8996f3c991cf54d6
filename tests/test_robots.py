"""Robots other than the built-in humanoid: TALOS, Baxter (7 joints per arm) and a dual UR5
(6 joints per arm) from example-robot-data, run from scenario files that name their robot."""

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import bimanual
from robots import (ARMS_BAXTER, ARMS_DUAL_UR5, ARMS_TALOS, CARRY_BAXTER, CARRY_DUAL_UR5, CARRY_TALOS, baxter_urdf,
                    dual_ur5_urdf, talos_urdf)

LEVELS = ("position", "velocity", "acceleration")


def euler_xyz_deg(r):
    """Angles (deg) of R = Rx(a) Ry(b) Rz(c), the scenario files' convention."""
    b = np.arcsin(np.clip(r[0, 2], -1, 1))
    if abs(r[0, 2]) > 1 - 1e-12:  # b = ±90°: only a ± c is defined; take c = 0
        return np.degrees([np.arctan2(r[2, 1], r[1, 1]), b, 0.0])
    return np.degrees([np.arctan2(-r[1, 2], r[2, 2]), b, np.arctan2(-r[0, 1], r[0, 0])])


def frame(pose):
    """A scenario waypoint table for a 4x4 pose."""
    p = ", ".join(f"{v:.12g}" for v in 1e3 * pose[:3, 3])
    e = ", ".join(f"{v:.12g}" for v in euler_xyz_deg(pose[:3, :3]))
    return f"{{ position_mm = [{p}], euler_xyz_deg = [{e}] }}"


def scenario_toml(urdf, arms, carry, *, grasp="given", names=("left", "right"), sides=None, mass_kg=2.0):
    """A 4 s carry (lift 50 mm, turn 10° about z) plus 0.5 s hold, the robot named in the file.

    (Over 2 s, RMAC's midpoint rule at 1 kHz tracks it to 2.4e-6 mm, falling 4x per halving of
    the period: second-order discretisation, as on the humanoid.)"""
    start = np.array(carry["root_from_payload"])
    deg = lambda q: ", ".join(f"{v:.15g}" for v in np.degrees(q))  # noqa: E731
    lines = [
        'name = "carry"',
        "[payload]",
        "size_m = [0.3, 0.3, 0.3]",
        f"mass_kg = {mass_kg}",
        "inertia_kg_m2 = [0.03, 0.03, 0.03]",
        "[trajectory]",
        "duration_s = 4.0",
        "hold_s = 0.5",
        f"start = {frame(start)}",
        f"end = {{ position_mm = [{', '.join(f'{v:.12g}' for v in 1e3 * start[:3, 3] + [0, 0, 50])}], "
        "euler_xyz_deg = [0, 0, 10] }",
        "[grasp]",
        f'kind = "{grasp}"',
    ]
    if grasp == "given":
        lines += [f"payload_from_left_hand = {frame(np.array(carry['payload_from_hand_left']))}",
                  f"payload_from_right_hand = {frame(np.array(carry['payload_from_hand_right']))}"]
    lines += ["[initial]", f"q_left_deg = [{deg(carry['initial_q_left'])}]",
              f"q_right_deg = [{deg(carry['initial_q_right'])}]", "[robot]", f'urdf = "{Path(urdf).name}"']
    if sides is not None:
        lines += [f'left_arm = "{sides[0]}"', f'right_arm = "{sides[1]}"']
    for name, (base, tip) in zip(names, (arms["left"], arms["right"])):
        lines += [f"[robot.arms.{name}]", f'base_link = "{base}"', f'tip_link = "{tip}"']
    return "\n".join(lines) + "\n"


def write_scenario(tmp_path, urdf, arms, carry, **kw):
    """The scenario file next to a copy of the URDF (the file names it by a relative path)."""
    local = tmp_path / Path(urdf).name
    if not local.exists():
        local.write_text(Path(urdf).read_text())
    path = tmp_path / "carry.toml"
    path.write_text(scenario_toml(local, arms, carry, **kw))
    return path


@pytest.fixture
def ur5_scenario(tmp_path):
    return write_scenario(tmp_path, dual_ur5_urdf(tmp_path), ARMS_DUAL_UR5, CARRY_DUAL_UR5)


@pytest.mark.parametrize("level", LEVELS)
def test_dual_ur5_six_joint_arms_track_a_carry_at_every_level(ur5_scenario, level):
    r = bimanual.run(str(ur5_scenario), level=level, progress=False)
    assert r.dofs == (6, 6) and r.q.shape == (len(r), 2, 6)
    assert r.arm("right").q.shape == (len(r), 6)
    s = r.summary()
    # Measured: RMPC 1e-10 mm, RMRC 2e-8 mm, RMAC 3e-7 mm (midpoint rule, 1 kHz).
    assert max(s.max_position_error_mm) < 1e-6, s
    assert s.max_residual_mm < 1e-6, s
    # No redundancy, no null-space term: nothing pulls the joints off the task.
    assert s.position_saturated_steps == (0, 0)


@pytest.mark.parametrize("robot", ["talos", "baxter"])
@pytest.mark.parametrize("level", LEVELS)
def test_talos_and_baxter_track_a_carry_at_every_level(tmp_path, robot, level):
    urdf, arms, carry = {"talos": (talos_urdf(), ARMS_TALOS, CARRY_TALOS),
                         "baxter": (baxter_urdf(), ARMS_BAXTER, CARRY_BAXTER)}[robot]
    r = bimanual.run(str(write_scenario(tmp_path, urdf, arms, carry)), level=level, progress=False)
    s = r.summary()
    assert r.dofs == (7, 7)
    assert max(s.max_position_error_mm) < 1e-6, s
    assert s.max_residual_mm < 1e-6, s


def test_arms_named_a_and_b_are_matched_by_name_in_either_order(tmp_path):
    urdf = dual_ur5_urdf(tmp_path)
    # The file calls the left-side arm "b" and the right-side arm "a".
    path = write_scenario(tmp_path, urdf, ARMS_DUAL_UR5, CARRY_DUAL_UR5, names=("b", "a"), sides=("b", "a"))
    r = bimanual.run(str(path), level="velocity", progress=False)
    assert r.arm_names == ["b", "a"]
    assert max(r.summary().max_position_error_mm) < 1e-6
    np.testing.assert_allclose(r.arm("b").q[0], CARRY_DUAL_UR5["initial_q_left"], atol=1e-12)
    # The same robot passed from Python with its arms listed the other way round.
    robot = bimanual.Robot.from_urdf(urdf, arms={"a": ARMS_DUAL_UR5["right"], "b": ARMS_DUAL_UR5["left"]})
    r2 = bimanual.run(str(path), level="velocity", robot=robot, progress=False)
    np.testing.assert_array_equal(r2.q, r.q)
    # Swapping the sides puts the left angles on the right arm: its hand is far from its grasp,
    # an error before the run, never a run that reports 0 error.
    with pytest.raises(bimanual.ScenarioError, match="initial"):
        bimanual.run(str(path), level="velocity", robot=robot, arms=("a", "b"), progress=False)
    # Without names the runner cannot tell which arm holds which side.
    bare = write_scenario(tmp_path, urdf, ARMS_DUAL_UR5, CARRY_DUAL_UR5, names=("b", "a"))
    with pytest.raises(bimanual.ArgumentError, match='"a", "b".*left_arm'):
        bimanual.run(str(bare), level="velocity", progress=False)


def test_from_hands_grasp_is_the_initial_fk(tmp_path):
    path = write_scenario(tmp_path, dual_ur5_urdf(tmp_path), ARMS_DUAL_UR5, CARRY_DUAL_UR5, grasp="from_hands")
    scenario = bimanual.Scenario.load(str(path))
    assert scenario.grasp_kind == "from_hands" and scenario.grasp_frames is None
    r = bimanual.run(scenario, level="acceleration", progress=False)
    np.testing.assert_allclose(r.grasp[0], CARRY_DUAL_UR5["payload_from_hand_left"], atol=1e-9)
    np.testing.assert_allclose(r.grasp[1], CARRY_DUAL_UR5["payload_from_hand_right"], atol=1e-9)


def test_initial_posture_is_searched_on_robots_without_a_natural_seed(tmp_path):
    """No initial angles: the multi-start search finds a posture at the grasp, clear of limits."""
    text = write_scenario(tmp_path, talos_urdf(), ARMS_TALOS, CARRY_TALOS).read_text()
    head, rest = text.split("[initial]")
    path = tmp_path / "searched.toml"
    path.write_text(head + "[robot]" + rest.split("[robot]", 1)[1])
    r = bimanual.run(str(path), level="velocity", progress=False)
    robot = bimanual.Robot.from_urdf(tmp_path / Path(talos_urdf()).name, arms=ARMS_TALOS)
    for name in ("left", "right"):
        q0 = r.arm(name).q[0]
        lower, upper = robot.arm(name).limits.T
        assert np.all(q0 > lower + 0.05) and np.all(q0 < upper - 0.05), (name, q0)
    assert max(r.summary().max_position_error_mm) < 1e-6


def test_a_six_joint_scenario_array_of_seven_is_an_error_naming_the_key(tmp_path):
    text = scenario_toml(dual_ur5_urdf(tmp_path), ARMS_DUAL_UR5, CARRY_DUAL_UR5)
    text = text.replace("q_left_deg = [", "q_left_deg = [0, ", 1)
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(bimanual.ScenarioError, match=r'initial.q_left_deg: arm "left" has 6 joints, got 7'):
        bimanual.run(str(path), level="velocity", progress=False)


def fixed_subtree_mass(urdf, link, chain_joints=()):
    """Mass (kg) of ``link`` and every link below it except through ``chain_joints``: the hand
    beyond a tip-link sensor, or a chain link's composite (movable joints below an arm that are
    on no chain, fingers, are locked when the robot loads, so their links count)."""
    import xml.etree.ElementTree as ET

    root = ET.parse(urdf).getroot()
    mass = {l.get("name"): float(l.find("inertial/mass").get("value")) if l.find("inertial/mass") is not None else 0.0
            for l in root.findall("link")}
    children = {}
    for j in root.findall("joint"):
        if j.get("name") not in chain_joints:
            children.setdefault(j.find("parent").get("link"), []).append(j.find("child").get("link"))
    total, todo = 0.0, [link]
    while todo:
        name = todo.pop()
        total += mass[name]
        todo += children.get(name, [])
    return total


def test_rapier_with_a_tool_offset_senses_at_the_tip_link(tmp_path):
    # A tool offset (`tip_from_tool`) renames the tool frame; the default wrist sensor is still
    # the tip link (the engine looked for a URDF link named after the tool, and failed).
    offset = np.eye(4)
    offset[2, 3] = 0.05
    urdf = dual_ur5_urdf(tmp_path)
    robot = bimanual.Robot.from_urdf(urdf, arms=ARMS_DUAL_UR5, tip_from_tool={"left": offset, "right": offset})
    assert robot.arm("left").tool_frame == "left_tool"
    sc = bimanual.Scenario.load(str(write_scenario(tmp_path, urdf, ARMS_DUAL_UR5, CARRY_DUAL_UR5, grasp="from_hands")))
    r = bimanual.run(sc, robot=robot, level="velocity", engine="rapier", progress=False)
    assert max(r.summary().max_position_error_mm) < 5e-4
    tips = {name: tip for name, (_, tip) in ARMS_DUAL_UR5.items()}
    hands = sum(fixed_subtree_mass(urdf, tip) for tip in tips.values())
    # Held still at t = 0 the two wrist sensors carry the payload and their hands.
    assert r.wrench_torso[0, :, 2].sum() == pytest.approx((2.0 + hands) * 9.81, abs=2e-3)


def test_a_tool_offset_refuses_a_urdf_link_with_the_tool_frames_name(tmp_path):
    # The offset's tool frame is `<arm>_tool`; with a tip link of that name the Rapier engine
    # put the sensor at the tool frame but took the hand's mass properties of the tip link, and
    # the wrist moment was off by 0.49 N·m, silently (a review).
    offset = np.eye(4)
    offset[2, 3] = 0.05
    urdf = tmp_path / "renamed.urdf"
    urdf.write_text(dual_ur5_urdf(tmp_path).read_text().replace("_tool0", "_tool"))
    arms = {side: (base, tip.replace("_tool0", "_tool")) for side, (base, tip) in ARMS_DUAL_UR5.items()}
    with pytest.raises(bimanual.ModelError, match=r"arm 'left'.*'left_tool'.*already has a link 'left_tool'"):
        bimanual.Robot.from_urdf(urdf, arms=arms, tip_from_tool={"left": offset, "right": offset})
    # Without the offset the name is the tip link's own, and fine.
    assert bimanual.Robot.from_urdf(urdf, arms=arms).arm("left").tool_frame == "left_tool"


def test_rapier_takes_a_link_shaped_like_a_thin_rod(tmp_path):
    # A link inertia with one principal moment zero (a rod about its own axis) is valid URDF;
    # Rapier read the zero as a locked rotation and its mass matrix blew up within the settling
    # (a review: 1e12 rad/s). Its moments are raised to 1e-9 of the largest for Rapier.
    tree = ET.parse(dual_ur5_urdf(tmp_path))
    for link in tree.getroot().iter("link"):
        if link.get("name") == "right_wrist_2_link":
            inertia = link.find("inertial/inertia")
            inertia.set("ixx", "0")
            inertia.set("izz", inertia.get("iyy"))
    urdf = tmp_path / "rod.urdf"
    tree.write(urdf)
    r = bimanual.run(str(write_scenario(tmp_path, urdf, ARMS_DUAL_UR5, CARRY_DUAL_UR5, mass_kg=2.0)),
                     level="velocity", engine="rapier", progress=False)
    assert max(r.summary().max_position_error_mm) < 5e-4
    hands = sum(fixed_subtree_mass(urdf, tip) for _, tip in ARMS_DUAL_UR5.values())
    assert r.wrench_torso[0, :, 2].sum() == pytest.approx((2.0 + hands) * 9.81, abs=2e-3)


@pytest.mark.parametrize("robot", ["dual_ur5", "talos", "baxter"])
def test_rapier_on_other_robots_tracks_and_the_wrist_sensors_carry_the_payload(tmp_path, robot):
    """No URDF edits: the sensor is the tip link, the hand everything fixed beyond it, the joint
    gains derived from the robot's effort limits."""
    if robot == "dual_ur5":
        urdf, arms, carry = dual_ur5_urdf(tmp_path), ARMS_DUAL_UR5, CARRY_DUAL_UR5
    else:
        urdf, arms, carry = {"talos": (talos_urdf(), ARMS_TALOS, CARRY_TALOS),
                             "baxter": (baxter_urdf(), ARMS_BAXTER, CARRY_BAXTER)}[robot]
    mass_kg = 2.0
    log = tmp_path / "run.mcap"
    r = bimanual.run(str(write_scenario(tmp_path, urdf, arms, carry, mass_kg=mass_kg)), level="velocity",
                     engine="rapier", log=log, log_rate_hz={"joints": 10, "wrenches": 10, "payload": 10, "tf": 10},
                     progress=False)
    s = r.summary()
    # Measured: UR5 1.5e-5 mm, TALOS 7.1e-5 mm, Baxter 1.1e-4 mm (4.6e-5, 1.4e-4 and 1.1e-3 mm
    # when first measured, with the payload on two welds).
    assert max(s.max_position_error_mm) < 5e-4, s
    # Held still at t = 0, the two wrist sensors carry the payload and their hands: Σ f_z = m g.
    hands = sum(fixed_subtree_mass(urdf, tip) for _, tip in arms.values())
    fz = r.wrench_torso[0, :, 2].sum()
    assert fz == pytest.approx((mass_kg + hands) * 9.81, abs=2e-3), (fz, hands)
    # Gains the robot's own effort limits gave (k = 60/rad · effort), reported per arm.
    efforts = bimanual.Robot.from_urdf(urdf, arms=arms).arm("left").effort_limits
    np.testing.assert_allclose(r.physics["joint_stiffness_nm_per_rad"]["left"], 60.0 * np.asarray(efforts))
    # The log names each wrench's frame as the sensor frame the engine used (here the tip link),
    # a frame /tf carries, so Foxglove can place the arrows.
    frames = logged_wrench_and_tf_frames(log)
    for name, (_, tip) in arms.items():
        assert frames["wrench"][name] == {tip}, frames["wrench"]
        assert tip in frames["tf"]


def logged_wrench_and_tf_frames(path):
    """The frame_ids of /wrench/<arm> and the child frames of /tf, decoded independently."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    wrench, tf = {}, set()
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, _, decoded in reader.iter_decoded_messages(topics=["/wrench/left", "/wrench/right", "/tf"]):
            if channel.topic.startswith("/wrench/"):
                wrench.setdefault(channel.topic.removeprefix("/wrench/"), set()).add(decoded.frame_id)
            elif channel.topic == "/tf":
                tf.update(t.child_frame_id for t in decoded.transforms)
    return {"wrench": wrench, "tf": tf}


def test_talos_tracks_within_millimetres_where_limits_bind(tmp_path):
    """A 30° turn from the searched posture drives TALOS's left wrist into its limits. Saturation
    in the null space keeps the hands within a few millimetres, with or without the default
    null space (ramped-in joint centring)."""
    text = write_scenario(tmp_path, talos_urdf(), ARMS_TALOS, CARRY_TALOS).read_text()
    head, rest = text.split("[initial]")
    base = (head + "[robot]" + rest.split("[robot]", 1)[1]).replace("duration_s = 4.0", "duration_s = 10.0")
    base = base.replace("euler_xyz_deg = [0, 0, 10]", "euler_xyz_deg = [0, 0, 30]")
    errors = {}
    for label, control in [("none", 'null_space = "none"'), ("default", "")]:
        path = tmp_path / f"{label}.toml"
        path.write_text(base.replace("[grasp]", f"[control]\n{control}\n[grasp]"))
        for level in ("velocity", "acceleration"):
            r = bimanual.run(str(path), level=level, progress=False, strict=False)
            errors[label, level] = max(r.summary().max_position_error_mm)
    # Measured (velocity / acceleration): none 2.53 / 1.87 mm, default 4.81 / 1.91 mm. Before
    # session 22, when no set of joints could meet the task, the last set's solution was kept
    # and the hand stalled: 11.7 / 11.6 and 11.6 / 11.6 mm. Joint centring still costs 2.3 mm
    # at velocity level here (left open).
    limits = {("none", "velocity"): 3.0, ("none", "acceleration"): 2.2,
              ("default", "velocity"): 5.5, ("default", "acceleration"): 2.2}
    for key, limit in limits.items():
        assert errors[key] <= limit, errors


def test_check_reports_margins_and_where_a_hand_leaves_reach(tmp_path):
    import subprocess
    import sys

    path = write_scenario(tmp_path, talos_urdf(), ARMS_TALOS, CARRY_TALOS)
    ok = bimanual.Scenario.load(str(path)).check()
    assert ok["feasible"] and [a["arm"] for a in ok["arms"]] == ["left", "right"]
    # The stored posture keeps 0.35 rad (left wrist) along a 10° turn (tests/robots.py).
    assert all(a["min_margin_rad"] > 0.3 and a["min_sigma"] > 0.1 for a in ok["arms"]), ok["table"]
    far = path.with_name("far.toml")
    far.write_text(path.read_text().replace("euler_xyz_deg = [0, 0, 10]", "euler_xyz_deg = [0, 0, 60]"))
    report = bimanual.Scenario.load(str(far)).check()
    left, right = report["arms"]
    assert not report["feasible"] and right["unreachable_at_s"] is None
    assert 0.0 < left["unreachable_at_s"] < 4.0 and left["min_margin_joint"] == "arm_left_6_joint"
    cli = subprocess.run([sys.executable, "-m", "bimanual", "check", str(far)], capture_output=True, text=True)
    assert cli.returncode == 1 and "lost at t =" in cli.stdout, cli


def test_a_joint_that_cannot_hold_the_start_pose_is_said_before_the_run(tmp_path):
    """Baxter's shoulder s1 needs about 81 % of its 50 N·m to hold a 2 kg box at the start
    (Pinocchio RNEA, tests/robots.py): weaker actuators get a warning, then an error, before
    any step runs."""
    path = write_scenario(tmp_path, baxter_urdf(), ARMS_BAXTER, CARRY_BAXTER)
    with pytest.warns(UserWarning, match=r'joint "left_s1" needs .* % of its'):
        bimanual.run(str(path), level="velocity", engine="rapier", effort_scale=0.85, progress=False)
    with pytest.raises(bimanual.SimulationError, match=r'before the run: .*"left_s1" needs .* beyond its effort limit .*after effort_scale'):
        bimanual.run(str(path), level="velocity", engine="rapier", effort_scale=0.7, progress=False)


def test_the_robots_walkthrough_scenario_runs(tmp_path):
    """docs/robots.md's scenario, as written (only the URDF path changes)."""
    import re
    from pathlib import Path

    doc = (Path(__file__).parent.parent / "docs" / "robots.md").read_text()
    text = re.search(r"```toml\n(.*?)```", doc, re.S).group(1)
    (tmp_path / "talos_reduced.urdf").write_text(Path(talos_urdf()).read_text())
    path = tmp_path / "talos-carry.toml"
    path.write_text(text)
    assert bimanual.Scenario.load(str(path)).check()["feasible"]
    r = bimanual.run(str(path), level="velocity", progress=False)
    assert max(r.summary().max_position_error_mm) < 1e-6


def test_a_scenario_composed_from_the_hands_runs_and_saves_as_toml(tmp_path):
    """Scenario.from_hands: the grasp from the current hand poses, the motion from arrays, no TOML
    written by hand; to_toml() saves it and the saved file loads and runs the same."""
    urdf = dual_ur5_urdf(tmp_path)
    robot = bimanual.Robot.from_urdf(urdf, arms=ARMS_DUAL_UR5)
    start = np.array(CARRY_DUAL_UR5["root_from_payload"])
    times = np.linspace(0.0, 4.0, 41)           # a planner's samples: 10 Hz
    poses = np.repeat(start[None], len(times), axis=0)
    poses[:, 2, 3] += 0.05 * np.sin(0.5 * np.pi * times / 4.0) ** 2
    s = bimanual.Scenario.from_hands(
        robot, {"left": CARRY_DUAL_UR5["initial_q_left"], "right": CARRY_DUAL_UR5["initial_q_right"]},
        times_s=times, poses=poses, size_m=[0.3, 0.3, 0.3], mass_kg=2.0, inertia_kg_m2=[0.03, 0.03, 0.03],
        name="ur5-lift", urdf=urdf.name)
    np.testing.assert_allclose(s.grasp_frames[0], CARRY_DUAL_UR5["payload_from_hand_left"], atol=1e-9)
    r = bimanual.run(s, level="velocity", robot=robot, progress=False)
    # Measured 2e-8 mm (RMAC 2.4e-6 mm: through 41 samples the path is C2 with a jerk jump at
    # every sample, which the acceleration level's discretisation feels).
    assert max(r.summary().max_position_error_mm) < 1e-6
    saved = tmp_path / "ur5-lift.toml"
    saved.write_text(s.to_toml())
    again = bimanual.run(str(saved), level="velocity", progress=False)   # [robot] names the URDF
    np.testing.assert_allclose(again.q, r.q, atol=1e-12)


def test_review_findings_composed_scenarios_keep_their_arms_and_refuse_gimbal_lock(tmp_path):
    urdf = dual_ur5_urdf(tmp_path)
    robot = bimanual.Robot.from_urdf(urdf, arms=ARMS_DUAL_UR5)
    start = np.array(CARRY_DUAL_UR5["root_from_payload"])
    q = {"left": CARRY_DUAL_UR5["initial_q_left"], "right": CARRY_DUAL_UR5["initial_q_right"]}
    kw = dict(times_s=[0.0, 2.0], poses=[start, start], size_m=[0.3] * 3, mass_kg=2.0, inertia_kg_m2=[0.03] * 3)
    # The side order given is the one the file keeps: a run needs no arms= again.
    s = bimanual.Scenario.from_hands(robot, q, arms=("right", "left"), **kw)
    assert s.arms == ("right", "left")
    bimanual.run(s, robot=robot, level="velocity", progress=False)
    with pytest.raises(bimanual.ScenarioError, match="both sides name the arm"):
        bimanual.Scenario.from_hands(robot, q, arms=("left", "left"), **kw)
    # Through pitch 90°: Euler waypoints would spin; refused, naming the pose.
    ry = lambda a: np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])  # noqa: E731
    poses = np.repeat(start[None], 41, axis=0)
    for i, a in enumerate(np.radians(np.linspace(80, 100, 41))):
        poses[i, :3, :3] = ry(a)
    with pytest.raises(bimanual.ScenarioError, match=r"poses\[\d+\]: .*gimbal lock"):
        bimanual.Scenario.from_hands(robot, q, **{**kw, "times_s": np.linspace(0, 4, 41), "poses": poses})


def test_check_reports_when_a_joint_reaches_its_limit_and_a_motion_too_fast(tmp_path):
    path = write_scenario(tmp_path, talos_urdf(), ARMS_TALOS, CARRY_TALOS)
    far = path.with_name("far.toml")
    far.write_text(path.read_text().replace("euler_xyz_deg = [0, 0, 10]", "euler_xyz_deg = [0, 0, 60]"))
    left = bimanual.Scenario.load(str(far)).check()["arms"][0]
    # The limit comes before IK gives up, and that is near where a run fails (1.86 s).
    assert left["first_limit_at_s"] < left["unreachable_at_s"] and 1.6 < left["first_limit_at_s"] < 2.1
    fast = path.with_name("fast.toml")
    fast.write_text(path.read_text().replace("duration_s = 4.0", "duration_s = 0.05"))
    report = bimanual.Scenario.load(str(fast)).check()
    assert not report["feasible"] and max(a["max_speed_ratio"] for a in report["arms"]) > 1.0
    assert "too fast" in report["table"]


def test_waypoints_closer_than_a_control_period_and_bad_sensor_frames_are_refused(tmp_path):
    path = write_scenario(tmp_path, talos_urdf(), ARMS_TALOS, CARRY_TALOS)
    text = path.read_text()
    near = text.replace("duration_s = 4.0\n", "").replace(
        text[text.index("start = "):text.index("[grasp]")],
        "waypoints = [\n  { time_s = 0.0, position_mm = [400, 0, 50], euler_xyz_deg = [0, 0, 0] },\n"
        "  { time_s = 0.0005, position_mm = [400, 0, 50], euler_xyz_deg = [0, 0, 0] },\n"
        "  { time_s = 4.0, position_mm = [400, 0, 100], euler_xyz_deg = [0, 0, 10] },\n]\n")
    path.write_text(near)
    with pytest.raises(bimanual.ScenarioError, match=r"waypoints\[1\]: .*less than a control period"):
        bimanual.run(str(path), level="velocity", progress=False)
    path.write_text(text.replace('tip_link = "arm_left_7_link"', 'tip_link = "arm_left_7_link"\nsensor_frame = "nope"'))
    with pytest.raises(bimanual.ScenarioError, match=r'sensor_frame: "nope" is not a link'):
        bimanual.run(str(path), level="velocity", progress=False)


def test_joint_gains_per_arm_for_arms_of_different_joint_counts():
    # A review: arms of 7 and 6 joints could not be given gains at all (7 values failed on the
    # 6-joint arm, 13 were refused), and the docstring asked for both arms' values.
    urdf = bimanual.assets.path("robots/humanoid.urdf")
    robot = bimanual.Robot.from_urdf(urdf, arms={"left": ("torso", "left_tool"), "right": ("torso", "right_tool")},
                                     locked={"right_j3": np.deg2rad(50.0)})
    assert robot.arm("left").dof == 7 and robot.arm("right").dof == 6
    k = np.arange(1.0, 14.0) * 1000.0
    with pytest.raises(bimanual.ArgumentError, match="the arms have 7 and 6 joints: expected 13 values"):
        bimanual.run("paper-rmrc", engine="rapier", robot=robot, joint_stiffness_nm_per_rad=k[:7], progress=False)
    gains = bimanual.run("paper-rmrc", level="velocity", engine="rapier", robot=robot, joint_stiffness_nm_per_rad=k,
                         joint_damping_nms_per_rad=k / 50.0, progress=False).physics
    np.testing.assert_array_equal(gains["joint_stiffness_nm_per_rad"]["left"], k[:7])
    np.testing.assert_array_equal(gains["joint_stiffness_nm_per_rad"]["right"], k[7:])
    np.testing.assert_array_equal(gains["joint_damping_nms_per_rad"]["right"], k[7:] / 50.0)


def test_joint_gains_for_equal_arms_are_one_arms_worth_or_both():
    k = np.arange(1.0, 15.0) * 1000.0
    for given, left, right in [(k, k[:7], k[7:]), (k[:7], k[:7], k[:7])]:
        got = bimanual.run("paper-rmrc", level="velocity", engine="rapier", joint_stiffness_nm_per_rad=given,
                           progress=False).physics["joint_stiffness_nm_per_rad"]
        np.testing.assert_array_equal(got["left"], left)
        np.testing.assert_array_equal(got["right"], right)
    with pytest.raises(bimanual.ArgumentError, match=r"expected 7 \(both arms alike\) or 14 values"):
        bimanual.run("paper-rmrc", engine="rapier", joint_stiffness_nm_per_rad=k[:9], progress=False)


def test_a_sensor_frame_beside_the_path_to_the_tool_is_refused(tmp_path):
    # A review: a sensor frame on a sibling of the hand's path to the tool (a finger, a camera
    # mount) was accepted, and its reading carried the payload's load, which does not pass
    # through it (12.75 N static where 2.94 N was right).
    urdf = Path(bimanual.assets.path("robots/humanoid.urdf")).read_text()
    mount = ('<joint name="left_camera_joint" type="fixed"><origin xyz="0 0.05 0" rpy="0 0 0"/>'
             '<parent link="left_hand"/><child link="left_camera"/></joint><link name="left_camera">'
             '<inertial><mass value="0.3"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/>'
             '</inertial></link></robot>')
    (tmp_path / "camera.urdf").write_text(urdf.replace("</robot>", mount))
    base = bimanual.Scenario.load("paper-rmrc").text

    def scenario(sensor):
        path = tmp_path / f"{sensor}.toml"
        path.write_text(base + '\n[robot]\nurdf = "camera.urdf"\n[robot.arms.left]\nbase_link = "torso"\n'
                        f'tip_link = "left_tool"\nsensor_frame = "{sensor}"\n[robot.arms.right]\n'
                        'base_link = "torso"\ntip_link = "right_tool"\n')
        return str(path)

    with pytest.raises(bimanual.ScenarioError, match=r'sensor_frame: "left_camera" is not on the way from arm '
                                                     r'"left"\'s last moving link to its tool "left_tool"'):
        bimanual.run(scenario("left_camera"), engine="rapier", progress=False)
    # On the path it is fine, and the hand it weighs is everything below it, the camera too: at
    # rest the two sensors carry the payload and both hands below them, by the masses in the
    # URDF's own text (left: hand 1 kg + camera 0.3 kg; right: hand 1 kg; payload 10 kg).
    on_path = bimanual.run(scenario("left_hand"), engine="rapier", progress=False)
    import xml.etree.ElementTree as ET

    masses = {link.get("name"): float(link.find("inertial/mass").get("value"))
              for link in ET.fromstring((tmp_path / "camera.urdf").read_text()).iter("link")
              if link.find("inertial/mass") is not None}
    carried = bimanual.Scenario.load("paper-rmrc").payload["mass_kg"] + masses["left_hand"] + masses["left_camera"] + masses["right_hand"]
    lift = on_path.wrench_torso[0, :, 2].sum()
    # Measured 7.4e-13 N; leaving out the camera would be 2.94 N.
    assert abs(lift - 9.81 * carried) < 1e-9, (lift, 9.81 * carried)
    # The result says which frame each arm's readings are in.
    assert on_path.physics["sensor_frames"] == {"left": "left_hand", "right": "right_ft_sensor"}


def _two_arm_urdf(joints: int) -> str:
    """A base with two planar-ish arms of `joints` revolute joints each, 0.2 m links."""
    parts = ['<robot name="small"><link name="base"><inertial><mass value="1"/>'
             '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>']
    for side, y in (("l", 0.2), ("r", -0.2)):
        parent = "base"
        for j in range(joints):
            link = f"{side}{j}"
            axis = "0 0 1" if j % 2 == 0 else "0 1 0"
            origin = f"0 {y} 0" if j == 0 else "0.2 0 0"
            parts.append(f'<link name="{link}"><inertial><mass value="0.5"/><inertia ixx="0.001" iyy="0.001" '
                         f'izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial></link>'
                         f'<joint name="{side}_j{j}" type="revolute"><parent link="{parent}"/><child link="{link}"/>'
                         f'<origin xyz="{origin}"/><axis xyz="{axis}"/>'
                         f'<limit lower="-2" upper="2" effort="50" velocity="2"/></joint>')
            parent = link
    return "".join(parts) + "</robot>"


def test_composing_for_an_arm_the_controllers_cannot_drive_names_the_arm():
    # A review: a 3-joint arm was reported as "initial.q_left_deg: expected one number per joint
    # (6 to 12), got 3", as if the angles given were wrong.
    robot = bimanual.Robot.from_urdf_string(_two_arm_urdf(3), arms={"left": ("base", "l2"), "right": ("base", "r2")})
    start = np.eye(4)
    start[0, 3] = 0.4
    with pytest.raises(bimanual.ScenarioError, match=r'arms: arm "left" has 3 joints; the controllers drive arms of 6 to 12'):
        bimanual.Scenario.from_hands(robot, {"left": [0.1, 0.2, 0.3], "right": [0.1, 0.2, 0.3]}, times_s=[0.0, 1.0],
                                     poses=[start, start], size_m=[0.1] * 3, mass_kg=1.0,
                                     inertia_kg_m2=[0.01] * 3)


def test_a_urdf_value_that_is_not_a_number_is_named_where_it_is():
    # A review: urdf-rs's "custom: Wrong vector element count, expected 3 found 2 for [0 abc 0]"
    # named no element and no line, and miscounted.
    text = bimanual.assets.text("robots/humanoid.urdf")
    arms = {"left": ("torso", "left_tool"), "right": ("torso", "right_tool")}
    bad = text.replace('<axis xyz="0 0 1"/>', '<axis xyz="0 0 one"/>', 1)
    line = text[: text.index('<axis xyz="0 0 1"/>')].count("\n") + 1
    with pytest.raises(bimanual.ModelError, match=rf"""joint 'left_j1': <axis xyz="0 0 one"> at line {line}, column \d+: 'one' is not a number"""):
        bimanual.Robot.from_urdf_string(bad, arms=arms)


def test_a_scenario_file_whose_urdf_is_missing_is_refused_when_loaded(tmp_path):
    # A review: Scenario.load succeeded and the missing file was first reported by check() or run().
    text = bimanual.Scenario.load("paper-rmrc").text + (
        '\n[robot]\nurdf = "robots/nope.urdf"\n[robot.arms.a]\nbase_link = "x"\ntip_link = "y"\n'
        '[robot.arms.b]\nbase_link = "x"\ntip_link = "z"\n')
    path = tmp_path / "s.toml"
    path.write_text(text)
    with pytest.raises(bimanual.ScenarioError, match=r"robot\.urdf: .*robots/nope\.urdf does not exist \(a relative "
                                                     r"path is taken from the scenario file's folder\)"):
        bimanual.Scenario.load(str(path))
    (tmp_path / "robots" / "nope.urdf").mkdir(parents=True)
    with pytest.raises(bimanual.ScenarioError, match=r"nope\.urdf is a directory"):
        bimanual.Scenario.load(str(path))
