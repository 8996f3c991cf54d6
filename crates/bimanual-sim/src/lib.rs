//! The bimanual runner: drives the coordinated controllers against an engine (ideal kinematic,
//! Rapier physics), records the run, and summarises it.

pub mod error;
pub mod scenario;

pub use error::SimError;
pub use scenario::Scenario;
