"""Python-level kinematics speed: bimanual against Pinocchio on the same URDF, same run.

    python benches/bench_kinematics.py

Prints mean time per call (best of several repeats) and the ratio Pinocchio / bimanual.
"""

from __future__ import annotations

import platform
import timeit

import numpy as np
import pinocchio as pin

import bimanual


def best_per_call(stmt, number: int, repeat: int = 7) -> float:
    return min(timeit.repeat(stmt, number=number, repeat=repeat)) / number


def main() -> None:
    robot = bimanual.Robot.humanoid()
    arm = robot.arm("left")
    full = pin.buildModelFromUrdf(str(bimanual.assets.path("robots/humanoid.urdf")))
    # Like for like: Pinocchio on this arm's 7 joints alone (the other arm locked), updating only
    # the tool frame, as bimanual's per-arm calls do.
    locked = [full.getJointId(n) for n in full.names[1:] if n not in arm.joint_names]
    model = pin.buildReducedModel(full, locked, pin.neutral(full))
    data = model.createData()
    fid = model.getFrameId(arm.tool_frame)
    rng = np.random.default_rng(0)
    q = rng.uniform(arm.limits[:, 0], arm.limits[:, 1])
    qd = rng.uniform(-1, 1, 7)
    assert model.nq == 7 and list(model.names[1:]) == list(arm.joint_names)
    qp, vp = q.copy(), qd.copy()
    zero = np.zeros(model.nv)
    T = arm.fk(q)

    rows = []

    def row(name, ours, theirs):
        rows.append((name, ours, theirs))

    n = 20000
    row("fk (tool pose)", best_per_call(lambda: arm.fk(q), n), best_per_call(lambda: (pin.forwardKinematics(model, data, qp), pin.updateFramePlacement(model, data, fid).homogeneous), n))
    row(
        "jacobian (base/LWA)",
        best_per_call(lambda: arm.jacobian(q), n),
        best_per_call(lambda: pin.computeFrameJacobian(model, data, qp, fid, pin.LOCAL_WORLD_ALIGNED), n),
    )
    row(
        "bias acceleration J̇q̇",
        best_per_call(lambda: arm.bias_acceleration(q, qd), n),
        best_per_call(
            lambda: (
                pin.forwardKinematics(model, data, qp, vp, zero),
                pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED),
            ),
            n,
        ),
    )
    row(
        "jacobian_dot",
        best_per_call(lambda: arm.jacobian_dot(q, qd), n),
        best_per_call(
            lambda: (
                pin.computeJointJacobiansTimeVariation(model, data, qp, vp),
                pin.updateFramePlacement(model, data, fid),
                pin.getFrameJacobianTimeVariation(model, data, fid, pin.LOCAL_WORLD_ALIGNED),
            ),
            n,
        ),
    )
    q_warm = np.clip(q * 0.999, arm.limits[:, 0], arm.limits[:, 1])
    row("ik (warm start, 1e-10)", best_per_call(lambda: arm.ik(T, q_warm), 2000), float("nan"))

    N = 100_000
    Q = rng.uniform(arm.limits[:, 0], arm.limits[:, 1], size=(N, 7))
    fk_b = best_per_call(lambda: arm.fk_batch(Q), 3, repeat=5) / N
    jac_b = best_per_call(lambda: arm.jacobian_batch(Q), 3, repeat=5) / N

    print(f"machine: {platform.processor() or platform.machine()}, {platform.python_implementation()} {platform.python_version()}, "
          f"numpy {np.__version__}, pin {pin.__version__}, bimanual {bimanual.__version__}")
    print(f"{'operation':<26} {'bimanual':>12} {'Pinocchio':>12} {'Pinocchio/bimanual':>19}")
    for name, ours, theirs in rows:
        ratio = theirs / ours if theirs == theirs else float("nan")
        t = f"{theirs * 1e6:9.3f} µs" if theirs == theirs else f"{'—':>12}"
        print(f"{name:<26} {ours * 1e6:9.3f} µs {t} {ratio:>18.2f}x")
    print(f"{'fk_batch, per config':<26} {fk_b * 1e6:9.3f} µs   (N = {N})")
    print(f"{'jacobian_batch, per config':<26} {jac_b * 1e6:9.3f} µs   (N = {N})")


if __name__ == "__main__":
    main()
