//! Resolved-motion control of one arm at position (RMPC), velocity (RMRC) or acceleration
//! (RMAC) level, with fixed-size matrices and no allocation per step.
//!
//! - RMPC: `q ← IK(x_d)`, warm-started from the last command.
//! - RMRC: `q̇ = J⁺ (v_d + K_p e) + (I − J⁺J) z`, then `q ← q + q̇ Δt`.
//! - RMAC: `q̈ = J⁺ (a_d − J̇q̇ + K_d ė + K_p e) + (I − J⁺J)(k_z z − k_n q̇)`, then
//!   `q ← q + q̇ Δt + ½ q̈ Δt²`, `q̇ ← q̇ + q̈ Δt`.
//!
//! `e` is the pose error of [`crate::se3::pose_error`] and `ė = v_d − J q̇`, taken from the
//! controller's own command state (default, [`Feedback::Commanded`]) or from the engine's
//! measured joints ([`Feedback::Measured`]); the command state (q, q̇) is integrated by the
//! controller. `J⁺` is
//! the damped least-squares inverse `Jᵀ (J Jᵀ + λ² I)⁻¹` whose damping rises from 0 when the
//! smallest singular value of J falls below a threshold (Nakamura and Hanafusa's schedule).

use nalgebra::{Const, Matrix6, SMatrix, SVector, U6, Vector3, Vector6};

use crate::chain::Chain;
use crate::closed_chain::HandTarget;

/// A hand's desired motion at the start, middle and end of one control period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandTargets {
    /// At the start of the period: RMRC and RMAC take their pose (and velocity) error against
    /// it, and the Euler discretisation also its feed-forward.
    pub start: HandTarget,
    /// At the middle of the period: the feed-forward of the midpoint discretisation.
    pub mid: HandTarget,
    /// At the end of the period: the pose RMPC solves for.
    pub end: HandTarget,
}

impl HandTargets {
    /// Holding `pose` still over the whole period.
    pub fn at_rest(pose: crate::se3::Pose) -> Self {
        let still = HandTarget {
            pose,
            twist: Vector6::zeros(),
            acceleration: Vector6::zeros(),
        };
        HandTargets {
            start: still,
            mid: still,
            end: still,
        }
    }
}
use crate::error::KinematicsError;
use crate::ik::{IkOptions, IkSolver};
use crate::kinematics::JacobianFrame;
use crate::se3::pose_error;

/// The level at which the payload motion is resolved.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    /// RMPC: position IK every control period.
    Position,
    /// RMRC: resolved rate.
    Velocity,
    /// RMAC: resolved acceleration.
    Acceleration,
}

impl Level {
    /// Accepts `position|velocity|acceleration` and `rmpc|rmrc|rmac` (any case).
    pub fn parse(text: &str) -> Option<Level> {
        match text.to_ascii_lowercase().as_str() {
            "position" | "rmpc" => Some(Level::Position),
            "velocity" | "rmrc" => Some(Level::Velocity),
            "acceleration" | "rmac" => Some(Level::Acceleration),
            _ => None,
        }
    }

    /// Lower-case name (`position`, `velocity`, `acceleration`), as `Display` prints it.
    pub fn name(self) -> &'static str {
        match self {
            Level::Position => "position",
            Level::Velocity => "velocity",
            Level::Acceleration => "acceleration",
        }
    }

    /// Acronym: `RMPC`, `RMRC` or `RMAC`.
    pub fn acronym(self) -> &'static str {
        match self {
            Level::Position => "RMPC",
            Level::Velocity => "RMRC",
            Level::Acceleration => "RMAC",
        }
    }
}

/// What the redundant joints (those beyond the 6 task rows, e.g. the 7th of a 7-joint arm) are
/// used for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NullSpace {
    /// No secondary objective (RMAC still damps the null-space joint velocity with k_n).
    None,
    /// Pull every joint towards the middle of its range.
    JointCentring,
    /// Climb the gradient of log manipulability, away from singularities.
    Manipulability,
}

impl NullSpace {
    /// Accepts `none`, `joint_centring` (also `joint_centering`, `centring`, `centering`) and
    /// `manipulability`, in any case and with `-` for `_`.
    pub fn parse(text: &str) -> Option<NullSpace> {
        match text.to_ascii_lowercase().replace('-', "_").as_str() {
            "none" => Some(NullSpace::None),
            "joint_centring" | "joint_centering" | "centring" | "centering" => Some(NullSpace::JointCentring),
            "manipulability" => Some(NullSpace::Manipulability),
            _ => None,
        }
    }

    /// Canonical name (`none`, `joint_centring`, `manipulability`), as `Display` prints it.
    pub fn name(self) -> &'static str {
        match self {
            NullSpace::None => "none",
            NullSpace::JointCentring => "joint_centring",
            NullSpace::Manipulability => "manipulability",
        }
    }
}

/// Feedback gains. `Gains::default()` keeps the kinematic-engine errors far below 1e-3 mm;
/// `Gains::open_loop()` is the paper's pure resolution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gains {
    /// RMRC pose-error gain K_p (1/s).
    pub velocity_kp_per_s: f64,
    /// RMAC pose-error gain K_p (1/s²).
    pub acceleration_kp_per_s2: f64,
    /// RMAC velocity-error gain K_d (1/s).
    pub acceleration_kd_per_s: f64,
    /// Null-space objective gain (1/s for RMRC, 1/s² for RMAC).
    pub null_gain: f64,
    /// RMAC null-space joint-velocity damping k_n (1/s).
    pub null_damping_per_s: f64,
}

impl Default for Gains {
    fn default() -> Self {
        // K_p Δt = 0.05 at 1 kHz; RMAC critically damped at ω = 20 rad/s.
        Gains {
            velocity_kp_per_s: 50.0,
            acceleration_kp_per_s2: 400.0,
            acceleration_kd_per_s: 40.0,
            null_gain: 0.5,
            null_damping_per_s: 10.0,
        }
    }
}

/// A feedback gain at which a controller's discrete error dynamics diverge at its control
/// period ([`Gains::unstable_at`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnstableGain {
    /// The gain's field name in [`Gains`].
    pub gain: &'static str,
    /// Its value (the field's unit).
    pub value: f64,
    /// The largest value of the gain at which the error no longer grows, with the period and the
    /// other gains as given.
    pub largest_stable: f64,
    /// The condition it breaks, e.g. `"K_p Δt ≤ 2"`.
    pub condition: &'static str,
}

impl Gains {
    /// The first gain with which `level`'s error dynamics grow from step to step at the control
    /// period `dt_s`, or None. Each law's update of a small error is linear:
    ///
    /// - RMRC: `e ← (1 − K_p Δt) e`, bounded iff `K_p Δt ≤ 2`;
    /// - RMAC: `(e, ė) ← A (e, ė)` with the period's constant-acceleration update,
    ///   `A = [[1 − K_p Δt²/2, Δt − K_d Δt²/2], [−K_p Δt, 1 − K_d Δt]]`, whose eigenvalues lie in
    ///   the closed unit disc iff `K_d Δt ≤ 2` and `K_p Δt ≤ 2 K_d` (Jury's conditions on
    ///   `det A = 1 − K_d Δt + K_p Δt²/2`, `tr A = 2 − K_d Δt − K_p Δt²/2`); the null-space
    ///   joint rates, damped at the period's start with [`Discretization::Euler`],
    ///   `v ← (1 − a) v` with `a = k_n Δt`, bounded iff `a ≤ 2`; damped at the predicted
    ///   middle with [`Discretization::Midpoint`], `v₊ = (1 − 3a/2) v + (a/2) v₋` (the midpoint
    ///   carries the last period's acceleration), bounded iff `a ≤ 1`.
    ///
    /// RMPC has no feedback gain. The null-space objective's gain (`null_gain`) is not checked:
    /// its stiffness depends on the robot's joint ranges and, for manipulability, on the pose.
    /// The bounds are exact for the controller's own command state ([`Feedback::Commanded`])
    /// and for measured joints that follow the command; a plant with its own lag (a physics
    /// engine, a robot) may need more margin.
    pub fn unstable_at(&self, level: Level, discretization: Discretization, dt_s: f64) -> Option<UnstableGain> {
        // Relative slack so that a gain exactly at a bound (40 /s at 20 Hz) is not refused for
        // the rounding of K Δt.
        let over = |product: f64, bound: f64| product > bound * (1.0 + 1e-12);
        let h = dt_s;
        let null_bound = match discretization {
            Discretization::Midpoint => 1.0,
            Discretization::Euler => 2.0,
        };
        match level {
            Level::Position => None,
            Level::Velocity => over(self.velocity_kp_per_s * h, 2.0).then(|| UnstableGain {
                gain: "velocity_kp_per_s",
                value: self.velocity_kp_per_s,
                largest_stable: 2.0 / h,
                condition: "K_p Δt ≤ 2",
            }),
            Level::Acceleration => {
                if over(self.acceleration_kd_per_s * h, 2.0) {
                    Some(UnstableGain {
                        gain: "acceleration_kd_per_s",
                        value: self.acceleration_kd_per_s,
                        largest_stable: 2.0 / h,
                        condition: "K_d Δt ≤ 2",
                    })
                } else if over(self.acceleration_kp_per_s2 * h, 2.0 * self.acceleration_kd_per_s) {
                    Some(UnstableGain {
                        gain: "acceleration_kp_per_s2",
                        value: self.acceleration_kp_per_s2,
                        largest_stable: 2.0 * self.acceleration_kd_per_s / h,
                        condition: "K_p Δt ≤ 2 K_d",
                    })
                } else if over(self.null_damping_per_s * h, null_bound) {
                    Some(UnstableGain {
                        gain: "null_damping_per_s",
                        value: self.null_damping_per_s,
                        largest_stable: null_bound / h,
                        condition: if null_bound == 1.0 {
                            "k_n Δt ≤ 1 (midpoint discretisation)"
                        } else {
                            "k_n Δt ≤ 2 (Euler discretisation)"
                        },
                    })
                } else {
                    None
                }
            }
        }
    }

    /// All gains zero: the payload motion resolved with no correction of integration drift.
    pub fn open_loop() -> Self {
        Gains {
            velocity_kp_per_s: 0.0,
            acceleration_kp_per_s2: 0.0,
            acceleration_kd_per_s: 0.0,
            null_gain: 0.0,
            null_damping_per_s: 0.0,
        }
    }
}

/// Damped least squares: λ² = λ_max² (1 − (σ_min/ε)²) below ε, zero above.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Damping {
    /// ε: smallest singular value (m or rad per rad) at which damping starts.
    pub sigma_threshold: f64,
    /// λ_max: damping at an exact singularity.
    pub max_damping: f64,
}

impl Default for Damping {
    fn default() -> Self {
        Damping {
            sigma_threshold: 0.04,
            max_damping: 0.04,
        }
    }
}

/// How the continuous RMRC/RMAC laws are discretised over one control period.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Discretization {
    /// Feed-forward and Jacobians at the predicted middle of the period: O(Δt³) per step.
    Midpoint,
    /// Everything at the start of the period, as the paper integrates: O(Δt²) per step.
    Euler,
}

impl Discretization {
    /// Accepts `midpoint` or `euler` (any case).
    pub fn parse(text: &str) -> Option<Discretization> {
        match text.to_ascii_lowercase().as_str() {
            "midpoint" => Some(Discretization::Midpoint),
            "euler" => Some(Discretization::Euler),
            _ => None,
        }
    }

    /// Name (`midpoint` or `euler`), as `Display` prints it.
    pub fn name(self) -> &'static str {
        match self {
            Discretization::Midpoint => "midpoint",
            Discretization::Euler => "euler",
        }
    }
}

/// Which joint state RMRC and RMAC close their Cartesian feedback on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Feedback {
    /// The controller's own command state: the joint servos close the loop on the joints and
    /// the resolved-motion law only corrects its integration drift. Both arms' commands stay
    /// consistent with the rigid grasp, so they do not fight through the payload.
    Commanded,
    /// The engine's measured joint state: the Cartesian loop closes through the plant, and each
    /// arm integrates its own error, including the part the rigid grasp does not let it fix,
    /// which loads the payload with internal force (what the paper saw at velocity and
    /// acceleration level).
    Measured,
}

impl Feedback {
    /// Accepts `commanded` or `measured` (any case).
    pub fn parse(text: &str) -> Option<Feedback> {
        match text.to_ascii_lowercase().as_str() {
            "commanded" => Some(Feedback::Commanded),
            "measured" => Some(Feedback::Measured),
            _ => None,
        }
    }

    /// Name (`commanded` or `measured`), as `Display` prints it.
    pub fn name(self) -> &'static str {
        match self {
            Feedback::Commanded => "commanded",
            Feedback::Measured => "measured",
        }
    }
}

/// `FromStr` and `Display` for a settings enum from its `parse`/`name` pair, with an error
/// that lists the accepted spellings.
macro_rules! text_setting {
    ($ty:ty, $expected:literal) => {
        impl std::str::FromStr for $ty {
            type Err = String;
            fn from_str(s: &str) -> Result<Self, String> {
                <$ty>::parse(s).ok_or_else(|| format!("expected {}, got {s:?}", $expected))
            }
        }
        impl std::fmt::Display for $ty {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.name())
            }
        }
    };
}

text_setting!(
    Level,
    "\"position\", \"velocity\" or \"acceleration\" (or RMPC, RMRC, RMAC)"
);
text_setting!(NullSpace, "\"none\", \"joint_centring\" or \"manipulability\"");
text_setting!(Discretization, "\"midpoint\" or \"euler\"");
text_setting!(Feedback, "\"commanded\" or \"measured\"");

/// Everything a controller needs besides the chain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlSettings {
    /// Resolution level: position (RMPC), velocity (RMRC) or acceleration (RMAC).
    pub level: Level,
    /// Feedback and null-space gains (RMRC and RMAC).
    pub gains: Gains,
    /// Secondary objective in the null space (RMRC and RMAC, arms with more than 6 joints).
    pub null_space: NullSpace,
    /// Damped least-squares schedule of `J⁺`.
    pub damping: Damping,
    /// How RMRC and RMAC are discretised over the control period.
    pub discretization: Discretization,
    /// Which joint state RMRC and RMAC close their Cartesian feedback on.
    pub feedback: Feedback,
    /// Options of RMPC's per-period IK solve.
    pub ik: IkOptions,
    /// The null-space objective ramps in over this long from the first step (s), along
    /// 10u³ − 15u⁴ + 6u⁵: no velocity or acceleration step at t = 0. 0: full weight at once.
    pub null_ramp_s: f64,
    /// Joints that would pass a speed or position limit are taken out of the solve at their
    /// limit and the task is re-solved with the others (saturation in the null space), before
    /// any uniform slow-down; false: only the uniform slow-down and clipping.
    pub saturate_in_null_space: bool,
}

impl ControlSettings {
    /// The defaults for `level`: default gains and damping, joint centring in the null space,
    /// midpoint discretisation, commanded-state feedback, warm-started IK without restarts (at
    /// most 50 iterations), a 1 s null-space ramp and saturation in the null space.
    pub fn new(level: Level) -> Self {
        ControlSettings {
            level,
            gains: Gains::default(),
            null_space: NullSpace::JointCentring,
            damping: Damping::default(),
            discretization: Discretization::Midpoint,
            feedback: Feedback::Commanded,
            // Warm starts converge in a few iterations; restarts would jump branches mid-run.
            ik: IkOptions {
                restarts: 0,
                max_iterations: 50,
                ..IkOptions::default()
            },
            null_ramp_s: 1.0,
            saturate_in_null_space: true,
        }
    }

    /// Weight of the null-space objective after `elapsed_s` of control.
    pub fn null_weight(&self, elapsed_s: f64) -> f64 {
        if self.null_ramp_s.is_nan() || self.null_ramp_s <= 0.0 {
            return 1.0;
        }
        let u = (elapsed_s / self.null_ramp_s).clamp(0.0, 1.0);
        u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
    }
}

/// The joint command of one arm for the coming control period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmCommand<const N: usize> {
    /// rad
    pub q: SVector<f64, N>,
    /// rad/s
    pub qd: SVector<f64, N>,
    /// rad/s²
    pub qdd: SVector<f64, N>,
}

impl<const N: usize> ArmCommand<N> {
    /// The command as slices, whatever `N`.
    pub fn view(&self) -> crate::arm_control::CommandView<'_> {
        crate::arm_control::CommandView {
            q: self.q.as_slice(),
            qd: self.qd.as_slice(),
            qdd: self.qdd.as_slice(),
        }
    }
}

/// What one step did, for the run record.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepInfo {
    /// Smallest singular value of the J that was inverted: at the predicted middle of the
    /// period for RMRC/RMAC (midpoint rule), at the new IK answer for RMPC.
    pub sigma_min: f64,
    /// λ used in the damped inverse (0 away from singularities).
    pub damping: f64,
    /// A joint speed limit scaled the command down.
    pub velocity_saturated: bool,
    /// A joint position limit clipped the command.
    pub position_saturated: bool,
    /// IK iterations (RMPC only).
    pub ik_iterations: usize,
    /// What the arm's joint motion over the period was divided by to keep to the speed limits
    /// (1: nothing). Two arms holding one payload slow down together: the coordinator steps
    /// the other arm again with the larger factor, so the hands stay on one rigid motion.
    pub slowdown: f64,
}

/// Resolved-motion controller of one arm with `N` joints.
#[derive(Debug, Clone)]
pub struct ArmController<const N: usize> {
    chain: Chain,
    lower: SVector<f64, N>,
    upper: SVector<f64, N>,
    speed: SVector<f64, N>,
    mid: SVector<f64, N>,
    inv_half_range_sq: SVector<f64, N>,
    command: ArmCommand<N>,
    j: SMatrix<f64, 6, N>,
    /// Warm start of the inverse iteration for J Jᵀ's smallest eigenvector.
    v_min: Vector6<f64>,
    ik: IkSolver<Const<N>>,
    /// Control time since the start (s), for the null-space ramp.
    elapsed_s: f64,
    /// What the last step changed, as it was before it ([`Self::undo_step`]).
    before_step: StepState<N>,
}

/// The state a step changes: restoring it undoes the step.
#[derive(Debug, Clone, Copy)]
struct StepState<const N: usize> {
    command: ArmCommand<N>,
    v_min: Vector6<f64>,
    elapsed_s: f64,
}

/// The exact eigenvector of J Jᵀ's smallest eigenvalue at `q`: the warm start of the per-step
/// inverse iteration, so that σ_min is right from the first step.
fn smallest_direction<const N: usize>(chain: &Chain, q: &SVector<f64, N>) -> Result<Vector6<f64>, KinematicsError> {
    let mut j = SMatrix::<f64, 6, N>::zeros();
    chain.jacobian_into(q.as_slice(), crate::kinematics::JacobianFrame::Base, &mut j)?;
    let eig = (j * j.transpose()).symmetric_eigen();
    let k = eig.eigenvalues.imin();
    Ok(eig.eigenvectors.column(k).into_owned())
}

/// A task solution with joints fixed at their bounds: the joint rates (or accelerations), the
/// factor of `J_W J_Wᵀ + λ² I` for the free joints' Jacobian, and which joints are fixed.
struct Saturated<const N: usize> {
    u: SVector<f64, N>,
    chol: nalgebra::Cholesky<f64, U6>,
    fixed: [bool; N],
}

/// Factorisation of `J Jᵀ + λ² I` and what went into it.
struct Factor {
    chol: nalgebra::Cholesky<f64, U6>,
    sigma_min: f64,
    damping: f64,
}

impl<const N: usize> ArmController<N> {
    /// More joints than the 6-D task: only then is there a null space to move in. A 6-joint
    /// arm gets no secondary term (with damping near a singularity `I − J⁺J` is not zero, and
    /// a secondary motion there would only fight the task).
    const REDUNDANT: bool = N > 6;

    /// A controller starting at rest at `q0`, which must be within the joint limits.
    pub fn new(chain: &Chain, q0: &SVector<f64, N>) -> Result<Self, KinematicsError> {
        if chain.dof() != N {
            return Err(KinematicsError::WrongLength {
                what: "controller joints",
                expected: chain.dof(),
                got: N,
            });
        }
        chain.check_within_limits("q0", q0.as_slice(), 1e-9)?;
        let lower = SVector::<f64, N>::from_column_slice(chain.lower());
        let upper = SVector::<f64, N>::from_column_slice(chain.upper());
        let speed = SVector::<f64, N>::from_iterator(chain.joints().iter().map(|j| j.velocity_limit_rad_s));
        let mid = SVector::<f64, N>::from_column_slice(&chain.limit_centre());
        let inv_half_range_sq = SVector::<f64, N>::from_fn(|i, _| {
            let half = 0.5 * (upper[i] - lower[i]);
            if half.is_finite() && half > 0.0 {
                1.0 / (half * half)
            } else {
                0.0
            }
        });
        let command = ArmCommand {
            q: *q0,
            qd: SVector::zeros(),
            qdd: SVector::zeros(),
        };
        let v_min = smallest_direction(chain, q0)?;
        Ok(ArmController {
            chain: chain.clone(),
            lower,
            upper,
            speed,
            mid,
            inv_half_range_sq,
            command,
            j: SMatrix::zeros(),
            v_min,
            ik: IkSolver::new(Const::<N>),
            elapsed_s: 0.0,
            // Before any step: undoing changes nothing.
            before_step: StepState {
                command,
                v_min,
                elapsed_s: 0.0,
            },
        })
    }

    /// Restarts the controller from the joint state `q` (rad, within the limits), `qd` (rad/s):
    /// the command becomes that state with zero acceleration and the null-space ramp starts
    /// again. A `qd` above a joint's speed limit is scaled down, all joints alike, to the limits.
    pub fn reset(&mut self, q: &SVector<f64, N>, qd: &SVector<f64, N>) -> Result<(), KinematicsError> {
        self.chain.check_within_limits("q", q.as_slice(), 1e-9)?;
        self.chain.check_q("qd", qd.as_slice())?;
        self.v_min = smallest_direction(&self.chain, q)?;
        // The command never exceeds a speed limit: a faster measured state is taken scaled down
        // to the limits, as every step's command is.
        let mut qd = *qd;
        limit_speed(&mut qd, &self.speed);
        self.command = ArmCommand {
            q: *q,
            qd,
            qdd: SVector::zeros(),
        };
        self.elapsed_s = 0.0;
        self.before_step = self.step_state();
        Ok(())
    }

    /// The smallest singular value of J at the current command (exact, by eigen-decomposition;
    /// the per-step estimate is the warm-started inverse iteration).
    pub fn sigma_min_now(&self) -> Result<f64, KinematicsError> {
        let mut j = SMatrix::<f64, 6, N>::zeros();
        self.chain.jacobian_into(
            self.command.q.as_slice(),
            crate::kinematics::JacobianFrame::Base,
            &mut j,
        )?;
        let e = (j * j.transpose()).symmetric_eigenvalues();
        Ok(e.min().max(0.0).sqrt())
    }

    /// The chain this controller drives.
    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// The current command (for the coming control period).
    pub fn command(&self) -> &ArmCommand<N> {
        &self.command
    }

    /// One control period of `dt` seconds. `target` holds the hand's desired motion at the start,
    /// the middle and the end of the period; `q`, `qd` are the measured joint state.
    pub fn step(
        &mut self,
        settings: &ControlSettings,
        target: &HandTargets,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        dt: f64,
    ) -> Result<StepInfo, KinematicsError> {
        self.step_slowed(settings, target, q, qd, dt, 1.0)
    }

    /// [`Self::step`] with the joint motion over the period divided by at least `slowdown`
    /// (≥ 1; more where the speed limits need it): what the other arm's limits impose on this
    /// one when both hold a payload ([`StepInfo::slowdown`]).
    pub fn step_slowed(
        &mut self,
        settings: &ControlSettings,
        target: &HandTargets,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        dt: f64,
        slowdown: f64,
    ) -> Result<StepInfo, KinematicsError> {
        self.before_step = self.step_state();
        if !(slowdown >= 1.0 && slowdown.is_finite()) {
            return Err(KinematicsError::InvalidArgument {
                what: "slowdown",
                problem: "must be a finite number ≥ 1",
            });
        }
        if !(dt > 0.0 && dt.is_finite()) {
            return Err(KinematicsError::InvalidArgument {
                what: "dt",
                problem: "must be positive and finite",
            });
        }
        self.chain.check_q("measured q", q.as_slice())?;
        self.chain.check_q("measured qd", qd.as_slice())?;
        let (q, qd) = match settings.feedback {
            Feedback::Commanded => (&self.command.q.clone(), &self.command.qd.clone()),
            Feedback::Measured => (q, qd),
        };
        let info = match settings.level {
            Level::Position => self.rmpc(settings, &target.end, dt, slowdown),
            Level::Velocity => self.rmrc(settings, target, q, dt, slowdown),
            Level::Acceleration => self.rmac(settings, target, q, qd, dt, slowdown),
        };
        // A step that fails, or whose arithmetic overflowed (a hand target of 1e200 m/s² is
        // finite, its command is not), leaves the controller as it was: never a NaN command.
        // One sum tells (a NaN or an infinity anywhere makes it non-finite, and so would finite
        // entries near f64::MAX, which no arm can be commanded); the joint is found only then.
        let c = &self.command;
        let finite = (c.q.sum() + c.qd.sum() + c.qdd.sum()).is_finite();
        match (info, finite) {
            (Ok(info), true) => {
                self.elapsed_s += dt;
                Ok(info)
            }
            (Err(e), _) => {
                self.undo_step();
                Err(e)
            }
            (Ok(_), false) => {
                let all = || c.q.iter().chain(&c.qd).chain(&c.qdd);
                let k = all().position(|v| !v.is_finite()).unwrap_or_else(|| {
                    all()
                        .map(|v| v.abs())
                        .enumerate()
                        .fold((0, 0.0), |m, (i, v)| if v > m.1 { (i, v) } else { m })
                        .0
                });
                self.undo_step();
                Err(KinematicsError::CommandNotFinite { joint: k % N })
            }
        }
    }

    fn step_state(&self) -> StepState<N> {
        StepState {
            command: self.command,
            v_min: self.v_min,
            elapsed_s: self.elapsed_s,
        }
    }

    /// Puts the controller back as it was before its last step (for a caller whose step of
    /// several arms failed part way); after a failed step it changes nothing.
    pub fn undo_step(&mut self) {
        let StepState {
            command,
            v_min,
            elapsed_s,
        } = self.before_step;
        (self.command, self.v_min, self.elapsed_s) = (command, v_min, elapsed_s);
    }

    fn rmpc(
        &mut self,
        s: &ControlSettings,
        target: &HandTarget,
        dt: f64,
        slowdown: f64,
    ) -> Result<StepInfo, KinematicsError> {
        let previous = self.command.q;
        // Warm start extrapolated along the last velocity: one Gauss-Newton step usually lands.
        let warm = (previous + self.command.qd * dt).zip_zip_map(&self.lower, &self.upper, |q, lo, hi| q.clamp(lo, hi));
        let mut next = previous;
        // A near miss (a target just out of reach, a solve that stalls by a hair above its
        // tolerance near a singularity) is commanded as the best answer found, as RMRC and RMAC
        // command what they can: the health checks judge how far the hand is off (a review:
        // a 7.7e-10 m miss stopped the run even with strict=False). A target too far for any
        // finite answer stays an error.
        let (iterations, converged) =
            match self
                .ik
                .solve(&self.chain, &target.pose, warm.as_slice(), &s.ik, next.as_mut_slice())
            {
                Ok(report) => (report.iterations, true),
                Err(KinematicsError::IkNotConverged {
                    iterations,
                    residual_m,
                    residual_rad,
                    ..
                }) if residual_m.is_finite() && residual_rad.is_finite() => (iterations, false),
                Err(e) => return Err(e),
            };
        let mut info = StepInfo {
            ik_iterations: iterations,
            ..StepInfo::default()
        };
        // Keep joint speeds within limits by shortening the step (the pose then lags, visibly).
        let scale = ((next - previous) / dt).component_div(&self.speed).amax().max(slowdown);
        if scale > 1.0 {
            next = previous + (next - previous) / scale;
            info.velocity_saturated = true;
        }
        // Velocity and acceleration that go with the new pose, for motor feed-forward. The
        // solver already holds the Jacobian at its answer unless the step was shortened or the
        // solve missed.
        if info.velocity_saturated || !converged {
            self.chain
                .jacobian_into(next.as_slice(), JacobianFrame::Base, &mut self.j)?;
        } else {
            self.j.copy_from(self.ik.jacobian());
        }
        let f = self.factor(&s.damping);
        let mut qd_new = self.j.transpose() * f.chol.solve(&target.twist);
        // The rate commanded with the pose is within the speed limits too (a review: a fast
        // target gave rates of 1.6x the limits while q itself kept to them), and slowed as
        // much as the step was, so both arms' rates agree (a review).
        let rate_scale = slow_down(&mut qd_new, &self.speed, scale.max(1.0));
        info.velocity_saturated |= rate_scale > 1.0;
        info.slowdown = scale.max(rate_scale).max(1.0);
        let (bias, _) = self.chain.bias_acceleration(next.as_slice(), qd_new.as_slice())?;
        let qdd_new = self.j.transpose() * f.chol.solve(&(target.acceleration - bias));
        info.sigma_min = f.sigma_min;
        info.damping = f.damping;
        self.command = ArmCommand {
            q: next,
            qd: qd_new,
            qdd: qdd_new,
        };
        Ok(info)
    }

    fn rmrc(
        &mut self,
        s: &ControlSettings,
        target: &HandTargets,
        q: &SVector<f64, N>,
        dt: f64,
        slowdown: f64,
    ) -> Result<StepInfo, KinematicsError> {
        // Feedback on the measured pose now; feed-forward through the Jacobian at the predicted
        // middle of the period (midpoint rule), unless the paper's Euler form is asked for.
        let (feed_forward, q_lin) = match s.discretization {
            Discretization::Midpoint => (&target.mid, q + self.command.qd * (0.5 * dt)),
            Discretization::Euler => (&target.start, *q),
        };
        let tool = self.chain.fk(q.as_slice())?;
        let e = pose_error(&target.start.pose, &tool);
        self.chain
            .jacobian_into(q_lin.as_slice(), JacobianFrame::Base, &mut self.j)?;
        let f = self.factor(&s.damping);
        let x = feed_forward.twist + e * s.gains.velocity_kp_per_s;
        let mut z = SVector::<f64, N>::zeros();
        if Self::REDUNDANT && s.null_space != NullSpace::None && s.gains.null_gain != 0.0 {
            z = self.objective_gradient(s.null_space, &q_lin) * (s.gains.null_gain * s.null_weight(self.elapsed_s));
        }
        let mut qd_new = self.j.transpose() * f.chol.solve(&x) + self.project_null(&f, &z);
        let mut info = StepInfo {
            sigma_min: f.sigma_min,
            damping: f.damping,
            ..StepInfo::default()
        };
        if Self::REDUNDANT && s.saturate_in_null_space {
            // This period's joint-rate bounds: the speed limits and what keeps q within limits.
            let (lo, hi) = self.bounds(|i| {
                let q = self.command.q[i];
                (
                    (-self.speed[i]).max((self.lower[i] - q) / dt),
                    self.speed[i].min((self.upper[i] - q) / dt),
                )
            });
            if let Some(u) = self.solve_within(&f, &x, &z, &SVector::zeros(), &lo, &hi, qd_new) {
                qd_new = u;
                info.velocity_saturated = true;
            }
        }
        info.slowdown = slow_down(&mut qd_new, &self.speed, slowdown);
        info.velocity_saturated |= info.slowdown > 1.0;
        let mut q_new = self.command.q + qd_new * dt;
        info.position_saturated = self.clamp_position(&mut q_new, &mut qd_new);
        let qdd = (qd_new - self.command.qd) / dt;
        self.command = ArmCommand {
            q: q_new,
            qd: qd_new,
            qdd,
        };
        Ok(info)
    }

    fn rmac(
        &mut self,
        s: &ControlSettings,
        target: &HandTargets,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        dt: f64,
        slowdown: f64,
    ) -> Result<StepInfo, KinematicsError> {
        // Errors from the measured state now; J, J̇q̇ and the desired acceleration at the
        // predicted middle of the period, where a constant q̈ best matches the motion.
        let (twist, tool) = self.chain.tool_twist(q.as_slice(), qd.as_slice())?;
        let e = pose_error(&target.start.pose, &tool);
        let ed = target.start.twist - twist;
        let (feed_forward, q_lin, qd_lin) = match s.discretization {
            Discretization::Midpoint => {
                let qdd_prev = self.command.qdd;
                (
                    &target.mid,
                    q + qd * (0.5 * dt) + qdd_prev * (0.125 * dt * dt),
                    qd + qdd_prev * (0.5 * dt),
                )
            }
            Discretization::Euler => (&target.start, *q, *qd),
        };
        let (bias, _) =
            self.chain
                .jacobian_and_bias_into(q_lin.as_slice(), qd_lin.as_slice(), JacobianFrame::Base, &mut self.j)?;
        let f = self.factor(&s.damping);
        let x =
            feed_forward.acceleration - bias + ed * s.gains.acceleration_kd_per_s + e * s.gains.acceleration_kp_per_s2;
        let mut qdd = self.j.transpose() * f.chol.solve(&x);
        let mut z = SVector::<f64, N>::zeros();
        if Self::REDUNDANT {
            z -= qd_lin * s.gains.null_damping_per_s;
        }
        let z_damping = z;
        if Self::REDUNDANT && s.null_space != NullSpace::None && s.gains.null_gain != 0.0 {
            z += self.objective_gradient(s.null_space, &q_lin) * (s.gains.null_gain * s.null_weight(self.elapsed_s));
        }
        if z.iter().any(|v| *v != 0.0) {
            qdd += self.project_null(&f, &z);
        }
        let mut info = StepInfo {
            sigma_min: f.sigma_min,
            damping: f.damping,
            ..StepInfo::default()
        };
        let ArmCommand {
            q: q_cmd, qd: qd_cmd, ..
        } = self.command;
        if Self::REDUNDANT && s.saturate_in_null_space {
            // Joint-acceleration bounds that keep q̇ within the speed limits and q within its
            // limits at the end of the period (q + q̇ Δt + ½ q̈ Δt²).
            let (lo, hi) = self.bounds(|i| {
                let (q, v, h) = (q_cmd[i], qd_cmd[i], 0.5 * dt * dt);
                (
                    ((-self.speed[i] - v) / dt).max((self.lower[i] - q - v * dt) / h),
                    ((self.speed[i] - v) / dt).min((self.upper[i] - q - v * dt) / h),
                )
            });
            // With no feasible set, the null-space damping stays and the objective yields to
            // the task.
            if let Some(u) = self.solve_within(&f, &x, &z, &z_damping, &lo, &hi, qdd) {
                qdd = u;
                info.velocity_saturated = true;
            }
        }
        let mut q_new = q_cmd + qd_cmd * dt + qdd * (0.5 * dt * dt);
        let mut qd_new = qd_cmd + qdd * dt;
        info.slowdown = slow_down(&mut qd_new, &self.speed, slowdown);
        if info.slowdown > 1.0 {
            info.velocity_saturated = true;
            // The position follows the limited rates (the constant acceleration that reaches
            // them), not the unlimited q̈, which would move q faster than any joint may.
            q_new = q_cmd + (qd_cmd + qd_new) * (0.5 * dt);
        }
        info.position_saturated = self.clamp_position(&mut q_new, &mut qd_new);
        let qdd_applied = (qd_new - qd_cmd) / dt;
        self.command = ArmCommand {
            q: q_new,
            qd: qd_new,
            qdd: qdd_applied,
        };
        Ok(info)
    }

    /// Factorises `J Jᵀ + λ² I` for the current `self.j`, estimating σ_min by three steps of
    /// inverse iteration warm-started from the last step (the eigenvector moves slowly).
    fn factor(&mut self, d: &Damping) -> Factor {
        let a: Matrix6<f64> = self.j * self.j.transpose();
        let undamped = a.cholesky();
        let sigma_min = match &undamped {
            Some(c) => {
                let mut v = self.v_min;
                for _ in 0..3 {
                    let y = c.solve(&v);
                    let n = y.norm();
                    if !(n > 0.0 && n.is_finite()) {
                        break;
                    }
                    v = y / n;
                }
                self.v_min = v;
                v.dot(&(a * v)).max(0.0).sqrt()
            }
            None => 0.0,
        };
        let damping = if sigma_min < d.sigma_threshold {
            let r = sigma_min / d.sigma_threshold;
            d.max_damping * (1.0 - r * r).max(0.0).sqrt()
        } else {
            0.0
        };
        let chol = match undamped {
            Some(c) if damping == 0.0 => c,
            _ => (a + Matrix6::identity() * (damping * damping))
                .cholesky()
                // Only reachable with λ = 0 and a numerically singular J Jᵀ; tiny damping fixes it.
                .or_else(|| (a + Matrix6::identity() * 1e-12).cholesky())
                .unwrap_or_else(|| nalgebra::Cholesky::new_unchecked(Matrix6::identity())),
        };
        Factor {
            chol,
            sigma_min,
            damping,
        }
    }

    /// Per-joint bounds `(lo, hi)` from `f(i)`; an empty interval (a state already past a limit)
    /// becomes the point nearest to it, so the solve still has an answer.
    fn bounds(&self, f: impl Fn(usize) -> (f64, f64)) -> (SVector<f64, N>, SVector<f64, N>) {
        let (mut lo, mut hi) = (SVector::<f64, N>::zeros(), SVector::<f64, N>::zeros());
        for i in 0..N {
            let (l, h) = f(i);
            (lo[i], hi[i]) = if l <= h { (l, h) } else { (0.5 * (l + h), 0.5 * (l + h)) };
        }
        (lo, hi)
    }

    /// Saturation in the null space (after Flacco, De Luca and Khatib, "Control of redundant
    /// robots under hard joint constraints: saturation in the null space", IEEE TRO 2015). When
    /// `first = J⁺x + (I − J⁺J) z` puts a joint outside `[lo, hi]`, the joint the task meets
    /// first is fixed at the bound it passes, its column taken out of J, and the task and the
    /// null-space motion re-solved with the others: `u = u_S + J_W⁺ (x − J u_S) + (I − J_W⁺ J_W) z_W`.
    /// "Meets first": writing `u(s) = s·a + b` (`a = J_W⁺ x`) for the task scaled by s, the free
    /// joint whose bound caps s lowest (Flacco's critical joint; if none caps it below 1, the one
    /// that needs s > 1). At most N − 6 joints are fixed (the task needs six); the first set
    /// within the bounds is the answer.
    ///
    /// When no set is (a target far beyond what the limits allow in one period), the task alone,
    /// saturated the same way, plus `z_kept` (what the caller keeps of its null-space motion
    /// then) within the free joints' null space, `β (I − J_W⁺ J_W) z_W`, with the largest β in
    /// [0, 1] that keeps the bounds; when not even the task alone fits, `J⁺x`, which the caller's
    /// uniform slow-down scales keeping its direction. (Before session 22 the last set's
    /// solution was kept: the rates reversed at full speed every period and the hand stalled; the
    /// paper's best scaled task among the sets switched sets from period to period too; both
    /// found by reviews.) None when `first` is within the bounds.
    #[allow(clippy::too_many_arguments)]
    fn solve_within(
        &self,
        f: &Factor,
        x: &Vector6<f64>,
        z: &SVector<f64, N>,
        z_kept: &SVector<f64, N>,
        lo: &SVector<f64, N>,
        hi: &SVector<f64, N>,
        first: SVector<f64, N>,
    ) -> Option<SVector<f64, N>> {
        if within(&first, lo, hi) {
            return None;
        }
        // The task and the null-space motion together, while a set of joints meets both.
        if let Some(found) = self.saturate(f, x, z, lo, hi, first) {
            return Some(found.u);
        }
        // None does: the task first, saturated on its own.
        let task = self.j.transpose() * f.chol.solve(x);
        let Saturated { u, chol, fixed } = if within(&task, lo, hi) {
            Saturated {
                u: task,
                chol: f.chol,
                fixed: [false; N],
            }
        } else {
            match self.saturate(f, x, &SVector::zeros(), lo, hi, task) {
                Some(found) => found,
                // No set meets the whole task: the task alone, for the uniform slow-down.
                None => return Some(task),
            }
        };
        if z_kept.iter().all(|v| *v == 0.0) {
            return Some(u);
        }
        // Then the null-space motion kept, in the null space of the joints left free, scaled
        // down to the bounds: u + β (I − J_W⁺ J_W) z_W, the largest β in [0, 1].
        let mut j_w = self.j;
        let mut z_w = *z_kept;
        for k in (0..N).filter(|&k| fixed[k]) {
            j_w.column_mut(k).fill(0.0);
            z_w[k] = 0.0;
        }
        let null = z_w - j_w.transpose() * chol.solve(&(j_w * z_w));
        let mut beta = 1.0_f64;
        for i in (0..N).filter(|&i| !fixed[i]) {
            let room = if null[i] > 0.0 {
                (hi[i] - u[i]) / null[i]
            } else if null[i] < 0.0 {
                (lo[i] - u[i]) / null[i]
            } else {
                continue;
            };
            beta = beta.min(room.max(0.0));
        }
        Some(u + null * beta)
    }

    /// The joints fixed one by one, as [`Self::solve_within`] says, from `first` = `J⁺x` plus
    /// the null-space motion `z` (zero for the task alone), outside the bounds: the solution,
    /// the factor of `J_W J_Wᵀ + λ² I` and the fixed joints, or None when no set meets it all.
    fn saturate(
        &self,
        f: &Factor,
        x: &Vector6<f64>,
        z: &SVector<f64, N>,
        lo: &SVector<f64, N>,
        hi: &SVector<f64, N>,
        first: SVector<f64, N>,
    ) -> Option<Saturated<N>> {
        let tol = |i: usize| within_tolerance(lo[i], hi[i]);
        let outside = |u: &SVector<f64, N>, fixed: &[bool; N]| {
            (0..N).any(|i| !fixed[i] && (lo[i] - u[i]).max(u[i] - hi[i]) > tol(i))
        };
        let mut fixed = [false; N];
        let lambda_sq = f.damping * f.damping;
        let mut u_s = SVector::<f64, N>::zeros();
        let mut j_w = self.j;
        let mut chol = f.chol;
        let mut n_fixed = 0;
        let mut u = first;
        loop {
            if n_fixed > 0 && !outside(&u, &fixed) {
                // Without damping, a set whose J_W has lost rank (the elbow fixed: shoulder and
                // wrist alone cannot change the reach) still factors, by rounding, into an
                // answer that misses the task by far (a review: 545 in a hand acceleration of
                // 9 m/s², so the chain opened by millimetres). Such a set meets nothing.
                if lambda_sq == 0.0 && (self.j * u - x).norm() > TASK_MISS_REL * (1.0 + x.norm()) {
                    return None;
                }
                return Some(Saturated { u, chol, fixed });
            }
            // u(s) = s·a + b with this set; u(1) = a + b is `u`.
            let a = j_w.transpose() * chol.solve(x);
            let b = u - a;
            // The range of s that keeps every free joint within its bounds, with the joints
            // that cap it from above (the first to reach a bound as s grows) and from below.
            let (mut s_min, mut s_max) = (f64::NEG_INFINITY, f64::INFINITY);
            let (mut capping, mut raising) = (None, None);
            for i in (0..N).filter(|&i| !fixed[i]) {
                let (l, h) = if a[i] > 0.0 {
                    ((lo[i] - b[i]) / a[i], (hi[i] - b[i]) / a[i])
                } else if a[i] < 0.0 {
                    ((hi[i] - b[i]) / a[i], (lo[i] - b[i]) / a[i])
                } else if b[i] < lo[i] - tol(i) || b[i] > hi[i] + tol(i) {
                    (f64::INFINITY, f64::NEG_INFINITY) // outside at any scale
                } else {
                    continue;
                };
                if raising.is_none() || l > s_min {
                    (s_min, raising) = (l, Some(i));
                }
                if capping.is_none() || h < s_max {
                    (s_max, capping) = (h, Some(i));
                }
            }
            // u(1) is outside: either a joint passes a bound below s = 1 (fix the first to),
            // or one needs more than the full task to come within its bounds.
            let critical = if s_max < 1.0 { capping } else { raising };
            let Some(i) = critical else { break };
            if N - n_fixed <= 6 {
                break;
            }
            // Fix the critical joint at the bound it is past at s = 1.
            fixed[i] = true;
            n_fixed += 1;
            u_s[i] = u[i].clamp(lo[i], hi[i]);
            j_w.column_mut(i).fill(0.0);
            let m: Matrix6<f64> = j_w * j_w.transpose() + Matrix6::identity() * lambda_sq;
            // Removing columns can leave J_W J_Wᵀ singular (λ = 0 and a degenerate remainder):
            // leave it to the uniform slow-down then.
            let Some(c) = m.cholesky() else { break };
            chol = c;
            let mut z_w = *z;
            for k in (0..N).filter(|&k| fixed[k]) {
                z_w[k] = 0.0;
            }
            let task = j_w.transpose() * chol.solve(&(x - self.j * u_s));
            let null = z_w - j_w.transpose() * chol.solve(&(j_w * z_w));
            u = u_s + task + null;
        }
        // No set meets the full task.
        None
    }

    /// `(I − J⁺J) z` with the same damped inverse.
    fn project_null(&self, f: &Factor, z: &SVector<f64, N>) -> SVector<f64, N> {
        z - self.j.transpose() * f.chol.solve(&(self.j * z))
    }

    /// Gradient of the null-space objective at `q` (uses `self.j` at `q`).
    fn objective_gradient(&self, which: NullSpace, q: &SVector<f64, N>) -> SVector<f64, N> {
        match which {
            NullSpace::None => SVector::zeros(),
            // −∇ of ½ Σ ((q − mid)/half_range)²
            NullSpace::JointCentring => -(q - self.mid).component_mul(&self.inv_half_range_sq),
            NullSpace::Manipulability => log_manipulability_gradient(&self.j),
        }
    }

    /// Clips `q` to the limits; a clipped joint stops (its q̇ becomes 0).
    fn clamp_position(&self, q: &mut SVector<f64, N>, qd: &mut SVector<f64, N>) -> bool {
        let mut hit = false;
        for i in 0..N {
            if q[i] < self.lower[i] || q[i] > self.upper[i] {
                q[i] = q[i].clamp(self.lower[i], self.upper[i]);
                qd[i] = 0.0;
                hit = true;
            }
        }
        hit
    }
}

/// How far past a bound `[lo, hi]` still counts as within it (rounding).
fn within_tolerance(lo: f64, hi: f64) -> f64 {
    1e-12 * (1.0 + lo.abs().max(hi.abs()))
}

/// Whether every entry of `u` is within its bounds (to [`within_tolerance`]).
fn within<const N: usize>(u: &SVector<f64, N>, lo: &SVector<f64, N>, hi: &SVector<f64, N>) -> bool {
    (0..N).all(|i| (lo[i] - u[i]).max(u[i] - hi[i]) <= within_tolerance(lo[i], hi[i]))
}

/// The largest miss `|J u − x|`, relative to `1 + |x|`, of an undamped saturated solution that
/// is taken as meeting the task (rounding on a well-conditioned J_W is about 1e-13).
const TASK_MISS_REL: f64 = 1e-8;

/// Divides `qd` by the larger of `slowdown` and what keeps every joint within `speed`, when
/// that is above 1; returns the factor (1: unchanged).
fn slow_down<const N: usize>(qd: &mut SVector<f64, N>, speed: &SVector<f64, N>, slowdown: f64) -> f64 {
    let ratio = qd.abs().component_div(speed).amax().max(slowdown);
    if ratio > 1.0 {
        *qd /= ratio;
        ratio
    } else {
        1.0
    }
}

/// Scales `qd` down uniformly so no joint exceeds its speed limit; true if it had to.
fn limit_speed<const N: usize>(qd: &mut SVector<f64, N>, speed: &SVector<f64, N>) -> bool {
    let ratio = qd.abs().component_div(speed).amax();
    if ratio > 1.0 {
        *qd /= ratio;
        true
    } else {
        false
    }
}

/// ∇ log w of Yoshikawa's manipulability w = sqrt(det(J Jᵀ)), from the geometric Jacobian
/// alone: ∂ log w / ∂q_i = Σ_j M_j · ∂J_j/∂q_i with M = (J Jᵀ)⁻¹ J and, for revolute joints,
/// ∂J_j/∂q_i = [z_i × Jv_j ; z_i × z_j] for i ≤ j and [z_j × Jv_i ; 0] for i > j.
pub fn log_manipulability_gradient<const N: usize>(j: &SMatrix<f64, 6, N>) -> SVector<f64, N> {
    let a: Matrix6<f64> = j * j.transpose();
    let Some(chol) = a.cholesky() else {
        return SVector::zeros();
    };
    let m: SMatrix<f64, 6, N> = chol.solve(j);
    let lin = |k: usize| -> Vector3<f64> { j.fixed_view::<3, 1>(0, k).into_owned() };
    let ang = |k: usize| -> Vector3<f64> { j.fixed_view::<3, 1>(3, k).into_owned() };
    let mut g = SVector::<f64, N>::zeros();
    for i in 0..N {
        let zi = ang(i);
        let mut sum = 0.0;
        for k in 0..N {
            let (mv, mw) = (
                m.fixed_view::<3, 1>(0, k).into_owned(),
                m.fixed_view::<3, 1>(3, k).into_owned(),
            );
            if i <= k {
                sum += mv.dot(&zi.cross(&lin(k))) + mw.dot(&zi.cross(&ang(k)));
            } else {
                sum += mv.dot(&ang(k).cross(&lin(i)));
            }
        }
        g[i] = sum;
    }
    g
}
