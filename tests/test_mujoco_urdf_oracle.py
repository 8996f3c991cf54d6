"""The Rapier co-simulation against MuJoCo's own model of the robot: the humanoid URDF loaded by
MuJoCo's URDF importer (``MjSpec.from_file``), not by any code of this package, plus the payload
(a free body), two welds, the joint servos (position + velocity actuators with the run's gains,
a motor for the feed-forward) and force/torque sensors at the wrist F/T frames, all added here
through MuJoCo's own editing API. It is driven by the Rapier run's joint commands.

Skips only when MuJoCo is not installed.
"""

import numpy as np
import pytest

import bimanual

mujoco = pytest.importorskip("mujoco")

SIDES = ("left", "right")


def _quat(rotation: np.ndarray) -> np.ndarray:
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(rotation).ravel())
    return q


def mujoco_from_urdf(urdf_path, run: bimanual.RunResult, scenario: bimanual.Scenario, robot):
    spec = mujoco.MjSpec.from_file(str(urdf_path))
    spec.compiler.fusestatic = False  # the F/T sensor frames and hands stay bodies of their own
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.option.timestep = float(run.time_s[1] - run.time_s[0])
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.gravity = [0.0, 0.0, -9.81]
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT  # no contacts in the Rapier world
    for joint in spec.joints:  # nor joint limits (the controllers keep them)
        joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE
    start = run.payload_actual[0]
    payload = spec.worldbody.add_body(name="payload", pos=start[:3, 3], quat=_quat(start[:3, :3]))
    payload.add_freejoint(name="payload_free")
    inertia = scenario.payload["inertia_kg_m2"]
    payload.mass = scenario.payload["mass_kg"]
    payload.fullinertia = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
    payload.explicitinertial = True
    payload.ipos, payload.iquat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]  # the centre at the body frame
    for i, side in enumerate(SIDES):
        grasp = run.grasp[i]
        payload.add_site(name=f"payload_{side}", pos=grasp[:3, 3], quat=_quat(grasp[:3, :3]))
        spec.body(f"{side}_tool").add_site(name=f"{side}_tool_site")
        spec.body(f"{side}_ft_sensor").add_site(name=f"{side}_ft")
        spec.add_equality(type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_SITE,
                          name1=f"{side}_tool_site", name2=f"payload_{side}", solref=[0.002, 1.0])
        for kind, sensor in (("force", mujoco.mjtSensor.mjSENS_FORCE), ("torque", mujoco.mjtSensor.mjSENS_TORQUE)):
            spec.add_sensor(name=f"{side}_{kind}", type=sensor, objtype=mujoco.mjtObj.mjOBJ_SITE, objname=f"{side}_ft")
    joints = []
    for arm in run.arm_names:
        kp, kv = (run.physics[key][arm] for key in ("joint_stiffness_nm_per_rad", "joint_damping_nms_per_rad"))
        for j, name in enumerate(robot.arm(arm).joint_names):
            joint_t = mujoco.mjtTrn.mjTRN_JOINT
            spec.add_actuator(name=f"{name}_pos", target=name, trntype=joint_t).set_to_position(kp=kp[j])
            spec.add_actuator(name=f"{name}_vel", target=name, trntype=joint_t).set_to_velocity(kv=kv[j])
            spec.add_actuator(name=f"{name}_ff", target=name, trntype=joint_t)
            joints.append(name)
    return spec.compile(), joints


def replay(run: bimanual.RunResult, scenario: bimanual.Scenario, urdf_path, robot) -> dict:
    """MuJoCo driven by the run's commands; sample k of the run pairs with MuJoCo's step k − 1."""
    model, joints = mujoco_from_urdf(urdf_path, run, scenario, robot)
    data = mujoco.MjData(model)
    qadr = [model.joint(n).qposadr[0] for n in joints]
    data.qpos[qadr] = run.q[0].ravel()
    mujoco.mj_forward(model, data)
    act = {kind: [model.actuator(f"{n}_{kind}").id for n in joints] for kind in ("pos", "vel", "ff")}
    sites = [model.site(f"{s}_ft").id for s in SIDES]
    payload = model.body("payload").id
    steps = len(run) - 1
    out = {"wrench_torso": np.empty((steps, 2, 6)), "q": np.empty((steps, len(joints))),
           "payload_position": np.empty((steps, 3))}
    for k in range(steps):
        data.ctrl[act["pos"]] = run.q_cmd[k + 1].ravel()
        data.ctrl[act["vel"]] = run.qd_cmd[k + 1].ravel()
        data.ctrl[act["ff"]] = run.joint_feedforward[k + 1].ravel()
        mujoco.mj_step(model, data)
        for i, side in enumerate(SIDES):
            # The sensors were evaluated at the step's initial state, which site_xmat still holds.
            rot = data.site_xmat[sites[i]].reshape(3, 3)
            out["wrench_torso"][k, i, :3] = rot @ data.sensor(f"{side}_force").data
            out["wrench_torso"][k, i, 3:] = rot @ data.sensor(f"{side}_torque").data
        out["q"][k] = data.qpos[qadr]
        out["payload_position"][k] = data.xpos[payload]
    out["q"] = out["q"].reshape(steps, 2, -1)
    return out


@pytest.mark.parametrize("scenario, level, duration_s, force_bound, torque_bound", [
    # Measured over the whole motion, as a fraction of each hand's wrench: 10 s, force 0.061,
    # 0.059, 0.082 % and torque 0.042, 0.080, 0.061 % (RMPC, RMRC, RMAC cases; 0.066, 0.072,
    # 0.083 % and 0.14, 0.17, 0.16 % with Rapier's weld by 8 Gauss–Seidel iterations); the
    # bounds are the accuracy issue 12 asks for. Over 1.5 s: force 0.50, 0.46, 1.07 %, torque
    # 0.81, 1.02, 1.80 % (0.51, 0.46, 1.07 % and 0.79, 1.00, 1.79 % with Gauss–Seidel: solving
    # Rapier's weld exactly left it as it was) — which engine that difference belongs to has not
    # been established (MuJoCo's weld is soft, solref 2 ms).
    ("paper-rmpc", "position", 10.0, 1e-3, 5e-3),
    ("paper-rmrc", "velocity", 10.0, 1e-3, 5e-3),
    ("paper-rmac", "acceleration", 10.0, 1e-3, 5e-3),
    ("paper-rmac", "acceleration", 1.5, 2e-2, 3e-2),
])
def test_wrist_wrenches_agree_with_mujocos_own_model_of_the_urdf(robot, humanoid_urdf_path, scenario, level,
                                                                  duration_s, force_bound, torque_bound):
    text = bimanual.Scenario.load(scenario).text.replace("duration_s = 10.0", f"duration_s = {duration_s}")
    sc = bimanual.Scenario.from_string(text, source="oracle")
    r = bimanual.run(sc, level=level, engine="rapier", progress=False)
    mj = replay(r, sc, humanoid_urdf_path, robot)
    # Once both have taken up the load (MuJoCo starts with unloaded welds).
    settled = r.time_s[1:] >= 0.1
    theirs = mj["wrench_torso"][settled]
    d = theirs - r.wrench_torso[1:][settled]
    force = np.linalg.norm(d[..., :3], axis=-1) / np.linalg.norm(theirs[..., :3], axis=-1)
    torque = np.linalg.norm(d[..., 3:], axis=-1) / np.linalg.norm(theirs[..., 3:], axis=-1)
    assert force.max() <= force_bound and torque.max() <= torque_bound, (force.max(), torque.max())
    # The same joint and payload paths (measured ≤ 1.4e-3 rad and 0.072 mm).
    assert np.abs(mj["q"] - r.q[1:]).max() <= 5e-3
    assert np.abs(mj["payload_position"] - r.payload_actual[1:, :3, 3]).max() <= 0.3e-3
