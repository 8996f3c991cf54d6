//! The paper's table for a run: maximum payload errors per axis, mean position error, the
//! closed-chain residual, saturation counts.

use bimanual_kinematics::se3::{to_euler_xyz, to_euler_zyx};
use nalgebra::Vector3;

use crate::record::{Record, pose_at};

/// Summary of a run (mm and degrees, as the paper reports).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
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
    pub max_residual_deg: f64,
    /// Control steps in which a speed or a position limit was active, per arm.
    pub velocity_saturated_steps: [usize; 2],
    pub position_saturated_steps: [usize; 2],
    /// Smallest σ_min(J) seen, per arm.
    pub min_sigma: [f64; 2],
    pub samples: usize,
    /// Physics engines only (None otherwise): peak and RMS of |squeeze| (N), of the internal
    /// force and moment norms (N, N·m), the largest weld opening (m, rad), and control periods
    /// with a joint at its torque limit, per arm.
    pub internal: Option<InternalSummary>,
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct InternalSummary {
    pub peak_squeeze_n: f64,
    pub rms_squeeze_n: f64,
    pub peak_internal_force_n: f64,
    pub rms_internal_force_n: f64,
    pub peak_internal_moment_nm: f64,
    pub rms_internal_moment_nm: f64,
    pub max_weld_error_m: f64,
    pub max_weld_error_rad: f64,
    pub torque_saturated_steps: [usize; 2],
}

/// An angle difference (deg) wrapped into [−180, 180).
pub fn wrap_deg(a: f64) -> f64 {
    (a + 180.0).rem_euclid(360.0) - 180.0
}

/// Desired − actual x-y-z and z-y-x Euler angles of two poses (deg, each wrapped).
pub fn euler_errors_deg(
    desired: &bimanual_kinematics::Pose,
    actual: &bimanual_kinematics::Pose,
) -> (Vector3<f64>, Vector3<f64>) {
    let dx = to_euler_xyz(&desired.rotation) - to_euler_xyz(&actual.rotation);
    let dz = to_euler_zyx(&desired.rotation) - to_euler_zyx(&actual.rotation);
    (
        dx.map(|v| wrap_deg(v.to_degrees())),
        dz.map(|v| wrap_deg(v.to_degrees())),
    )
}

impl Summary {
    pub fn of(r: &Record) -> Summary {
        let n = r.len();
        let mut s = Summary {
            samples: n,
            min_sigma: [f64::INFINITY; 2],
            ..Default::default()
        };
        let mut sum = 0.0;
        for k in 0..n {
            let e = &r.error[6 * k..6 * k + 6];
            for a in 0..3 {
                s.max_position_error_mm[a] = s.max_position_error_mm[a].max(e[a].abs() * 1e3);
            }
            let ep = Vector3::new(e[0], e[1], e[2]).norm() * 1e3;
            sum += ep;
            s.max_attitude_error_deg = s
                .max_attitude_error_deg
                .max(Vector3::new(e[3], e[4], e[5]).norm().to_degrees());
            let (dx, dz) = euler_errors_deg(&pose_at(&r.payload_desired, k), &pose_at(&r.payload_actual, k));
            for i in 0..3 {
                s.max_euler_xyz_error_deg[i] = s.max_euler_xyz_error_deg[i].max(dx[i].abs());
                s.max_euler_zyx_error_deg[i] = s.max_euler_zyx_error_deg[i].max(dz[i].abs());
            }
            let res = &r.residual[6 * k..6 * k + 6];
            s.max_residual_mm = s.max_residual_mm.max(Vector3::new(res[0], res[1], res[2]).norm() * 1e3);
            s.max_residual_deg = s
                .max_residual_deg
                .max(Vector3::new(res[3], res[4], res[5]).norm().to_degrees());
            for i in 0..2 {
                s.velocity_saturated_steps[i] += (r.velocity_saturated[2 * k + i] != 0.0) as usize;
                s.position_saturated_steps[i] += (r.position_saturated[2 * k + i] != 0.0) as usize;
                // Sample 0 has no controller step yet.
                if k > 0 {
                    s.min_sigma[i] = s.min_sigma[i].min(r.sigma_min[2 * k + i]);
                }
            }
        }
        s.mean_position_error_mm = if n > 0 { sum / n as f64 } else { 0.0 };
        if r.internal.len() == 3 * n && n > 0 {
            let mut i = InternalSummary::default();
            let (mut sq, mut fo, mut mo) = (0.0, 0.0, 0.0);
            for k in 0..n {
                let v = &r.internal[3 * k..3 * k + 3];
                i.peak_squeeze_n = i.peak_squeeze_n.max(v[0].abs());
                i.peak_internal_force_n = i.peak_internal_force_n.max(v[1]);
                i.peak_internal_moment_nm = i.peak_internal_moment_nm.max(v[2]);
                sq += v[0] * v[0];
                fo += v[1] * v[1];
                mo += v[2] * v[2];
                for a in 0..2 {
                    i.max_weld_error_m = i.max_weld_error_m.max(r.weld_error[4 * k + 2 * a]);
                    i.max_weld_error_rad = i.max_weld_error_rad.max(r.weld_error[4 * k + 2 * a + 1]);
                    i.torque_saturated_steps[a] += (r.torque_saturated[2 * k + a] > 0.0) as usize;
                }
            }
            let nf = n as f64;
            i.rms_squeeze_n = (sq / nf).sqrt();
            i.rms_internal_force_n = (fo / nf).sqrt();
            i.rms_internal_moment_nm = (mo / nf).sqrt();
            s.internal = Some(i);
        }
        s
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
                r#","internal":{{"peak_squeeze_n":{:?},"rms_squeeze_n":{:?},"peak_internal_force_n":{:?},"rms_internal_force_n":{:?},"peak_internal_moment_nm":{:?},"rms_internal_moment_nm":{:?},"max_weld_error_m":{:?},"max_weld_error_rad":{:?},"torque_saturated_steps":[{},{}]}}}}"#,
                i.peak_squeeze_n, i.rms_squeeze_n, i.peak_internal_force_n, i.rms_internal_force_n, i.peak_internal_moment_nm, i.rms_internal_moment_nm, i.max_weld_error_m, i.max_weld_error_rad, i.torque_saturated_steps[0], i.torque_saturated_steps[1]
            )),
            None => s.push_str(r#","internal":null}"#),
        }
        s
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
        out
    }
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
