"""The Rapier co-simulation's joint torques against Pinocchio's inverse dynamics on the same
URDF (an independent implementation): each arm's applied torques over a control period equal
RNEA(q, q̇, q̈) plus Jᵀ w, with w the wrench that arm's hand applies to the payload (the engine's
sensing) and q̈ the period's velocity change. This checks the actuation, the payload coupling
and the hand wrenches together, on the paper's motion over 10 s and over 1.5 s.
"""

import numpy as np
import pytest

import bimanual

pin = pytest.importorskip("pinocchio")


@pytest.fixture(scope="module")
def pin_model(humanoid_urdf_path):
    model = pin.buildModelFromUrdf(str(humanoid_urdf_path))
    return model, model.createData()


def paper_rmac(duration_s: float, **physics) -> bimanual.RunResult:
    text = bimanual.Scenario.load("paper-rmac").text.replace("duration_s = 10.0", f"duration_s = {duration_s}")
    return bimanual.run(bimanual.Scenario.from_string(text, source="oracle"), level="acceleration",
                        engine="rapier", progress=False, **physics)


def worst_torque_residual(r: bimanual.RunResult, robot, model, data, every: int = 5) -> float:
    """Largest |τ − RNEA(q_k, q̇_k, (q̇_k − q̇_{k−1})/Δt) − Jᵀ w_k| (N·m) over samples k."""
    dt = r.time_s[1] - r.time_s[0]
    arms = [robot.arm(name) for name in r.arm_names]
    idx_q = [[model.joints[model.getJointId(n)].idx_q for n in arm.joint_names] for arm in arms]
    idx_v = [[model.joints[model.getJointId(n)].idx_v for n in arm.joint_names] for arm in arms]
    tools = [model.getFrameId(arm.tool_frame) for arm in arms]
    worst = 0.0
    for k in range(2, len(r), every):
        q, v, a = pin.neutral(model), np.zeros(model.nv), np.zeros(model.nv)
        for i in range(2):
            q[idx_q[i]] = r.q[k, i]
            v[idx_v[i]] = r.qd[k, i]
            a[idx_v[i]] = (r.qd[k, i] - r.qd[k - 1, i]) / dt
        tau = pin.rnea(model, data, q, v, a).copy()
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        for i in range(2):
            jac = pin.getFrameJacobian(model, data, tools[i], pin.LOCAL_WORLD_ALIGNED)[:, idx_v[i]]
            predicted = tau[idx_v[i]] + jac.T @ r.on_payload[k, i]
            worst = max(worst, np.abs(predicted - r.joint_torque[k, i]).max())
    return worst


@pytest.mark.parametrize("duration_s, physics, bound_nm", [
    # Measured 5.6e-3 N·m (joint torques reach 98 N·m); 0.037 N·m on the 1.5 s motion, where the
    # velocity-product terms (explicit in the engine, taken at the start of the step) change most
    # within a step, against a reference at the sampled q̇ with a finite-difference q̈ (0.045
    # before Rapier patch 15). With physics at 4 kHz the reported torque is the mean of the four
    # physics steps' (measured 0.023 N·m; it was the last step's, 0.25 N·m). With substeps the
    # springs act at each substep's end state, and the torque is taken at their mean (Rapier
    # patch 17; at the step's end state it missed by (K·q̇ + D·q̈)·h·(n − 1)/(2n), 3.2 N·m at 2).
    (10.0, {}, 0.015),
    (1.5, {}, 0.1),
    (1.5, {"physics_rate_hz": 4000.0}, 0.1),
    (1.5, {"substeps": 2}, 0.1),
    (1.5, {"substeps": 4}, 0.1),
])
def test_joint_torques_are_the_inverse_dynamics_with_the_sensed_payload_wrench(robot, pin_model, duration_s,
                                                                               physics, bound_nm):
    model, data = pin_model
    r = paper_rmac(duration_s, **physics)
    assert worst_torque_residual(r, robot, model, data) <= bound_nm
