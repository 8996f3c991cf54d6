//! The `/scene` entities: the payload and its desired pose as boxes, and each wrist's force and
//! torque as arrows.

use foxglove::messages::{
    ArrowPrimitive, Color, CubePrimitive, Duration, Pose as FgPose, Quaternion, SceneEntity, SceneUpdate,
    Vector3 as FgVector3,
};
use nalgebra::{UnitQuaternion, Vector3};

use super::encode::{encode, quat, stamp};
use super::{LogContext, LogSample};

/// Rotation taking +x onto `v` (for arrows, which point along +x).
fn x_onto(v: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(&Vector3::x(), v)
        .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI))
}

/// Force arrows: 5 mm per N; torque arrows: 20 mm per N·m.
const FORCE_SCALE_M_PER_N: f64 = 0.005;
const TORQUE_SCALE_M_PER_NM: f64 = 0.02;

fn color([r, g, b, a]: [f64; 4]) -> Option<Color> {
    Some(Color { r, g, b, a })
}

fn at_origin() -> Option<FgPose> {
    Some(FgPose {
        position: Some(FgVector3::default()),
        orientation: Some(Quaternion {
            w: 1.0,
            ..Default::default()
        }),
    })
}

fn entity(frame: &str, id: &str) -> SceneEntity {
    SceneEntity {
        frame_id: frame.to_string(),
        id: id.to_string(),
        lifetime: Some(Duration::new(0, 0)), // forever
        frame_locked: true,
        ..Default::default()
    }
}

fn cube(size: &Vector3<f64>, rgba: [f64; 4]) -> CubePrimitive {
    CubePrimitive {
        pose: at_origin(),
        size: Some(FgVector3 {
            x: size.x,
            y: size.y,
            z: size.z,
        }),
        color: color(rgba),
    }
}

fn arrow(rgba: [f64; 4]) -> ArrowPrimitive {
    ArrowPrimitive {
        pose: at_origin(),
        shaft_length: 0.0,
        shaft_diameter: 0.01,
        head_length: 0.03,
        head_diameter: 0.025,
        color: color(rgba),
    }
}

/// Points arrow `a` along `v`, `metres_per_unit` long per unit of |v|.
fn point(a: &mut ArrowPrimitive, v: Vector3<f64>, metres_per_unit: f64) {
    a.shaft_length = v.norm() * metres_per_unit;
    if let Some(p) = &mut a.pose {
        p.orientation = quat(&x_onto(&v));
    }
}

/// The `/scene` message, built once; each sample updates its times and arrows.
pub(super) struct Scene {
    message: SceneUpdate,
}

impl Scene {
    pub(super) fn new(c: &LogContext) -> Scene {
        let mut payload = entity("payload", "payload");
        payload.cubes.push(cube(&c.payload_size_m, [0.85, 0.65, 0.2, 0.9]));
        let mut desired = entity("payload_desired", "payload_desired");
        desired.cubes.push(cube(&c.payload_size_m, [0.3, 0.8, 0.3, 0.25]));
        let mut entities = vec![payload, desired];
        if c.physics {
            for arm in &c.arm_names {
                let mut e = entity(&format!("{arm}_ft_sensor"), &format!("{arm}_wrench"));
                e.arrows = vec![arrow([0.9, 0.2, 0.2, 1.0]), arrow([0.2, 0.4, 0.95, 1.0])];
                entities.push(e);
            }
        }
        Scene {
            message: SceneUpdate {
                deletions: Vec::new(),
                entities,
            },
        }
    }

    pub(super) fn encode<'b>(&mut self, s: &LogSample, t: u64, buf: &'b mut Vec<u8>) -> &'b [u8] {
        for e in &mut self.message.entities {
            e.timestamp = stamp(t);
        }
        if let Some(ws) = &s.wrench_sensor {
            for (e, w) in self.message.entities[2..].iter_mut().zip(ws) {
                point(&mut e.arrows[0], Vector3::new(w[0], w[1], w[2]), FORCE_SCALE_M_PER_N);
                point(&mut e.arrows[1], Vector3::new(w[3], w[4], w[5]), TORQUE_SCALE_M_PER_NM);
            }
        }
        encode(&self.message, buf)
    }
}
