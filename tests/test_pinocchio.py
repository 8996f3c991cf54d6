"""Our kinematics against Pinocchio loading the same URDF (an independent implementation)."""

import numpy as np
import pytest

from conftest import random_q

pin = pytest.importorskip("pinocchio")

N = 1000


@pytest.fixture(scope="module")
def pin_model(humanoid_urdf_path):
    model = pin.buildModelFromUrdf(str(humanoid_urdf_path))
    return model, model.createData()


def pin_q(model, arm, q_arm, q_full=None):
    """A full Pinocchio configuration with this arm's joints set by name."""
    q = pin.neutral(model) if q_full is None else q_full.copy()
    for name, v in zip(arm.joint_names, q_arm):
        q[model.joints[model.getJointId(name)].idx_q] = v
    return q


def arm_columns(model, arm):
    return [model.joints[model.getJointId(name)].idx_v for name in arm.joint_names]


@pytest.mark.parametrize("side", ["left", "right"])
def test_fk_jacobian_and_frames_match_pinocchio(robot, pin_model, rng, side):
    model, data = pin_model
    arm = robot.arm(side)
    fid = model.getFrameId(arm.tool_frame)
    cols = arm_columns(model, arm)
    Q = random_q(arm, rng, N)
    T = arm.fk_batch(Q)
    J = arm.jacobian_batch(Q)
    Jb = arm.jacobian_batch(Q, frame="body")
    fk_err = jac_err = frame_err = 0.0
    for k in range(N):
        q = pin_q(model, arm, Q[k])
        pin.framesForwardKinematics(model, data, q)
        fk_err = max(fk_err, np.abs(data.oMf[fid].homogeneous - T[k]).max())
        Jp = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:, cols]
        Jl = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)[:, cols]
        jac_err = max(jac_err, np.abs(Jp - J[k]).max(), np.abs(Jl - Jb[k]).max())
        if k < 50:
            frames = arm.frames(Q[k])
            for i, name in enumerate(arm.joint_names):
                frame_err = max(frame_err, np.abs(data.oMi[model.getJointId(name)].homogeneous - frames[i]).max())
    assert fk_err <= 1e-12, fk_err
    assert jac_err <= 1e-10, jac_err
    assert frame_err <= 1e-12, frame_err


@pytest.mark.parametrize("side", ["left", "right"])
def test_jacobian_dot_and_bias_match_pinocchio(robot, pin_model, rng, side):
    model, data = pin_model
    arm = robot.arm(side)
    fid = model.getFrameId(arm.tool_frame)
    cols = arm_columns(model, arm)
    Q = random_q(arm, rng, N)
    QD = rng.uniform(-2.0, 2.0, size=(N, arm.dof))
    bias_err = jdot_err = 0.0
    for k in range(N):
        q = pin_q(model, arm, Q[k])
        v = np.zeros(model.nv)
        v[cols] = QD[k]
        pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
        pin.updateFramePlacements(model, data)
        acc = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED).vector
        bias_err = max(bias_err, np.abs(acc - arm.bias_acceleration(Q[k], QD[k])).max())
        if k < 200:
            pin.computeJointJacobiansTimeVariation(model, data, q, v)
            pin.updateFramePlacements(model, data)
            Jd = pin.getFrameJacobianTimeVariation(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:, cols]
            jdot_err = max(jdot_err, np.abs(Jd - arm.jacobian_dot(Q[k], QD[k])).max())
    assert bias_err <= 1e-10, bias_err
    assert jdot_err <= 1e-10, jdot_err


def test_ik_solutions_verified_by_pinocchio(robot, pin_model, rng):
    """1000 random reachable poses from a cold start; the residual is measured by Pinocchio."""
    model, data = pin_model
    arm = robot.arm("left")
    fid = model.getFrameId(arm.tool_frame)
    Q = random_q(arm, rng, N)
    targets = arm.fk_batch(Q)
    ok = 0
    worst = 0.0
    import bimanual

    for k in range(N):
        try:
            q = arm.ik(targets[k], np.zeros(7))
        except bimanual.IkError:
            continue
        pin.framesForwardKinematics(model, data, pin_q(model, arm, q))
        err = pin.log6(data.oMf[fid].inverse() * pin.SE3(targets[k])).vector
        worst = max(worst, np.abs(err).max())
        assert np.all(q >= arm.limits[:, 0]) and np.all(q <= arm.limits[:, 1])
        ok += 1
    assert ok / N >= 0.995, ok
    assert worst <= 1e-10, worst
