//! NumPy in, NumPy out: argument conversion with errors that name the argument, and writers
//! that fill freshly allocated output arrays in place.

use bimanual_kinematics::Pose;
use bimanual_kinematics::se3::from_matrix4;
use nalgebra::{Dyn, Matrix4, MatrixViewMut, U1, U6};
use numpy::{PyArray1, PyArray2, PyArray3, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;

use crate::errors::{Kind, error};

/// Rotation blocks of input poses may be off orthonormal by this much (float32 sources).
const POSE_TOLERANCE: f64 = 1e-6;

fn shape_text(shape: &[usize]) -> String {
    match shape {
        [one] => format!("({one},)"),
        _ => format!(
            "({})",
            shape.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(", ")
        ),
    }
}

/// `obj` as a float64 NumPy array: zero-copy when it already is one, else `numpy.asarray`.
pub fn float_array<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    if let Ok(a) = obj.cast::<PyArrayDyn<f64>>() {
        return Ok(a.clone());
    }
    let py = obj.py();
    if obj.is_none() {
        return Err(error(
            Kind::ArgumentType,
            format!("{name}: expected an array of numbers, got None"),
        ));
    }
    if obj.is_instance_of::<pyo3::types::PyString>() || obj.is_instance_of::<pyo3::types::PyBytes>() {
        return Err(error(
            Kind::ArgumentType,
            format!("{name}: expected an array of numbers, got {}", obj.get_type().name()?),
        ));
    }
    static ASARRAY: PyOnceLock<Py<PyAny>> = PyOnceLock::new();
    let asarray = ASARRAY.get_or_try_init(py, || py.import("numpy")?.getattr("asarray").map(Bound::unbind))?;
    let kwargs = pyo3::types::PyDict::new(py);
    kwargs.set_item("dtype", "float64")?;
    match asarray.bind(py).call((obj,), Some(&kwargs)) {
        Ok(a) => a
            .cast_into::<PyArrayDyn<f64>>()
            .map_err(|_| error(Kind::ArgumentType, format!("{name}: could not be read as float64"))),
        Err(e) => Err(error(
            Kind::ArgumentType,
            format!(
                "{name}: expected an array of numbers, got {} ({})",
                obj.get_type().name()?,
                e.value(py)
            ),
        )),
    }
}

/// Copies an array of exactly `shape` into `out` (C order), checking every entry is finite.
fn copy_exact(
    a: &Bound<'_, PyArrayDyn<f64>>,
    name: &str,
    shape: &[usize],
    unit: &str,
    out: &mut [f64],
) -> PyResult<()> {
    if a.shape() != shape {
        return Err(error(
            Kind::Shape,
            format!(
                "{name}: expected shape {}{unit}, got {}",
                shape_text(shape),
                shape_text(a.shape())
            ),
        ));
    }
    let ro = a
        .try_readonly()
        .map_err(|e| error(Kind::Argument, format!("{name}: {e}")))?;
    match ro.as_slice() {
        Ok(s) => out.copy_from_slice(s),
        Err(_) => out.iter_mut().zip(ro.as_array().iter()).for_each(|(o, v)| *o = *v),
    }
    check_finite(name, shape, out)
}

fn check_finite(name: &str, shape: &[usize], values: &[f64]) -> PyResult<()> {
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        // Report a multi-index so users can find the entry.
        let mut rest = i;
        let mut idx = vec![0; shape.len()];
        for (k, d) in shape.iter().enumerate().rev() {
            idx[k] = rest % d.max(&1);
            rest /= d.max(&1);
        }
        let at = idx.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(", ");
        return Err(error(
            Kind::NonFinite,
            format!("{name}[{at}] is {}, which is not a finite number", values[i]),
        ));
    }
    Ok(())
}

/// A vector of exactly `out.len()` numbers.
pub fn vector_into(obj: &Bound<'_, PyAny>, name: &str, unit: &str, out: &mut [f64]) -> PyResult<()> {
    let a = float_array(obj, name)?;
    copy_exact(&a, name, &[out.len()], unit, out)
}

/// A vector of `n` numbers.
pub fn vector(obj: &Bound<'_, PyAny>, name: &str, unit: &str, n: usize) -> PyResult<Vec<f64>> {
    let mut out = vec![0.0; n];
    vector_into(obj, name, unit, &mut out)?;
    Ok(out)
}

/// A 4x4 homogeneous transform.
pub fn pose(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Pose> {
    let mut m = [0.0; 16];
    let a = float_array(obj, name)?;
    copy_exact(&a, name, &[4, 4], " (a 4x4 homogeneous transform, metres)", &mut m)?;
    let mat = Matrix4::from_row_slice(&m);
    from_matrix4(&mat, POSE_TOLERANCE)
        .map_err(|why| error(Kind::Argument, format!("{name}: not a rigid transform: {why}")))
}

/// A batch of shape `(N, *inner)`, copied out in C order; returns the data and N.
pub fn batch(obj: &Bound<'_, PyAny>, name: &str, inner: &[usize]) -> PyResult<(Vec<f64>, usize)> {
    let a = float_array(obj, name)?;
    let shape = a.shape().to_vec();
    if shape.len() != inner.len() + 1 || shape[1..] != *inner {
        let want = format!(
            "(N, {})",
            inner.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(", ")
        );
        return Err(error(
            Kind::Shape,
            format!("{name}: expected shape {want}, got {}", shape_text(&shape)),
        ));
    }
    let mut out = vec![0.0; shape.iter().product()];
    copy_exact(&a, name, &shape, "", &mut out)?;
    Ok((out, shape[0]))
}

/// Row-major 4x4 of a pose into `out[0..16]`.
#[inline]
pub fn write_pose(p: &Pose, out: &mut [f64]) {
    let r = p.rotation.matrix();
    let t = &p.translation.vector;
    for i in 0..3 {
        out[4 * i] = r[(i, 0)];
        out[4 * i + 1] = r[(i, 1)];
        out[4 * i + 2] = r[(i, 2)];
        out[4 * i + 3] = t[i];
    }
    out[12] = 0.0;
    out[13] = 0.0;
    out[14] = 0.0;
    out[15] = 1.0;
}

pub fn pose_array<'py>(py: Python<'py>, p: &Pose) -> Bound<'py, PyArray2<f64>> {
    let a = PyArray2::<f64>::zeros(py, [4, 4], false);
    // SAFETY: the array was just created here, is C-contiguous and not shared.
    write_pose(p, unsafe { a.as_slice_mut() }.expect("fresh array is contiguous"));
    a
}

/// A C-order (6, n) block of a slice seen as a nalgebra matrix.
pub fn jacobian_view(out: &mut [f64], n: usize) -> MatrixViewMut<'_, f64, U6, Dyn, Dyn, U1> {
    MatrixViewMut::from_slice_with_strides_generic(out, U6, Dyn(n), Dyn(n), U1)
}

pub fn zeros2<'py>(py: Python<'py>, rows: usize, cols: usize) -> Bound<'py, PyArray2<f64>> {
    PyArray2::<f64>::zeros(py, [rows, cols], false)
}

pub fn zeros3<'py>(py: Python<'py>, a: usize, b: usize, c: usize) -> Bound<'py, PyArray3<f64>> {
    PyArray3::<f64>::zeros(py, [a, b, c], false)
}

/// An output array every element of which the caller writes before returning it; skips the
/// zero fill that would double the memory traffic of large batches.
pub fn uninit3<'py>(py: Python<'py>, a: usize, b: usize, c: usize) -> Bound<'py, PyArray3<f64>> {
    // SAFETY: f64 has no invalid bit patterns; batch writers fill every element, and on error the
    // array is dropped without being returned.
    unsafe { PyArray3::<f64>::new(py, [a, b, c], false) }
}

pub fn array1<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v)
}

/// Mutable slice of a freshly created (hence contiguous, unshared) output array.
pub fn fresh_slice<'a, T: numpy::Element, D: numpy::ndarray::Dimension>(
    a: &'a Bound<'_, numpy::PyArray<T, D>>,
) -> &'a mut [T] {
    // SAFETY: callers only pass arrays they created themselves and have not shared yet.
    unsafe { a.as_slice_mut() }.expect("fresh array is contiguous")
}
