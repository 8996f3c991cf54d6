//! Errors of the kinematics core.
//!
//! Every variant carries what was wrong and where, so that the Python layer can turn it into a
//! typed exception with a message a user can act on. The per-step variants hold only numbers
//! and `&'static str` so that returning them never allocates.

use thiserror::Error;

/// A problem with a robot description (D-H table, URDF, chain selection).
#[derive(Debug, Clone, Error, PartialEq)]
pub enum ModelError {
    /// The URDF text could not be read as a `<robot>` document (empty, not XML, malformed,
    /// nested too deep, another root element), or the edited model could not be written back;
    /// holds a description of what went wrong, with its position where known.
    #[error("URDF could not be parsed: {0}")]
    UrdfParse(String),
    /// A link asked for (chain base or tip, or a link whose mass properties were requested) is
    /// not in the URDF; holds its name.
    #[error("URDF link '{0}' does not exist")]
    MissingLink(String),
    /// Walking up the URDF tree from the tip link never reaches the base link.
    #[error("URDF link '{link}' is not below '{base}': no chain joins them")]
    NotAChain {
        /// The chain's requested base link.
        base: String,
        /// The chain's requested tip link, which is not a descendant of `base`.
        link: String,
    },
    /// A joint on the chain is neither revolute, continuous nor fixed (e.g. prismatic,
    /// floating, planar).
    #[error(
        "URDF joint '{joint}' has type {kind}, which bimanual does not support (only revolute, continuous and fixed)"
    )]
    UnsupportedJoint {
        /// Name of the offending joint.
        joint: String,
        /// Its URDF joint type, lower-case (e.g. `prismatic`).
        kind: String,
    },
    /// Any other inconsistency in a model or its inputs (bad limits, duplicate names, zero-length
    /// axis, mimic joints, no revolute joints, ...).
    #[error("{element}: {problem}")]
    Invalid {
        /// The element at fault, e.g. `joint 'left_j1'` or `D-H row 2`.
        element: String,
        /// What is wrong with it, as a phrase that follows the element in the message.
        problem: String,
    },
}

impl ModelError {
    /// Builds a [`ModelError::Invalid`] from the element at fault and its problem.
    pub fn invalid(element: impl Into<String>, problem: impl Into<String>) -> Self {
        ModelError::Invalid {
            element: element.into(),
            problem: problem.into(),
        }
    }
}

/// A problem with the arguments of a kinematic query or with its outcome.
#[derive(Debug, Clone, Error, PartialEq)]
pub enum KinematicsError {
    /// A vector or buffer has the wrong number of entries.
    #[error("{what} has length {got}, expected {expected}")]
    WrongLength {
        /// Which argument or buffer, e.g. `q` or `IK output`.
        what: &'static str,
        /// Entries it needs (usually the chain's joint count).
        expected: usize,
        /// Entries it has.
        got: usize,
    },
    /// An input holds NaN or an infinity.
    #[error("{what}[{index}] is {value}, which is not a finite number")]
    NonFinite {
        /// Which argument, e.g. `q` or `target pose`.
        what: &'static str,
        /// Index of the first non-finite entry.
        index: usize,
        /// That entry's value.
        value: f64,
    },
    /// A joint vector that must respect the joint limits has an entry outside them.
    #[error("{what}: joint '{joint}' is at {value:.6} rad, outside its limits [{lower:.6}, {upper:.6}] rad")]
    OutsideLimits {
        /// Which argument, e.g. `q0`.
        what: &'static str,
        /// Name of the first joint found outside its limits.
        joint: String,
        /// Its value (rad).
        value: f64,
        /// Its lower limit (rad).
        lower: f64,
        /// Its upper limit (rad).
        upper: f64,
    },
    /// Inverse kinematics reached no pose within tolerance from the warm start or any restart.
    #[error(
        "inverse kinematics did not converge after {iterations} iterations: residual {residual_m:.3e} m, {residual_rad:.3e} rad (tolerance {tol_m:.1e} m, {tol_rad:.1e} rad)"
    )]
    IkNotConverged {
        /// Iterations spent over all starts.
        iterations: usize,
        /// Position error (m) of the best start (least combined squared error).
        residual_m: f64,
        /// Rotation error angle (rad) of that same start.
        residual_rad: f64,
        /// Position tolerance that was asked for (m).
        tol_m: f64,
        /// Rotation tolerance that was asked for (rad).
        tol_rad: f64,
    },
    /// A scalar argument or setting is out of its domain (e.g. a non-positive time step or
    /// tolerance).
    #[error("{what}: {problem}")]
    InvalidArgument {
        /// Which argument, e.g. `dt`.
        what: &'static str,
        /// What is wrong with it, e.g. `must be positive and finite`.
        problem: &'static str,
    },
    /// A controller step computed a command that is not finite (its arithmetic overflowed on a
    /// finite but enormous hand target); the controller keeps the command it had.
    #[error(
        "the joint command came out non-finite at joint {joint}: the hand's target motion (its pose, twist or \
         acceleration), or the measured joint state fed back, is too large to resolve; the previous command stands"
    )]
    CommandNotFinite {
        /// Index of the first joint whose command (q, then qd, then qdd) is not finite.
        joint: usize,
    },
    /// An arm's joint count is outside what the fixed-size controllers are compiled for.
    #[error("an arm of {got} joints is not supported: arms need {min} to {max} revolute joints")]
    UnsupportedJointCount {
        /// The arm's revolute joint count.
        got: usize,
        /// Fewest joints supported ([`crate::arm_control::MIN_ARM_JOINTS`]).
        min: usize,
        /// Most joints supported ([`crate::arm_control::MAX_ARM_JOINTS`]).
        max: usize,
    },
}

/// Checks that `values` has `expected` entries, all finite.
pub fn check_finite_slice(what: &'static str, values: &[f64], expected: usize) -> Result<(), KinematicsError> {
    if values.len() != expected {
        return Err(KinematicsError::WrongLength {
            what,
            expected,
            got: values.len(),
        });
    }
    check_finite(what, values)
}

/// Checks that every entry of `values` is finite.
pub fn check_finite(what: &'static str, values: &[f64]) -> Result<(), KinematicsError> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(KinematicsError::NonFinite {
            what,
            index,
            value: values[index],
        }),
        None => Ok(()),
    }
}
