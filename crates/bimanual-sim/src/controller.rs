//! The coordinated dual-arm controller for a loop someone else runs: each control period it
//! takes the time (and, if the loop has them, the measured joints), resolves the payload's
//! desired motion through the grasp into both hands' targets and steps both arms'
//! resolved-motion controllers. The runner ([`crate::Runner`]) drives exactly this type against
//! our engines; a user's loop drives it against a real robot or another simulator.
//!
//! Timing: `step(t)` computes the command for the control period `[t, t + Δt]`, Δt the setup's
//! control period; successive calls must not go back in time.

use bimanual_kinematics::KinematicsError;
use bimanual_kinematics::arm_control::CommandView;
use bimanual_kinematics::closed_chain::Grasp;
use bimanual_kinematics::control::HandTargets;
use bimanual_kinematics::control::StepInfo;
use bimanual_kinematics::coordination::{Coordinator, JointState};
use bimanual_kinematics::trajectory::MotionState;

use crate::error::{SimError, short};
use crate::health::Health;
use crate::setup::Setup;

/// The coordinated controller of one robot, grasp and trajectory.
#[derive(Debug, Clone)]
pub struct Controller {
    setup: Setup,
    coordinator: Coordinator,
    /// The time of the last step or reset (s); None before the first.
    last_t: Option<f64>,
    /// Whether `last_t` is a step's (a step may start at its reset's time, not at a step's).
    stepped: bool,
    /// The payload target of the last step or reset: its time, pose and whether it was streamed.
    target: Option<Target>,
    /// The measured state used when the caller gives none: the controller's own command.
    own: [JointState; 2],
    /// Check the commanded and measured hands against the grasp and the target each step;
    /// off for the runner, which checks every engine's state itself after the step.
    guard: Option<Health>,
}

/// The payload pose a controller aimed at, at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Target {
    /// When (s).
    pub t_s: f64,
    /// The desired payload pose then, root frame.
    pub pose: bimanual_kinematics::Pose,
    /// Whether it was a streamed target (`step_toward`, or `reset` at a given payload pose)
    /// rather than the scenario's motion.
    pub streamed: bool,
}

/// Refuses gains with which the controllers' error would grow every control period (a run
/// would otherwise fail later, on a health limit, without saying why).
fn check_gains(setup: &Setup) -> Result<(), SimError> {
    let (settings, dt) = (&setup.settings, setup.control_period_s);
    let Some(u) = settings.gains.unstable_at(settings.level, settings.discretization, dt) else {
        return Ok(());
    };
    let unit = match u.gain {
        "acceleration_kp_per_s2" => "/s²",
        _ => "/s",
    };
    // The bound on the gain is `bound / Δt`, so the rate must be at least `value / bound`.
    let bound = u.largest_stable * dt;
    let remedy = if bound > 0.0 {
        format!(
            "lower it to at most {} {unit} (scenario [control] {}) or raise the control rate to at least {} Hz",
            short(u.largest_stable),
            u.gain,
            short(u.value / bound)
        )
    } else {
        // K_p with K_d = 0: the constant-acceleration update grows at every rate.
        String::from("it needs acceleration_kd_per_s > 0 at any rate")
    };
    Err(SimError::Setup(format!(
        "control gain {} = {} {unit} at the control rate {} Hz (Δt = {dt} s) breaks {}: {}'s error would grow \
         every control period; {remedy}",
        u.gain,
        u.value,
        short(1.0 / dt),
        u.condition,
        settings.level.acronym(),
    )))
}

fn control_error(names: &[String; 2], t: f64, (i, error): (usize, KinematicsError)) -> SimError {
    SimError::Control {
        time_s: t,
        arm: names[i].clone(),
        error,
    }
}

impl Controller {
    /// A controller ready to step from the setup's initial posture at t = 0.
    pub fn new(setup: Setup) -> Result<Controller, SimError> {
        check_gains(&setup)?;
        let coordinator = Coordinator::new(
            [&setup.chains[0], &setup.chains[1]],
            setup.grasp,
            [&setup.q0[0], &setup.q0[1]],
            setup.settings,
        )?;
        let own = [JointState::at_rest(&setup.q0[0]), JointState::at_rest(&setup.q0[1])];
        let setup_health = setup.health;
        Ok(Controller {
            setup,
            coordinator,
            last_t: None,
            stepped: false,
            target: None,
            own,
            guard: Some(Health::new(setup_health, true)),
        })
    }

    /// Whether each step first checks the hands as last commanded and the measured joints it is
    /// given (on by default): each hand's payload against the target and the hands against
    /// their grasp, within the setup's health limits, or [`SimError::Unhealthy`] naming the arm.
    /// The runner turns it off (it checks the engine's state after each step, strictly or not
    /// as the run asks).
    pub fn check_states(&mut self, on: bool) {
        self.guard = on.then(|| Health::new(self.setup.health, true));
    }

    /// Hand `i`'s desired motion over the last step's period (start, middle, end), root frame.
    pub fn targets(&self, i: usize) -> &HandTargets {
        self.coordinator.targets(i)
    }

    /// The setup the controller was built from.
    pub fn setup(&self) -> &Setup {
        &self.setup
    }

    /// The coordinator that steps both arms' resolved-motion controllers.
    pub fn coordinator(&self) -> &Coordinator {
        &self.coordinator
    }

    /// The grasp the controller resolves through: each hand's `payload_from_hand` (the setup's,
    /// or the one a [`Controller::reset`] with `regrasp` took).
    pub fn grasp(&self) -> &Grasp {
        self.coordinator.grasp()
    }

    /// The current command of arm `i` (for the coming control period).
    pub fn command(&self, i: usize) -> CommandView<'_> {
        self.coordinator.command(i)
    }

    /// The control period (s).
    pub fn period_s(&self) -> f64 {
        self.setup.control_period_s
    }

    /// Restarts from the measured joints `q` (rad) and `qd` (rad/s) at time `t_s`. With
    /// `regrasp` the grasp is taken from the hands' poses at `q` relative to the desired payload
    /// pose at `t_s` (or `payload`, where the payload is now, for a streamed target); otherwise
    /// the hands must be on the setup's grasp (within the health grasp tolerance), or it is an
    /// error naming the arm.
    pub fn reset(
        &mut self,
        q: [&[f64]; 2],
        qd: [&[f64]; 2],
        t_s: f64,
        regrasp: bool,
        payload: Option<&bimanual_kinematics::Pose>,
    ) -> Result<(), SimError> {
        if !t_s.is_finite() {
            return Err(SimError::Setup(format!("t_s: must be a finite time, got {t_s:?}")));
        }
        let payload_given = payload.is_some();
        let payload = payload
            .copied()
            .unwrap_or_else(|| self.setup.scenario.trajectory.sample(t_s).pose);
        let hand = |i: usize| {
            self.setup.chains[i]
                .fk(q[i])
                .map_err(|e| control_error(&self.setup.arm_names, t_s, (i, e)))
        };
        let hands = [hand(0)?, hand(1)?];
        let grasp = if regrasp {
            Grasp::from_poses(&payload, &hands)
        } else {
            crate::health::check_grasp(
                &self.setup.health,
                &payload,
                &self.setup.grasp.payload_from_hand,
                &hands,
                &self.setup.arm_names,
            )
            .map_err(|why| {
                let why = match payload_given {
                    true => why.replace("at the start pose", "at the given payload_pose"),
                    false => why,
                };
                SimError::Setup(format!("q: {why}"))
            })?;
            self.setup.grasp
        };
        self.coordinator
            .reset(q, qd, grasp)
            .map_err(|e| control_error(&self.setup.arm_names, t_s, e))?;
        for i in 0..2 {
            self.own[i].q.copy_from_slice(q[i]);
            self.own[i].qd.copy_from_slice(qd[i]);
        }
        // The loop starts where it was reset: a first step before that is time going back.
        self.last_t = Some(t_s);
        self.stepped = false;
        self.target = Some(Target {
            t_s,
            pose: payload,
            streamed: payload_given,
        });
        Ok(())
    }

    /// The payload target of the last step (or of the reset, before the first step).
    pub fn target(&self) -> Option<&Target> {
        self.target.as_ref()
    }

    fn check_time(&self, t_s: f64) -> Result<(), SimError> {
        if !t_s.is_finite() {
            return Err(SimError::Setup(format!("t_s: must be a finite time, got {t_s:?}")));
        }
        if let Some(last) = self.last_t
            && t_s < last
        {
            return Err(SimError::Setup(format!(
                "t_s: time went backwards, from {last:?} s (the last step or reset) to {t_s:?} s"
            )));
        }
        // Each step commands one control period ahead: the same instant twice would command
        // two periods' motion for one (a review: the command crept on while t_s stood still).
        // Nor may steps come much faster than the period (a review: 59 steps within 6e-11 s
        // moved the joints 2.4e-3 rad ahead of the target). A quarter of a period leaves room
        // for a loop's jitter (a second review: one tick 0.3 period late and the next 0.25 early
        // are 0.45 apart); a late step is allowed (documented: one period per call).
        let period = self.setup.control_period_s;
        if self.stepped
            && let Some(last) = self.last_t
            && t_s - last < 0.25 * period
        {
            let when = if t_s == last {
                format!("t_s: {t_s:?} s was stepped already")
            } else {
                format!(
                    "t_s: {t_s:?} s is only {:?} s after the last step ({last:?} s)",
                    t_s - last
                )
            };
            return Err(SimError::Setup(format!(
                "{when}; each step commands the next control period ({period:?} s), so step at least a \
                 quarter of a period later"
            )));
        }
        Ok(())
    }

    /// One control period from `t_s` along the scenario's payload trajectory, closing the loop on
    /// `measured` (None: on the controller's own command).
    pub fn step(&mut self, t_s: f64, measured: Option<[&JointState; 2]>) -> Result<[StepInfo; 2], SimError> {
        let dt = self.setup.control_period_s;
        let traj = &self.setup.scenario.trajectory;
        let (now, mid, next) = (traj.sample(t_s), traj.sample(t_s + 0.5 * dt), traj.sample(t_s + dt));
        self.step_along(t_s, &now, &mid, &next, measured, false)
    }

    /// One control period from `t_s` towards an online target (teleoperation, a planner): the
    /// payload's `pose`, twist `[v; ω]` and acceleration `[a; α]` now (root frame), carried to the
    /// middle and the end of the period at constant acceleration.
    pub fn step_toward(
        &mut self,
        t_s: f64,
        target: &MotionState,
        measured: Option<[&JointState; 2]>,
    ) -> Result<[StepInfo; 2], SimError> {
        let dt = self.setup.control_period_s;
        let (mid, next) = (target.extrapolate(0.5 * dt), target.extrapolate(dt));
        self.step_along(t_s, target, &mid, &next, measured, true)
    }

    fn step_along(
        &mut self,
        t_s: f64,
        now: &MotionState,
        mid: &MotionState,
        next: &MotionState,
        measured: Option<[&JointState; 2]>,
        streamed: bool,
    ) -> Result<[StepInfo; 2], SimError> {
        self.check_time(t_s)?;
        // The measured hands must be on their grasp and near their target.
        if let (Some(guard), Some(state)) = (&mut self.guard, measured) {
            let q = [state[0].q.as_slice(), state[1].q.as_slice()];
            check_state(
                guard,
                &self.setup,
                self.coordinator.grasp(),
                t_s,
                &now.pose,
                q,
                Checked::Measured,
            )?;
        }
        let dt = self.setup.control_period_s;
        let own = [&self.own[0], &self.own[1]];
        let info = self
            .coordinator
            .step(now, mid, next, measured.unwrap_or(own), dt)
            .map_err(|e| control_error(&self.setup.arm_names, t_s, e))?;
        if let Some(guard) = &mut self.guard {
            // The command is checked before it is given (a review: it was checked one step
            // later, so a command that opened the chain reached the robot): the hands it
            // commands must hold the payload on the period's end target. A streamed target
            // that jumps, or a limit that keeps one arm from following, fails here.
            let q = [self.coordinator.command(0).q, self.coordinator.command(1).q];
            let checked = check_state(
                guard,
                &self.setup,
                self.coordinator.grasp(),
                t_s + dt,
                &next.pose,
                q,
                Checked::Command,
            );
            if let Err(e) = checked {
                self.coordinator.undo_step();
                return Err(e);
            }
        }
        for i in 0..2 {
            let c = self.coordinator.command(i);
            self.own[i].q.copy_from_slice(c.q);
            self.own[i].qd.copy_from_slice(c.qd);
        }
        // Only a step that commanded moves the clock: a refused one leaves no trace.
        self.last_t = Some(t_s);
        self.stepped = true;
        self.target = Some(Target {
            t_s,
            pose: now.pose,
            streamed,
        });
        Ok(info)
    }
}

/// Which joint state a step checks.
#[derive(Clone, Copy)]
enum Checked {
    Command,
    Measured,
}

/// Joint states against the payload's desired motion `now`: the payload as each hand carries
/// it and the hands against each other, within the health limits (strict), or an error naming
/// what was checked and the arm.
fn check_state(
    guard: &mut Health,
    setup: &Setup,
    grasp: &Grasp,
    t_s: f64,
    desired: &bimanual_kinematics::Pose,
    q: [&[f64]; 2],
    checked: Checked,
) -> Result<(), SimError> {
    let hand = |i: usize| {
        setup.chains[i]
            .fk(q[i])
            .map_err(|e| control_error(&setup.arm_names, t_s, (i, e)))
    };
    let hands = [hand(0)?, hand(1)?];
    let by_arm = [
        grasp.ref_from_payload_via_hand(0, &hands[0]),
        grasp.ref_from_payload_via_hand(1, &hands[1]),
    ];
    guard
        .check(t_s, desired, &by_arm, &grasp.residual(&hands), &setup.arm_names)
        .map_err(|mut e| {
            if let SimError::Unhealthy { message, .. } = &mut e {
                // The run's advice (strict=False) does not apply to a loop: the health limits do.
                let what = message.split("; pass strict=False").next().unwrap_or_default();
                let (subject, why) = match checked {
                    Checked::Measured => (
                        "measured q: far from the command",
                        "a hand is off its grasp or its target",
                    ),
                    Checked::Command => (
                        "the command would leave the hands off their target or their grasp",
                        "a streamed target jumped, or a limit kept one arm from following and the chain opened; \
                         the previous command stands",
                    ),
                };
                *message = format!("{subject}: {what}; {why} (Controller(health={{...}}) sets the limits)");
            }
            e
        })
}

#[cfg(test)]
mod tests {
    #[test]
    fn short_keeps_six_significant_digits_and_no_trailing_zeros() {
        for (x, text) in [
            (40.0, "40"),
            (1.0 / 0.003, "333.333"),
            (12.5, "12.5"),
            (2e-7, "0.0000002"),
            (1e20, "100000000000000000000"),
            (0.0, "0"),
            (f64::INFINITY, "inf"),
        ] {
            assert_eq!(crate::error::short(x), text);
        }
    }
}
