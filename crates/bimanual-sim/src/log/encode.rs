//! The protobuf bytes of every logged topic. Each message is built once, with its names and
//! frames, and only its numbers are updated per sample, so encoding allocates nothing after the
//! first sample.

use bimanual_kinematics::se3::Pose;
use foxglove::messages::{JointStates, Pose as FgPose, PoseInFrame, Quaternion, Timestamp, Vector3};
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

/// `/joint_states` as prost encodes a `foxglove.JointStates`, from a template: the `joints`
/// field (names, and a position, velocity and, with physics, effort per joint) is the same
/// bytes every sample but for the numbers, so it is built once and only the numbers' eight
/// bytes each are rewritten. prost would walk 14 nested messages twice (lengths, then bytes)
/// per sample; `the_joint_states_template_encodes_as_prost_does` checks the bytes are its.
struct JointStatesBytes {
    names: Vec<String>,
    /// Whether the template holds efforts (the samples of one run all do, or none do).
    with_effort: bool,
    /// The `joints` field's bytes, every number zero.
    template: Vec<u8>,
    /// Where each joint's position, velocity and effort bytes start in `template` (effort:
    /// only when `with_effort`).
    at: Vec<[usize; 3]>,
}

impl JointStatesBytes {
    fn new(names: Vec<String>) -> Self {
        let mut b = JointStatesBytes {
            names,
            with_effort: false,
            template: Vec::new(),
            at: Vec::new(),
        };
        b.build(false);
        b
    }

    /// The template for efforts present or not: per joint, field 2 (`joints`, a message) holding
    /// field 1 (`name`), then 2, 3 and 5 (`position`, `velocity`, `effort`: 64-bit) in tag order,
    /// as prost writes them.
    fn build(&mut self, with_effort: bool) {
        use prost::encoding::{encode_varint, encoded_len_varint};
        const LEN: u8 = 2; // wire type: length-delimited
        const I64: u8 = 1; // wire type: 64-bit
        self.with_effort = with_effort;
        self.template.clear();
        self.at.clear();
        let numbers = if with_effort { 3 } else { 2 };
        for name in &self.names {
            let name_len = name.len() as u64;
            let inner = 1 + encoded_len_varint(name_len) + name.len() + numbers * 9;
            self.template.push((2 << 3) | LEN);
            encode_varint(inner as u64, &mut self.template);
            self.template.push((1 << 3) | LEN);
            encode_varint(name_len, &mut self.template);
            self.template.extend_from_slice(name.as_bytes());
            let mut at = [0; 3];
            for (slot, tag) in [2u8, 3, 5].into_iter().take(numbers).enumerate() {
                self.template.push((tag << 3) | I64);
                at[slot] = self.template.len();
                self.template.extend_from_slice(&[0; 8]);
            }
            self.at.push(at);
        }
    }

    /// Both arms' joints in chain order (effort only with physics) at `t`.
    fn encode<'b>(&mut self, s: &LogSample, t: u64, buf: &'b mut Vec<u8>) -> &'b [u8] {
        let effort = s.joint_torque_nm.as_ref();
        if effort.is_some() != self.with_effort {
            self.build(effort.is_some());
        }
        // Field 1 (`timestamp`) comes first in tag order; an empty `joints` adds nothing.
        encode(
            &JointStates {
                timestamp: stamp(t),
                joints: Vec::new(),
            },
            buf,
        );
        let base = buf.len();
        buf.extend_from_slice(&self.template);
        let mut at = self.at.iter();
        let mut put = |offset: usize, v: f64| buf[base + offset..base + offset + 8].copy_from_slice(&v.to_le_bytes());
        for a in 0..2 {
            for i in 0..s.q[a].len() {
                let Some(&[p, v, e]) = at.next() else { break };
                put(p, s.q[a][i]);
                put(v, s.qd[a][i]);
                if let Some(effort) = effort {
                    put(e, effort[a][i]);
                }
            }
        }
        buf
    }
}

/// The control-rate messages (`/joint_states`, `/wrench/<arm>`, `/payload/*`, `/tracking_error`,
/// `/internal_force`), kept between samples.
pub(super) struct SampleMessages {
    joints: JointStatesBytes,
    wrench: [WrenchStamped; 2],
    pose: PoseInFrame,
    error: TrackingError,
    internal: InternalForce,
}

impl SampleMessages {
    pub(super) fn new(c: &LogContext) -> Self {
        let names = (0..2).flat_map(|a| c.joint_names[a].iter().cloned()).collect();
        SampleMessages {
            joints: JointStatesBytes::new(names),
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
        self.joints.encode(s, t, buf)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::log::JointValues;
    use crate::log::test_util::sample;
    use foxglove::messages::JointState;

    /// What prost writes for the sample's joint states (the encoding the template replaces).
    fn prost_bytes(names: &[String], s: &LogSample, t: u64) -> Vec<u8> {
        let mut joints = Vec::new();
        let mut name = names.iter();
        for a in 0..2 {
            for i in 0..s.q[a].len() {
                joints.push(JointState {
                    name: name.next().unwrap().clone(),
                    position: Some(s.q[a][i]),
                    velocity: Some(s.qd[a][i]),
                    acceleration: None,
                    effort: s.joint_torque_nm.as_ref().map(|e| e[a][i]),
                });
            }
        }
        JointStates {
            timestamp: stamp(t),
            joints,
        }
        .encode_to_vec()
    }

    #[test]
    fn the_joint_states_template_encodes_as_prost_does() {
        let mut rng = bimanual_kinematics::rng::SplitMix64::new(13);
        // Short, 127- and 128-byte (a two-byte length) and non-ASCII names; arms of 1 to 7 joints.
        let long = |n: usize| "j".repeat(n);
        for (left, right) in [(7usize, 7usize), (1, 6), (3, 2)] {
            let names: Vec<String> = (0..left + right)
                .map(|k| match k % 4 {
                    0 => format!("left_joint_{k}"),
                    1 => long(127),
                    2 => long(128 + k),
                    _ => format!("gelenk_ä_{k}"),
                })
                .collect();
            let mut bytes = JointStatesBytes::new(names.clone());
            let mut buf = Vec::new();
            for k in 0..40 {
                let mut s = sample(k);
                let mut values = |n: usize| {
                    let v: Vec<f64> = (0..n).map(|_| rng.range(-1e3, 1e3)).collect();
                    JointValues::new(&v)
                };
                s.q = [values(left), values(right)];
                s.qd = [values(left), values(right)];
                // Efforts come and go (a run keeps one or the other; the template follows).
                s.joint_torque_nm = (k % 3 != 0).then(|| [values(left), values(right)]);
                if k == 5 {
                    s.q[0][0] = -0.0;
                }
                // Log times from 0 to beyond 2^32 s in ns (timestamps of every varint length).
                let t = [0u64, 1, 999_999_999, 1_700_000_000_123_456_789, u64::MAX / 3][k % 5];
                let ours = bytes.encode(&s, t, &mut buf).to_vec();
                assert_eq!(ours, prost_bytes(&names, &s, t), "arms {left}+{right}, sample {k}");
                assert_eq!(JointStates::decode(ours.as_slice()).unwrap().joints.len(), left + right);
            }
        }
    }
}
