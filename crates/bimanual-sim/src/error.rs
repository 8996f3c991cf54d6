//! Errors of a run: bad scenarios, failed controllers, diverging simulations.

use bimanual_kinematics::{KinematicsError, ModelError};
use thiserror::Error;

/// Everything that can stop a run or keep it from starting, with what went wrong and where.
#[derive(Debug, Clone, Error, PartialEq)]
pub enum SimError {
    /// A scenario file or setting is invalid; `key` is the dotted TOML path (or the position,
    /// for a file that is not valid TOML).
    #[error("{source_name}: {key}: {problem}")]
    Scenario {
        /// What names the scenario: its file path or built-in name (its `name` for errors found
        /// when a run is set up).
        source_name: String,
        /// The dotted TOML path of the bad setting (e.g. `payload.size_m`), or `line L, column C`
        /// (or `(whole file)`) for a file that is not valid TOML.
        key: String,
        /// What is wrong with it.
        problem: String,
    },
    /// The controller of an arm failed (e.g. IK could not reach the target).
    #[error("at t = {} s, arm {arm:?}: {error}", number_to(*.time_s, 4))]
    Control {
        /// Simulation time of the step that failed (s).
        time_s: f64,
        /// The arm's name.
        arm: String,
        /// The controller's error.
        error: KinematicsError,
    },
    /// The simulation left the physically meaningful range.
    #[error("at t = {} s: {cause}", number_to(*.time_s, 4))]
    Diverged {
        /// Simulation time of the check that failed (s).
        time_s: f64,
        /// The arm whose joints or hand left the range, if one did (not the payload).
        arm: Option<String>,
        /// What left the range, naming the arm, joint or quantity.
        cause: String,
    },
    /// A run that cannot work, found before it starts (e.g. actuators too weak to hold the
    /// start pose).
    #[error("before the run: {0}")]
    Infeasible(String),
    /// The robot description does not support the run (kept with its cause).
    #[error(transparent)]
    Model(#[from] ModelError),
    /// A kinematic query failed while setting the run up (kept with its cause).
    #[error(transparent)]
    Kinematics(#[from] KinematicsError),
    /// The run was configured inconsistently.
    #[error("{0}")]
    Setup(String),
    /// The log could not be written.
    #[error("{0}")]
    Log(String),
    /// The run was asked to go on after it had ended (it failed, or its record was taken).
    #[error("this run cannot go on: {0}")]
    Ended(String),
    /// A run-health threshold was exceeded (see [`crate::health`]); `arm` is None for the
    /// closed chain.
    #[error("{message}")]
    Unhealthy {
        /// Simulation time of the sample (s).
        time_s: f64,
        /// The arm's name, or None for the closed chain.
        arm: Option<String>,
        /// The quantity's name with its unit, e.g. `tracking_error_m` (see
        /// [`crate::health::Quantity::name`]).
        quantity: &'static str,
        /// Its value (m or rad, as the name says).
        value: f64,
        /// The limit it exceeded (same unit).
        threshold: f64,
        /// The whole sentence the error displays.
        message: String,
    },
    /// Memory for what the run asked for could not be reserved.
    #[error("{0}")]
    OutOfMemory(String),
    /// The log file exists and overwriting was not asked for.
    #[error("log file '{0}' exists; pass overwrite=True (or --overwrite) to replace it")]
    LogExists(String),
}

impl SimError {
    /// A [`SimError::Scenario`]: `problem` with `key` of the scenario `source_name`.
    pub fn scenario(source_name: &str, key: &str, problem: impl Into<String>) -> Self {
        SimError::Scenario {
            source_name: source_name.to_string(),
            key: key.to_string(),
            problem: problem.into(),
        }
    }

    /// Simulation time of the failure, if it happened during a run.
    pub fn time_s(&self) -> Option<f64> {
        match self {
            SimError::Control { time_s, .. }
            | SimError::Diverged { time_s, .. }
            | SimError::Unhealthy { time_s, .. } => Some(*time_s),
            _ => None,
        }
    }
}

/// Whether `x` is written out in full in a message (else in exponent form: Rust's `{}` writes
/// 1e300 as 301 digits and 1e-300 as 302).
fn everyday(x: f64) -> bool {
    let a = x.abs();
    a == 0.0 || (1e-3..1e9).contains(&a) || !x.is_finite()
}

/// `x` for a message, shortest form.
pub(crate) fn number(x: f64) -> String {
    if everyday(x) { format!("{x}") } else { format!("{x:e}") }
}

/// `x` to six significant digits, without trailing zeros (40, 333.333), for a message.
pub fn short(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let digits = (5 - x.abs().log10().floor() as i64).clamp(0, 17) as usize;
    let text = format!("{x:.digits$}");
    if text.contains('.') {
        text.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        text
    }
}

/// `x` for a message with `decimals` after the point.
pub(crate) fn number_to(x: f64, decimals: usize) -> String {
    if everyday(x) {
        format!("{x:.decimals$}")
    } else {
        format!("{x:.decimals$e}")
    }
}

#[cfg(test)]
mod tests {
    use super::{number, number_to};

    #[test]
    fn numbers_beyond_everyday_magnitudes_take_an_exponent() {
        assert_eq!(number_to(1234.56, 1), "1234.6");
        assert_eq!(number_to(0.0, 1), "0.0");
        assert_eq!(number_to(1e300, 1), "1.0e300");
        assert_eq!(number_to(-2.5e-300, 3), "-2.500e-300");
        assert_eq!(number_to(f64::INFINITY, 1), "inf");
        assert_eq!(
            (number(1500.0), number(0.5), number(1e9), number(1e-300)),
            ("1500".into(), "0.5".into(), "1e9".into(), "1e-300".into())
        );
    }
}
