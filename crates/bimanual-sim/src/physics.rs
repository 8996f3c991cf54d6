//! The Rapier (rapier3d-f64) engine: both arms as reduced-coordinate multibodies on the fixed
//! torso, the payload a free rigid body welded to both hands, joint PD actuators with optional
//! feed-forward, and wrist force/torque sensing from the weld impulses.
//!
//! Facts this module relies on (checked by `tests/physics.rs`; see `docs/physics.md`):
//! - A weld's `impulses` are those of the last substep of length h = dt / substeps:
//!   F = λ_lin / h, T = ½ λ_ang / h, in frame 1's axes, acting on body 1 (the arm) at frame 1's
//!   origin (the tool point).
//! - The joint PD is realised by Rapier's implicit joint spring (`set_spring`) and damping
//!   (`damping_mut`), which hold their law exactly; motor rows coupled with the welds did not.
//!   The velocity feed-forward d·q̇* and the torque feed-forward are applied as equal and opposite
//!   torques on the joint's two bodies.

use bimanual_kinematics::chain::Inertial;
use bimanual_kinematics::control::ArmCommand;
use bimanual_kinematics::coordination::JointState;
use bimanual_kinematics::dynamics::DynamicsWork;
use bimanual_kinematics::se3::{Pose, pose, rot_y, so3_log};
use bimanual_kinematics::wrench::{GraspGeometry, required_payload_wrench, rotate, transport};
use bimanual_kinematics::{Chain, JacobianFrame};
use nalgebra::{Isometry3, Matrix3, SMatrix, SVector, Translation3, UnitQuaternion, Vector3, Vector6};
use rapier3d_f64::prelude as rp;

use crate::engine::{DOF, Engine, Sensing, WristWrench};
use crate::error::SimError;
use crate::scenario::Payload;
use crate::setup::Setup;

/// Upper bounds of the physics settings (see [`RapierEngine::new`]).
pub const MAX_SUBSTEPS: usize = 100;
pub const MAX_PGS_ITERATIONS: usize = 1000;
pub const MAX_PHYSICS_STEPS_PER_CONTROL: usize = 100;
pub const MAX_SOLVER_PASSES_PER_CONTROL: usize = 10_000;

/// Physics settings; the defaults are chosen by measurement (`docs/physics.md`).
#[derive(Debug, Clone, PartialEq)]
pub struct PhysicsSettings {
    /// Physics steps per second; a whole multiple of the control rate (Hz).
    pub physics_rate_hz: Option<f64>,
    /// Rapier substeps per physics step (`num_solver_iterations`).
    pub substeps: usize,
    /// PGS iterations per substep (`num_internal_pgs_iterations`).
    pub pgs_iterations: usize,
    /// Joint PD stiffness (N·m/rad) and damping (N·m·s/rad), joints 1..7 of each arm.
    pub stiffness: [f64; DOF],
    pub damping: [f64; DOF],
    /// Gravity compensation of the arms plus load sharing of the payload through Jᵀ.
    pub feedforward: bool,
    /// Build both arms as one 14-joint multibody instead of two 7-joint ones (identical
    /// physics, about twice the cost: the torso is fixed, so the arms only couple through the
    /// payload).
    pub single_multibody: bool,
    /// Gravitational acceleration in the torso frame (m/s²).
    pub gravity: Vector3<f64>,
    /// A weld open by more than this (m, rad) means the payload is lost.
    pub max_weld_error: (f64, f64),
    /// Time the world is held at rest before t = 0 so the welds are loaded (s).
    pub settle_s: f64,
    /// Multiplies the URDF effort limits (what-if studies of weaker actuators).
    pub effort_scale: f64,
}

impl PhysicsSettings {
    /// The defaults with what the scenario's `[simulation]` table sets.
    pub fn for_scenario(s: &crate::Scenario) -> Self {
        let d = PhysicsSettings::default();
        PhysicsSettings {
            physics_rate_hz: s.physics_rate_hz,
            substeps: s.substeps.unwrap_or(d.substeps),
            pgs_iterations: s.pgs_iterations.unwrap_or(d.pgs_iterations),
            feedforward: s.feedforward.unwrap_or(d.feedforward),
            stiffness: s.joint_stiffness.unwrap_or(d.stiffness),
            damping: s.joint_damping.unwrap_or(d.damping),
            ..d
        }
    }
}

impl Default for PhysicsSettings {
    fn default() -> Self {
        PhysicsSettings {
            physics_rate_hz: None,
            substeps: 1,
            pgs_iterations: 8,
            stiffness: [20000.0, 20000.0, 20000.0, 10000.0, 3000.0, 3000.0, 3000.0],
            damping: [400.0, 400.0, 400.0, 200.0, 40.0, 40.0, 40.0],
            feedforward: true,
            single_multibody: false,
            gravity: Vector3::new(0.0, 0.0, -9.81),
            max_weld_error: (0.01, 0.05),
            settle_s: 0.2,
            effort_scale: 1.0,
        }
    }
}

fn to_rapier(p: &Pose) -> rp::Pose {
    let iso = Isometry3::from_parts(
        Translation3::from(p.translation.vector),
        UnitQuaternion::from_rotation_matrix(&p.rotation),
    );
    iso.into()
}

fn from_rapier(p: &rp::Pose) -> Pose {
    let iso: Isometry3<f64> = (*p).into();
    bimanual_kinematics::se3::from_isometry(&iso)
}

fn v3(v: rp::Vector) -> Vector3<f64> {
    v.into()
}

fn rv(v: &Vector3<f64>) -> rp::Vector {
    (*v).into()
}

/// Rapier's revolute joints turn about their frames' x axis; ours about z.
fn x_onto_z() -> Pose {
    pose(rot_y(-std::f64::consts::FRAC_PI_2), Vector3::zeros())
}

struct Arm {
    chain: Chain,
    bodies: [rp::RigidBodyHandle; DOF],
    parents: [rp::RigidBodyHandle; DOF],
    first_joint: rp::MultibodyJointHandle,
    /// Link ids in the multibody and the joints' indices in its generalized vectors.
    link_ids: [usize; DOF],
    dofs: [usize; DOF],
    weld: rp::ImpulseJointHandle,
    link7_from_tool: Pose,
    link7_from_sensor: Pose,
    /// Hand beyond the sensor, in the sensor frame.
    hand: Inertial,
    effort: [f64; DOF],
    /// Joint axes in the parent body frames (unit).
    axis_in_parent: [Vector3<f64>; DOF],
    state: JointState<DOF>,
    previous_target: SVector<f64, DOF>,
    hand_velocity: Option<(Vector3<f64>, Vector3<f64>)>,
    work: DynamicsWork,
}

/// The Rapier world and what the runner reads from it.
pub struct RapierEngine {
    settings: PhysicsSettings,
    params: rp::IntegrationParameters,
    gravity: rp::Vector,
    pipeline: rp::PhysicsPipeline,
    islands: rp::IslandManager,
    broad_phase: rp::BroadPhaseBvh,
    narrow_phase: rp::NarrowPhase,
    bodies: rp::RigidBodySet,
    colliders: rp::ColliderSet,
    impulse_joints: rp::ImpulseJointSet,
    multibody_joints: rp::MultibodyJointSet,
    soft_bodies: rp::SoftBodySet,
    ccd: rp::CCDSolver,
    arms: [Arm; 2],
    payload: rp::RigidBodyHandle,
    payload_props: Payload,
    grasp: [Pose; 2],
    geometry: GraspGeometry,
    steps_per_control: usize,
    sensing: Sensing,
}

impl RapierEngine {
    /// Builds the world for `setup` from the robot's URDF (for the hand's mass properties).
    pub fn from_robot(
        setup: &Setup,
        robot: &bimanual_kinematics::Robot,
        settings: PhysicsSettings,
    ) -> Result<RapierEngine, SimError> {
        let text = robot
            .urdf()
            .ok_or_else(|| SimError::Setup("the Rapier engine needs a robot loaded from URDF".into()))?;
        let urdf = bimanual_kinematics::urdf::parse(text).map_err(|e| SimError::Setup(e.to_string()))?;
        RapierEngine::new(setup, &urdf, settings)
    }

    /// An extra wrench on the payload, `[f; τ]` (N, N·m) at its centre, torso axes, kept until
    /// changed (a disturbance, or a known load for checking the sensors).
    pub fn set_payload_external_wrench(&mut self, w: &Vector6<f64>) {
        let b = &mut self.bodies[self.payload];
        b.reset_forces(true);
        b.reset_torques(true);
        b.add_force(rv(&Vector3::new(w[0], w[1], w[2])), true);
        b.add_torque(rv(&Vector3::new(w[3], w[4], w[5])), true);
    }

    /// Poses of the arms' link bodies in the torso frame, as Rapier holds them.
    pub fn link_poses(&self, arm: usize) -> [Pose; DOF] {
        std::array::from_fn(|j| from_rapier(self.bodies[self.arms[arm].bodies[j]].position()))
    }

    /// Builds the world at the setup's initial posture, the payload at its start pose and the
    /// welds closed exactly.
    pub fn new(setup: &Setup, urdf: &urdf_rs::Robot, settings: PhysicsSettings) -> Result<RapierEngine, SimError> {
        let control_rate = 1.0 / setup.dt;
        let physics_rate = settings.physics_rate_hz.unwrap_or(control_rate);
        let ratio = physics_rate / control_rate;
        let steps_per_control = ratio.round() as usize;
        if steps_per_control == 0 || (ratio - steps_per_control as f64).abs() > 1e-9 {
            return Err(SimError::Setup(format!(
                "physics_rate_hz ({physics_rate}) must be a whole multiple of the control rate ({control_rate} Hz)"
            )));
        }
        if settings.substeps == 0 || settings.pgs_iterations == 0 {
            return Err(SimError::Setup("substeps and pgs_iterations must be at least 1".into()));
        }
        // Bounded so that no setting makes one control period (or the settle before t = 0,
        // which runs before Ctrl-C can be checked) take minutes.
        let solver_passes = steps_per_control
            .saturating_mul(settings.substeps)
            .saturating_mul(settings.pgs_iterations);
        if settings.substeps > MAX_SUBSTEPS
            || settings.pgs_iterations > MAX_PGS_ITERATIONS
            || steps_per_control > MAX_PHYSICS_STEPS_PER_CONTROL
            || solver_passes > MAX_SOLVER_PASSES_PER_CONTROL
        {
            return Err(SimError::Setup(format!(
                "physics settings too costly: {steps_per_control} physics step(s) per control period × {} substep(s) × {} PGS \
                 iteration(s) = {solver_passes} solver passes; the limits are {MAX_PHYSICS_STEPS_PER_CONTROL} steps, \
                 {MAX_SUBSTEPS} substeps, {MAX_PGS_ITERATIONS} iterations and {MAX_SOLVER_PASSES_PER_CONTROL} passes",
                settings.substeps, settings.pgs_iterations
            )));
        }
        let mut params = rp::IntegrationParameters::default();
        params.dt = 1.0 / physics_rate;
        params.num_solver_iterations = settings.substeps;
        params.num_internal_pgs_iterations = settings.pgs_iterations;
        let mut bodies = rp::RigidBodySet::new();
        let colliders = rp::ColliderSet::new();
        let mut multibody_joints = rp::MultibodyJointSet::new();
        let mut impulse_joints = rp::ImpulseJointSet::new();

        let shared_root = bodies.insert(rp::RigidBodyBuilder::fixed().pose(rp::Pose::IDENTITY).build());
        let mut built = Vec::with_capacity(2);
        for i in 0..2 {
            let chain = setup.chains[i].clone();
            let q0 = setup.q0[i];
            let mut frames = vec![Pose::identity(); DOF];
            chain
                .frames_into(q0.as_slice(), &mut frames)
                .map_err(|e| SimError::Setup(e.to_string()))?;
            let root = if settings.single_multibody || i == 0 {
                shared_root
            } else {
                bodies.insert(rp::RigidBodyBuilder::fixed().pose(rp::Pose::IDENTITY).build())
            };
            let mut parent = root;
            let mut handles = [shared_root; DOF];
            let mut parents = [shared_root; DOF];
            let mut first_joint = None;
            let mut axis_in_parent = [Vector3::z(); DOF];
            for j in 0..DOF {
                let inertial = chain.inertials()[j];
                let mp =
                    rp::MassProperties::with_inertia_matrix(rv(&inertial.com), inertial.mass, inertial.inertia.into());
                let body = bodies.insert(
                    rp::RigidBodyBuilder::dynamic()
                        .pose(to_rapier(&frames[j]))
                        .additional_mass_properties(mp)
                        .can_sleep(false)
                        .build(),
                );
                let frame1 = chain.parent_link_from_axis(j) * x_onto_z();
                let frame2 = chain.axis_from_link(j).inverse() * x_onto_z();
                axis_in_parent[j] = chain.parent_link_from_axis(j).rotation * Vector3::z();
                let joint = rp::GenericJointBuilder::new(rp::JointAxesMask::LOCKED_REVOLUTE_AXES)
                    .local_frame1(to_rapier(&frame1))
                    .local_frame2(to_rapier(&frame2))
                    .build();
                let h = multibody_joints.insert(parent, body, joint, true).ok_or_else(|| {
                    SimError::Setup(format!(
                        "rapier refused joint {} of the {} arm",
                        j + 1,
                        setup.arm_names[i]
                    ))
                })?;
                first_joint.get_or_insert(h);
                handles[j] = body;
                parents[j] = parent;
                parent = body;
            }
            let sensor_name = format!("{}_ft_sensor", setup.arm_names[i]);
            let sensor = chain.fixed_frame(&sensor_name).ok_or_else(|| {
                SimError::Setup(format!("the {} arm has no frame {sensor_name:?}", setup.arm_names[i]))
            })?;
            if sensor.link != DOF {
                return Err(SimError::Setup(format!("{sensor_name:?} must be fixed to link 7")));
            }
            let hand = bimanual_kinematics::urdf::fixed_subtree_inertial(urdf, &sensor_name)
                .map_err(|e| SimError::Setup(e.to_string()))?;
            let effort = std::array::from_fn(|j| chain.joints()[j].effort_limit * settings.effort_scale);
            built.push(Arm {
                link7_from_tool: chain.last_link_from_tool(),
                link7_from_sensor: sensor.link_from_frame,
                chain,
                bodies: handles,
                parents,
                first_joint: first_joint.expect("seven joints were inserted"),
                link_ids: [0; DOF],
                dofs: [0; DOF],
                weld: rp::ImpulseJointHandle::invalid(),
                hand,
                effort,
                axis_in_parent,
                state: JointState {
                    q: q0,
                    qd: SVector::zeros(),
                },
                previous_target: q0,
                hand_velocity: None,
                work: DynamicsWork::new(DOF),
            });
        }
        let mut arms: [Arm; 2] = match built.try_into() {
            Ok(a) => a,
            Err(_) => return Err(SimError::Setup("two arms expected".into())),
        };

        // Payload and welds, created at the actual hand poses so the loop closes exactly.
        let payload_props = setup.scenario.payload;
        let mp = rp::MassProperties::with_inertia_matrix(
            rp::Vector::ZERO,
            payload_props.mass_kg,
            payload_props.inertia_kg_m2.into(),
        );
        let payload = bodies.insert(
            rp::RigidBodyBuilder::dynamic()
                .pose(to_rapier(&setup.payload_start))
                .additional_mass_properties(mp)
                .can_sleep(false)
                .build(),
        );
        for (i, arm) in arms.iter_mut().enumerate() {
            let weld = rp::FixedJointBuilder::new()
                .local_frame1(to_rapier(&arm.link7_from_tool))
                .local_frame2(to_rapier(&setup.grasp.payload_from_hand[i]))
                .contacts_enabled(false);
            arm.weld = impulse_joints.insert(arm.bodies[DOF - 1], payload, weld, true);
        }

        let mut engine = RapierEngine {
            params,
            gravity: rv(&settings.gravity),
            settings,
            pipeline: rp::PhysicsPipeline::new(),
            islands: rp::IslandManager::new(),
            broad_phase: rp::BroadPhaseBvh::new(),
            narrow_phase: rp::NarrowPhase::new(),
            bodies,
            colliders,
            impulse_joints,
            multibody_joints,
            soft_bodies: rp::SoftBodySet::new(),
            ccd: rp::CCDSolver::new(),
            arms,
            payload,
            payload_props,
            grasp: setup.grasp.payload_from_hand,
            geometry: GraspGeometry::new(&setup.grasp.payload_from_hand),
            steps_per_control,
            sensing: Sensing::default(),
        };
        engine.set_initial_posture(setup)?;
        engine.sensing = engine.read_sensing(None, &[SVector::zeros(); 2], [0, 0]);
        engine.settle(setup)?;
        Ok(engine)
    }

    /// Puts the multibody joints at q0 (Rapier has no setter: apply the displacement), removes
    /// Rapier's default joint damping and installs the PD springs at rest.
    fn set_initial_posture(&mut self, setup: &Setup) -> Result<(), SimError> {
        let missing = || SimError::Setup("a multibody link went missing while building the world".into());
        for i in 0..2 {
            let q0 = setup.q0[i];
            let (stiffness, damping) = (self.settings.stiffness, self.settings.damping);
            for j in 0..DOF {
                self.arms[i].link_ids[j] = self
                    .multibody_joints
                    .rigid_body_link(self.arms[i].bodies[j])
                    .map(|l| l.id)
                    .ok_or_else(missing)?;
            }
            let arm = &mut self.arms[i];
            let (mb, _) = self.multibody_joints.get_mut(arm.first_joint).ok_or_else(missing)?;
            // Until forward kinematics runs, a new multibody counts a free root's 6 DoF.
            mb.forward_kinematics(&self.bodies, true);
            for j in 0..DOF {
                let link = mb.link_mut(arm.link_ids[j]).ok_or_else(missing)?;
                let current = link.joint.coords()[3];
                link.joint.apply_displacement(&[q0[j] - current]);
                link.joint.set_spring(3, stiffness[j], q0[j]);
                arm.dofs[j] = link.assembly_id();
            }
            // Replaces Rapier's default damping of 0.1 on every joint.
            for j in 0..DOF {
                mb.damping_mut()[arm.dofs[j]] = damping[j];
            }
            mb.forward_kinematics(&self.bodies, true);
            mb.update_rigid_bodies(&mut self.bodies, true);
        }
        for arm in self.arms.iter_mut() {
            arm.state = read_joints(&self.multibody_joints, arm);
        }
        Ok(())
    }

    /// Holds the initial posture for `settle_s` before t = 0, so the welds carry the payload
    /// from the first recorded sample instead of picking it up in the first millisecond.
    fn settle(&mut self, setup: &Setup) -> Result<(), SimError> {
        let steps = (self.settings.settle_s / setup.dt).round() as usize;
        let hold = setup.q0.map(|q| ArmCommand {
            q,
            qd: SVector::zeros(),
            qdd: SVector::zeros(),
        });
        for k in 0..steps {
            let t = (k as f64 - steps as f64) * setup.dt;
            self.advance([&hold[0], &hold[1]], t, setup.dt).map_err(|e| match e {
                SimError::Diverged { time_s, cause } => SimError::Diverged {
                    time_s,
                    cause: format!("while settling at rest before t = 0, {cause}"),
                },
                other => other,
            })?;
            let drop = (self.sensing.payload_pose.translation.vector - setup.payload_start.translation.vector).norm();
            if drop > crate::runner::MAX_PAYLOAD_DEVIATION_M {
                let sat = self.sensing.torque_saturated[0] + self.sensing.torque_saturated[1];
                return Err(SimError::Diverged {
                    time_s: t + setup.dt,
                    cause: format!(
                        "while settling at rest before t = 0, the payload moved {drop:.3} m with {sat} joint(s) at their torque limit: the arms cannot hold it"
                    ),
                });
            }
        }
        Ok(())
    }

    /// Gravity compensation of the arm plus its share of the payload's required wrench, from
    /// the commanded joint motion.
    fn feedforward(&mut self, commands: [&ArmCommand<DOF>; 2]) -> Result<[SVector<f64, DOF>; 2], SimError> {
        let g = self.settings.gravity;
        let err = |e: bimanual_kinematics::KinematicsError| SimError::Setup(e.to_string());
        // The payload motion the commanded hands imply (averaged over the two arms).
        let mut hands = [Pose::identity(); 2];
        let (mut a_sum, mut w_sum, mut al_sum, mut payload_pose) =
            (Vector3::zeros(), Vector3::zeros(), Vector3::zeros(), Pose::identity());
        for i in 0..2 {
            let c = commands[i];
            let mut j = SMatrix::<f64, 6, DOF>::zeros();
            let tool = self.arms[i]
                .chain
                .jacobian_into(c.q.as_slice(), JacobianFrame::Base, &mut j)
                .map_err(err)?;
            let (bias, _) = self.arms[i]
                .chain
                .bias_acceleration(c.q.as_slice(), c.qd.as_slice())
                .map_err(err)?;
            let twist = j * c.qd;
            let acc = j * c.qdd + bias;
            let p = tool * self.grasp[i].inverse();
            let r = p.translation.vector - tool.translation.vector;
            let w = Vector3::new(twist[3], twist[4], twist[5]);
            let al = Vector3::new(acc[3], acc[4], acc[5]);
            let a = Vector3::new(acc[0], acc[1], acc[2]) + al.cross(&r) + w.cross(&w.cross(&r));
            a_sum += a * 0.5;
            w_sum += w * 0.5;
            al_sum += al * 0.5;
            hands[i] = tool;
            if i == 0 {
                payload_pose = p;
            }
        }
        let rot = payload_pose.rotation.matrix();
        let inertia: Matrix3<f64> = rot * self.payload_props.inertia_kg_m2 * rot.transpose();
        let required = required_payload_wrench(self.payload_props.mass_kg, &inertia, &a_sum, &w_sum, &al_sum, &g);
        let shares = self.geometry.share(&payload_pose, &required);
        let mut out = [SVector::<f64, DOF>::zeros(); 2];
        for i in 0..2 {
            let c = commands[i];
            let arm = &mut self.arms[i];
            arm.chain
                .inverse_dynamics(
                    c.q.as_slice(),
                    c.qd.as_slice(),
                    c.qdd.as_slice(),
                    &g,
                    Some(&shares[i]),
                    &mut arm.work,
                    out[i].as_mut_slice(),
                )
                .map_err(err)?;
        }
        Ok(out)
    }

    fn step_once(&mut self) {
        self.pipeline.step(
            self.gravity,
            &self.params,
            &mut self.islands,
            &mut self.broad_phase,
            &mut self.narrow_phase,
            &mut self.bodies,
            &mut self.colliders,
            &mut self.impulse_joints,
            &mut self.multibody_joints,
            &mut self.soft_bodies,
            &mut self.ccd,
            &(),
            &(),
        );
    }

    /// The substep length the weld impulses are accumulated over (s).
    fn substep_s(&self) -> f64 {
        self.params.dt / self.params.num_solver_iterations as f64
    }

    fn read_sensing(
        &mut self,
        control_dt: Option<f64>,
        applied: &[SVector<f64, DOF>; 2],
        saturated: [usize; 2],
    ) -> Sensing {
        let h = self.substep_s();
        let payload_pose = from_rapier(self.bodies[self.payload].position());
        let mut s = Sensing {
            payload_pose,
            joint_torque: *applied,
            torque_saturated: saturated,
            ..Default::default()
        };
        let g = self.settings.gravity;
        for i in 0..2 {
            let arm = &mut self.arms[i];
            let link7 = &self.bodies[arm.bodies[DOF - 1]];
            let link7_pose = from_rapier(link7.position());
            let tool = link7_pose * arm.link7_from_tool;
            let sensor = link7_pose * arm.link7_from_sensor;
            // Weld: wrench on link 7 (body 1) from the payload, tool axes, at the tool point.
            let (wrench_on_hand, weld_error) = match self.impulse_joints.get(arm.weld) {
                Some(j) => {
                    let imp = j.impulses;
                    let local = Vector6::new(
                        imp[0] / h,
                        imp[1] / h,
                        imp[2] / h,
                        0.5 * imp[3] / h,
                        0.5 * imp[4] / h,
                        0.5 * imp[5] / h,
                    );
                    let frame2 = payload_pose * self.grasp[i];
                    let dp = (frame2.translation.vector - tool.translation.vector).norm();
                    let da = so3_log(&(frame2.rotation * tool.rotation.inverse())).norm();
                    (rotate(&local, &tool.rotation), (dp, da))
                }
                None => (Vector6::zeros(), (f64::INFINITY, f64::INFINITY)),
            };
            s.weld_error[i] = weld_error;
            s.on_payload[i] = -wrench_on_hand;
            // Newton-Euler of the hand beyond the sensor: arm-on-hand = m a − payload-on-hand − weight.
            let hand_com = sensor * nalgebra::Point3::from(arm.hand.com);
            let r_s = sensor.rotation.matrix();
            let hand_inertia = r_s * arm.hand.inertia * r_s.transpose();
            let w = v3(link7.angvel());
            let v_com = v3(link7.linvel()) + w.cross(&(hand_com.coords - v3(link7.center_of_mass())));
            let (a, alpha) = match (control_dt, arm.hand_velocity) {
                (Some(dt), Some((v0, w0))) => ((v_com - v0) / dt, (w - w0) / dt),
                _ => (Vector3::zeros(), Vector3::zeros()),
            };
            arm.hand_velocity = Some((v_com, w));
            // Rate of change of the hand's momentum about its centre of mass.
            let inertial = {
                let f = a * arm.hand.mass;
                let m = hand_inertia * alpha + w.cross(&(hand_inertia * w));
                Vector6::new(f.x, f.y, f.z, m.x, m.y, m.z)
            };
            let weight = {
                let f = g * arm.hand.mass;
                Vector6::new(f.x, f.y, f.z, 0.0, 0.0, 0.0)
            };
            let s_pt = sensor.translation.vector;
            let in_torso = transport(&inertial, &hand_com.coords, &s_pt)
                - transport(&wrench_on_hand, &tool.translation.vector, &s_pt)
                - transport(&weight, &hand_com.coords, &s_pt);
            s.wrist[i] = WristWrench {
                in_torso,
                in_sensor: rotate(&in_torso, &sensor.rotation.inverse()),
            };
        }
        s
    }
}

fn read_joints(set: &rp::MultibodyJointSet, arm: &Arm) -> JointState<DOF> {
    let mut st = JointState::<DOF> {
        q: SVector::zeros(),
        qd: SVector::zeros(),
    };
    if let Some((mb, _)) = set.get(arm.first_joint) {
        for j in 0..DOF {
            if let Some(link) = mb.link(arm.link_ids[j]) {
                st.q[j] = link.joint().coords()[3];
                st.qd[j] = mb.joint_velocity(link)[0];
            }
        }
    } else {
        st.q.fill(f64::NAN);
    }
    st
}

impl Engine for RapierEngine {
    fn name(&self) -> &'static str {
        "rapier"
    }

    fn joint_states(&self) -> [JointState<DOF>; 2] {
        [self.arms[0].state, self.arms[1].state]
    }

    fn advance(&mut self, commands: [&ArmCommand<DOF>; 2], t: f64, dt: f64) -> Result<(), SimError> {
        let ff = if self.settings.feedforward {
            self.feedforward(commands)?
        } else {
            [SVector::zeros(); 2]
        };
        let (k, d) = (self.settings.stiffness, self.settings.damping);
        let mut applied = [SVector::<f64, DOF>::zeros(); 2];
        let mut saturated = [0usize; 2];
        // Per joint: implicit spring to q*, implicit damping, explicit d·q̇* + τ_ff; a joint whose
        // PD torque would exceed its effort limit gets the limit, applied explicitly.
        let mut explicit = [SVector::<f64, DOF>::zeros(); 2];
        let mut stiff = [[0.0; DOF]; 2];
        for i in 0..2 {
            let arm = &self.arms[i];
            let c = commands[i];
            for j in 0..DOF {
                let tau = k[j] * (c.q[j] - arm.state.q[j]) + d[j] * (c.qd[j] - arm.state.qd[j]) + ff[i][j];
                if tau.abs() > arm.effort[j] {
                    explicit[i][j] = tau.clamp(-arm.effort[j], arm.effort[j]);
                    saturated[i] += 1;
                } else {
                    explicit[i][j] = d[j] * c.qd[j] + ff[i][j];
                    stiff[i][j] = 1.0;
                }
            }
        }
        for sub in 0..self.steps_per_control {
            let frac = (sub + 1) as f64 / self.steps_per_control as f64;
            for i in 0..2 {
                let c = commands[i];
                let arm = &self.arms[i];
                let target = arm.previous_target + (c.q - arm.previous_target) * frac;
                let (mb, _) = self
                    .multibody_joints
                    .get_mut(arm.first_joint)
                    .ok_or_else(|| SimError::Diverged {
                        time_s: t,
                        cause: "a multibody vanished from the world".into(),
                    })?;
                for j in 0..DOF {
                    if let Some(link) = mb.link_mut(arm.link_ids[j]) {
                        link.joint.set_spring(3, k[j] * stiff[i][j], target[j]);
                    }
                    mb.damping_mut()[arm.dofs[j]] = d[j] * stiff[i][j];
                }
                // Equal and opposite torques about the joint axis on its two bodies (torques are
                // cleared after every physics step).
                for j in 0..DOF {
                    let parent = &self.bodies[arm.parents[j]];
                    let torque = *parent.rotation() * rv(&(arm.axis_in_parent[j] * explicit[i][j]));
                    let fixed = parent.is_fixed();
                    self.bodies[arm.bodies[j]].add_torque(torque, true);
                    if !fixed {
                        self.bodies[arm.parents[j]].add_torque(-torque, true);
                    }
                }
            }
            self.step_once();
            for i in 0..2 {
                for j in 0..DOF {
                    self.bodies[self.arms[i].bodies[j]].reset_torques(false);
                }
            }
        }
        for i in 0..2 {
            let arm = &mut self.arms[i];
            arm.state = read_joints(&self.multibody_joints, arm);
            arm.previous_target = commands[i].q;
            let c = commands[i];
            for j in 0..DOF {
                applied[i][j] =
                    stiff[i][j] * (k[j] * (c.q[j] - arm.state.q[j]) - d[j] * arm.state.qd[j]) + explicit[i][j];
            }
        }
        self.sensing = self.read_sensing(Some(dt), &applied, saturated);
        self.sensing.joint_feedforward = ff;
        self.check(t + dt)
    }

    fn sensing(&self) -> Option<Sensing> {
        Some(self.sensing)
    }
}

impl RapierEngine {
    /// Stops a run that has left physical sense, naming the time and the cause.
    fn check(&self, t: f64) -> Result<(), SimError> {
        for (i, arm) in self.arms.iter().enumerate() {
            let side = crate::runner::arm_label(i);
            if let Some(j) = arm
                .state
                .q
                .iter()
                .chain(arm.state.qd.iter())
                .position(|v| !v.is_finite())
            {
                return Err(SimError::Diverged {
                    time_s: t,
                    cause: format!("the {side} arm's joint {} state became NaN or infinite", j % DOF + 1),
                });
            }
            let (dp, da) = self.sensing.weld_error[i];
            if !(dp <= self.settings.max_weld_error.0 && da <= self.settings.max_weld_error.1) {
                let sat = self.sensing.torque_saturated[i];
                let why = if sat > 0 {
                    format!(" with {sat} joint(s) at their torque limit")
                } else {
                    String::new()
                };
                return Err(SimError::Diverged {
                    time_s: t,
                    cause: format!(
                        "the {side} hand lost the payload{why}: its weld is open by {dp:.4} m and {da:.4} rad (limits {} m, {} rad)",
                        self.settings.max_weld_error.0, self.settings.max_weld_error.1
                    ),
                });
            }
            for j in 0..DOF {
                let limit = arm.chain.joints()[j].velocity_limit;
                if arm.state.qd[j].abs() > 10.0 * limit {
                    return Err(SimError::Diverged {
                        time_s: t,
                        cause: format!(
                            "the {side} arm's joint {} spins at {:.1} rad/s, ten times its limit",
                            j + 1,
                            arm.state.qd[j]
                        ),
                    });
                }
            }
        }
        let p = self.sensing.payload_pose.translation.vector;
        if !p.iter().all(|v| v.is_finite()) {
            return Err(SimError::Diverged {
                time_s: t,
                cause: "the payload pose became NaN".into(),
            });
        }
        Ok(())
    }
}
