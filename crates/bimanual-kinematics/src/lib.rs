#![warn(missing_docs)]
//! Kinematics core of bimanual: serial-chain models (D-H, URDF), forward kinematics,
//! Jacobians and their time derivatives, inverse kinematics, and (in later modules)
//! trajectories, closed-chain resolution and resolved-motion control.
//!
//! Pure math on nalgebra in f64: no I/O, no physics engine, no Python.

pub mod arm_control;
pub mod batch;
pub mod chain;
pub mod closed_chain;
pub mod control;
pub mod coordination;
pub mod dynamics;
pub mod error;
pub mod ik;
pub mod kinematics;
pub mod mechanics;
pub mod rng;
pub mod robot;
pub mod se3;
pub mod spline;
pub mod trajectory;
pub mod urdf;
pub mod wrench;

pub use chain::{Chain, DhConvention, DhRow, FixedFrame, Inertial, JointDef, JointSpec};
pub use error::{KinematicsError, ModelError};
pub use ik::{IkOptions, IkReport, IkSolver};
pub use kinematics::JacobianFrame;
pub use robot::Robot;
pub use se3::{Pose, pose_error};
