//! The robot's data: the D-H table, joint limits, link bodies and masses, effort sizing, and
//! the arms built directly from the D-H table.

use std::f64::consts::FRAC_PI_2;

use bimanual_kinematics::chain::{Chain, DhConvention, DhRow, Inertial, JointSpec};
use bimanual_kinematics::error::ModelError;
use bimanual_kinematics::se3::{Pose, rot_y, rotation, translation};
use nalgebra::{Matrix3, Vector3};

/// The standard D-H table of each arm, `T_i = Rz(q_i + θ0_i) · Tz(d_i) · Tx(a_i) · Rx(α_i)`.
pub const DH_TABLE: [DhRow; 7] = [
    DhRow {
        a: 0.0,
        alpha: FRAC_PI_2,
        d: 0.0,
        theta0: 0.0,
    },
    DhRow {
        a: 0.0,
        alpha: FRAC_PI_2,
        d: 0.0,
        theta0: FRAC_PI_2,
    },
    DhRow {
        a: 0.50,
        alpha: 0.0,
        d: 0.0,
        theta0: 0.0,
    },
    DhRow {
        a: 0.50,
        alpha: 0.0,
        d: 0.0,
        theta0: 0.0,
    },
    DhRow {
        a: 0.0,
        alpha: FRAC_PI_2,
        d: 0.0,
        theta0: 0.0,
    },
    DhRow {
        a: 0.0,
        alpha: -FRAC_PI_2,
        d: 0.0,
        theta0: 0.0,
    },
    DhRow {
        a: 0.0,
        alpha: 0.0,
        d: 0.15,
        theta0: 0.0,
    },
];

/// Joint limits, ± degrees, joints 1..7.
pub const LIMITS_DEG: [f64; 7] = [180.0, 120.0, 170.0, 150.0, 170.0, 120.0, 180.0];

/// Joint speed limits (rad/s): shoulder, elbow, wrist.
pub const VELOCITY_LIMITS: [f64; 7] = [2.0, 2.0, 2.0, 2.5, 3.0, 3.0, 3.0];

/// Arm base positions in the torso frame (m): y = ±0.30, z = 0.25.
pub const SHOULDER_Y_M: f64 = 0.30;
/// Height of both arm bases above the torso origin (m); see [`SHOULDER_Y_M`].
pub const SHOULDER_Z_M: f64 = 0.25;

/// Distance from the wrist centre to the flange (and F/T sensor frame) along joint 7's axis (m).
pub const FLANGE_Z_M: f64 = 0.04;

/// Standard gravity (m/s²) used for the effort sizing.
pub const G: f64 = 9.81;

/// Payload the effort limits are sized for (kg) and its centre beyond the tool point (m).
pub const SIZING_PAYLOAD_KG: f64 = 10.0;
/// Distance of the sizing payload's centre beyond the tool point, along the stretched arm (m).
pub const SIZING_PAYLOAD_OFFSET_M: f64 = 0.20;

/// Effort limits are this multiple of the static one-arm holding torque at full reach.
pub const EFFORT_MARGIN: f64 = 1.5;

/// The two arms.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// The left arm (arm 0), its base at y = +[`SHOULDER_Y_M`] in the torso frame.
    Left,
    /// The right arm (arm 1), its base at y = −[`SHOULDER_Y_M`] in the torso frame.
    Right,
}

impl Side {
    /// Both sides, left first (the arm order everywhere: 0 left, 1 right).
    pub const BOTH: [Side; 2] = [Side::Left, Side::Right];

    /// `left` or `right`: the prefix of the arm's joint and frame names.
    pub fn name(self) -> &'static str {
        match self {
            Side::Left => "left",
            Side::Right => "right",
        }
    }

    fn sign(self) -> f64 {
        match self {
            Side::Left => 1.0,
            Side::Right => -1.0,
        }
    }
}

/// `torso_from_arm_base`: the arm's D-H frame 0, rotated Ry(+90°) so joint 1's axis points
/// forward (+x of the torso).
pub fn torso_from_arm_base(side: Side) -> Pose {
    translation(0.0, side.sign() * SHOULDER_Y_M, SHOULDER_Z_M) * rotation(rot_y(FRAC_PI_2))
}

/// Shape of a link body, in the link frame.
#[derive(Debug, Clone, Copy)]
pub enum Shape {
    /// Solid cylinder along its local z axis.
    Cylinder {
        /// Radius (m).
        radius: f64,
        /// Length along z (m), centred on the shape origin.
        length: f64,
    },
    /// Solid box with full side lengths.
    Box {
        /// Full side lengths along the shape's x, y and z axes (m), centred on the shape origin.
        size: [f64; 3],
    },
}

/// One rigid body of the model: mass, shape, and where the shape sits in the link frame.
#[derive(Debug, Clone, Copy)]
pub struct Body {
    /// Mass (kg).
    pub mass_kg: f64,
    /// Geometry, which with the mass gives the inertia (uniform density).
    pub shape: Shape,
    /// Pose of the shape in the link frame (a cylinder lies along the shape's z axis).
    pub link_from_shape: Pose,
    /// Distance of its centre from the shoulder along a fully stretched arm (m); for sizing.
    pub reach_m: f64,
}

impl Body {
    /// Solid-body inertia in the link frame.
    pub fn inertial(&self) -> Inertial {
        let m = self.mass_kg;
        let diag = match self.shape {
            Shape::Cylinder { radius: r, length: l } => {
                let perp = m * (3.0 * r * r + l * l) / 12.0;
                Vector3::new(perp, perp, 0.5 * m * r * r)
            }
            Shape::Box { size: [x, y, z] } => Vector3::new(
                m * (y * y + z * z) / 12.0,
                m * (x * x + z * z) / 12.0,
                m * (x * x + y * y) / 12.0,
            ),
        };
        Inertial {
            mass_kg: m,
            com_m: Vector3::zeros(),
            inertia_kg_m2: Matrix3::from_diagonal(&diag),
        }
        .transformed(&self.link_from_shape)
    }
}

fn along_x(centre_x: f64) -> Pose {
    translation(centre_x, 0.0, 0.0) * rotation(rot_y(FRAC_PI_2))
}

/// The seven link bodies of an arm (in the URDF link frames, which are the joint axis frames).
pub fn link_bodies() -> [Body; 7] {
    let cyl = |radius, length| Shape::Cylinder { radius, length };
    [
        Body {
            mass_kg: 2.0,
            shape: cyl(0.06, 0.10),
            link_from_shape: Pose::identity(),
            reach_m: 0.0,
        },
        Body {
            mass_kg: 2.0,
            shape: cyl(0.06, 0.10),
            link_from_shape: Pose::identity(),
            reach_m: 0.0,
        },
        Body {
            mass_kg: 3.5,
            shape: cyl(0.05, 0.50),
            link_from_shape: along_x(0.25),
            reach_m: 0.25,
        },
        Body {
            mass_kg: 2.5,
            shape: cyl(0.045, 0.50),
            link_from_shape: along_x(0.25),
            reach_m: 0.75,
        },
        Body {
            mass_kg: 1.2,
            shape: cyl(0.045, 0.08),
            link_from_shape: Pose::identity(),
            reach_m: 1.0,
        },
        Body {
            mass_kg: 1.0,
            shape: cyl(0.04, 0.08),
            link_from_shape: Pose::identity(),
            reach_m: 1.0,
        },
        Body {
            mass_kg: 0.5,
            shape: cyl(0.04, FLANGE_Z_M),
            link_from_shape: translation(0.0, 0.0, 0.5 * FLANGE_Z_M),
            reach_m: 1.0 + 0.5 * FLANGE_Z_M,
        },
    ]
}

/// The hand: a box from the flange to the tool point, in the F/T sensor frame.
pub fn hand_body() -> Body {
    let length = DH_TABLE[6].d - FLANGE_Z_M;
    Body {
        mass_kg: 1.0,
        shape: Shape::Box {
            size: [0.08, 0.08, length],
        },
        link_from_shape: translation(0.0, 0.0, 0.5 * length),
        reach_m: 1.0 + FLANGE_Z_M + 0.5 * length,
    }
}

/// The torso: a fixed box, in the torso frame.
pub fn torso_body() -> Body {
    Body {
        mass_kg: 30.0,
        shape: Shape::Box {
            size: [0.30, 0.44, 0.80],
        },
        link_from_shape: Pose::identity(),
        reach_m: 0.0,
    }
}

/// Effort limit of each joint (N·m): [`EFFORT_MARGIN`] times the static torque that holds the
/// sizing payload at full reach with one arm, every lever taken perpendicular to the joint axis
/// (the worst orientation), rounded up to 10 N·m.
pub fn effort_limits() -> [f64; 7] {
    let shoulder_to = [0.0, 0.0, 0.0, 0.5, 1.0, 1.0, 1.0];
    let tool_reach = 1.0 + DH_TABLE[6].d;
    let bodies = link_bodies();
    let mut out = [0.0; 7];
    for (i, &s) in shoulder_to.iter().enumerate() {
        let mut moment = SIZING_PAYLOAD_KG * (tool_reach + SIZING_PAYLOAD_OFFSET_M - s);
        for b in bodies[i..].iter().chain(std::iter::once(&hand_body())) {
            moment += b.mass_kg * (b.reach_m - s).max(0.0);
        }
        out[i] = (EFFORT_MARGIN * G * moment / 10.0).ceil() * 10.0;
    }
    out
}

/// Joint names `left_j1..left_j7` / `right_j1..right_j7`.
pub fn joint_name(side: Side, i: usize) -> String {
    format!("{}_j{}", side.name(), i + 1)
}

fn joint_specs(side: Side) -> Vec<JointSpec> {
    let effort = effort_limits();
    (0..7)
        .map(|i| JointSpec {
            name: joint_name(side, i),
            lower_rad: -LIMITS_DEG[i].to_radians(),
            upper_rad: LIMITS_DEG[i].to_radians(),
            velocity_limit_rad_s: VELOCITY_LIMITS[i],
            effort_limit_nm: effort[i],
        })
        .collect()
}

/// One arm built directly from the D-H table, base in the torso frame, tool = D-H frame 7.
pub fn dh_arm(side: Side) -> Result<Chain, ModelError> {
    let chain = Chain::from_dh(
        &DH_TABLE,
        DhConvention::Standard,
        torso_from_arm_base(side),
        Pose::identity(),
        Some(joint_specs(side)),
    )?;
    Ok(chain.with_frame_names("torso", format!("{}_tool", side.name())))
}
