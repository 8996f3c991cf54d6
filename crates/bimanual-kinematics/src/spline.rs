//! A payload path through timed waypoints (or samples from a planner), smooth to the second
//! derivative: position and x-y-z Euler angles are each interpolated by quintic Hermite segments
//! whose velocities and accelerations at the interior waypoints are those of the clamped cubic
//! spline through the waypoints, and zero at the two ends. So the path passes through every
//! waypoint, its velocity and acceleration are continuous everywhere, and it starts and ends at
//! rest (zero velocity and acceleration), like the point-to-point quintic.

use nalgebra::Vector3;

use crate::se3::{Pose, pose};
use crate::trajectory::{MotionState, euler_xyz_rates};

/// Most waypoints a path may have.
pub const MAX_WAYPOINTS: usize = 1_000_000;
/// Smallest time between two waypoints (s): the pieces between them scale as 1/Δt⁵.
pub const MIN_WAYPOINT_SPACING_S: f64 = 1e-6;

/// A smooth path through timed poses.
#[derive(Debug, Clone, PartialEq)]
pub struct SplinePose {
    times_s: Vec<f64>,
    /// Per knot: position (m) and Euler angles (rad), their rates and accelerations.
    values: Vec<[Vector3<f64>; 2]>,
    rates: Vec<[Vector3<f64>; 2]>,
    accelerations: Vec<[Vector3<f64>; 2]>,
    start: Pose,
    end: Pose,
}

/// Second derivatives of the clamped cubic spline through `(t, y)` with zero end slopes
/// (tridiagonal solve, Thomas algorithm).
fn clamped_second_derivatives(t: &[f64], y: &[f64]) -> Vec<f64> {
    let n = t.len();
    let h: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    let (mut diag, mut upper, mut rhs) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let slope = |i: usize| (y[i + 1] - y[i]) / h[i];
    diag[0] = 2.0 * h[0];
    upper[0] = h[0];
    rhs[0] = 6.0 * slope(0);
    for i in 1..n - 1 {
        diag[i] = 2.0 * (h[i - 1] + h[i]);
        upper[i] = h[i];
        rhs[i] = 6.0 * (slope(i) - slope(i - 1));
    }
    diag[n - 1] = 2.0 * h[n - 2];
    rhs[n - 1] = -6.0 * slope(n - 2);
    // Forward elimination (the matrix is symmetric: the sub-diagonal is h[i - 1]).
    for i in 1..n {
        let w = h[i - 1] / diag[i - 1];
        diag[i] -= w * upper[i - 1];
        rhs[i] -= w * rhs[i - 1];
    }
    let mut m = vec![0.0; n];
    m[n - 1] = rhs[n - 1] / diag[n - 1];
    for i in (0..n - 1).rev() {
        m[i] = (rhs[i] - upper[i] * m[i + 1]) / diag[i];
    }
    m
}

/// Value, rate and acceleration at `s` ∈ [0, h] of the quintic with the given end values.
#[inline]
fn quintic_hermite(s: f64, h: f64, p: [f64; 2], v: [f64; 2], a: [f64; 2]) -> (f64, f64, f64) {
    let (h2, h3) = (h * h, h * h * h);
    let d = p[1] - p[0];
    let c3 = (20.0 * d - (8.0 * v[1] + 12.0 * v[0]) * h - (3.0 * a[0] - a[1]) * h2) / (2.0 * h3);
    let c4 = (-30.0 * d + (14.0 * v[1] + 16.0 * v[0]) * h + (3.0 * a[0] - 2.0 * a[1]) * h2) / (2.0 * h3 * h);
    let c5 = (12.0 * d - 6.0 * (v[1] + v[0]) * h - (a[0] - a[1]) * h2) / (2.0 * h3 * h2);
    let c = [p[0], v[0], 0.5 * a[0], c3, c4, c5];
    let value = c[0] + s * (c[1] + s * (c[2] + s * (c[3] + s * (c[4] + s * c[5]))));
    let rate = c[1] + s * (2.0 * c[2] + s * (3.0 * c[3] + s * (4.0 * c[4] + s * 5.0 * c[5])));
    let acc = 2.0 * c[2] + s * (6.0 * c[3] + s * (12.0 * c[4] + s * 20.0 * c[5]));
    (value, rate, acc)
}

impl SplinePose {
    /// A path through `positions_m[k]` with x-y-z Euler angles `euler_rad[k]` at `times_s[k]`
    /// (at least two, starting at 0, strictly increasing, all finite). The Euler angles are
    /// taken as given, so turns beyond ±180° are honoured.
    pub fn new(times_s: &[f64], positions_m: &[Vector3<f64>], euler_rad: &[Vector3<f64>]) -> Result<Self, String> {
        let n = times_s.len();
        if !(2..=MAX_WAYPOINTS).contains(&n) {
            return Err(format!("needs 2 to {MAX_WAYPOINTS} waypoints, got {n}"));
        }
        if positions_m.len() != n || euler_rad.len() != n {
            return Err(format!(
                "{n} times but {} positions and {} orientations",
                positions_m.len(),
                euler_rad.len()
            ));
        }
        if let Some(k) = (0..n).find(|&k| {
            !times_s[k].is_finite() || !positions_m[k].iter().chain(euler_rad[k].iter()).all(|v| v.is_finite())
        }) {
            return Err(format!("waypoint {k} is not finite"));
        }
        if times_s[0] != 0.0 {
            return Err(format!("the first waypoint must be at time 0, got {} s", times_s[0]));
        }
        if let Some(k) = (1..n).find(|&k| times_s[k] <= times_s[k - 1]) {
            return Err(format!(
                "waypoint times must increase: waypoint {k} at {} s follows {} s",
                times_s[k],
                times_s[k - 1]
            ));
        }
        // The quintic pieces divide by Δt⁵: at 1e-300 s apart that overflows to NaN, and closer
        // than a microsecond no controller samples the piece anyway.
        if let Some(k) = (1..n).find(|&k| times_s[k] - times_s[k - 1] < MIN_WAYPOINT_SPACING_S) {
            return Err(format!(
                "waypoint {k} at {:?} s is {:?} s after the one before, closer than {MIN_WAYPOINT_SPACING_S:?} s",
                times_s[k],
                times_s[k] - times_s[k - 1]
            ));
        }
        let mut rates = vec![[Vector3::zeros(); 2]; n];
        let mut accelerations = vec![[Vector3::zeros(); 2]; n];
        for (part, source) in [positions_m, euler_rad].into_iter().enumerate() {
            for axis in 0..3 {
                let y: Vec<f64> = source.iter().map(|v| v[axis]).collect();
                let m = clamped_second_derivatives(times_s, &y);
                // Interior knots take the cubic spline's slope and curvature; the ends stay at rest.
                for k in 1..n - 1 {
                    let h = times_s[k + 1] - times_s[k];
                    rates[k][part][axis] = (y[k + 1] - y[k]) / h - h * (2.0 * m[k] + m[k + 1]) / 6.0;
                    accelerations[k][part][axis] = m[k];
                }
            }
        }
        if let Some(k) = (0..n).find(|&k| {
            !rates[k]
                .iter()
                .chain(&accelerations[k])
                .all(|v| v.iter().all(|x| x.is_finite()))
        }) {
            return Err(format!(
                "the spline's rate or acceleration at waypoint {k} is not finite (waypoints too close for their distance)"
            ));
        }
        let at = |k: usize| {
            let e = euler_rad[k];
            pose(crate::se3::from_euler_xyz(e.x, e.y, e.z), positions_m[k])
        };
        Ok(SplinePose {
            times_s: times_s.to_vec(),
            values: (0..n).map(|k| [positions_m[k], euler_rad[k]]).collect(),
            rates,
            accelerations,
            start: at(0),
            end: at(n - 1),
        })
    }

    /// Time of the last waypoint (s).
    pub fn duration_s(&self) -> f64 {
        self.times_s[self.times_s.len() - 1]
    }

    /// Pose at the first waypoint (t = 0).
    pub fn start(&self) -> &Pose {
        &self.start
    }

    /// Pose at the last waypoint.
    pub fn end(&self) -> &Pose {
        &self.end
    }

    /// Waypoint times (s).
    pub fn times_s(&self) -> &[f64] {
        &self.times_s
    }

    /// The desired motion at time `t` (s); before 0 and after the last waypoint, at rest there.
    // One index runs over the knot arrays and the output at once: clearer than zipped iterators.
    #[allow(clippy::needless_range_loop)]
    pub fn sample(&self, t: f64) -> MotionState {
        let n = self.times_s.len();
        let t = t.clamp(0.0, self.duration_s());
        // The segment [t_k, t_k+1] holding t (binary search: no allocation, O(log n)).
        let k = self.times_s.partition_point(|&x| x <= t).clamp(1, n - 1) - 1;
        let h = self.times_s[k + 1] - self.times_s[k];
        let s = t - self.times_s[k];
        let mut out = [[Vector3::zeros(); 3]; 2];
        for (part, o) in out.iter_mut().enumerate() {
            for axis in 0..3 {
                let (p, v, a) = quintic_hermite(
                    s,
                    h,
                    [self.values[k][part][axis], self.values[k + 1][part][axis]],
                    [self.rates[k][part][axis], self.rates[k + 1][part][axis]],
                    [self.accelerations[k][part][axis], self.accelerations[k + 1][part][axis]],
                );
                o[0][axis] = p;
                o[1][axis] = v;
                o[2][axis] = a;
            }
        }
        let [[p, v, a], [e, ed, edd]] = out;
        let (rotation, w, alpha) = euler_xyz_rates(&e, &ed, &edd);
        MotionState {
            pose: pose(rotation, p),
            linear_velocity: v,
            angular_velocity: w,
            linear_acceleration: a,
            angular_acceleration: alpha,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::se3::{pose_error, to_euler_xyz};

    fn path() -> SplinePose {
        let t = [0.0, 1.0, 1.5, 3.0];
        let p = [
            Vector3::new(0.6, 0.0, 0.27),
            Vector3::new(0.7, 0.1, 0.30),
            Vector3::new(0.7, 0.15, 0.35),
            Vector3::new(0.6, 0.0, 0.40),
        ];
        let e = [
            Vector3::zeros(),
            Vector3::new(0.1, 0.0, 0.2),
            Vector3::new(0.1, -0.1, 0.4),
            Vector3::new(0.0, 0.0, 0.6),
        ];
        SplinePose::new(&t, &p, &e).unwrap()
    }

    #[test]
    fn passes_through_the_waypoints_and_starts_and_ends_at_rest() {
        let s = path();
        for (k, &t) in s.times_s().iter().enumerate() {
            let m = s.sample(t);
            assert!(
                (m.pose.translation.vector - s.values[k][0]).amax() < 1e-15,
                "waypoint {k}"
            );
            assert!(
                (to_euler_xyz(&m.pose.rotation) - s.values[k][1]).amax() < 1e-12,
                "waypoint {k}"
            );
        }
        for t in [0.0, 3.0, -1.0, 5.0] {
            let m = s.sample(t);
            let moving = m.linear_velocity.amax().max(m.angular_velocity.amax());
            let accelerating = m.linear_acceleration.amax().max(m.angular_acceleration.amax());
            assert!(
                moving < 1e-15 && accelerating < 1e-12,
                "t = {t}: {moving} {accelerating}"
            );
        }
    }

    #[test]
    fn velocity_and_acceleration_are_the_derivatives_and_continuous_at_the_waypoints() {
        let s = path();
        let h = 1e-6;
        for k in 1..300 {
            let t = 0.01 * k as f64;
            let (a, m, b) = (s.sample(t - h), s.sample(t), s.sample(t + h));
            // Central differences: error O(h²) ≈ 1e-10 of the derivatives here.
            let v_fd = (b.pose.translation.vector - a.pose.translation.vector) / (2.0 * h);
            assert!((v_fd - m.linear_velocity).amax() < 1e-7, "t {t}: v");
            let acc_fd = (b.linear_velocity - a.linear_velocity) / (2.0 * h);
            assert!((acc_fd - m.linear_acceleration).amax() < 1e-6, "t {t}: a");
            let w_fd = pose_error(&b.pose, &a.pose).fixed_rows::<3>(3).into_owned() / (2.0 * h);
            assert!((w_fd - m.angular_velocity).amax() < 1e-7, "t {t}: ω");
            let alpha_fd = (b.angular_velocity - a.angular_velocity) / (2.0 * h);
            assert!((alpha_fd - m.angular_acceleration).amax() < 1e-6, "t {t}: α");
        }
        // Across each interior waypoint both sides agree to the second derivative.
        for &t in &s.times_s()[1..3] {
            let (l, r) = (s.sample(t - 1e-12), s.sample(t + 1e-12));
            assert!((l.linear_velocity - r.linear_velocity).amax() < 1e-9);
            assert!((l.linear_acceleration - r.linear_acceleration).amax() < 1e-9);
            assert!((l.angular_acceleration - r.angular_acceleration).amax() < 1e-9);
        }
    }

    #[test]
    fn bad_waypoints_say_what_is_wrong() {
        let p = [Vector3::zeros(); 3];
        let e = [Vector3::zeros(); 3];
        assert!(
            SplinePose::new(&[0.0, 1.0, 1.0], &p, &e)
                .unwrap_err()
                .contains("must increase")
        );
        assert!(
            SplinePose::new(&[0.5, 1.0, 2.0], &p, &e)
                .unwrap_err()
                .contains("time 0")
        );
        assert!(SplinePose::new(&[0.0], &p[..1], &e[..1]).unwrap_err().contains("2 to"));
        assert!(
            SplinePose::new(&[0.0, f64::NAN, 2.0], &p, &e)
                .unwrap_err()
                .contains("not finite")
        );
        assert!(
            SplinePose::new(&[0.0, 1.0], &p, &e[..2])
                .unwrap_err()
                .contains("positions")
        );
    }
}
