//! Numeric position inverse kinematics: Levenberg-Marquardt on the pose error of
//! [`crate::se3::pose_error`], with the minimum-norm damped step `Δq = Jᵀ (J Jᵀ + λ I)⁻¹ e`
//! (it keeps a redundant arm close to its warm start), joint limits kept by clamping with an
//! active set, and deterministic random restarts when a start does not converge.
//!
//! The solver owns its work buffers, so repeated solves (RMPC) do not allocate; it is generic
//! over the column dimension so a 7-joint arm uses stack matrices.

use nalgebra::{DefaultAllocator, Dim, Matrix6, OMatrix, OVector, U6, Vector6, allocator::Allocator};

use crate::chain::Chain;
use crate::error::{KinematicsError, check_finite};
use crate::kinematics::JacobianFrame;
use crate::rng::SplitMix64;
use crate::se3::{Pose, pose_error};

/// Settings of the IK solver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkOptions {
    /// Position tolerance on |p_d − p| (m).
    pub tol_position_m: f64,
    /// Rotation tolerance on the angle of R_d Rᵀ (rad).
    pub tol_rotation_rad: f64,
    /// Iterations allowed for each start.
    pub max_iterations: usize,
    /// Random restarts after the warm start fails.
    pub restarts: usize,
    /// Seed of the restart generator (the same seed gives the same answer).
    pub seed: u64,
}

impl Default for IkOptions {
    fn default() -> Self {
        IkOptions {
            tol_position_m: 1e-10,
            tol_rotation_rad: 1e-10,
            max_iterations: 100,
            restarts: 20,
            seed: 0x5eed_1c0d,
        }
    }
}

/// What a successful solve reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkReport {
    /// Iterations over all starts.
    pub iterations: usize,
    /// Final |position error| (m).
    pub residual_m: f64,
    /// Final rotation error angle (rad).
    pub residual_rad: f64,
    /// Random restarts used (0 when the warm start converged).
    pub restarts: usize,
}

/// The first damping of a start is the squared error, clamped to this (Sugihara's choice of
/// λ ∝ |e|² gives quadratic convergence near the solution and caution far from it).
const LAMBDA_START_MAX: f64 = 1e-2;
const LAMBDA_MIN: f64 = 1e-12;
const LAMBDA_MAX: f64 = 1e4;
/// A joint within this of a limit counts as resting on it.
const AT_LIMIT: f64 = 1e-12;

/// Reusable IK solver for chains with `C` joints (`Const<7>` for the humanoid, `Dyn` otherwise).
#[derive(Debug, Clone)]
pub struct IkSolver<C: Dim>
where
    DefaultAllocator: Allocator<U6, C> + Allocator<C>,
{
    j: OMatrix<f64, U6, C>,
    j_try: OMatrix<f64, U6, C>,
    q: OVector<f64, C>,
    q_try: OVector<f64, C>,
    free: OVector<f64, C>,
}

struct Attempt {
    converged: bool,
    iterations: usize,
    residual_m: f64,
    residual_rad: f64,
}

impl<C: Dim> IkSolver<C>
where
    DefaultAllocator: Allocator<U6, C> + Allocator<C>,
{
    /// A solver for chains of `dof` joints (`Const::<N>` or `Dyn(n)`); [`IkSolver::solve`]
    /// rejects a chain of any other joint count.
    pub fn new(dof: C) -> Self {
        IkSolver {
            j: OMatrix::zeros_generic(U6, dof),
            j_try: OMatrix::zeros_generic(U6, dof),
            q: OVector::zeros_generic(dof, nalgebra::U1),
            q_try: OVector::zeros_generic(dof, nalgebra::U1),
            free: OVector::zeros_generic(dof, nalgebra::U1),
        }
    }

    /// The base-frame Jacobian at the configuration of the last successful solve.
    pub fn jacobian(&self) -> &OMatrix<f64, U6, C> {
        &self.j
    }

    /// Solves `fk(q) = target` from the warm start `q0`, writing the answer into `q_out`.
    /// `q0` must lie within the joint limits. When no start converges, the error carries the best
    /// start's residual and `q_out` holds its answer (within the limits), for a caller that can
    /// use a near miss (the position-level controller: its health checks judge the miss).
    pub fn solve(
        &mut self,
        chain: &Chain,
        target: &Pose,
        q0: &[f64],
        opts: &IkOptions,
        q_out: &mut [f64],
    ) -> Result<IkReport, KinematicsError> {
        let n = chain.dof();
        if self.q.len() != n {
            return Err(KinematicsError::WrongLength {
                what: "IK solver size",
                expected: n,
                got: self.q.len(),
            });
        }
        if q_out.len() != n {
            return Err(KinematicsError::WrongLength {
                what: "IK output",
                expected: n,
                got: q_out.len(),
            });
        }
        let target_values: [f64; 12] = {
            let r = target.rotation.matrix();
            let t = target.translation.vector;
            [r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8], t.x, t.y, t.z]
        };
        check_finite("target pose", &target_values)?;
        if !(opts.tol_position_m > 0.0 && opts.tol_rotation_rad > 0.0) {
            return Err(KinematicsError::InvalidArgument {
                what: "tol",
                problem: "tolerances must be positive",
            });
        }
        if opts.max_iterations == 0 {
            return Err(KinematicsError::InvalidArgument {
                what: "max_iters",
                problem: "must be at least 1",
            });
        }
        chain.check_within_limits("q0", q0, 1e-9)?;

        let mut rng = SplitMix64::new(opts.seed);
        let mut total = 0;
        let mut best: Option<(f64, f64, f64)> = None; // (cost, m, rad)
        for start in 0..=opts.restarts {
            #[allow(clippy::needless_range_loop)] // i indexes the limits, q0 and the state alike
            for i in 0..n {
                let (lo, hi) = (chain.lower()[i], chain.upper()[i]);
                self.q[i] = if start == 0 {
                    q0[i].clamp(lo, hi)
                } else {
                    rng.range(
                        if lo.is_finite() { lo } else { -std::f64::consts::PI },
                        if hi.is_finite() { hi } else { std::f64::consts::PI },
                    )
                };
            }
            let a = self.attempt(chain, target, opts);
            total += a.iterations;
            if a.converged {
                q_out.copy_from_slice(self.q.as_slice());
                return Ok(IkReport {
                    iterations: total,
                    residual_m: a.residual_m,
                    residual_rad: a.residual_rad,
                    restarts: start,
                });
            }
            let cost = a.residual_m.powi(2) + a.residual_rad.powi(2);
            if best.is_none_or(|(c, _, _)| cost < c) {
                best = Some((cost, a.residual_m, a.residual_rad));
                q_out.copy_from_slice(self.q.as_slice());
            }
        }
        let (_, residual_m, residual_rad) = best.unwrap_or((f64::INFINITY, f64::INFINITY, f64::INFINITY));
        Err(KinematicsError::IkNotConverged {
            iterations: total,
            residual_m,
            residual_rad,
            tol_m: opts.tol_position_m,
            tol_rad: opts.tol_rotation_rad,
        })
    }

    fn attempt(&mut self, chain: &Chain, target: &Pose, opts: &IkOptions) -> Attempt {
        let n = chain.dof();
        let (lower, upper) = (chain.lower(), chain.upper());
        // q was checked finite and of the right length, so the Jacobian cannot fail.
        let Ok(tool) = chain.jacobian_into(self.q.as_slice(), JacobianFrame::Base, &mut self.j) else {
            return Attempt {
                converged: false,
                iterations: 0,
                residual_m: f64::INFINITY,
                residual_rad: f64::INFINITY,
            };
        };
        let mut e = pose_error(target, &tool);
        let mut cost = e.norm_squared();
        let mut lambda = cost.clamp(LAMBDA_MIN, LAMBDA_START_MAX);
        let norms = |e: &Vector6<f64>| (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm());
        for it in 0..opts.max_iterations {
            let (em, er) = norms(&e);
            if em <= opts.tol_position_m && er <= opts.tol_rotation_rad {
                return Attempt {
                    converged: true,
                    iterations: it,
                    residual_m: em,
                    residual_rad: er,
                };
            }
            // Active set: a joint resting on a limit that the step pushes further out is frozen
            // and the step recomputed without it.
            self.free.fill(1.0);
            let mut dq_ok = false;
            for _ in 0..=n {
                let Some(y) = damped_solve(&self.j, &self.free, lambda, &e) else {
                    break;
                };
                let mut changed = false;
                for i in 0..n {
                    if self.free[i] == 0.0 {
                        self.q_try[i] = self.q[i];
                        continue;
                    }
                    let dqi = self.j.column(i).dot(&y);
                    let qi = self.q[i];
                    if (qi - lower[i] <= AT_LIMIT && dqi < 0.0) || (upper[i] - qi <= AT_LIMIT && dqi > 0.0) {
                        self.free[i] = 0.0;
                        changed = true;
                    }
                    self.q_try[i] = (qi + dqi).clamp(lower[i], upper[i]);
                }
                if !changed {
                    dq_ok = true;
                    break;
                }
            }
            if !dq_ok {
                lambda *= 10.0;
                if lambda > LAMBDA_MAX {
                    break;
                }
                continue;
            }
            let Ok(tool_try) = chain.jacobian_into(self.q_try.as_slice(), JacobianFrame::Base, &mut self.j_try) else {
                break;
            };
            let e_try = pose_error(target, &tool_try);
            let cost_try = e_try.norm_squared();
            if cost_try < cost {
                std::mem::swap(&mut self.q, &mut self.q_try);
                std::mem::swap(&mut self.j, &mut self.j_try);
                e = e_try;
                cost = cost_try;
                lambda = (lambda * 0.1).max(LAMBDA_MIN);
            } else {
                lambda *= 10.0;
                if lambda > LAMBDA_MAX {
                    // No descent direction left: a local minimum (unreachable, or stuck at limits).
                    let (em, er) = norms(&e);
                    return Attempt {
                        converged: false,
                        iterations: it + 1,
                        residual_m: em,
                        residual_rad: er,
                    };
                }
            }
        }
        let (em, er) = norms(&e);
        let converged = em <= opts.tol_position_m && er <= opts.tol_rotation_rad;
        Attempt {
            converged,
            iterations: opts.max_iterations,
            residual_m: em,
            residual_rad: er,
        }
    }
}

/// `y = (J F Jᵀ + λ I)⁻¹ e` with F = diag(free); `None` if the system is not positive definite.
fn damped_solve<C: Dim>(
    j: &OMatrix<f64, U6, C>,
    free: &OVector<f64, C>,
    lambda: f64,
    e: &Vector6<f64>,
) -> Option<Vector6<f64>>
where
    DefaultAllocator: Allocator<U6, C> + Allocator<C>,
{
    let mut a = Matrix6::identity() * lambda;
    for (i, col) in j.column_iter().enumerate() {
        if free[i] != 0.0 {
            a.syger(1.0, &col, &col, 1.0);
        }
    }
    a.cholesky().map(|c| c.solve(e))
}
