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


def mujoco_from_urdf(urdf_path, run: bimanual.RunResult, scenario: bimanual.Scenario, robot,
                     substeps: int = 1, weld_timeconst_s: float = 0.002):
    """MuJoCo's model, stepping `substeps` times per control period, its welds' time constant
    `weld_timeconst_s` (MuJoCo's soft constraints need at least two steps)."""
    spec = mujoco.MjSpec.from_file(str(urdf_path))
    spec.compiler.fusestatic = False  # the F/T sensor frames and hands stay bodies of their own
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.option.timestep = float(run.time_s[1] - run.time_s[0]) / substeps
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
                          name1=f"{side}_tool_site", name2=f"payload_{side}", solref=[weld_timeconst_s, 1.0])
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


def replay(run: bimanual.RunResult, scenario: bimanual.Scenario, urdf_path, robot, substeps: int = 1,
           weld_timeconst_s: float = 0.002) -> dict:
    """MuJoCo driven by the run's commands; sample k of the run pairs with MuJoCo's control period
    k − 1. With `substeps` steps per period, the position targets move linearly across the period
    (as the Rapier engine's spring targets do at a physics rate above the control rate), the rate
    targets and feed-forward are held, and the wrenches are the period's mean (as Rapier's)."""
    model, joints = mujoco_from_urdf(urdf_path, run, scenario, robot, substeps, weld_timeconst_s)
    data = mujoco.MjData(model)
    qadr = [model.joint(n).qposadr[0] for n in joints]
    data.qpos[qadr] = run.q[0].ravel()
    mujoco.mj_forward(model, data)
    act = {kind: [model.actuator(f"{n}_{kind}").id for n in joints] for kind in ("pos", "vel", "ff")}
    sites = [model.site(f"{s}_ft").id for s in SIDES]
    payload = model.body("payload").id
    steps = len(run) - 1
    out = {"wrench_torso": np.zeros((steps, 2, 6)), "q": np.empty((steps, len(joints))),
           "payload_position": np.empty((steps, 3))}
    target = run.q[0].ravel()
    for k in range(steps):
        command = run.q_cmd[k + 1].ravel()
        data.ctrl[act["vel"]] = run.qd_cmd[k + 1].ravel()
        data.ctrl[act["ff"]] = run.joint_feedforward[k + 1].ravel()
        for sub in range(substeps):
            data.ctrl[act["pos"]] = target + (command - target) * ((sub + 1) / substeps)
            mujoco.mj_step(model, data)
            for i, side in enumerate(SIDES):
                # The sensors were evaluated at the step's initial state, which site_xmat still holds.
                rot = data.site_xmat[sites[i]].reshape(3, 3)
                out["wrench_torso"][k, i, :3] += rot @ data.sensor(f"{side}_force").data / substeps
                out["wrench_torso"][k, i, 3:] += rot @ data.sensor(f"{side}_torque").data / substeps
        target = command
        out["q"][k] = data.qpos[qadr]
        out["payload_position"][k] = data.xpos[payload]
    out["q"] = out["q"].reshape(steps, 2, -1)
    return out


def wrench_apart(ours: np.ndarray, theirs: np.ndarray, time_s: np.ndarray) -> tuple[float, float]:
    """The largest force and torque differences as fractions of `theirs` (each hand's wrench) once
    both have taken up the load (MuJoCo starts with unloaded welds): samples from 0.1 s on."""
    settled = time_s >= 0.1
    d = theirs[settled] - ours[settled]
    force = np.linalg.norm(d[..., :3], axis=-1) / np.linalg.norm(theirs[settled][..., :3], axis=-1)
    torque = np.linalg.norm(d[..., 3:], axis=-1) / np.linalg.norm(theirs[settled][..., 3:], axis=-1)
    return float(force.max()), float(torque.max())


@pytest.mark.parametrize("scenario, level, duration_s, force_bound, torque_bound", [
    # Measured over the whole motion, as a fraction of each hand's wrench: 10 s, force 0.061,
    # 0.059, 0.082 % and torque 0.042, 0.080, 0.061 % (RMPC, RMRC, RMAC cases; 0.066, 0.072,
    # 0.083 % and 0.14, 0.17, 0.16 % with Rapier's weld by 8 Gauss–Seidel iterations); the
    # bounds are the accuracy issue 12 asks for. Over 1.5 s: force 0.50, 0.46, 1.07 %, torque
    # 0.81, 1.02, 1.80 % (0.51, 0.46, 1.07 % and 0.79, 1.00, 1.79 % with Gauss–Seidel: solving
    # Rapier's weld exactly left it as it was): MuJoCo's 1 ms step, as the last test shows.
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
    force, torque = wrench_apart(r.wrench_torso[1:], mj["wrench_torso"], r.time_s[1:])
    assert force <= force_bound and torque <= torque_bound, (force, torque)
    # The same joint and payload paths (measured ≤ 1.4e-3 rad and 0.072 mm).
    assert np.abs(mj["q"] - r.q[1:]).max() <= 5e-3
    assert np.abs(mj["payload_position"] - r.payload_actual[1:, :3, 3]).max() <= 0.3e-3


def test_on_the_fast_motion_the_difference_is_mujocos_step_and_both_converge_together(robot, humanoid_urdf_path):
    # Over 1.5 s the two engines differ by about 1 % (force) and 1.8 % (torque) at 1 kHz. Refining
    # each engine's step (the same control, 16 physics steps per control period; MuJoCo's welds
    # 16 times stiffer, as its shorter step allows) tells whose difference that is. Measured: Rapier
    # at 1 kHz is 0.067 % (force) and 0.38 % (torque) from itself at 16 kHz; MuJoCo at 1 kHz is
    # 1.02 % and 1.79 % from itself refined; refined, the two agree to 0.062 % and 0.22 % (at 32
    # steps 0.031 % and 0.20 %: the forces converge together, the torques to within 0.2 %). So the
    # difference at 1 kHz is MuJoCo's step (explicit position servos, a weld as soft as 1 ms steps
    # allow), and Rapier at 1 kHz is within 0.084 % and 0.56 % of refined MuJoCo.
    text = bimanual.Scenario.load("paper-rmac").text.replace("duration_s = 10.0", "duration_s = 1.5")
    sc = bimanual.Scenario.from_string(text, source="oracle")
    fine = 16
    coarse_run = bimanual.run(sc, level="acceleration", engine="rapier", progress=False)
    fine_run = bimanual.run(sc, level="acceleration", engine="rapier", progress=False,
                            physics_rate_hz=1000.0 * fine)
    t = coarse_run.time_s[1:]
    coarse_mj = replay(coarse_run, sc, humanoid_urdf_path, robot)["wrench_torso"]
    fine_mj = replay(coarse_run, sc, humanoid_urdf_path, robot, substeps=fine,
                     weld_timeconst_s=0.002 / fine)["wrench_torso"]
    rapier_step = wrench_apart(coarse_run.wrench_torso[1:], fine_run.wrench_torso[1:], t)
    mujoco_step = wrench_apart(coarse_mj, fine_mj, t)
    refined = wrench_apart(fine_run.wrench_torso[1:], fine_mj, t)
    assert rapier_step[0] <= 2e-3 and rapier_step[1] <= 6e-3, rapier_step
    assert mujoco_step[0] >= 5e-3 and mujoco_step[1] >= 1e-2, mujoco_step
    assert refined[0] <= 1.5e-3 and refined[1] <= 4e-3, refined
