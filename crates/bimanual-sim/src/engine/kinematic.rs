//! The ideal plant: no physics, the joints follow their commands exactly.

use bimanual_kinematics::arm_control::CommandView;
use bimanual_kinematics::coordination::JointState;

use super::Engine;
use crate::error::SimError;

/// The ideal plant: the joints do exactly what is commanded.
#[derive(Debug, Clone)]
pub struct KinematicEngine {
    state: [JointState; 2],
}

impl KinematicEngine {
    /// Both arms at rest at `q0` (rad; each arm its own joint count).
    pub fn new(q0: [&[f64]; 2]) -> Self {
        KinematicEngine {
            state: q0.map(JointState::at_rest),
        }
    }
}

impl Engine for KinematicEngine {
    fn name(&self) -> &'static str {
        "kinematic"
    }

    fn joint_states(&self) -> [&JointState; 2] {
        [&self.state[0], &self.state[1]]
    }

    fn advance(&mut self, commands: [CommandView<'_>; 2], _t: f64, _dt: f64) -> Result<(), SimError> {
        for (s, c) in self.state.iter_mut().zip(commands) {
            s.q.copy_from_slice(c.q);
            s.qd.copy_from_slice(c.qd);
        }
        Ok(())
    }
}
