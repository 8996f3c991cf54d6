//! From a robot, a scenario and the user's choices to a runner ready to advance: the one place
//! that picks the engine, merges physics overrides and opens the log, used alike by the Python
//! bindings, the benches, the examples and the tests.

use std::fmt;
use std::str::FromStr;

use bimanual_kinematics::Robot;

use crate::engine::{Engine, KinematicEngine};
use crate::error::SimError;
use crate::log::{LogContext, LogOptions, PhysicsLog, RunLog};
use crate::physics::{PhysicsSettings, RapierEngine};
use crate::runner::Runner;
use crate::scenario::Scenario;
use crate::setup::{RunOptions, Setup};

/// Fastest physics rate of the Rapier engine (Hz).
pub const MAX_PHYSICS_RATE_HZ: f64 = 100_000.0;

/// Which plant the controllers drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EngineKind {
    /// The joints do exactly what is commanded.
    Kinematic,
    /// A rapier3d-f64 multibody co-simulation with the payload held rigidly by both hands (a
    /// link of the first arm, welded to the second hand).
    Rapier,
}

impl EngineKind {
    /// The engine's name as the CLI and logs spell it: `"kinematic"` or `"rapier"`.
    pub fn name(self) -> &'static str {
        match self {
            EngineKind::Kinematic => "kinematic",
            EngineKind::Rapier => "rapier",
        }
    }
}

impl fmt::Display for EngineKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for EngineKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "kinematic" => Ok(EngineKind::Kinematic),
            "rapier" => Ok(EngineKind::Rapier),
            other => Err(format!("expected \"kinematic\" or \"rapier\", got {other:?}")),
        }
    }
}

/// Physics settings a run overrides on top of the scenario's `[simulation]` table.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PhysicsOverrides {
    /// Turns the feed-forward (gravity compensation and load sharing) on or off.
    pub feedforward: Option<bool>,
    /// Physics steps per second (Hz), a whole multiple of the control rate.
    pub physics_rate_hz: Option<f64>,
    /// Rapier substeps per physics step.
    pub substeps: Option<usize>,
    /// Solver passes per substep (`PhysicsSettings::pgs_iterations`).
    pub pgs_iterations: Option<usize>,
    /// Gravitational acceleration in the root frame (m/s²).
    pub gravity_m_s2: Option<[f64; 3]>,
    /// Multiplies the URDF effort limits.
    pub effort_scale: Option<f64>,
    /// Joint PD gains, one per joint (both arms).
    pub joint_stiffness_nm_per_rad: Option<Vec<f64>>,
    /// Joint PD damping (N·m·s/rad), one per joint, the same for both arms.
    pub joint_damping_nms_per_rad: Option<Vec<f64>>,
}

impl PhysicsOverrides {
    /// Names of the overrides that are set.
    fn given(&self) -> impl Iterator<Item = &'static str> {
        [
            ("feedforward", self.feedforward.is_some()),
            ("physics_rate_hz", self.physics_rate_hz.is_some()),
            ("substeps", self.substeps.is_some()),
            ("pgs_iterations", self.pgs_iterations.is_some()),
            ("gravity_m_s2", self.gravity_m_s2.is_some()),
            ("effort_scale", self.effort_scale.is_some()),
            ("joint_stiffness_nm_per_rad", self.joint_stiffness_nm_per_rad.is_some()),
            ("joint_damping_nms_per_rad", self.joint_damping_nms_per_rad.is_some()),
        ]
        .into_iter()
        .filter_map(|(name, set)| set.then_some(name))
    }

    fn apply(&self, p: &mut PhysicsSettings) {
        if let Some(f) = self.feedforward {
            p.feedforward = f;
        }
        if self.physics_rate_hz.is_some() {
            p.physics_rate_hz = self.physics_rate_hz;
        }
        if let Some(n) = self.substeps {
            p.substeps = n;
        }
        if let Some(n) = self.pgs_iterations {
            p.pgs_iterations = n;
        }
        if let Some(g) = self.gravity_m_s2 {
            p.gravity = g.into();
        }
        if let Some(x) = self.effort_scale {
            p.effort_scale = x;
        }
        if self.joint_stiffness_nm_per_rad.is_some() {
            p.joint_stiffness_nm_per_rad
                .clone_from(&self.joint_stiffness_nm_per_rad);
        }
        if self.joint_damping_nms_per_rad.is_some() {
            p.joint_damping_nms_per_rad.clone_from(&self.joint_damping_nms_per_rad);
        }
    }
}

/// Everything a user chooses for one run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunConfig {
    /// The per-run choices on top of the scenario (level, rate, health, record, arms).
    pub options: RunOptions,
    /// Which plant the controllers drive.
    pub engine: EngineKind,
    /// Physics settings that override the scenario's `[simulation]` table (Rapier only: setting
    /// any with the kinematic engine is an error).
    pub physics: PhysicsOverrides,
    /// Where and how to log the run (None: no log).
    pub log: Option<LogOptions>,
}

impl RunConfig {
    /// `options` on `engine`, with no physics overrides and no log.
    pub fn new(options: RunOptions, engine: EngineKind) -> Self {
        RunConfig {
            options,
            engine,
            physics: PhysicsOverrides::default(),
            log: None,
        }
    }
}

/// Fraction of a joint's effort limit that holding the start pose may take before a run says so.
pub const EFFORT_WARNING_FRACTION: f64 = 0.9;

/// The static joint torques holding the start pose with the payload shared between the hands
/// (gravity compensation plus load sharing, the feed-forward at rest), against each joint's
/// effort limit times `effort_scale`: a joint beyond its limit is an error, one beyond
/// [`EFFORT_WARNING_FRACTION`] of it a warning (returned).
pub fn check_static_efforts(setup: &Setup, physics: &PhysicsSettings) -> Result<Vec<String>, SimError> {
    use bimanual_kinematics::arm_control::CommandView;
    use bimanual_kinematics::dynamics::DynamicsWork;
    let zeros = setup.q0.each_ref().map(|q| vec![0.0; q.len()]);
    let hold = [0, 1].map(|i| CommandView {
        q: &setup.q0[i],
        qd: &zeros[i],
        qdd: &zeros[i],
    });
    let mut tau = setup.q0.each_ref().map(|q| vec![0.0; q.len()]);
    let [w0, w1] = &mut setup.chains.each_ref().map(|c| DynamicsWork::new(c.dof()));
    let [t0, t1] = &mut tau;
    bimanual_kinematics::mechanics::feedforward_torques(
        [(&setup.chains[0], w0), (&setup.chains[1], w1)],
        &setup.grasp.payload_from_hand,
        &bimanual_kinematics::wrench::GraspGeometry::new(&setup.grasp.payload_from_hand),
        setup.scenario.payload.mass_kg,
        &setup.scenario.payload.inertia_kg_m2,
        hold,
        &physics.gravity,
        [t0.as_mut_slice(), t1.as_mut_slice()],
    )?;
    let mut warnings = Vec::new();
    for (i, chain) in setup.chains.iter().enumerate() {
        for (spec, t) in chain.joints().iter().zip(&tau[i]) {
            let limit = spec.effort_limit_nm * physics.effort_scale;
            let share = t.abs() / limit;
            let what = format!(
                "arm {:?} joint {:?} needs {} N·m to hold the payload at the start pose",
                setup.arm_names[i],
                spec.name,
                crate::error::number_to(t.abs(), 1)
            );
            if share > 1.0 {
                return Err(SimError::Infeasible(format!(
                    "{what}, beyond its effort limit of {} N·m{}: the arms cannot hold it",
                    crate::error::number_to(limit, 1),
                    if physics.effort_scale != 1.0 {
                        " (after effort_scale)"
                    } else {
                        ""
                    }
                )));
            }
            if share > EFFORT_WARNING_FRACTION {
                warnings.push(format!(
                    "{what}: {:.0} % of its {limit:.1} N·m limit, little left for the motion",
                    100.0 * share
                ));
            }
        }
    }
    Ok(warnings)
}

/// A runner and the physics settings it uses (None for the kinematic engine).
pub struct Built {
    /// The runner, ready to advance from t = 0.
    pub runner: Runner,
    /// The physics settings after the overrides (None for the kinematic engine).
    pub physics: Option<PhysicsSettings>,
    /// The joint PD stiffness (N·m/rad) and damping (N·m·s/rad) each arm got (physics only).
    pub joint_gains: Option<[crate::physics::JointGains; 2]>,
    /// Each arm's wrist sensor frame, the frame its wrench readings are in (physics only).
    pub sensor_frames: Option<[String; 2]>,
    /// What the user should know before the run (e.g. a joint near its effort limit at rest).
    pub warnings: Vec<String>,
}

/// The robot a scenario runs on when the caller gives none: the one its `[robot]` table names,
/// else the built-in humanoid.
pub fn scenario_robot(scenario: &Scenario) -> Result<Robot, SimError> {
    match &scenario.robot {
        Some(spec) => spec.load(&scenario.name),
        None => bimanual_humanoid::robot().map_err(SimError::from),
    }
}

/// Builds the run: setup (every scenario and option check), engine, log, runner. The log is
/// opened last, so a run that cannot start writes no file.
pub fn build(robot: &Robot, scenario: &Scenario, config: &RunConfig) -> Result<Built, SimError> {
    let setup = Setup::new(robot, scenario, &config.options)?;
    let mut joint_gains = None;
    let mut sensor_frames = None;
    let mut warnings = Vec::new();
    let (engine, physics): (Box<dyn Engine>, Option<PhysicsSettings>) = match config.engine {
        EngineKind::Kinematic => {
            if let Some(name) = config.physics.given().next() {
                return Err(SimError::Setup(format!(
                    "{name}: only applies to engine=\"rapier\"; the kinematic engine has no dynamics"
                )));
            }
            // A misplaced grasp is physics: the kinematic engine has no payload body to hold
            // off the controller's grasp, so it would run as if the offset were zero.
            for (side, offset) in ["left", "right"].iter().zip(&scenario.grasp_offset_m) {
                if offset.norm() > 0.0 {
                    return Err(SimError::Setup(format!(
                        "simulation.grasp_offset_{side}_mm: only applies to engine=\"rapier\"; the kinematic engine has no payload body"
                    )));
                }
            }
            (Box::new(KinematicEngine::new([&setup.q0[0], &setup.q0[1]])), None)
        }
        EngineKind::Rapier => {
            let mut p = PhysicsSettings::for_scenario(scenario);
            config.physics.apply(&mut p);
            if let Some(spec) = &scenario.robot {
                for i in 0..2 {
                    p.sensor_frames[i] = spec.sensor_frame(&setup.arm_names[i]).map(str::to_string);
                }
            }
            if !(p.effort_scale.is_finite() && p.effort_scale > 0.0) {
                return Err(SimError::Setup(format!(
                    "effort_scale: must be positive, got {}",
                    p.effort_scale
                )));
            }
            if !p.gravity.iter().all(|g| g.is_finite()) {
                return Err(SimError::Setup(format!(
                    "gravity_m_s2: must be finite, got {:?}",
                    p.gravity.as_slice()
                )));
            }
            // The world settles for `settle_s` at the physics rate before t = 0, without a
            // chance to check for Ctrl-C: bound the rate so that takes seconds at most.
            let physics_rate = p.physics_rate_hz.unwrap_or(setup.control_rate_hz);
            if physics_rate > MAX_PHYSICS_RATE_HZ {
                return Err(SimError::Setup(format!(
                    "physics_rate_hz: the Rapier engine steps at most {MAX_PHYSICS_RATE_HZ} Hz, got {physics_rate:?} \
                     (the physics rate is the control rate unless set)"
                )));
            }
            warnings = check_static_efforts(&setup, &p)?;
            let engine = RapierEngine::from_robot(&setup, robot, p.clone())?;
            joint_gains = Some([engine.joint_gains(0), engine.joint_gains(1)]);
            sensor_frames = Some(engine.sensor_frames());
            (Box::new(engine), Some(p))
        }
    };
    let log = match &config.log {
        Some(options) => {
            let context = LogContext::for_run(
                &setup,
                robot,
                config.engine.name(),
                physics
                    .as_ref()
                    .zip(joint_gains.as_ref())
                    .zip(sensor_frames.as_ref())
                    .map(|((p, g), f)| PhysicsLog {
                        settings: p,
                        joint_gains: g,
                        sensor_frames: f,
                    }),
                &options.rates,
            )?;
            Some(RunLog::create(options, context)?)
        }
        None => None,
    };
    Ok(Built {
        runner: Runner::with_log(setup, engine, log)?,
        physics,
        joint_gains,
        sensor_frames,
        warnings,
    })
}
