//! Errors of a run: bad scenarios, failed controllers, diverging simulations.

use bimanual_kinematics::{KinematicsError, ModelError};
use thiserror::Error;

#[derive(Debug, Clone, Error, PartialEq)]
pub enum SimError {
    /// A scenario file or setting is invalid; `key` is the dotted TOML path.
    #[error("{source_name}: {key}: {problem}")]
    Scenario {
        source_name: String,
        key: String,
        problem: String,
    },
    /// The controller of an arm failed (e.g. IK could not reach the target).
    #[error("at t = {time_s:.4} s, arm {arm:?}: {error}")]
    Control {
        time_s: f64,
        /// The arm's name.
        arm: String,
        error: KinematicsError,
    },
    /// The simulation left the physically meaningful range.
    #[error("at t = {time_s:.4} s: {cause}")]
    Diverged { time_s: f64, cause: String },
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
    /// A run-health threshold was exceeded (see [`crate::health`]); `arm` is None for the
    /// closed chain.
    #[error("{message}")]
    Unhealthy {
        time_s: f64,
        arm: Option<String>,
        quantity: &'static str,
        value: f64,
        threshold: f64,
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
