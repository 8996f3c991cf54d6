//! The settle before t = 0: the initial posture held at rest so the welds carry the payload
//! from the first recorded sample.

use bimanual_kinematics::arm_control::CommandView;

use super::RapierEngine;
use crate::engine::{Engine, checks};
use crate::error::SimError;
use crate::setup::Setup;

impl RapierEngine {
    /// Holds the initial posture for `settle_s` before t = 0, so the welds carry the payload
    /// from the first recorded sample instead of picking it up in the first millisecond.
    pub(super) fn settle(&mut self, setup: &Setup) -> Result<(), SimError> {
        let steps = (self.settings.settle_s / setup.control_period_s).round() as usize;
        let zeros = setup.q0.each_ref().map(|q| vec![0.0; q.len()]);
        // Where the built world holds the payload: the path's start, or beside it by the
        // scenario's grasp offsets (the hands hold it there; that is not a drop).
        let start = super::from_rapier(self.bodies[self.payload].position());
        for k in 0..steps {
            let t = (k as f64 - steps as f64) * setup.control_period_s;
            let hold = [0, 1].map(|i| CommandView {
                q: &setup.q0[i],
                qd: &zeros[i],
                qdd: &zeros[i],
            });
            self.advance(hold, t, setup.control_period_s)
                .map_err(checks::while_settling)?;
            let saturated = self.sensing.torque_saturated[0] + self.sensing.torque_saturated[1];
            checks::holds_still(
                t + setup.control_period_s,
                &start,
                &self.sensing.payload_pose,
                saturated,
            )?;
        }
        Ok(())
    }
}
