//! Physics settings: rates, solver effort, joint PD gains, and the bounds that keep one control
//! period affordable.

use nalgebra::Vector3;
use rapier3d_f64::prelude as rp;

use bimanual_kinematics::Chain;

use crate::error::SimError;

/// Most substeps per physics step; this and the three bounds below are the upper bounds of the
/// physics settings (see [`RapierEngine::new`](super::RapierEngine::new)).
pub const MAX_SUBSTEPS: usize = 100;
/// Most PGS iterations per substep, and most stabilization iterations.
pub const MAX_PGS_ITERATIONS: usize = 1000;
/// Most physics steps per control period (physics rate / control rate).
pub const MAX_PHYSICS_STEPS_PER_CONTROL: usize = 100;
/// Most solver passes per control period: physics steps × substeps × (PGS + stabilization
/// iterations).
pub const MAX_SOLVER_PASSES_PER_CONTROL: usize = 10_000;

/// Physics settings; the defaults are chosen by measurement (`docs/physics.md`).
#[derive(Debug, Clone, PartialEq)]
pub struct PhysicsSettings {
    /// Physics steps per second; a whole multiple of the control rate (Hz).
    pub physics_rate_hz: Option<f64>,
    /// Rapier substeps per physics step (`num_solver_iterations`).
    pub substeps: usize,
    /// Solver passes per substep with the position-correcting bias
    /// (`num_internal_pgs_iterations`).
    pub pgs_iterations: usize,
    /// Solver passes per substep without the bias, after the positions are integrated
    /// (`num_internal_stabilization_iterations`): they leave the velocities satisfying the
    /// constraints without the correction's velocity.
    pub stabilization_iterations: usize,
    /// Joint PD stiffness (N·m/rad) and damping (N·m·s/rad), one entry per joint, the same for
    /// both arms; None: [`default_joint_gains`] for each arm.
    pub joint_stiffness_nm_per_rad: Option<Vec<f64>>,
    /// Joint PD damping (N·m·s/rad), one entry per joint, the same for both arms; None:
    /// [`default_joint_gains`] for each arm.
    pub joint_damping_nms_per_rad: Option<Vec<f64>>,
    /// The wrist sensor frame of the left-side and right-side arm (a link fixed to the arm's
    /// last moving link); None: `<arm>_ft_sensor` where the chain has it, else the tip link.
    pub sensor_frames: [Option<String>; 2],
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
    /// Take the arms' velocity-product terms (Coriolis, centrifugal and the links' gyroscopic
    /// terms) semi-implicitly as well as explicitly (Rapier's own default), instead of
    /// explicitly only as MuJoCo's `implicitfast` does (the default here: as accurate against
    /// the oracles, and 22 % cheaper per run; see `docs/physics.md`). Joint springs and
    /// damping are implicit either way.
    pub implicit_velocity_terms: bool,
    /// Solve the loop-closing weld's six rows together, exactly, in every solver pass (one 6×6
    /// factorisation per substep), instead of row by row by projected Gauss–Seidel: the weld
    /// then closes to rounding with one pass per substep, where Gauss–Seidel needs many. With
    /// it (the default) `pgs_iterations` beyond 1 only repeat the exact solve.
    pub direct_weld_solve: bool,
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
            joint_stiffness_nm_per_rad: s.joint_stiffness_nm_per_rad.clone(),
            joint_damping_nms_per_rad: s.joint_damping_nms_per_rad.clone(),
            gravity: s.gravity_m_s2.map_or(d.gravity, Vector3::from),
            effort_scale: s.effort_scale.unwrap_or(d.effort_scale),
            ..d
        }
    }

    /// The physics rate a run at `control_rate_hz` steps at (Hz): a whole number of physics
    /// steps per control period (see `integration`, which refuses a rate more than 1e-9 off
    /// one), so runs report the rate used rather than a near one they were given.
    pub fn physics_rate_hz_used(&self, control_rate_hz: f64) -> f64 {
        match self.physics_rate_hz {
            Some(r) => control_rate_hz * (r / control_rate_hz).round().max(1.0),
            None => control_rate_hz,
        }
    }
}

impl Default for PhysicsSettings {
    fn default() -> Self {
        PhysicsSettings {
            physics_rate_hz: None,
            substeps: 1,
            pgs_iterations: 1,
            stabilization_iterations: 1,
            joint_stiffness_nm_per_rad: None,
            joint_damping_nms_per_rad: None,
            sensor_frames: [None, None],
            feedforward: true,
            single_multibody: false,
            gravity: Vector3::new(0.0, 0.0, -9.81),
            max_weld_error: (0.01, 0.05),
            settle_s: 0.2,
            effort_scale: 1.0,
            implicit_velocity_terms: false,
            direct_weld_solve: true,
        }
    }
}

/// Rapier's integration parameters for `settings` at control period `dt`, and the physics steps
/// per control period; refuses settings that are inconsistent or too costly.
pub(super) fn integration(settings: &PhysicsSettings, dt: f64) -> Result<(rp::IntegrationParameters, usize), SimError> {
    let control_rate = 1.0 / dt;
    let physics_rate = settings.physics_rate_hz.unwrap_or(control_rate);
    let ratio = physics_rate / control_rate;
    let steps_per_control = ratio.round() as usize;
    if steps_per_control == 0 || (ratio - steps_per_control as f64).abs() > 1e-9 {
        return Err(SimError::Setup(format!(
            "physics_rate_hz ({physics_rate}) must be a whole multiple of the control rate ({control_rate} Hz): \
             change one (physics_rate_hz= or the scenario's [simulation] physics_rate_hz; control_rate_hz= or \
             its [control] control_rate_hz)"
        )));
    }
    if settings.substeps == 0 || settings.pgs_iterations == 0 {
        return Err(SimError::Setup("substeps and pgs_iterations must be at least 1".into()));
    }
    // Bounded so that no setting makes one control period (or the settle before t = 0,
    // which runs before Ctrl-C can be checked) take minutes.
    let passes_per_substep = settings
        .pgs_iterations
        .saturating_add(settings.stabilization_iterations);
    let solver_passes = steps_per_control
        .saturating_mul(settings.substeps)
        .saturating_mul(passes_per_substep);
    if settings.substeps > MAX_SUBSTEPS
        || settings.pgs_iterations > MAX_PGS_ITERATIONS
        || settings.stabilization_iterations > MAX_PGS_ITERATIONS
        || steps_per_control > MAX_PHYSICS_STEPS_PER_CONTROL
        || solver_passes > MAX_SOLVER_PASSES_PER_CONTROL
    {
        return Err(SimError::Setup(format!(
            "physics settings too costly: {steps_per_control} physics step(s) per control period × {} substep(s) × ({} PGS \
             + {} stabilization iteration(s)) = {solver_passes} solver passes; the limits are \
             {MAX_PHYSICS_STEPS_PER_CONTROL} steps, {MAX_SUBSTEPS} substeps, {MAX_PGS_ITERATIONS} iterations of each \
             kind and {MAX_SOLVER_PASSES_PER_CONTROL} passes",
            settings.substeps, settings.pgs_iterations, settings.stabilization_iterations
        )));
    }
    let params = rp::IntegrationParameters {
        dt: 1.0 / physics_rate,
        num_solver_iterations: settings.substeps,
        num_internal_pgs_iterations: settings.pgs_iterations,
        implicit_multibody_coriolis: settings.implicit_velocity_terms,
        implicit_multibody_gyroscopic: settings.implicit_velocity_terms,
        direct_multibody_joint_solve: settings.direct_weld_solve,
        // The world has no colliders (the payload is a link, the grasp a joint), so continuous
        // collision detection has nothing to sweep; off, it no longer walks every body after
        // each solve to flag the fast ones (1.7 % of a run's instructions).
        max_ccd_substeps: 0,
        num_internal_stabilization_iterations: settings.stabilization_iterations,
        ..Default::default()
    };
    Ok((params, steps_per_control))
}

/// Joint PD stiffness (N·m/rad) and damping (N·m·s/rad) of one arm, one entry per joint.
pub type JointGains = (Vec<f64>, Vec<f64>);

/// The built-in humanoid's joint PD gains, tuned by measurement (`docs/physics.md`): stiffness
/// (N·m/rad) and damping (N·m·s/rad) of joints 1..7.
pub const HUMANOID_JOINT_STIFFNESS_NM_PER_RAD: [f64; 7] = [20000.0, 20000.0, 20000.0, 10000.0, 3000.0, 3000.0, 3000.0];
/// The built-in humanoid's tuned joint PD damping (N·m·s/rad) of joints 1..7.
pub const HUMANOID_JOINT_DAMPING_NMS_PER_RAD: [f64; 7] = [400.0, 400.0, 400.0, 200.0, 40.0, 40.0, 40.0];

/// Stiffness per unit of effort limit (1/rad) and damping time (s) of the derived gains: a
/// joint reaches its effort limit at 1/60 rad (≈ 0.95°) of error, and the damping is 2 % of the
/// stiffness, the ratios the humanoid's tuned gains have on average.
const STIFFNESS_PER_EFFORT_PER_RAD: f64 = 60.0;
const DAMPING_TIME_S: f64 = 0.02;

/// Default joint PD gains of `chain`: the humanoid's tuned table for the built-in humanoid's arms
/// (recognised by their joint names and efforts), else derived from each joint's effort limit
/// (k = 60/rad · τ_max, d = 0.02 s · k). A joint without an effort limit gets the stiffest
/// finite gains of the arm.
pub fn default_joint_gains(chain: &Chain) -> JointGains {
    let humanoid_efforts = bimanual_humanoid::model::effort_limits();
    let is_humanoid = chain.dof() == 7
        && chain.joints().iter().enumerate().all(|(j, spec)| {
            spec.effort_limit_nm == humanoid_efforts[j]
                && (spec.name == format!("left_j{}", j + 1) || spec.name == format!("right_j{}", j + 1))
        });
    if is_humanoid {
        return (
            HUMANOID_JOINT_STIFFNESS_NM_PER_RAD.to_vec(),
            HUMANOID_JOINT_DAMPING_NMS_PER_RAD.to_vec(),
        );
    }
    let finite_max = chain
        .joints()
        .iter()
        .map(|j| j.effort_limit_nm)
        .filter(|e| e.is_finite())
        .fold(0.0, f64::max);
    let stiffness: Vec<f64> = chain
        .joints()
        .iter()
        .map(|j| {
            let effort = if j.effort_limit_nm.is_finite() {
                j.effort_limit_nm
            } else {
                finite_max
            };
            STIFFNESS_PER_EFFORT_PER_RAD * effort
        })
        .collect();
    let damping = stiffness.iter().map(|k| DAMPING_TIME_S * k).collect();
    (stiffness, damping)
}

/// The joint PD gains arm `arm` (named `name`, of the two arms' `dofs`) gets: the settings' if
/// given, else the arm's defaults. Given gains are one per joint of both arms (arm 0 first), or,
/// when both arms have the same joint count, one arm's worth that both get; finite and not
/// negative.
pub(super) fn joint_gains(
    settings: &PhysicsSettings,
    chain: &Chain,
    name: &str,
    arm: usize,
    dofs: [usize; 2],
) -> Result<(Vec<f64>, Vec<f64>), SimError> {
    let (default_k, default_d) = default_joint_gains(chain);
    let pick = |given: &Option<Vec<f64>>, default: Vec<f64>, key: &str| -> Result<Vec<f64>, SimError> {
        let Some(v) = given else { return Ok(default) };
        let mine = if v.len() == dofs[0] + dofs[1] {
            let start = if arm == 0 { 0 } else { dofs[0] };
            &v[start..start + dofs[arm]]
        } else if dofs[0] == dofs[1] && v.len() == dofs[arm] {
            &v[..]
        } else {
            let alike = match dofs[0] == dofs[1] {
                true => format!("{} (both arms alike) or ", dofs[0]),
                false => String::new(),
            };
            return Err(SimError::Setup(format!(
                "{key}: the arms have {} and {} joints: expected {alike}{} values (arm 0 first), got {}",
                dofs[0],
                dofs[1],
                dofs[0] + dofs[1],
                v.len()
            )));
        };
        if let Some(bad) = mine.iter().find(|x| !(x.is_finite() && **x >= 0.0)) {
            return Err(SimError::Setup(format!(
                "{key}: gains must be finite and not negative, got {bad} for arm {name:?}"
            )));
        }
        Ok(mine.to_vec())
    };
    if default_k.iter().all(|k| *k == 0.0) && settings.joint_stiffness_nm_per_rad.is_none() {
        return Err(SimError::Setup(format!(
            "arm {name:?}: no joint has an effort limit to derive PD gains from; set joint_stiffness_nm_per_rad and joint_damping_nms_per_rad"
        )));
    }
    Ok((
        pick(
            &settings.joint_stiffness_nm_per_rad,
            default_k,
            "joint_stiffness_nm_per_rad",
        )?,
        pick(
            &settings.joint_damping_nms_per_rad,
            default_d,
            "joint_damping_nms_per_rad",
        )?,
    ))
}
