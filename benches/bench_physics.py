"""Physics step time: bimanual's Rapier engine against MuJoCo's mj_step on the same robot and
payload (the generated MJCF twin), measured in the same run.

    python benches/bench_physics.py

bimanual's figures come from whole runs (paper-rmac, 10 s at 1 kHz) divided by their steps:
control + physics + sensing + recording, with the GIL released. The Rapier engine's own share
is the whole run less the same run on the ideal kinematic engine (the same control and
recording, with a plant that follows its commands exactly): actuation, feed-forward, the
physics step and sensing. MuJoCo's is `mj_step` alone on the twin holding still, called from a
Python loop and from MuJoCo's C rollout.
"""

from __future__ import annotations

import time

import numpy as np

import bimanual
from bimanual.mujoco import MujocoTwin

ACRONYM = {"position": "RMPC", "velocity": "RMRC", "acceleration": "RMAC"}


def per_step_bimanual(level: str, engine: str = "rapier", repeats: int = 5) -> float:
    robot = bimanual.Robot.humanoid()
    sc = bimanual.Scenario.load("paper-rmac")
    best = float("inf")
    for _ in range(repeats):
        sim = bimanual._core.Simulation(robot, sc, level=level, engine=engine)
        t = time.perf_counter()
        sim.advance(sim.steps_total)
        best = min(best, (time.perf_counter() - t) / sim.steps_total)
    return best


def per_step_mujoco(steps: int = 5000, repeats: int = 5) -> tuple[float, float]:
    import mujoco

    r = bimanual.run("paper-rmac", level="position", engine="rapier", control_rate_hz=1000, progress=False)
    kp, kv = (np.array([r.physics[key][arm] for arm in r.arm_names])
              for key in ("joint_stiffness_nm_per_rad", "joint_damping_nms_per_rad"))
    twin = MujocoTwin(scenario="paper-rmac", q0=r.q[0], grasp=r.grasp, kp=kp, kv=kv)
    model, data = twin.model, twin.data
    z = np.zeros((2, 7))
    twin.set_controls(r.q[0], z, r.joint_feedforward[1])
    best_py = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(steps):
            mujoco.mj_step(model, data)
        best_py = min(best_py, (time.perf_counter() - t) / steps)
    best_c = float("nan")
    try:
        from mujoco import rollout

        state = np.empty((1, mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)))
        mujoco.mj_getState(model, data, state[0], mujoco.mjtState.mjSTATE_FULLPHYSICS)
        ctrl = np.tile(data.ctrl, (1, steps, 1))
        best_c = float("inf")
        for _ in range(repeats):
            t = time.perf_counter()
            rollout.rollout(model, data, state, ctrl)
            best_c = min(best_c, (time.perf_counter() - t) / steps)
    except Exception as exc:  # rollout API differences between MuJoCo versions
        print(f"(MuJoCo C rollout not timed: {exc})")
    return best_py, best_c


def main() -> None:
    import mujoco

    levels = ("position", "velocity", "acceleration")
    ours = {lv: per_step_bimanual(lv) for lv in levels}
    ideal = {lv: per_step_bimanual(lv, engine="kinematic") for lv in levels}
    mj_py, mj_c = per_step_mujoco()
    print(f"bimanual {bimanual.__version__}, mujoco {mujoco.__version__}")
    print(f"{'per 1 ms step':<58} {'time':>10}")
    print(f"{'MuJoCo mj_step (Python loop)':<58} {mj_py * 1e6:8.2f} µs")
    print(f"{'MuJoCo mj_step (C rollout)':<58} {mj_c * 1e6:8.2f} µs")
    for lv, t in ours.items():
        acr = ACRONYM[lv]
        print(f"{'bimanual rapier ' + acr + ' (control + physics + sensing)':<58} {t * 1e6:8.2f} µs   "
              f"bimanual / mj_step(C) {t / mj_c:5.2f}x")
    for lv, t in ours.items():
        acr = ACRONYM[lv]
        engine = t - ideal[lv]
        print(f"{'  of which the Rapier engine, ' + acr + ' (run less kinematic run)':<58} {engine * 1e6:8.2f} µs   "
              f"engine / mj_step(C) {engine / mj_c:5.2f}x")


if __name__ == "__main__":
    main()
