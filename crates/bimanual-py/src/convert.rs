//! The one conversion layer between Python arguments and Rust values.
//!
//! - Arrays are read by logical index whatever their strides (C or Fortran order, views,
//!   negative steps): C-contiguous float64 input is borrowed as it is, anything else is copied
//!   once in C order into a fallibly reserved buffer.
//! - Only real numbers are numbers: bools, complex, text, bytes, dates, objects and masked
//!   arrays are refused with `ArgumentTypeError` (NumPy integer and float scalars are fine).
//! - Every error names the argument (and the entry, for NaN or infinity).
//! - Outputs whose size comes from the user are allocated through NumPy so that a failed
//!   allocation is a `MemoryError`, never an abort; they are filled through NumPy's safe
//!   read-write borrow.

use std::borrow::Cow;
use std::path::PathBuf;

use bimanual_kinematics::Pose;
use bimanual_kinematics::se3::from_matrix4;
use nalgebra::{Dyn, Matrix4, MatrixViewMut, U1, U6};
use numpy::{
    PyArray1, PyArray2, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArray,
    PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyBool, PyByteArray, PyBytes, PyFloat, PyInt, PyMemoryView, PyString};

use crate::errors::{Kind, error};

/// Rotation blocks of input poses may be off orthonormal by this much (float32 sources).
pub const POSE_TOLERANCE: f64 = 1e-6;

/// Outputs up to this many elements are created directly (their allocation cannot
/// meaningfully fail); larger ones go through `numpy.empty`, which raises `MemoryError`.
const SMALL_OUTPUT: usize = 4096;

pub fn shape_text(shape: &[usize]) -> String {
    match shape {
        [one] => format!("({one},)"),
        _ => format!(
            "({})",
            shape.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(", ")
        ),
    }
}

pub fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "?".into())
}

struct NumpyApi {
    ndarray: Py<PyAny>,
    asarray: Py<PyAny>,
    empty: Py<PyAny>,
    masked: Py<PyAny>,
    generic: Py<PyAny>,
}

fn numpy_api(py: Python<'_>) -> PyResult<&NumpyApi> {
    static API: PyOnceLock<NumpyApi> = PyOnceLock::new();
    API.get_or_try_init(py, || {
        let np = py.import("numpy")?;
        Ok(NumpyApi {
            ndarray: np.getattr("ndarray")?.unbind(),
            asarray: np.getattr("asarray")?.unbind(),
            empty: np.getattr("empty")?.unbind(),
            masked: np.getattr("ma")?.getattr("MaskedArray")?.unbind(),
            generic: np.getattr("generic")?.unbind(),
        })
    })
}

/// Array dtype kinds that hold real numbers: float, signed and unsigned integer.
fn is_real_kind(kind: u8) -> bool {
    matches!(kind, b'f' | b'i' | b'u')
}

fn kind_text(kind: u8) -> &'static str {
    match kind {
        b'b' => "bool",
        b'c' => "complex",
        b'U' | b'S' => "text",
        b'M' | b'm' => "dates or time spans",
        b'O' => "Python objects",
        b'V' => "structured records",
        _ => "non-numeric values",
    }
}

/// `obj` as a float64 NumPy array of real numbers: zero-copy when it already is one.
pub fn float_array<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    if let Ok(a) = obj.cast::<PyArrayDyn<f64>>()
        && !is_masked(obj)?
    {
        return Ok(a.clone());
    }
    let array = real_array(obj, name)?;
    array
        .call_method1("astype", ("float64",))
        .map_err(|e| conversion_error(obj.py(), e, name, obj))?
        .cast_into::<PyArrayDyn<f64>>()
        .map_err(|_| error(Kind::ArgumentType, format!("{name}: could not be read as float64")))
}

fn is_masked(obj: &Bound<'_, PyAny>) -> PyResult<bool> {
    let py = obj.py();
    let api = numpy_api(py)?;
    // A plain ndarray (the common case) is not masked: skip the isinstance call.
    if obj.get_type().is(api.ndarray.bind(py)) {
        return Ok(false);
    }
    obj.is_instance(api.masked.bind(py))
}

/// `obj` as a NumPy array of real numbers (any real dtype, not cast yet).
fn real_array<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Bound<'py, PyUntypedArray>> {
    let py = obj.py();
    let api = numpy_api(py)?;
    if obj.is_instance(api.masked.bind(py))? {
        return Err(error(
            Kind::ArgumentType,
            format!("{name}: masked arrays are not accepted (fill or compress them first, e.g. a.filled(np.nan))"),
        ));
    }
    let array = match obj.cast::<PyUntypedArray>() {
        Ok(a) => a.clone(),
        Err(_) => {
            if obj.is_none() || is_text_or_bytes(obj)? || is_bool(obj) {
                return Err(error(
                    Kind::ArgumentType,
                    format!("{name}: expected an array of real numbers, got {}", type_name(obj)),
                ));
            }
            api.asarray
                .bind(py)
                .call1((obj,))
                .map_err(|e| conversion_error(py, e, name, obj))?
                .cast_into::<PyUntypedArray>()
                .map_err(|_| error(Kind::ArgumentType, format!("{name}: could not be read as an array")))?
        }
    };
    let kind = array.dtype().kind();
    if !is_real_kind(kind) {
        return Err(error(
            Kind::ArgumentType,
            format!(
                "{name}: expected real numbers, got an array of {} (dtype {})",
                kind_text(kind),
                array.dtype()
            ),
        ));
    }
    Ok(array)
}

/// What went wrong while converting `obj`: running out of memory is `OutOfMemoryError`;
/// Ctrl-C and other non-`Exception`s pass through untouched; any other failure (NumPy's type
/// and value errors, or the object's own `__array__` failing) means "not an array of numbers".
fn conversion_error(py: Python<'_>, e: PyErr, name: &str, obj: &Bound<'_, PyAny>) -> PyErr {
    if e.is_instance_of::<pyo3::exceptions::PyMemoryError>(py) {
        return error(
            Kind::OutOfMemory,
            format!("{name}: not enough memory to convert it ({})", e.value(py)),
        );
    }
    if e.is_instance_of::<pyo3::exceptions::PyException>(py) {
        return error(
            Kind::ArgumentType,
            format!(
                "{name}: expected an array of real numbers, got {} ({}: {})",
                type_name(obj),
                e.get_type(py).name().map(|n| n.to_string()).unwrap_or_default(),
                e.value(py)
            ),
        );
    }
    e
}

/// str, bytes, bytearray and byte-format memoryviews: text or raw bytes, not numbers.
fn is_text_or_bytes(obj: &Bound<'_, PyAny>) -> PyResult<bool> {
    if obj.is_instance_of::<PyString>() || obj.is_instance_of::<PyBytes>() || obj.is_instance_of::<PyByteArray>() {
        return Ok(true);
    }
    if obj.is_instance_of::<PyMemoryView>() {
        let format: String = obj.getattr("format")?.extract()?;
        return Ok(matches!(format.as_str(), "B" | "b" | "c"));
    }
    Ok(false)
}

fn readonly<'py>(a: &Bound<'py, PyArrayDyn<f64>>, name: &str) -> PyResult<PyReadonlyArrayDyn<'py, f64>> {
    a.try_readonly()
        .map_err(|e| error(Kind::Argument, format!("{name}: {e}")))
}

/// A reservation of `n` floats that fails with `MemoryError` instead of aborting.
pub fn try_vec(n: usize, what: &str) -> PyResult<Vec<f64>> {
    let mut v = Vec::new();
    v.try_reserve_exact(n).map_err(|_| {
        error(
            Kind::OutOfMemory,
            format!("{what}: cannot allocate {n} numbers ({:.1} GB)", n as f64 * 8.0 / 1e9),
        )
    })?;
    Ok(v)
}

/// The array's values in C order: borrowed when already C-contiguous, else copied once.
fn c_order<'a>(ro: &'a PyReadonlyArrayDyn<'_, f64>, name: &str) -> PyResult<Cow<'a, [f64]>> {
    // NumPy's `as_slice` also accepts Fortran order (memory order, not logical order).
    if ro.is_c_contiguous()
        && let Ok(s) = ro.as_slice()
    {
        return Ok(Cow::Borrowed(s));
    }
    let view = ro.as_array();
    let mut v = try_vec(view.len(), name)?;
    v.extend(view.iter().copied());
    Ok(Cow::Owned(v))
}

/// Which values an array argument may hold.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Values {
    Finite,
    /// ±inf allowed (e.g. unlimited joint limits), NaN not.
    NotNan,
}

fn check_finite(name: &str, shape: &[usize], values: &[f64]) -> PyResult<()> {
    check_values(name, shape, values, Values::Finite)
}

fn check_values(name: &str, shape: &[usize], values: &[f64], allowed: Values) -> PyResult<()> {
    let bad = |v: &f64| match allowed {
        Values::Finite => !v.is_finite(),
        Values::NotNan => v.is_nan(),
    };
    if let Some(i) = values.iter().position(bad) {
        // Report a multi-index so users can find the entry.
        let mut rest = i;
        let mut idx = vec![0; shape.len()];
        for (k, d) in shape.iter().enumerate().rev() {
            idx[k] = rest % d.max(&1);
            rest /= d.max(&1);
        }
        // A scalar has no index to show.
        let entry = if shape.is_empty() {
            name.to_string()
        } else {
            format!(
                "{name}[{}]",
                idx.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(", ")
            )
        };
        return Err(error(
            Kind::NonFinite,
            match allowed {
                Values::Finite => format!("{entry} is {}, which is not a finite number", values[i]),
                Values::NotNan => format!("{entry} is NaN"),
            },
        ));
    }
    Ok(())
}

fn shape_error(name: &str, want: &str, got: &[usize]) -> PyErr {
    error(
        Kind::Shape,
        format!("{name}: expected shape {want}, got {}", shape_text(got)),
    )
}

/// Copies an array of exactly `shape` into `out` (C order), checking every entry is finite.
fn copy_exact(obj: &Bound<'_, PyAny>, name: &str, shape: &[usize], unit: &str, out: &mut [f64]) -> PyResult<()> {
    let a = float_array(obj, name)?;
    if a.shape() != shape {
        return Err(shape_error(name, &format!("{}{unit}", shape_text(shape)), a.shape()));
    }
    // The common case, a C-contiguous float64 array, is copied without NumPy's borrow
    // bookkeeping (a copy under the GIL cannot race with a Rust borrow).
    match a.to_vec() {
        Ok(v) if a.is_c_contiguous() => out.copy_from_slice(&v),
        _ => {
            let ro = readonly(&a, name)?;
            let view = ro.as_array();
            out.iter_mut().zip(view.iter()).for_each(|(o, v)| *o = *v);
        }
    }
    check_finite(name, shape, out)
}

/// An array of exactly `shape` (finite numbers) into `out`, in C order.
pub fn exact_into(obj: &Bound<'_, PyAny>, name: &str, shape: &[usize], unit: &str, out: &mut [f64]) -> PyResult<()> {
    copy_exact(obj, name, shape, unit, out)
}

/// A vector of exactly `out.len()` numbers.
pub fn vector_into(obj: &Bound<'_, PyAny>, name: &str, unit: &str, out: &mut [f64]) -> PyResult<()> {
    let n = out.len();
    copy_exact(obj, name, &[n], unit, out)
}

/// A vector of `n` numbers.
pub fn vector(obj: &Bound<'_, PyAny>, name: &str, unit: &str, n: usize) -> PyResult<Vec<f64>> {
    let mut out = vec![0.0; n];
    vector_into(obj, name, unit, &mut out)?;
    Ok(out)
}

/// A 3x3 matrix.
pub fn matrix3(obj: &Bound<'_, PyAny>, name: &str, unit: &str) -> PyResult<nalgebra::Matrix3<f64>> {
    let mut m = [0.0; 9];
    copy_exact(obj, name, &[3, 3], unit, &mut m)?;
    Ok(nalgebra::Matrix3::from_row_slice(&m))
}

/// A 4x4 homogeneous transform.
pub fn pose(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Pose> {
    let mut m = [0.0; 16];
    copy_exact(obj, name, &[4, 4], " (a 4x4 homogeneous transform, metres)", &mut m)?;
    let mat = Matrix4::from_row_slice(&m);
    from_matrix4(&mat, POSE_TOLERANCE)
        .map_err(|why| error(Kind::Argument, format!("{name}: not a rigid transform: {why}")))
}

/// A (K, 4, 4) array of homogeneous transforms.
pub fn poses(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<Pose>> {
    let batch = batch(obj, name, &[4, 4])?;
    batch
        .values()
        .chunks_exact(16)
        .enumerate()
        .map(|(k, m)| {
            from_matrix4(&Matrix4::from_row_slice(m), POSE_TOLERANCE)
                .map_err(|why| error(Kind::Argument, format!("{name}[{k}]: not a rigid transform: {why}")))
        })
        .collect()
}

/// A batch of shape `(N, *inner)` with finite entries, held in C order (borrowed from the
/// caller's array when it already is C-contiguous float64).
pub struct Batch<'py> {
    guard: PyReadonlyArrayDyn<'py, f64>,
    owned: Option<Vec<f64>>,
    /// N, the number of items.
    pub rows: usize,
}

impl Batch<'_> {
    /// All entries in C order, `rows × inner` of them.
    pub fn values(&self) -> &[f64] {
        match &self.owned {
            Some(v) => v,
            // Only constructed with `owned = None` when the view is C-contiguous.
            None => self.guard.as_slice().unwrap_or(&[]),
        }
    }
}

/// The number of rows N of a batch of shape `(N, *inner)`, checked without reading or copying
/// its values (so an output can be allocated before the input is copied).
pub fn batch_rows(obj: &Bound<'_, PyAny>, name: &str, inner: &[usize]) -> PyResult<usize> {
    let shape = real_array(obj, name)?.shape().to_vec();
    check_batch_shape(name, inner, &shape)?;
    Ok(shape[0])
}

fn check_batch_shape(name: &str, inner: &[usize], shape: &[usize]) -> PyResult<()> {
    if shape.len() != inner.len() + 1 || shape[1..] != *inner {
        let want = format!(
            "(N, {})",
            inner.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(", ")
        );
        return Err(shape_error(name, &want, shape));
    }
    Ok(())
}

/// Reads a batch of shape `(N, *inner)` of finite numbers; N may be 0.
pub fn batch<'py>(obj: &Bound<'py, PyAny>, name: &str, inner: &[usize]) -> PyResult<Batch<'py>> {
    batch_of(obj, name, inner, Values::Finite)
}

/// Reads a batch of shape `(N, *inner)` holding `allowed` values.
pub fn batch_of<'py>(obj: &Bound<'py, PyAny>, name: &str, inner: &[usize], allowed: Values) -> PyResult<Batch<'py>> {
    let a = float_array(obj, name)?;
    let shape = a.shape().to_vec();
    check_batch_shape(name, inner, &shape)?;
    let guard = readonly(&a, name)?;
    let owned = match c_order(&guard, name)? {
        Cow::Borrowed(s) => {
            check_values(name, &shape, s, allowed)?;
            None
        }
        Cow::Owned(v) => {
            check_values(name, &shape, &v, allowed)?;
            Some(v)
        }
    };
    Ok(Batch {
        guard,
        owned,
        rows: shape[0],
    })
}

/// Any-shape array of finite numbers, in C order, with its shape.
pub fn any_shape(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<(Vec<f64>, Vec<usize>)> {
    let a = float_array(obj, name)?;
    let shape = a.shape().to_vec();
    let ro = readonly(&a, name)?;
    let values = c_order(&ro, name)?.into_owned();
    check_finite(name, &shape, &values)?;
    Ok((values, shape))
}

// ---------------------------------------------------------------------------------------------
// Scalars

fn is_bool(obj: &Bound<'_, PyAny>) -> bool {
    obj.is_instance_of::<PyBool>()
        || obj
            .getattr("dtype")
            .ok()
            .and_then(|d| d.getattr("kind").ok())
            .and_then(|k| k.extract::<String>().ok())
            .is_some_and(|k| k == "b")
}

/// A NumPy scalar or 0-d array whose dtype kind is one of `kinds`.
fn numpy_scalar_kind(obj: &Bound<'_, PyAny>) -> PyResult<Option<u8>> {
    let py = obj.py();
    let api = numpy_api(py)?;
    if let Ok(a) = obj.cast::<PyUntypedArray>() {
        return Ok((a.ndim() == 0).then(|| a.dtype().kind()));
    }
    if obj.is_instance(api.generic.bind(py))? {
        let kind: String = obj.getattr("dtype")?.getattr("kind")?.extract()?;
        return Ok(kind.bytes().next());
    }
    Ok(None)
}

/// A real number: a Python int or float, or a NumPy integer or float scalar. Not a bool.
pub fn real(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<f64> {
    let refuse = || {
        error(
            Kind::ArgumentType,
            format!("{name}: expected a real number, got {}", type_name(obj)),
        )
    };
    if obj.is_instance_of::<PyBool>() {
        return Err(refuse());
    }
    if obj.is_instance_of::<PyFloat>() || obj.is_instance_of::<PyInt>() {
        return obj
            .extract::<f64>()
            .map_err(|_| error(Kind::Argument, format!("{name}: {obj} is too large for a float")));
    }
    match numpy_scalar_kind(obj)? {
        Some(k) if is_real_kind(k) => obj.call_method0("__float__")?.extract::<f64>(),
        _ => Err(refuse()),
    }
}

/// A finite real number.
pub fn finite(obj: &Bound<'_, PyAny>, name: &str, unit: &str) -> PyResult<f64> {
    let v = real(obj, name)?;
    if !v.is_finite() {
        return Err(error(
            Kind::NonFinite,
            format!("{name} is {v}{unit}, which is not a finite number"),
        ));
    }
    Ok(v)
}

/// A finite number greater than zero.
pub fn positive(obj: &Bound<'_, PyAny>, name: &str, unit: &str) -> PyResult<f64> {
    let v = finite(obj, name, unit)?;
    if v <= 0.0 {
        return Err(error(
            Kind::Argument,
            format!("{name}: must be positive, got {v:?}{unit}"),
        ));
    }
    Ok(v)
}

/// A whole number: a Python int or a NumPy integer. Not a bool, not a float.
fn integer<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Bound<'py, PyInt>> {
    let refuse = || {
        error(
            Kind::ArgumentType,
            format!("{name}: expected a whole number, got {}", type_name(obj)),
        )
    };
    if obj.is_instance_of::<PyBool>() {
        return Err(refuse());
    }
    if let Ok(i) = obj.cast::<PyInt>() {
        return Ok(i.clone());
    }
    match numpy_scalar_kind(obj)? {
        Some(b'i' | b'u') => Ok(obj.call_method0("__index__")?.cast_into::<PyInt>()?),
        _ => Err(refuse()),
    }
}

/// A whole number in `min..=max`.
pub fn count(obj: &Bound<'_, PyAny>, name: &str, min: usize, max: usize) -> PyResult<usize> {
    let i = integer(obj, name)?;
    let out_of_range = || {
        error(
            Kind::Argument,
            format!("{name}: expected a whole number from {min} to {max}, got {i}"),
        )
    };
    let v: i128 = i.extract().map_err(|_| out_of_range())?;
    if v < min as i128 || v > max as i128 {
        return Err(out_of_range());
    }
    Ok(v as usize)
}

/// A seed: a whole number in 0..2⁶⁴.
pub fn seed(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<u64> {
    let i = integer(obj, name)?;
    i.extract::<u64>().map_err(|_| {
        error(
            Kind::Argument,
            format!("{name}: expected a whole number from 0 to 2**64 - 1, got {i}"),
        )
    })
}

/// A str.
pub fn text(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<String> {
    match obj.cast::<PyString>() {
        Ok(s) => s.to_str().map(str::to_owned).map_err(|_| {
            error(
                Kind::Argument,
                format!("{name}: not valid Unicode text (it holds a lone surrogate)"),
            )
        }),
        Err(_) if obj.is_instance_of::<PyBytes>() => Err(error(
            Kind::ArgumentType,
            format!("{name}: expected str, got bytes (decode it first, e.g. data.decode())"),
        )),
        Err(_) => Err(error(
            Kind::ArgumentType,
            format!("{name}: expected str, got {}", type_name(obj)),
        )),
    }
}

/// Deepest nesting of lists and dicts a TOML value may have.
const MAX_TOML_DEPTH: usize = 8;

/// A scenario value as TOML: bool, whole number, real number, str, a sequence of values or a
/// dict of them (NumPy scalars and arrays too). `name` names it in errors.
pub fn toml_value(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<bimanual_sim::scenario::TomlValue> {
    toml_value_at(obj, name, 0)
}

fn toml_value_at(obj: &Bound<'_, PyAny>, name: &str, depth: usize) -> PyResult<bimanual_sim::scenario::TomlValue> {
    use bimanual_sim::scenario::TomlValue as V;
    if depth > MAX_TOML_DEPTH {
        return Err(error(
            Kind::Argument,
            format!("{name}: nested deeper than {MAX_TOML_DEPTH} levels"),
        ));
    }
    if obj.is_instance_of::<PyBool>() || numpy_scalar_kind(obj)? == Some(b'b') {
        return Ok(V::Boolean(flag(obj, name)?));
    }
    if let Ok(i) = integer(obj, name) {
        return match i.extract::<i64>() {
            Ok(v) => Ok(V::Integer(v)),
            Err(_) => Err(error(Kind::Argument, format!("{name}: {i} does not fit in 64 bits"))),
        };
    }
    if let Ok(x) = real(obj, name) {
        return Ok(V::Float(x));
    }
    if let Ok(s) = obj.cast::<PyString>() {
        return Ok(V::String(s.to_str()?.to_owned()));
    }
    if let Ok(d) = obj.cast::<pyo3::types::PyDict>() {
        let mut table = bimanual_sim::scenario::TomlTable::new();
        for (k, v) in d.iter() {
            let key = text(&k, &format!("{name} (a key)"))?;
            let value = toml_value_at(&v, &format!("{name}.{key}"), depth + 1)?;
            table.insert(key, value);
        }
        return Ok(V::Table(table));
    }
    if let Ok(a) = obj.cast::<PyUntypedArray>() {
        let list = a.call_method0("tolist")?;
        return toml_value_at(&list, name, depth);
    }
    if !is_text_or_bytes(obj)? && obj.hasattr("__len__")? && obj.hasattr("__getitem__")? {
        let n = obj.len()?;
        if n > bimanual_sim::scenario::MAX_VALUE_ITEMS {
            return Err(error(
                Kind::Argument,
                format!(
                    "{name}: {n} entries, more than a scenario value has ({})",
                    bimanual_sim::scenario::MAX_VALUE_ITEMS
                ),
            ));
        }
        let mut items = Vec::with_capacity(n);
        for (i, item) in obj.try_iter()?.enumerate() {
            items.push(toml_value_at(&item?, &format!("{name}[{i}]"), depth + 1)?);
        }
        return Ok(V::Array(items));
    }
    Err(error(
        Kind::ArgumentType,
        format!(
            "{name}: expected a bool, number, str, list or dict for a scenario key, got {}",
            type_name(obj)
        ),
    ))
}

/// A bool (Python or NumPy); not a number or a string.
pub fn flag(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<bool> {
    if obj.is_instance_of::<PyBool>() {
        return obj.extract();
    }
    if numpy_scalar_kind(obj)? == Some(b'b') {
        return obj.call_method0("__bool__")?.extract();
    }
    Err(error(
        Kind::ArgumentType,
        format!("{name}: expected True or False, got {}", type_name(obj)),
    ))
}

/// A file path: str or os.PathLike.
pub fn path(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<PathBuf> {
    let py = obj.py();
    let refuse = || {
        error(
            Kind::ArgumentType,
            format!("{name}: expected a path (str or os.PathLike), got {}", type_name(obj)),
        )
    };
    if obj.is_instance_of::<PyString>() {
        return Ok(PathBuf::from(obj.extract::<String>()?));
    }
    let os = py.import("os")?;
    let fspath = os.call_method1("fspath", (obj,)).map_err(|_| refuse())?;
    let decoded = os.call_method1("fsdecode", (fspath,)).map_err(|_| refuse())?;
    Ok(PathBuf::from(decoded.extract::<String>()?))
}

/// An optional argument: `None` and absent mean the default.
pub fn opt<'py, T>(
    obj: Option<&Bound<'py, PyAny>>,
    f: impl FnOnce(&Bound<'py, PyAny>) -> PyResult<T>,
) -> PyResult<Option<T>> {
    match obj {
        Some(o) if !o.is_none() => f(o).map(Some),
        _ => Ok(None),
    }
}

/// An argument that must be an instance of the pyclass `T`.
pub fn instance<'a, 'py, T: pyo3::PyClass>(
    obj: &'a Bound<'py, PyAny>,
    name: &str,
    class: &str,
) -> PyResult<&'a Bound<'py, T>> {
    obj.cast::<T>().map_err(|_| {
        error(
            Kind::ArgumentType,
            format!("{name}: expected a {class}, got {}", type_name(obj)),
        )
    })
}

// ---------------------------------------------------------------------------------------------
// Outputs

/// A new float64 array of `shape`, zero-filled when small; large ones come from `numpy.empty`
/// (a failed allocation raises `MemoryError`) and the caller must write every element.
pub fn new_array<'py>(py: Python<'py>, shape: &[usize]) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let total = shape
        .iter()
        .try_fold(1usize, |acc, &d| acc.checked_mul(d))
        .filter(|&n| n <= isize::MAX as usize / 8)
        .ok_or_else(|| {
            error(
                Kind::OutOfMemory,
                format!("an output of shape {} is too large", shape_text(shape)),
            )
        })?;
    if total <= SMALL_OUTPUT {
        return Ok(PyArrayDyn::<f64>::zeros(py, shape, false));
    }
    let dims = pyo3::types::PyTuple::new(py, shape)?;
    numpy_api(py)?
        .empty
        .bind(py)
        .call1((dims,))
        .map_err(|e| {
            if e.is_instance_of::<pyo3::exceptions::PyMemoryError>(py) {
                error(
                    Kind::OutOfMemory,
                    format!(
                        "cannot allocate an output of shape {} ({:.1} GB)",
                        shape_text(shape),
                        total as f64 * 8.0 / 1e9
                    ),
                )
            } else {
                e
            }
        })?
        .cast_into::<PyArrayDyn<f64>>()
        .map_err(PyErr::from)
}

/// Fills a freshly made output array through NumPy's read-write borrow.
pub fn fill<T>(a: &Bound<'_, PyArrayDyn<f64>>, f: impl FnOnce(&mut [f64]) -> T) -> PyResult<T> {
    let mut rw = a
        .try_readwrite()
        .map_err(|e| error(Kind::Argument, format!("output array: {e}")))?;
    let s = rw
        .as_slice_mut()
        .map_err(|e| error(Kind::Argument, format!("output array: {e}")))?;
    Ok(f(s))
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

/// A (K, 4, 4) array of poses.
pub fn poses_array<'py>(py: Python<'py>, poses: &[Pose]) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let a = new_array(py, &[poses.len(), 4, 4])?;
    fill(&a, |s| {
        for (p, dst) in poses.iter().zip(s.chunks_exact_mut(16)) {
            write_pose(p, dst);
        }
    })?;
    Ok(a)
}

pub fn pose_array<'py>(py: Python<'py>, p: &Pose) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let mut m = [0.0; 16];
    write_pose(p, &mut m);
    small_array2(py, 4, 4, &m)
}

/// A new (rows, cols) array copied from C-order `values` (small outputs: one allocation, no
/// borrow bookkeeping).
pub fn small_array2<'py>(
    py: Python<'py>,
    rows: usize,
    cols: usize,
    values: &[f64],
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let view = numpy::ndarray::ArrayView2::from_shape((rows, cols), values)
        .map_err(|e| error(Kind::Argument, format!("output array: {e}")))?;
    Ok(PyArray2::from_array(py, &view))
}

/// A C-order (6, n) block of a slice seen as a nalgebra matrix.
pub fn jacobian_view(out: &mut [f64], n: usize) -> MatrixViewMut<'_, f64, U6, Dyn, Dyn, U1> {
    MatrixViewMut::from_slice_with_strides_generic(out, U6, Dyn(n), Dyn(n), U1)
}

/// One (key, value) pair of a mapping.
pub type Item<'py> = (Bound<'py, PyAny>, Bound<'py, PyAny>);

/// The (key, value) pairs of a dict or any other `collections.abc.Mapping` (a
/// `MappingProxyType`, a `ChainMap`), in its order; None if `obj` is not a mapping (callers
/// give their own message). An error only from Python itself: a Ctrl-C landing in the
/// `isinstance` check, or a mapping whose `items()` raises.
pub fn mapping<'py>(obj: &Bound<'py, PyAny>) -> PyResult<Option<Vec<Item<'py>>>> {
    use pyo3::types::{PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
    if let Ok(d) = obj.cast::<PyDict>() {
        return Ok(Some(d.iter().collect()));
    }
    // Arrays, sequences, text and numbers are never mappings: answered by C type checks. Asking
    // `collections.abc` runs Python code, where a Ctrl-C can land; PyO3's own `PyMapping`
    // check would swallow that KeyboardInterrupt as "unraisable" and a 1 kHz loop would go on.
    if obj.cast::<numpy::PyUntypedArray>().is_ok()
        || obj.cast::<PyList>().is_ok()
        || obj.cast::<PyTuple>().is_ok()
        || obj.cast::<PyString>().is_ok()
        || obj.cast::<PyFloat>().is_ok()
        || obj.cast::<PyInt>().is_ok()
    {
        return Ok(None);
    }
    static MAPPING: PyOnceLock<Py<PyAny>> = PyOnceLock::new();
    let py = obj.py();
    let abc = MAPPING.get_or_try_init(py, || -> PyResult<Py<PyAny>> {
        Ok(py.import("collections.abc")?.getattr("Mapping")?.unbind())
    })?;
    if !obj.is_instance(abc.bind(py))? {
        return Ok(None);
    }
    obj.call_method0("items")?
        .try_iter()?
        .map(|item| item?.extract())
        .collect::<PyResult<Vec<_>>>()
        .map(Some)
}

pub fn array1<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v)
}

/// A flat buffer handed over to NumPy without a copy, seen with `shape`.
pub fn from_vec<'py>(py: Python<'py>, v: Vec<f64>, shape: &[usize]) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyArray1::from_vec(py, v).reshape(shape)?.into_any())
}
