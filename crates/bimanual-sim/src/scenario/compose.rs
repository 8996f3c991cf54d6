//! Scenarios made in code rather than written by hand: from a robot's current hand poses and a
//! payload motion, written out as the TOML a file would hold (so a composed scenario can be
//! saved, read back, logged and diffed like any other).

use std::fmt::Write;

use bimanual_kinematics::se3::to_euler_xyz;
use bimanual_kinematics::{Pose, Robot};

use super::Scenario;
use crate::error::SimError;

/// Everything [`from_hands`] needs besides the robot.
#[derive(Debug, Clone, PartialEq)]
pub struct FromHands {
    /// The scenario's `name`.
    pub name: String,
    /// The arms holding the payload's left (+y) and right (−y) side, and their joint angles
    /// (rad) at the start.
    pub arms: [String; 2],
    /// Joint angles (rad) of the left-side and right-side arm at the start.
    pub q: [Vec<f64>; 2],
    /// The payload: box size (m), mass (kg), principal moments about its centre (kg·m²).
    pub size_m: [f64; 3],
    /// Payload mass (kg).
    pub mass_kg: f64,
    /// Payload principal moments of inertia about its centre (kg·m²).
    pub inertia_kg_m2: [f64; 3],
    /// The payload's motion: `root_from_payload` at `times_s` (the first at 0: the start pose).
    pub times_s: Vec<f64>,
    /// `root_from_payload` at each of `times_s`.
    pub poses: Vec<Pose>,
    /// Time held at the last pose after the motion (s).
    pub hold_s: f64,
    /// Control rate (Hz).
    pub control_rate_hz: f64,
    /// The URDF file to name in `[robot]` (None: no `[robot]` table; pass the robot to runs).
    pub urdf: Option<String>,
}

/// x-y-z Euler angles of each pose (deg), unwrapped so consecutive ones differ by less than π.
fn unwrapped_euler_deg(poses: &[Pose]) -> Vec<[f64; 3]> {
    let mut out: Vec<[f64; 3]> = Vec::with_capacity(poses.len());
    for p in poses {
        let mut e: [f64; 3] = to_euler_xyz(&p.rotation).into();
        if let Some(prev) = out.last() {
            for (x, before) in e.iter_mut().zip(prev) {
                *x += std::f64::consts::TAU * ((before - *x) / std::f64::consts::TAU).round();
            }
        }
        out.push(e);
    }
    out.into_iter().map(|e| e.map(f64::to_degrees)).collect()
}

fn list(v: &[f64]) -> String {
    let items: Vec<String> = v.iter().map(|x| format!("{x:?}")).collect();
    format!("[{}]", items.join(", "))
}

fn frame(p: &Pose, euler_deg: [f64; 3]) -> String {
    let mm: Vec<f64> = p.translation.vector.iter().map(|x| x * 1e3).collect();
    format!(
        "{{ position_mm = {}, euler_xyz_deg = {} }}",
        list(&mm),
        list(&euler_deg)
    )
}

/// A fixed frame as position and unit quaternion: exact at any orientation.
fn exact_frame(p: &Pose) -> String {
    let mm: Vec<f64> = p.translation.vector.iter().map(|x| x * 1e3).collect();
    let q = nalgebra::UnitQuaternion::from_rotation_matrix(&p.rotation);
    format!(
        "{{ position_mm = {}, quaternion_wxyz = {} }}",
        list(&mm),
        list(&[q.w, q.i, q.j, q.k])
    )
}

/// A scenario whose grasp is where the robot's hands are at `q` relative to the payload's start
/// pose (`poses[0]`), written as TOML and parsed back (so every check of a file applies).
pub fn from_hands(robot: &Robot, spec: &FromHands) -> Result<Scenario, SimError> {
    let source = format!("{} (composed)", spec.name);
    if spec.times_s.len() != spec.poses.len() || spec.poses.len() < 2 {
        return Err(SimError::scenario(
            &source,
            "trajectory",
            format!(
                "needs at least two (time, pose) pairs of equal count, got {} times and {} poses",
                spec.times_s.len(),
                spec.poses.len()
            ),
        ));
    }
    if spec.arms[0] == spec.arms[1] {
        return Err(SimError::scenario(
            &source,
            "arms",
            format!("both sides name the arm {:?}; a grasp needs two arms", spec.arms[0]),
        ));
    }
    if spec.urdf.is_some() && robot.has_options() {
        return Err(SimError::scenario(
            &source,
            "urdf",
            "the robot was loaded with locked joints, limits or tool offsets, which a composed file cannot repeat yet; \
             write the [robot] table by hand, or compose without urdf= and pass the robot to runs"
                .to_string(),
        ));
    }
    // Euler-angle waypoints cannot follow an orientation through pitch ±90° (the angles jump
    // while the rotation barely moves): refuse rather than write a path that spins.
    for (k, pair) in spec.poses.windows(2).enumerate() {
        let turn = bimanual_kinematics::se3::so3_log(&(pair[0].rotation.inverse() * pair[1].rotation)).norm();
        let (a, b) = (to_euler_xyz(&pair[0].rotation), to_euler_xyz(&pair[1].rotation));
        let mut jump = 0.0f64;
        for i in 0..3 {
            let d = b[i] - a[i];
            jump = jump.max((d - std::f64::consts::TAU * (d / std::f64::consts::TAU).round()).abs());
        }
        if jump > 10.0 * turn + 1e-3 {
            return Err(SimError::scenario(
                &source,
                &format!("poses[{}]", k + 1),
                "the orientation passes near pitch ±90° (x-y-z Euler gimbal lock), which Euler-angle waypoints \
                 cannot follow; rotate the payload frame so the motion stays away from it"
                    .to_string(),
            ));
        }
    }
    let mut hands = Vec::with_capacity(2);
    for (name, q) in spec.arms.iter().zip(&spec.q) {
        let chain = robot.arm(name).ok_or_else(|| {
            SimError::scenario(
                &source,
                "arms",
                format!(
                    "the robot has no arm {name:?} (its arms: {})",
                    robot.arm_names().collect::<Vec<_>>().join(", ")
                ),
            )
        })?;
        // Say it of the arm, not of the angles the composed file would then carry.
        let range = bimanual_kinematics::arm_control::MIN_ARM_JOINTS..=bimanual_kinematics::arm_control::MAX_ARM_JOINTS;
        if !range.contains(&chain.dof()) {
            return Err(SimError::scenario(
                &source,
                "arms",
                format!(
                    "arm {name:?} has {} joints; the controllers drive arms of {} to {} joints",
                    chain.dof(),
                    range.start(),
                    range.end()
                ),
            ));
        }
        hands.push(chain.fk(q)?);
    }
    let start = spec.poses[0];
    let inv = start.inverse();
    let grasp: Vec<Pose> = hands.iter().map(|h| inv * h).collect();
    let angles = unwrapped_euler_deg(&spec.poses);
    let mut t = String::new();
    // Writing to a String cannot fail.
    let _ = writeln!(t, "name = {:?}", spec.name);
    let _ = writeln!(
        t,
        "description = \"composed from the hands' poses at the given joint angles\""
    );
    let _ = writeln!(
        t,
        "[payload]\nsize_m = {}\nmass_kg = {:?}\ninertia_kg_m2 = {}",
        list(&spec.size_m),
        spec.mass_kg,
        list(&spec.inertia_kg_m2)
    );
    let _ = writeln!(t, "[trajectory]\nhold_s = {:?}\nwaypoints = [", spec.hold_s);
    for ((time, p), e) in spec.times_s.iter().zip(&spec.poses).zip(&angles) {
        let f = frame(p, *e);
        let _ = writeln!(t, "  {{ time_s = {time:?}, {} }},", &f[2..f.len() - 2]);
    }
    let _ = writeln!(t, "]\n[grasp]\nkind = \"given\"");
    for (side, g) in ["left", "right"].iter().zip(&grasp) {
        let _ = writeln!(t, "payload_from_{side}_hand = {}", exact_frame(g));
    }
    let deg = |q: &[f64]| list(&q.iter().map(|x| x.to_degrees()).collect::<Vec<_>>());
    let _ = writeln!(
        t,
        "[initial]\nq_left_deg = {}\nq_right_deg = {}",
        deg(&spec.q[0]),
        deg(&spec.q[1])
    );
    let _ = writeln!(t, "[control]\ncontrol_rate_hz = {:?}", spec.control_rate_hz);
    let _ = writeln!(
        t,
        "[robot]\nleft_arm = {:?}\nright_arm = {:?}",
        spec.arms[0], spec.arms[1]
    );
    if let Some(urdf) = &spec.urdf {
        let _ = writeln!(t, "urdf = {urdf:?}");
        for (name, chain) in robot.arms() {
            let _ = writeln!(
                t,
                "[robot.arms.{name:?}]\nbase_link = {:?}\ntip_link = {:?}",
                chain.base_frame(),
                chain.tool_frame()
            );
        }
    }
    Scenario::parse(&t, &source)
}
