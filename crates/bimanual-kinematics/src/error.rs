//! Errors of the kinematics core.
//!
//! Every variant carries what was wrong and where, so that the Python layer can turn it into a
//! typed exception with a message a user can act on. The per-step variants hold only numbers
//! and `&'static str` so that returning them never allocates.

use thiserror::Error;

/// A problem with a robot description (D-H table, URDF, chain selection).
#[derive(Debug, Clone, Error, PartialEq)]
pub enum ModelError {
    #[error("URDF could not be parsed: {0}")]
    UrdfParse(String),
    #[error("URDF link '{0}' does not exist")]
    MissingLink(String),
    #[error("URDF link '{link}' is not below '{base}': no chain joins them")]
    NotAChain { base: String, link: String },
    #[error(
        "URDF joint '{joint}' has type {kind}, which bimanual does not support (only revolute, continuous and fixed)"
    )]
    UnsupportedJoint { joint: String, kind: String },
    #[error("{element}: {problem}")]
    Invalid { element: String, problem: String },
}

impl ModelError {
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
    #[error("{what} has length {got}, expected {expected}")]
    WrongLength {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("{what}[{index}] is {value}, which is not a finite number")]
    NonFinite {
        what: &'static str,
        index: usize,
        value: f64,
    },
    #[error("{what}: joint '{joint}' is at {value:.6} rad, outside its limits [{lower:.6}, {upper:.6}] rad")]
    OutsideLimits {
        what: &'static str,
        joint: String,
        value: f64,
        lower: f64,
        upper: f64,
    },
    #[error(
        "inverse kinematics did not converge after {iterations} iterations: residual {residual_m:.3e} m, {residual_rad:.3e} rad (tolerance {tol_m:.1e} m, {tol_rad:.1e} rad)"
    )]
    IkNotConverged {
        iterations: usize,
        residual_m: f64,
        residual_rad: f64,
        tol_m: f64,
        tol_rad: f64,
    },
    #[error("{what}: {problem}")]
    InvalidArgument { what: &'static str, problem: &'static str },
    #[error("an arm of {got} joints is not supported: arms need {min} to {max} revolute joints")]
    UnsupportedJointCount { got: usize, min: usize, max: usize },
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
