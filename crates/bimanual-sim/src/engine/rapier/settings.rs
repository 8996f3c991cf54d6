//! Physics settings: rates, solver effort, joint PD gains, and the bounds that keep one control
//! period affordable.

use nalgebra::Vector3;
use rapier3d_f64::prelude as rp;

use crate::engine::DOF;
use crate::error::SimError;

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
    pub joint_stiffness_nm_per_rad: [f64; DOF],
    pub joint_damping_nms_per_rad: [f64; DOF],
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
            joint_stiffness_nm_per_rad: s.joint_stiffness_nm_per_rad.unwrap_or(d.joint_stiffness_nm_per_rad),
            joint_damping_nms_per_rad: s.joint_damping_nms_per_rad.unwrap_or(d.joint_damping_nms_per_rad),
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
            joint_stiffness_nm_per_rad: [20000.0, 20000.0, 20000.0, 10000.0, 3000.0, 3000.0, 3000.0],
            joint_damping_nms_per_rad: [400.0, 400.0, 400.0, 200.0, 40.0, 40.0, 40.0],
            feedforward: true,
            single_multibody: false,
            gravity: Vector3::new(0.0, 0.0, -9.81),
            max_weld_error: (0.01, 0.05),
            settle_s: 0.2,
            effort_scale: 1.0,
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
    let params = rp::IntegrationParameters {
        dt: 1.0 / physics_rate,
        num_solver_iterations: settings.substeps,
        num_internal_pgs_iterations: settings.pgs_iterations,
        ..Default::default()
    };
    Ok((params, steps_per_control))
}
