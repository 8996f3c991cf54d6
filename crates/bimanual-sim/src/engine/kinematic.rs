//! The ideal plant: no physics, the joints follow their commands exactly.

use bimanual_kinematics::control::ArmCommand;
use bimanual_kinematics::coordination::JointState;
use nalgebra::SVector;

use super::{DOF, Engine};
use crate::error::SimError;

/// The ideal plant: the joints do exactly what is commanded.
#[derive(Debug, Clone)]
pub struct KinematicEngine {
    state: [JointState<DOF>; 2],
}

impl KinematicEngine {
    pub fn new(q0: [SVector<f64, DOF>; 2]) -> Self {
        KinematicEngine {
            state: q0.map(|q| JointState {
                q,
                qd: SVector::zeros(),
            }),
        }
    }
}

impl Engine for KinematicEngine {
    fn name(&self) -> &'static str {
        "kinematic"
    }

    fn joint_states(&self) -> [JointState<DOF>; 2] {
        self.state
    }

    fn advance(&mut self, commands: [&ArmCommand<DOF>; 2], _t: f64, _dt: f64) -> Result<(), SimError> {
        for (s, c) in self.state.iter_mut().zip(commands) {
            s.q = c.q;
            s.qd = c.qd;
        }
        Ok(())
    }
}
