//! The JSON text of the control-rate topics (`/joint_states`, `/wrench/<arm>`, `/payload/*`,
//! `/tracking_error`, `/internal_force`) and the [`Json`] helper every encoder writes with.

use std::fmt::Write as _;

use bimanual_kinematics::se3::Pose;
use nalgebra::UnitQuaternion;

use super::writer::{Channels, Out};
use super::{LogContext, LogSample};

/// JSON text helpers writing into one reused buffer.
pub(super) struct Json(pub(super) String);

impl Json {
    /// A number. [`McapLog::push`](super::McapLog::push) keeps samples with non-finite or huge
    /// values out of the writer, so every value and everything derived from one is finite here;
    /// `null` (JSON has no NaN) is only the last resort of a value that still is not.
    pub(super) fn num(&mut self, v: f64) {
        if v.is_finite() {
            let _ = write!(self.0, "{v:?}");
        } else {
            self.0.push_str("null");
        }
    }
    pub(super) fn time(&mut self, ns: u64) {
        let _ = write!(
            self.0,
            r#"{{"sec":{},"nsec":{}}}"#,
            ns / 1_000_000_000,
            ns % 1_000_000_000
        );
    }
    pub(super) fn vec3(&mut self, v: &[f64]) {
        self.0.push_str(r#"{"x":"#);
        self.num(v[0]);
        self.0.push_str(r#","y":"#);
        self.num(v[1]);
        self.0.push_str(r#","z":"#);
        self.num(v[2]);
        self.0.push('}');
    }
    pub(super) fn quat(&mut self, q: &UnitQuaternion<f64>) {
        let c = q.coords; // (x, y, z, w)
        self.0.push_str(r#"{"x":"#);
        self.num(c.x);
        self.0.push_str(r#","y":"#);
        self.num(c.y);
        self.0.push_str(r#","z":"#);
        self.num(c.z);
        self.0.push_str(r#","w":"#);
        self.num(c.w);
        self.0.push('}');
    }
    pub(super) fn pose(&mut self, p: &Pose) {
        self.0.push_str(r#"{"position":"#);
        self.vec3(p.translation.vector.as_slice());
        self.0.push_str(r#","orientation":"#);
        self.quat(&UnitQuaternion::from_rotation_matrix(&p.rotation));
        self.0.push('}');
    }
    pub(super) fn string(&mut self, s: &str) {
        self.0.push('"');
        for ch in s.chars() {
            match ch {
                '"' => self.0.push_str("\\\""),
                '\\' => self.0.push_str("\\\\"),
                c if (c as u32) < 0x20 => {
                    let _ = write!(self.0, "\\u{:04x}", c as u32);
                }
                c => self.0.push(c),
            }
        }
        self.0.push('"');
    }
}

pub(super) fn write_sample(
    out: &mut Out,
    j: &mut Json,
    c: &LogContext,
    ch: &Channels,
    s: &LogSample,
    t: u64,
) -> Result<(), String> {
    // /joint_states
    j.0.clear();
    j.0.push_str(r#"{"timestamp":"#);
    j.time(t);
    j.0.push_str(r#","joints":["#);
    for a in 0..2 {
        for i in 0..s.q[a].len() {
            if a + i > 0 {
                j.0.push(',');
            }
            j.0.push_str(r#"{"name":"#);
            j.string(&c.joint_names[a][i]);
            j.0.push_str(r#","position":"#);
            j.num(s.q[a][i]);
            j.0.push_str(r#","velocity":"#);
            j.num(s.qd[a][i]);
            if let Some(e) = &s.joint_torque_nm {
                j.0.push_str(r#","effort":"#);
                j.num(e[a][i]);
            }
            j.0.push('}');
        }
    }
    j.0.push_str("]}");
    out.send(ch.joints, t, j.0.as_bytes())?;
    // /wrench/<arm>
    if let (Some(ws), Some(wt)) = (&s.wrench_sensor, &s.wrench_torso) {
        for a in 0..2 {
            j.0.clear();
            j.0.push_str(r#"{"timestamp":"#);
            j.time(t);
            j.0.push_str(r#","frame_id":"#);
            j.string(&format!("{}_ft_sensor", c.arm_names[a]));
            j.0.push_str(r#","force":"#);
            j.vec3(&ws[a][0..3]);
            j.0.push_str(r#","torque":"#);
            j.vec3(&ws[a][3..6]);
            j.0.push_str(r#","torso_frame_id":"#);
            j.string(&c.root_frame);
            j.0.push_str(r#","force_in_torso":"#);
            j.vec3(&wt[a][0..3]);
            j.0.push_str(r#","torque_in_torso":"#);
            j.vec3(&wt[a][3..6]);
            j.0.push('}');
            out.send(ch.wrench[a], t, j.0.as_bytes())?;
        }
    }
    // /payload/desired, /payload/actual
    for (id, p) in [(ch.desired, &s.desired), (ch.actual, &s.actual)] {
        j.0.clear();
        j.0.push_str(r#"{"timestamp":"#);
        j.time(t);
        j.0.push_str(r#","frame_id":"#);
        j.string(&c.root_frame);
        j.0.push_str(r#","pose":"#);
        j.pose(p);
        j.0.push('}');
        out.send(id, t, j.0.as_bytes())?;
    }
    // /tracking_error
    let dp = (s.desired.translation.vector - s.actual.translation.vector) * 1e3;
    let (ex, ez) = crate::summary::euler_errors_deg(&s.desired, &s.actual);
    let angle = bimanual_kinematics::se3::so3_log(&(s.desired.rotation * s.actual.rotation.inverse()))
        .norm()
        .to_degrees();
    j.0.clear();
    j.0.push_str(r#"{"timestamp":"#);
    j.time(t);
    j.0.push_str(r#","position_mm":"#);
    j.vec3(dp.as_slice());
    j.0.push_str(r#","euler_xyz_deg":"#);
    j.vec3(ex.as_slice());
    j.0.push_str(r#","euler_zyx_deg":"#);
    j.vec3(ez.as_slice());
    j.0.push_str(r#","position_norm_mm":"#);
    j.num(dp.norm());
    j.0.push_str(r#","attitude_deg":"#);
    j.num(angle);
    j.0.push('}');
    out.send(ch.error, t, j.0.as_bytes())?;
    // /internal_force
    if let Some(i) = &s.internal {
        j.0.clear();
        j.0.push_str(r#"{"timestamp":"#);
        j.time(t);
        j.0.push_str(r#","squeeze_n":"#);
        j.num(i[0]);
        j.0.push_str(r#","internal_force_n":"#);
        j.num(i[1]);
        j.0.push_str(r#","internal_moment_nm":"#);
        j.num(i[2]);
        j.0.push('}');
        out.send(ch.internal, t, j.0.as_bytes())?;
    }
    Ok(())
}
