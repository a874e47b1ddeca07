//! Bindings of the native EKF and UKF (`cislunar_nav.filters.ekf` / `ukf` with
//! `backend="rust"`).

use nalgebra::{Matrix6, Vector6};
use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use super::interrupt::interruptible_here;
use pyo3::types::PyDict;

use super::convert::{mats6_out, rows6_out, run_arrays, state6};
use super::dynamics::PyCr3bp;
use super::errors::input_error;
use super::scenario::{matrix6, FilterModelSpec};
use crate::filters::{
    check_filter_inputs, check_innovation, predict_with_stm, Ekf, FilterRun, MerwePoints,
    StmMethod, Ukf,
};
use crate::integration::Tolerances;
use crate::options::Choice;

pub(super) fn run_out<'py>(py: Python<'py>, r: &FilterRun) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("x", rows6_out(py, &r.x))?;
    d.set_item("P", mats6_out(py, &r.p))?;
    d.set_item("nis", Array1::from_vec(r.nis.clone()).into_pyarray(py))?;
    d.set_item(
        "used",
        Array2::from_shape_fn((r.used.len(), 2), |(k, i)| {
            if i == 0 {
                r.used[k].0
            } else {
                r.used[k].1
            }
        })
        .into_pyarray(py),
    )?;
    d.set_item("sqrt_fallbacks", r.sqrt_fallbacks)?;
    Ok(d)
}

/// The arrays of a filter run: the truth's times, measurements and visibility, and the
/// filter's initial estimate and covariance.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
#[allow(non_snake_case)]
pub struct FilterData<'py> {
    pub t: PyReadonlyArray1<'py, f64>,
    pub measurements: PyReadonlyArray2<'py, f64>,
    pub visible: PyReadonlyArray2<'py, bool>,
    pub x0: PyReadonlyArray1<'py, f64>,
    pub P0: PyReadonlyArray2<'py, f64>,
}

/// The owned arrays of a run: x0, P0, t, measurements, visibility.
type RunInputs = (
    Vector6<f64>,
    Matrix6<f64>,
    Vec<f64>,
    Vec<Vector6<f64>>,
    Vec<(bool, bool)>,
);

impl FilterData<'_> {
    /// The arrays, shape-checked and copied (converted once for every binding).
    fn to_internal(&self) -> PyResult<RunInputs> {
        let (ts, ys, vs) = run_arrays(&self.t, &self.measurements, &self.visible)?;
        let x0 = state6(&self.x0.as_array().into_dyn(), "x0")?;
        let p0 = matrix6(&self.P0, "P0")?;
        Ok((x0, p0, ts, ys, vs))
    }
}

/// The native EKF over a truth's arrays; see `cislunar_nav.filters.ekf`.
#[pyfunction(name = "_ekf_run")]
pub fn ekf_run_py<'py>(
    py: Python<'py>,
    system: &PyCr3bp,
    data: FilterData<'py>,
    model: FilterModelSpec<'py>,
    stm: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let model = model.to_internal(system.inner)?;
    let (x0, p0, ts, ys, vs) = data.to_internal()?;
    let f = Ekf {
        model,
        stm: StmMethod::parse("stm", stm)?,
    };
    let r = interruptible_here(py, || f.run(&x0, &p0, &ts, &ys, &vs))?;
    run_out(py, &r)
}

/// The checks of `_ekf_run` and `_ukf_run` without the run: the filterpy references call it so
/// that both backends refuse the same input with the same message.
#[pyfunction(name = "_filter_check")]
#[pyo3(signature = (system, data, model, sigma_points=None))]
pub fn filter_check_py<'py>(
    system: &PyCr3bp,
    data: FilterData<'py>,
    model: FilterModelSpec<'py>,
    sigma_points: Option<(f64, f64, f64)>,
) -> PyResult<()> {
    let model = model.to_internal(system.inner)?;
    let (x0, p0, ts, ys, vs) = data.to_internal()?;
    if let Some((alpha, beta, kappa)) = sigma_points {
        MerwePoints::new(alpha, beta, kappa)?;
    }
    Ok(check_filter_inputs(&model, &x0, &p0, &ts, &ys, &vs)?)
}

/// The native filters' check of an innovation covariance S (3×3 or 6×6), for the filterpy
/// references' updates: an InputError when S is not positive definite to working precision.
#[pyfunction(name = "_innovation_check")]
pub fn innovation_check_py(s: PyReadonlyArray2<'_, f64>) -> PyResult<()> {
    let a = s.as_array();
    let v: Vec<f64> = a.iter().copied().collect();
    match a.shape() {
        [3, 3] => Ok(check_innovation(&nalgebra::Matrix3::from_row_slice(&v))?),
        [6, 6] => Ok(check_innovation(&Matrix6::from_row_slice(&v))?),
        other => Err(input_error(format!("S must be 3×3 or 6×6, got {other:?}"))),
    }
}

/// A state and a 6×6 matrix, as NumPy arrays.
type StatePair<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray2<f64>>);

/// The EKF's prediction of one interval, (x(t + dt), Φ(t + dt, t)), as the native EKF forms
/// it; the filterpy reference calls it so that both use the same F.
#[pyfunction(name = "_ekf_predict")]
#[pyo3(signature = (system, x, dt, *, stm, rtol, atol))]
pub fn ekf_predict_py<'py>(
    py: Python<'py>,
    system: &PyCr3bp,
    x: PyReadonlyArray1<'py, f64>,
    dt: f64,
    stm: &str,
    rtol: f64,
    atol: f64,
) -> PyResult<StatePair<'py>> {
    let tol = Tolerances {
        rtol,
        atol,
        ..Default::default()
    };
    let stm = StmMethod::parse("stm", stm)?;
    let x = state6(&x.as_array().into_dyn(), "x")?;
    if !(dt.is_finite() && dt > 0.0) {
        return Err(input_error(format!(
            "dt must be positive and finite, got {dt}"
        )));
    }
    let (x1, phi) = interruptible_here(py, || {
        predict_with_stm(&system.inner, &tol, &x, &system.inner.jacobian(&x), dt, stm)
    })?;
    Ok((
        Array1::from_iter(x1.iter().copied()).into_pyarray(py),
        Array2::from_shape_fn((6, 6), |(i, j)| phi[(i, j)]).into_pyarray(py),
    ))
}

/// The native UKF over a truth's arrays; see `cislunar_nav.filters.ukf`. `sigma_points` are
/// Merwe's (α, β, κ).
#[pyfunction(name = "_ukf_run")]
pub fn ukf_run_py<'py>(
    py: Python<'py>,
    system: &PyCr3bp,
    data: FilterData<'py>,
    model: FilterModelSpec<'py>,
    sigma_points: (f64, f64, f64),
) -> PyResult<Bound<'py, PyDict>> {
    let model = model.to_internal(system.inner)?;
    let (x0, p0, ts, ys, vs) = data.to_internal()?;
    let (alpha, beta, kappa) = sigma_points;
    let f = Ukf {
        model,
        points: MerwePoints::new(alpha, beta, kappa)?,
    };
    let r = interruptible_here(py, || f.run(&x0, &p0, &ts, &ys, &vs))?;
    run_out(py, &r)
}
