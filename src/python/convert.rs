//! Conversions at the NumPy boundary. NumPy arrays are row-major and nalgebra matrices
//! column-major: every copy here indexes explicitly by (row, column), never by raw buffer.

use nalgebra::{Matrix6, SMatrix, Vector6};
use numpy::ndarray::{Array1, Array2, Array3, ArrayViewD};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyOverflowError;
use pyo3::prelude::*;

use super::errors::input_error;

/// A count (a non-negative int) from Python. An int outside usize (negative, or beyond
/// 2⁶⁴ − 1) is an InputError naming `what` and the value, not pyo3's OverflowError; a value
/// that is not an int keeps its TypeError.
pub fn count_arg(v: &Bound<'_, PyAny>, what: &str) -> PyResult<usize> {
    v.extract::<usize>().map_err(|e| {
        if e.is_instance_of::<PyOverflowError>(v.py()) {
            input_error(format!(
                "{what} must be non-negative integers below 2**64, got {v}"
            ))
        } else {
            e
        }
    })
}

/// One 6-state from a (6,) array, checked for finiteness.
pub fn state6(a: &ArrayViewD<'_, f64>, what: &str) -> PyResult<Vector6<f64>> {
    if a.shape() != [6] {
        return Err(input_error(format!(
            "{what} must have shape (6,), got {:?}",
            a.shape()
        )));
    }
    let v = Vector6::from_iterator(a.iter().copied());
    if !v.iter().all(|x| x.is_finite()) {
        return Err(input_error(format!(
            "{what} must be finite, got {:?}",
            v.as_slice()
        )));
    }
    Ok(v)
}

/// States from a (6,) or (N, 6) array. Returns the states and whether the input was one state.
pub fn states6(a: &ArrayViewD<'_, f64>, what: &str) -> PyResult<(Vec<Vector6<f64>>, bool)> {
    match a.shape() {
        [6] => Ok((vec![state6(a, what)?], true)),
        [_, 6] => {
            let mut out = Vec::with_capacity(a.shape()[0]);
            for (i, row) in a.outer_iter().enumerate() {
                let v = Vector6::from_iterator(row.iter().copied());
                if !v.iter().all(|x| x.is_finite()) {
                    return Err(input_error(format!(
                        "{what}[{i}] must be finite, got {:?}",
                        v.as_slice()
                    )));
                }
                out.push(v);
            }
            Ok((out, false))
        }
        s => Err(input_error(format!(
            "{what} must have shape (6,) or (N, 6), got {s:?}"
        ))),
    }
}

/// A (6,) array.
pub fn vec6_out<'py>(py: Python<'py>, v: &Vector6<f64>) -> Bound<'py, PyArray1<f64>> {
    Array1::from_iter(v.iter().copied()).into_pyarray(py)
}

/// An (N, 6) array, one state per row.
pub fn rows6_out<'py>(py: Python<'py>, v: &[Vector6<f64>]) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((v.len(), 6), |(i, j)| v[i][j]).into_pyarray(py)
}

/// An (R, C) array from a nalgebra matrix.
pub fn mat_out<'py, const R: usize, const C: usize>(
    py: Python<'py>,
    m: &SMatrix<f64, R, C>,
) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((R, C), |(i, j)| m[(i, j)]).into_pyarray(py)
}

/// An (N, 6, 6) array from matrices.
pub fn mats6_out<'py>(py: Python<'py>, m: &[Matrix6<f64>]) -> Bound<'py, PyArray3<f64>> {
    Array3::from_shape_fn((m.len(), 6, 6), |(k, i, j)| m[k][(i, j)]).into_pyarray(py)
}

/// The arrays of a run, copied into owned values.
type RunArrays = (Vec<f64>, Vec<Vector6<f64>>, Vec<(bool, bool)>);

pub fn run_arrays(
    t: &PyReadonlyArray1<'_, f64>,
    measurements: &PyReadonlyArray2<'_, f64>,
    visible: &PyReadonlyArray2<'_, bool>,
) -> PyResult<RunArrays> {
    let ts: Vec<f64> = t.as_array().iter().copied().collect();
    let n = ts.len();
    let ym = measurements.as_array();
    if ym.shape() != [n, 6] {
        return Err(input_error(format!(
            "measurements must have shape ({n}, 6), got {:?}",
            ym.shape()
        )));
    }
    let vis = visible.as_array();
    if vis.shape() != [n, 2] {
        return Err(input_error(format!(
            "visible must have shape ({n}, 2), got {:?}",
            vis.shape()
        )));
    }
    let ys = ym
        .outer_iter()
        .map(|r| Vector6::from_iterator(r.iter().copied()))
        .collect();
    let vs = vis.outer_iter().map(|r| (r[0], r[1])).collect();
    Ok((ts, ys, vs))
}

/// The one check of a range box (`crate::range_box::RangeBox::new`), for every Python box.
#[pyfunction(name = "_range_box")]
pub fn range_box_py(r#box: (f64, f64, f64, f64)) -> PyResult<(f64, f64, f64, f64)> {
    let r = crate::range_box::RangeBox::new(r#box.0, r#box.1, r#box.2, r#box.3)?;
    Ok((r.r1_min, r.r1_max, r.r2_min, r.r2_max))
}

/// Refuses a complex NumPy array before it is cast to f64: numpy's cast drops the imaginary
/// part with only a ComplexWarning (the Python side's `_arrays.as_real` does the same).
pub fn reject_complex(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<()> {
    let kind = obj
        .getattr("dtype")
        .and_then(|d| d.getattr("kind"))
        .and_then(|k| k.extract::<String>());
    if matches!(kind.as_deref(), Ok("c")) {
        return Err(input_error(format!(
            "{what} must be real, got a complex array"
        )));
    }
    Ok(())
}
