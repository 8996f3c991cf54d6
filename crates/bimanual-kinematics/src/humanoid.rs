//! The paper's humanoid: two identical 7-DOF S-R-S arms on a fixed torso.
//!
//! The paper's D-H table was lost with its figures; this model is the project's choice (see
//! issue 2 and `docs/humanoid.md`). The D-H table is the source of truth: [`urdf`] writes
//! `assets/robots/humanoid.urdf` from it, and a test checks that the committed file is exactly
//! what the generator writes, so the two cannot drift.

use std::f64::consts::FRAC_PI_2;
use std::fmt::Write;

use nalgebra::{Matrix3, Vector3};

use crate::chain::{Chain, DhConvention, DhRow, Inertial, JointSpec};
use crate::error::ModelError;
use crate::robot::Robot;
use crate::se3::{Pose, rot_x, rot_y, rot_z, rotation, to_rpy, translation};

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
pub const SHOULDER_Z_M: f64 = 0.25;

/// Distance from the wrist centre to the flange (and F/T sensor frame) along joint 7's axis (m).
pub const FLANGE_Z_M: f64 = 0.04;

/// Standard gravity (m/s²) used for the effort sizing.
pub const G: f64 = 9.81;

/// Payload the effort limits are sized for (kg) and its centre beyond the tool point (m).
pub const SIZING_PAYLOAD_KG: f64 = 10.0;
pub const SIZING_PAYLOAD_OFFSET_M: f64 = 0.20;

/// Effort limits are this multiple of the static one-arm holding torque at full reach.
pub const EFFORT_MARGIN: f64 = 1.5;

/// The two arms.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    Left,
    Right,
}

impl Side {
    pub const BOTH: [Side; 2] = [Side::Left, Side::Right];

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
    Cylinder { radius: f64, length: f64 },
    /// Solid box with full side lengths.
    Box { size: [f64; 3] },
}

/// One rigid body of the model: mass, shape, and where the shape sits in the link frame.
#[derive(Debug, Clone, Copy)]
pub struct Body {
    pub mass_kg: f64,
    pub shape: Shape,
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
            mass: m,
            com: Vector3::zeros(),
            inertia: Matrix3::from_diagonal(&diag),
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
            lower: -LIMITS_DEG[i].to_radians(),
            upper: LIMITS_DEG[i].to_radians(),
            velocity_limit: VELOCITY_LIMITS[i],
            effort_limit: effort[i],
        })
        .collect()
}

/// One arm built directly from the D-H table, base in the torso frame, tool = D-H frame 7.
pub fn dh_arm(side: Side) -> Result<Chain, ModelError> {
    let mut chain = Chain::from_dh(
        &DH_TABLE,
        DhConvention::Standard,
        torso_from_arm_base(side),
        Pose::identity(),
        Some(joint_specs(side)),
    )?;
    chain.base_name = "torso".into();
    chain.tool_name = format!("{}_tool", side.name());
    Ok(chain)
}

/// The committed URDF (`assets/robots/humanoid.urdf`), compiled in so installed wheels have it.
pub const URDF: &str = include_str!("../../../assets/robots/humanoid.urdf");

/// The humanoid from its URDF: arms "left" and "right", from `torso` to `<side>_tool`.
pub fn robot() -> Result<Robot, ModelError> {
    Robot::from_urdf_str(
        URDF,
        &[("left", "torso", "left_tool"), ("right", "torso", "right_tool")],
    )
}

/// Formats a number for the URDF: shortest round-trip text, rounding noise below 1e-15 to 0.
fn num(v: f64) -> String {
    if v.abs() < 1e-15 {
        "0".to_string()
    } else {
        format!("{v}")
    }
}

fn origin(p: &Pose) -> String {
    let t = p.translation.vector;
    let [r, pi, y] = to_rpy(&p.rotation);
    format!(
        r#"<origin xyz="{} {} {}" rpy="{} {} {}"/>"#,
        num(t.x),
        num(t.y),
        num(t.z),
        num(r),
        num(pi),
        num(y)
    )
}

fn geometry(shape: &Shape) -> String {
    match *shape {
        Shape::Cylinder { radius, length } => {
            format!(r#"<cylinder radius="{}" length="{}"/>"#, num(radius), num(length))
        }
        Shape::Box { size: [x, y, z] } => {
            format!(r#"<box size="{} {} {}"/>"#, num(x), num(y), num(z))
        }
    }
}

fn write_link(out: &mut String, name: &str, body: Option<(&Body, &str)>) {
    let Some((b, material)) = body else {
        let _ = writeln!(out, r#"  <link name="{name}"/>"#);
        return;
    };
    let i = b.inertial();
    let c = i.com;
    let m = i.inertia;
    let _ = writeln!(out, r#"  <link name="{name}">"#);
    let _ = writeln!(out, "    <inertial>");
    let _ = writeln!(
        out,
        r#"      <origin xyz="{} {} {}" rpy="0 0 0"/>"#,
        num(c.x),
        num(c.y),
        num(c.z)
    );
    let _ = writeln!(out, r#"      <mass value="{}"/>"#, num(b.mass_kg));
    let _ = writeln!(
        out,
        r#"      <inertia ixx="{}" ixy="{}" ixz="{}" iyy="{}" iyz="{}" izz="{}"/>"#,
        num(m[(0, 0)]),
        num(m[(0, 1)]),
        num(m[(0, 2)]),
        num(m[(1, 1)]),
        num(m[(1, 2)]),
        num(m[(2, 2)])
    );
    let _ = writeln!(out, "    </inertial>");
    for tag in ["visual", "collision"] {
        let _ = writeln!(out, "    <{tag}>");
        let _ = writeln!(out, "      {}", origin(&b.link_from_shape));
        let _ = writeln!(out, "      <geometry>{}</geometry>", geometry(&b.shape));
        if tag == "visual" {
            let _ = writeln!(out, r#"      <material name="{material}"/>"#);
        }
        let _ = writeln!(out, "    </{tag}>");
    }
    let _ = writeln!(out, "  </link>");
}

fn write_fixed_joint(out: &mut String, name: &str, parent: &str, child: &str, parent_from_child: &Pose) {
    let _ = writeln!(out, r#"  <joint name="{name}" type="fixed">"#);
    let _ = writeln!(out, "    {}", origin(parent_from_child));
    let _ = writeln!(out, r#"    <parent link="{parent}"/>"#);
    let _ = writeln!(out, r#"    <child link="{child}"/>"#);
    let _ = writeln!(out, "  </joint>");
}

/// Writes the humanoid's URDF from the D-H table. URDF link i is joint i's axis frame (URDF
/// rotates a child about an axis through its own origin), so joint i's origin is the previous
/// row's `Tz(d)·Tx(a)·Rx(α)` followed by this row's `Rz(θ0)`.
pub fn urdf() -> String {
    let mut out = String::new();
    let efforts = effort_limits();
    let _ = writeln!(out, r#"<?xml version="1.0"?>"#);
    // XML comments may not contain "--", so the regeneration command is spelled out in words.
    let _ = writeln!(
        out,
        "<!-- Generated by bimanual_kinematics::humanoid::urdf() from the D-H table. Do not edit;"
    );
    let _ = writeln!(
        out,
        "     regenerate with the write_humanoid_urdf example of the bimanual-kinematics crate. -->"
    );
    let _ = writeln!(out, r#"<robot name="bimanual_humanoid">"#);
    for (name, rgba) in [
        ("torso_grey", "0.55 0.57 0.60 1"),
        ("left_blue", "0.20 0.45 0.80 1"),
        ("right_orange", "0.90 0.50 0.15 1"),
        ("hand_dark", "0.15 0.15 0.17 1"),
    ] {
        let _ = writeln!(out, r#"  <material name="{name}"><color rgba="{rgba}"/></material>"#);
    }
    write_link(&mut out, "torso", Some((&torso_body(), "torso_grey")));
    let bodies = link_bodies();
    for side in Side::BOTH {
        let s = side.name();
        let material = if side == Side::Left {
            "left_blue"
        } else {
            "right_orange"
        };
        write_fixed_joint(
            &mut out,
            &format!("{s}_base_joint"),
            "torso",
            &format!("{s}_base"),
            &torso_from_arm_base(side),
        );
        write_link(&mut out, &format!("{s}_base"), None);
        for i in 0..7 {
            let parent = if i == 0 {
                format!("{s}_base")
            } else {
                format!("{s}_link{i}")
            };
            let prev = if i == 0 {
                Pose::identity()
            } else {
                let r = DH_TABLE[i - 1];
                translation(0.0, 0.0, r.d) * translation(r.a, 0.0, 0.0) * rotation(rot_x(r.alpha))
            };
            let joint_origin = prev * rotation(rot_z(DH_TABLE[i].theta0));
            let lim = LIMITS_DEG[i].to_radians();
            let _ = writeln!(out, r#"  <joint name="{}" type="revolute">"#, joint_name(side, i));
            let _ = writeln!(out, "    {}", origin(&joint_origin));
            let _ = writeln!(out, r#"    <parent link="{parent}"/>"#);
            let _ = writeln!(out, r#"    <child link="{s}_link{}"/>"#, i + 1);
            let _ = writeln!(out, r#"    <axis xyz="0 0 1"/>"#);
            let _ = writeln!(
                out,
                r#"    <limit lower="{}" upper="{}" effort="{}" velocity="{}"/>"#,
                num(-lim),
                num(lim),
                num(efforts[i]),
                num(VELOCITY_LIMITS[i])
            );
            let _ = writeln!(out, "  </joint>");
            write_link(&mut out, &format!("{s}_link{}", i + 1), Some((&bodies[i], material)));
        }
        let last = DH_TABLE[6];
        write_fixed_joint(
            &mut out,
            &format!("{s}_ft_joint"),
            &format!("{s}_link7"),
            &format!("{s}_ft_sensor"),
            &translation(0.0, 0.0, FLANGE_Z_M),
        );
        write_link(&mut out, &format!("{s}_ft_sensor"), None);
        write_fixed_joint(
            &mut out,
            &format!("{s}_hand_joint"),
            &format!("{s}_ft_sensor"),
            &format!("{s}_hand"),
            &Pose::identity(),
        );
        write_link(&mut out, &format!("{s}_hand"), Some((&hand_body(), "hand_dark")));
        let sensor_from_tool = translation(last.a, 0.0, last.d - FLANGE_Z_M) * rotation(rot_x(last.alpha));
        write_fixed_joint(
            &mut out,
            &format!("{s}_tool_joint"),
            &format!("{s}_hand"),
            &format!("{s}_tool"),
            &sensor_from_tool,
        );
        write_link(&mut out, &format!("{s}_tool"), None);
    }
    let _ = writeln!(out, "</robot>");
    out
}
