"""A pure-Python 1 kHz loop driving the user's own MuJoCo model (examples/mujoco_loop.py): time
per control period spent in bimanual (Controller.step, or step_into) against MuJoCo (one
mj_step, as mj_step1 + mj_step2) and in the loop's own Python (reading joints, feed-forward,
writing actuators), for the three levels, measured in the same run.

    python benches/bench_mujoco_loop.py

The model and the loop are the example's (URDF compiled by MuJoCo, welded payload, position +
velocity + feed-forward actuators per joint); the loop here records nothing. Best of
``REPEATS`` runs of ``STEPS`` periods of paper-rmrc from its start; ``mj_step`` alone, in a
tight loop on the same model holding still, is the floor for MuJoCo's part.
"""

from __future__ import annotations

import importlib.util
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

import bimanual

STEPS = 3000
REPEATS = 5


def _example():
    path = Path(__file__).parent.parent / "examples" / "mujoco_loop.py"
    spec = importlib.util.spec_from_file_location("mujoco_loop", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["mujoco_loop"] = module
    spec.loader.exec_module(module)
    return module


ex = _example()


class Loop:
    """The example's model and start, with a loop that only steps."""

    def __init__(self, level: str, scenario: str = "paper-rmrc"):
        self.scenario = bimanual.Scenario.load(scenario)
        self.robot = bimanual.Robot.humanoid()
        self.controller = bimanual.Controller(self.scenario, robot=self.robot, level=level)
        c, robot = self.controller, self.robot
        self.arms = c.arm_names
        self.grasp = c.grasp
        self.model = m = ex.build_model(robot, self.arms, self.scenario, self.grasp)
        self.data = mujoco.MjData(m)
        names = [robot.arm(a).joint_names for a in self.arms]
        joints = np.array([[m.joint(j).id for j in row] for row in names])
        self.qadr, self.dadr = m.jnt_qposadr[joints], m.jnt_dofadr[joints]
        self.act_pos = np.array([[m.actuator(f"{j}_pos").id for j in row] for row in names])
        self.act_vel = np.array([[m.actuator(f"{j}_vel").id for j in row] for row in names])
        self.act_ff = np.array([[m.actuator(f"{j}_ff").id for j in row] for row in names])
        self.tool_sites = [m.site(f"{a}_tool").id for a in self.arms]
        self.tool_bodies = [m.body(robot.arm(a).tool_frame).id for a in self.arms]
        self.payload_body = m.body("payload").id
        self.payload_qadr = m.jnt_qposadr[m.joint("payload_free").id]
        self.grasp_model = bimanual.Grasp(self.grasp)
        self.trajectory = c.trajectory
        self.payload = self.scenario.payload

    def reset(self):
        m, d, c = self.model, self.data, self.controller
        mujoco.mj_resetData(m, d)
        d.qpos[self.qadr] = np.array([c.initial_q[a] for a in self.arms])
        mujoco.mj_kinematics(m, d)
        T = ex.pose(m, d, f"{self.arms[0]}_tool") @ np.linalg.inv(self.grasp[0])
        a = self.payload_qadr
        d.qpos[a:a + 3] = T[:3, 3]
        d.qpos[a + 3:a + 7] = ex.quat(T[:3, :3])
        mujoco.mj_forward(m, d)
        c.reset(d.qpos[self.qadr])

    def run(self, steps: int, api: str) -> tuple[float, float, float]:
        """(bimanual, MuJoCo, whole period) seconds per period over ``steps`` periods."""
        self.reset()
        m, d, c = self.model, self.data, self.controller
        qadr, dadr, act_pos, act_vel, act_ff = self.qadr, self.dadr, self.act_pos, self.act_vel, self.act_ff
        n = c.dofs[0]
        q, qd = np.empty((2, n)), np.empty((2, n))
        q_cmd, qd_cmd = np.empty((2, n)), np.empty((2, n))
        q_ref = d.qpos[qadr]                              # (2, n), fresh
        qfrc = np.zeros(m.nv)
        period = c.period_s
        t_b = t_m = 0.0
        start = time.perf_counter()
        for k in range(steps):
            t0 = time.perf_counter()
            mujoco.mj_step1(m, d)
            t1 = time.perf_counter()
            if api == "step":
                mq, mqd = d.qpos[qadr], d.qvel[dadr]      # new (2, n) arrays, as in the example
                t2 = time.perf_counter()
                cmd = c.step(k * period, q=mq, qd=mqd)
                t3 = time.perf_counter()
                d.ctrl[act_pos] = q_ref
                d.ctrl[act_vel] = cmd.qd
                q_ref = cmd.q
            else:
                np.take(d.qpos, qadr, out=q)              # into the loop's own arrays
                np.take(d.qvel, dadr, out=qd)
                t2 = time.perf_counter()
                c.step_into(k * period, q_cmd, qd_cmd, q=q, qd=qd)
                t3 = time.perf_counter()
                d.ctrl[act_pos] = q_ref
                d.ctrl[act_vel] = qd_cmd
                q_ref, q_cmd = q_cmd, q_ref               # swap: the next command goes into the old one
            # The example's feed-forward of the payload's load (counted in the loop's own share).
            desired = self.trajectory.sample(k * period)
            need = bimanual.payload_wrench(self.payload["mass_kg"], self.payload["inertia_kg_m2"], desired["pose"],
                                           desired["velocity"], desired["acceleration"], gravity_m_s2=m.opt.gravity)
            hands = self.grasp_model.share_load(desired["pose"], need)
            qfrc[:] = 0.0
            for i in range(2):
                mujoco.mj_applyFT(m, d, hands[i, :3], hands[i, 3:], d.site_xpos[self.tool_sites[i]],
                                  self.tool_bodies[i], qfrc)
            d.ctrl[act_ff] = d.qfrc_bias[dadr] + qfrc[dadr]
            t4 = time.perf_counter()
            mujoco.mj_step2(m, d)
            t5 = time.perf_counter()
            t_m += (t1 - t0) + (t5 - t4)
            t_b += t3 - t2
        total = time.perf_counter() - start
        return t_b / steps, t_m / steps, total / steps

    def mj_step_alone(self, steps: int) -> float:
        self.reset()
        m, d = self.model, self.data
        d.ctrl[self.act_pos] = d.qpos[self.qadr]
        d.ctrl[self.act_ff] = d.qfrc_bias[self.dadr]
        t = time.perf_counter()
        for _ in range(steps):
            mujoco.mj_step(m, d)
        return (time.perf_counter() - t) / steps


def main():
    print(f"MuJoCo {mujoco.__version__}, paper-rmrc, {STEPS} periods of 1 ms, best of {REPEATS}")
    print(f"{'level':<13}{'api':<11}{'bimanual':>10}{'MuJoCo':>10}{'rest':>10}{'period':>10}"
          f"{'bimanual %':>12}{'MuJoCo %':>10}{'bim/MuJoCo':>12}")
    floor = None
    for level in ("velocity", "acceleration", "position"):
        loop = Loop(level)
        if floor is None:
            floor = min(loop.mj_step_alone(STEPS) for _ in range(REPEATS))
        for api in ("step", "step_into"):
            # Best of the repeats by the whole period (each repeat keeps its own split).
            b, mj, total = min((loop.run(STEPS, api) for _ in range(REPEATS)), key=lambda r: r[2])
            rest = total - b - mj
            print(f"{level:<13}{api:<11}{b * 1e6:>8.1f}µs{mj * 1e6:>8.1f}µs{rest * 1e6:>8.1f}µs"
                  f"{total * 1e6:>8.1f}µs{100 * b / 1e-3:>11.1f}%{100 * mj / 1e-3:>9.1f}%{b / mj:>11.2f}x")
    print(f"mj_step alone on this model (tight Python loop, holding still): {floor * 1e6:.1f} µs")


if __name__ == "__main__":
    main()
