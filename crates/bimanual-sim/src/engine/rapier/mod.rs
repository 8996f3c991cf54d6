//! The Rapier (rapier3d-f64) engine: both arms as reduced-coordinate multibodies on the fixed
//! torso, the payload a link of the first arm's multibody fixed to its hand and welded to the
//! other hand (one loop closure), joint PD actuators with optional feed-forward, and wrist
//! force/torque sensing from the weld impulse and the payload's Newton–Euler.
//!
//! Facts this module relies on (checked by `tests/physics.rs`; see `docs/physics.md`):
//! - The welded hand's wrench is the weld's; the carrying hand's is what the payload's momentum
//!   change over the control period needs beyond it, gravity and the external load.
//! - A weld's `impulses` are the whole physics step's, summed over its substeps (our patch of
//!   Rapier, `third_party/PATCHES.md`): force λ_lin, moment ½ λ_ang, in frame 1's axes, acting
//!   on body 1 (the arm) at frame 1's origin (the tool point). The rows of each substep are
//!   built at the substep's start, so the sum is expressed with frame 1 where it was on average
//!   over those instants; the sensing adds the steps of a control period in torso axes and
//!   divides by the period.
//! - The joint PD is realised by Rapier's implicit joint spring (`set_spring`) and damping
//!   (`damping_mut`), which hold their law exactly; motor rows coupled with the welds did not.
//!   The velocity feed-forward d·q̇* and the torque feed-forward are applied as equal and opposite
//!   torques on the joint's two bodies.
//!
//! - [`settings`]: physics settings and their bounds.
//! - `world`: building the world at the initial posture; stepping it.
//! - `settle`: the hold at rest before t = 0.
//! - `actuation`: joint PD, feed-forward, effort limits.
//! - `sensing`: weld impulses, weld error, wrist sensors.
//!
//! The failure checks are [`crate::engine::checks`]; the rigid-body mechanics (feed-forward,
//! the wrist sensor model) are [`bimanual_kinematics::mechanics`].

use bimanual_kinematics::Chain;
use bimanual_kinematics::arm_control::CommandView;
use bimanual_kinematics::chain::Inertial;
use bimanual_kinematics::coordination::JointState;
use bimanual_kinematics::dynamics::DynamicsWork;
use bimanual_kinematics::se3::{Pose, pose, rot_y};
use bimanual_kinematics::wrench::GraspGeometry;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3, Vector6};
use rapier3d_f64::prelude as rp;

use crate::engine::{Engine, Sensing, checks};
use crate::error::SimError;
use crate::scenario::Payload;
use crate::setup::Setup;

mod actuation;
mod sensing;
pub mod settings;
mod settle;
mod world;

pub use settings::{
    JointGains, MAX_PGS_ITERATIONS, MAX_PHYSICS_STEPS_PER_CONTROL, MAX_SOLVER_PASSES_PER_CONTROL, MAX_SUBSTEPS,
    PhysicsSettings, default_joint_gains,
};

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

/// The arm whose multibody carries the payload as a link; the other arm's hand closes the loop
/// with a weld.
const CARRIER: usize = 0;

/// One arm in the world; every per-joint vector has the arm's joint count, sized once when the
/// world is built.
struct Arm {
    /// The arm's name.
    name: String,
    chain: Chain,
    bodies: Vec<rp::RigidBodyHandle>,
    parents: Vec<rp::RigidBodyHandle>,
    first_joint: rp::MultibodyJointHandle,
    /// Link ids in the multibody and the joints' indices in its generalized vectors.
    link_ids: Vec<usize>,
    dofs: Vec<usize>,
    /// The weld that closes the loop at this hand; None for the arm that carries the payload
    /// as a link of its multibody.
    weld: Option<rp::ImpulseJointHandle>,
    /// The weld's impulse on the last link over the current control period, torso axes: force
    /// (N·s) and moment about the torso origin (N·m·s).
    weld_impulse: [Vector3<f64>; 2],
    last_link_from_tool: Pose,
    last_link_from_sensor: Pose,
    /// Name of the wrist sensor's frame (a URDF link), the frame of the sensor-axes wrench.
    sensor_frame: String,
    /// Hand beyond the sensor, in the sensor frame.
    hand: Inertial,
    effort: Vec<f64>,
    /// Joint PD gains (N·m/rad, N·m·s/rad).
    stiffness: Vec<f64>,
    damping: Vec<f64>,
    /// Joint axes in the parent body frames (unit).
    axis_in_parent: Vec<Vector3<f64>>,
    state: JointState,
    previous_target: Vec<f64>,
    hand_velocity: Option<(Vector3<f64>, Vector3<f64>)>,
    work: DynamicsWork,
    /// Per control period: explicit torque (N·m) and whether the joint's spring is on (1 or 0).
    explicit: Vec<f64>,
    stiff: Vec<f64>,
}

impl Arm {
    fn dof(&self) -> usize {
        self.bodies.len()
    }

    /// The body of the last link, which carries the hand and the weld.
    fn last_body(&self) -> rp::RigidBodyHandle {
        self.bodies[self.bodies.len() - 1]
    }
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
    /// The payload: a link of arm [`CARRIER`]'s multibody, welded to the other hand.
    payload: rp::RigidBodyHandle,
    payload_props: Payload,
    /// The extra wrench on the payload, `[f; τ]` at its centre, torso axes (N, N·m).
    payload_external: Vector6<f64>,
    /// The payload's momentum at the start of the control period (see `sensing`).
    payload_start_momentum: Option<[Vector3<f64>; 2]>,
    /// `payload_from_hand` where the welds hold the payload: the grasp plus any
    /// `grasp_offset_m` (what the sensing reads).
    grasp: [Pose; 2],
    /// `payload_from_hand` the controller assumes, and its load-sharing geometry (what the
    /// feed-forward uses).
    model_grasp: [Pose; 2],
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
        let urdf = robot
            .urdf_model()
            .ok_or_else(|| SimError::Setup("the Rapier engine needs a robot loaded from URDF".into()))?;
        RapierEngine::new(setup, urdf, settings)
    }

    /// An extra wrench on the payload, `[f; τ]` (N, N·m) at its centre, torso axes, kept until
    /// changed (a disturbance, or a known load for checking the sensors).
    pub fn set_payload_external_wrench(&mut self, w: &Vector6<f64>) {
        self.payload_external = *w;
        let b = &mut self.bodies[self.payload];
        b.reset_forces(true);
        b.reset_torques(true);
        b.add_force(rv(&Vector3::new(w[0], w[1], w[2])), true);
        b.add_torque(rv(&Vector3::new(w[3], w[4], w[5])), true);
    }

    /// The joint PD stiffness (N·m/rad) and damping (N·m·s/rad) of arm `arm`.
    pub fn joint_gains(&self, arm: usize) -> crate::physics::JointGains {
        (self.arms[arm].stiffness.clone(), self.arms[arm].damping.clone())
    }

    /// The wrist sensor frames of the two arms: the URDF links whose axes and origin the
    /// sensor-frame wrenches use.
    pub fn sensor_frames(&self) -> [String; 2] {
        std::array::from_fn(|a| self.arms[a].sensor_frame.clone())
    }

    /// Poses of the arm's link bodies in the root frame, as Rapier holds them.
    pub fn link_poses(&self, arm: usize) -> Vec<Pose> {
        self.arms[arm]
            .bodies
            .iter()
            .map(|b| from_rapier(self.bodies[*b].position()))
            .collect()
    }
}

impl Engine for RapierEngine {
    fn name(&self) -> &'static str {
        "rapier"
    }

    fn joint_states(&self) -> [&JointState; 2] {
        [&self.arms[0].state, &self.arms[1].state]
    }

    fn advance(&mut self, commands: [CommandView<'_>; 2], t: f64, dt: f64) -> Result<(), SimError> {
        let saturated = self.actuate(commands, t)?;
        self.read_sensing(Some(dt), saturated);
        self.check(t + dt)
    }

    fn sensing(&self) -> Option<&Sensing> {
        Some(&self.sensing)
    }
}

impl RapierEngine {
    /// Stops a run that has left physical sense, naming the time and the cause.
    fn check(&self, t: f64) -> Result<(), SimError> {
        for (i, arm) in self.arms.iter().enumerate() {
            checks::joint_state_finite(t, &arm.name, &arm.state)?;
            let saturated = self.sensing.torque_saturated[i];
            let carrier = arm.weld.is_some().then(|| self.arms[CARRIER].name.as_str());
            checks::weld_closed(
                t,
                &arm.name,
                self.sensing.weld_error[i],
                self.settings.max_weld_error,
                saturated,
                carrier,
            )?;
            checks::joint_speeds_bounded(t, &arm.name, &arm.state, &arm.chain, saturated)?;
        }
        checks::payload_finite(t, &self.sensing.payload_pose)
    }
}
