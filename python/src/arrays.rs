//! NumPy arrays at the boundary: shapes and finiteness checked, errors that
//! name the argument.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// The values of a 1-D float64 array of `n` finite numbers.
pub fn vector<'a>(a: &'a PyReadonlyArray1<'_, f64>, name: &str, n: usize) -> PyResult<&'a [f64]> {
    let s = a.as_slice().map_err(|_| PyValueError::new_err(format!("{name} must be a contiguous array")))?;
    if s.len() != n {
        return Err(PyValueError::new_err(format!("{name} must have shape ({n},), found ({},)", s.len())));
    }
    finite(s, name)?;
    Ok(s)
}

/// The values (row-major) of a 2-D float64 array of `rows x cols` finite numbers.
pub fn matrix<'a>(
    a: &'a PyReadonlyArray2<'_, f64>,
    name: &str,
    rows: Option<usize>,
    cols: usize,
) -> PyResult<&'a [f64]> {
    let shape = a.shape();
    if shape[1] != cols || rows.is_some_and(|r| r != shape[0]) {
        let want = rows.map_or("n".to_string(), |r| r.to_string());
        return Err(PyValueError::new_err(format!(
            "{name} must have shape ({want}, {cols}), found ({}, {})",
            shape[0], shape[1]
        )));
    }
    let s = a.as_slice().map_err(|_| PyValueError::new_err(format!("{name} must be a C-contiguous array")))?;
    finite(s, name)?;
    Ok(s)
}

/// Refuses NaN and infinities, naming the first.
pub fn finite(s: &[f64], name: &str) -> PyResult<()> {
    match s.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(PyValueError::new_err(format!("{name} has a non-finite value ({}) at flat index {i}", s[i]))),
        None => Ok(()),
    }
}

/// A 1-D array of `v`.
pub fn to_vector<'py>(py: Python<'py>, v: Vec<f64>) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_vec(py, v)
}

/// A 2-D array of the row-major `flat` with `cols` columns.
pub fn to_matrix<'py>(py: Python<'py>, flat: Vec<f64>, cols: usize) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let rows = if cols == 0 { 0 } else { flat.len() / cols };
    PyArray1::from_vec(py, flat).reshape([rows, cols])
}
