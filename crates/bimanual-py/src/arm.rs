//! `bimanual.Arm`: one serial chain, with NumPy in and out.

use std::sync::Arc;

use bimanual_kinematics::chain::{DhConvention, DhRow, JointSpec};
use bimanual_kinematics::{Chain, IkOptions, IkSolver, JacobianFrame, Pose};
use nalgebra::Dyn;
use numpy::{PyArray1, PyArray2, PyArray3, PyArrayMethods};
use pyo3::prelude::*;

use crate::convert::{self, array1, fresh_slice, jacobian_view, pose_array, uninit3, write_pose, zeros2, zeros3};
use crate::errors::{self, Kind, error};

/// Configurations processed between checks for Ctrl-C in batch calls.
const BATCH_CHUNK: usize = 8192;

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

fn parse_frame(frame: &str) -> PyResult<JacobianFrame> {
    match frame {
        "base" => Ok(JacobianFrame::Base),
        "body" | "tool" => Ok(JacobianFrame::Body),
        other => Err(error(
            Kind::Argument,
            format!("frame: expected \"base\" or \"body\", got {other:?}"),
        )),
    }
}

/// A raw output pointer handed to a detached (GIL-free) loop. Only used on arrays this module
/// has just created and not yet shared, so nothing else can touch them meanwhile.
#[derive(Clone, Copy)]
struct OutPtr(*mut f64);
unsafe impl Send for OutPtr {}
unsafe impl Sync for OutPtr {}

impl OutPtr {
    /// Pointer to element `offset` (a method, so closures capture the Sync wrapper, not the raw
    /// pointer field).
    fn at(&self, offset: usize) -> *mut f64 {
        // SAFETY: callers stay within the array they created.
        unsafe { self.0.add(offset) }
    }
}

impl PyArm {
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

    #[allow(clippy::too_many_arguments)]
    fn solve_ik(
        &self,
        pose: &Bound<'_, PyAny>,
        q0: &Bound<'_, PyAny>,
        tol: f64,
        rot_tol: Option<f64>,
        max_iters: usize,
        restarts: usize,
        seed: u64,
    ) -> PyResult<(Vec<f64>, bimanual_kinematics::IkReport)> {
        let target = convert::pose(pose, "pose")?;
        let q0 = self.q(q0, "q0")?;
        let opts = IkOptions {
            tol_position_m: tol,
            tol_rotation_rad: rot_tol.unwrap_or(tol),
            max_iterations: max_iters,
            restarts,
            seed,
        };
        let mut q = vec![0.0; self.chain.dof()];
        let mut solver = IkSolver::new(Dyn(self.chain.dof()));
        let report = solver
            .solve(&self.chain, &target, &q0, &opts, &mut q)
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
    ///     limits: (n, 2) joint limits [lower, upper] in rad (default unlimited).
    ///     convention: ``"standard"`` (``Rz(θ) Tz(d) Tx(a) Rx(α)``) or ``"modified"``.
    ///     joint_names: n names (default ``joint1..joint n``).
    #[staticmethod]
    #[pyo3(signature = (rows, *, base=None, tool=None, limits=None, convention="standard", joint_names=None))]
    fn from_dh(
        rows: &Bound<'_, PyAny>,
        base: Option<&Bound<'_, PyAny>>,
        tool: Option<&Bound<'_, PyAny>>,
        limits: Option<&Bound<'_, PyAny>>,
        convention: &str,
        joint_names: Option<Vec<String>>,
    ) -> PyResult<PyArm> {
        let convention = match convention {
            "standard" => DhConvention::Standard,
            "modified" => DhConvention::Modified,
            other => {
                return Err(error(
                    Kind::Argument,
                    format!("convention: expected \"standard\" or \"modified\", got {other:?}"),
                ));
            }
        };
        let a = convert::float_array(rows, "rows")?;
        let n = match numpy::PyUntypedArrayMethods::shape(&a) {
            [n, 4] if *n > 0 => *n,
            other => {
                return Err(error(
                    Kind::Shape,
                    format!("rows: expected shape (n, 4) with columns a_m, alpha_rad, d_m, theta0_rad, got {other:?}"),
                ));
            }
        };
        let (values, _) = convert::batch(rows, "rows", &[4])?;
        let table: Vec<DhRow> = values
            .chunks(4)
            .map(|r| DhRow {
                a: r[0],
                alpha: r[1],
                d: r[2],
                theta0: r[3],
            })
            .collect();
        let base = base
            .map(|b| convert::pose(b, "base"))
            .transpose()?
            .unwrap_or(Pose::identity());
        let tool = tool
            .map(|t| convert::pose(t, "tool"))
            .transpose()?
            .unwrap_or(Pose::identity());
        let lims = match limits {
            Some(l) => {
                let (v, rows_l) = convert::batch(l, "limits", &[2])?;
                if rows_l != n {
                    return Err(error(
                        Kind::Shape,
                        format!("limits: expected shape ({n}, 2), got ({rows_l}, 2)"),
                    ));
                }
                Some(v)
            }
            None => None,
        };
        if let Some(names) = &joint_names
            && names.len() != n
        {
            return Err(error(
                Kind::Shape,
                format!("joint_names: expected {n} names, got {}", names.len()),
            ));
        }
        let specs = (0..n)
            .map(|i| {
                let name = joint_names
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
    fn limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let a = zeros2(py, self.chain.dof(), 2);
        let s = fresh_slice(&a);
        for i in 0..self.chain.dof() {
            s[2 * i] = self.chain.lower()[i];
            s[2 * i + 1] = self.chain.upper()[i];
        }
        a
    }

    /// Joint speed limits (rad/s), shape (n,); inf where unknown.
    #[getter]
    fn velocity_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        array1(
            py,
            &self.chain.joints().iter().map(|j| j.velocity_limit).collect::<Vec<_>>(),
        )
    }

    /// Joint effort limits (N·m), shape (n,); inf where unknown.
    #[getter]
    fn effort_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        array1(
            py,
            &self.chain.joints().iter().map(|j| j.effort_limit).collect::<Vec<_>>(),
        )
    }

    /// Name of the frame poses and Jacobians are expressed in.
    #[getter]
    fn base_frame(&self) -> &str {
        self.chain.base_name()
    }

    /// Name of the tool frame.
    #[getter]
    fn tool_frame(&self) -> &str {
        self.chain.tool_name()
    }

    /// Names of the frames fixed to the arm's links (sensor, hand, tool, ...).
    #[getter]
    fn fixed_frames(&self) -> Vec<String> {
        self.chain.fixed_frames().iter().map(|f| f.name.clone()).collect()
    }

    /// Pose of the tool in the base frame, ``base_from_tool`` (4x4, m).
    ///
    /// Args:
    ///     q: joint angles (rad), shape (n,).
    fn fk<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let q = self.q(q, "q")?;
        let t = self.chain.fk(&q).map_err(|e| self.kin(e))?;
        Ok(pose_array(py, &t))
    }

    /// Poses of the n link frames in the base frame, shape (n, 4, 4).
    ///
    /// Link i is the body moved by joint i: D-H frame i for a D-H arm, the joint's child link
    /// for a URDF arm.
    fn frames<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let q = self.q(q, "q")?;
        let n = self.chain.dof();
        let mut frames = vec![Pose::identity(); n];
        self.chain.frames_into(&q, &mut frames).map_err(|e| self.kin(e))?;
        let a = zeros3(py, n, 4, 4);
        let s = fresh_slice(&a);
        for (i, f) in frames.iter().enumerate() {
            write_pose(f, &mut s[16 * i..16 * i + 16]);
        }
        Ok(a)
    }

    /// Pose in the base frame of a frame fixed to the arm (e.g. ``"left_ft_sensor"``), 4x4.
    fn frame_pose<'py>(
        &self,
        py: Python<'py>,
        name: &str,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let q = self.q(q, "q")?;
        match self.chain.fixed_frame_pose(name, &q).map_err(|e| self.kin(e))? {
            Some(p) => Ok(pose_array(py, &p)),
            None => Err(error(
                Kind::Argument,
                format!(
                    "name: arm has no frame {name:?}; it has {}",
                    self.fixed_frames().join(", ")
                ),
            )),
        }
    }

    /// Geometric Jacobian, shape (6, n): linear over angular rows, reference point at the tool
    /// origin.
    ///
    /// Args:
    ///     q: joint angles (rad), shape (n,).
    ///     frame: ``"base"`` (rows in the base frame) or ``"body"`` (rows in the tool frame).
    #[pyo3(signature = (q, *, frame="base"))]
    fn jacobian<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        frame: &str,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let frame = parse_frame(frame)?;
        let q = self.q(q, "q")?;
        let n = self.chain.dof();
        let a = zeros2(py, 6, n);
        self.chain
            .jacobian_into(&q, frame, &mut jacobian_view(fresh_slice(&a), n))
            .map_err(|e| self.kin(e))?;
        Ok(a)
    }

    /// Exact time derivative of the Jacobian along ``qd``, shape (6, n), same frame conventions
    /// as :meth:`jacobian` (for ``"body"``: d/dt of the body Jacobian).
    ///
    /// Args:
    ///     q: joint angles (rad), shape (n,).
    ///     qd: joint velocities (rad/s), shape (n,).
    #[pyo3(signature = (q, qd, *, frame="base"))]
    fn jacobian_dot<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        frame: &str,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let frame = parse_frame(frame)?;
        let q = self.q(q, "q")?;
        let qd = convert::vector(qd, "qd", " (joint velocities, rad/s)", self.chain.dof())?;
        let n = self.chain.dof();
        let mut j = nalgebra::OMatrix::<f64, nalgebra::U6, Dyn>::zeros(n);
        let a = zeros2(py, 6, n);
        self.chain
            .jacobian_dot_into(&q, &qd, frame, &mut j, &mut jacobian_view(fresh_slice(&a), n))
            .map_err(|e| self.kin(e))?;
        Ok(a)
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
        let qd = convert::vector(qd, "qd", " (joint velocities, rad/s)", self.chain.dof())?;
        let (b, _) = self.chain.bias_acceleration(&q, &qd).map_err(|e| self.kin(e))?;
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
        let qd = convert::vector(qd, "qd", " (joint velocities, rad/s)", self.chain.dof())?;
        let (t, _) = self.chain.tool_twist(&q, &qd).map_err(|e| self.kin(e))?;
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
    ///     tol: position tolerance (m); also the rotation tolerance (rad) unless ``rot_tol``.
    ///     rot_tol: rotation tolerance (rad).
    ///     max_iters: iterations per start.
    ///     restarts: random restarts (deterministic, from ``seed``) if the warm start fails.
    ///
    /// Returns:
    ///     q (rad), shape (n,), within the limits.
    ///
    /// Raises:
    ///     IkError: no start converged; carries ``residual_m``, ``residual_rad``.
    ///     LimitError: ``q0`` is outside the joint limits.
    #[pyo3(signature = (pose, q0, *, tol=1e-10, rot_tol=None, max_iters=100, restarts=20, seed=0x5eed_1c0d))]
    #[allow(clippy::too_many_arguments)]
    fn ik<'py>(
        &self,
        py: Python<'py>,
        pose: &Bound<'py, PyAny>,
        q0: &Bound<'py, PyAny>,
        tol: f64,
        rot_tol: Option<f64>,
        max_iters: usize,
        restarts: usize,
        seed: u64,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (q, _) = self.solve_ik(pose, q0, tol, rot_tol, max_iters, restarts, seed)?;
        Ok(array1(py, &q))
    }

    /// Like :meth:`ik`, returning an :class:`IkResult` with the residuals and iteration count.
    #[pyo3(signature = (pose, q0, *, tol=1e-10, rot_tol=None, max_iters=100, restarts=20, seed=0x5eed_1c0d))]
    #[allow(clippy::too_many_arguments)]
    fn ik_result<'py>(
        &self,
        py: Python<'py>,
        pose: &Bound<'py, PyAny>,
        q0: &Bound<'py, PyAny>,
        tol: f64,
        rot_tol: Option<f64>,
        max_iters: usize,
        restarts: usize,
        seed: u64,
    ) -> PyResult<PyIkResult> {
        let (q, r) = self.solve_ik(pose, q0, tol, rot_tol, max_iters, restarts, seed)?;
        Ok(PyIkResult {
            q: array1(py, &q).unbind(),
            residual_m: r.residual_m,
            residual_rad: r.residual_rad,
            iterations: r.iterations,
            restarts: r.restarts,
        })
    }

    /// Tool poses of a batch of configurations, shape (N, 4, 4). Runs in Rust without the GIL.
    ///
    /// Args:
    ///     Q: joint angles (rad), shape (N, n).
    #[allow(non_snake_case)]
    fn fk_batch<'py>(&self, py: Python<'py>, Q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let n = self.chain.dof();
        let (qs, count) = convert::batch(Q, "Q", &[n])?;
        let out = uninit3(py, count, 4, 4);
        let ptr = OutPtr(fresh_slice(&out).as_mut_ptr());
        self.run_batch(py, count, ptr, 16, |chain, k, dst| {
            let t = chain.fk(&qs[k * n..(k + 1) * n])?;
            write_pose(&t, dst);
            Ok(())
        })?;
        Ok(out)
    }

    /// Jacobians of a batch of configurations, shape (N, 6, n). Runs in Rust without the GIL.
    #[pyo3(signature = (Q, *, frame="base"))]
    #[allow(non_snake_case)]
    fn jacobian_batch<'py>(
        &self,
        py: Python<'py>,
        Q: &Bound<'py, PyAny>,
        frame: &str,
    ) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let frame = parse_frame(frame)?;
        let n = self.chain.dof();
        let (qs, count) = convert::batch(Q, "Q", &[n])?;
        let out = uninit3(py, count, 6, n);
        let ptr = OutPtr(fresh_slice(&out).as_mut_ptr());
        self.run_batch(py, count, ptr, 6 * n, |chain, k, dst| {
            chain.jacobian_into(&qs[k * n..(k + 1) * n], frame, &mut jacobian_view(dst, n))?;
            Ok(())
        })?;
        Ok(out)
    }

    fn __repr__(&self) -> String {
        let name = self.name.as_ref().map(|n| format!("{n:?}")).unwrap_or("None".into());
        format!(
            "Arm(name={name}, dof={}, base_frame={:?}, tool_frame={:?})",
            self.chain.dof(),
            self.chain.base_name(),
            self.chain.tool_name()
        )
    }
}

impl PyArm {
    /// Runs `f` for items 0..count without the GIL, split over the machine's cores, checking
    /// for Ctrl-C between chunks. `f` writes `stride` values per item at `out + k·stride`.
    fn run_batch<F>(&self, py: Python<'_>, count: usize, out: OutPtr, stride: usize, f: F) -> PyResult<()>
    where
        F: Fn(&Chain, usize, &mut [f64]) -> Result<(), bimanual_kinematics::KinematicsError> + Sync,
    {
        let chain = &*self.chain;
        let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
        // Small batches are not worth a thread.
        let threads = cores.min(count.div_ceil(BATCH_CHUNK / 4)).max(1);
        let run = |range: std::ops::Range<usize>| -> Result<(), (usize, bimanual_kinematics::KinematicsError)> {
            for k in range {
                // SAFETY: the output array has count·stride elements and item k owns
                // [k·stride, (k+1)·stride), disjoint between threads; Python cannot see the array
                // before this call returns.
                let dst = unsafe { std::slice::from_raw_parts_mut(out.at(k * stride), stride) };
                f(chain, k, dst).map_err(|e| (k, e))?;
            }
            Ok(())
        };
        let mut start = 0;
        while start < count {
            let end = (start + BATCH_CHUNK * threads).min(count);
            let result = py.detach(|| {
                if threads == 1 {
                    return run(start..end);
                }
                let per = (end - start).div_ceil(threads);
                std::thread::scope(|s| {
                    let handles: Vec<_> = (0..threads)
                        .map(|t| {
                            let a = (start + t * per).min(end);
                            let b = (a + per).min(end);
                            s.spawn(move || run(a..b))
                        })
                        .collect();
                    handles
                        .into_iter()
                        .map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
                        .collect::<Result<(), _>>()
                })
            });
            if let Err((k, e)) = result {
                let ctx = if self.name.is_some() {
                    format!("{}, Q[{k}]", self.context())
                } else {
                    format!("Q[{k}]")
                };
                return Err(errors::kinematics(e, &ctx));
            }
            py.check_signals()?;
            start = end;
        }
        Ok(())
    }
}
