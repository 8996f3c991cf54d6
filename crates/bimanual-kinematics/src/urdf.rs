//! Serial chains from URDF (via urdf-rs): the joints from a named base link to a named tip
//! link, fixed joints folded into the placements, inertias of fixed-attached links merged.

use std::collections::HashMap;

use nalgebra::{Matrix3, Rotation3, Unit, Vector3};

use crate::chain::{Chain, FixedFrame, Inertial, JointDef, JointSpec};
use crate::error::ModelError;
use crate::se3::{Pose, from_rpy, pose, rot_x, so3_exp, to_rpy};

/// Deepest element nesting accepted (URDFs are a handful of levels deep).
pub const MAX_XML_DEPTH: usize = 256;

/// Parses URDF text; errors name the problem and, for malformed XML, where it is.
///
/// A `<limit>` without `velocity` or `effort` (or a joint without `<limit>`) means "no limit":
/// urdf-rs fills in 0 for those before URDF 1.2, which is indistinguishable from an explicit
/// "0", so the text is scanned for the attributes actually written and absent ones are set to
/// +inf in the returned model. An explicit 0 stays 0, which [`chain_from_urdf`] rejects.
pub fn parse(text: &str) -> Result<urdf_rs::Robot, ModelError> {
    let tags = xml_scan::tags(text);
    // The XML parser underneath recurses per element: refuse absurd nesting before it runs
    // out of stack (a URDF is a few levels deep).
    let mut depth = 0usize;
    for t in &tags {
        match t.kind {
            xml_scan::Kind::Open => depth += 1,
            xml_scan::Kind::Close => depth = depth.saturating_sub(1),
            xml_scan::Kind::Empty => {}
        }
        if depth > MAX_XML_DEPTH {
            return Err(ModelError::UrdfParse(format!(
                "elements are nested more than {MAX_XML_DEPTH} deep (at {})",
                xml_scan::position(text, t.offset)
            )));
        }
    }
    let mut robot = urdf_rs::read_from_string(text)
        .map_err(|e| ModelError::UrdfParse(describe_parse_failure(text, &e.to_string())))?;
    match tags.iter().find(|t| t.kind != xml_scan::Kind::Close) {
        Some(root) if root.name == "robot" => {}
        Some(root) => {
            return Err(ModelError::UrdfParse(format!(
                "the root element is <{}>, not <robot>",
                root.name
            )));
        }
        None => return Err(ModelError::UrdfParse("the text has no <robot> element".into())),
    }
    unlimited_where_absent(&tags, &mut robot);
    validate(&robot)?;
    Ok(robot)
}

/// A clearer message than urdf-rs's for the failures it reports without a position.
fn describe_parse_failure(text: &str, urdf_message: &str) -> String {
    if text.trim().is_empty() {
        return "the text is empty".into();
    }
    if !text.contains('<') {
        return "the text is not XML (it contains no element)".into();
    }
    match urdf_message {
        // RustyXML reached the end of the text with the root element still open.
        "No elements found" => {
            let (line, col) = xml_scan::line_col(text, text.len());
            format!("the XML ends before its root element is closed (the text ends at line {line}, column {col})")
        }
        "Elements not properly nested" => match xml_scan::first_misnested(text) {
            Some((open, close)) => format!(
                "elements not properly nested: <{}> opened at {} is closed by </{}> at {}",
                open.name,
                xml_scan::position(text, open.offset),
                close.name,
                xml_scan::position(text, close.offset)
            ),
            None => urdf_message.to_string(),
        },
        other => match missing_limit_velocity(text) {
            // urdf-rs names the field but not the joint ("custom: missing field `velocity`").
            Some(joint) if other.contains("missing field") && other.contains("velocity") => joint,
            // urdf-rs says "Wrong vector element count, expected 3 found 2 for [0 abc 0]" for a
            // value that is not a number, and names neither the element nor where it is.
            _ => malformed_number(text).unwrap_or_else(|| other.trim_start_matches("custom: ").to_string()),
        },
    }
}

/// How many numbers each numeric attribute of URDF holds, by element.
fn numeric_arity(element: &str, attribute: &str) -> Option<usize> {
    let n = match (element, attribute) {
        ("origin", "xyz" | "rpy") | ("axis", "xyz") | ("mesh", "scale") | ("box", "size") => 3,
        ("color", "rgba") => 4,
        ("limit", "lower" | "upper" | "effort" | "velocity")
        | ("mass", "value")
        | ("inertia", "ixx" | "ixy" | "ixz" | "iyy" | "iyz" | "izz")
        | ("cylinder" | "capsule", "radius" | "length")
        | ("sphere", "radius")
        | ("dynamics", "damping" | "friction")
        | ("mimic", "multiplier" | "offset")
        | ("safety_controller", "soft_lower_limit" | "soft_upper_limit" | "k_position" | "k_velocity") => 1,
        _ => return None,
    };
    Some(n)
}

/// The first numeric attribute that does not hold its count of numbers, described with the
/// joint or link it belongs to and its position.
fn malformed_number(text: &str) -> Option<String> {
    let mut owner: Option<String> = None;
    for t in xml_scan::tags(text) {
        if t.kind != xml_scan::Kind::Close && matches!(t.name, "joint" | "link") {
            let name = t.attributes.iter().find(|(n, _)| *n == "name").map_or("?", |(_, v)| v);
            owner = Some(format!("{} '{name}'", t.name));
        }
        if t.kind == xml_scan::Kind::Close {
            continue;
        }
        for (attribute, value) in &t.attributes {
            let Some(arity) = numeric_arity(t.name, attribute) else {
                continue;
            };
            let words: Vec<&str> = value.split_whitespace().collect();
            let problem = match words.iter().find(|w| w.parse::<f64>().is_err()) {
                Some(w) => format!("'{w}' is not a number"),
                None if words.len() != arity => {
                    format!("expected {arity} number(s) separated by spaces, found {}", words.len())
                }
                None => continue,
            };
            let whose = owner.as_ref().map_or(String::new(), |o| format!("{o}: "));
            return Some(format!(
                "{whose}<{} {attribute}=\"{value}\"> at {}: {problem}",
                t.name,
                xml_scan::position(text, t.offset)
            ));
        }
    }
    None
}

/// The first joint whose `<limit>` writes no `velocity` (which URDF requires, as urdfdom does),
/// described with its position.
fn missing_limit_velocity(text: &str) -> Option<String> {
    let tags = xml_scan::tags(text);
    let mut joint = None;
    for t in &tags {
        if t.kind != xml_scan::Kind::Close && t.name == "joint" {
            joint = t.attributes.iter().find(|(n, _)| *n == "name").map(|(_, v)| *v);
        }
        if t.kind != xml_scan::Kind::Close && t.name == "limit" && !t.has("velocity") {
            return Some(format!(
                "joint '{}': its <limit> at {} has no velocity attribute, which URDF requires (rad/s)",
                joint.unwrap_or("?"),
                xml_scan::position(text, t.offset)
            ));
        }
    }
    None
}

/// Sets velocity and effort limits that the text does not write to +inf (no limit); see [`parse`].
fn unlimited_where_absent(tags: &[xml_scan::Tag<'_>], robot: &mut urdf_rs::Robot) {
    let written = xml_scan::written_limit_attributes(tags);
    // urdf-rs keeps the top-level joints in document order, so the k-th scanned joint is
    // `robot.joints[k]`. Should the counts ever disagree, every attribute is taken as absent:
    // treating an unknown 0 as "no limit" is the behaviour before this check existed.
    let consistent = written.len() == robot.joints.len();
    for (k, j) in robot.joints.iter_mut().enumerate() {
        let [effort, velocity] = if consistent { written[k] } else { [false, false] };
        if !effort && j.limit.effort == 0.0 {
            j.limit.effort = f64::INFINITY;
        }
        if !velocity && j.limit.velocity == 0.0 {
            j.limit.velocity = f64::INFINITY;
        }
    }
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
    let mut joint_names = std::collections::HashSet::with_capacity(robot.joints.len());
    if let Some(dup) = robot.joints.iter().find(|j| !joint_names.insert(j.name.as_str())) {
        return Err(ModelError::invalid(
            format!("URDF joint '{}'", dup.name),
            "is defined more than once",
        ));
    }
    let mut parent_joint: HashMap<&str, &urdf_rs::Joint> = HashMap::new();
    for j in &robot.joints {
        for (role, link) in [("parent", &j.parent.link), ("child", &j.child.link)] {
            if !links.contains_key(link.as_str()) {
                return Err(ModelError::invalid(
                    format!("URDF joint '{}'", j.name),
                    format!("{role} link '{link}' does not exist"),
                ));
            }
        }
        if let Some(other) = parent_joint.insert(j.child.link.as_str(), j) {
            return Err(ModelError::invalid(
                format!("URDF link '{}'", j.child.link),
                format!("is the child of two joints, '{}' and '{}'", other.name, j.name),
            ));
        }
        if !finite3(&j.origin.xyz.0) || !finite3(&j.origin.rpy.0) || !finite3(&j.axis.xyz.0) {
            return Err(ModelError::invalid(
                format!("URDF joint '{}'", j.name),
                "origin or axis contains NaN or infinity",
            ));
        }
    }
    // A mimic joint names the joint it follows, as urdfdom and Pinocchio require, even when the
    // mimic is off the arms (a typo there is a model error the user wants to hear about).
    for j in &robot.joints {
        let Some(m) = &j.mimic else { continue };
        let problem = if m.joint == j.name {
            Some("mimics itself".to_string())
        } else if !joint_names.contains(m.joint.as_str()) {
            Some(format!("mimics joint '{}', which does not exist", m.joint))
        } else if !m.multiplier.unwrap_or(1.0).is_finite() || !m.offset.unwrap_or(0.0).is_finite() {
            Some("mimic multiplier or offset is NaN or infinity".to_string())
        } else {
            None
        };
        if let Some(problem) = problem {
            return Err(ModelError::invalid(format!("URDF joint '{}'", j.name), problem));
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
        check_rigid_body_inertia(l)?;
    }
    if let Some(joints) = find_loop(robot, &parent_joint) {
        let names: Vec<String> = joints.iter().map(|j| format!("'{j}'")).collect();
        let problem = match names.as_slice() {
            [one] => format!("joint {one} forms a loop (its parent link is its child link)"),
            many => format!("joints {} form a loop", many.join(" → ")),
        };
        return Err(ModelError::invalid("URDF", problem));
    }
    Ok(())
}

/// Relative tolerance on principal moments: CAD exports round, so a moment a hair below zero or
/// a triangle inequality missed in the last digits is rounding, not a wrong model.
const INERTIA_REL_TOL: f64 = 1e-9;

/// The inertia of a link must be that of a rigid body: no negative diagonal entry, principal
/// moments non-negative and satisfying the triangle inequality a + b >= c. All six entries zero
/// (a massless frame or a point mass) is allowed, as URDFs use it for marker links.
fn check_rigid_body_inertia(link: &urdf_rs::Link) -> Result<(), ModelError> {
    let t = &link.inertial.inertia;
    if [t.ixx, t.ixy, t.ixz, t.iyy, t.iyz, t.izz].iter().all(|v| *v == 0.0) {
        return Ok(());
    }
    let m = Matrix3::new(t.ixx, t.ixy, t.ixz, t.ixy, t.iyy, t.iyz, t.ixz, t.iyz, t.izz);
    let mut moments: [f64; 3] = m.symmetric_eigenvalues().into();
    moments.sort_by(f64::total_cmp);
    let [a, b, c] = moments;
    let tol = INERTIA_REL_TOL * a.abs().max(c.abs());
    let negative_diagonal = [t.ixx, t.iyy, t.izz].iter().any(|v| *v < 0.0);
    if negative_diagonal || a < -tol || a + b < c - tol {
        return Err(ModelError::invalid(
            format!("URDF link '{}'", link.name),
            format!(
                "inertia is not that of a rigid body: principal moments {moments:?} (must be non-negative and satisfy a + b >= c)"
            ),
        ));
    }
    Ok(())
}

/// The joints of a loop in the parent relation, parent to child, if there is one. Each link has
/// at most one parent joint here, so walking parents from any link either reaches a root or
/// comes back to a link of the same walk: that return is the loop. Linear in the number of links.
fn find_loop<'a>(
    robot: &'a urdf_rs::Robot,
    parent_joint: &HashMap<&'a str, &'a urdf_rs::Joint>,
) -> Option<Vec<&'a str>> {
    let mut walk_of: HashMap<&str, usize> = HashMap::new();
    for (walk, start) in robot.links.iter().enumerate() {
        // (link, its parent joint) in child-to-parent order.
        let mut trail: Vec<(&str, &str)> = Vec::new();
        let mut at = start.name.as_str();
        loop {
            match walk_of.get(at) {
                Some(&w) if w == walk => {
                    let first = trail.iter().position(|(l, _)| *l == at)?;
                    return Some(trail[first..].iter().rev().map(|(_, j)| *j).collect());
                }
                Some(_) => break, // reached a link an earlier walk already cleared
                None => {}
            }
            walk_of.insert(at, walk);
            match parent_joint.get(at) {
                Some(j) => {
                    trail.push((at, j.name.as_str()));
                    at = j.parent.link.as_str();
                }
                None => break,
            }
        }
    }
    None
}

/// `parent_from_child` of a URDF `<origin>`.
pub fn origin_pose(o: &urdf_rs::Pose) -> Pose {
    let [r, p, y] = o.rpy.0;
    pose(from_rpy(r, p, y), Vector3::from(o.xyz.0))
}

/// The URDF's root link and the pose of `link` in it, when only fixed joints lie between them;
/// `None` when a movable one does.
pub fn fixed_pose_in_root(robot: &urdf_rs::Robot, link: &str) -> Option<(String, Pose)> {
    let tree = Tree::new(robot);
    let mut root_from_link = Pose::identity();
    let mut at = link;
    // At most one joint per link on the way up; `parse` has refused loops.
    for _ in 0..=robot.joints.len() {
        match tree.parent_joint.get(at) {
            None => return Some((at.to_string(), root_from_link)),
            Some(j) if j.joint_type == urdf_rs::JointType::Fixed => {
                root_from_link = origin_pose(&j.origin) * root_from_link;
                at = &j.parent.link;
            }
            Some(_) => return None,
        }
    }
    None
}

/// Whether `link` is `ancestor` or hangs below it through fixed joints only (so that a wrench
/// applied at `link` passes through `ancestor`'s frame).
pub fn is_fixed_below(robot: &urdf_rs::Robot, ancestor: &str, link: &str) -> bool {
    let tree = Tree::new(robot);
    let mut at = link;
    // At most one joint per link on the way up; `parse` has refused loops.
    for _ in 0..=robot.joints.len() {
        if at == ancestor {
            return true;
        }
        match tree.parent_joint.get(at) {
            Some(j) if j.joint_type == urdf_rs::JointType::Fixed => at = &j.parent.link,
            _ => return false,
        }
    }
    false
}

/// The joint `name` mimics, with its multiplier and offset, or None.
pub fn mimics(model: &urdf_rs::Robot, name: &str) -> Option<(String, f64, f64)> {
    let m = model.joints.iter().find(|j| j.name == name)?.mimic.as_ref()?;
    Some((m.joint.clone(), m.multiplier.unwrap_or(1.0), m.offset.unwrap_or(0.0)))
}

/// The value a joint off the arms' chains is locked at: the user's (`locked`), else, for a
/// mimic joint, `multiplier · master + offset` with its master's locked value (a master not
/// locked by the user is at 0), followed along a chain of mimics; a cycle of mimics has no
/// value to follow, and its joints are locked at 0. Within the joint's limits: the value
/// wanted and the one taken, which differ when the limits clip it.
pub fn mimic_locked_value(model: &urdf_rs::Robot, name: &str, locked: &[(String, f64)]) -> (f64, f64) {
    let mut scale = 1.0;
    let mut shift = 0.0;
    let mut joint = name.to_string();
    let mut seen = vec![joint.clone()];
    let wanted = loop {
        if let Some((_, v)) = locked.iter().find(|(l, _)| *l == joint) {
            break scale * v + shift;
        }
        let Some((master, multiplier, offset)) = mimics(model, &joint) else {
            break shift;
        };
        if seen.contains(&master) {
            break 0.0; // a cycle of mimics (a review: it summed to 2.7e7 rad)
        }
        shift += scale * offset;
        scale *= multiplier;
        seen.push(master.clone());
        joint = master;
    };
    let taken = match model.joints.iter().find(|j| j.name == name) {
        Some(j)
            if matches!(
                j.joint_type,
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Prismatic
            ) && j.limit.lower < j.limit.upper =>
        {
            wanted.clamp(j.limit.lower, j.limit.upper)
        }
        _ => wanted,
    };
    (wanted, taken)
}

/// Edits of a URDF model a user asks for instead of editing the file: joints locked at an angle
/// (they become fixed joints, so their links join the link above them everywhere: chains, mass
/// properties, physics) and joint limits replaced.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Overrides {
    /// `(joint, value)`: rad for revolute and continuous joints, m for prismatic ones.
    pub locked: Vec<(String, f64)>,
    /// `(joint, lower, upper)` in rad.
    pub limits: Vec<(String, f64, f64)>,
}

impl Overrides {
    /// True when there is nothing to edit (no locked joints, no limits).
    pub fn is_empty(&self) -> bool {
        self.locked.is_empty() && self.limits.is_empty()
    }

    /// Applies the edits to `robot`; a joint that does not exist, a lock of a fixed joint or a
    /// limit that is not an interval is an error naming the joint.
    pub fn apply(&self, robot: &mut urdf_rs::Robot) -> Result<(), ModelError> {
        use urdf_rs::JointType as T;
        let find =
            |robot: &urdf_rs::Robot, name: &str| {
                robot.joints.iter().position(|j| j.name == name).ok_or_else(|| {
                    ModelError::invalid(format!("joint '{name}'"), "is not in the URDF (locked or limits)")
                })
            };
        for (name, value) in &self.locked {
            let k = find(robot, name)?;
            let j = &mut robot.joints[k];
            if !value.is_finite() {
                return Err(ModelError::invalid(
                    format!("joint '{name}'"),
                    format!("locked at {value}, not a number"),
                ));
            }
            let axis = Vector3::from(j.axis.xyz.0);
            let Some(axis) = Unit::try_new(axis, 1e-9) else {
                return Err(ModelError::invalid(format!("joint '{name}'"), "axis has zero length"));
            };
            let (lo, hi) = (j.limit.lower, j.limit.upper);
            if matches!(j.joint_type, T::Revolute | T::Prismatic) && (lo < hi) && !(lo..=hi).contains(value) {
                return Err(ModelError::invalid(
                    format!("joint '{name}'"),
                    format!("locked at {value}, outside its limits [{lo}, {hi}]"),
                ));
            }
            let moved = match j.joint_type {
                T::Revolute | T::Continuous => {
                    origin_pose(&j.origin) * pose(so3_exp(&(axis.into_inner() * *value)), Vector3::zeros())
                }
                T::Prismatic => origin_pose(&j.origin) * pose(Rotation3::identity(), axis.into_inner() * *value),
                ref other => {
                    return Err(ModelError::invalid(
                        format!("joint '{name}'"),
                        format!(
                            "is {}, only revolute, continuous and prismatic joints can be locked",
                            format!("{other:?}").to_lowercase()
                        ),
                    ));
                }
            };
            j.origin = urdf_rs::Pose {
                xyz: urdf_rs::Vec3(moved.translation.vector.into()),
                rpy: urdf_rs::Vec3(to_rpy(&moved.rotation)),
            };
            j.joint_type = T::Fixed;
            j.mimic = None;
        }
        for (name, lower, upper) in &self.limits {
            if self.locked.iter().any(|(l, _)| l == name) {
                return Err(ModelError::invalid(
                    format!("joint '{name}'"),
                    "is both locked and given limits; a locked joint has none",
                ));
            }
            let k = find(robot, name)?;
            if lower.is_nan() || upper.is_nan() || lower >= upper {
                return Err(ModelError::invalid(
                    format!("joint '{name}'"),
                    format!("limits [{lower}, {upper}] rad are not an interval"),
                ));
            }
            let j = &mut robot.joints[k];
            j.limit.lower = *lower;
            j.limit.upper = *upper;
            if j.joint_type == T::Continuous {
                j.joint_type = T::Revolute;
            }
        }
        Ok(())
    }
}

/// URDF text of a model [`parse`] read (and perhaps edited), which [`parse`] reads back to the
/// same model. urdf-rs's writer leaves out zero and infinite velocity and effort limits, which
/// its reader then refuses as missing; [`parse`] turned absent limits into +∞, so those are
/// written as `f64::MAX` (no limit in practice), and a zero (only possible off the arm chains,
/// which refuse it) as the smallest positive number.
pub fn to_text(model: &urdf_rs::Robot) -> Result<String, ModelError> {
    let mut model = model.clone();
    for j in &mut model.joints {
        for v in [&mut j.limit.effort, &mut j.limit.velocity] {
            if !v.is_finite() {
                *v = f64::MAX;
            } else if *v == 0.0 {
                *v = f64::MIN_POSITIVE;
            }
        }
    }
    urdf_rs::write_to_string(&model).map_err(|e| ModelError::UrdfParse(format!("writing the edited URDF: {e}")))
}

/// Movable joints below the arms' chains (`(base_link, tip_link)` each) that are on none of
/// them: they ride on an arm (fingers, a gripper, a tool changer), in URDF order.
pub fn joints_carried_by_chains(robot: &urdf_rs::Robot, chains: &[(&str, &str)]) -> Result<Vec<String>, ModelError> {
    let mut on_chain = std::collections::HashSet::new();
    for (base, tip) in chains {
        let chain = chain_from_urdf(robot, base, tip)?;
        on_chain.extend(chain.joint_names().map(str::to_string));
    }
    let moving_links: Vec<&str> = robot
        .joints
        .iter()
        .filter(|j| on_chain.contains(&j.name))
        .map(|j| j.child.link.as_str())
        .collect();
    // Everything below a chain link, through any joint except the chains' own.
    let mut carried = Vec::new();
    let mut seen: std::collections::HashSet<&str> = moving_links.iter().copied().collect();
    let mut todo = moving_links;
    let children = child_joints(robot);
    while let Some(link) = todo.pop() {
        for j in children
            .get(link)
            .into_iter()
            .flatten()
            .filter(|j| !on_chain.contains(&j.name))
        {
            if j.joint_type != urdf_rs::JointType::Fixed {
                carried.push(j.name.clone());
            }
            if seen.insert(j.child.link.as_str()) {
                todo.push(j.child.link.as_str());
            }
        }
    }
    let order: HashMap<&str, usize> = robot
        .joints
        .iter()
        .enumerate()
        .map(|(i, j)| (j.name.as_str(), i))
        .collect();
    carried.sort_by_key(|n| order.get(n.as_str()).copied().unwrap_or(usize::MAX));
    Ok(carried)
}

/// Mass properties of one URDF link in its own frame.
pub fn link_inertial(link: &urdf_rs::Link) -> Inertial {
    let i = &link.inertial;
    let t = &i.inertia;
    let inertia = Matrix3::new(t.ixx, t.ixy, t.ixz, t.ixy, t.iyy, t.iyz, t.ixz, t.iyz, t.izz);
    let body = Inertial {
        mass_kg: i.mass.value,
        com_m: Vector3::zeros(),
        inertia_kg_m2: inertia,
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
    links: HashMap<&'a str, &'a urdf_rs::Link>,
    parent_joint: HashMap<&'a str, &'a urdf_rs::Joint>,
    child_joints: HashMap<&'a str, Vec<&'a urdf_rs::Joint>>,
}

/// Each link's child joints, in URDF order: walks down the tree look children up here rather
/// than scan every joint per link (quadratic: 100 000 fixed joints took minutes).
fn child_joints(robot: &urdf_rs::Robot) -> HashMap<&str, Vec<&urdf_rs::Joint>> {
    let mut children: HashMap<&str, Vec<&urdf_rs::Joint>> = HashMap::new();
    for j in &robot.joints {
        children.entry(j.parent.link.as_str()).or_default().push(j);
    }
    children
}

impl<'a> Tree<'a> {
    fn new(robot: &'a urdf_rs::Robot) -> Self {
        Tree {
            links: robot.links.iter().map(|l| (l.name.as_str(), l)).collect(),
            parent_joint: robot.joints.iter().map(|j| (j.child.link.as_str(), j)).collect(),
            child_joints: child_joints(robot),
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
                .child_joints
                .get(name)
                .into_iter()
                .flatten()
                .filter(|j| j.joint_type == urdf_rs::JointType::Fixed)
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

/// A velocity or effort limit must be a positive number; +inf means none. [`parse`] has already
/// turned an absent attribute into +inf, so a 0 here was written in the file.
fn rate_limit(joint: &str, attribute: &str, value: f64) -> Result<f64, ModelError> {
    if value > 0.0 {
        Ok(value)
    } else {
        Err(ModelError::invalid(
            format!("URDF joint '{joint}'"),
            format!("<limit {attribute}=\"{value}\"> must be a positive number (leave it out for no limit)"),
        ))
    }
}

/// The chain of revolute joints from `base_link` to `tip_link`; the tool frame is `tip_link`.
///
/// `robot` should come from [`parse`]: a robot read by urdf-rs directly has 0 for absent
/// velocity and effort limits, which this rejects as explicit zeros.
pub fn chain_from_urdf(robot: &urdf_rs::Robot, base_link: &str, tip_link: &str) -> Result<Chain, ModelError> {
    validate(robot)?;
    let tree = Tree::new(robot);
    for l in [base_link, tip_link] {
        if !tree.links.contains_key(l) {
            return Err(ModelError::MissingLink(l.to_string()));
        }
    }
    // Walk up from the tip to the base. `validate` rejects loops; the step bound is a second
    // guard so that a loop can never make this spin: a path has at most every joint once.
    let mut path: Vec<&urdf_rs::Joint> = Vec::new();
    let mut at = tip_link;
    while at != base_link {
        if path.len() > robot.joints.len() {
            return Err(ModelError::invalid(
                format!("URDF chain '{base_link}' → '{tip_link}'"),
                "walking up from the tip never reaches a root: the joints form a loop",
            ));
        }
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
        if let Some(m) = &j.mimic {
            return Err(ModelError::invalid(
                format!("URDF joint '{}'", j.name),
                format!(
                    "mimics '{}'; bimanual does not support mimic joints on an arm chain (lock it or remove the mimic)",
                    m.joint
                ),
            ));
        }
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
                    if let Some((side, _)) = [("lower", l), ("upper", u)].into_iter().find(|(_, v)| v.is_nan()) {
                        return Err(ModelError::invalid(
                            format!("URDF joint '{}'", j.name),
                            format!("<limit {side}> is not a number (NaN)"),
                        ));
                    }
                    if l > u {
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
                let r_a = z_onto(&axis);
                let spec = JointSpec {
                    name: j.name.clone(),
                    lower_rad: lower,
                    upper_rad: upper,
                    velocity_limit_rad_s: rate_limit(&j.name, "velocity", j.limit.velocity)?,
                    effort_limit_nm: rate_limit(&j.name, "effort", j.limit.effort)?,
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

/// A minimal XML tag scanner for what urdf-rs does not tell: which attributes a `<limit>`
/// actually writes, the name of the root element, and where malformed text goes wrong.
///
/// It reads start, end and empty-element tags with their attributes and skips comments, CDATA,
/// processing instructions and declarations. It is not a validating parser: [`parse`] uses it on
/// text urdf-rs has accepted, and the error path uses it only to add a position. It never
/// panics on arbitrary text (it slices only at ASCII delimiters) and runs in linear time.
mod xml_scan {
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub enum Kind {
        Open,
        Close,
        Empty,
    }

    #[derive(Debug, Clone)]
    pub struct Tag<'a> {
        pub kind: Kind,
        pub name: &'a str,
        pub attributes: Vec<(&'a str, &'a str)>,
        /// Byte offset of the `<`.
        pub offset: usize,
    }

    impl Tag<'_> {
        pub fn has(&self, attribute: &str) -> bool {
            self.attributes.iter().any(|(n, _)| *n == attribute)
        }
    }

    /// The tags of `text` in order, up to the first one that cannot be read.
    pub fn tags(text: &str) -> Vec<Tag<'_>> {
        let mut out = Vec::new();
        let mut i = 0;
        while let Some(k) = text[i..].find('<') {
            i += k;
            let rest = &text[i..];
            let skip_past = |end: &str| rest.find(end).map(|e| i + e + end.len());
            let next = if rest.starts_with("<!--") {
                skip_past("-->")
            } else if rest.starts_with("<![CDATA[") {
                skip_past("]]>")
            } else if rest.starts_with("<?") {
                skip_past("?>")
            } else if rest.starts_with("<!") {
                skip_past(">")
            } else {
                read_tag(text, i).map(|(tag, end)| {
                    out.push(tag);
                    end
                })
            };
            match next {
                Some(n) => i = n,
                None => break,
            }
        }
        out
    }

    /// The tag whose `<` is at `start`, and the offset just past its `>`.
    fn read_tag(text: &str, start: usize) -> Option<(Tag<'_>, usize)> {
        let b = text.as_bytes();
        let mut i = start + 1;
        let close = b.get(i) == Some(&b'/');
        if close {
            i += 1;
        }
        let is_name_end = |c: u8| c.is_ascii_whitespace() || c == b'/' || c == b'>' || c == b'=';
        let name_start = i;
        while i < b.len() && !is_name_end(b[i]) {
            i += 1;
        }
        let name = &text[name_start..i];
        if name.is_empty() {
            return None;
        }
        let mut attributes = Vec::new();
        loop {
            while i < b.len() && b[i].is_ascii_whitespace() {
                i += 1;
            }
            match b.get(i)? {
                b'>' => {
                    let kind = if close { Kind::Close } else { Kind::Open };
                    return Some((tag(kind, name, attributes, start), i + 1));
                }
                b'/' if b.get(i + 1) == Some(&b'>') && !close => {
                    return Some((tag(Kind::Empty, name, attributes, start), i + 2));
                }
                _ => {}
            }
            let attr_start = i;
            while i < b.len() && !is_name_end(b[i]) {
                i += 1;
            }
            let attr = &text[attr_start..i];
            while i < b.len() && b[i].is_ascii_whitespace() {
                i += 1;
            }
            if attr.is_empty() || b.get(i) != Some(&b'=') {
                return None;
            }
            i += 1;
            while i < b.len() && b[i].is_ascii_whitespace() {
                i += 1;
            }
            let quote = *b.get(i)?;
            if quote != b'"' && quote != b'\'' {
                return None;
            }
            let value_start = i + 1;
            let len = b[value_start..].iter().position(|c| *c == quote)?;
            attributes.push((attr, &text[value_start..value_start + len]));
            i = value_start + len + 1;
        }
    }

    fn tag<'a>(kind: Kind, name: &'a str, attributes: Vec<(&'a str, &'a str)>, offset: usize) -> Tag<'a> {
        Tag {
            kind,
            name,
            attributes,
            offset,
        }
    }

    /// For each `<joint>` directly under the root, in document order: whether its `<limit>`
    /// writes `[effort, velocity]` (both false when it has no `<limit>`).
    pub fn written_limit_attributes(tags: &[Tag<'_>]) -> Vec<[bool; 2]> {
        let mut out: Vec<[bool; 2]> = Vec::new();
        let mut depth = 0usize; // of the next tag; the root is at 0
        let mut in_joint = false;
        for t in tags {
            match t.kind {
                Kind::Close => {
                    depth = depth.saturating_sub(1);
                    continue;
                }
                _ if depth == 1 => {
                    in_joint = t.name == "joint";
                    if in_joint {
                        out.push([false, false]);
                    }
                }
                _ if depth == 2 && in_joint && t.name == "limit" => {
                    if let Some(last) = out.last_mut() {
                        *last = [t.has("effort"), t.has("velocity")];
                    }
                }
                _ => {}
            }
            if t.kind == Kind::Open {
                depth += 1;
            }
        }
        out
    }

    /// The first start tag closed by an end tag of another name, with that end tag.
    pub fn first_misnested<'a>(text: &'a str) -> Option<(Tag<'a>, Tag<'a>)> {
        let mut open: Vec<Tag<'a>> = Vec::new();
        for t in tags(text) {
            match t.kind {
                Kind::Open => open.push(t),
                Kind::Empty => {}
                Kind::Close => match open.pop() {
                    Some(o) if o.name == t.name => {}
                    Some(o) => return Some((o, t)),
                    None => return None,
                },
            }
        }
        None
    }

    /// 1-based line and column (in characters) of byte `offset`.
    pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
        let mut end = offset.min(text.len());
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        let before = &text[..end];
        let line = before.matches('\n').count() + 1;
        let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
        (line, col)
    }

    pub fn position(text: &str, offset: usize) -> String {
        let (line, col) = line_col(text, offset);
        format!("line {line}, column {col}")
    }
}
