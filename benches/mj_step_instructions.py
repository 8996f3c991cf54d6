"""Instructions per `mj_step` of the MuJoCo twin, by callgrind: repeatable where this VM's
times are not, and comparable with the callgrind counts of bimanual's own runs
(`profile_run`, docs/benchmarks.md).

    python benches/mj_step_instructions.py          # needs valgrind; about three minutes

The twin is built and held as in benches/bench_physics.py (paper-rmac, 1 ms, implicitfast, the
feed-forward torques as constant controls) and stepped by MuJoCo's C rollout, once for 1000 and
once for 5000 steps under callgrind; the difference over 4000 steps is the per-step count,
without Python's start-up, the set-up run and the rollout's own set-up.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile


def step_twin(steps: int) -> None:
    import mujoco
    import numpy as np
    from mujoco import rollout

    import bimanual
    from bimanual.mujoco import MujocoTwin

    r = bimanual.run("paper-rmac", level="position", engine="rapier", control_rate_hz=1000, progress=False)
    kp, kv = (np.array([r.physics[key][arm] for arm in r.arm_names])
              for key in ("joint_stiffness_nm_per_rad", "joint_damping_nms_per_rad"))
    twin = MujocoTwin(scenario="paper-rmac", q0=r.q[0], grasp=r.grasp, kp=kp, kv=kv)
    model, data = twin.model, twin.data
    twin.set_controls(r.q[0], np.zeros((2, 7)), r.joint_feedforward[1])
    state = np.empty((1, mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)))
    mujoco.mj_getState(model, data, state[0], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    rollout.rollout(model, data, state, np.tile(data.ctrl, (1, steps, 1)))
    print(f"mujoco {mujoco.__version__}: nv {model.nv}, constraint rows {data.nefc}")


def instructions(steps: int) -> int:
    with tempfile.TemporaryDirectory() as tmp:
        out = subprocess.run(
            ["valgrind", "--tool=callgrind", f"--callgrind-out-file={os.path.join(tmp, 'cg.out')}",
             sys.executable, __file__, "--child", str(steps)],
            capture_output=True, text=True, check=True,
            env={**os.environ, "PYTHONHASHSEED": "0"},  # the same set-up in both runs
        )
    found = re.search(r"Collected : (\d+)", out.stderr)
    if found is None:
        raise RuntimeError(f"no instruction count in valgrind's output:\n{out.stderr[-2000:]}")
    print(out.stdout.strip())
    return int(found.group(1))


def main() -> None:
    if sys.argv[1:2] == ["--child"]:
        step_twin(int(sys.argv[2]))
        return
    low, high = 1000, 5000
    a, b = instructions(low), instructions(high)
    print(f"mj_step: {(b - a) / (high - low):,.0f} instructions per step "
          f"(callgrind, {low} and {high} steps of the C rollout)")


if __name__ == "__main__":
    main()
