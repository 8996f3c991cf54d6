"""The examples run, briefly, against fakes (no wall-clock timing: a virtual clock)."""

import importlib.util
import sys
from pathlib import Path

import numpy as np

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
