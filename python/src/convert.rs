//! Conversions between Python values and the library's: arrays of floats, poses as 4×4
//! homogeneous matrices, parameter dicts as TOML tables, errors as `assur.Error`.

use assur::spatial::screw::Pose;
use nalgebra::{Matrix3, Rotation3, Translation3, Vector3};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

use crate::Error;

/// `assur.Error` with the message the command line prints for `e`: the error and its causes
/// joined by ": ".
pub fn error(e: &(dyn std::error::Error + 'static)) -> PyErr {
    let mut text = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        text.push_str(": ");
        text.push_str(&c.to_string());
        cause = c.source();
    }
    Error::new_err(text)
}

/// `assur.Error` with `message`.
pub fn invalid(message: impl Into<String>) -> PyErr {
    Error::new_err(message.into())
}

/// Runs `f`, turning a Rust panic into `assur.Error` (a bug in assur: the interpreter goes on).
pub fn guarded<T>(f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "(no message)".to_string());
            Err(invalid(format!(
                "internal error (a bug in assur, please report it): panicked: {what}"
            )))
        }
    }
}

/// A 1-D float64 array viewed from `obj`: a contiguous float64 NumPy array as it is (no
/// copy), anything else through `numpy.asarray(obj, dtype=float64)`.
pub fn floats<'py>(obj: &Bound<'py, PyAny>, what: &str) -> PyResult<PyReadonlyArray1<'py, f64>> {
    if let Ok(a) = obj.cast::<PyArray1<f64>>()
        && let Ok(r) = a.try_readonly()
        && r.is_contiguous()
    {
        return Ok(r);
    }
    let py = obj.py();
    let np = py.import("numpy")?;
    let arr = np
        .call_method1("ascontiguousarray", (obj, "float64"))
        .map_err(|e| invalid(format!("{what}: not an array of numbers ({e})")))?;
    let arr = arr
        .cast_into::<PyArray1<f64>>()
        .map_err(|_| invalid(format!("{what}: expected a 1-D array of numbers")))?;
    arr.try_readonly().map_err(|e| invalid(format!("{what}: {e}")))
}

/// `f` of `obj` as a slice of floats ([`floats`]: no copy for a float64 NumPy array).
pub fn with_floats<T>(
    obj: &Bound<'_, PyAny>,
    what: &str,
    f: impl FnOnce(&[f64]) -> PyResult<T>,
) -> PyResult<T> {
    let a = floats(obj, what)?;
    f(a.as_slice().map_err(|e| invalid(format!("{what}: {e}")))?)
}

/// `obj` as exactly `N` finite floats.
pub fn fixed<const N: usize>(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<[f64; N]> {
    with_floats(obj, what, |s| {
        if s.len() != N {
            return Err(invalid(format!("{what} has {} values, expected {N}", s.len())));
        }
        if let Some(i) = s.iter().position(|v| !v.is_finite()) {
            return Err(invalid(format!("{what}[{i}] is {}, not a finite number", s[i])));
        }
        let mut out = [0.0; N];
        out.copy_from_slice(s);
        Ok(out)
    })
}

/// How far a pose's rotation block may be from a rotation (‖RᵀR − I‖ max entry, and det).
const ROTATION_TOLERANCE: f64 = 1e-6;

/// A 4×4 homogeneous matrix as a pose: finite, bottom row `[0, 0, 0, 1]`, rotation block
/// orthonormal with det +1 (to 1e-6).
pub fn pose(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Pose> {
    let m: [f64; 16] = {
        let fast = obj.cast::<PyArray2<f64>>().ok().and_then(|a| {
            let r = a.try_readonly().ok()?;
            (r.shape() == [4, 4] && r.is_c_contiguous()).then(|| {
                let mut m = [0.0; 16];
                m.copy_from_slice(r.as_slice().ok()?);
                Some(m)
            })?
        });
        match fast {
            Some(m) => m,
            None => {
                let np = obj.py().import("numpy")?;
                let flat = np
                    .call_method1("asarray", (obj, "float64"))
                    .and_then(|a| {
                        let shape: Vec<usize> = a.getattr("shape")?.extract()?;
                        if shape != [4, 4] {
                            let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
                            return Err(invalid(format!(
                                "{what} has shape ({}), expected a 4x4 homogeneous matrix",
                                dims.join(", ")
                            )));
                        }
                        a.call_method0("ravel")
                    })
                    .map_err(|e| {
                        if e.is_instance_of::<Error>(obj.py()) {
                            e
                        } else {
                            invalid(format!("{what}: not a 4x4 array of numbers ({e})"))
                        }
                    })?;
                fixed::<16>(&flat, what)?
            }
        }
    };
    if let Some(i) = m.iter().position(|v| !v.is_finite()) {
        return Err(invalid(format!(
            "{what}[{}, {}] is {}, not a finite number",
            i / 4,
            i % 4,
            m[i]
        )));
    }
    if m[12..] != [0.0, 0.0, 0.0, 1.0] {
        return Err(invalid(format!(
            "{what}: the bottom row is {:?}, expected [0, 0, 0, 1]",
            &m[12..]
        )));
    }
    let r = Matrix3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]);
    let off = (r.transpose() * r - Matrix3::identity()).abs().max();
    if off > ROTATION_TOLERANCE || (r.determinant() - 1.0).abs() > ROTATION_TOLERANCE {
        return Err(invalid(format!(
            "{what}: the upper-left 3x3 block is not a rotation (|RᵀR − I| = {off:.1e}, det = {:.6})",
            r.determinant()
        )));
    }
    Ok(Pose::from_parts(
        Translation3::new(m[3], m[7], m[11]),
        Rotation3::from_matrix_unchecked(r),
    ))
}

/// A pose as a new 4×4 NumPy array.
pub fn pose_array<'py>(py: Python<'py>, p: &Pose) -> Bound<'py, PyArray2<f64>> {
    let h = p.to_homogeneous();
    let a = PyArray2::<f64>::zeros(py, [4, 4], false);
    {
        let mut w = a.readwrite();
        let s = w.as_slice_mut().expect("a new array is contiguous");
        for i in 0..4 {
            for j in 0..4 {
                s[4 * i + j] = h[(i, j)];
            }
        }
    }
    a
}

/// A vector as a new NumPy array.
pub fn vector_array<'py>(py: Python<'py>, v: &Vector3<f64>) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v.as_slice())
}

/// A Python value as a TOML value, for a parameter table (`key` names it in errors).
pub fn toml_value(obj: &Bound<'_, PyAny>, key: &str) -> PyResult<toml::Value> {
    if obj.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(obj.extract()?));
    }
    if obj.is_instance_of::<PyInt>() {
        return obj
            .extract::<i64>()
            .map(toml::Value::Integer)
            .map_err(|_| invalid(format!("{key}: the integer {obj} is too large")));
    }
    if obj.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(obj.extract()?));
    }
    if obj.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(obj.extract()?));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        return toml_table(d, key).map(toml::Value::Table);
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        let items: PyResult<Vec<toml::Value>> = obj
            .try_iter()?
            .enumerate()
            .map(|(i, v)| toml_value(&v?, &format!("{key}[{i}]")))
            .collect();
        return items.map(toml::Value::Array);
    }
    // NumPy scalars and arrays: their Python equivalents.
    if obj.hasattr("tolist")? {
        return toml_value(&obj.call_method0("tolist")?, key);
    }
    if obj.is_none() {
        return Err(invalid(format!(
            "{key}: None is not a value (leave the key out for its default)"
        )));
    }
    Err(invalid(format!(
        "{key}: a {} is not a parameter value (numbers, strings, booleans, lists, dicts)",
        obj.get_type().name()?
    )))
}

/// A dict of str keys as a TOML table.
pub fn toml_table(d: &Bound<'_, PyDict>, key: &str) -> PyResult<toml::Table> {
    let mut t = toml::Table::new();
    for (k, v) in d.iter() {
        let k: String = k
            .extract()
            .map_err(|_| invalid(format!("{key}: keys must be strings, got {k}")))?;
        let path = if key.is_empty() {
            k.clone()
        } else {
            format!("{key}.{k}")
        };
        t.insert(k, toml_value(&v, &path)?);
    }
    Ok(t)
}

/// A JSON text as Python objects (`json.loads`): the command line's `--json` values, exactly.
pub fn from_json<'py>(py: Python<'py>, text: &str) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (text,))
}

/// A serialisable value as Python objects, through its JSON form.
pub fn to_python<'py>(py: Python<'py>, v: &impl serde::Serialize) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(v).map_err(|e| invalid(e.to_string()))?;
    from_json(py, &text)
}
