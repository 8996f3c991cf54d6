//! The `/tf` tree: every URDF joint as a transform parent → child turned by its joint angle, plus
//! the actual and desired payload frames under the root.

use bimanual_kinematics::se3::Pose;
use foxglove::messages::{FrameTransform, FrameTransforms};
use nalgebra::{UnitQuaternion, Vector3};

use super::encode::{encode, quat, stamp, vec3};
use super::{LogContext, LogSample};

/// One URDF joint as the `/tf` tree needs it.
#[derive(Debug, Clone)]
struct TfJoint {
    origin: Pose,
    axis: Vector3<f64>,
    /// (arm, joint) whose angle turns it; None for fixed joints.
    source: Option<(usize, usize)>,
}

/// The `/tf` message, built once with every frame name; each sample updates its transforms.
#[derive(Debug, Clone)]
pub(super) struct TfTree {
    joints: Vec<TfJoint>,
    message: FrameTransforms,
}

impl TfTree {
    pub(super) fn new(c: &LogContext) -> TfTree {
        let robot = &*c.model;
        let mut joints = Vec::new();
        let mut transforms = Vec::new();
        let frame = |parent: &str, child: &str| FrameTransform {
            parent_frame_id: parent.to_string(),
            child_frame_id: child.to_string(),
            ..Default::default()
        };
        for j in &robot.joints {
            let source = (0..2).find_map(|a| c.joint_names[a].iter().position(|n| *n == j.name).map(|k| (a, k)));
            let axis = Vector3::from(j.axis.xyz.0);
            let revolute = matches!(
                j.joint_type,
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous
            );
            joints.push(TfJoint {
                origin: bimanual_kinematics::urdf::origin_pose(&j.origin),
                axis: if revolute { axis.normalize() } else { Vector3::zeros() },
                source: if revolute { source } else { None },
            });
            transforms.push(frame(&j.parent.link, &j.child.link));
        }
        transforms.push(frame(&c.root_frame, "payload"));
        transforms.push(frame(&c.root_frame, "payload_desired"));
        TfTree {
            joints,
            message: FrameTransforms { transforms },
        }
    }

    /// The `/tf` bytes of sample `s`: every joint turned by its angle, and both payload frames.
    pub(super) fn encode<'b>(&mut self, s: &LogSample, t: u64, buf: &'b mut Vec<u8>) -> &'b [u8] {
        let poses = self.joints.iter().map(|tj| {
            let q = tj.source.map(|(a, i)| s.q[a][i]).unwrap_or(0.0);
            let turn = if tj.axis.norm() > 0.0 {
                nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_unchecked(tj.axis), q)
            } else {
                nalgebra::Rotation3::identity()
            };
            tj.origin * Pose::from_parts(Default::default(), turn)
        });
        for (f, p) in self
            .message
            .transforms
            .iter_mut()
            .zip(poses.chain([s.actual, s.desired]))
        {
            f.timestamp = stamp(t);
            f.translation = vec3(p.translation.vector.as_slice());
            f.rotation = quat(&UnitQuaternion::from_rotation_matrix(&p.rotation));
        }
        encode(&self.message, buf)
    }
}
