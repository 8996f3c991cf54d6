//! The bimanual runner: drives the coordinated controllers against an engine (ideal kinematic,
//! Rapier physics), records the run, and summarises it.

pub mod engine;
pub mod error;
pub mod log;
mod log_schemas;
pub mod physics;
pub mod record;
pub mod runner;
pub mod scenario;
pub mod setup;
pub mod summary;

pub use engine::{DOF, Engine, KinematicEngine};
pub use error::SimError;
pub use physics::{PhysicsSettings, RapierEngine};
pub use record::Record;
pub use runner::Runner;
pub use scenario::Scenario;
pub use setup::{RunOptions, Setup};
pub use summary::Summary;
