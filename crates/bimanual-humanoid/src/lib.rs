#![warn(missing_docs)]
//! The paper's humanoid: two identical 7-DOF S-R-S arms on a fixed torso.
//!
//! The paper's D-H table was lost with its figures; this model is the project's choice (see
//! issue 2 and `docs/humanoid.md`). The D-H table is the source of truth: [`urdf`] writes
//! `data/humanoid.urdf` from it (and the user-facing copy `assets/robots/humanoid.urdf` at the
//! repository root), and tests check that the committed files are exactly what the generator
//! writes, so they cannot drift.
//!
//! - [`model`]: the D-H table, limits, bodies and masses, effort sizing, D-H arms.
//! - [`seed`]: the natural-posture IK seeds.
//! - [`generator`]: the URDF generator and its XML writer.

pub mod generator;
pub mod model;
pub mod seed;

use bimanual_kinematics::error::ModelError;
use bimanual_kinematics::robot::Robot;

pub use generator::urdf;
pub use model::*;
pub use seed::{NATURAL_SEED_LEFT_DEG, NATURAL_SEED_RIGHT_DEG, natural_seed};

/// The committed URDF (`data/humanoid.urdf`), compiled in so installed wheels have it.
pub const URDF: &str = include_str!("../data/humanoid.urdf");

/// The humanoid from its URDF: arms "left" and "right", from `torso` to `<side>_tool`.
pub fn robot() -> Result<Robot, ModelError> {
    Robot::from_urdf_str(
        URDF,
        &[("left", "torso", "left_tool"), ("right", "torso", "right_tool")],
    )
}
