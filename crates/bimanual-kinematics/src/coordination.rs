//! Coordinated control of two arms holding one payload: each control period the payload's
//! desired motion is resolved through the grasp into both hands' targets, and each arm's
//! resolved-motion controller follows its hand.

use nalgebra::DVector;

use crate::arm_control::{ArmControl, CommandView, arm_controller};
use crate::chain::Chain;
use crate::closed_chain::Grasp;
use crate::control::{ControlSettings, HandTargets, StepInfo};
use crate::error::KinematicsError;
use crate::trajectory::MotionState;

/// Measured joint state of one arm: angles (rad) and velocities (rad/s), one entry per joint.
#[derive(Debug, Clone, PartialEq)]
pub struct JointState {
    /// Joint angles (rad).
    pub q: DVector<f64>,
    /// Joint velocities (rad/s).
    pub qd: DVector<f64>,
}

impl JointState {
    /// At rest at `q`.
    pub fn at_rest(q: &[f64]) -> Self {
        JointState {
            q: DVector::from_column_slice(q),
            qd: DVector::zeros(q.len()),
        }
    }
}

/// Both arms' controllers and the grasp that couples them. The arms may have different joint
/// counts.
#[derive(Debug, Clone)]
pub struct Coordinator {
    /// Settings both arms' controllers use at every step (may be changed between steps).
    pub settings: ControlSettings,
    grasp: Grasp,
    arms: [Box<dyn ArmControl>; 2],
    /// Each hand's targets of the last step (at rest at the grasp before the first).
    targets: [HandTargets; 2],
    /// The targets before the last step ([`Self::undo_step`]).
    targets_before: [HandTargets; 2],
    /// Whether the last call was a step that succeeded, so that [`Self::undo_step`] has one to
    /// undo (after a failed step or a reset, an arm's own undo would go back a step further).
    undoable: bool,
}

impl Coordinator {
    /// Controllers for arms 0 (left) and 1 (right) starting at rest at `q0` (rad).
    pub fn new(
        chains: [&Chain; 2],
        grasp: Grasp,
        q0: [&[f64]; 2],
        settings: ControlSettings,
    ) -> Result<Self, KinematicsError> {
        let arms = [arm_controller(chains[0], q0[0])?, arm_controller(chains[1], q0[1])?];
        let at_rest = |i: usize| -> Result<HandTargets, KinematicsError> {
            let hand = chains[i].fk(q0[i])?;
            Ok(HandTargets::at_rest(hand))
        };
        let targets = [at_rest(0)?, at_rest(1)?];
        Ok(Coordinator {
            settings,
            grasp,
            arms,
            targets,
            targets_before: targets,
            undoable: false,
        })
    }

    /// The grasp that couples the hands to the payload.
    pub fn grasp(&self) -> &Grasp {
        &self.grasp
    }

    /// Restarts both arms from the joint state `q` (rad), `qd` (rad/s), with `grasp`.
    pub fn reset(&mut self, q: [&[f64]; 2], qd: [&[f64]; 2], grasp: Grasp) -> Result<(), (usize, KinematicsError)> {
        for i in 0..2 {
            self.arms[i].reset(q[i], qd[i]).map_err(|e| (i, e))?;
        }
        self.grasp = grasp;
        self.targets_before = self.targets;
        self.undoable = false;
        Ok(())
    }

    /// Arm `i`'s controller (0 left, 1 right); panics for any other `i`.
    pub fn arm(&self, i: usize) -> &dyn ArmControl {
        &*self.arms[i]
    }

    /// Arm `i`'s current joint command (for the coming control period); panics for `i` > 1.
    pub fn command(&self, i: usize) -> CommandView<'_> {
        self.arms[i].command()
    }

    /// Hand `i`'s desired motion at the start, middle and end of the last step's period, as
    /// the grasp resolved it.
    pub fn targets(&self, i: usize) -> &HandTargets {
        &self.targets[i]
    }

    /// One control period of length `dt`. `start`, `mid` and `end` are the payload's desired
    /// motion at the start, middle and end of the period (RMPC aims at `end`; RMRC and RMAC
    /// correct errors against `start` and feed forward `mid`).
    pub fn step(
        &mut self,
        start: &MotionState,
        mid: &MotionState,
        end: &MotionState,
        measured: [&JointState; 2],
        dt: f64,
    ) -> Result<[StepInfo; 2], (usize, KinematicsError)> {
        let (a, b, c) = (
            self.grasp.resolve(start),
            self.grasp.resolve(mid),
            self.grasp.resolve(end),
        );
        let mut info = [StepInfo::default(); 2];
        self.targets_before = self.targets;
        self.undoable = false;
        for i in 0..2 {
            self.targets[i] = HandTargets {
                start: a[i],
                mid: b[i],
                end: c[i],
            };
        }
        for i in 0..2 {
            match self.step_arm(i, measured[i], dt, 1.0) {
                Ok(step) => info[i] = step,
                Err(e) => return Err(self.step_failed(i, e, i == 1)),
            }
        }
        // The hands slow down together: an arm slowed less than the other by its speed limits
        // is stepped again with the other's factor, so both hands keep to one rigid motion of
        // the payload (a review: each arm slowed on its own and the commanded chain opened).
        let slowdown = info[0].slowdown.max(info[1].slowdown);
        for i in 0..2 {
            if info[i].slowdown < slowdown {
                self.arms[i].undo_step();
                match self.step_arm(i, measured[i], dt, slowdown) {
                    Ok(step) => info[i] = step,
                    Err(e) => return Err(self.step_failed(i, e, true)),
                }
            }
        }
        self.undoable = true;
        Ok(info)
    }

    fn step_arm(
        &mut self,
        i: usize,
        measured: &JointState,
        dt: f64,
        slowdown: f64,
    ) -> Result<StepInfo, KinematicsError> {
        self.arms[i].step_slowed(
            &self.settings,
            &self.targets[i],
            measured.q.as_slice(),
            measured.qd.as_slice(),
            dt,
            slowdown,
        )
    }

    /// Both arms or neither: after arm `i` failed (a failed step leaves it as it was), the
    /// other goes back too if it stepped in this period.
    fn step_failed(&mut self, i: usize, e: KinematicsError, other_stepped: bool) -> (usize, KinematicsError) {
        if other_stepped {
            self.arms[1 - i].undo_step();
        }
        self.targets = self.targets_before;
        (i, e)
    }

    /// Puts both arms and the targets back as they were before the last step (for a caller
    /// that refuses the commands it gave); after a failed step, a reset or an undo it changes
    /// nothing.
    pub fn undo_step(&mut self) {
        if !std::mem::take(&mut self.undoable) {
            return;
        }
        for arm in &mut self.arms {
            arm.undo_step();
        }
        self.targets = self.targets_before;
    }
}
