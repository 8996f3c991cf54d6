"""The examples run, briefly: against fakes with a virtual clock, or in MuJoCo (no wall-clock
timing is asserted)."""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).parent.parent


def load(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module          # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


class VirtualClock:
    """Time that moves only when the loop sleeps, or when a slow read says so."""

    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now

    def sleep(self, seconds):
        assert seconds >= 0.0
        self.now += seconds


def test_robot_loop_counts_missed_deadlines_and_stops_at_rest_on_ctrl_c():
    loop = load("robot_loop")
    import bimanual

    controller = bimanual.Controller("paper-rmrc", level="velocity", feedback="measured")
    q0 = np.array([controller.initial_q[n] for n in controller.arm_names])
    clock = VirtualClock()

    class SlowThenInterrupted(loop.SimulatedRobot):
        reads = 0

        def read(self):
            self.reads += 1
            if self.reads == 50:
                clock.now += 0.0035          # one read takes 3.5 ms: 2.5 ms past its deadline
            if self.reads == 200:
                raise KeyboardInterrupt
            return super().read()

    robot = SlowThenInterrupted(q0)
    report = loop.run_loop(controller, robot, duration_s=1.0, clock=clock, sleep=clock.sleep)
    # The deadline grid is kept: that period and the next two end late, then the loop is on time.
    assert report.stopped_by_user and report.steps == 198 and report.missed_deadlines == 3
    assert abs(report.worst_overrun_s - 0.0025) < 1e-9
    # Stopped at rest where the arms were, and they had followed the payload's motion.
    np.testing.assert_array_equal(robot.held, robot.q)
    assert np.abs(robot.qd).max() == 0.0 and np.abs(robot.q - q0).max() > 0.0


def test_mujoco_loop_carries_the_payload_on_its_path():
    """The user's own MuJoCo model (URDF + welded payload + joint servos), 1 s at 1 kHz.

    Bounds, from what it achieves (paper-rmrc, velocity level, 0.07 mm and 0.003° over the
    whole 10 s; 0.063 mm of that is the weld giving under the payload's weight):
    - the payload within 0.25 mm and 0.02° of the scenario's pose at every period. In this
      first second the desired payload moves 2.9 mm and turns 0.1°, so a controller that did
      not move the arms fails; so do servos without the payload's weight in their
      feed-forward (1.5 mm, 0.14°) and the default soft weld (3 mm).
    - from 0.05 s on (the welds take the weight up in the first ~20 ms), the two wrist
      sensors' forces, rotated to torso axes, carry payload and hands: vertical sum within 1 N
      of (m_payload + m_hands)·g = 117.7 N (the payload's m·a on this motion is under 0.2 N;
      a sensor read in the wrong axes or sign is off by ~100 N, a hand's mass left out by
      9.8 N), each wrist within 2 N of half the payload plus its hand, and under 1 N sideways;
      each torque within 0.1 N·m of those loads' moments about the sensor origin (5.94 N·m).
    """
    pytest.importorskip("mujoco", minversion="3.2.7")   # MjSpec.from_string as the example calls it
    loop = load("mujoco_loop")
    r = loop.main(["--scenario", "paper-rmrc", "--level", "velocity", "--duration-s", "1.0", "--quiet"])
    assert r["steps"] == 1000 and r["arms"] == ["left", "right"]
    assert r["max_position_error_mm"] < 0.25, r["max_position_error_mm"]
    assert r["max_attitude_error_deg"] < 0.02, r["max_attitude_error_deg"]

    for key in ("wrench_sensor", "wrench_world", "peak_force_n", "peak_torque_nm"):
        assert np.all(np.isfinite(r[key])), key
    g, m = r["gravity_m_s2"], r["payload_mass_kg"]
    hands = r["hand_mass_kg"]
    assert m == 10.0 and np.allclose(hands, 1.0)          # the humanoid's hand beyond each sensor
    settled = r["times_s"] >= 0.05
    f = r["wrench_world"][settled, :, :3]                  # (K, 2, 3), torso axes
    np.testing.assert_allclose(f[:, :, 2].sum(axis=1), (m + hands.sum()) * g, atol=1.0)
    for i in range(2):
        np.testing.assert_allclose(f[:, i, 2], (m / 2 + hands[i]) * g, atol=2.0)
    assert np.abs(f[:, :, :2].sum(axis=1)).max() < 1.0
    # The torque is about the sensor origin: the payload's share hangs on the tool point, d =
    # 0.11 m beyond it, and the hand (a uniform box from sensor to tool, docs/humanoid.md) at
    # d/2; both levers are horizontal here (the hands approach along ±y). A reading about the
    # tool point would be 0.5 N·m, about link 7's origin 7.9 N·m.
    import bimanual

    arm, q = bimanual.Robot.humanoid().arm("left"), np.zeros(7)
    d = np.linalg.norm(arm.fk(q)[:3, 3] - arm.frame_pose("left_ft_sensor", q)[:3, 3])
    tau = np.linalg.norm(r["wrench_sensor"][settled, :, 3:], axis=2)
    assert np.abs(tau - (d * m / 2 + d / 2 * hands) * g).max() < 0.1


def test_mujoco_loop_writes_a_log_as_it_goes(tmp_path):
    pytest.importorskip("mujoco", minversion="3.2.7")
    from bimanual.logs import read_log

    loop = load("mujoco_loop")
    path = tmp_path / "mujoco.mcap"
    r = loop.main(["--duration-s", "0.2", "--quiet", "--log", str(path)])
    data = read_log(path)
    assert data.result["status"] == "complete" and data.q.shape == (r["steps"], 2, 7)
    np.testing.assert_allclose(data.time_s, r["times_s"] - r["times_s"][0], atol=1e-9)


def test_sweep_study_runs_and_draws_its_figure(tmp_path):
    """examples/sweep_study.py, briefly: a 1 s motion, two offsets, one mass, in this process."""
    study = load("sweep_study")
    result = study.study(duration_s=1.0, offsets_mm=[0.0, 1.0], masses_kg=[10.0], executor="serial", progress=False)
    assert len(result) == 4 and not result.failed
    rows = {(r["run.feedforward"], r["simulation.grasp_offset_right_mm[1]"]): r["peak_squeeze_n"] for r in result}
    # With feed-forward the squeeze is the misplacement's alone: none without it, ~33 N at 1 mm.
    assert rows[(True, 0.0)] < 0.1 and 20 < rows[(True, 1.0)] < 50
    # Without, the arms' unshared load squeezes the payload too.
    assert rows[(False, 0.0)] > 1.0
    out = tmp_path / "study.png"
    study.figure(result, str(out))
    assert out.stat().st_size > 10_000
