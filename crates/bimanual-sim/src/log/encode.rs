//! The protobuf bytes of every logged topic. Each message is built once, with its names and
//! frames, and only its numbers are updated per sample, so encoding allocates nothing after the
//! first sample.

use bimanual_kinematics::se3::Pose;
use foxglove::messages::{JointState, JointStates, Pose as FgPose, PoseInFrame, Quaternion, Timestamp, Vector3};
use nalgebra::UnitQuaternion;
use prost::Message;

use super::messages::{InternalForce, TrackingError, WrenchStamped};
use super::{LogContext, LogSample};

/// A time as Foxglove stores it: (seconds, nanoseconds) since the Unix epoch.
pub(super) fn stamp(ns: u64) -> Option<Timestamp> {
    Some(Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32))
}

pub(super) fn vec3(v: &[f64]) -> Option<Vector3> {
    Some(Vector3 {
        x: v[0],
        y: v[1],
        z: v[2],
    })
}

pub(super) fn quat(q: &UnitQuaternion<f64>) -> Option<Quaternion> {
    let c = q.coords; // (x, y, z, w)
    Some(Quaternion {
        x: c.x,
        y: c.y,
        z: c.z,
        w: c.w,
    })
}

pub(super) fn pose(p: &Pose) -> Option<FgPose> {
    Some(FgPose {
        position: vec3(p.translation.vector.as_slice()),
        orientation: quat(&UnitQuaternion::from_rotation_matrix(&p.rotation)),
    })
}

/// Encodes `m` into the reused buffer `buf` and returns the bytes.
pub(super) fn encode<'b>(m: &impl Message, buf: &'b mut Vec<u8>) -> &'b [u8] {
    buf.clear();
    // A Vec grows as needed, so encoding into it cannot run out of room.
    m.encode(buf).expect("a Vec<u8> has room for any message");
    buf
}

/// The control-rate messages (`/joint_states`, `/wrench/<arm>`, `/payload/*`, `/tracking_error`,
/// `/internal_force`), kept between samples.
pub(super) struct SampleMessages {
    joints: JointStates,
    wrench: [WrenchStamped; 2],
    pose: PoseInFrame,
    error: TrackingError,
    internal: InternalForce,
}

impl SampleMessages {
    pub(super) fn new(c: &LogContext) -> Self {
        let joints = (0..2)
            .flat_map(|a| c.joint_names[a].iter())
            .map(|name| JointState {
                name: name.clone(),
                ..Default::default()
            })
            .collect();
        SampleMessages {
            joints: JointStates {
                timestamp: None,
                joints,
            },
            wrench: std::array::from_fn(|a| WrenchStamped {
                frame_id: c.sensor_frames[a].clone(),
                torso_frame_id: c.root_frame.clone(),
                ..Default::default()
            }),
            pose: PoseInFrame {
                timestamp: None,
                frame_id: c.root_frame.clone(),
                pose: None,
            },
            error: TrackingError::default(),
            internal: InternalForce::default(),
        }
    }

    /// `/joint_states`: both arms' joints in chain order (effort only with physics).
    pub(super) fn joints<'b>(&mut self, s: &LogSample, t: u64, buf: &'b mut Vec<u8>) -> &'b [u8] {
        self.joints.timestamp = stamp(t);
        let mut joint = self.joints.joints.iter_mut();
        for a in 0..2 {
            for i in 0..s.q[a].len() {
                let Some(j) = joint.next() else { break };
                j.position = Some(s.q[a][i]);
                j.velocity = Some(s.qd[a][i]);
                j.effort = s.joint_torque_nm.as_ref().map(|e| e[a][i]);
            }
        }
        encode(&self.joints, buf)
    }

    /// `/wrench/<arm>` of arm `a`, if the sample has wrenches.
    pub(super) fn wrench<'b>(&mut self, a: usize, s: &LogSample, t: u64, buf: &'b mut Vec<u8>) -> Option<&'b [u8]> {
        let (ws, wt) = (s.wrench_sensor.as_ref()?, s.wrench_torso.as_ref()?);
        let m = &mut self.wrench[a];
        m.timestamp = stamp(t);
        m.force = vec3(&ws[a][0..3]);
        m.torque = vec3(&ws[a][3..6]);
        m.force_in_torso = vec3(&wt[a][0..3]);
        m.torque_in_torso = vec3(&wt[a][3..6]);
        Some(encode(m, buf))
    }

    /// `/payload/desired` or `/payload/actual`: a torso_from_payload pose.
    pub(super) fn payload<'b>(&mut self, p: &Pose, t: u64, buf: &'b mut Vec<u8>) -> &'b [u8] {
        self.pose.timestamp = stamp(t);
        self.pose.pose = pose(p);
        encode(&self.pose, buf)
    }

    /// `/tracking_error`: desired − actual.
    pub(super) fn error<'b>(&mut self, s: &LogSample, t: u64, buf: &'b mut Vec<u8>) -> &'b [u8] {
        let dp = (s.desired.translation.vector - s.actual.translation.vector) * 1e3;
        let (ex, ez) = crate::summary::euler_errors_deg(&s.desired, &s.actual);
        let angle = bimanual_kinematics::se3::so3_log(&(s.desired.rotation * s.actual.rotation.inverse()))
            .norm()
            .to_degrees();
        self.error = TrackingError {
            timestamp: stamp(t),
            position_mm: vec3(dp.as_slice()),
            euler_xyz_deg: vec3(ex.as_slice()),
            euler_zyx_deg: vec3(ez.as_slice()),
            position_norm_mm: dp.norm(),
            attitude_deg: angle,
        };
        encode(&self.error, buf)
    }

    /// `/internal_force`, if the sample has it.
    pub(super) fn internal<'b>(&mut self, s: &LogSample, t: u64, buf: &'b mut Vec<u8>) -> Option<&'b [u8]> {
        let i = s.internal.as_ref()?;
        self.internal = InternalForce {
            timestamp: stamp(t),
            squeeze_n: i[0],
            internal_force_n: i[1],
            internal_moment_nm: i[2],
        };
        Some(encode(&self.internal, buf))
    }
}
