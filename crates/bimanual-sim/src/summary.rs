//! The paper's table for a run: maximum payload errors per axis, mean position error, the
//! closed-chain residual, saturation counts.

use bimanual_kinematics::se3::{to_euler_xyz, to_euler_zyx};

use nalgebra::Vector6;

use crate::health::Violation;
use crate::record::Record;

/// Summary of a run (mm and degrees, as the paper reports).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Summary {
    /// max |p_d − p| per torso axis x, y, z (mm).
    pub max_position_error_mm: [f64; 3],
    /// Mean of |p_d − p| over the run (mm).
    pub mean_position_error_mm: f64,
    /// max |Δ| of x-y-z Euler angles, desired − actual (deg).
    pub max_euler_xyz_error_deg: [f64; 3],
    /// max |Δ| of z-y-x Euler angles (yaw, pitch, roll) (deg).
    pub max_euler_zyx_error_deg: [f64; 3],
    /// max rotation angle between desired and actual attitude (deg).
    pub max_attitude_error_deg: f64,
    /// max closed-chain residual: relative hand position (mm) and angle (deg).
    pub max_residual_mm: f64,
    /// max closed-chain residual angle (deg).
    pub max_residual_deg: f64,
    /// Control steps in which a speed or a position limit was active, per arm.
    pub velocity_saturated_steps: [usize; 2],
    /// Control steps in which a joint position limit clipped the command, per arm.
    pub position_saturated_steps: [usize; 2],
    /// Smallest σ_min(J) seen, per arm.
    pub min_sigma: [f64; 2],
    /// Samples summarised (t = 0 and every control period).
    pub samples: usize,
    /// Physics engines only (None otherwise): peak and RMS of |squeeze| (N), of the internal
    /// force and moment norms (N, N·m), the largest weld opening (m, rad), and control periods
    /// with a joint at its torque limit, per arm.
    pub internal: Option<InternalSummary>,
    /// Names of arm 0 and arm 1 (for the violations' text).
    pub arm_names: [String; 2],
    /// Health thresholds the run exceeded (runs with `strict = false`; a strict run stops
    /// at the first).
    pub violations: Vec<Violation>,
}

/// The physics-only part of a [`Summary`]: internal wrench of the hands on the payload, weld
/// openings and torque saturation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct InternalSummary {
    /// Largest |squeeze| along the line between the grasp points (N).
    pub peak_squeeze_n: f64,
    /// RMS squeeze (N).
    pub rms_squeeze_n: f64,
    /// Largest internal force norm (N).
    pub peak_internal_force_n: f64,
    /// RMS internal force norm (N).
    pub rms_internal_force_n: f64,
    /// Largest internal moment norm (N·m).
    pub peak_internal_moment_nm: f64,
    /// RMS internal moment norm (N·m).
    pub rms_internal_moment_nm: f64,
    /// Largest weld opening of either hand, position (m).
    pub max_weld_error_m: f64,
    /// Largest weld opening of either hand, angle (rad).
    pub max_weld_error_rad: f64,
    /// Samples with at least one joint at its torque limit, per arm.
    pub torque_saturated_steps: [usize; 2],
}

/// An angle difference (deg) wrapped into [−180, 180).
pub fn wrap_deg(a: f64) -> f64 {
    (a + 180.0).rem_euclid(360.0) - 180.0
}

/// Desired − actual x-y-z and z-y-x Euler angles of two poses (deg, each wrapped), as
/// `[xyz, zyx]`: what a [`SummaryRow`] and a logged sample carry.
pub fn euler_errors_deg(desired: &bimanual_kinematics::Pose, actual: &bimanual_kinematics::Pose) -> [[f64; 3]; 2] {
    let dx = to_euler_xyz(&desired.rotation) - to_euler_xyz(&actual.rotation);
    let dz = to_euler_zyx(&desired.rotation) - to_euler_zyx(&actual.rotation);
    [dx, dz].map(|d| d.map(|v| wrap_deg(v.to_degrees())).into())
}

/// One sample's worth of what the summary needs.
#[derive(Debug, Clone, Copy)]
pub struct SummaryRow {
    /// Pose error desired − actual `[Δp; Δθ]` (m, rad).
    pub error: Vector6<f64>,
    /// Desired − actual x-y-z then z-y-x Euler angles of the payload (deg, wrapped):
    /// [`euler_errors_deg`] of the two poses, computed once for the summary and the log.
    pub euler_error_deg: [[f64; 3]; 2],
    /// Closed-chain residual `[Δp; Δθ]` (m, rad).
    pub residual: Vector6<f64>,
    /// A joint speed limit scaled the arm's command down, per arm.
    pub velocity_saturated: [bool; 2],
    /// A joint position limit clipped the arm's command, per arm.
    pub position_saturated: [bool; 2],
    /// σ_min of each arm's J (sample 0: at the start posture).
    pub sigma_min: [f64; 2],
    /// Physics engines: squeeze, |internal force|, |internal moment|; weld openings
    /// (m, rad per arm); joints at their torque limit per arm.
    pub internal: Option<[f64; 3]>,
    /// Weld openings: position (m) and angle (rad) of arm 0, then of arm 1 (zeros without
    /// physics).
    pub weld_error: [f64; 4],
    /// Joints at their torque limit, per arm (zeros without physics).
    pub torque_saturated: [f64; 2],
}

/// Builds a [`Summary`] one sample at a time, so a run that keeps no record still has it.
#[derive(Debug, Clone, Default)]
pub struct SummaryBuilder {
    s: Summary,
    sum_position_mm: f64,
    internal: InternalSummary,
    internal_samples: usize,
    sum_sq: [f64; 3],
}

impl SummaryBuilder {
    /// An empty builder.
    pub fn new() -> Self {
        SummaryBuilder {
            s: Summary {
                min_sigma: [f64::INFINITY; 2],
                ..Default::default()
            },
            ..Default::default()
        }
    }

    /// Adds one sample.
    pub fn add(&mut self, row: &SummaryRow) {
        let s = &mut self.s;
        let e = &row.error;
        for a in 0..3 {
            s.max_position_error_mm[a] = s.max_position_error_mm[a].max(e[a].abs() * 1e3);
        }
        self.sum_position_mm += e.fixed_rows::<3>(0).norm() * 1e3;
        s.max_attitude_error_deg = s.max_attitude_error_deg.max(e.fixed_rows::<3>(3).norm().to_degrees());
        let [dx, dz] = row.euler_error_deg;
        for i in 0..3 {
            s.max_euler_xyz_error_deg[i] = s.max_euler_xyz_error_deg[i].max(dx[i].abs());
            s.max_euler_zyx_error_deg[i] = s.max_euler_zyx_error_deg[i].max(dz[i].abs());
        }
        let r = &row.residual;
        s.max_residual_mm = s.max_residual_mm.max(r.fixed_rows::<3>(0).norm() * 1e3);
        s.max_residual_deg = s.max_residual_deg.max(r.fixed_rows::<3>(3).norm().to_degrees());
        for i in 0..2 {
            s.velocity_saturated_steps[i] += row.velocity_saturated[i] as usize;
            s.position_saturated_steps[i] += row.position_saturated[i] as usize;
            s.min_sigma[i] = s.min_sigma[i].min(row.sigma_min[i]);
        }
        s.samples += 1;
        if let Some(v) = row.internal {
            let i = &mut self.internal;
            i.peak_squeeze_n = i.peak_squeeze_n.max(v[0].abs());
            i.peak_internal_force_n = i.peak_internal_force_n.max(v[1]);
            i.peak_internal_moment_nm = i.peak_internal_moment_nm.max(v[2]);
            for (acc, x) in self.sum_sq.iter_mut().zip(v) {
                *acc += x * x;
            }
            for a in 0..2 {
                i.max_weld_error_m = i.max_weld_error_m.max(row.weld_error[2 * a]);
                i.max_weld_error_rad = i.max_weld_error_rad.max(row.weld_error[2 * a + 1]);
                i.torque_saturated_steps[a] += (row.torque_saturated[a] > 0.0) as usize;
            }
            self.internal_samples += 1;
        }
    }

    /// The summary of the samples added so far, with the run's health violations.
    pub fn summary(&self, violations: &[Violation], arm_names: &[String; 2]) -> Summary {
        let mut s = self.s.clone();
        s.mean_position_error_mm = if s.samples > 0 {
            self.sum_position_mm / s.samples as f64
        } else {
            0.0
        };
        if self.internal_samples > 0 {
            let nf = self.internal_samples as f64;
            let mut i = self.internal;
            i.rms_squeeze_n = (self.sum_sq[0] / nf).sqrt();
            i.rms_internal_force_n = (self.sum_sq[1] / nf).sqrt();
            i.rms_internal_moment_nm = (self.sum_sq[2] / nf).sqrt();
            s.internal = Some(i);
        }
        s.violations = violations.to_vec();
        s.arm_names = arm_names.clone();
        s
    }
}

impl Summary {
    /// The summary of a full record (no health violations: those live in the run).
    pub fn of(r: &Record) -> Summary {
        let mut b = SummaryBuilder::new();
        for k in 0..r.len() {
            b.add(&r.summary_row(k));
        }
        b.summary(&[], &["left".into(), "right".into()])
    }

    /// The summary as JSON (the `bimanual.result` metadata of a log carries it).
    pub fn to_json(&self) -> String {
        let a3 = |v: [f64; 3]| format!("[{:?},{:?},{:?}]", v[0], v[1], v[2]);
        let mut s = format!(
            r#"{{"max_position_error_mm":{},"mean_position_error_mm":{:?},"max_euler_xyz_error_deg":{},"max_euler_zyx_error_deg":{},"max_attitude_error_deg":{:?},"max_residual_mm":{:?},"max_residual_deg":{:?},"velocity_saturated_steps":[{},{}],"position_saturated_steps":[{},{}],"min_sigma":[{:?},{:?}],"samples":{}"#,
            a3(self.max_position_error_mm),
            self.mean_position_error_mm,
            a3(self.max_euler_xyz_error_deg),
            a3(self.max_euler_zyx_error_deg),
            self.max_attitude_error_deg,
            self.max_residual_mm,
            self.max_residual_deg,
            self.velocity_saturated_steps[0],
            self.velocity_saturated_steps[1],
            self.position_saturated_steps[0],
            self.position_saturated_steps[1],
            if self.min_sigma[0].is_finite() {
                self.min_sigma[0]
            } else {
                0.0
            },
            if self.min_sigma[1].is_finite() {
                self.min_sigma[1]
            } else {
                0.0
            },
            self.samples
        );
        match &self.internal {
            Some(i) => s.push_str(&format!(
                r#","internal":{{"peak_squeeze_n":{:?},"rms_squeeze_n":{:?},"peak_internal_force_n":{:?},"rms_internal_force_n":{:?},"peak_internal_moment_nm":{:?},"rms_internal_moment_nm":{:?},"max_weld_error_m":{:?},"max_weld_error_rad":{:?},"torque_saturated_steps":[{},{}]}}"#,
                i.peak_squeeze_n, i.rms_squeeze_n, i.peak_internal_force_n, i.rms_internal_force_n, i.peak_internal_moment_nm, i.rms_internal_moment_nm, i.max_weld_error_m, i.max_weld_error_rad, i.torque_saturated_steps[0], i.torque_saturated_steps[1]
            )),
            None => s.push_str(r#","internal":null"#),
        }
        s.push_str(r#","violations":["#);
        for (k, v) in self.violations.iter().enumerate() {
            let arm = match v.arm {
                Some(i) => json_string(&self.arm_names[i]),
                None => "null".into(),
            };
            s.push_str(&format!(
                r#"{}{{"quantity":"{}","arm":{arm},"threshold":{},"first_time_s":{},"first_value":{},"peak_value":{},"peak_time_s":{},"samples":{}}}"#,
                if k > 0 { "," } else { "" },
                v.quantity.name(),
                json_number(v.threshold),
                json_number(v.first_time_s),
                json_number(v.first_value),
                json_number(v.peak_value),
                json_number(v.peak_time_s),
                v.samples
            ));
        }
        s.push_str("]}");
        s
    }

    /// One line per health violation (empty when the run was healthy).
    pub fn violation_lines(&self) -> Vec<String> {
        self.violations.iter().map(|v| v.describe(&self.arm_names)).collect()
    }

    /// The summary as a plain-text table.
    pub fn table(&self) -> String {
        let f3 = |v: [f64; 3]| format!("{:>12} {:>12} {:>12}", fmt(v[0]), fmt(v[1]), fmt(v[2]));
        let mut out = String::new();
        out.push_str(&format!("{:<38} {:>12} {:>12} {:>12}\n", "", "x", "y", "z"));
        out.push_str(&format!(
            "{:<38} {}\n",
            "max |position error| (mm)",
            f3(self.max_position_error_mm)
        ));
        out.push_str(&format!(
            "{:<38} {}\n",
            "max |x-y-z Euler error| (deg)",
            f3(self.max_euler_xyz_error_deg)
        ));
        out.push_str(&format!(
            "{:<38} {:>12} {:>12} {:>12}\n",
            "", "z (yaw)", "y (pitch)", "x (roll)"
        ));
        out.push_str(&format!(
            "{:<38} {}\n",
            "max |z-y-x Euler error| (deg)",
            f3(self.max_euler_zyx_error_deg)
        ));
        out.push_str(&format!(
            "{:<38} {:>12}\n",
            "mean |position error| (mm)",
            fmt(self.mean_position_error_mm)
        ));
        out.push_str(&format!(
            "{:<38} {:>12}\n",
            "max attitude error (deg)",
            fmt(self.max_attitude_error_deg)
        ));
        out.push_str(&format!(
            "{:<38} {:>12} {:>12}\n",
            "max closed-chain residual (mm, deg)",
            fmt(self.max_residual_mm),
            fmt(self.max_residual_deg)
        ));
        out.push_str(&format!("{:<38} {:>12} {:>12}\n", "", "left", "right"));
        out.push_str(&format!(
            "{:<38} {:>12} {:>12}\n",
            "speed-limited steps", self.velocity_saturated_steps[0], self.velocity_saturated_steps[1]
        ));
        out.push_str(&format!(
            "{:<38} {:>12} {:>12}\n",
            "position-limited steps", self.position_saturated_steps[0], self.position_saturated_steps[1]
        ));
        out.push_str(&format!(
            "{:<38} {:>12} {:>12}\n",
            "min singular value of J",
            fmt(self.min_sigma[0]),
            fmt(self.min_sigma[1])
        ));
        if let Some(i) = &self.internal {
            let row = |out: &mut String, label: &str, a: String, b: String| {
                out.push_str(&format!("{label:<38} {a:>12} {b:>12}\n"))
            };
            row(
                &mut out,
                "torque-limited steps",
                i.torque_saturated_steps[0].to_string(),
                i.torque_saturated_steps[1].to_string(),
            );
            row(&mut out, "", "peak".into(), "RMS".into());
            row(
                &mut out,
                "|squeeze force| (N)",
                fmt(i.peak_squeeze_n),
                fmt(i.rms_squeeze_n),
            );
            row(
                &mut out,
                "|internal force| (N)",
                fmt(i.peak_internal_force_n),
                fmt(i.rms_internal_force_n),
            );
            row(
                &mut out,
                "|internal moment| (N·m)",
                fmt(i.peak_internal_moment_nm),
                fmt(i.rms_internal_moment_nm),
            );
            row(
                &mut out,
                "max weld opening (mm, deg)",
                fmt(i.max_weld_error_m * 1e3),
                fmt(i.max_weld_error_rad.to_degrees()),
            );
        }
        if !self.violations.is_empty() {
            out.push_str(&format!("health violations ({}):\n", self.violations.len()));
            for line in self.violation_lines() {
                out.push_str(&format!("  {line}\n"));
            }
        }
        out
    }
}

/// A JSON number, or null for NaN and infinities (which JSON cannot hold).
fn json_number(v: f64) -> String {
    if v.is_finite() { format!("{v:?}") } else { "null".into() }
}

/// A JSON string literal.
fn json_string(text: &str) -> String {
    let mut out = String::with_capacity(text.len() + 2);
    out.push('"');
    for c in text.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if (c as u32) < 0x20 => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// Numbers that span 1e-12 to 1e3 stay readable: fixed point when moderate, else scientific.
pub fn fmt(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if (1e-3..1e4).contains(&v.abs()) {
        format!("{v:.4}")
    } else {
        format!("{v:.3e}")
    }
}
