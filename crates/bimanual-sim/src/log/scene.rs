//! The `/scene` entities: the payload and its desired pose as boxes, and each wrist's force and
//! torque as arrows.

use std::fmt::Write as _;

use nalgebra::{UnitQuaternion, Vector3};

use super::encode::Json;
use super::writer::{Channels, Out};
use super::{LogContext, LogSample};

/// Rotation taking +x onto `v` (for arrows, which point along +x).
fn x_onto(v: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(&Vector3::x(), v)
        .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI))
}

fn entity_start(j: &mut Json, t: u64, frame: &str, id: &str) {
    j.0.push_str(r#"{"timestamp":"#);
    j.time(t);
    j.0.push_str(r#","frame_id":"#);
    j.string(frame);
    j.0.push_str(r#","id":"#);
    j.string(id);
    j.0.push_str(r#","lifetime":{"sec":0,"nsec":0},"frame_locked":true,"metadata":[]"#);
}

const EMPTY_REST: &str = r#","spheres":[],"cylinders":[],"lines":[],"triangles":[],"texts":[],"models":[]}"#;

fn cube(j: &mut Json, size: &Vector3<f64>, rgba: [f64; 4]) {
    j.0.push_str(r#"{"pose":{"position":{"x":0,"y":0,"z":0},"orientation":{"x":0,"y":0,"z":0,"w":1}},"size":"#);
    j.vec3(size.as_slice());
    let _ = write!(
        j.0,
        r#","color":{{"r":{},"g":{},"b":{},"a":{}}}}}"#,
        rgba[0], rgba[1], rgba[2], rgba[3]
    );
}

fn arrow(j: &mut Json, v: &Vector3<f64>, metres_per_unit: f64, rgba: [f64; 4]) {
    let len = v.norm() * metres_per_unit;
    j.0.push_str(r#"{"pose":{"position":{"x":0,"y":0,"z":0},"orientation":"#);
    j.quat(&x_onto(v));
    j.0.push_str(r#"},"shaft_length":"#);
    j.num(len);
    let _ = write!(
        j.0,
        r#","shaft_diameter":0.01,"head_length":0.03,"head_diameter":0.025,"color":{{"r":{},"g":{},"b":{},"a":{}}}}}"#,
        rgba[0], rgba[1], rgba[2], rgba[3]
    );
}

/// Force arrows: 5 mm per N; torque arrows: 20 mm per N·m.
const FORCE_SCALE_M_PER_N: f64 = 0.005;
const TORQUE_SCALE_M_PER_NM: f64 = 0.02;

pub(super) fn write_scene(
    out: &mut Out,
    j: &mut Json,
    c: &LogContext,
    ch: &Channels,
    s: &LogSample,
    t: u64,
) -> Result<(), String> {
    j.0.clear();
    j.0.push_str(r#"{"deletions":[],"entities":["#);
    entity_start(j, t, "payload", "payload");
    j.0.push_str(r#","arrows":[],"cubes":["#);
    cube(j, &c.payload_size_m, [0.85, 0.65, 0.2, 0.9]);
    j.0.push(']');
    j.0.push_str(EMPTY_REST);
    j.0.push(',');
    entity_start(j, t, "payload_desired", "payload_desired");
    j.0.push_str(r#","arrows":[],"cubes":["#);
    cube(j, &c.payload_size_m, [0.3, 0.8, 0.3, 0.25]);
    j.0.push(']');
    j.0.push_str(EMPTY_REST);
    if let Some(ws) = &s.wrench_sensor {
        for (w, arm) in ws.iter().zip(&c.arm_names) {
            j.0.push(',');
            let frame = format!("{arm}_ft_sensor");
            entity_start(j, t, &frame, &format!("{arm}_wrench"));
            j.0.push_str(r#","arrows":["#);
            arrow(
                j,
                &Vector3::new(w[0], w[1], w[2]),
                FORCE_SCALE_M_PER_N,
                [0.9, 0.2, 0.2, 1.0],
            );
            j.0.push(',');
            arrow(
                j,
                &Vector3::new(w[3], w[4], w[5]),
                TORQUE_SCALE_M_PER_NM,
                [0.2, 0.4, 0.95, 1.0],
            );
            j.0.push_str(r#"],"cubes":[]"#);
            j.0.push_str(EMPTY_REST);
        }
    }
    j.0.push_str("]}");
    out.send(ch.scene, t, j.0.as_bytes())
}
