//! The runner: each control period it samples the payload trajectory, resolves it through the
//! grasp, steps both arms' controllers, advances the engine and records the result.

use bimanual_kinematics::Pose;
use bimanual_kinematics::coordination::{Coordinator, JointState};
use bimanual_kinematics::wrench::GraspGeometry;
use nalgebra::SVector;

use crate::engine::{DOF, Engine};
use crate::error::SimError;
use crate::record::{Record, Sample};
use crate::setup::Setup;

/// A run in progress. `advance` runs a number of steps at a time, so callers can report
/// progress and honour Ctrl-C between chunks.
pub struct Runner {
    setup: Setup,
    engine: Box<dyn Engine>,
    coordinator: Coordinator<DOF>,
    record: Record,
    step: usize,
    last_qd: [SVector<f64, DOF>; 2],
    geometry: GraspGeometry,
}

impl Runner {
    pub fn new(setup: Setup, engine: Box<dyn Engine>) -> Result<Runner, SimError> {
        let coordinator = Coordinator::new(
            [&setup.chains[0], &setup.chains[1]],
            setup.grasp,
            setup.q0,
            setup.settings,
        )
        .map_err(|e| SimError::Setup(e.to_string()))?;
        let sensing = engine.sensing().is_some();
        let mut runner = Runner {
            record: Record::with_capacity(setup.n_steps + 1, sensing),
            last_qd: [SVector::zeros(); 2],
            geometry: GraspGeometry::new(&setup.grasp.payload_from_hand),
            setup,
            engine,
            coordinator,
            step: 0,
        };
        let desired = runner.setup.scenario.trajectory.sample(0.0).pose;
        runner.record_sample(0.0, &desired, &[Default::default(); 2], &[SVector::zeros(); 2])?;
        Ok(runner)
    }

    pub fn setup(&self) -> &Setup {
        &self.setup
    }

    pub fn engine(&self) -> &dyn Engine {
        &*self.engine
    }

    pub fn steps_done(&self) -> usize {
        self.step
    }

    pub fn steps_total(&self) -> usize {
        self.setup.n_steps
    }

    pub fn is_done(&self) -> bool {
        self.step >= self.setup.n_steps
    }

    pub fn record(&self) -> &Record {
        &self.record
    }

    pub fn into_record(self) -> Record {
        self.record
    }

    /// Time at the end of step `k` (s).
    fn time(&self, k: usize) -> f64 {
        k as f64 * self.setup.dt
    }

    /// Runs up to `max_steps` control periods; returns how many ran.
    pub fn advance(&mut self, max_steps: usize) -> Result<usize, SimError> {
        let end = (self.step + max_steps).min(self.setup.n_steps);
        let start = self.step;
        while self.step < end {
            self.one_step()?;
        }
        Ok(end - start)
    }

    fn one_step(&mut self) -> Result<(), SimError> {
        let dt = self.setup.dt;
        let (t, t_next) = (self.time(self.step), self.time(self.step + 1));
        let traj = &self.setup.scenario.trajectory;
        let (now, mid, next) = (traj.sample(t), traj.sample(t + 0.5 * dt), traj.sample(t_next));
        let measured = self.engine.joint_states();
        let info = self
            .coordinator
            .step(&now, &mid, &next, &measured, dt)
            .map_err(|(i, error)| SimError::Control {
                time_s: t,
                arm: arm_label(i),
                error,
            })?;
        let commands = [self.coordinator.command(0), self.coordinator.command(1)];
        self.engine.advance(commands, t, dt)?;
        let after = self.engine.joint_states();
        let qdd = [0, 1].map(|i| (after[i].qd - self.last_qd[i]) / dt);
        self.step += 1;
        self.record_sample(t_next, &next.pose, &info, &qdd)
    }

    fn record_sample(
        &mut self,
        t: f64,
        desired: &Pose,
        info: &[bimanual_kinematics::control::StepInfo; 2],
        qdd: &[SVector<f64, DOF>; 2],
    ) -> Result<(), SimError> {
        let state: [JointState<DOF>; 2] = self.engine.joint_states();
        for (i, s) in state.iter().enumerate() {
            if let Some(j) = s.q.iter().chain(s.qd.iter()).position(|v| !v.is_finite()) {
                return Err(SimError::Diverged {
                    time_s: t,
                    cause: format!("{} arm joint {} state is not finite", arm_label(i), j % DOF + 1),
                });
            }
        }
        let chains = &self.setup.chains;
        let hand = |i: usize| {
            chains[i].fk(state[i].q.as_slice()).map_err(|e| SimError::Diverged {
                time_s: t,
                cause: e.to_string(),
            })
        };
        let hands = [hand(0)?, hand(1)?];
        let grasp = self.coordinator.grasp();
        let by_arm = [
            grasp.payload_from_hand_pose(0, &hands[0]),
            grasp.payload_from_hand_pose(1, &hands[1]),
        ];
        let sensing = self.engine.sensing();
        let actual = match &sensing {
            Some(s) => s.payload_pose,
            None => grasp.payload_pose(&hands),
        };
        if let Some(s) = &sensing {
            // A physical payload this far off its path has been dropped or torn away.
            let off = (desired.translation.vector - actual.translation.vector).norm();
            if off > MAX_PAYLOAD_DEVIATION_M {
                let sat = s.torque_saturated[0] + s.torque_saturated[1];
                let why = if sat > 0 {
                    format!(", with {sat} joint(s) at their torque limit")
                } else {
                    String::new()
                };
                return Err(SimError::Diverged {
                    time_s: t,
                    cause: format!("the payload is {off:.3} m from its desired position{why}: the arms lost it"),
                });
            }
        }
        let residual = grasp.residual(&hands);
        let internal = sensing
            .as_ref()
            .map(|s| self.geometry.internal(&s.payload_pose, &s.on_payload));
        self.last_qd = [state[0].qd, state[1].qd];
        let commands = [self.coordinator.command(0), self.coordinator.command(1)];
        self.record.push(&Sample {
            t,
            state: &state,
            qdd,
            command: commands,
            desired,
            actual: &actual,
            by_arm: &by_arm,
            residual: &residual,
            info,
            sensing: sensing.as_ref(),
            internal: internal.as_ref(),
        });
        Ok(())
    }
}

/// A physics run stops when the payload is this far (m) from where it should be.
pub const MAX_PAYLOAD_DEVIATION_M: f64 = 0.05;

pub fn arm_label(i: usize) -> &'static str {
    if i == 0 { "left" } else { "right" }
}
