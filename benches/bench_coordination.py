"""One coordinated control step for both arms: bimanual against the same RMRC step written in
Python with Pinocchio, measured in the same run.

    python benches/bench_coordination.py

bimanual's figure is a whole 10 s run at 1 kHz divided by its 10 000 steps, so it also pays
for trajectory sampling, closed-chain resolution and recording; Pinocchio's is the bare RMRC
step (both arms: FK + Jacobian, pose error, DLS solve, null-space centring, integration).
"""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin

import bimanual


def per_step_bimanual(level: str, repeats: int = 5) -> float:
    robot = bimanual.Robot.humanoid()
    scenario = bimanual.Scenario.load("paper-rmrc")
    best = float("inf")
    for _ in range(repeats):
        sim = bimanual._core.Simulation(robot, scenario, level=level)
        t = time.perf_counter()
        sim.advance(sim.steps_total)
        best = min(best, (time.perf_counter() - t) / sim.steps_total)
    return best


def per_step_pinocchio(steps: int = 3000) -> float:
    model = pin.buildModelFromUrdf(str(bimanual.assets.path("robots/humanoid.urdf")))
    data = model.createData()
    robot = bimanual.Robot.humanoid()
    run = bimanual.run("paper-rmrc", level="velocity", progress=False)
    arms = [robot.arm(n) for n in ("left", "right")]
    fids = [model.getFrameId(a.tool_frame) for a in arms]
    idx = [[model.joints[model.getJointId(j)].idx_q for j in a.joint_names] for a in arms]
    mid = [a.limits.mean(axis=1) for a in arms]
    w = [1.0 / (0.5 * (a.limits[:, 1] - a.limits[:, 0])) ** 2 for a in arms]
    q = pin.neutral(model)
    for i in range(2):
        q[idx[i]] = run.q[0, i]
    grasp = run.grasp
    kp, kn, dt = 50.0, 0.5, 1e-3
    sample = bimanual.Scenario.load("paper-rmrc").sample(np.arange(steps) * dt)
    poses, vels = sample["pose"], sample["velocity"]
    t0 = time.perf_counter()
    for k in range(steps):
        P, V = poses[k], vels[k]
        for i in range(2):
            # Closed-chain resolution of the hand target.
            Th = P @ grasp[i]
            r = Th[:3, 3] - P[:3, 3]
            # ω × r written out: np.cross costs ~15 µs per call on 3-vectors, more than the
            # rest of the step, and would inflate the ratio.
            w_, v_ = V[3:], V[:3]
            vd = np.array([v_[0] + w_[1] * r[2] - w_[2] * r[1], v_[1] + w_[2] * r[0] - w_[0] * r[2],
                           v_[2] + w_[0] * r[1] - w_[1] * r[0], w_[0], w_[1], w_[2]])
            J = pin.computeFrameJacobian(model, data, q, fids[i], pin.LOCAL_WORLD_ALIGNED)[:, idx[i]]
            M = data.oMf[fids[i]]
            e = np.concatenate([Th[:3, 3] - M.translation, pin.log3(Th[:3, :3] @ M.rotation.T)])
            A = J @ J.T
            qd = J.T @ np.linalg.solve(A, vd + kp * e)
            z = -kn * (q[idx[i]] - mid[i]) * w[i]
            qd += z - J.T @ np.linalg.solve(A, J @ z)
            q[idx[i]] += qd * dt
    return (time.perf_counter() - t0) / steps


def main() -> None:
    ours = {lv: per_step_bimanual(lv) for lv in ("velocity", "acceleration", "position")}
    theirs = per_step_pinocchio()
    print(f"bimanual {bimanual.__version__}, pin {pin.__version__}, numpy {np.__version__}")
    print(f"{'both arms, one step':<44} {'time':>10}")
    print(f"{'Pinocchio + NumPy RMRC step (Python)':<44} {theirs * 1e6:8.2f} µs")
    for lv, t in ours.items():
        acr = {"velocity": "RMRC", "acceleration": "RMAC", "position": "RMPC"}[lv]
        print(f"{'bimanual ' + acr + ' (whole run / steps)':<44} {t * 1e6:8.2f} µs   Pinocchio/bimanual {theirs / t:6.1f}x")


if __name__ == "__main__":
    main()
