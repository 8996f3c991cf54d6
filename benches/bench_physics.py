"""Physics step time: bimanual's Rapier engine against MuJoCo's mj_step on the same robot and
payload (the generated MJCF twin), measured in the same run.

    python benches/bench_physics.py

bimanual's figures come from whole runs (paper-rmac, 10 s at 1 kHz) divided by their steps:
control + physics + sensing + recording, with the GIL released. The Rapier engine's own share
is the whole run less the same run on the ideal kinematic engine (the same control and
recording, with a plant that follows its commands exactly): actuation, feed-forward, the
physics step and sensing. MuJoCo's is `mj_step` alone on the twin holding still, called from a
Python loop and from MuJoCo's C rollout.

The items are timed in interleaved rounds (`--rounds`, default 9), so that a slow spell of a
shared machine falls on all of them; each time is the best of its rounds, and each ratio is
also given as the median of the rounds' own ratios. The last lines give the whole 10 s run
(construction, settling and the run) in wall time.
"""

from __future__ import annotations

import time

import numpy as np

import bimanual
from bimanual.mujoco import MujocoTwin

ACRONYM = {"position": "RMPC", "velocity": "RMRC", "acceleration": "RMAC"}


def bimanual_run(level: str, engine: str) -> tuple[float, float]:
    """One 10 s paper-rmac run: (seconds per step of `advance`, seconds for the whole run with
    its construction and settling)."""
    robot = bimanual.Robot.humanoid()
    sc = bimanual.Scenario.load("paper-rmac")
    start = time.perf_counter()
    sim = bimanual._core.Simulation(robot, sc, level=level, engine=engine)
    t = time.perf_counter()
    sim.advance(sim.steps_total)
    end = time.perf_counter()
    return (end - t) / sim.steps_total, end - start


def mujoco_twin():
    r = bimanual.run("paper-rmac", level="position", engine="rapier", control_rate_hz=1000, progress=False)
    kp, kv = (np.array([r.physics[key][arm] for arm in r.arm_names])
              for key in ("joint_stiffness_nm_per_rad", "joint_damping_nms_per_rad"))
    twin = MujocoTwin(scenario="paper-rmac", q0=r.q[0], grasp=r.grasp, kp=kp, kv=kv)
    twin.set_controls(r.q[0], np.zeros((2, 7)), r.joint_feedforward[1])
    return twin.model, twin.data


def mj_python_loop(model, data, steps: int) -> float:
    import mujoco

    t = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(model, data)
    return (time.perf_counter() - t) / steps


def mj_rollout(model, data, steps: int):
    """Seconds per step of MuJoCo's C rollout from the twin's current state, or None where this
    MuJoCo has no rollout module."""
    import mujoco

    try:
        from mujoco import rollout
    except ImportError:
        return None
    state = np.empty((1, mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)))
    mujoco.mj_getState(model, data, state[0], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    ctrl = np.tile(data.ctrl, (1, steps, 1))
    t = time.perf_counter()
    rollout.rollout(model, data, state, ctrl)
    return (time.perf_counter() - t) / steps


def main() -> None:
    import argparse

    import mujoco

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=9, help="interleaved rounds (default 9)")
    args = parser.parse_args()
    levels = ("position", "velocity", "acceleration")
    model, data = mujoco_twin()
    # Every item is timed once per round, the rounds one after another, so a slow spell of the
    # machine falls on all of them; each figure is the best of its rounds, and each ratio is also
    # given as the median of the rounds' own ratios.
    times: dict[str, list[float]] = {}
    for _ in range(args.rounds):
        c = mj_rollout(model, data, 5000)
        if c is not None:
            times.setdefault("mj_c", []).append(c)
        times.setdefault("mj_py", []).append(mj_python_loop(model, data, 5000))
        for lv in levels:
            for engine in ("rapier", "kinematic"):
                step, whole = bimanual_run(lv, engine)
                times.setdefault(f"{engine} {lv}", []).append(step)
                times.setdefault(f"{engine} {lv} whole", []).append(whole)
    best = {k: min(v) for k, v in times.items()}
    peer = "mj_c" if "mj_c" in times else "mj_py"
    ref = np.array(times[peer])

    def ratios(key: str, minus: str | None = None) -> str:
        ours = np.array(times[key]) - (np.array(times[minus]) if minus else 0.0)
        mine = best[key] - (best[minus] if minus else 0.0)
        return f"{mine / best[peer]:5.2f}x (median of rounds {np.median(ours / ref):5.2f}x)"

    print(f"bimanual {bimanual.__version__}, mujoco {mujoco.__version__}, best of {args.rounds} interleaved rounds")
    print(f"{'per 1 ms step':<58} {'time':>10}")
    print(f"{'MuJoCo mj_step (Python loop)':<58} {best['mj_py'] * 1e6:8.2f} µs")
    if "mj_c" in best:
        print(f"{'MuJoCo mj_step (C rollout)':<58} {best['mj_c'] * 1e6:8.2f} µs")
    else:
        print("(MuJoCo C rollout not timed: this MuJoCo has no rollout module; ratios against the Python loop)")
    for lv in levels:
        key = f"rapier {lv}"
        print(f"{'bimanual rapier ' + ACRONYM[lv] + ' (control + physics + sensing)':<58} "
              f"{best[key] * 1e6:8.2f} µs   bimanual / mj_step {ratios(key)}")
    for lv in levels:
        key = f"rapier {lv}"
        engine = best[key] - best[f"kinematic {lv}"]
        print(f"{'  of which the Rapier engine, ' + ACRONYM[lv] + ' (run less kinematic run)':<58} "
              f"{engine * 1e6:8.2f} µs   engine / mj_step {ratios(key, f'kinematic {lv}')}")
    for lv in levels:
        key = f"rapier {lv} whole"
        print(f"{'whole 10 s run, ' + ACRONYM[lv] + ' (construction, settling, run)':<58} "
              f"{best[key] * 1e3:8.1f} ms")


if __name__ == "__main__":
    main()
