//! The runner: each control period it samples the payload trajectory, resolves it through the
//! grasp, steps both arms' controllers, advances the engine and records the result.

use bimanual_kinematics::Pose;
use bimanual_kinematics::coordination::JointState;
use bimanual_kinematics::wrench::GraspGeometry;

use crate::log::{JointValues, LogSample, RunLog};
use nalgebra::DVector;

use crate::controller::Controller;
use crate::engine::Engine;
use crate::engine::checks;
use crate::error::SimError;
use crate::health::{Health, Violation};
use crate::record::{Record, Sample};
use crate::setup::Setup;
use crate::summary::{Summary, SummaryBuilder};

/// A run in progress. `advance` runs a number of steps at a time, so callers can report
/// progress and honour Ctrl-C between chunks.
pub struct Runner {
    engine: Box<dyn Engine>,
    /// The controller (it holds the setup).
    controller: Controller,
    record: Record,
    step: usize,
    /// Joint rates at the last sample and the accelerations by difference (rad/s, rad/s²),
    /// sized once.
    last_qd: [DVector<f64>; 2],
    qdd: [DVector<f64>; 2],
    geometry: GraspGeometry,
    log: Option<RunLog>,
    health: Health,
    summary: SummaryBuilder,
    /// Keep every this many control periods in the record (None: keep none).
    record_stride: Option<usize>,
    /// Why the run can go no further (its first failure, or its record handed out), if so: a
    /// failed step leaves the world part-way through a period, and stepping on would append
    /// samples from after the failure to the record.
    ended: Option<String>,
}

impl Runner {
    /// A run of `setup` on `engine` without a log; sample 0 (t = 0) is recorded.
    pub fn new(setup: Setup, engine: Box<dyn Engine>) -> Result<Runner, SimError> {
        Runner::with_log(setup, engine, None)
    }

    /// A run that also writes every sample to an MCAP log (see [`crate::log`]).
    pub fn with_log(setup: Setup, engine: Box<dyn Engine>, log: Option<RunLog>) -> Result<Runner, SimError> {
        let sensing = engine.sensing().is_some();
        let control_rate_hz = setup.control_rate_hz;
        let kept = setup.record.samples(control_rate_hz, setup.n_steps);
        let dofs = [setup.chains[0].dof(), setup.chains[1].dof()];
        let geometry = GraspGeometry::new(&setup.grasp.payload_from_hand);
        let (health, record_stride) = (
            Health::new(setup.health, setup.strict),
            setup.record.stride(control_rate_hz),
        );
        let mut controller = Controller::new(setup)?;
        // The runner checks the engine's state after each step (strictly or not, as asked).
        controller.check_states(false);
        let mut runner = Runner {
            record: Record::try_with_capacity(kept, sensing, dofs)?,
            health,
            summary: SummaryBuilder::new(),
            record_stride,
            last_qd: dofs.map(DVector::zeros),
            qdd: dofs.map(DVector::zeros),
            geometry,
            log,
            controller,
            engine,
            step: 0,
            ended: None,
        };
        let desired = runner.setup().scenario.trajectory.sample(0.0).pose;
        // Sample 0 has no control step yet: its σ_min is the exact one at the start posture.
        let mut start = [bimanual_kinematics::control::StepInfo::default(); 2];
        for (i, info) in start.iter_mut().enumerate() {
            info.sigma_min = runner.controller.coordinator().arm(i).sigma_min_now()?;
        }
        runner.record_sample(0.0, &desired, &start)?;
        Ok(runner)
    }

    /// The run's setup.
    pub fn setup(&self) -> &Setup {
        self.controller.setup()
    }

    /// The engine being driven.
    pub fn engine(&self) -> &dyn Engine {
        &*self.engine
    }

    /// Control periods run so far.
    pub fn steps_done(&self) -> usize {
        self.step
    }

    /// Control periods of the whole run.
    pub fn steps_total(&self) -> usize {
        self.controller.setup().n_steps
    }

    /// Whether every control period has run.
    pub fn is_done(&self) -> bool {
        self.step >= self.controller.setup().n_steps
    }

    /// The samples kept so far.
    pub fn record(&self) -> &Record {
        &self.record
    }

    /// Moves the record out (what was kept so far). That ends the run: it cannot advance any
    /// further, and the record cannot be taken twice (both are [`SimError::Ended`]). The
    /// summary and the log stay available.
    pub fn take_record(&mut self) -> Result<Record, SimError> {
        const TAKEN: &str = "its record was already taken";
        if self.ended.as_deref() == Some(TAKEN) {
            return Err(SimError::Ended(TAKEN.into()));
        }
        self.ended = Some(TAKEN.into());
        Ok(std::mem::take(&mut self.record))
    }

    /// The record (what was kept so far), consuming the runner.
    pub fn into_record(self) -> Record {
        self.record
    }

    /// The paper's table over every control period so far, with the health violations.
    pub fn summary(&self) -> Summary {
        self.summary
            .summary(self.health.violations(), &self.controller.setup().arm_names)
    }

    /// Health thresholds exceeded so far (lenient runs; a strict run stops at the first).
    pub fn violations(&self) -> &[Violation] {
        self.health.violations()
    }

    /// Time simulated so far (s).
    pub fn time_s(&self) -> f64 {
        self.time(self.step)
    }

    /// Whether a log file is being written, and where it will be.
    pub fn log_path(&self) -> Option<&std::path::Path> {
        self.log.as_ref().and_then(|l| l.path())
    }

    /// The port of the live view, if the run serves one.
    pub fn live_port(&self) -> Option<u16> {
        self.log.as_ref().and_then(|l| l.live_port())
    }

    /// Finishes the log (if any) with `status` ("complete", "interrupted ...", "failed ...")
    /// and the run's summary, and returns where it is.
    pub fn finish_log(&mut self, status: &str) -> Result<Option<std::path::PathBuf>, SimError> {
        let Some(log) = self.log.take() else { return Ok(None) };
        let s = self.summary();
        let mut m = std::collections::BTreeMap::new();
        m.insert("status".to_string(), status.to_string());
        m.insert("samples".to_string(), s.samples.to_string());
        m.insert("end_time_s".to_string(), format!("{}", self.time_s()));
        m.insert("summary_table".to_string(), s.table());
        m.insert("summary".to_string(), s.to_json());
        log.finish(m)
    }

    /// Time at the end of step `k` (s).
    fn time(&self, k: usize) -> f64 {
        k as f64 * self.controller.setup().control_period_s
    }

    /// Whether sample `k` (0 = the start) goes into the record.
    fn keeps(&self, k: usize) -> bool {
        self.record_stride
            .is_some_and(|stride| k.is_multiple_of(stride) || k == self.controller.setup().n_steps)
    }

    /// Runs up to `max_steps` control periods; returns how many ran.
    pub fn advance(&mut self, max_steps: usize) -> Result<usize, SimError> {
        if let Some(why) = &self.ended {
            return Err(SimError::Ended(why.clone()));
        }
        let end = self.step.saturating_add(max_steps).min(self.controller.setup().n_steps);
        let start = self.step;
        let outcome = (|| {
            while self.step < end {
                self.one_step()?;
            }
            Ok(end - start)
        })();
        if let Err(e) = &outcome {
            self.ended = Some(format!("it failed earlier ({e})"));
        }
        // The run pauses here (Python between chunks, a caller's loop): a live view sees every
        // step so far, not only full batches.
        if let Some(log) = &mut self.log {
            log.flush();
        }
        outcome
    }

    fn one_step(&mut self) -> Result<(), SimError> {
        let dt = self.controller.setup().control_period_s;
        let (t, t_next) = (self.time(self.step), self.time(self.step + 1));
        let measured = self.engine.joint_states();
        let info = self.controller.step(t, Some(measured))?;
        let next = self.controller.setup().scenario.trajectory.sample(t_next);
        let commands = [self.controller.command(0), self.controller.command(1)];
        self.engine.advance(commands, t, dt)?;
        let after = self.engine.joint_states();
        for ((qdd, last), now) in self.qdd.iter_mut().zip(&self.last_qd).zip(after) {
            // In place: (q̇_after − q̇_last) / dt.
            qdd.copy_from(&now.qd);
            *qdd -= last;
            *qdd /= dt;
        }
        self.step += 1;
        self.record_sample(t_next, &next.pose, &info)
    }

    fn record_sample(
        &mut self,
        t: f64,
        desired: &Pose,
        info: &[bimanual_kinematics::control::StepInfo; 2],
    ) -> Result<(), SimError> {
        let state: [&JointState; 2] = self.engine.joint_states();
        for (i, s) in state.iter().enumerate() {
            if let Some(j) = s.q.iter().chain(s.qd.iter()).position(|v| !v.is_finite()) {
                return Err(SimError::Diverged {
                    time_s: t,
                    arm: Some(self.controller.setup().arm_names[i].clone()),
                    cause: format!(
                        "arm {:?}: joint {} state is not finite",
                        self.controller.setup().arm_names[i],
                        j % s.q.len() + 1
                    ),
                });
            }
        }
        let chains = &self.controller.setup().chains;
        // Arm i's hand at joint angles q.
        let fk = |i: usize, q: &[f64]| {
            chains[i].fk(q).map_err(|e| SimError::Diverged {
                time_s: t,
                arm: Some(self.controller.setup().arm_names[i].clone()),
                cause: e.to_string(),
            })
        };
        let hand = |i: usize| fk(i, state[i].q.as_slice());
        let sensing = self.engine.sensing();
        // A physics engine has the hands already, from the same joints (no second FK per step).
        let hands = match sensing {
            Some(s) => s.tool_pose,
            None => [hand(0)?, hand(1)?],
        };
        let grasp = self.controller.grasp();
        let by_arm = [
            grasp.ref_from_payload_via_hand(0, &hands[0]),
            grasp.ref_from_payload_via_hand(1, &hands[1]),
        ];
        let actual = match sensing {
            Some(s) => s.payload_pose,
            None => grasp.payload_pose(&hands),
        };
        if let Some(s) = sensing {
            // A physical payload this far off its path has been dropped or torn away.
            let offsets = &self.controller.setup().scenario.grasp_offset_m;
            checks::payload_on_path(
                t,
                desired,
                &actual,
                s.torque_saturated[0] + s.torque_saturated[1],
                offsets,
            )?;
        }
        let residual = grasp.residual(&hands);
        self.health
            .check(t, desired, &by_arm, &residual, &self.controller.setup().arm_names)
            .map_err(|e| with_torque_context(e, sensing))?;
        // A physics engine's weld holds the hands together however the commands disagree, so
        // the commanded hands are checked as well, where a limit or the singularity damping
        // shaped a command (elsewhere both follow one payload motion exactly; a review: two
        // arms fought through the payload with 45 N, silently, where the kinematic engine
        // stopped). Commands closed on the measured joints disagree by design (each arm
        // corrects its own measured error; the internal force shows what that costs), so they
        // are not (a second review: the check then passed or failed a run on whether the
        // damping happened to be on, not on the gap).
        let shaped = |i: &bimanual_kinematics::control::StepInfo| {
            i.velocity_saturated || i.position_saturated || i.damping > 0.0
        };
        let own_state_feedback =
            self.controller.coordinator().settings.feedback == bimanual_kinematics::control::Feedback::Commanded;
        if sensing.is_some() && own_state_feedback && info.iter().any(shaped) {
            let commanded = |i: usize| fk(i, self.controller.command(i).q);
            let command_residual = grasp.residual(&[commanded(0)?, commanded(1)?]);
            self.health
                .check_command(t, &command_residual, &self.controller.setup().arm_names)
                .map_err(|e| with_torque_context(e, sensing))?;
        }
        let internal = sensing.map(|s| self.geometry.internal(&s.payload_pose, &s.on_payload));
        for (last, now) in self.last_qd.iter_mut().zip(state) {
            last.copy_from(&now.qd);
        }
        let commands = [self.controller.command(0), self.controller.command(1)];
        let sample = Sample {
            t,
            state,
            qdd: &self.qdd,
            command: commands,
            desired,
            actual: &actual,
            by_arm: &by_arm,
            residual: &residual,
            info,
            sensing,
            internal: internal.as_ref(),
        };
        let row = sample.summary_row();
        self.summary.add(&row);
        if self.keeps(self.step) {
            self.record.push(&sample);
        }
        if let Some(log) = &mut self.log {
            let arr = |v: [&DVector<f64>; 2]| [JointValues::new(v[0].as_slice()), JointValues::new(v[1].as_slice())];
            let w6 = |w: [nalgebra::Vector6<f64>; 2]| -> [[f64; 6]; 2] { [w[0].into(), w[1].into()] };
            log.push(LogSample {
                t,
                q: arr([&state[0].q, &state[1].q]),
                qd: Some(arr([&state[0].qd, &state[1].qd])),
                joint_torque_nm: sensing.map(|s| arr([&s.joint_torque_nm[0], &s.joint_torque_nm[1]])),
                desired: *desired,
                actual,
                euler_error_deg: row.euler_error_deg,
                wrench_sensor: sensing.map(|s| w6([s.wrist_wrench[0].in_sensor, s.wrist_wrench[1].in_sensor])),
                wrench_torso: sensing.map(|s| w6([s.wrist_wrench[0].in_torso, s.wrist_wrench[1].in_torso])),
                internal: internal.map(|i| [i.squeeze_n, i.force_norm_n, i.moment_norm_nm]),
            })?;
        }
        Ok(())
    }
}

/// On a physics engine, a health violation while joints are at their torque limit says so:
/// that is usually why.
fn with_torque_context(mut e: SimError, sensing: Option<&crate::engine::Sensing>) -> SimError {
    let saturated = sensing.map_or(0, |s| s.torque_saturated[0] + s.torque_saturated[1]);
    if let SimError::Unhealthy { message, .. } = &mut e
        && saturated > 0
    {
        message.push_str(&format!(" ({saturated} joint(s) at their torque limit)"));
    }
    e
}
