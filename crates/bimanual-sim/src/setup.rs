//! From a robot and a scenario to everything a run starts from: the arms' initial joint angles,
//! the grasp, the control settings and the step count.

use bimanual_humanoid::natural_seed;
use bimanual_kinematics::control::{ControlSettings, Feedback, Level};
use bimanual_kinematics::{Chain, IkOptions, IkSolver, Pose, Robot, closed_chain::Grasp};
use nalgebra::Dyn;

use crate::error::SimError;
use crate::health::HealthLimits;
use crate::record::RecordMode;
use crate::scenario::{Initial, Scenario};

/// Choices a user makes per run, on top of the scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOptions {
    /// The level the payload motion is resolved at (RMPC, RMRC or RMAC).
    pub level: Level,
    /// Overrides the scenario's control rate (Hz).
    pub control_rate_hz: Option<f64>,
    /// Replaces the scenario's gains with all zeros (the paper's pure resolution).
    pub open_loop: bool,
    /// Which joint state RMRC/RMAC feedback uses (default: the scenario's, else commanded).
    pub feedback: Option<Feedback>,
    /// Run-health thresholds, and whether a violation stops the run.
    pub health: HealthLimits,
    /// Stop at the first health violation (otherwise record it and keep going).
    pub strict: bool,
    /// What the run keeps of its samples.
    pub record: RecordMode,
    /// The robot's arms that hold the payload's left (+y) and right (−y) side, by name; None:
    /// the scenario's `[robot]` choice, else the arms named "left" and "right".
    pub arms: Option<[String; 2]>,
}

impl RunOptions {
    /// Options at `level` that keep the scenario's choices (rate, feedback, open loop, arms), with
    /// the default health limits, strict, and every sample recorded.
    pub fn new(level: Level) -> Self {
        RunOptions {
            level,
            control_rate_hz: None,
            open_loop: false,
            feedback: None,
            health: HealthLimits::default(),
            strict: true,
            record: RecordMode::Full,
            arms: None,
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
            "control_rate_hz: {duration_s} s is not a whole number of control periods at {rate_hz} Hz ({} periods); \
             choose a rate whose period divides the duration",
            crate::error::short(periods)
        ));
    }
    Ok(steps as usize)
}

/// A run's starting point.
#[derive(Debug, Clone)]
pub struct Setup {
    /// Names of the left-side (0) and right-side (1) arm.
    pub arm_names: [String; 2],
    /// The two arms' kinematic chains, in the same order.
    pub chains: [Chain; 2],
    /// The scenario the run follows.
    pub scenario: Scenario,
    /// The controllers' settings: level, gains, feedback, null space, discretisation.
    pub settings: ControlSettings,
    /// Initial joint angles (rad), one entry per joint of each arm.
    pub q0: [Vec<f64>; 2],
    /// Each hand's `payload_from_hand`, taken from the arms' FK at `q0` and `payload_start`, so
    /// the chain closes exactly.
    pub grasp: Grasp,
    /// The payload's pose at t = 0, root frame (the trajectory's start).
    pub payload_start: Pose,
    /// The control period (s): 1 / [`Setup::control_rate_hz`].
    pub control_period_s: f64,
    /// The control rate as given (Hz): what runs report, where 1 / `control_period_s` can be a
    /// rounding away (7000 Hz came back as 6999.999999999999).
    pub control_rate_hz: f64,
    /// Control periods in the run.
    pub n_steps: usize,
    /// The run-health thresholds.
    pub health: HealthLimits,
    /// Stop at the first health violation (otherwise record it and keep going).
    pub strict: bool,
    /// What the run keeps of its samples.
    pub record: RecordMode,
}

/// The two arms of the robot the runner drives, by name: `names` (left-side arm first) if
/// given, else the arms named "left" and "right". Never by position: a robot whose arms have
/// other names must say which holds which side.
fn pick_arms(robot: &Robot, names: Option<&[String; 2]>) -> Result<[(String, Chain); 2], SimError> {
    let available: Vec<&str> = robot.arm_names().collect();
    let pair: [&str; 2] = match names {
        Some([l, r]) => [l.as_str(), r.as_str()],
        None if available.contains(&"left") && available.contains(&"right") => ["left", "right"],
        None => {
            return Err(SimError::Setup(format!(
                "the robot's arms are {}: name the arms that hold the payload's left (+y) and right (−y) side \
                 (scenario [robot] left_arm / right_arm, or run(..., arms=(left, right)))",
                available
                    .iter()
                    .map(|n| format!("{n:?}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
    };
    if pair[0] == pair[1] {
        return Err(SimError::Setup(format!(
            "both sides name the arm {:?}; a run needs two arms",
            pair[0]
        )));
    }
    let get = |n: &str| -> Result<(String, Chain), SimError> {
        let c = robot.arm(n).cloned().ok_or_else(|| {
            SimError::Setup(format!(
                "the robot has no arm {n:?} (its arms: {})",
                available.join(", ")
            ))
        })?;
        Ok((n.to_string(), c))
    };
    let arms = [get(pair[0])?, get(pair[1])?];
    for (name, chain) in &arms {
        use bimanual_kinematics::arm_control::{MAX_ARM_JOINTS, MIN_ARM_JOINTS};
        if !(MIN_ARM_JOINTS..=MAX_ARM_JOINTS).contains(&chain.dof()) {
            return Err(SimError::Setup(format!(
                "arm {name:?} has {} joints; the controllers drive arms of {MIN_ARM_JOINTS} to {MAX_ARM_JOINTS} revolute joints",
                chain.dof()
            )));
        }
    }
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
             lock them at an angle (Robot.from_urdf(..., locked={{{}}}), or [robot.locked_deg] in a scenario) \
             or start both arms after them",
            arms[0].0,
            arms[1].0,
            shared.join(", "),
            shared
                .iter()
                .map(|j| format!("{j:?}: 0.0"))
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    Ok(arms)
}

/// The built-in humanoid's natural seed (rad) for `chain` if it is one of the humanoid's arms,
/// else None. Recognised by what it is, not by its names: its joints, limits and tool pose
/// at two postures equal the humanoid's (a review: any arm named `left_j1`…`left_j7` was taken
/// for the humanoid and got its seed instead of the multi-start search).
fn humanoid_seed(chain: &Chain) -> Option<[f64; 7]> {
    static HUMANOID: std::sync::OnceLock<Option<Robot>> = std::sync::OnceLock::new();
    if chain.dof() != 7 {
        return None;
    }
    let humanoid = HUMANOID.get_or_init(|| bimanual_humanoid::robot().ok()).as_ref()?;
    [(0, "left"), (1, "right")].into_iter().find_map(|(side, name)| {
        let arm = humanoid.arm(name)?;
        same_arm(chain, arm, &natural_seed(side)).then(|| natural_seed(side))
    })
}

/// Whether two chains are the same arm: joint names, limits, and tool poses at q = 0 and at
/// `probe` equal (to 1e-12 m and 1e-12 in the rotation's entries).
fn same_arm(a: &Chain, b: &Chain, probe: &[f64]) -> bool {
    let same_pose = |q: &[f64]| match (a.fk(q), b.fk(q)) {
        (Ok(pa), Ok(pb)) => {
            (pa.translation.vector - pb.translation.vector).norm() < 1e-12
                && (pa.rotation.matrix() - pb.rotation.matrix()).abs().max() < 1e-12
        }
        _ => false,
    };
    a.dof() == b.dof()
        && a.joint_names().eq(b.joint_names())
        && a.lower() == b.lower()
        && a.upper() == b.upper()
        && same_pose(&vec![0.0; a.dof()])
        && same_pose(probe)
}

/// The initial posture of `chain` with its hand at `hand`: IK from the humanoid's natural seed on
/// the humanoid (the branch the paper's figures show), else the multi-start search.
fn solve_posture(chain: &Chain, hand: &Pose) -> Result<Vec<f64>, bimanual_kinematics::KinematicsError> {
    match humanoid_seed(chain) {
        Some(seed) => {
            let mut solver = IkSolver::new(Dyn(chain.dof()));
            // No random restarts: the answer must be the branch the natural posture leads to.
            let opts = IkOptions {
                restarts: 0,
                max_iterations: 200,
                ..IkOptions::default()
            };
            let mut q = vec![0.0; chain.dof()];
            solver.solve(chain, hand, &seed, &opts, &mut q)?;
            Ok(q)
        }
        None => crate::posture::search(chain, hand).map(|p| p.q),
    }
}

impl Setup {
    /// Picks the arms, checks the scenario and the options against the robot, solves (or checks)
    /// the initial posture and fixes the grasp.
    pub fn new(robot: &Robot, scenario: &Scenario, options: &RunOptions) -> Result<Setup, SimError> {
        let [(n0, c0), (n1, c1)] = pick_arms(robot, options.arms.as_ref().or(scenario.arms.as_ref()))?;
        let rate = options.control_rate_hz.unwrap_or(scenario.control_rate_hz);
        let n_steps = step_count(scenario.duration_s(), rate).map_err(SimError::Setup)?;
        let dt = 1.0 / rate;
        if let bimanual_kinematics::trajectory::PayloadTrajectory::Waypoints(w) = &scenario.trajectory
            && let Some(k) = w.times_s().windows(2).position(|p| p[1] - p[0] < dt)
        {
            return Err(SimError::scenario(
                &scenario.name,
                &format!("trajectory.waypoints[{}]", k + 1),
                format!(
                    "is {} s after the one before, less than a control period ({dt} s): the controllers would see a jump",
                    w.times_s()[k + 1] - w.times_s()[k]
                ),
            ));
        }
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
            if let Some(ramp) = scenario.null_ramp_s {
                settings.null_ramp_s = ramp;
            }
            if let Some(on) = scenario.saturate_in_null_space {
                settings.saturate_in_null_space = on;
            }
        }
        let payload_start = *scenario.trajectory.start();
        let grasp_frames = scenario.grasp_frames();
        let chains = [c0, c1];
        // A sensor frame the file names must exist on its arm whatever the engine, so a typo
        // does not wait for the first physics run.
        if let Some(spec) = &scenario.robot {
            for (name, chain) in [(&n0, &chains[0]), (&n1, &chains[1])] {
                if let Some(frame) = spec.sensor_frame(name)
                    && frame != chain.tool_frame()
                    && chain.fixed_frame(frame).is_none_or(|f| f.link != chain.dof())
                {
                    return Err(SimError::scenario(
                        &scenario.name,
                        &format!("robot.arms.{name}.sensor_frame"),
                        format!("{frame:?} is not a link fixed to arm {name:?}'s last moving link"),
                    ));
                }
            }
        }
        let names = [&n0, &n1];
        let q0: [Vec<f64>; 2] = match &scenario.initial {
            Initial::Given { left, right } => {
                let q = [left.clone(), right.clone()];
                for i in 0..2 {
                    let key = if i == 0 {
                        "initial.q_left_deg"
                    } else {
                        "initial.q_right_deg"
                    };
                    if q[i].len() != chains[i].dof() {
                        return Err(SimError::scenario(
                            &scenario.name,
                            key,
                            format!(
                                "arm {:?} has {} joints, got {} angles",
                                names[i],
                                chains[i].dof(),
                                q[i].len()
                            ),
                        ));
                    }
                    chains[i]
                        .check_within_limits("initial joint angles", &q[i], 1e-9)
                        .map_err(|e| SimError::scenario(&scenario.name, key, format!("arm {:?}: {e}", names[i])))?;
                }
                q
            }
            Initial::Natural => {
                // Validation refuses from_hands without given angles; say so if it ever gets here.
                let frames = grasp_frames.ok_or_else(|| {
                    SimError::scenario(
                        &scenario.name,
                        "grasp.kind",
                        String::from("from_hands needs initial joint angles"),
                    )
                })?;
                let solve = |i: usize| {
                    solve_posture(&chains[i], &(payload_start * frames[i])).map_err(|e| {
                        SimError::scenario(
                            &scenario.name,
                            "initial",
                            format!(
                                "the hand of arm {:?} cannot reach its grasp at the start pose: {e}",
                                names[i]
                            ),
                        )
                    })
                };
                [solve(0)?, solve(1)?]
            }
        };
        // Fix the grasp from the arms' actual FK, so the chain closes exactly.
        let hand = |i: usize| chains[i].fk(&q0[i]).map_err(SimError::from);
        let hands = [hand(0)?, hand(1)?];
        let arm_names = [n0, n1];
        // Given angles must put the hands at the grasp the file describes (a from_hands grasp is
        // whatever they give).
        if let (Initial::Given { .. }, Some(frames)) = (&scenario.initial, &grasp_frames) {
            crate::health::check_grasp(&options.health, &payload_start, frames, &hands, &arm_names)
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
            control_rate_hz: rate,
            n_steps,
            health: options.health,
            strict: options.strict,
            record: options.record,
        })
    }
}
