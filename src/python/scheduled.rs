//! Bindings of the gain-scheduled H2 synthesis (`cislunar_nav.scheduled`).

use nalgebra::{Matrix6, Vector3};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::convert::{mat_out, mats6_out, states6};
use super::errors::input_error;
use super::interrupt::interruptible;
use super::simulation::{run_observer, PyHinfObserver};
use super::synthesis::{problem, scaling_dict, thetas_out, ModelSpec, SynthesisSpec};
use crate::scheduled_gain::{Schedule, ScheduledGain};
use crate::scheduled_synthesis::{fit_information, synthesize_scheduled, OrbitRates};

/// θ = B (φ − φ₀) as `scheduled.Schedule._spec()` describes it: φ₀ (12,) and B (m, 12).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct ScheduleSpec<'py> {
    pub center: PyReadonlyArray1<'py, f64>,
    pub basis: PyReadonlyArray2<'py, f64>,
}

impl ScheduleSpec<'_> {
    fn to_internal(&self) -> PyResult<Schedule> {
        let c: Vec<f64> = self.center.as_array().iter().copied().collect();
        let b: Vec<Vec<f64>> = self
            .basis
            .as_array()
            .outer_iter()
            .map(|r| r.iter().copied().collect())
            .collect();
        Ok(Schedule::new(&c, &b)?)
    }
}

/// (K, 6, 6) matrices; `what` names them in errors.
pub(super) fn matrices6(a: &PyReadonlyArray3<'_, f64>, what: &str) -> PyResult<Vec<Matrix6<f64>>> {
    let v = a.as_array();
    if v.shape()[1..] != [6, 6] {
        return Err(input_error(format!(
            "{what} must have shape (K, 6, 6), got {:?}",
            v.shape()
        )));
    }
    Ok((0..v.shape()[0])
        .map(|k| Matrix6::from_fn(|i, j| v[(k, i, j)]))
        .collect())
}

/// The orbit's rate box (m, 2) and mean θ (m,) for a parameter-dependent P(θ), as
/// `scheduled.synthesize_scheduled` passes them.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct OrbitSpec<'py> {
    pub rates: PyReadonlyArray2<'py, f64>,
    pub theta_mean: PyReadonlyArray1<'py, f64>,
}

impl OrbitSpec<'_> {
    fn to_internal(&self) -> PyResult<OrbitRates> {
        let v = self.rates.as_array();
        if v.shape()[1] != 2 {
            return Err(input_error(format!(
                "rates must have shape (m, 2), got {:?}",
                v.shape()
            )));
        }
        Ok(OrbitRates {
            rates: v.outer_iter().map(|row| (row[0], row[1])).collect(),
            theta_mean: self.theta_mean.as_array().to_vec(),
        })
    }
}

/// Scheduled H2 synthesis; see `cislunar_nav.scheduled.synthesize_scheduled`.
#[pyfunction(name = "_synthesize_scheduled")]
#[pyo3(signature = (model, box_, options, schedule, info, orbit=None))]
pub fn synthesize_scheduled_py<'py>(
    py: Python<'py>,
    model: ModelSpec,
    box_: (f64, f64, f64, f64),
    options: SynthesisSpec<'py>,
    schedule: ScheduleSpec<'py>,
    info: PyReadonlyArray3<'py, f64>,
    orbit: Option<OrbitSpec<'py>>,
) -> PyResult<Bound<'py, PyDict>> {
    let (m, bx, opts) = problem(&model, box_, &options)?;
    let sch = schedule.to_internal()?;
    let n = matrices6(&info, "info")?;
    let orbit = orbit.map(|o| o.to_internal()).transpose()?;
    let design = interruptible(py, || {
        synthesize_scheduled(&m, &bx, &opts, &sch, &n, orbit.as_ref())
    })?;
    let d = PyDict::new(py);
    d.set_item("L", mats6_out(py, &design.gain.l))?;
    d.set_item("P", mat_out(py, &design.p))?;
    d.set_item("P_theta", mats6_out(py, &design.p_theta))?;
    d.set_item("Z", mat_out(py, &design.z))?;
    d.set_item(
        "Z_theta",
        design
            .z_theta
            .iter()
            .map(|z| mat_out(py, z))
            .collect::<Vec<_>>(),
    )?;
    d.set_item("bound", design.bound)?;
    d.set_item("worst_bound", design.worst_bound)?;
    d.set_item("vertices", thetas_out(py, &design.vertices))?;
    d.set_item("status", design.status)?;
    d.set_item("iterations", design.iterations)?;
    d.set_item("solve_time", design.solve_time)?;
    d.set_item("scale_solve", design.scale_solve)?;
    let sc = scaling_dict(py, &design.scaling)?;
    sc.set_item("h2_scale", design.h2_scale)?;
    d.set_item("scaling", sc)?;
    Ok(d)
}

/// The information fit N(θ) on balanced data (`schedule_geometry.fit_information`): θ (K, m),
/// the intensities (K, 6, 6), the corners (C, m), the base (6, 6). Returns
/// (N (m + 1, 6, 6), status).
#[pyfunction(name = "_fit_information")]
#[pyo3(signature = (theta, intensity, corners, base, max_iter=500, tol=1e-8))]
pub fn fit_information_py<'py>(
    py: Python<'py>,
    theta: PyReadonlyArray2<'py, f64>,
    intensity: PyReadonlyArray3<'py, f64>,
    corners: PyReadonlyArray2<'py, f64>,
    base: PyReadonlyArray2<'py, f64>,
    max_iter: u32,
    tol: f64,
) -> PyResult<(Bound<'py, numpy::PyArray3<f64>>, String)> {
    let rows = |a: &PyReadonlyArray2<'py, f64>| -> Vec<Vec<f64>> {
        a.as_array()
            .rows()
            .into_iter()
            .map(|r| r.to_vec())
            .collect()
    };
    let (th, cs) = (rows(&theta), rows(&corners));
    let inten = matrices6(&intensity, "intensity")?;
    let base = super::scenario::matrix6(&base, "base")?;
    let settings = super::synthesis::solve_settings(max_iter, tol)?;
    let (n, status) = interruptible(py, || fit_information(&th, &inten, &cs, &base, &settings))?;
    Ok((mats6_out(py, &n), status))
}

/// θ (N, m) at lines of sight `los` (N, 6) (Earth, Moon), clamped onto the box as the
/// observer does, and whether each row was clamped.
#[pyfunction(name = "_schedule_theta")]
pub fn schedule_theta_py<'py>(
    py: Python<'py>,
    schedule: ScheduleSpec<'py>,
    los: PyReadonlyArray2<'py, f64>,
) -> PyResult<(Bound<'py, PyArray2<f64>>, Vec<bool>)> {
    let sch = schedule.to_internal()?;
    let (rows, _) = states6(&los.as_array().into_dyn(), "los")?;
    let out: Vec<(Vec<f64>, bool)> = rows
        .iter()
        .map(|u| {
            sch.theta(
                &Vector3::new(u[0], u[1], u[2]),
                &Vector3::new(u[3], u[4], u[5]),
            )
        })
        .collect();
    let m = sch.len();
    let th = Array2::from_shape_fn((out.len(), m), |(k, i)| out[k].0[i]).into_pyarray(py);
    Ok((th, out.iter().map(|o| o.1).collect()))
}

/// `observer` with the scheduled gain L(θ) = L[0] + Σ θᵢ L[i], or P(θ)⁻¹(L[0] + Σ θᵢ L[i])
/// with P(θ) = P[0] + Σ θᵢ P[i] when `P` is given; see
/// `cislunar_nav.scheduled.ScheduledDesign.observer`.
#[pyfunction(name = "_schedule_observer")]
#[pyo3(signature = (observer, schedule, L, P=None))]
#[allow(non_snake_case)]
pub fn schedule_observer_py(
    observer: &PyHinfObserver,
    schedule: ScheduleSpec<'_>,
    L: PyReadonlyArray3<'_, f64>,
    P: Option<PyReadonlyArray3<'_, f64>>,
) -> PyResult<PyHinfObserver> {
    let sch = schedule.to_internal()?;
    let terms = matrices6(&L, "L")?;
    let gain = match P {
        Some(p) => ScheduledGain::rational(sch, terms, matrices6(&p, "P")?)?,
        None => ScheduledGain::new(sch, terms)?,
    };
    Ok(PyHinfObserver {
        inner: observer.inner.clone().with_schedule(gain),
    })
}

/// `observer` over whole arrays with a scheduled gain evaluated at the given lines of sight
/// `los` (N, 6), e.g. the truth's; see `cislunar_nav.filters.HinfObserver.run`.
#[pyfunction(name = "_run_with_los")]
pub fn run_with_los_py<'py>(
    py: Python<'py>,
    observer: &PyHinfObserver,
    t: PyReadonlyArray1<'py, f64>,
    measurements: PyReadonlyArray2<'py, f64>,
    visible: PyReadonlyArray2<'py, bool>,
    x0_hat: PyReadonlyArray1<'py, f64>,
    los: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyDict>> {
    run_observer(
        py,
        &observer.inner,
        (&t, &measurements, &visible),
        &x0_hat,
        (None, Some(&los)),
    )
}
