//! The `/tf` tree: every URDF joint as a transform parent → child turned by its joint angle, plus
//! the actual and desired payload frames under the root.

use bimanual_kinematics::se3::Pose;
use nalgebra::{UnitQuaternion, Vector3};

use super::encode::Json;
use super::writer::{Channels, Out};
use super::{LogContext, LogSample};
use crate::error::SimError;

/// One URDF joint as the `/tf` tree needs it.
#[derive(Debug, Clone)]
struct TfJoint {
    parent: String,
    child: String,
    origin: Pose,
    axis: Vector3<f64>,
    /// (arm, joint) whose angle turns it; None for fixed joints.
    source: Option<(usize, usize)>,
}

#[derive(Debug, Clone)]
pub(super) struct TfTree {
    joints: Vec<TfJoint>,
}

impl TfTree {
    pub(super) fn new(c: &LogContext) -> Result<TfTree, SimError> {
        let robot = bimanual_kinematics::urdf::parse(&c.urdf).map_err(SimError::from)?;
        let mut joints = Vec::new();
        for j in &robot.joints {
            let source = (0..2).find_map(|a| c.joint_names[a].iter().position(|n| *n == j.name).map(|k| (a, k)));
            let axis = Vector3::from(j.axis.xyz.0);
            let revolute = matches!(
                j.joint_type,
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous
            );
            joints.push(TfJoint {
                parent: j.parent.link.clone(),
                child: j.child.link.clone(),
                origin: bimanual_kinematics::urdf::origin_pose(&j.origin),
                axis: if revolute { axis.normalize() } else { Vector3::zeros() },
                source: if revolute { source } else { None },
            });
        }
        Ok(TfTree { joints })
    }
}

fn transform(j: &mut Json, t: u64, parent: &str, child: &str, p: &Pose) {
    j.0.push_str(r#"{"timestamp":"#);
    j.time(t);
    j.0.push_str(r#","parent_frame_id":"#);
    j.string(parent);
    j.0.push_str(r#","child_frame_id":"#);
    j.string(child);
    j.0.push_str(r#","translation":"#);
    j.vec3(p.translation.vector.as_slice());
    j.0.push_str(r#","rotation":"#);
    j.quat(&UnitQuaternion::from_rotation_matrix(&p.rotation));
    j.0.push('}');
}

pub(super) fn write_tf(
    out: &mut Out,
    j: &mut Json,
    c: &LogContext,
    tree: &TfTree,
    ch: &Channels,
    s: &LogSample,
    t: u64,
) -> Result<(), String> {
    j.0.clear();
    j.0.push_str(r#"{"transforms":["#);
    for (n, tj) in tree.joints.iter().enumerate() {
        if n > 0 {
            j.0.push(',');
        }
        let q = tj.source.map(|(a, i)| s.q[a][i]).unwrap_or(0.0);
        let turn = if tj.axis.norm() > 0.0 {
            nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_unchecked(tj.axis), q)
        } else {
            nalgebra::Rotation3::identity()
        };
        let p = tj.origin * Pose::from_parts(Default::default(), turn);
        transform(j, t, &tj.parent, &tj.child, &p);
    }
    j.0.push(',');
    transform(j, t, &c.root_frame, "payload", &s.actual);
    j.0.push(',');
    transform(j, t, &c.root_frame, "payload_desired", &s.desired);
    j.0.push_str("]}");
    out.send(ch.tf, t, j.0.as_bytes())
}
