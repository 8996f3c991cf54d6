//! The serial-chain model: revolute joints, each a fixed placement plus a rotation about its
//! local z axis, with fixed joints folded into the placements.
//!
//! Every joint i has an *axis frame* (origin on the joint axis, z along it) and a *link frame*
//! (the frame of the body the joint moves, the one users see in [`Chain::frames_into`]):
//!
//! ```text
//! base_from_link[i] = base_from_link[i-1] · parent_from_axis[i] · Rz(q[i]) · axis_from_link[i]
//! ```
//!
//! For a standard D-H row the link frame is D-H frame i; for a URDF joint it is the child link.
//! Internally the transforms between consecutive axis frames are pre-multiplied (`fused`), so
//! the forward pass is one rigid product and one cheap z rotation per joint.

use nalgebra::{Matrix3, Vector3};

use crate::error::ModelError;
use crate::se3::{Pose, rot_x, rot_z, rotation, translation};

/// Mass properties of one body, in that body's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inertial {
    /// Mass (kg).
    pub mass_kg: f64,
    /// Centre of mass in the body frame.
    pub com_m: Vector3<f64>,
    /// Rotational inertia about the centre of mass, body-frame axes.
    pub inertia_kg_m2: Matrix3<f64>,
}

impl Inertial {
    /// No mass at all: zero mass and inertia, centre of mass at the origin.
    pub const ZERO: Inertial = Inertial {
        mass_kg: 0.0,
        com_m: Vector3::new(0.0, 0.0, 0.0),
        inertia_kg_m2: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// This body's inertial seen from a frame F with `f_from_body`.
    pub fn transformed(&self, f_from_body: &Pose) -> Inertial {
        let r = f_from_body.rotation.matrix();
        let com = (f_from_body * nalgebra::Point3::from(self.com_m)).coords;
        Inertial {
            mass_kg: self.mass_kg,
            com_m: com,
            inertia_kg_m2: r * self.inertia_kg_m2 * r.transpose(),
        }
    }

    /// The composite of two bodies rigidly joined, both given in the same frame.
    pub fn combined(&self, other: &Inertial) -> Inertial {
        let m = self.mass_kg + other.mass_kg;
        if m <= 0.0 {
            return Inertial::ZERO;
        }
        let com = (self.com_m * self.mass_kg + other.com_m * other.mass_kg) / m;
        // Parallel-axis theorem moves each inertia to the common centre of mass.
        let shift = |i: &Inertial| {
            let d = i.com_m - com;
            i.inertia_kg_m2 + (Matrix3::identity() * d.dot(&d) - d * d.transpose()) * i.mass_kg
        };
        Inertial {
            mass_kg: m,
            com_m: com,
            inertia_kg_m2: shift(self) + shift(other),
        }
    }
}

/// Limits and name of one revolute joint.
#[derive(Debug, Clone, PartialEq)]
pub struct JointSpec {
    /// Joint name, unique within a chain.
    pub name: String,
    /// `-inf` for a continuous joint.
    pub lower_rad: f64,
    /// `+inf` for a continuous joint.
    pub upper_rad: f64,
    /// `inf` when unknown.
    pub velocity_limit_rad_s: f64,
    /// `inf` when unknown.
    pub effort_limit_nm: f64,
}

impl JointSpec {
    /// A joint named `name` with limits `lower`..`upper` (rad) and no velocity or effort limit
    /// (both +inf).
    pub fn new(name: impl Into<String>, lower: f64, upper: f64) -> Self {
        JointSpec {
            name: name.into(),
            lower_rad: lower,
            upper_rad: upper,
            velocity_limit_rad_s: f64::INFINITY,
            effort_limit_nm: f64::INFINITY,
        }
    }
}

/// The most joints a chain may have (far beyond any arm; bounds what a user can ask for).
pub const MAX_JOINTS: usize = 1024;

/// One revolute joint as the chain builder takes it.
#[derive(Debug, Clone)]
pub struct JointDef {
    /// Name and limits of the joint.
    pub spec: JointSpec,
    /// From the previous link frame (the chain base for the first joint) to this joint's axis
    /// frame at q = 0.
    pub parent_from_axis: Pose,
    /// From this joint's axis frame (after the rotation) to the frame of the link it moves.
    pub axis_from_link: Pose,
    /// Mass properties of the moved link and everything rigidly fixed to it, in the link frame.
    pub inertial: Inertial,
}

/// A named frame rigidly attached to one link of the chain (sensor, hand, tool, ...).
#[derive(Debug, Clone, PartialEq)]
pub struct FixedFrame {
    /// Name of the frame (for a URDF chain: the name of a link fixed to `link`, or of that
    /// link itself).
    pub name: String,
    /// 0 for the chain base, i for the link moved by joint i (1-based).
    pub link: usize,
    /// Pose of this frame in the link frame of `link`.
    pub link_from_frame: Pose,
}

/// D-H convention of a table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DhConvention {
    /// `T_i = Rz(θ_i) · Tz(d_i) · Tx(a_i) · Rx(α_i)`
    Standard,
    /// Craig's: `T_i = Rx(α_{i-1}) · Tx(a_{i-1}) · Rz(θ_i) · Tz(d_i)`; row i holds
    /// `(a_{i-1}, α_{i-1}, d_i, θ0_i)`.
    Modified,
}

/// One D-H row: `a` (m), `alpha` (rad), `d` (m), `theta0` (rad, the joint offset so that the
/// D-H angle is `q + theta0`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DhRow {
    /// Link length (m) along the common normal: along x_i (standard) or x_(i-1) (modified).
    pub a: f64,
    /// Link twist (rad) about that same x axis.
    pub alpha: f64,
    /// Link offset (m) along the joint's z axis.
    pub d: f64,
    /// Joint angle offset (rad): the D-H angle is `q + theta0`.
    pub theta0: f64,
}

/// A serial chain of revolute joints from a base frame to a tool frame.
#[derive(Debug, Clone)]
pub struct Chain {
    pub(crate) base_frame: String,
    pub(crate) tool_frame: String,
    /// The tool frame before any tool offset (see [`Chain::tip_frame`]).
    pub(crate) tip_frame: String,
    pub(crate) joints: Vec<JointSpec>,
    /// n + 1 transforms between consecutive axis frames; see the module docs.
    pub(crate) fused: Vec<Pose>,
    pub(crate) axis_from_link: Vec<Pose>,
    pub(crate) inertials: Vec<Inertial>,
    /// The same mass properties in each joint's axis frame (the inverse dynamics works in axis
    /// frames, so it need not rotate the link frames each pass).
    pub(crate) axis_inertials: Vec<Inertial>,
    pub(crate) fixed_frames: Vec<FixedFrame>,
    pub(crate) lower: Vec<f64>,
    pub(crate) upper: Vec<f64>,
}

impl Chain {
    /// Builds a chain. `last_link_from_tool` places the tool frame on the last link.
    pub fn new(
        base_frame: impl Into<String>,
        tool_frame: impl Into<String>,
        joints: Vec<JointDef>,
        last_link_from_tool: Pose,
        fixed_frames: Vec<FixedFrame>,
    ) -> Result<Chain, ModelError> {
        let tool_frame = tool_frame.into();
        if joints.is_empty() {
            return Err(ModelError::invalid(
                format!("chain to '{tool_frame}'"),
                "has no revolute joints",
            ));
        }
        if joints.len() > MAX_JOINTS {
            return Err(ModelError::invalid(
                format!("chain to '{tool_frame}'"),
                format!("has {} joints; a chain has at most {MAX_JOINTS}", joints.len()),
            ));
        }
        let mut names = std::collections::HashSet::with_capacity(joints.len());
        for j in joints.iter() {
            let s = &j.spec;
            if s.lower_rad.is_nan() || s.upper_rad.is_nan() || s.lower_rad > s.upper_rad {
                return Err(ModelError::invalid(
                    format!("joint '{}'", s.name),
                    format!("limits [{}, {}] rad are not an interval", s.lower_rad, s.upper_rad),
                ));
            }
            // NaN fails both checks.
            if s.velocity_limit_rad_s.is_nan()
                || s.velocity_limit_rad_s <= 0.0
                || s.effort_limit_nm.is_nan()
                || s.effort_limit_nm < 0.0
            {
                return Err(ModelError::invalid(
                    format!("joint '{}'", s.name),
                    format!(
                        "velocity limit {} rad/s and effort limit {} N·m must be positive",
                        s.velocity_limit_rad_s, s.effort_limit_nm
                    ),
                ));
            }
            if !names.insert(s.name.as_str()) {
                return Err(ModelError::invalid(format!("joint '{}'", s.name), "name is used twice"));
            }
            let finite = |p: &Pose| {
                p.rotation
                    .matrix()
                    .iter()
                    .chain(p.translation.vector.iter())
                    .all(|v| v.is_finite())
            };
            if !finite(&j.parent_from_axis) || !finite(&j.axis_from_link) {
                return Err(ModelError::invalid(
                    format!("joint '{}'", s.name),
                    "placement contains NaN or infinity",
                ));
            }
        }
        let n = joints.len();
        let mut fused = Vec::with_capacity(n + 1);
        fused.push(joints[0].parent_from_axis);
        for i in 1..n {
            fused.push(joints[i - 1].axis_from_link * joints[i].parent_from_axis);
        }
        fused.push(joints[n - 1].axis_from_link * last_link_from_tool);
        Ok(Chain {
            base_frame: base_frame.into(),
            tip_frame: tool_frame.clone(),
            tool_frame,
            lower: joints.iter().map(|j| j.spec.lower_rad).collect(),
            upper: joints.iter().map(|j| j.spec.upper_rad).collect(),
            axis_from_link: joints.iter().map(|j| j.axis_from_link).collect(),
            inertials: joints.iter().map(|j| j.inertial).collect(),
            axis_inertials: joints
                .iter()
                .map(|j| in_axis_frame(&j.axis_from_link, &j.inertial))
                .collect(),
            joints: joints.into_iter().map(|j| j.spec).collect(),
            fused,
            fixed_frames,
        })
    }

    /// The same chain with its tool moved by `offset` (the new tool in the old tool frame) (a tool offset on the last
    /// link, e.g. a fingertip beyond the flange), renamed `tool_frame`.
    ///
    /// The old tool frame (for a URDF chain, the tip link) stays reachable as a fixed frame of
    /// the last link, under its name: the Rapier engine's default wrist sensor is that link.
    pub fn with_tool_offset(mut self, offset: &Pose, tool_frame: impl Into<String>) -> Chain {
        let n = self.dof();
        if n > 0 && self.fixed_frame(&self.tool_frame).is_none() {
            self.fixed_frames.push(FixedFrame {
                name: self.tool_frame.clone(),
                link: n,
                link_from_frame: self.last_link_from_tool(),
            });
        }
        self.tip_frame = self.tool_frame.clone();
        if let Some(last) = self.fused.last_mut() {
            *last *= offset;
        }
        self.tool_frame = tool_frame.into();
        self
    }

    /// The frame the chain ends at before any tool offset (for a URDF chain, its tip link);
    /// the tool frame itself when there is no offset.
    pub fn tip_frame(&self) -> &str {
        &self.tip_frame
    }

    /// Builds a chain from a D-H table. `base` places D-H frame 0 in the chain's base frame,
    /// `tool` places the tool on the last D-H frame. `specs` gives names and limits (defaults:
    /// `joint1..n`, unlimited).
    pub fn from_dh(
        rows: &[DhRow],
        convention: DhConvention,
        base: Pose,
        tool: Pose,
        specs: Option<Vec<JointSpec>>,
    ) -> Result<Chain, ModelError> {
        if rows.is_empty() {
            return Err(ModelError::invalid("D-H table", "has no rows"));
        }
        for (i, r) in rows.iter().enumerate() {
            if ![r.a, r.alpha, r.d, r.theta0].iter().all(|v| v.is_finite()) {
                return Err(ModelError::invalid(
                    format!("D-H row {i}"),
                    format!("{r:?} contains NaN or infinity"),
                ));
            }
        }
        let specs = match specs {
            Some(s) if s.len() != rows.len() => {
                return Err(ModelError::invalid(
                    "D-H joint specs",
                    format!("{} given for {} rows", s.len(), rows.len()),
                ));
            }
            Some(s) => s,
            None => (1..=rows.len())
                .map(|i| JointSpec::new(format!("joint{i}"), f64::NEG_INFINITY, f64::INFINITY))
                .collect(),
        };
        let joints = rows
            .iter()
            .zip(specs)
            .enumerate()
            .map(|(i, (r, spec))| {
                let (parent_from_axis, axis_from_link) = match convention {
                    DhConvention::Standard => (
                        rotation(rot_z(r.theta0)),
                        translation(0.0, 0.0, r.d) * translation(r.a, 0.0, 0.0) * rotation(rot_x(r.alpha)),
                    ),
                    DhConvention::Modified => (
                        rotation(rot_x(r.alpha))
                            * translation(r.a, 0.0, 0.0)
                            * translation(0.0, 0.0, r.d)
                            * rotation(rot_z(r.theta0)),
                        Pose::identity(),
                    ),
                };
                let parent_from_axis = if i == 0 {
                    base * parent_from_axis
                } else {
                    parent_from_axis
                };
                JointDef {
                    spec,
                    parent_from_axis,
                    axis_from_link,
                    inertial: Inertial::ZERO,
                }
            })
            .collect();
        Chain::new("base", "tool", joints, tool, Vec::new())
    }

    /// The same chain with its base and tool frames renamed (names only: no pose changes).
    pub fn with_frame_names(mut self, base_frame: impl Into<String>, tool_frame: impl Into<String>) -> Chain {
        self.base_frame = base_frame.into();
        self.tool_frame = tool_frame.into();
        self.tip_frame = self.tool_frame.clone();
        self
    }

    /// Number of revolute joints.
    #[inline]
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Names and limits of the joints, base to tool.
    pub fn joints(&self) -> &[JointSpec] {
        &self.joints
    }

    /// Joint names, base to tool.
    pub fn joint_names(&self) -> impl Iterator<Item = &str> {
        self.joints.iter().map(|j| j.name.as_str())
    }

    /// Lower joint limits (rad).
    pub fn lower(&self) -> &[f64] {
        &self.lower
    }

    /// Upper joint limits (rad).
    pub fn upper(&self) -> &[f64] {
        &self.upper
    }

    /// Name of the frame Jacobians and poses are expressed in.
    pub fn base_frame(&self) -> &str {
        &self.base_frame
    }

    /// Name of the tool frame.
    pub fn tool_frame(&self) -> &str {
        &self.tool_frame
    }

    /// Mass properties of link i (moved by joint i, 0-based here), in its link frame.
    pub fn inertials(&self) -> &[Inertial] {
        &self.inertials
    }

    /// Named frames fixed to links of this chain.
    pub fn fixed_frames(&self) -> &[FixedFrame] {
        &self.fixed_frames
    }

    /// The fixed frame of that name.
    pub fn fixed_frame(&self, name: &str) -> Option<&FixedFrame> {
        self.fixed_frames.iter().find(|f| f.name == name)
    }

    /// Where the frame `name` sits: `(link, link_from_frame)`, link 0 the base and n the last
    /// link. The fixed frames, and the chain's base and tool frames under their names even
    /// when the list lacks them (a D-H chain's, a tool offset's).
    pub fn frame_on_link(&self, name: &str) -> Option<(usize, Pose)> {
        if let Some(f) = self.fixed_frame(name) {
            return Some((f.link, f.link_from_frame));
        }
        if name == self.tool_frame && self.dof() > 0 {
            return Some((self.dof(), self.last_link_from_tool()));
        }
        (name == self.base_frame).then(|| (0, Pose::identity()))
    }

    /// Every name [`Self::frame_on_link`] takes: the fixed frames, then the base and tool frames
    /// if the list lacks them.
    pub fn frame_names(&self) -> impl Iterator<Item = &str> {
        let extra = [self.base_frame.as_str(), self.tool_frame.as_str()]
            .into_iter()
            .filter(|n| self.fixed_frame(n).is_none());
        self.fixed_frames.iter().map(|f| f.name.as_str()).chain(extra)
    }

    /// From the last link frame to the tool frame.
    pub fn last_link_from_tool(&self) -> Pose {
        let n = self.dof();
        self.axis_from_link[n - 1].inverse() * self.fused[n]
    }

    /// From the link frame of joint i's parent (the chain base for i = 0) to joint i's axis
    /// frame at q_i = 0.
    pub fn parent_link_from_axis(&self, i: usize) -> Pose {
        if i == 0 {
            self.fused[0]
        } else {
            self.axis_from_link[i - 1].inverse() * self.fused[i]
        }
    }

    /// Transform from the axis frame of joint i (after its rotation) to its link frame.
    pub fn axis_from_link(&self, i: usize) -> &Pose {
        &self.axis_from_link[i]
    }

    /// Midpoint of the joint limits (0 for unlimited sides).
    pub fn limit_centre(&self) -> Vec<f64> {
        self.lower
            .iter()
            .zip(&self.upper)
            .map(|(&l, &u)| {
                if l.is_finite() && u.is_finite() {
                    0.5 * (l + u)
                } else {
                    0.0
                }
            })
            .collect()
    }

    /// Replace the mass properties of the links (in link frames), e.g. for a D-H model.
    pub fn set_inertials(&mut self, inertials: Vec<Inertial>) -> Result<(), ModelError> {
        if inertials.len() != self.dof() {
            return Err(ModelError::invalid(
                "inertials",
                format!("{} given for {} links", inertials.len(), self.dof()),
            ));
        }
        self.axis_inertials = self
            .axis_from_link
            .iter()
            .zip(&inertials)
            .map(|(a, i)| in_axis_frame(a, i))
            .collect();
        self.inertials = inertials;
        Ok(())
    }
}

/// `inertial` (in a link's frame) in its joint's axis frame, `axis_from_link` away.
fn in_axis_frame(axis_from_link: &Pose, inertial: &Inertial) -> Inertial {
    let (com_m, inertia_kg_m2) = crate::mechanics::inertial_in(inertial, axis_from_link);
    Inertial {
        mass_kg: inertial.mass_kg,
        com_m,
        inertia_kg_m2,
    }
}
