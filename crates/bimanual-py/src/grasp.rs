//! `bimanual.Grasp` and `bimanual.payload_wrench`: the closed-chain resolution and the
//! grasp-matrix algebra on their own, for a user's planner, estimator or force controller.

use bimanual_kinematics::Pose;
use bimanual_kinematics::closed_chain::Grasp;
use bimanual_kinematics::trajectory::MotionState;
use bimanual_kinematics::wrench::{GraspGeometry, grasp_matrix, required_payload_wrench};
use nalgebra::{Vector3, Vector6};
use numpy::{PyArray2, PyArrayDyn};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert;
use crate::errors::{Kind, error};

fn pair(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<[Pose; 2]> {
    let mut m = [0.0; 32];
    convert::exact_into(obj, name, &[2, 4, 4], " (left-side hand, right-side hand)", &mut m)?;
    let one = |k: usize| {
        bimanual_kinematics::se3::from_matrix4(
            &nalgebra::Matrix4::from_row_slice(&m[16 * k..16 * k + 16]),
            convert::POSE_TOLERANCE,
        )
        .map_err(|why| error(Kind::Argument, format!("{name}[{k}]: not a rigid transform: {why}")))
    };
    Ok([one(0)?, one(1)?])
}

fn six(obj: Option<&Bound<'_, PyAny>>, name: &str, unit: &str) -> PyResult<Vector6<f64>> {
    match convert::opt(obj, |v| convert::vector(v, name, unit, 6))? {
        Some(v) => Ok(Vector6::from_column_slice(&v)),
        None => Ok(Vector6::zeros()),
    }
}

fn three(v: &Vector6<f64>, at: usize) -> Vector3<f64> {
    Vector3::new(v[at], v[at + 1], v[at + 2])
}

/// The payload's motion from a pose (4x4), a twist [v; ω] and an acceleration [a; α] (root
/// frame, at the payload origin; zero when not given).
pub fn motion(
    pose: &Bound<'_, PyAny>,
    twist: Option<&Bound<'_, PyAny>>,
    accel: Option<&Bound<'_, PyAny>>,
    prefix: &str,
) -> PyResult<MotionState> {
    let pose = convert::pose(pose, &format!("{prefix}pose"))?;
    let tw = six(twist, &format!("{prefix}twist"), " ([v; ω], m/s and rad/s)")?;
    let ac = six(accel, &format!("{prefix}accel"), " ([a; α], m/s² and rad/s²)")?;
    Ok(MotionState {
        pose,
        linear_velocity: three(&tw, 0),
        angular_velocity: three(&tw, 3),
        linear_acceleration: three(&ac, 0),
        angular_acceleration: three(&ac, 3),
    })
}

fn wrench_pair<'py>(py: Python<'py>, w: &[Vector6<f64>; 2]) -> PyResult<Bound<'py, PyAny>> {
    let mut v = w[0].as_slice().to_vec();
    v.extend_from_slice(w[1].as_slice());
    convert::from_vec(py, v, &[2, 6])
}

/// Two hands rigidly holding one payload: the fixed ``payload_from_hand`` of the left-side and
/// right-side hand. It resolves the payload's motion into each hand's (the closed chain), reads
/// the payload pose back from the hands, measures how far the hands are from closing the chain,
/// and holds the grasp matrix of the two grasp points (the hand origins) for load sharing and
/// the internal (squeeze) wrench. Poses are 4x4, twists [v; ω], accelerations [a; α] and
/// wrenches [f; m] (N, N·m), all in root-frame axes.
#[pyclass(frozen, module = "bimanual", name = "Grasp")]
pub struct PyGrasp {
    grasp: Grasp,
    geometry: GraspGeometry,
}

impl PyGrasp {
    fn new_checked(grasp: Grasp) -> PyResult<PyGrasp> {
        let [a, b] = grasp.payload_from_hand.map(|p| p.translation.vector);
        if (a - b).norm() < 1e-6 {
            return Err(error(
                Kind::Argument,
                "payload_from_hand: the two grasp points coincide (closer than 1 µm); a grasp needs two distinct points",
            ));
        }
        Ok(PyGrasp {
            geometry: GraspGeometry::new(&grasp.payload_from_hand),
            grasp,
        })
    }
}

#[pymethods]
impl PyGrasp {
    /// ``payload_from_hand``: (2, 4, 4), the left-side hand's then the right-side hand's pose
    /// in the payload frame (m).
    #[new]
    fn new(payload_from_hand: &Bound<'_, PyAny>) -> PyResult<PyGrasp> {
        PyGrasp::new_checked(Grasp {
            payload_from_hand: pair(payload_from_hand, "payload_from_hand")?,
        })
    }

    /// The grasp of hands at ``hand_poses`` ((2, 4, 4), root frame) on a payload at
    /// ``payload_pose`` (4x4, root frame).
    #[staticmethod]
    fn from_poses(payload_pose: &Bound<'_, PyAny>, hand_poses: &Bound<'_, PyAny>) -> PyResult<PyGrasp> {
        let payload = convert::pose(payload_pose, "payload_pose")?;
        let hands = pair(hand_poses, "hand_poses")?;
        PyGrasp::new_checked(Grasp::from_poses(&payload, &hands))
    }

    /// (2, 4, 4) ``payload_from_hand`` of the left-side and right-side hand.
    #[getter]
    fn payload_from_hand<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        convert::poses_array(py, &self.grasp.payload_from_hand)
    }

    /// Each hand's desired motion for the payload's: ``payload_pose`` (4x4), ``payload_twist``
    /// [v; ω] and ``payload_accel`` [a; α] (root frame, at the payload origin; default 0).
    /// Returns ``{"pose": (2, 4, 4), "twist": (2, 6), "accel": (2, 6)}`` at each hand's tool
    /// origin (rigid-body kinematics: v_h = v + ω × r, a_h = a + α × r + ω × (ω × r)).
    #[pyo3(signature = (payload_pose, payload_twist = None, payload_accel = None))]
    fn resolve<'py>(
        &self,
        py: Python<'py>,
        payload_pose: &Bound<'py, PyAny>,
        payload_twist: Option<&Bound<'py, PyAny>>,
        payload_accel: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let m = motion(payload_pose, payload_twist, payload_accel, "payload_")?;
        let hands = self.grasp.resolve(&m);
        let d = PyDict::new(py);
        d.set_item("pose", convert::poses_array(py, &[hands[0].pose, hands[1].pose])?)?;
        d.set_item("twist", wrench_pair(py, &[hands[0].twist, hands[1].twist])?)?;
        d.set_item(
            "accel",
            wrench_pair(py, &[hands[0].acceleration, hands[1].acceleration])?,
        )?;
        Ok(d)
    }

    /// The payload pose (4x4) the hands at ``hand_poses`` ((2, 4, 4), root frame) hold: the
    /// midpoint of the two hands' estimates (mean position, half-way rotation).
    fn payload_pose<'py>(
        &self,
        py: Python<'py>,
        hand_poses: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        convert::pose_array(py, &self.grasp.payload_pose(&pair(hand_poses, "hand_poses")?))
    }

    /// Closed-chain residual of hands at ``hand_poses`` ((2, 4, 4)): the right-side hand's pose
    /// relative to the left-side hand's against the grasp's, ``[Δp; Δθ]`` (m, rad; the grasp's
    /// minus the actual, as every pose error here) in the left-side hand's frame. Zero when the
    /// chain is closed.
    fn residual<'py>(
        &self,
        py: Python<'py>,
        hand_poses: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
        let r = self.grasp.residual(&pair(hand_poses, "hand_poses")?);
        Ok(convert::array1(py, r.as_slice()))
    }

    /// The grasp matrix G (6, 12) for a payload at ``payload_pose``: the stacked hand wrenches
    /// on the payload (each [f; m] about its grasp point, root axes) to the net wrench about the
    /// payload origin.
    fn grasp_matrix<'py>(
        &self,
        py: Python<'py>,
        payload_pose: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let payload = convert::pose(payload_pose, "payload_pose")?;
        let g = grasp_matrix(&payload.translation.vector, &self.geometry.points_in(&payload));
        convert::small_array2(py, 6, 12, g.transpose().as_slice())
    }

    /// Load sharing: each hand's wrench on the payload ((2, 6), [f; m] about its grasp point,
    /// root axes) that together make ``wrench`` ([f; m] about the payload origin, root axes;
    /// see :func:`payload_wrench`) with no internal part (G⁺ w, minimum norm).
    fn share_load<'py>(
        &self,
        py: Python<'py>,
        payload_pose: &Bound<'py, PyAny>,
        wrench: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let payload = convert::pose(payload_pose, "payload_pose")?;
        let w = six(Some(wrench), "wrench", " ([f; m], N and N·m)")?;
        wrench_pair(py, &self.geometry.share(&payload, &w))
    }

    /// The internal part of the hands' wrenches on the payload ``hand_wrenches`` ((2, 6), each
    /// [f; m] about its grasp point, root axes): ``{"per_hand": (2, 6), "squeeze_n",
    /// "force_norm_n", "moment_norm_nm"}``. ``per_hand`` is (I − G⁺G) h; ``squeeze_n`` is
    /// ½ (f₁ − f₂)·e₁₂ (positive when the hands press the payload together).
    fn internal_wrench<'py>(
        &self,
        py: Python<'py>,
        payload_pose: &Bound<'py, PyAny>,
        hand_wrenches: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let payload = convert::pose(payload_pose, "payload_pose")?;
        let mut v = [0.0; 12];
        convert::exact_into(
            hand_wrenches,
            "hand_wrenches",
            &[2, 6],
            " ([f; m] of each hand, N and N·m)",
            &mut v,
        )?;
        let w = [Vector6::from_column_slice(&v[..6]), Vector6::from_column_slice(&v[6..])];
        let internal = self.geometry.internal(&payload, &w);
        let d = PyDict::new(py);
        d.set_item("per_hand", wrench_pair(py, &internal.per_hand)?)?;
        d.set_item("squeeze_n", internal.squeeze_n)?;
        d.set_item("force_norm_n", internal.force_norm_n)?;
        d.set_item("moment_norm_nm", internal.moment_norm_nm)?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        let [a, b] = self.geometry.points;
        format!(
            "Grasp(grasp points at {:.4?} and {:.4?} m in the payload frame)",
            a.as_slice(),
            b.as_slice()
        )
    }
}

/// The wrench [f; m] (N, N·m; about the payload origin, root axes) the hands together must
/// apply for a payload of ``mass_kg`` and ``inertia_kg_m2`` ((3, 3), about its centre, payload
/// axes; the payload origin is its centre of mass) at ``payload_pose`` to move with
/// ``payload_twist`` [v; ω] and ``payload_accel`` [a; α] (root frame; default 0) under
/// ``gravity_m_s2`` (root frame): f = m (a − g), m = I α + ω × I ω.
#[pyfunction]
#[pyo3(signature = (mass_kg, inertia_kg_m2, payload_pose, payload_twist = None, payload_accel = None, *, gravity_m_s2 = None),
    text_signature = "(mass_kg, inertia_kg_m2, payload_pose, payload_twist=None, payload_accel=None, *, gravity_m_s2=(0.0, 0.0, -9.81))")]
pub fn payload_wrench<'py>(
    py: Python<'py>,
    mass_kg: &Bound<'py, PyAny>,
    inertia_kg_m2: &Bound<'py, PyAny>,
    payload_pose: &Bound<'py, PyAny>,
    payload_twist: Option<&Bound<'py, PyAny>>,
    payload_accel: Option<&Bound<'py, PyAny>>,
    gravity_m_s2: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
    let mass = convert::positive(mass_kg, "mass_kg", " kg")?;
    let inertia = convert::matrix3(inertia_kg_m2, "inertia_kg_m2", " (kg·m²)")?;
    if (inertia - inertia.transpose()).amax() > 1e-9 * inertia.amax().max(1e-12) {
        return Err(error(Kind::Argument, "inertia_kg_m2: must be symmetric"));
    }
    // A rigid body's principal moments are positive and each at most the sum of the other two.
    let m = inertia.symmetric_eigenvalues();
    let tol = 1e-9 * m.amax();
    if m.iter().any(|v| *v <= 0.0) || (0..3).any(|i| m[i] > m[(i + 1) % 3] + m[(i + 2) % 3] + tol) {
        return Err(error(
            Kind::Argument,
            format!(
                "inertia_kg_m2: principal moments {:?} kg·m² are not a rigid body's (each must be positive and at most the sum of the other two)",
                m.as_slice()
            ),
        ));
    }
    let m = motion(payload_pose, payload_twist, payload_accel, "payload_")?;
    let g = match convert::opt(gravity_m_s2, |v| convert::vector(v, "gravity_m_s2", " m/s²", 3))? {
        Some(g) => Vector3::new(g[0], g[1], g[2]),
        None => Vector3::new(0.0, 0.0, -9.81),
    };
    let r = m.pose.rotation.matrix();
    let in_root = r * inertia * r.transpose();
    let w = required_payload_wrench(
        mass,
        &in_root,
        &m.linear_acceleration,
        &m.angular_velocity,
        &m.angular_acceleration,
        &g,
    );
    Ok(convert::array1(py, w.as_slice()))
}
