"""The skeleton of a bimanual control loop on hardware.

Each control period: read the measured joints, step the coordinated controller, send the
command, wait for the next deadline. The clock is monotonic and the deadlines a fixed grid
(start + k·period); a period whose work ends after its deadline counts as missed, and the loop
goes straight on to the next one without sleeping (it never steps twice to catch up), so a
long stall makes the following periods late too until it is back on time. Ctrl-C stops the
arms at rest where they are.

Replace ``Robot`` with your driver: ``read() -> (q, qd)`` as (2, n) arrays (rad, rad/s) in the
controller's arm order, ``send(q, qd)`` the joint targets, ``hold(q)`` to stop at rest.

    python examples/robot_loop.py        # runs against a simulated robot for 2 s
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

import bimanual


@dataclass
class LoopReport:
    steps: int = 0
    missed_deadlines: int = 0
    worst_overrun_s: float = 0.0
    stopped_by_user: bool = False


def run_loop(controller: bimanual.Controller, robot, *, duration_s: float,
             clock=time.monotonic, sleep=time.sleep) -> LoopReport:
    """Steps ``controller`` against ``robot`` for ``duration_s`` of control time."""
    report = LoopReport()
    period = controller.period_s
    n = controller.dofs[0]
    q_cmd, qd_cmd = np.zeros((2, n)), np.zeros((2, n))      # written in place: no arrays per period
    q, qd = robot.read()
    controller.reset({name: q[i] for i, name in enumerate(controller.arm_names)})
    start = clock()
    try:
        for k in range(int(round(duration_s / period))):
            deadline = start + (k + 1) * period
            q, qd = robot.read()
            controller.step_into(k * period, q_cmd, qd_cmd, q=q, qd=qd)
            robot.send(q_cmd, qd_cmd)
            report.steps += 1
            now = clock()
            if now > deadline:
                report.missed_deadlines += 1
                report.worst_overrun_s = max(report.worst_overrun_s, now - deadline)
            else:
                sleep(deadline - now)
    except KeyboardInterrupt:
        report.stopped_by_user = True
    finally:
        # Whatever ended the loop, the arms stop at rest where they are.
        q, _ = robot.read()
        robot.hold(q)
    return report


class SimulatedRobot:
    """Joint servos that close 20 % of the gap to the command each period."""

    def __init__(self, q0):
        self.q = np.array(q0, dtype=float)
        self.qd = np.zeros_like(self.q)
        self.held = None

    def read(self):
        return self.q.copy(), self.qd.copy()

    def send(self, q, qd):
        step = 0.2 * (q - self.q)
        self.q += step
        self.qd = step / 1e-3

    def hold(self, q):
        self.held = np.array(q)
        self.qd[:] = 0.0


def main():
    controller = bimanual.Controller("paper-rmrc", level="velocity", feedback="measured")
    q0 = np.array([controller.initial_q[name] for name in controller.arm_names])
    report = run_loop(controller, SimulatedRobot(q0), duration_s=2.0)
    print(f"{report.steps} periods, {report.missed_deadlines} missed deadlines "
          f"(worst overrun {1e3 * report.worst_overrun_s:.3f} ms)")


if __name__ == "__main__":
    main()
