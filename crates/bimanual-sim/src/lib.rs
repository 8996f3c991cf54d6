#![warn(missing_docs)]
//! The bimanual runner: drives the coordinated controllers against an engine (ideal kinematic,
//! Rapier physics), records the run, and summarises it.

pub mod build;
pub mod check;
pub mod controller;
pub mod engine;
pub mod error;
pub mod health;
pub mod log;
pub mod posture;
pub mod record;
pub mod runner;
pub mod scenario;
pub mod setup;
pub mod summary;

/// The Rapier engine under its historical path (`bimanual_sim::physics::PhysicsSettings`, ...).
pub mod physics {
    pub use crate::engine::rapier::*;
}

pub use build::{Built, EngineKind, PhysicsOverrides, RunConfig, build, scenario_robot};
pub use controller::Controller;
pub use engine::{Engine, KinematicEngine};
pub use error::SimError;
pub use health::{HealthLimits, Violation};
pub use physics::{PhysicsSettings, RapierEngine};
pub use record::{Record, RecordMode};
pub use runner::Runner;
pub use scenario::Scenario;
pub use setup::{RunOptions, Setup};
pub use summary::Summary;
