//! Serial chains from URDF (via urdf-rs): the joints from a named base link to a named tip
//! link, fixed joints folded into the placements, inertias of fixed-attached links merged.

use std::collections::HashMap;

use nalgebra::{Matrix3, Rotation3, Unit, Vector3};

use crate::chain::{Chain, FixedFrame, Inertial, JointDef, JointSpec};
use crate::error::ModelError;
use crate::se3::{Pose, from_rpy, pose, rot_x};

/// Parses URDF text; errors name the problem (urdf-rs reports XML positions).
pub fn parse(text: &str) -> Result<urdf_rs::Robot, ModelError> {
    let robot = urdf_rs::read_from_string(text).map_err(|e| ModelError::UrdfParse(e.to_string()))?;
    validate(&robot)?;
    Ok(robot)
}

fn finite3(v: &[f64; 3]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Structural checks urdf-rs does not make: every joint names existing links, each link has at
/// most one parent, numbers are finite.
fn validate(robot: &urdf_rs::Robot) -> Result<(), ModelError> {
    let links: HashMap<&str, &urdf_rs::Link> = robot.links.iter().map(|l| (l.name.as_str(), l)).collect();
    if links.len() != robot.links.len() {
        let dup = robot
            .links
            .iter()
            .find(|l| robot.links.iter().filter(|m| m.name == l.name).count() > 1)
            .map(|l| l.name.clone())
            .unwrap_or_default();
        return Err(ModelError::invalid(
            format!("URDF link '{dup}'"),
            "is defined more than once",
        ));
    }
    let mut parent_of: HashMap<&str, &str> = HashMap::new();
    for j in &robot.joints {
        for (role, link) in [("parent", &j.parent.link), ("child", &j.child.link)] {
            if !links.contains_key(link.as_str()) {
                return Err(ModelError::invalid(
                    format!("URDF joint '{}'", j.name),
                    format!("{role} link '{link}' does not exist"),
                ));
            }
        }
        if let Some(other) = parent_of.insert(j.child.link.as_str(), j.name.as_str()) {
            return Err(ModelError::invalid(
                format!("URDF link '{}'", j.child.link),
                format!("is the child of two joints, '{other}' and '{}'", j.name),
            ));
        }
        if !finite3(&j.origin.xyz.0) || !finite3(&j.origin.rpy.0) || !finite3(&j.axis.xyz.0) {
            return Err(ModelError::invalid(
                format!("URDF joint '{}'", j.name),
                "origin or axis contains NaN or infinity",
            ));
        }
    }
    for l in &robot.links {
        let i = &l.inertial;
        let values = [
            i.mass.value,
            i.inertia.ixx,
            i.inertia.ixy,
            i.inertia.ixz,
            i.inertia.iyy,
            i.inertia.iyz,
            i.inertia.izz,
        ];
        if !values.iter().all(|v| v.is_finite()) || !finite3(&i.origin.xyz.0) || !finite3(&i.origin.rpy.0) {
            return Err(ModelError::invalid(
                format!("URDF link '{}'", l.name),
                "inertial contains NaN or infinity",
            ));
        }
        if i.mass.value < 0.0 {
            return Err(ModelError::invalid(
                format!("URDF link '{}'", l.name),
                format!("mass {} kg is negative", i.mass.value),
            ));
        }
    }
    Ok(())
}

/// `parent_from_child` of a URDF `<origin>`.
pub fn origin_pose(o: &urdf_rs::Pose) -> Pose {
    let [r, p, y] = o.rpy.0;
    pose(from_rpy(r, p, y), Vector3::from(o.xyz.0))
}

/// Mass properties of one URDF link in its own frame.
pub fn link_inertial(link: &urdf_rs::Link) -> Inertial {
    let i = &link.inertial;
    let t = &i.inertia;
    let inertia = Matrix3::new(t.ixx, t.ixy, t.ixz, t.ixy, t.iyy, t.iyz, t.ixz, t.iyz, t.izz);
    let body = Inertial {
        mass: i.mass.value,
        com: Vector3::zeros(),
        inertia,
    };
    body.transformed(&origin_pose(&i.origin))
}

/// The link with no parent joint.
pub fn root_link(robot: &urdf_rs::Robot) -> Result<String, ModelError> {
    let children: std::collections::HashSet<&str> = robot.joints.iter().map(|j| j.child.link.as_str()).collect();
    let roots: Vec<&str> = robot
        .links
        .iter()
        .map(|l| l.name.as_str())
        .filter(|n| !children.contains(n))
        .collect();
    match roots.as_slice() {
        [one] => Ok(one.to_string()),
        [] => Err(ModelError::invalid("URDF", "has no root link (the joints form a loop)")),
        many => Err(ModelError::invalid(
            "URDF",
            format!("has several root links: {}", many.join(", ")),
        )),
    }
}

/// Rotation taking the local z axis onto `axis`.
fn z_onto(axis: &Vector3<f64>) -> Rotation3<f64> {
    let z = Vector3::z();
    if (axis - z).norm() < 1e-15 {
        return Rotation3::identity();
    }
    Rotation3::rotation_between(&z, axis).unwrap_or_else(|| rot_x(std::f64::consts::PI))
}

struct Tree<'a> {
    robot: &'a urdf_rs::Robot,
    links: HashMap<&'a str, &'a urdf_rs::Link>,
    parent_joint: HashMap<&'a str, &'a urdf_rs::Joint>,
}

impl<'a> Tree<'a> {
    fn new(robot: &'a urdf_rs::Robot) -> Self {
        Tree {
            robot,
            links: robot.links.iter().map(|l| (l.name.as_str(), l)).collect(),
            parent_joint: robot.joints.iter().map(|j| (j.child.link.as_str(), j)).collect(),
        }
    }

    /// Every link rigidly attached to `link` through fixed joints (itself included), with
    /// `link_from_other`.
    fn fixed_subtree(&self, link: &'a str) -> Vec<(&'a str, Pose)> {
        let mut out = vec![(link, Pose::identity())];
        let mut k = 0;
        while k < out.len() {
            let (name, here) = out[k];
            for j in self
                .robot
                .joints
                .iter()
                .filter(|j| j.parent.link == name && j.joint_type == urdf_rs::JointType::Fixed)
            {
                out.push((j.child.link.as_str(), here * origin_pose(&j.origin)));
            }
            k += 1;
        }
        out
    }

    fn composite_inertial(&self, link: &'a str) -> Inertial {
        self.fixed_subtree(link)
            .iter()
            .fold(Inertial::ZERO, |acc, (name, link_from)| {
                acc.combined(&link_inertial(self.links[name]).transformed(link_from))
            })
    }
}

/// Mass properties of `link` and every link rigidly attached below it through fixed joints,
/// in `link`'s frame (e.g. the hand beyond a wrist sensor frame).
pub fn fixed_subtree_inertial(robot: &urdf_rs::Robot, link: &str) -> Result<Inertial, ModelError> {
    let tree = Tree::new(robot);
    let (key, _) = tree
        .links
        .get_key_value(link)
        .ok_or_else(|| ModelError::MissingLink(link.to_string()))?;
    Ok(tree.composite_inertial(key))
}

/// The chain of revolute joints from `base_link` to `tip_link`; the tool frame is `tip_link`.
pub fn chain_from_urdf(robot: &urdf_rs::Robot, base_link: &str, tip_link: &str) -> Result<Chain, ModelError> {
    validate(robot)?;
    let tree = Tree::new(robot);
    for l in [base_link, tip_link] {
        if !tree.links.contains_key(l) {
            return Err(ModelError::MissingLink(l.to_string()));
        }
    }
    // Walk up from the tip to the base.
    let mut path: Vec<&urdf_rs::Joint> = Vec::new();
    let mut at = tip_link;
    while at != base_link {
        match tree.parent_joint.get(at) {
            Some(j) => {
                path.push(j);
                at = j.parent.link.as_str();
            }
            None => {
                return Err(ModelError::NotAChain {
                    base: base_link.to_string(),
                    link: tip_link.to_string(),
                });
            }
        }
    }
    path.reverse();

    let mut joints: Vec<JointDef> = Vec::new();
    let mut acc = Pose::identity(); // from the current link frame to the joint being folded
    let mut fixed_frames: Vec<FixedFrame> = Vec::new();
    let mut link_index = 0usize;
    let add_fixed_frames = |link: &'_ str, index: usize, frames: &mut Vec<FixedFrame>| {
        let (key, _) = tree.links.get_key_value(link).expect("link checked above");
        for (name, link_from) in tree.fixed_subtree(key) {
            frames.push(FixedFrame {
                name: name.to_string(),
                link: index,
                link_from_frame: link_from,
            });
        }
    };
    add_fixed_frames(base_link, 0, &mut fixed_frames);
    for j in path {
        use urdf_rs::JointType as T;
        match j.joint_type {
            T::Fixed => acc *= origin_pose(&j.origin),
            T::Revolute | T::Continuous => {
                let axis = Vector3::from(j.axis.xyz.0);
                let Some(axis) = Unit::try_new(axis, 1e-9) else {
                    return Err(ModelError::invalid(
                        format!("URDF joint '{}'", j.name),
                        "axis has zero length",
                    ));
                };
                let (lower, upper) = if j.joint_type == T::Continuous {
                    (f64::NEG_INFINITY, f64::INFINITY)
                } else {
                    let (l, u) = (j.limit.lower, j.limit.upper);
                    if !(l <= u) {
                        return Err(ModelError::invalid(
                            format!("URDF joint '{}'", j.name),
                            format!("limit lower {l} rad > upper {u} rad"),
                        ));
                    }
                    if l == 0.0 && u == 0.0 {
                        return Err(ModelError::invalid(
                            format!("URDF joint '{}'", j.name),
                            "revolute joint has lower = upper = 0 (missing <limit lower upper>); use a fixed joint to lock it",
                        ));
                    }
                    (l, u)
                };
                let positive_or_inf = |v: f64| if v > 0.0 { v } else { f64::INFINITY };
                let r_a = z_onto(&axis);
                let spec = JointSpec {
                    name: j.name.clone(),
                    lower,
                    upper,
                    velocity_limit: positive_or_inf(j.limit.velocity),
                    effort_limit: positive_or_inf(j.limit.effort),
                };
                let child = j.child.link.as_str();
                joints.push(JointDef {
                    spec,
                    parent_from_axis: acc * origin_pose(&j.origin) * Pose::from_parts(Default::default(), r_a),
                    axis_from_link: Pose::from_parts(Default::default(), r_a.inverse()),
                    inertial: tree.composite_inertial(child),
                });
                link_index += 1;
                add_fixed_frames(child, link_index, &mut fixed_frames);
                acc = Pose::identity();
            }
            ref other => {
                return Err(ModelError::UnsupportedJoint {
                    joint: j.name.clone(),
                    kind: format!("{other:?}").to_lowercase(),
                });
            }
        }
    }
    if joints.is_empty() {
        return Err(ModelError::invalid(
            format!("URDF chain '{base_link}' → '{tip_link}'"),
            "has no revolute joints",
        ));
    }
    Chain::new(base_link, tip_link, joints, acc, fixed_frames)
}
