//! `bimanual.Arm`: one serial chain, with NumPy in and out.

use std::sync::Arc;

use bimanual_kinematics::chain::{DhConvention, DhRow, JointSpec};
use bimanual_kinematics::{Chain, IkOptions, IkSolver, JacobianFrame, Pose, batch};
use nalgebra::Dyn;
use numpy::{PyArray1, PyArray2, PyArrayDyn, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyAny;

use crate::convert::{self, array1, fill, jacobian_view, new_array, pose_array, write_pose};
use crate::errors::{self, Kind, error};

/// Configurations processed per thread between checks for Ctrl-C in batch calls.
const BATCH_CHUNK: usize = 8192;

/// Upper bounds of the IK settings: one call does at most this many iterations in all
/// (about 2 s for a 7-joint arm), so no setting can hang the caller.
pub const IK_MAX_ITERATIONS: usize = 10_000;
pub const IK_MAX_RESTARTS: usize = 1_000;
pub const IK_MAX_TOTAL_ITERATIONS: usize = 1_000_000;

/// A serial arm: revolute joints from a base frame to a tool frame.
///
/// Poses are 4x4 homogeneous transforms in metres, expressed in the arm's base frame
/// (`base_frame`, the torso for the humanoid). Joint values are radians. Jacobians are 6 x n,
/// linear rows (m/s per rad/s) over angular rows (rad/s per rad/s), with the reference point at
/// the tool origin.
#[pyclass(frozen, module = "bimanual", name = "Arm")]
pub struct PyArm {
    pub chain: Arc<Chain>,
    pub name: Option<String>,
}

fn parse_frame(frame: Option<&Bound<'_, PyAny>>) -> PyResult<JacobianFrame> {
    let Some(text) = convert::opt(frame, |f| convert::text(f, "frame"))? else {
        return Ok(JacobianFrame::Base);
    };
    match text.as_str() {
        "base" => Ok(JacobianFrame::Base),
        "body" | "tool" => Ok(JacobianFrame::Body),
        other => Err(error(
            Kind::Argument,
            format!("frame: expected \"base\" or \"body\" (also \"tool\"), got {other:?}"),
        )),
    }
}

/// The IK settings of `ik`/`ik_result`, checked and bounded.
struct IkArgs<'a, 'py> {
    tol: Option<&'a Bound<'py, PyAny>>,
    rot_tol: Option<&'a Bound<'py, PyAny>>,
    max_iters: Option<&'a Bound<'py, PyAny>>,
    restarts: Option<&'a Bound<'py, PyAny>>,
    seed: Option<&'a Bound<'py, PyAny>>,
}

impl IkArgs<'_, '_> {
    fn options(&self) -> PyResult<IkOptions> {
        let d = IkOptions::default();
        let tol = convert::opt(self.tol, |v| convert::positive(v, "tol", " m"))?.unwrap_or(d.tol_position_m);
        let rot_tol = convert::opt(self.rot_tol, |v| convert::positive(v, "rot_tol", " rad"))?.unwrap_or(tol);
        let max_iterations = convert::opt(self.max_iters, |v| convert::count(v, "max_iters", 1, IK_MAX_ITERATIONS))?
            .unwrap_or(d.max_iterations);
        let restarts =
            convert::opt(self.restarts, |v| convert::count(v, "restarts", 0, IK_MAX_RESTARTS))?.unwrap_or(d.restarts);
        let seed = convert::opt(self.seed, |v| convert::seed(v, "seed"))?.unwrap_or(d.seed);
        if (restarts + 1) * max_iterations > IK_MAX_TOTAL_ITERATIONS {
            return Err(error(
                Kind::Argument,
                format!(
                    "max_iters × (restarts + 1) = {} exceeds {IK_MAX_TOTAL_ITERATIONS} iterations per call",
                    (restarts + 1) * max_iterations
                ),
            ));
        }
        Ok(IkOptions {
            tol_position_m: tol,
            tol_rotation_rad: rot_tol,
            max_iterations,
            restarts,
            seed,
        })
    }
}

impl PyArm {
    /// The error for a frame name the arm does not have, listing the ones it has.
    fn no_frame(&self, name: &str) -> PyErr {
        let names: Vec<&str> = self.chain.frame_names().collect();
        error(
            Kind::Argument,
            format!("name: arm has no frame {name:?}; it has {}", names.join(", ")),
        )
    }

    pub fn new(chain: Chain, name: Option<String>) -> Self {
        PyArm {
            chain: Arc::new(chain),
            name,
        }
    }

    fn context(&self) -> String {
        match &self.name {
            Some(n) => format!("arm '{n}'"),
            None => String::new(),
        }
    }

    fn q(&self, obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<f64>> {
        convert::vector(obj, name, " (joint angles, rad)", self.chain.dof())
    }

    fn kin(&self, e: bimanual_kinematics::KinematicsError) -> PyErr {
        errors::kinematics(e, &self.context())
    }

    fn solve_ik(
        &self,
        py: Python<'_>,
        pose: &Bound<'_, PyAny>,
        q0: &Bound<'_, PyAny>,
        args: IkArgs<'_, '_>,
    ) -> PyResult<(Vec<f64>, bimanual_kinematics::IkReport)> {
        let target = convert::pose(pose, "pose")?;
        let q0 = self.q(q0, "q0")?;
        let opts = args.options()?;
        let mut q = vec![0.0; self.chain.dof()];
        let mut solver = IkSolver::new(Dyn(self.chain.dof()));
        // Restarts can take a while: let other Python threads run meanwhile.
        let report = py
            .detach(|| solver.solve(&self.chain, &target, &q0, &opts, &mut q))
            .map_err(|e| self.kin(e))?;
        Ok((q, report))
    }
}

/// Result of :meth:`Arm.ik_result`.
#[pyclass(frozen, module = "bimanual", name = "IkResult", get_all)]
pub struct PyIkResult {
    /// Joint angles (rad), shape (n,).
    pub q: Py<PyArray1<f64>>,
    /// Position residual |p_d - p| (m).
    pub residual_m: f64,
    /// Rotation residual, angle of R_d Rᵀ (rad).
    pub residual_rad: f64,
    /// Iterations over all starts.
    pub iterations: usize,
    /// Random restarts used (0 when the warm start converged).
    pub restarts: usize,
}

#[pymethods]
impl PyIkResult {
    fn __repr__(&self, py: Python<'_>) -> String {
        let q: Vec<String> = self
            .q
            .bind(py)
            .readonly()
            .as_slice()
            .map(|s| s.iter().map(|v| format!("{v:.6}")).collect())
            .unwrap_or_default();
        format!(
            "IkResult(q=[{}], residual_m={:.3e}, residual_rad={:.3e}, iterations={}, restarts={})",
            q.join(", "),
            self.residual_m,
            self.residual_rad,
            self.iterations,
            self.restarts
        )
    }
}

#[pymethods]
impl PyArm {
    /// Build an arm from a Denavit-Hartenberg table.
    ///
    /// Args:
    ///     rows: (n, 4) array, one row per joint: ``a`` (m), ``alpha`` (rad), ``d`` (m),
    ///         ``theta0`` (rad, offset so the D-H angle is ``q + theta0``). For
    ///         ``convention="modified"`` (Craig) row i holds ``a_{i-1}, alpha_{i-1}, d_i, theta0_i``.
    ///     base: 4x4 pose of D-H frame 0 in the arm's base frame (default identity).
    ///     tool: 4x4 pose of the tool in the last D-H frame (default identity).
    ///     limits: (n, 2) joint limits [lower, upper] in rad (default unlimited; ±inf allowed).
    ///     convention: ``"standard"`` (``Rz(θ) Tz(d) Tx(a) Rx(α)``) or ``"modified"``.
    ///     joint_names: n names (default ``joint1..joint n``).
    #[staticmethod]
    #[pyo3(signature = (rows, *, base=None, tool=None, limits=None, convention=None, joint_names=None),
        text_signature = "(rows, *, base=None, tool=None, limits=None, convention='standard', joint_names=None)")]
    fn from_dh(
        rows: &Bound<'_, PyAny>,
        base: Option<&Bound<'_, PyAny>>,
        tool: Option<&Bound<'_, PyAny>>,
        limits: Option<&Bound<'_, PyAny>>,
        convention: Option<&Bound<'_, PyAny>>,
        joint_names: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyArm> {
        let convention = match convert::opt(convention, |c| convert::text(c, "convention"))?.as_deref() {
            None | Some("standard") => DhConvention::Standard,
            Some("modified") => DhConvention::Modified,
            Some(other) => {
                return Err(error(
                    Kind::Argument,
                    format!("convention: expected \"standard\" or \"modified\", got {other:?}"),
                ));
            }
        };
        let table = convert::batch(rows, "rows", &[4])?;
        let n = table.rows;
        if n > bimanual_kinematics::chain::MAX_JOINTS {
            return Err(error(
                Kind::Shape,
                format!(
                    "rows: {n} joints; a chain has at most {}",
                    bimanual_kinematics::chain::MAX_JOINTS
                ),
            ));
        }
        if n == 0 {
            return Err(error(
                Kind::Shape,
                "rows: expected shape (n, 4) with n >= 1 (columns a_m, alpha_rad, d_m, theta0_rad), got (0, 4)",
            ));
        }
        let table: Vec<DhRow> = table
            .values()
            .chunks_exact(4)
            .map(|r| DhRow {
                a: r[0],
                alpha: r[1],
                d: r[2],
                theta0: r[3],
            })
            .collect();
        let base = convert::opt(base, |b| convert::pose(b, "base"))?.unwrap_or(Pose::identity());
        let tool = convert::opt(tool, |t| convert::pose(t, "tool"))?.unwrap_or(Pose::identity());
        let lims = match convert::opt(limits, |l| {
            convert::batch_of(l, "limits", &[2], convert::Values::NotNan)
        })? {
            Some(l) if l.rows != n => {
                return Err(error(
                    Kind::Shape,
                    format!("limits: expected shape ({n}, 2), got ({}, 2)", l.rows),
                ));
            }
            Some(l) => Some(l.values().to_vec()),
            None => None,
        };
        let names = convert::opt(joint_names, |v| string_list(v, "joint_names", n))?;
        if let Some(names) = &names
            && names.len() != n
        {
            return Err(error(
                Kind::Shape,
                format!("joint_names: expected {n} names, got {}", names.len()),
            ));
        }
        let specs = (0..n)
            .map(|i| {
                let name = names
                    .as_ref()
                    .map(|v| v[i].clone())
                    .unwrap_or(format!("joint{}", i + 1));
                let (lo, hi) = lims
                    .as_ref()
                    .map(|v| (v[2 * i], v[2 * i + 1]))
                    .unwrap_or((f64::NEG_INFINITY, f64::INFINITY));
                JointSpec::new(name, lo, hi)
            })
            .collect();
        let chain = Chain::from_dh(&table, convention, base, tool, Some(specs)).map_err(errors::model)?;
        Ok(PyArm::new(chain, None))
    }

    /// Number of joints.
    #[getter]
    fn dof(&self) -> usize {
        self.chain.dof()
    }

    /// The arm's name in its robot (``None`` for a stand-alone arm).
    #[getter]
    fn name(&self) -> Option<String> {
        self.name.clone()
    }

    /// Joint names, base to tip.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.chain.joint_names().map(str::to_string).collect()
    }

    /// Joint limits, shape (n, 2): [lower, upper] in rad (±inf where unlimited).
    #[getter]
    fn limits<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let n = self.chain.dof();
        let a = new_array(py, &[n, 2])?;
        fill(&a, |s| {
            for i in 0..n {
                s[2 * i] = self.chain.lower()[i];
                s[2 * i + 1] = self.chain.upper()[i];
            }
        })?;
        Ok(a)
    }

    /// Joint speed limits (rad/s), shape (n,); inf where unknown.
    #[getter]
    fn velocity_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        array1(
            py,
            &self
                .chain
                .joints()
                .iter()
                .map(|j| j.velocity_limit_rad_s)
                .collect::<Vec<_>>(),
        )
    }

    /// Joint effort limits (N·m), shape (n,); inf where unknown.
    #[getter]
    fn effort_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        array1(
            py,
            &self
                .chain
                .joints()
                .iter()
                .map(|j| j.effort_limit_nm)
                .collect::<Vec<_>>(),
        )
    }

    /// Name of the frame poses and Jacobians are expressed in.
    #[getter]
    fn base_frame(&self) -> &str {
        self.chain.base_frame()
    }

    /// Name of the tool frame.
    #[getter]
    fn tool_frame(&self) -> &str {
        self.chain.tool_frame()
    }

    /// Every named frame rigidly attached to one of the arm's links: each link's own frame, the
    /// fixed children of the URDF (a sensor, a camera) and the arm's base and tool frames
    /// (``base_frame``, ``tool_frame``); the names ``frame_pose`` and ``frame_jacobian`` take.
    #[getter]
    fn fixed_frames(&self) -> Vec<String> {
        self.chain.frame_names().map(str::to_string).collect()
    }

    /// Pose of the tool in the base frame, ``base_from_tool`` (4x4, m).
    ///
    /// Args:
    ///     q: joint angles (rad), shape (n,).
    fn fk<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let q = self.q(q, "q")?;
        let t = self.chain.fk(&q).map_err(|e| self.kin(e))?;
        pose_array(py, &t)
    }

    /// Poses of the n link frames in the base frame, shape (n, 4, 4).
    ///
    /// Link i is the body moved by joint i: D-H frame i for a D-H arm, the joint's child link
    /// for a URDF arm.
    fn frames<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let q = self.q(q, "q")?;
        let mut frames = vec![Pose::identity(); self.chain.dof()];
        self.chain.frames_into(&q, &mut frames).map_err(|e| self.kin(e))?;
        convert::poses_array(py, &frames)
    }

    /// Pose in the base frame of a frame fixed to the arm (e.g. ``"left_ft_sensor"``), 4x4.
    fn frame_pose<'py>(
        &self,
        py: Python<'py>,
        name: &Bound<'py, PyAny>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let name = convert::text(name, "name")?;
        let q = self.q(q, "q")?;
        match self.chain.fixed_frame_pose(&name, &q).map_err(|e| self.kin(e))? {
            Some(p) => pose_array(py, &p),
            None => Err(self.no_frame(&name)),
        }
    }

    /// Geometric Jacobian of a frame fixed to the arm (e.g. a sensor or a camera link), shape
    /// (6, n): linear over angular rows, base axes, reference point at that frame's origin;
    /// columns of joints beyond the frame's link are zero.
    fn frame_jacobian<'py>(
        &self,
        py: Python<'py>,
        name: &Bound<'py, PyAny>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let name = convert::text(name, "name")?;
        let q = self.q(q, "q")?;
        let n = self.chain.dof();
        let mut values = vec![0.0; 6 * n];
        let found = self
            .chain
            .frame_jacobian_into(&name, &q, &mut jacobian_view(&mut values, n))
            .map_err(|e| self.kin(e))?;
        if found.is_none() {
            return Err(self.no_frame(&name));
        }
        convert::small_array2(py, 6, n, &values)
    }

    /// Geometric Jacobian, shape (6, n): linear over angular rows, reference point at the tool
    /// origin.
    ///
    /// Args:
    ///     q: joint angles (rad), shape (n,).
    ///     frame: ``"base"`` (rows in the base frame) or ``"body"`` (rows in the tool frame).
    #[pyo3(signature = (q, *, frame=None), text_signature = "(self, q, *, frame='base')")]
    fn jacobian<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        frame: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let frame = parse_frame(frame)?;
        let q = self.q(q, "q")?;
        let n = self.chain.dof();
        let mut values = vec![0.0; 6 * n];
        self.chain
            .jacobian_into(&q, frame, &mut jacobian_view(&mut values, n))
            .map_err(|e| self.kin(e))?;
        convert::small_array2(py, 6, n, &values)
    }

    /// Exact time derivative of the Jacobian along ``qd``, shape (6, n), same frame conventions
    /// as :meth:`jacobian` (for ``"body"``: d/dt of the body Jacobian).
    ///
    /// Args:
    ///     q: joint angles (rad), shape (n,).
    ///     qd: joint velocities (rad/s), shape (n,).
    #[pyo3(signature = (q, qd, *, frame=None), text_signature = "(self, q, qd, *, frame='base')")]
    fn jacobian_dot<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        frame: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let frame = parse_frame(frame)?;
        let q = self.q(q, "q")?;
        let qd = self.qd(qd)?;
        let n = self.chain.dof();
        let mut j = nalgebra::OMatrix::<f64, nalgebra::U6, Dyn>::zeros(n);
        let mut values = vec![0.0; 6 * n];
        self.chain
            .jacobian_dot_into(&q, &qd, frame, &mut j, &mut jacobian_view(&mut values, n))
            .map_err(|e| self.kin(e))?;
        finite_values(&values, "jacobian_dot")?;
        convert::small_array2(py, 6, n, &values)
    }

    /// The bias acceleration ``J̇ q̇``, shape (6,): the tool's classical linear acceleration
    /// (m/s²) over its angular acceleration (rad/s²) in the base frame when q̈ = 0.
    fn bias_acceleration<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let q = self.q(q, "q")?;
        let qd = self.qd(qd)?;
        let (b, _) = self.chain.bias_acceleration(&q, &qd).map_err(|e| self.kin(e))?;
        finite_values(b.as_slice(), "bias_acceleration")?;
        Ok(array1(py, b.as_slice()))
    }

    /// The tool twist ``J q̇``, shape (6,): linear (m/s) over angular (rad/s) velocity in the
    /// base frame, at the tool origin.
    fn twist<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let q = self.q(q, "q")?;
        let qd = self.qd(qd)?;
        let (t, _) = self.chain.tool_twist(&q, &qd).map_err(|e| self.kin(e))?;
        finite_values(t.as_slice(), "twist")?;
        Ok(array1(py, t.as_slice()))
    }

    /// Yoshikawa's manipulability ``sqrt(det(J Jᵀ))`` (0 at singularities).
    fn manipulability(&self, q: &Bound<'_, PyAny>) -> PyResult<f64> {
        let q = self.q(q, "q")?;
        self.chain.manipulability(&q).map_err(|e| self.kin(e))
    }

    /// Singular values of the base Jacobian, largest first, shape (min(6, n),).
    fn singular_values<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let q = self.q(q, "q")?;
        let sv = self.chain.singular_values(&q).map_err(|e| self.kin(e))?;
        Ok(array1(py, &sv))
    }

    /// Joint angles that put the tool at ``pose``, by damped least squares from ``q0``.
    ///
    /// Args:
    ///     pose: desired ``base_from_tool`` (4x4, m).
    ///     q0: warm start (rad), within the joint limits.
    ///     tol: position tolerance (m, > 0); also the rotation tolerance (rad) unless ``rot_tol``.
    ///     rot_tol: rotation tolerance (rad, > 0).
    ///     max_iters: iterations per start, 1 to 10 000.
    ///     restarts: random restarts (deterministic, from ``seed``) if the warm start fails,
    ///         0 to 1 000; ``max_iters × (restarts + 1)`` is at most 1 000 000.
    ///     seed: seed of the restarts, 0 to 2**64 - 1.
    ///
    /// Returns:
    ///     q (rad), shape (n,), within the limits.
    ///
    /// Raises:
    ///     IkError: no start converged; carries ``residual_m``, ``residual_rad``.
    ///     LimitError: ``q0`` is outside the joint limits.
    #[pyo3(signature = (pose, q0, *, tol=None, rot_tol=None, max_iters=None, restarts=None, seed=None),
        text_signature = "(self, pose, q0, *, tol=1e-10, rot_tol=None, max_iters=100, restarts=20, seed=1592597517)")]
    #[allow(clippy::too_many_arguments)]
    fn ik<'py>(
        &self,
        py: Python<'py>,
        pose: &Bound<'py, PyAny>,
        q0: &Bound<'py, PyAny>,
        tol: Option<&Bound<'py, PyAny>>,
        rot_tol: Option<&Bound<'py, PyAny>>,
        max_iters: Option<&Bound<'py, PyAny>>,
        restarts: Option<&Bound<'py, PyAny>>,
        seed: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let args = IkArgs {
            tol,
            rot_tol,
            max_iters,
            restarts,
            seed,
        };
        let (q, _) = self.solve_ik(py, pose, q0, args)?;
        Ok(array1(py, &q))
    }

    /// Like :meth:`ik`, returning an :class:`IkResult` with the residuals and iteration count.
    #[pyo3(signature = (pose, q0, *, tol=None, rot_tol=None, max_iters=None, restarts=None, seed=None),
        text_signature = "(self, pose, q0, *, tol=1e-10, rot_tol=None, max_iters=100, restarts=20, seed=1592597517)")]
    #[allow(clippy::too_many_arguments)]
    fn ik_result<'py>(
        &self,
        py: Python<'py>,
        pose: &Bound<'py, PyAny>,
        q0: &Bound<'py, PyAny>,
        tol: Option<&Bound<'py, PyAny>>,
        rot_tol: Option<&Bound<'py, PyAny>>,
        max_iters: Option<&Bound<'py, PyAny>>,
        restarts: Option<&Bound<'py, PyAny>>,
        seed: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<PyIkResult> {
        let args = IkArgs {
            tol,
            rot_tol,
            max_iters,
            restarts,
            seed,
        };
        let (q, r) = self.solve_ik(py, pose, q0, args)?;
        Ok(PyIkResult {
            q: array1(py, &q).unbind(),
            residual_m: r.residual_m,
            residual_rad: r.residual_rad,
            iterations: r.iterations,
            restarts: r.restarts,
        })
    }

    /// Tool poses of a batch of configurations, shape (N, 4, 4). Runs in Rust without the GIL,
    /// on all cores.
    ///
    /// Args:
    ///     Q: joint angles (rad), shape (N, n), any memory layout.
    #[allow(non_snake_case)]
    fn fk_batch<'py>(&self, py: Python<'py>, Q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let n = self.chain.dof();
        // The output first: a batch too large to answer fails before its input is copied.
        let out = new_array(py, &[convert::batch_rows(Q, "Q", &[n])?, 4, 4])?;
        let qs = convert::batch(Q, "Q", &[n])?;
        fill(&out, |dst| {
            self.run_batch(py, qs.values(), dst, 16, |chain, q, dst| {
                write_pose(&chain.fk(q)?, dst);
                Ok(())
            })
        })??;
        Ok(out)
    }

    /// Jacobians of a batch of configurations, shape (N, 6, n). Runs in Rust without the GIL,
    /// on all cores.
    #[pyo3(signature = (Q, *, frame=None), text_signature = "(self, Q, *, frame='base')")]
    #[allow(non_snake_case)]
    fn jacobian_batch<'py>(
        &self,
        py: Python<'py>,
        Q: &Bound<'py, PyAny>,
        frame: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let frame = parse_frame(frame)?;
        let n = self.chain.dof();
        let out = new_array(py, &[convert::batch_rows(Q, "Q", &[n])?, 6, n])?;
        let qs = convert::batch(Q, "Q", &[n])?;
        fill(&out, |dst| {
            self.run_batch(py, qs.values(), dst, 6 * n, |chain, q, dst| {
                chain.jacobian_into(q, frame, &mut jacobian_view(dst, n)).map(|_| ())
            })
        })??;
        Ok(out)
    }

    fn __repr__(&self) -> String {
        let name = self.name.as_ref().map(|n| format!("{n:?}")).unwrap_or("None".into());
        format!(
            "Arm(name={name}, dof={}, base_frame={:?}, tool_frame={:?})",
            self.chain.dof(),
            self.chain.base_frame(),
            self.chain.tool_frame()
        )
    }
}

/// A list (or other iterable) of str; reads at most `expected + 1` items, so an endless
/// iterator is a length error, not a hang.
fn string_list(obj: &Bound<'_, PyAny>, name: &str, expected: usize) -> PyResult<Vec<String>> {
    if obj.is_instance_of::<pyo3::types::PyString>() {
        return Err(error(
            Kind::ArgumentType,
            format!("{name}: expected a list of str, got a single str"),
        ));
    }
    let items = obj
        .try_iter()
        .map_err(|_| error(Kind::ArgumentType, format!("{name}: expected a list of str")))?;
    items
        .take(expected.saturating_add(1))
        .enumerate()
        .map(|(i, item)| convert::text(&item?, &format!("{name}[{i}]")))
        .collect()
}

/// Finite inputs can still overflow (q̇ of 1e160 squared): say so instead of returning inf.
fn finite_values(values: &[f64], what: &str) -> PyResult<()> {
    match values.iter().find(|v| !v.is_finite()) {
        Some(v) => Err(error(
            Kind::NonFinite,
            format!("{what}: the result is {v}: the inputs are finite but too large to compute with"),
        )),
        None => Ok(()),
    }
}

impl PyArm {
    fn qd(&self, obj: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
        convert::vector(obj, "qd", " (joint velocities, rad/s)", self.chain.dof())
    }

    /// Runs `f(chain, q, out)` for every configuration without the GIL, split over the
    /// machine's cores, checking for Ctrl-C between chunks. `f` writes `stride` values.
    fn run_batch<F>(&self, py: Python<'_>, qs: &[f64], out: &mut [f64], stride: usize, f: F) -> PyResult<()>
    where
        F: Fn(&Chain, &[f64], &mut [f64]) -> Result<(), bimanual_kinematics::KinematicsError> + Sync,
    {
        let chain = &*self.chain;
        let n = chain.dof();
        let count = qs.len() / n;
        let threads = batch::threads_for(count);
        let per_chunk = BATCH_CHUNK * threads;
        for (c, (ins, outs)) in qs
            .chunks(per_chunk * n)
            .zip(out.chunks_mut(per_chunk * stride))
            .enumerate()
        {
            let result = py.detach(|| batch::for_each(ins, n, outs, stride, threads, |q, dst| f(chain, q, dst)));
            if let Err((k, e)) = result {
                let k = c * per_chunk + k;
                let ctx = if self.name.is_some() {
                    format!("{}, Q[{k}]", self.context())
                } else {
                    format!("Q[{k}]")
                };
                return Err(errors::kinematics(e, &ctx));
            }
            py.check_signals()?;
        }
        Ok(())
    }
}
