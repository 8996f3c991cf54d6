//! `bimanual.PayloadTrajectory`: a payload's desired motion on its own (quintic point to point
//! or through timed waypoints), sampled for pose, twist and acceleration.

use bimanual_kinematics::Pose;
use bimanual_kinematics::se3::to_euler_xyz;
use bimanual_kinematics::spline::SplinePose;
use bimanual_kinematics::trajectory::{OrientationPath, PayloadTrajectory, QuinticPose};
use nalgebra::Vector3;
use numpy::PyUntypedArrayMethods;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert;
use crate::errors::{Kind, error};

/// The desired motion at times ``t_s`` (any shape S) as a dict of ``pose`` (S + (4, 4)),
/// ``velocity`` (S + (6,)) [v; ω] and ``acceleration`` (S + (6,)) [a; α], root frame.
pub fn sample_dict<'py>(
    py: Python<'py>,
    trajectory: &PayloadTrajectory,
    t_s: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyDict>> {
    // The outputs first: an impossible size is refused before the input is read.
    let shape = convert::float_array(t_s, "t_s")?.shape().to_vec();
    let with = |tail: &[usize]| -> Vec<usize> { shape.iter().chain(tail).copied().collect() };
    let poses = convert::new_array(py, &with(&[4, 4]))?;
    let vel = convert::new_array(py, &with(&[6]))?;
    let acc = convert::new_array(py, &with(&[6]))?;
    let (times, _) = convert::any_shape(t_s, "t_s")?;
    // In chunks without the GIL, checking for Ctrl-C between them (a review: 3e6 times held
    // the GIL for 1.8 s and ignored Ctrl-C).
    let sample_chunk = |times: &[f64], ps: &mut [f64], vs: &mut [f64], as_: &mut [f64]| {
        for (k, &t) in times.iter().enumerate() {
            let m = trajectory.sample(t);
            convert::write_pose(&m.pose, &mut ps[16 * k..16 * k + 16]);
            vs[6 * k..6 * k + 3].copy_from_slice(m.linear_velocity.as_slice());
            vs[6 * k + 3..6 * k + 6].copy_from_slice(m.angular_velocity.as_slice());
            as_[6 * k..6 * k + 3].copy_from_slice(m.linear_acceleration.as_slice());
            as_[6 * k + 3..6 * k + 6].copy_from_slice(m.angular_acceleration.as_slice());
        }
    };
    const CHUNK: usize = 1 << 16;
    convert::fill(&poses, |ps| {
        convert::fill(&vel, |vs| {
            convert::fill(&acc, |as_| -> PyResult<()> {
                let chunks = times
                    .chunks(CHUNK)
                    .zip(ps.chunks_mut(16 * CHUNK))
                    .zip(vs.chunks_mut(6 * CHUNK).zip(as_.chunks_mut(6 * CHUNK)));
                for ((t, p), (v, a)) in chunks {
                    py.detach(|| sample_chunk(t, p, v, a));
                    py.check_signals()?;
                }
                Ok(())
            })
        })
    })????;
    let d = PyDict::new(py);
    d.set_item("pose", poses)?;
    d.set_item("velocity", vel)?;
    d.set_item("acceleration", acc)?;
    Ok(d)
}

/// x-y-z Euler angles of each pose (rad), each angle unwrapped against the one before it
/// (adding 2π to one angle of an elemental rotation leaves the rotation unchanged), so a path
/// through poses turning past ±180° keeps turning the same way.
fn unwrapped_euler(poses: &[Pose]) -> Vec<Vector3<f64>> {
    let mut out: Vec<Vector3<f64>> = Vec::with_capacity(poses.len());
    for p in poses {
        let mut e = to_euler_xyz(&p.rotation);
        if let Some(prev) = out.last() {
            for k in 0..3 {
                e[k] += std::f64::consts::TAU * ((prev[k] - e[k]) / std::f64::consts::TAU).round();
            }
        }
        out.push(e);
    }
    out
}

/// A payload's desired motion, root frame: ``sample(t_s)`` gives its pose, twist and
/// acceleration. Made by :meth:`quintic` (point to point, at rest at both ends),
/// :meth:`waypoints` (through timed poses, C² smooth) or from a scenario
/// (:attr:`Scenario.trajectory`). Before 0 it holds the start pose, after ``duration_s`` the
/// end pose.
#[pyclass(frozen, module = "bimanual", name = "PayloadTrajectory")]
pub struct PyPayloadTrajectory {
    pub trajectory: PayloadTrajectory,
}

#[pymethods]
impl PyPayloadTrajectory {
    /// Point to point from ``start_pose`` to ``end_pose`` (4x4, root frame) in
    /// ``duration_s`` (s) along a quintic in time (zero velocity and acceleration at both
    /// ends). ``orientation``: ``"euler_xyz"`` (the paper's: x-y-z Euler angles interpolated
    /// each on its own) or ``"geodesic"`` (the shortest rotation, constant axis).
    #[staticmethod]
    #[pyo3(signature = (start_pose, end_pose, duration_s, *, orientation = None),
        text_signature = "(start_pose, end_pose, duration_s, *, orientation='euler_xyz')")]
    fn quintic(
        start_pose: &Bound<'_, PyAny>,
        end_pose: &Bound<'_, PyAny>,
        duration_s: &Bound<'_, PyAny>,
        orientation: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyPayloadTrajectory> {
        let start = convert::pose(start_pose, "start_pose")?;
        let end = convert::pose(end_pose, "end_pose")?;
        let duration = convert::positive(duration_s, "duration_s", " s")?;
        let path = match convert::opt(orientation, |v| convert::text(v, "orientation"))?.as_deref() {
            None | Some("euler_xyz") => OrientationPath::EulerXyz,
            Some("geodesic") => OrientationPath::Geodesic,
            Some(other) => {
                return Err(error(
                    Kind::Argument,
                    format!("orientation: expected \"euler_xyz\" or \"geodesic\", got {other:?}"),
                ));
            }
        };
        let q = QuinticPose::new(start, end, duration, path, None)
            .map_err(|why| error(Kind::Argument, format!("duration_s: {why}")))?;
        Ok(PyPayloadTrajectory { trajectory: q.into() })
    }

    /// Through ``poses`` ((K, 4, 4), root frame) at ``times_s`` ((K,), s, the first 0,
    /// increasing), K ≥ 2: position and x-y-z Euler angles along a C² spline at rest at both
    /// ends (the scenario files' ``[[trajectory.waypoints]]``). Each Euler angle is unwrapped
    /// against the pose before, so a turn through ±180° continues rather than spinning back.
    #[staticmethod]
    fn waypoints(times_s: &Bound<'_, PyAny>, poses: &Bound<'_, PyAny>) -> PyResult<PyPayloadTrajectory> {
        let times = convert::batch(times_s, "times_s", &[])?;
        let poses = convert::poses(poses, "poses")?;
        if poses.len() != times.rows {
            return Err(error(
                Kind::Shape,
                format!("poses: {} poses for {} times_s", poses.len(), times.rows),
            ));
        }
        let positions: Vec<Vector3<f64>> = poses.iter().map(|p| p.translation.vector).collect();
        let spline = SplinePose::new(times.values(), &positions, &unwrapped_euler(&poses))
            .map_err(|why| error(Kind::Argument, format!("waypoints: {why}")))?;
        Ok(PyPayloadTrajectory {
            trajectory: PayloadTrajectory::Waypoints(spline),
        })
    }

    /// Length of the motion (s).
    #[getter]
    fn duration_s(&self) -> f64 {
        self.trajectory.duration_s()
    }

    /// ``root_from_payload`` at the start (4x4).
    #[getter]
    fn start_pose<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
        convert::pose_array(py, self.trajectory.start())
    }

    /// ``root_from_payload`` at the end (4x4).
    #[getter]
    fn end_pose<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
        convert::pose_array(py, self.trajectory.end())
    }

    /// The motion at ``t_s`` (s; a number or an array of any shape S): a dict with ``pose``
    /// (S + (4, 4)), ``velocity`` (S + (6,)) [v; ω] (m/s, rad/s) and ``acceleration``
    /// (S + (6,)) [a; α] (m/s², rad/s²), root frame, at the payload origin.
    fn sample<'py>(&self, py: Python<'py>, t_s: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyDict>> {
        sample_dict(py, &self.trajectory, t_s)
    }

    fn __repr__(&self) -> String {
        let kind = match &self.trajectory {
            PayloadTrajectory::Quintic(_) => "quintic".to_string(),
            PayloadTrajectory::Waypoints(s) => format!("waypoints, {}", s.times_s().len()),
        };
        format!("PayloadTrajectory({kind}, duration_s={})", self.trajectory.duration_s())
    }
}
