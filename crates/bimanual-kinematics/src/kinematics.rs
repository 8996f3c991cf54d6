//! Forward kinematics, geometric Jacobians and their time derivatives of a [`Chain`].
//!
//! Jacobians are 6 x n, linear rows over angular rows, with the reference point at the tool
//! origin. `JacobianFrame::Base` expresses both in the chain's base frame (Pinocchio's
//! LOCAL_WORLD_ALIGNED when the base is the world); `JacobianFrame::Body` in the tool frame
//! (Pinocchio's LOCAL). The output matrices are generic over storage, so the same code fills a
//! stack `SMatrix<f64, 6, 7>`, a heap matrix or a strided view into a NumPy buffer.

use nalgebra::{Dim, Matrix, Matrix3, OMatrix, Rotation3, StorageMut, U6, Vector3, Vector6};

use crate::chain::Chain;
use crate::error::{KinematicsError, check_finite_slice};
use crate::se3::{Pose, pose};

/// Which frame a Jacobian's rows are expressed in; the reference point is the tool origin.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum JacobianFrame {
    /// Rows in the chain's base frame (Pinocchio's LOCAL_WORLD_ALIGNED when the base is the
    /// world); the default.
    #[default]
    Base,
    /// Rows in the tool frame (Pinocchio's LOCAL).
    Body,
}

/// `r ← r · Rz(θ)` given sin θ and cos θ: only the first two columns change.
#[inline(always)]
fn rotate_about_local_z(r: &mut Matrix3<f64>, s: f64, c: f64) {
    for k in 0..3 {
        let x = r[(k, 0)];
        let y = r[(k, 1)];
        r[(k, 0)] = c * x + s * y;
        r[(k, 1)] = c * y - s * x;
    }
}

impl Chain {
    /// Checks a joint vector: right length, finite entries.
    #[inline]
    pub fn check_q(&self, what: &'static str, q: &[f64]) -> Result<(), KinematicsError> {
        check_finite_slice(what, q, self.dof())
    }

    /// Checks that `q` is within the joint limits (with `slack` rad of tolerance).
    pub fn check_within_limits(&self, what: &'static str, q: &[f64], slack: f64) -> Result<(), KinematicsError> {
        self.check_q(what, q)?;
        for (i, &v) in q.iter().enumerate() {
            if v < self.lower[i] - slack || v > self.upper[i] + slack {
                return Err(KinematicsError::OutsideLimits {
                    what,
                    joint: self.joints[i].name.clone(),
                    value: v,
                    lower: self.lower[i],
                    upper: self.upper[i],
                });
            }
        }
        Ok(())
    }

    /// The forward pass: calls `axis(i, R, p)` with the rotation and origin of joint i's axis
    /// frame (after its rotation, z = joint axis) in the base frame, and returns the tool pose.
    /// `q` must have been checked.
    #[inline(always)]
    pub(crate) fn forward<F: FnMut(usize, &Matrix3<f64>, &Vector3<f64>)>(&self, q: &[f64], mut axis: F) -> Pose {
        let f0 = &self.fused[0];
        let mut r = *f0.rotation.matrix();
        let mut p = f0.translation.vector;
        for (i, (&qi, f)) in q.iter().zip(&self.fused[1..]).enumerate() {
            let (s, c) = qi.sin_cos();
            rotate_about_local_z(&mut r, s, c);
            axis(i, &r, &p);
            p += r * f.translation.vector;
            r *= f.rotation.matrix();
        }
        pose(Rotation3::from_matrix_unchecked(r), p)
    }

    /// Pose of the tool frame in the base frame, `base_from_tool`.
    #[inline]
    pub fn fk(&self, q: &[f64]) -> Result<Pose, KinematicsError> {
        self.check_q("q", q)?;
        Ok(self.forward(q, |_, _, _| {}))
    }

    /// Poses of the n link frames in the base frame (`base_from_link_i`, i = 1..n) written into
    /// `out`; returns the tool pose.
    pub fn frames_into(&self, q: &[f64], out: &mut [Pose]) -> Result<Pose, KinematicsError> {
        self.check_q("q", q)?;
        if out.len() != self.dof() {
            return Err(KinematicsError::WrongLength {
                what: "frames output",
                expected: self.dof(),
                got: out.len(),
            });
        }
        Ok(self.forward(q, |i, r, p| {
            out[i] = pose(Rotation3::from_matrix_unchecked(*r), *p) * self.axis_from_link[i];
        }))
    }

    /// Pose in the base frame of a named fixed frame (sensor, hand, ...) of this chain.
    pub fn fixed_frame_pose(&self, name: &str, q: &[f64]) -> Result<Option<Pose>, KinematicsError> {
        let Some((on, link_from_frame)) = self.frame_on_link(name) else {
            return Ok(None);
        };
        self.check_q("q", q)?;
        if on == 0 {
            return Ok(Some(link_from_frame));
        }
        let mut link = Pose::identity();
        self.forward(q, |i, r, p| {
            if i + 1 == on {
                link = pose(Rotation3::from_matrix_unchecked(*r), *p) * self.axis_from_link[i];
            }
        });
        Ok(Some(link * link_from_frame))
    }

    /// Geometric Jacobian of a named fixed frame of this chain (base axes, reference point at
    /// the frame's origin) written into `j` (6 x n: columns of joints beyond the frame's link are
    /// zero); returns the frame's pose, or None if the chain has no such frame.
    pub fn frame_jacobian_into<C: Dim, S: StorageMut<f64, U6, C>>(
        &self,
        name: &str,
        q: &[f64],
        j: &mut Matrix<f64, U6, C, S>,
    ) -> Result<Option<Pose>, KinematicsError> {
        self.check_cols("Jacobian output columns", j.ncols())?;
        let Some(at) = self.fixed_frame_pose(name, q)? else {
            return Ok(None);
        };
        let link = self.frame_on_link(name).map_or(0, |(link, _)| link);
        j.fill(0.0);
        self.forward(q, |i, r, p| {
            if i < link {
                j.fixed_view_mut::<3, 1>(0, i).copy_from(p);
                j.fixed_view_mut::<3, 1>(3, i).copy_from(&r.column(2));
            }
        });
        let pe = at.translation.vector;
        for i in 0..link {
            let z: Vector3<f64> = j.fixed_view::<3, 1>(3, i).into_owned();
            let lever = pe - j.fixed_view::<3, 1>(0, i);
            j.fixed_view_mut::<3, 1>(0, i).copy_from(&z.cross(&lever));
        }
        Ok(Some(at))
    }

    fn check_cols(&self, what: &'static str, ncols: usize) -> Result<(), KinematicsError> {
        if ncols != self.dof() {
            return Err(KinematicsError::WrongLength {
                what,
                expected: self.dof(),
                got: ncols,
            });
        }
        Ok(())
    }

    /// Geometric Jacobian at `q` written into `j` (6 x n); returns the tool pose.
    #[inline]
    pub fn jacobian_into<C: Dim, S: StorageMut<f64, U6, C>>(
        &self,
        q: &[f64],
        frame: JacobianFrame,
        j: &mut Matrix<f64, U6, C, S>,
    ) -> Result<Pose, KinematicsError> {
        self.check_q("q", q)?;
        self.check_cols("Jacobian output columns", j.ncols())?;
        // Angular rows take the axes; linear rows hold the axis origins until the tool is known.
        let tool = self.forward(q, |i, r, p| axis_into(j, i, r, p));
        finish_jacobian(j, &tool, frame);
        Ok(tool)
    }

    /// The Jacobian at `q` written into `j`, as [`Chain::jacobian_into`], and the bias
    /// acceleration `J̇ q̇` at (`q`, `qd`), as [`Chain::bias_acceleration`], from one forward
    /// pass: bit for bit what the two calls give, for half the trigonometry. Returns the bias
    /// (base frame, tool origin) and the tool pose.
    pub fn jacobian_and_bias_into<C: Dim, S: StorageMut<f64, U6, C>>(
        &self,
        q: &[f64],
        qd: &[f64],
        frame: JacobianFrame,
        j: &mut Matrix<f64, U6, C, S>,
    ) -> Result<(Vector6<f64>, Pose), KinematicsError> {
        self.check_q("q", q)?;
        check_finite_slice("qd", qd, self.dof())?;
        self.check_cols("Jacobian output columns", j.ncols())?;
        let mut bias = BiasSweep::default();
        let tool = self.forward(q, |i, r, p| {
            axis_into(j, i, r, p);
            bias.add(&r.column(2).into_owned(), p, qd[i]);
        });
        finish_jacobian(j, &tool, frame);
        Ok((bias.finish(&tool.translation.vector), tool))
    }

    /// The Jacobian and its exact time derivative along `qd`, written into `j` and `jd`;
    /// returns the tool pose. For `Body`, `jd` is d/dt of the body Jacobian.
    pub fn jacobian_dot_into<C: Dim, S: StorageMut<f64, U6, C>, S2: StorageMut<f64, U6, C>>(
        &self,
        q: &[f64],
        qd: &[f64],
        frame: JacobianFrame,
        j: &mut Matrix<f64, U6, C, S>,
        jd: &mut Matrix<f64, U6, C, S2>,
    ) -> Result<Pose, KinematicsError> {
        self.check_q("q", q)?;
        check_finite_slice("qd", qd, self.dof())?;
        self.check_cols("Jacobian output columns", j.ncols())?;
        self.check_cols("Jacobian-derivative output columns", jd.ncols())?;
        let tool = self.forward(q, |i, r, p| {
            jd.fixed_view_mut::<3, 1>(0, i).copy_from(p);
            j.fixed_view_mut::<3, 1>(3, i).copy_from(&r.column(2));
        });
        let pe = tool.translation.vector;
        let mut ve = Vector3::zeros();
        for (i, &rate) in qd.iter().enumerate() {
            let z: Vector3<f64> = j.fixed_view::<3, 1>(3, i).into_owned();
            let lin = z.cross(&(pe - jd.fixed_view::<3, 1>(0, i)));
            ve += lin * rate;
            j.fixed_view_mut::<3, 1>(0, i).copy_from(&lin);
        }
        // Sweep outwards with the angular velocity w of the link carrying axis i and the
        // velocity of axis i's origin: both points p_{i-1}, p_i ride on that link.
        let mut w = Vector3::zeros();
        let mut p_prev = Vector3::zeros();
        let mut pdot = Vector3::zeros();
        for (i, &rate) in qd.iter().enumerate() {
            let z: Vector3<f64> = j.fixed_view::<3, 1>(3, i).into_owned();
            let p: Vector3<f64> = jd.fixed_view::<3, 1>(0, i).into_owned();
            pdot += w.cross(&(p - p_prev));
            let zdot = w.cross(&z);
            jd.fixed_view_mut::<3, 1>(0, i)
                .copy_from(&(zdot.cross(&(pe - p)) + z.cross(&(ve - pdot))));
            jd.fixed_view_mut::<3, 1>(3, i).copy_from(&zdot);
            w += z * rate;
            p_prev = p;
        }
        if frame == JacobianFrame::Body {
            // d/dt (Rᵀ J) = Rᵀ (J̇ − [ω]× J), blockwise, with ω = w the tool's angular velocity.
            for i in 0..self.dof() {
                for block in [0, 3] {
                    let x: Vector3<f64> = j.fixed_view::<3, 1>(block, i).into_owned();
                    let xd = jd.fixed_view::<3, 1>(block, i) - w.cross(&x);
                    jd.fixed_view_mut::<3, 1>(block, i).copy_from(&xd);
                }
            }
            let rt = tool.rotation.matrix().transpose();
            rotate_columns(j, &rt);
            rotate_columns(jd, &rt);
        }
        Ok(tool)
    }

    /// The bias acceleration `J̇ q̇` (base frame, tool origin): the tool's classical linear
    /// acceleration over its angular acceleration when q̈ = 0. One pass, no storage (the sums
    /// are `BiasSweep`'s).
    pub fn bias_acceleration(&self, q: &[f64], qd: &[f64]) -> Result<(Vector6<f64>, Pose), KinematicsError> {
        self.check_q("q", q)?;
        check_finite_slice("qd", qd, self.dof())?;
        let mut bias = BiasSweep::default();
        let tool = self.forward(q, |i, r, p| bias.add(&r.column(2).into_owned(), p, qd[i]));
        Ok((bias.finish(&tool.translation.vector), tool))
    }

    /// The twist `J q̇` of the tool (base frame, tool origin) and the tool pose.
    pub fn tool_twist(&self, q: &[f64], qd: &[f64]) -> Result<(Vector6<f64>, Pose), KinematicsError> {
        self.check_q("q", q)?;
        check_finite_slice("qd", qd, self.dof())?;
        let (mut w, mut s) = (Vector3::zeros(), Vector3::zeros());
        let tool = self.forward(q, |i, r, p| {
            let zq = r.column(2) * qd[i];
            s += zq.cross(p);
            w += zq;
        });
        let v = w.cross(&tool.translation.vector) - s;
        Ok((Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z), tool))
    }

    /// Heap-allocated Jacobian, for callers that do not care about allocation.
    pub fn jacobian(
        &self,
        q: &[f64],
        frame: JacobianFrame,
    ) -> Result<OMatrix<f64, U6, nalgebra::Dyn>, KinematicsError> {
        let mut j = OMatrix::<f64, U6, nalgebra::Dyn>::zeros(self.dof());
        self.jacobian_into(q, frame, &mut j)?;
        Ok(j)
    }

    /// Singular values of the base-frame Jacobian, largest first.
    pub fn singular_values(&self, q: &[f64]) -> Result<Vec<f64>, KinematicsError> {
        let j = self.jacobian(q, JacobianFrame::Base)?;
        let mut sv: Vec<f64> = j.svd(false, false).singular_values.iter().copied().collect();
        sv.sort_by(|a, b| b.total_cmp(a));
        Ok(sv)
    }

    /// Yoshikawa's manipulability `sqrt(det(J Jᵀ))` of the base-frame Jacobian (units mixed:
    /// m³·rad³ per rad⁶ of joint motion for a 6-row task).
    pub fn manipulability(&self, q: &[f64]) -> Result<f64, KinematicsError> {
        let j = self.jacobian(q, JacobianFrame::Base)?;
        Ok((j.clone() * j.transpose()).determinant().max(0.0).sqrt())
    }
}

/// Column `i` of a Jacobian in the making: the axis origin `p` in the linear rows (until the
/// tool is known), the axis direction in the angular rows.
#[inline(always)]
fn axis_into<C: Dim, S: StorageMut<f64, U6, C>>(
    j: &mut Matrix<f64, U6, C, S>,
    i: usize,
    r: &Matrix3<f64>,
    p: &Vector3<f64>,
) {
    j.fixed_view_mut::<3, 1>(0, i).copy_from(p);
    j.fixed_view_mut::<3, 1>(3, i).copy_from(&r.column(2));
}

/// Turns the axis origins in the linear rows into `z × (pₑ − p)`, then rotates into `frame`.
#[inline(always)]
fn finish_jacobian<C: Dim, S: StorageMut<f64, U6, C>>(
    j: &mut Matrix<f64, U6, C, S>,
    tool: &Pose,
    frame: JacobianFrame,
) {
    let pe = tool.translation.vector;
    for i in 0..j.ncols() {
        let z: Vector3<f64> = j.fixed_view::<3, 1>(3, i).into_owned();
        let lever = pe - j.fixed_view::<3, 1>(0, i);
        j.fixed_view_mut::<3, 1>(0, i).copy_from(&z.cross(&lever));
    }
    if frame == JacobianFrame::Body {
        rotate_columns(j, &tool.rotation.matrix().transpose());
    }
}

/// The bias acceleration's sums, one joint at a time outwards. With W = Σ q̇ᵢ zᵢ,
/// S = Σ q̇ᵢ zᵢ × pᵢ, A = Σ q̇ᵢ żᵢ, B = Σ q̇ᵢ żᵢ × pᵢ and D = Σ q̇ᵢ zᵢ × ṗᵢ:
/// J̇q̇ = [A × pₑ − B + W × vₑ − D ; A],  vₑ = W × pₑ − S.
#[derive(Default)]
struct BiasSweep {
    w: Vector3<f64>,
    s: Vector3<f64>,
    a: Vector3<f64>,
    b: Vector3<f64>,
    d: Vector3<f64>,
    p_prev: Vector3<f64>,
    pdot: Vector3<f64>,
}

impl BiasSweep {
    /// The next joint: axis `z` through `p` (base frame), turning at `rate`.
    #[inline(always)]
    fn add(&mut self, z: &Vector3<f64>, p: &Vector3<f64>, rate: f64) {
        self.pdot += self.w.cross(&(p - self.p_prev));
        let zdot = self.w.cross(z);
        let zq = z * rate;
        let zdq = zdot * rate;
        self.a += zdq;
        self.b += zdq.cross(p);
        self.d += zq.cross(&self.pdot);
        self.s += zq.cross(p);
        self.w += zq;
        self.p_prev = *p;
    }

    /// `J̇ q̇` with the tool origin at `pe`.
    #[inline(always)]
    fn finish(&self, pe: &Vector3<f64>) -> Vector6<f64> {
        let ve = self.w.cross(pe) - self.s;
        let lin = self.a.cross(pe) - self.b + self.w.cross(&ve) - self.d;
        let a = self.a;
        Vector6::new(lin.x, lin.y, lin.z, a.x, a.y, a.z)
    }
}

/// Rotates both 3-row blocks of every column by `r`.
#[inline]
fn rotate_columns<C: Dim, S: StorageMut<f64, U6, C>>(j: &mut Matrix<f64, U6, C, S>, r: &Matrix3<f64>) {
    for i in 0..j.ncols() {
        for block in [0, 3] {
            let x = r * j.fixed_view::<3, 1>(block, i);
            j.fixed_view_mut::<3, 1>(block, i).copy_from(&x);
        }
    }
}
