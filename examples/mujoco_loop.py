"""Your own MuJoCo simulation, driven by ``bimanual.Controller`` at 1 kHz.

The model is built here, the way a MuJoCo user would build it: MuJoCo compiles the robot's URDF
itself (``mujoco.MjSpec``), and the script adds what the URDF does not have: the payload as a
free box, a weld equality constraint from each hand's tool frame to the payload at the
controller's grasp, the joint actuators, and a 6-axis force/torque sensor at each wrist. The
robot's root link (the humanoid's torso) has no free joint: it is fixed to the world, so the
MuJoCo world frame is the controller's root frame (x forward, y left, z up, gravity along -z).
(``bimanual.mujoco`` is the project's own MuJoCo twin, used to check its Rapier engine; this
example does not use it.)

Every 1 ms period: read the measured arm joints from ``data.qpos`` / ``data.qvel`` (by joint
name, into the controller's arm and joint order), call ``controller.step``, write the
command into the actuators, step MuJoCo once. At the end it prints how well the MuJoCo payload
followed the scenario's motion, the wrist wrenches MuJoCo measured, and where the time of a
control period went (bimanual's ``step`` against MuJoCo's step).

    pip install 'mujoco>=3.2.7'   # or pip install 'bimanual[test]'; tested on 3.2.7, 3.3.0, 4.2.0
    python examples/mujoco_loop.py                      # paper-rmrc, velocity level, 10 s
    python examples/mujoco_loop.py --level acceleration --duration-s 2
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

import bimanual

TIMESTEP_S = 0.001                     # MuJoCo step = control period: control every step
SENSOR_LINK = "{arm}_ft_sensor"        # the humanoid's wrist F/T sensor link (URDF), per arm

# Joint servo gains from the robot's effort limits: k = 60 /rad · τ_max (full effort at about
# 1° of error), d = 0.02 s · k. On the humanoid: 18000 / 10200 / 3600 N·m/rad at the
# shoulder / elbow / wrist. Stiff joints are what keeps a rigidly held payload on its path; the
# damping is integrated implicitly by MuJoCo (integrator "implicitfast", below), so it is stable
# at 1 ms even on the light wrist links (with the explicit "Euler" integrator these gains shake
# the wrists: 8° of payload attitude error within 2 s).
STIFFNESS_PER_NM = 60.0                # (N·m/rad) per N·m of effort limit
DAMPING_S = 0.02

# The weld's constraint softness: time constant 2 ms (twice the timestep, the stiffest MuJoCo
# recommends), critically damped. MuJoCo's default (0.02 s) lets the payload sag 3 mm on the
# hands; this one 0.063 mm, which is then most of the tracking error (with MuJoCo's default
# solimp; solimp (0.95, 0.99) halves it, a much harder (0.99, 0.999) turns the grasp unstable).
WELD_SOLREF = (2 * TIMESTEP_S, 1.0)


# ---------------------------------------------------------------------------------------------
# The model
# ---------------------------------------------------------------------------------------------

def build_model(robot: bimanual.Robot, arm_names, scenario: bimanual.Scenario, grasp):
    """MuJoCo model of ``robot`` (from its URDF) holding the scenario's payload at ``grasp``
    (``payload_from_hand`` of the two hands, (2, 4, 4), the controller's)."""
    if robot.urdf is None:
        raise SystemExit("the robot has no URDF (built from D-H rows?): nothing for MuJoCo to compile")
    spec = mujoco.MjSpec.from_string(robot.urdf)       # the humanoid's: assets/robots/humanoid.urdf
    # MuJoCo fuses links joined by fixed joints by default for URDF; keep them as bodies, so
    # the wrist sensor link (between the last arm link and the hand) and the tool frame are
    # there to put sites on, and the sensor measures across the flange, not across joint 7.
    spec.compiler.fusestatic = False
    spec.option.timestep = TIMESTEP_S
    # Implicit in the velocity terms (joint damping, velocity actuators): stable stiff servos.
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    # No contacts: nothing touches in these motions, and the hands touching the payload they
    # are welded to would only fight the weld.
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT

    # The payload: a free body with the scenario's mass and inertia about its centre (the
    # payload frame's origin), as principal moments and axes. No geom: nothing looks at it
    # here, and under the URDF import's inertiafromgeom="auto" MuJoCo 3.2/3.3 would take the
    # body's inertia from it (the scenario's inertia is not a solid box's).
    p = scenario.payload
    moments, axes = np.linalg.eigh(np.asarray(p["inertia_kg_m2"], float).reshape(3, 3))
    axes[:, 2] *= np.sign(np.linalg.det(axes))        # a rotation
    payload = spec.worldbody.add_body(name="payload", mass=float(p["mass_kg"]),
                                      inertia=moments, iquat=quat(axes))
    payload.add_freejoint(name="payload_free")

    for i, arm in enumerate(arm_names):
        a = robot.arm(arm)
        # Tool frame (where the hand holds the payload) and the same frame on the payload.
        spec_body(spec, a.tool_frame).add_site(name=f"{arm}_tool")
        payload.add_site(name=f"{arm}_grasp", pos=grasp[i][:3, 3], quat=quat(grasp[i][:3, :3]))
        # The weld: the two sites are held together (site welds ignore relpose: the grasp is
        # where the sites are).
        spec.add_equality(type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_SITE,
                          name1=f"{arm}_tool", name2=f"{arm}_grasp", solref=WELD_SOLREF)
        # Wrist F/T sensor: a site at the sensor link's origin. MuJoCo's force/torque sensors
        # read the wrench the parent (link 7) exerts on the sensor link's subtree (the hand,
        # and through the weld the payload), in the site's axes, about its origin.
        spec_body(spec, SENSOR_LINK.format(arm=arm)).add_site(name=f"{arm}_ft")
        spec.add_sensor(type=mujoco.mjtSensor.mjSENS_FORCE, name=f"{arm}_force",
                        objtype=mujoco.mjtObj.mjOBJ_SITE, objname=f"{arm}_ft")
        spec.add_sensor(type=mujoco.mjtSensor.mjSENS_TORQUE, name=f"{arm}_torque",
                        objtype=mujoco.mjtObj.mjOBJ_SITE, objname=f"{arm}_ft")

        # Three actuators per joint, MuJoCo's own building blocks of a servo with velocity
        # reference and feed-forward:
        #   position (ctrl = q*):   kp (q* - q)
        #   velocity (ctrl = q̇*):   kv (q̇* - q̇)        (implicit in implicitfast)
        #   motor    (ctrl = τ_ff): gravity, Coriolis and the payload's load (computed below)
        # The joints' own actuator-force limit (actfrcrange, which MuJoCo's URDF import takes
        # from <limit effort>) clamps their sum.
        for joint, tau_max in zip(a.joint_names, a.effort_limits):
            kp, kv = STIFFNESS_PER_NM * tau_max, DAMPING_S * STIFFNESS_PER_NM * tau_max
            # What <position kp=.. kv=0/> and <velocity kv=../> expand to:
            # force = gain·ctrl + bias0 + bias1·q + bias2·q̇.
            spec.add_actuator(name=f"{joint}_pos", target=joint,
                              trntype=mujoco.mjtTrn.mjTRN_JOINT,
                              gaintype=mujoco.mjtGain.mjGAIN_FIXED, gainprm=[kp] + [0] * 9,
                              biastype=mujoco.mjtBias.mjBIAS_AFFINE, biasprm=[0, -kp, 0] + [0] * 7)
            spec.add_actuator(name=f"{joint}_vel", target=joint,
                              trntype=mujoco.mjtTrn.mjTRN_JOINT,
                              gaintype=mujoco.mjtGain.mjGAIN_FIXED, gainprm=[kv] + [0] * 9,
                              biastype=mujoco.mjtBias.mjBIAS_AFFINE, biasprm=[0, 0, -kv] + [0] * 7)
            spec.add_actuator(name=f"{joint}_ff", target=joint,
                              trntype=mujoco.mjtTrn.mjTRN_JOINT)      # a plain motor
    return spec.compile()


def spec_body(spec, name):
    """The body ``name`` of a spec: ``MjSpec.body`` (newer MuJoCo), ``find_body`` (3.2)."""
    return spec.body(name) if hasattr(spec, "body") else spec.find_body(name)


def quat(R):
    """MuJoCo quaternion (w, x, y, z) of a rotation matrix."""
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).reshape(9))
    return q


def pose(model, data, site):
    """world_from_<site> (4x4), from MuJoCo's current kinematics."""
    i = model.site(site).id
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = data.site_xmat[i].reshape(3, 3), data.site_xpos[i]
    return T


# ---------------------------------------------------------------------------------------------
# The loop
# ---------------------------------------------------------------------------------------------

def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper-rmrc",
                        help=f"built-in name ({', '.join(bimanual.scenarios())}) or the path of "
                             "a scenario file for the humanoid")
    parser.add_argument("--level", default="velocity", choices=["position", "velocity", "acceleration"])
    parser.add_argument("--feedback", default="commanded", choices=["commanded", "measured"],
                        help="what the controller's Cartesian feedback closes on (docs/controllers.md)")
    parser.add_argument("--duration-s", type=float, default=None, help="default: the scenario's")
    parser.add_argument("--log", default=None, metavar="PATH.mcap",
                        help="write an MCAP log of the loop as it goes (opens in Foxglove)")
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)

    robot = bimanual.Robot.humanoid()
    controller = bimanual.Controller(args.scenario, robot=robot, level=args.level, feedback=args.feedback)
    scenario = controller.scenario
    if abs(controller.period_s - TIMESTEP_S) > 1e-12:
        raise SystemExit(f"the scenario's control period is {controller.period_s} s; this loop steps at 1 ms")
    arms = controller.arm_names                       # [left side, right side]
    grasp = controller.grasp                          # payload_from_hand, (2, 4, 4)
    model = build_model(robot, arms, scenario, grasp)
    data = mujoco.MjData(model)

    # Index arrays, (2, n): each arm's joints in the controller's order, found by NAME.
    names = [robot.arm(arm).joint_names for arm in arms]
    joints = np.array([[model.joint(j).id for j in row] for row in names])
    qadr, dadr = model.jnt_qposadr[joints], model.jnt_dofadr[joints]
    act_pos = np.array([[model.actuator(f"{j}_pos").id for j in row] for row in names])
    act_vel = np.array([[model.actuator(f"{j}_vel").id for j in row] for row in names])
    act_ff = np.array([[model.actuator(f"{j}_ff").id for j in row] for row in names])
    tool_sites = [model.site(f"{arm}_tool").id for arm in arms]
    tool_bodies = [model.body(robot.arm(arm).tool_frame).id for arm in arms]
    ft_sites = [model.site(f"{arm}_ft").id for arm in arms]
    wrench_adr = np.array([np.r_[model.sensor_adr[model.sensor(f"{arm}_force").id] + np.arange(3),
                                 model.sensor_adr[model.sensor(f"{arm}_torque").id] + np.arange(3)]
                           for arm in arms])
    payload_body = model.body("payload").id
    payload_qadr = model.jnt_qposadr[model.joint("payload_free").id]

    # Start: the scenario's initial posture, the payload where the left hand holds it (MuJoCo's
    # own kinematics of the URDF), everything at rest; then the controller from those joints.
    q0 = controller.initial_q
    data.qpos[qadr] = np.array([q0[arm] for arm in arms])
    mujoco.mj_kinematics(model, data)
    world_from_payload = pose(model, data, f"{arms[0]}_tool") @ np.linalg.inv(grasp[0])
    other = pose(model, data, f"{arms[1]}_tool") @ np.linalg.inv(grasp[1])
    if np.abs(other - world_from_payload).max() > 1e-6:
        raise SystemExit("the two hands do not hold the controller's grasp in the MuJoCo model")
    data.qpos[payload_qadr:payload_qadr + 3] = world_from_payload[:3, 3]
    data.qpos[payload_qadr + 3:payload_qadr + 7] = quat(world_from_payload[:3, :3])
    mujoco.mj_forward(model, data)
    controller.reset(data.qpos[qadr])                 # (2, n), the controller's arm order
    q_ref = data.qpos[qadr]                           # the servos' position reference (below)

    # Feed-forward of the payload's load: MuJoCo's qfrc_bias holds the arms' own gravity and
    # Coriolis torques but not the payload's (a separate body hanging on the welds), so each arm
    # also gets its share of the wrench the payload needs to follow its desired motion (weight
    # and inertia, bimanual.payload_wrench), split between the hands with no squeeze
    # (Grasp.share_load, the minimum-norm G⁺ split) and mapped to joint torques through the
    # hand's Jacobian transpose (mj_applyFT).
    grasp_model = bimanual.Grasp(grasp)
    trajectory = controller.trajectory
    payload = scenario.payload
    payload_mass_kg = float(model.body_mass[payload_body])
    qfrc_payload = np.zeros(model.nv)

    period = controller.period_s
    steps = int(round((args.duration_s if args.duration_s is not None else scenario.duration_s) / period))
    times = np.empty(steps)
    payload_pos, payload_mat = np.empty((steps, 3)), np.empty((steps, 3, 3))
    wrench_sensor = np.empty((steps, 2, 6))            # [f N; τ N·m], each sensor's axes
    sensor_mat = np.empty((steps, 2, 3, 3))            # world_from_sensor rotations
    t_bimanual = t_mujoco = 0.0
    # The log of the loop, if asked: measured joints each period and the MuJoCo payload at the
    # log's payload rate (100 Hz by default; log_rate_hz={"payload": None} for every period).
    # Closed "interrupted" when the loop stops on an exception (Ctrl-C included), readable
    # either way.
    log = controller.open_log(args.log) if args.log else None
    loop_start = time.perf_counter()
    try:
        for k in range(steps):
            t = k * period
            # mj_step1 + mj_step2 is one mj_step, split where a controller goes: positions and
            # velocities (and qfrc_bias) are computed for this state, the actuators not yet.
            t0 = time.perf_counter()
            mujoco.mj_step1(model, data)
            t1 = time.perf_counter()

            times[k] = data.time
            payload_pos[k] = data.xpos[payload_body]
            payload_mat[k] = data.xmat[payload_body].reshape(3, 3)
            q, qd = data.qpos[qadr], data.qvel[dadr]      # measured, (2, n) copies
            if log is not None:
                T = np.eye(4)
                T[:3, :3], T[:3, 3] = payload_mat[k], payload_pos[k]
                log.write(t, q, qd, payload_pose=T)

            t2 = time.perf_counter()
            command = controller.step(t, q=q, qd=qd)      # for [t, t + period]
            t3 = time.perf_counter()

            # The servos. command.q is where the joints are to be at the END of the period, and
            # command.qd their rate over it. MuJoCo's position actuator pulls on the joint angle at
            # the start of the step (it is explicit in position), so a servo given command.q would
            # settle one period ahead of the path (0.063 mm at paper-rmrc's peak speed); its
            # reference for this step is where the joints are to be now, the previous command's q,
            # and the velocity servo's is command.qd.
            data.ctrl[act_pos] = q_ref
            data.ctrl[act_vel] = command.qd
            q_ref = command.q
            desired = trajectory.sample(t)
            need = bimanual.payload_wrench(payload["mass_kg"], payload["inertia_kg_m2"], desired["pose"],
                                           desired["velocity"], desired["acceleration"],
                                           gravity_m_s2=model.opt.gravity)
            hands = grasp_model.share_load(desired["pose"], need)     # (2, 6) [f; τ], world axes
            qfrc_payload[:] = 0.0
            for i in range(2):
                mujoco.mj_applyFT(model, data, hands[i, :3], hands[i, 3:],
                                  data.site_xpos[tool_sites[i]], tool_bodies[i], qfrc_payload)
            data.ctrl[act_ff] = data.qfrc_bias[dadr] + qfrc_payload[dadr]

            t4 = time.perf_counter()
            mujoco.mj_step2(model, data)                  # actuation, welds, sensors, integration
            t5 = time.perf_counter()
            t_mujoco += (t1 - t0) + (t5 - t4)
            t_bimanual += t3 - t2

            # The sensors were evaluated at this period's state (site_xmat is still that state's).
            wrench_sensor[k] = data.sensordata[wrench_adr]
            sensor_mat[k] = data.site_xmat[ft_sites].reshape(2, 3, 3)
    except BaseException as e:
        if log is not None:
            log.close(f"interrupted: {type(e).__name__}")
        raise
    if log is not None:
        log.close()
    t_loop = time.perf_counter() - loop_start

    # The wrist wrenches in world (= torso) axes, same point: rotate force and torque.
    wrench_world = np.einsum("ksij,kshj->kshi", sensor_mat,
                             wrench_sensor.reshape(steps, 2, 2, 3)).reshape(steps, 2, 6)

    # Tracking: the MuJoCo payload against the scenario's desired payload pose.
    desired = scenario.sample(times)["pose"]
    position_error_m = np.linalg.norm(payload_pos - desired[:, :3, 3], axis=1)
    R_err = np.einsum("kji,kjl->kil", desired[:, :3, :3], payload_mat)     # R_d^T R
    cos = np.clip((np.trace(R_err, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    attitude_error_rad = np.arccos(cos)

    result = {
        "scenario": scenario.name,
        "level": controller.level,
        "arms": list(arms),
        "steps": steps,
        "duration_s": steps * period,
        "max_position_error_mm": 1e3 * float(position_error_m.max()),
        "max_attitude_error_deg": float(np.degrees(attitude_error_rad.max())),
        "position_error_m": position_error_m,             # per period, (steps,)
        "attitude_error_rad": attitude_error_rad,
        "peak_force_n": np.linalg.norm(wrench_sensor[:, :, :3], axis=2).max(axis=0),    # per arm
        "peak_torque_nm": np.linalg.norm(wrench_sensor[:, :, 3:], axis=2).max(axis=0),
        "wrench_sensor": wrench_sensor,
        "wrench_world": wrench_world,
        "times_s": times,
        "payload_mass_kg": payload_mass_kg,
        # What each sensor carries besides its share of the payload: the hand beyond it.
        "hand_mass_kg": np.array([model.body_subtreemass[model.site_bodyid[s]] for s in ft_sites]),
        "gravity_m_s2": float(-model.opt.gravity[2]),
        "bimanual_us_per_step": 1e6 * t_bimanual / steps,
        "mujoco_us_per_step": 1e6 * t_mujoco / steps,
        "loop_us_per_step": 1e6 * t_loop / steps,         # everything, recording included
        "period_s": period,
    }
    if not args.quiet:
        report(result)
    return result


def report(r):
    print(f"{r['scenario']} at {r['level']} level in MuJoCo {mujoco.__version__}: "
          f"{r['steps']} periods of 1 ms ({r['duration_s']:.3f} s)")
    print(f"payload tracking (MuJoCo payload vs the scenario's desired pose): "
          f"max position error {r['max_position_error_mm']:.3f} mm, "
          f"max attitude error {r['max_attitude_error_deg']:.4f} deg")
    print("wrist wrenches MuJoCo measures (link 7 on the hand and what it holds, at the sensor "
          "origin; magnitudes, so the same in sensor and torso axes):")
    for i, arm in enumerate(r["arms"]):
        f = np.linalg.norm(r["wrench_sensor"][:, i, :3], axis=1)
        fz = r["wrench_world"][:, i, 2]
        print(f"  {arm:>6}: peak |f| {r['peak_force_n'][i]:6.2f} N (at {r['times_s'][f.argmax()]:.3f} s), "
              f"peak |tau| {r['peak_torque_nm'][i]:5.2f} N·m; torso-z force {fz.min():.2f} to "
              f"{fz.max():.2f} N, at the end {fz[-1]:.2f} N")
    # The welds take the payload's weight up in the first ~20 ms (the payload starts at rest on
    # constraints that carry nothing yet); from then on the two wrists carry payload and hands.
    carried = r["wrench_world"][r["times_s"] >= 0.05, :, 2].sum(axis=1)
    expected = (r["payload_mass_kg"] + r["hand_mass_kg"].sum()) * r["gravity_m_s2"]
    if carried.size:
        print(f"    both: torso-z force {carried.min():.2f} to {carried.max():.2f} N from 0.05 s on; "
              f"(payload + hands)·g = {expected:.2f} N")
    period_us = 1e6 * r["period_s"]
    b, m = r["bimanual_us_per_step"], r["mujoco_us_per_step"]
    rest = r["loop_us_per_step"] - b - m
    print(f"per 1 ms period: bimanual Controller.step {b:.1f} µs ({100 * b / period_us:.1f} %), "
          f"MuJoCo mj_step1+mj_step2 {m:.1f} µs ({100 * m / period_us:.1f} %), "
          f"the rest of this Python loop {rest:.1f} µs ({100 * rest / period_us:.1f} %)")


if __name__ == "__main__":
    main()
