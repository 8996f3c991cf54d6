//! Inverse dynamics of a chain (recursive Newton–Euler) from the links' mass properties:
//! the joint torques that produce q̈ at (q, q̇) under gravity, with an optional wrench the tool
//! exerts on its environment. Used for the feed-forward of the physics co-simulation.

use nalgebra::{Vector3, Vector6};

use crate::chain::Chain;
use crate::error::{KinematicsError, check_finite_slice};
use crate::mechanics::BodyMotion;
use crate::se3::Pose;

/// Reusable buffers of [`Chain::inverse_dynamics`], so the control loop does not allocate.
#[derive(Debug, Clone)]
pub struct DynamicsWork {
    p: Vec<Vector3<f64>>,
    z: Vec<Vector3<f64>>,
    c: Vec<Vector3<f64>>,
    force: Vec<Vector3<f64>>,
    moment: Vec<Vector3<f64>>,
    zeros: Vec<f64>,
}

impl DynamicsWork {
    /// Buffers for a chain of `dof` joints.
    pub fn new(dof: usize) -> Self {
        let v = vec![Vector3::zeros(); dof];
        DynamicsWork {
            p: v.clone(),
            z: v.clone(),
            c: v.clone(),
            force: v.clone(),
            moment: v,
            zeros: vec![0.0; dof],
        }
    }
}

impl Chain {
    /// Joint torques τ (N·m) with `τ = M(q) q̈ + C(q, q̇) q̇ + g(q) + Jᵀ w`, written into `tau`.
    ///
    /// `gravity` is the gravitational acceleration in the base frame (e.g. (0, 0, −9.81) m/s²);
    /// `tool_wrench` is `[f; m]` (N, N·m) that the tool exerts on its environment at the tool
    /// origin, base axes. The base is fixed.
    #[allow(clippy::too_many_arguments)]
    pub fn inverse_dynamics(
        &self,
        q: &[f64],
        qd: &[f64],
        qdd: &[f64],
        gravity: &Vector3<f64>,
        tool_wrench: Option<&Vector6<f64>>,
        work: &mut DynamicsWork,
        tau: &mut [f64],
    ) -> Result<(), KinematicsError> {
        let (tool, _) = self.outward_pass(q, qd, qdd, gravity, work)?;
        self.inward_pass(&tool, tool_wrench, work, tau)
    }

    /// The outward half of [`Self::inverse_dynamics`]: each link's inertial force and moment
    /// into `work`, and the tool's pose and motion (the acceleration of its origin, its angular
    /// velocity and acceleration; base frame), which the feed-forward needs before it can say
    /// what wrench the tool carries.
    pub(crate) fn outward_pass(
        &self,
        q: &[f64],
        qd: &[f64],
        qdd: &[f64],
        gravity: &Vector3<f64>,
        work: &mut DynamicsWork,
    ) -> Result<(Pose, BodyMotion), KinematicsError> {
        let n = self.dof();
        self.check_q("q", q)?;
        check_finite_slice("qd", qd, n)?;
        check_finite_slice("qdd", qdd, n)?;
        if work.p.len() != n {
            return Err(KinematicsError::WrongLength {
                what: "inverse dynamics buffers",
                expected: n,
                got: work.p.len(),
            });
        }
        // Outward: angular velocity w and acceleration al of the link being visited, and the
        // linear acceleration a_p of its axis origin; the base "accelerates" at −g so that
        // gravity enters every link's inertial force.
        let (mut w, mut al, mut a_p, mut p_prev) = (Vector3::zeros(), Vector3::zeros(), -gravity, Vector3::zeros());
        let mut first = true;
        let tool = self.forward(q, |i, r, p| {
            let z: Vector3<f64> = r.column(2).into_owned();
            if !first {
                // p lies on the previous link: carry a_p across it.
                let d = p - p_prev;
                a_p += al.cross(&d) + w.cross(&w.cross(&d));
            }
            first = false;
            let w_prev = w;
            w += z * qd[i];
            al += z * qdd[i] + w_prev.cross(&(z * qd[i]));
            // Link i's centre of mass in the base frame, and its moment I·α + ω × I·ω taken in
            // the axis frame (where I is constant) and rotated back.
            let inertial = &self.axis_inertials[i];
            let d = r * inertial.com_m;
            let c = p + d;
            let a_c = a_p + al.cross(&d) + w.cross(&w.cross(&d));
            let (w_axis, al_axis) = (r.tr_mul(&w), r.tr_mul(&al));
            let inertia = &inertial.inertia_kg_m2;
            work.p[i] = *p;
            work.z[i] = z;
            work.c[i] = c;
            work.force[i] = a_c * inertial.mass_kg;
            work.moment[i] = r * (inertia * al_axis + w_axis.cross(&(inertia * w_axis)));
            p_prev = *p;
        });
        // The tool lies on the last link; adding g back undoes the base's fictitious −g.
        let d = tool.translation.vector - p_prev;
        let a_tool = a_p + al.cross(&d) + w.cross(&w.cross(&d)) + gravity;
        Ok((
            tool,
            BodyMotion {
                a: a_tool,
                w,
                alpha: al,
            },
        ))
    }

    /// The inward half of [`Self::inverse_dynamics`], after [`Self::outward_pass`] filled
    /// `work` and returned `tool`: the force and moment accumulated about each axis origin.
    pub(crate) fn inward_pass(
        &self,
        tool: &Pose,
        tool_wrench: Option<&Vector6<f64>>,
        work: &DynamicsWork,
        tau: &mut [f64],
    ) -> Result<(), KinematicsError> {
        let n = self.dof();
        if tau.len() != n || work.p.len() != n {
            return Err(KinematicsError::WrongLength {
                what: "inverse dynamics buffers",
                expected: n,
                got: tau.len().min(work.p.len()),
            });
        }
        let (mut f, mut m) = match tool_wrench {
            Some(wr) => {
                let f = Vector3::new(wr[0], wr[1], wr[2]);
                let m = Vector3::new(wr[3], wr[4], wr[5]);
                (f, m)
            }
            None => (Vector3::zeros(), Vector3::zeros()),
        };
        let mut at = tool.translation.vector; // point the running moment m is taken about
        for i in (0..n).rev() {
            let p = work.p[i];
            m += (at - p).cross(&f);
            f += work.force[i];
            m += work.moment[i] + (work.c[i] - p).cross(&work.force[i]);
            at = p;
            tau[i] = work.z[i].dot(&m);
        }
        Ok(())
    }

    /// Gravity torques g(q) (N·m) for `gravity` in the base frame.
    pub fn gravity_torques(
        &self,
        q: &[f64],
        gravity: &Vector3<f64>,
        work: &mut DynamicsWork,
        tau: &mut [f64],
    ) -> Result<(), KinematicsError> {
        let zeros = std::mem::take(&mut work.zeros);
        let out = self.inverse_dynamics(q, &zeros, &zeros, gravity, None, work, tau);
        work.zeros = zeros;
        out
    }
}
