//! The physics failure policy: when a simulated run has left physical sense and stops, with the
//! time and the cause. Each check is a small function the engines (and, for the payload's path,
//! the runner) call; the run-health limits that every engine shares live in [`crate::health`].

use bimanual_kinematics::coordination::JointState;
use bimanual_kinematics::{Chain, Pose};
use nalgebra::Vector3;

use crate::error::SimError;

/// A physics run stops when the payload is this far (m) from where it should be.
pub const MAX_PAYLOAD_DEVIATION_M: f64 = 0.05;

/// ", with n joint(s) at their torque limit" (`lead` before it) when n > 0, else nothing.
fn torque_limit_context(lead: &str, saturated: usize) -> String {
    if saturated > 0 {
        format!("{lead}with {saturated} joint(s) at their torque limit")
    } else {
        String::new()
    }
}

/// The arm's joint angles and rates are finite.
pub fn joint_state_finite(t: f64, arm: &str, state: &JointState) -> Result<(), SimError> {
    match state.q.iter().chain(state.qd.iter()).position(|v| !v.is_finite()) {
        Some(j) => Err(SimError::Diverged {
            time_s: t,
            arm: Some(arm.to_string()),
            cause: format!(
                "arm {arm:?}: joint {} state became NaN or infinite",
                j % state.q.len() + 1
            ),
        }),
        None => Ok(()),
    }
}

/// The hand's weld is open by no more than `max` (m, rad): otherwise the hand lost the payload
/// (`saturated` of the arm's joints at their torque limit say why). `carrier`: the arm whose
/// multibody carries the payload as a link, when the weld closes the loop to it, so that either
/// hand's grasp can have opened it.
pub fn weld_closed(
    t: f64,
    arm: &str,
    open: (f64, f64),
    max: (f64, f64),
    saturated: usize,
    carrier: Option<&str>,
) -> Result<(), SimError> {
    let (dp, da) = open;
    if dp <= max.0 && da <= max.1 {
        return Ok(());
    }
    let why = torque_limit_context(" ", saturated);
    // A review: a misplaced left grasp was reported as the right hand's loss.
    let whose = match carrier {
        Some(c) => format!(
            "; the payload is a link of arm {c:?} and this weld joins it to the {arm:?} hand, so either hand can \
             have let go (a grasp offset, a limit)"
        ),
        None => String::new(),
    };
    Err(SimError::Diverged {
        time_s: t,
        arm: Some(arm.to_string()),
        cause: format!(
            "the hand of arm {arm:?} lost the payload{why}: its weld is open by {dp:.4} m and {da:.4} rad (limits {} m, {} rad){whose}",
            max.0, max.1
        ),
    })
}

/// No joint spins at more than ten times its velocity limit (rad/s) (`saturated` of the arm's
/// joints at their torque limit say why, as a stiff servo against its cap goes unstable).
pub fn joint_speeds_bounded(
    t: f64,
    arm: &str,
    state: &JointState,
    chain: &Chain,
    saturated: usize,
) -> Result<(), SimError> {
    for j in 0..state.qd.len() {
        let joint = &chain.joints()[j];
        if state.qd[j].abs() > 10.0 * joint.velocity_limit_rad_s {
            let why = torque_limit_context(", ", saturated);
            return Err(SimError::Diverged {
                time_s: t,
                arm: Some(arm.to_string()),
                cause: format!(
                    "arm {arm:?}: joint {} spins at {:.1} rad/s, ten times its limit{why}",
                    joint.name, state.qd[j]
                ),
            });
        }
    }
    Ok(())
}

/// The payload's position is finite.
pub fn payload_finite(t: f64, payload: &Pose) -> Result<(), SimError> {
    if payload.translation.vector.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(SimError::Diverged {
            time_s: t,
            arm: None,
            cause: "the payload pose became NaN".into(),
        })
    }
}

/// A physical payload more than [`MAX_PAYLOAD_DEVIATION_M`] off its desired path has been
/// dropped or torn away (`saturated`: joints of both arms at their torque limit).
///
/// `grasp_offset_m` (the scenario's misplaced grasps) is named as the likely cause when it alone
/// is that large: the hands then hold the payload off its path by design.
pub fn payload_on_path(
    t: f64,
    desired: &Pose,
    actual: &Pose,
    saturated: usize,
    grasp_offset_m: &[Vector3<f64>; 2],
) -> Result<(), SimError> {
    let off = (desired.translation.vector - actual.translation.vector).norm();
    if off > MAX_PAYLOAD_DEVIATION_M {
        let largest = grasp_offset_m[0].norm().max(grasp_offset_m[1].norm());
        let cause = if largest > 0.5 * MAX_PAYLOAD_DEVIATION_M {
            format!(
                "the payload is {off:.3} m from its desired position: the scenario's grasp offsets \
                 (simulation.grasp_offset_left_mm / _right_mm, up to {:.0} mm) hold it off its path, \
                 beyond the {:.0} mm a run may drift",
                largest * 1e3,
                MAX_PAYLOAD_DEVIATION_M * 1e3
            )
        } else {
            let why = torque_limit_context(", ", saturated);
            format!("the payload is {off:.3} m from its desired position{why}: the arms lost it")
        };
        return Err(SimError::Diverged {
            time_s: t,
            arm: None,
            cause,
        });
    }
    Ok(())
}

/// While settling at rest before t = 0 the payload must stay within
/// [`MAX_PAYLOAD_DEVIATION_M`] of its start: otherwise the arms cannot hold it still.
pub fn holds_still(t: f64, start: &Pose, payload: &Pose, saturated: usize) -> Result<(), SimError> {
    let drop = (payload.translation.vector - start.translation.vector).norm();
    if drop > MAX_PAYLOAD_DEVIATION_M {
        return Err(SimError::Diverged {
            time_s: t,
            arm: None,
            cause: format!(
                "while settling at rest before t = 0, the payload moved {drop:.3} m with {saturated} joint(s) at their torque limit: the arms cannot hold it"
            ),
        });
    }
    Ok(())
}

/// A failure during the settle before t = 0 says so.
pub fn while_settling(e: SimError) -> SimError {
    match e {
        SimError::Diverged { time_s, arm, cause } => SimError::Diverged {
            time_s,
            arm,
            cause: format!("while settling at rest before t = 0, {cause}"),
        },
        other => other,
    }
}
