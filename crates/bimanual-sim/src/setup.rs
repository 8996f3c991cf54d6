//! From a robot and a scenario to everything a run starts from: the arms' initial joint angles,
//! the grasp, the control settings and the step count.

use bimanual_humanoid::natural_seed;
use bimanual_kinematics::control::{ControlSettings, Feedback, Level};
use bimanual_kinematics::{Chain, IkOptions, IkSolver, Pose, Robot, closed_chain::Grasp};
use nalgebra::{Const, SVector};

use crate::engine::DOF;
use crate::error::SimError;
use crate::health::HealthLimits;
use crate::record::RecordMode;
use crate::scenario::{Initial, Scenario};

/// Choices a user makes per run, on top of the scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOptions {
    pub level: Level,
    /// Overrides the scenario's control rate (Hz).
    pub control_rate_hz: Option<f64>,
    /// Replaces the scenario's gains with all zeros (the paper's pure resolution).
    pub open_loop: bool,
    /// Which joint state RMRC/RMAC feedback uses (default: the scenario's, else commanded).
    pub feedback: Option<Feedback>,
    /// Run-health thresholds, and whether a violation stops the run.
    pub health: HealthLimits,
    pub strict: bool,
    /// What the run keeps of its samples.
    pub record: RecordMode,
}

impl RunOptions {
    pub fn new(level: Level) -> Self {
        RunOptions {
            level,
            control_rate_hz: None,
            open_loop: false,
            feedback: None,
            health: HealthLimits::default(),
            strict: true,
            record: RecordMode::Full,
        }
    }
}

/// The most control periods one run may have (a day at 1 kHz); longer runs are an error
/// before anything is allocated.
pub const MAX_STEPS: usize = 86_400_000;

/// The number of control periods of `duration_s` at `rate_hz`: whole, at least one, at most
/// [`MAX_STEPS`]. A rate whose period does not divide the duration is an error rather than a
/// silently shorter or longer run.
pub fn step_count(duration_s: f64, rate_hz: f64) -> Result<usize, String> {
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(format!("control_rate_hz: must be a positive number, got {rate_hz:?}"));
    }
    let periods = duration_s * rate_hz;
    if !periods.is_finite() || periods > MAX_STEPS as f64 + 0.5 {
        return Err(format!(
            "control_rate_hz: {duration_s:?} s at {rate_hz:?} Hz is {periods:.4e} control periods; a run may have at most {MAX_STEPS}"
        ));
    }
    let steps = periods.round();
    if steps < 1.0 {
        return Err(format!(
            "control_rate_hz: the run ({duration_s:?} s) is shorter than one control period at {rate_hz:?} Hz"
        ));
    }
    if (periods - steps).abs() > 1e-9 * steps.max(1.0) {
        return Err(format!(
            "control_rate_hz: {duration_s} s is not a whole number of control periods at {rate_hz} Hz ({periods} periods); \
             choose a rate whose period divides the duration"
        ));
    }
    Ok(steps as usize)
}

/// A run's starting point.
#[derive(Debug, Clone)]
pub struct Setup {
    pub arm_names: [String; 2],
    pub chains: [Chain; 2],
    pub scenario: Scenario,
    pub settings: ControlSettings,
    pub q0: [SVector<f64, DOF>; 2],
    pub grasp: Grasp,
    pub payload_start: Pose,
    pub control_period_s: f64,
    pub n_steps: usize,
    pub health: HealthLimits,
    pub strict: bool,
    pub record: RecordMode,
}

/// The two arms of the robot the runner drives: "left" and "right" if present, else the first
/// two.
fn pick_arms(robot: &Robot) -> Result<[(String, Chain); 2], SimError> {
    let names: Vec<&str> = robot.arm_names().collect();
    let pair = if names.contains(&"left") && names.contains(&"right") {
        ["left", "right"]
    } else if names.len() == 2 {
        [names[0], names[1]]
    } else {
        return Err(SimError::Setup(format!(
            "a run needs two arms (\"left\" and \"right\"), the robot has {}",
            names.join(", ")
        )));
    };
    let get = |n: &str| -> Result<(String, Chain), SimError> {
        let c = robot
            .arm(n)
            .cloned()
            .ok_or_else(|| SimError::Setup(format!("robot has no arm {n:?}")))?;
        if c.dof() != DOF {
            return Err(SimError::Setup(format!(
                "arm {n:?} has {} joints; the runner drives {DOF}-joint arms",
                c.dof()
            )));
        }
        Ok((n.to_string(), c))
    };
    let arms = [get(pair[0])?, get(pair[1])?];
    // Each arm's controller drives its joints alone: a joint on both chains (a shared waist)
    // would get two different commands, and each arm's FK would assume its own.
    let shared: Vec<&str> = arms[0]
        .1
        .joint_names()
        .filter(|j| arms[1].1.joint_names().any(|k| k == *j))
        .collect();
    if !shared.is_empty() {
        return Err(SimError::Setup(format!(
            "arms {:?} and {:?} share the movable joint(s) {}: a run drives each arm's joints on their own; \
             lock the shared joints (make them fixed in the URDF) or start both arms after them",
            arms[0].0,
            arms[1].0,
            shared.join(", ")
        )));
    }
    Ok(arms)
}

impl Setup {
    pub fn new(robot: &Robot, scenario: &Scenario, options: &RunOptions) -> Result<Setup, SimError> {
        let [(n0, c0), (n1, c1)] = pick_arms(robot)?;
        let rate = options.control_rate_hz.unwrap_or(scenario.control_rate_hz);
        let n_steps = step_count(scenario.duration_s(), rate).map_err(SimError::Setup)?;
        let dt = 1.0 / rate;
        if let RecordMode::Decimated { rate_hz } = options.record
            && !(rate_hz.is_finite() && rate_hz > 0.0 && rate_hz <= rate)
        {
            return Err(SimError::Setup(format!(
                "record_rate_hz must be positive and at most the control rate ({rate} Hz), got {rate_hz:?}"
            )));
        }
        let mut settings = ControlSettings::new(options.level);
        settings.feedback = options.feedback.unwrap_or(scenario.feedback);
        // Open loop (asked for here or in the file) is the paper's pure resolution: no gains,
        // no null-space motion, integrated by Euler's rule as the paper does.
        if options.open_loop || scenario.open_loop {
            settings.gains = bimanual_kinematics::control::Gains::open_loop();
            settings.null_space = bimanual_kinematics::control::NullSpace::None;
            settings.discretization = bimanual_kinematics::control::Discretization::Euler;
        } else {
            settings.gains = scenario.gains;
            settings.null_space = scenario.null_space;
        }
        let payload_start = *scenario.trajectory.start();
        let grasp_frames = scenario.grasp_frames();
        let chains = [c0, c1];
        let q0: [SVector<f64, DOF>; 2] = match &scenario.initial {
            Initial::Given { left, right } => {
                let q = [SVector::from(*left), SVector::from(*right)];
                for i in 0..2 {
                    chains[i]
                        .check_within_limits("initial joint angles", q[i].as_slice(), 1e-9)
                        .map_err(|e| SimError::scenario(&scenario.name, "initial", e.to_string()))?;
                }
                q
            }
            Initial::Natural => {
                let mut out = [SVector::<f64, DOF>::zeros(); 2];
                let mut solver = IkSolver::new(Const::<DOF>);
                // No random restarts: the answer must be the branch the natural posture leads to.
                let opts = IkOptions {
                    restarts: 0,
                    max_iterations: 200,
                    ..IkOptions::default()
                };
                for i in 0..2 {
                    let hand = payload_start * grasp_frames[i];
                    solver
                        .solve(&chains[i], &hand, &natural_seed(i), &opts, out[i].as_mut_slice())
                        .map_err(|e| {
                            SimError::scenario(
                                &scenario.name,
                                "initial",
                                format!(
                                    "{} hand cannot reach its grasp at the start pose from the natural posture: {e}",
                                    if i == 0 { &n0 } else { &n1 }
                                ),
                            )
                        })?;
                }
                out
            }
        };
        // Fix the grasp from the arms' actual FK, so the chain closes exactly.
        let hand = |i: usize| chains[i].fk(q0[i].as_slice()).map_err(SimError::from);
        let hands = [hand(0)?, hand(1)?];
        let arm_names = [n0, n1];
        if matches!(scenario.initial, Initial::Given { .. }) {
            crate::health::check_grasp(&options.health, &payload_start, &grasp_frames, &hands, &arm_names)
                .map_err(|why| SimError::scenario(&scenario.name, "initial", why))?;
        }
        let grasp = Grasp::from_poses(&payload_start, &hands);
        Ok(Setup {
            arm_names,
            chains,
            scenario: scenario.clone(),
            settings,
            q0,
            grasp,
            payload_start,
            control_period_s: dt,
            n_steps,
            health: options.health,
            strict: options.strict,
            record: options.record,
        })
    }
}
