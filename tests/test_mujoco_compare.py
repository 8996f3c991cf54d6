"""The Rapier co-simulation against an independent MuJoCo model of the same robot and payload,
driven by the same joint commands (PD targets and feed-forward torques, same gains).

Skips only when MuJoCo is not installed.
"""

import numpy as np
import pytest

import bimanual

pytest.importorskip("mujoco")
from bimanual.mujoco import MujocoTwin  # noqa: E402


def hold_scenario(seconds: float) -> bimanual.Scenario:
    text = (
        bimanual.Scenario.load("paper-rmpc")
        .text.replace("end = { position_mm = [700, 0, 372], euler_xyz_deg = [0, 0, 15] }",
                      "end = { position_mm = [600, 0, 272], euler_xyz_deg = [0, 0, 0] }")
        .replace("duration_s = 10.0", f"duration_s = {seconds}")
    )
    return bimanual.Scenario.from_string(text, source="hold")


def replay(run: bimanual.RunResult, scenario) -> dict:
    """Drive the MuJoCo twin with the commands the Rapier run used. The commands for the step
    that ends at sample k are recorded at sample k, so sample k of Rapier pairs with MuJoCo's
    step k - 1."""
    gains = [np.array([run.physics[key][arm] for arm in run.arm_names])
             for key in ("joint_stiffness_nm_per_rad", "joint_damping_nms_per_rad")]
    twin = MujocoTwin(scenario=scenario, q0=run.q[0], grasp=run.grasp, kp=gains[0], kv=gains[1])
    return twin.simulate(run.q_cmd[1:], run.qd_cmd[1:], run.joint_feedforward[1:])


def test_static_wrist_wrenches_agree():
    sc = hold_scenario(2.0)
    r = bimanual.run(sc, level="position", engine="rapier", progress=False)
    mj = replay(r, sc)
    for i in range(2):
        ours, theirs = r.wrench_torso[-1, i], mj["wrench_torso"][-1, i]
        # Measured: 7.9e-10 (left) and 7.6e-10 (right) of the wrench's magnitude (0.015 % and
        # 0.020 % with Rapier's weld by 8 Gauss–Seidel iterations, 0.35 % and 0.43 % with the
        # payload on two welds; the bound was 2 %).
        assert np.linalg.norm(ours - theirs) <= 4e-9 * np.linalg.norm(theirs), (ours, theirs)
        ours_s, theirs_s = r.wrench_sensor[-1, i], mj["wrench_sensor"][-1, i]
        assert np.linalg.norm(ours_s - theirs_s) <= 4e-9 * np.linalg.norm(theirs_s)


def test_a_scenario_replayed_in_mujoco_follows_the_same_payload_path_and_loads():
    r = bimanual.run("paper-rmac", level="acceleration", engine="rapier", progress=False)
    mj = replay(r, "paper-rmac")
    ours, theirs = r.payload_actual[1:], mj["payload_pose"]
    # Both engines track the same joint targets with the same gains; what differs is the weld
    # model (Rapier's rigid weld, solved directly, stays closed to 4 nm; MuJoCo's soft weld
    # deflects under the ~10 N·m each hand carries). Measured: 0.037 mm and 0.0035° (0.038 mm and
    # 0.0043° with Rapier's weld by 8 Gauss–Seidel iterations).
    assert np.abs(ours[:, :3, 3] - theirs[:, :3, 3]).max() <= 0.1e-3
    rel = ours[:, :3, :3] @ np.transpose(theirs[:, :3, :3], (0, 2, 1))
    angle = np.degrees(np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1, 1)))
    assert angle.max() <= 0.01
    # Wrist wrenches agree once both have taken up the load (the first 0.1 s, in which the
    # welds start from zero force, differ by up to 8 N). Measured, as a fraction of each hand's
    # wrench along the whole motion: force 0.023 %, torque 0.058 % (0.028 % and 0.15 % with the
    # weld by 8 Gauss–Seidel iterations, 0.3 % and 6.5 % when the payload hung from two welds that
    # 8 iterations did not close).
    settled = r.time_s[1:] >= 0.1
    theirs = mj["wrench_torso"][settled]
    d = theirs - r.wrench_torso[1:][settled]
    force = np.linalg.norm(d[..., :3], axis=-1) / np.linalg.norm(theirs[..., :3], axis=-1)
    torque = np.linalg.norm(d[..., 3:], axis=-1) / np.linalg.norm(theirs[..., 3:], axis=-1)
    assert force.max() <= 1e-3 and torque.max() <= 2e-3, (force.max(), torque.max())
    # And the joints follow the same path.
    assert np.abs(mj["q"] - r.q[1:]).max() <= 1e-3
