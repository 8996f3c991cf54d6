//! The protobuf bytes of every logged topic. Each message is built once, with its names and
//! frames, and only its numbers are updated per sample, so encoding allocates nothing after the
//! first sample.

use bimanual_kinematics::se3::Pose;
use foxglove::messages::{Quaternion, Timestamp, Vector3};
use nalgebra::UnitQuaternion;
use prost::Message;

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

/// Encodes `m` into the reused buffer `buf` and returns the bytes.
pub(super) fn encode<'b>(m: &impl Message, buf: &'b mut Vec<u8>) -> &'b [u8] {
    buf.clear();
    // A Vec grows as needed, so encoding into it cannot run out of room.
    m.encode(buf).expect("a Vec<u8> has room for any message");
    buf
}

/// Appends field 1 (`timestamp`) at log time `t` as prost writes a `foxglove.Timestamp`: `uint32`
/// seconds (tag 1) and nanoseconds (tag 2), each left out when zero. By hand because prost's
/// generic path (lengths, then bytes) costs more than the rest of a small message.
fn stamp_field(t: u64, buf: &mut Vec<u8>) {
    fn varint(mut v: u32, buf: &mut Vec<u8>) {
        while v >= 0x80 {
            buf.push((v as u8) | 0x80);
            v >>= 7;
        }
        buf.push(v as u8);
    }
    let Some(stamp) = stamp(t) else { return };
    buf.push((1 << 3) | LEN);
    let len_at = buf.len();
    buf.push(0);
    if stamp.sec() != 0 {
        buf.push(1 << 3);
        varint(stamp.sec(), buf);
    }
    if stamp.nsec() != 0 {
        buf.push(2 << 3);
        varint(stamp.nsec(), buf);
    }
    // At most 2 × (1 + 5) bytes: the length fits one byte.
    buf[len_at] = (buf.len() - len_at - 1) as u8;
}

/// A protobuf message laid out once, every field present, with an 8-byte slot for each of its
/// 64-bit numbers; per sample only the timestamp (field 1, first in tag order) is encoded and
/// the numbers are written into their slots. prost writes fields in tag order, as this does, but
/// leaves out implicit-presence numbers that are zero; the layout writes them, so its bytes are
/// prost's whenever no such number is zero and otherwise decode to the same message. The
/// `*_encode_as_prost_does` tests check both.
#[derive(Debug, Default)]
struct Layout {
    bytes: Vec<u8>,
    /// Where each number's eight bytes start in `bytes`, in the order they are given.
    slots: Vec<usize>,
}

/// Wire types.
const I64: u8 = 1;
const LEN: u8 = 2;

impl Layout {
    fn key(&mut self, tag: u8, wire: u8) {
        // Every tag here is below 16, so the key is one byte.
        debug_assert!(tag < 16);
        self.bytes.push((tag << 3) | wire);
    }

    /// A `double` (or `optional double`) field.
    fn double(mut self, tag: u8) -> Self {
        self.key(tag, I64);
        self.slots.push(self.bytes.len());
        self.bytes.extend_from_slice(&[0; 8]);
        self
    }

    /// A `string` field; left out when empty, as prost does.
    fn text(mut self, tag: u8, s: &str) -> Self {
        if !s.is_empty() {
            self.key(tag, LEN);
            prost::encoding::encode_varint(s.len() as u64, &mut self.bytes);
            self.bytes.extend_from_slice(s.as_bytes());
        }
        self
    }

    /// A message field (or one element of a repeated one) holding `inner`.
    fn message(mut self, tag: u8, inner: Layout) -> Self {
        self.key(tag, LEN);
        prost::encoding::encode_varint(inner.bytes.len() as u64, &mut self.bytes);
        let base = self.bytes.len();
        self.slots.extend(inner.slots.iter().map(|s| base + s));
        self.bytes.extend_from_slice(&inner.bytes);
        self
    }

    /// A `foxglove.Vector3` field (x, y, z).
    fn vector3(self, tag: u8) -> Self {
        self.message(tag, Layout::default().double(1).double(2).double(3))
    }

    /// The message at log time `t` with `values` in slot order, in `buf`.
    fn encode<'b>(&self, t: u64, values: &[f64], buf: &'b mut Vec<u8>) -> &'b [u8] {
        debug_assert_eq!(values.len(), self.slots.len(), "one value per slot");
        buf.clear();
        stamp_field(t, buf);
        let base = buf.len();
        buf.extend_from_slice(&self.bytes);
        // The message's own bytes, so that each slot costs one bounds check.
        let message = &mut buf[base..];
        for (&at, v) in self.slots.iter().zip(values) {
            message[at..at + 8].copy_from_slice(&v.to_le_bytes());
        }
        buf
    }
}

/// `foxglove.JointStates`: per joint, field 2 (`joints`) holding its name and, as explicit-
/// presence doubles, position (always), velocity (when the sample has it) and effort (with
/// physics). A value the sample lacks is left out, which readers take as "not measured".
struct JointStatesLayout {
    names: Vec<String>,
    /// Which optional fields the layout holds: velocity, effort (the samples of one run all
    /// have the same, so the layout is rebuilt only if that changes).
    with: (bool, bool),
    layout: Layout,
    /// The numbers in slot order, reused between samples.
    values: Vec<f64>,
}

impl JointStatesLayout {
    fn new(names: Vec<String>) -> Self {
        let mut b = JointStatesLayout {
            names,
            with: (true, false),
            layout: Layout::default(),
            values: Vec::new(),
        };
        b.build((true, false));
        b
    }

    fn build(&mut self, with: (bool, bool)) {
        self.with = with;
        let (velocity, effort) = with;
        self.layout = self.names.iter().fold(Layout::default(), |layout, name| {
            let mut joint = Layout::default().text(1, name).double(2);
            if velocity {
                joint = joint.double(3);
            }
            if effort {
                joint = joint.double(5);
            }
            layout.message(2, joint)
        });
        self.values = vec![0.0; self.layout.slots.len()];
    }

    /// Both arms' joints in chain order (velocity when known, effort only with physics) at `t`.
    fn encode<'b>(&mut self, s: &LogSample, t: u64, buf: &'b mut Vec<u8>) -> &'b [u8] {
        let (velocity, effort) = (s.qd.as_ref(), s.joint_torque_nm.as_ref());
        let with = (velocity.is_some(), effort.is_some());
        if with != self.with {
            self.build(with);
        }
        let per_joint = 1 + usize::from(with.0) + usize::from(with.1);
        let mut joint = self.values.chunks_exact_mut(per_joint);
        for a in 0..2 {
            for i in 0..s.q[a].len() {
                let Some(v) = joint.next() else { break };
                v[0] = s.q[a][i];
                let mut k = 1;
                if let Some(qd) = velocity {
                    v[k] = qd[a][i];
                    k += 1;
                }
                if let Some(effort) = effort {
                    v[k] = effort[a][i];
                }
            }
        }
        self.layout.encode(t, &self.values, buf)
    }
}

/// The control-rate messages (`/joint_states`, `/wrench/<arm>`, `/payload/*`, `/tracking_error`,
/// `/internal_force`), laid out once per run.
pub(super) struct SampleMessages {
    joints: JointStatesLayout,
    /// `bimanual.WrenchStamped` per arm: force, torque (sensor axes), then both in torso axes.
    wrench: [Layout; 2],
    /// `foxglove.PoseInFrame` in the root frame: position, then orientation x, y, z, w.
    pose: Layout,
    /// `bimanual.TrackingError`: position (mm), x-y-z and z-y-x Euler angles (deg), the norms.
    error: Layout,
    /// `bimanual.InternalForce`: squeeze, |force|, |moment|.
    internal: Layout,
}

impl SampleMessages {
    pub(super) fn new(c: &LogContext) -> Self {
        let names = (0..2).flat_map(|a| c.joint_names[a].iter().cloned()).collect();
        SampleMessages {
            joints: JointStatesLayout::new(names),
            wrench: std::array::from_fn(|a| {
                let sensor = Layout::default().text(2, &c.sensor_frames[a]).vector3(3).vector3(4);
                sensor.text(5, &c.root_frame).vector3(6).vector3(7)
            }),
            pose: Layout::default().text(2, &c.root_frame).message(
                3,
                Layout::default()
                    .vector3(1)
                    .message(2, Layout::default().double(1).double(2).double(3).double(4)),
            ),
            error: Layout::default().vector3(2).vector3(3).vector3(4).double(5).double(6),
            internal: Layout::default().double(2).double(3).double(4),
        }
    }

    /// `/joint_states`: both arms' joints in chain order (effort only with physics).
    pub(super) fn joints<'b>(&mut self, s: &LogSample, t: u64, buf: &'b mut Vec<u8>) -> &'b [u8] {
        self.joints.encode(s, t, buf)
    }

    /// `/wrench/<arm>` of arm `a`, if the sample has wrenches.
    pub(super) fn wrench<'b>(&self, a: usize, s: &LogSample, t: u64, buf: &'b mut Vec<u8>) -> Option<&'b [u8]> {
        let (ws, wt) = (s.wrench_sensor.as_ref()?, s.wrench_torso.as_ref()?);
        let mut v = [0.0; 12];
        v[..6].copy_from_slice(&ws[a]);
        v[6..].copy_from_slice(&wt[a]);
        Some(self.wrench[a].encode(t, &v, buf))
    }

    /// `/payload/desired` or `/payload/actual`: a torso_from_payload pose.
    pub(super) fn payload<'b>(&self, p: &Pose, t: u64, buf: &'b mut Vec<u8>) -> &'b [u8] {
        let x = p.translation.vector;
        let q = UnitQuaternion::from_rotation_matrix(&p.rotation).coords; // (x, y, z, w)
        self.pose.encode(t, &[x.x, x.y, x.z, q.x, q.y, q.z, q.w], buf)
    }

    /// `/tracking_error`: desired − actual.
    pub(super) fn error<'b>(&self, s: &LogSample, t: u64, buf: &'b mut Vec<u8>) -> &'b [u8] {
        let dp = (s.desired.translation.vector - s.actual.translation.vector) * 1e3;
        let [ex, ez] = s.euler_error_deg;
        let angle = bimanual_kinematics::se3::so3_log(&(s.desired.rotation * s.actual.rotation.inverse()))
            .norm()
            .to_degrees();
        let v = [
            dp.x,
            dp.y,
            dp.z,
            ex[0],
            ex[1],
            ex[2],
            ez[0],
            ez[1],
            ez[2],
            dp.norm(),
            angle,
        ];
        self.error.encode(t, &v, buf)
    }

    /// `/internal_force`, if the sample has it.
    pub(super) fn internal<'b>(&self, s: &LogSample, t: u64, buf: &'b mut Vec<u8>) -> Option<&'b [u8]> {
        Some(self.internal.encode(t, s.internal.as_ref()?, buf))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::log::JointValues;
    use crate::log::messages::{InternalForce, TrackingError, WrenchStamped};
    use crate::log::test_util::{context, sample};
    use bimanual_kinematics::rng::SplitMix64;
    use foxglove::messages::{JointState, JointStates, PoseInFrame};
    use nalgebra::{Rotation3, Translation3};

    /// What prost writes for the sample's joint states (the encoding the layout replaces).
    fn prost_bytes(names: &[String], s: &LogSample, t: u64) -> Vec<u8> {
        let mut joints = Vec::new();
        let mut name = names.iter();
        for a in 0..2 {
            for i in 0..s.q[a].len() {
                joints.push(JointState {
                    name: name.next().unwrap().clone(),
                    position: Some(s.q[a][i]),
                    velocity: s.qd.as_ref().map(|v| v[a][i]),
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
    fn the_joint_states_layout_encodes_as_prost_does() {
        let mut rng = SplitMix64::new(13);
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
            let mut bytes = JointStatesLayout::new(names.clone());
            let mut buf = Vec::new();
            for k in 0..40 {
                let mut s = sample(k);
                let mut values = |n: usize| {
                    let v: Vec<f64> = (0..n).map(|_| rng.range(-1e3, 1e3)).collect();
                    JointValues::new(&v)
                };
                s.q = [values(left), values(right)];
                // Velocities and efforts come and go (a run keeps one choice; the layout follows).
                s.qd = (k % 4 != 1).then(|| [values(left), values(right)]);
                s.joint_torque_nm = (k % 3 != 0).then(|| [values(left), values(right)]);
                if k == 5 {
                    s.q[0][0] = -0.0;
                }
                // Log times from 0 to beyond 2^32 s in ns.
                let t = [0u64, 1, 999_999_999, 1_700_000_000_123_456_789, u64::MAX / 3][k % 5];
                let ours = bytes.encode(&s, t, &mut buf).to_vec();
                assert_eq!(ours, prost_bytes(&names, &s, t), "arms {left}+{right}, sample {k}");
                assert_eq!(JointStates::decode(ours.as_slice()).unwrap().joints.len(), left + right);
            }
        }
    }

    /// The other control-rate messages as prost writes them from their structs (the encoding
    /// the layouts replace): wrench of arm 0 and 1, desired and actual pose, error, internal.
    fn prost_messages(c: &LogContext, s: &LogSample, t: u64) -> Vec<Vec<u8>> {
        let wrench = |a: usize| {
            let (ws, wt) = (s.wrench_sensor.unwrap()[a], s.wrench_torso.unwrap()[a]);
            WrenchStamped {
                timestamp: stamp(t),
                frame_id: c.sensor_frames[a].clone(),
                force: vec3(&ws[0..3]),
                torque: vec3(&ws[3..6]),
                torso_frame_id: c.root_frame.clone(),
                force_in_torso: vec3(&wt[0..3]),
                torque_in_torso: vec3(&wt[3..6]),
            }
            .encode_to_vec()
        };
        let payload = |p: &Pose| {
            PoseInFrame {
                timestamp: stamp(t),
                frame_id: c.root_frame.clone(),
                pose: pose(p),
            }
            .encode_to_vec()
        };
        let dp = (s.desired.translation.vector - s.actual.translation.vector) * 1e3;
        let [ex, ez] = crate::summary::euler_errors_deg(&s.desired, &s.actual);
        let angle = bimanual_kinematics::se3::so3_log(&(s.desired.rotation * s.actual.rotation.inverse()))
            .norm()
            .to_degrees();
        let error = TrackingError {
            timestamp: stamp(t),
            position_mm: vec3(dp.as_slice()),
            euler_xyz_deg: vec3(ex.as_slice()),
            euler_zyx_deg: vec3(ez.as_slice()),
            position_norm_mm: dp.norm(),
            attitude_deg: angle,
        };
        let i = s.internal.unwrap();
        let internal = InternalForce {
            timestamp: stamp(t),
            squeeze_n: i[0],
            internal_force_n: i[1],
            internal_moment_nm: i[2],
        };
        vec![
            wrench(0),
            wrench(1),
            payload(&s.desired),
            payload(&s.actual),
            error.encode_to_vec(),
            internal.encode_to_vec(),
        ]
    }

    fn layout_messages(m: &SampleMessages, s: &LogSample, t: u64) -> Vec<Vec<u8>> {
        let mut buf = Vec::new();
        vec![
            m.wrench(0, s, t, &mut buf).unwrap().to_vec(),
            m.wrench(1, s, t, &mut buf).unwrap().to_vec(),
            m.payload(&s.desired, t, &mut buf).to_vec(),
            m.payload(&s.actual, t, &mut buf).to_vec(),
            m.error(s, t, &mut buf).to_vec(),
            m.internal(s, t, &mut buf).unwrap().to_vec(),
        ]
    }

    /// A pose as the messages the layouts replace held it.
    fn pose(p: &Pose) -> Option<foxglove::messages::Pose> {
        Some(foxglove::messages::Pose {
            position: vec3(p.translation.vector.as_slice()),
            orientation: quat(&UnitQuaternion::from_rotation_matrix(&p.rotation)),
        })
    }

    fn random_pose(rng: &mut SplitMix64) -> Pose {
        let mut r = || rng.range(-2.0, 2.0);
        Pose::from_parts(
            Translation3::new(r(), r(), r()),
            Rotation3::from_euler_angles(r(), r(), r()),
        )
    }

    /// With no number zero, every layout's bytes are prost's, at log times from 0 to beyond
    /// 2³² s (seconds of 0 and 5 varint bytes, nanoseconds of 1, 4 and 5).
    #[test]
    fn the_sample_layouts_encode_as_prost_does() {
        let c = context();
        let m = SampleMessages::new(&c);
        let mut rng = SplitMix64::new(29);
        for k in 0..50 {
            let mut s = sample(k);
            s.desired = random_pose(&mut rng);
            s.actual = random_pose(&mut rng);
            s.euler_error_deg = crate::summary::euler_errors_deg(&s.desired, &s.actual);
            let mut six = || std::array::from_fn(|_| rng.range(-1e3, 1e3));
            s.wrench_sensor = Some([six(), six()]);
            s.wrench_torso = Some([six(), six()]);
            s.internal = Some([rng.range(-9.0, 9.0), rng.range(0.1, 9.0), rng.range(0.1, 9.0)]);
            let t = [0u64, 1, 999_999_999, 1_700_000_000_123_456_789, u64::MAX / 3][k % 5];
            assert_eq!(layout_messages(&m, &s, t), prost_messages(&c, &s, t), "sample {k}");
        }
    }

    /// Zeros, which prost leaves out and the layouts write, decode to the same messages; so
    /// does −0.0, which the layouts keep and prost writes as nothing (+0.0).
    #[test]
    fn the_sample_layouts_decode_as_prost_with_zeros() {
        let c = context();
        let m = SampleMessages::new(&c);
        let mut s = sample(3);
        s.desired = Pose::identity();
        s.actual = Pose::identity();
        s.wrench_sensor = Some([[0.0, -0.0, 1.5, 0.0, 0.0, -2.0], [0.0; 6]]);
        s.wrench_torso = Some([[-0.0; 6], [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]]);
        s.internal = Some([0.0, -0.0, 4.0]);
        let t = 5;
        let ours = layout_messages(&m, &s, t);
        let theirs = prost_messages(&c, &s, t);
        assert_ne!(ours, theirs, "zeros take bytes in the layouts");
        for a in 0..2 {
            assert_eq!(
                WrenchStamped::decode(ours[a].as_slice()).unwrap(),
                WrenchStamped::decode(theirs[a].as_slice()).unwrap()
            );
        }
        for p in 2..4 {
            assert_eq!(
                PoseInFrame::decode(ours[p].as_slice()).unwrap(),
                PoseInFrame::decode(theirs[p].as_slice()).unwrap()
            );
        }
        assert_eq!(
            TrackingError::decode(ours[4].as_slice()).unwrap(),
            TrackingError::decode(theirs[4].as_slice()).unwrap()
        );
        let internal = InternalForce::decode(ours[5].as_slice()).unwrap();
        assert_eq!(internal, InternalForce::decode(theirs[5].as_slice()).unwrap());
        assert!(internal.internal_force_n.is_sign_negative(), "−0.0 is kept");
        // Frame names are in the wrench's bytes, and a field's value is where its slot says.
        let w = WrenchStamped::decode(ours[0].as_slice()).unwrap();
        assert_eq!(
            (w.frame_id.as_str(), w.torso_frame_id.as_str()),
            ("left_ft_sensor", "torso")
        );
        assert_eq!(w.torque.unwrap().z, -2.0);
    }
}
