//! Bindings of the truth simulation and the H∞ observer (`cislunar_nav.simulation`,
//! `cislunar_nav.filters`).

use nalgebra::Vector6;
use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use super::interrupt::interruptible_here;
use pyo3::types::PyDict;

use super::convert::{run_arrays, state6, states6};
use super::dynamics::PyCr3bp;
use super::errors::input_error;
use super::scenario::{matrix6, TruthSpec};
use super::sensing::rows2;
use super::synthesis::ModelSpec;
use crate::bounded_injection::{RangePolicy, Robustness};
use crate::dmc::GaussMarkovAccel;
use crate::model::RangeBox;
use crate::observer::{Discretization, HinfObserver, OneBody};
use crate::options::Choice;
use crate::sensing::range::RangeSettings;
use crate::sensing::visibility::{DROPPED, EARTH_HIDDEN, MOON_HIDDEN};
use crate::simulation;

/// Checks a scenario's truth as the core will run it (options parsed, values against the
/// dynamics), without running it: `Scenario` calls this when it is built.
#[pyfunction(name = "_check_truth")]
pub fn check_truth_py(system: &PyCr3bp, truth: TruthSpec<'_>) -> PyResult<()> {
    Ok(truth.to_internal()?.validate(&system.inner)?)
}

/// The fixed initial estimate x(0) − x̃(0) of a scenario's filters, x(0) the truth's first
/// state (`SimulationConfig::first_state`): `Scenario.x0_hat`.
#[pyfunction(name = "_initial_estimate")]
pub fn initial_estimate_py<'py>(
    py: Python<'py>,
    system: &PyCr3bp,
    truth: TruthSpec<'py>,
    x0_error: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
    let cfg = truth.to_internal()?;
    cfg.validate(&system.inner)?;
    let e = state6(&x0_error.as_array().into_dyn(), "x0_error")?;
    let x = crate::trade::fixed_estimate(&cfg, &e)?;
    Ok(Array1::from_iter(x.iter().copied()).into_pyarray(py))
}

/// One truth run; see `cislunar_nav.simulation.simulate`.
#[pyfunction(name = "_simulate")]
pub fn simulate_py<'py>(
    py: Python<'py>,
    system: &PyCr3bp,
    truth: TruthSpec<'py>,
    seed: u64,
    run: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let sys = system.inner;
    let cfg = truth.to_internal()?;
    let tr = interruptible_here(py, || simulation::simulate(&sys, &cfg, seed, run))?;
    let n = tr.t.len();
    let d = PyDict::new(py);
    d.set_item("t", Array1::from_vec(tr.t).into_pyarray(py))?;
    d.set_item(
        "states",
        Array2::from_shape_fn((n, 6), |(k, i)| tr.states[k][i]).into_pyarray(py),
    )?;
    d.set_item(
        "process",
        Array2::from_shape_fn((tr.process.len(), 3), |(k, i)| tr.process[k][i]).into_pyarray(py),
    )?;
    d.set_item(
        "measurements",
        Array2::from_shape_fn((n, 6), |(k, i)| tr.measurements[k][i]).into_pyarray(py),
    )?;
    d.set_item(
        "visibility",
        Array1::from_vec(tr.visibility).into_pyarray(py),
    )?;
    d.set_item(
        "sigmas",
        Array2::from_shape_fn((n, 2), |(k, i)| {
            if i == 0 {
                tr.sigmas[k].0
            } else {
                tr.sigmas[k].1
            }
        })
        .into_pyarray(py),
    )?;
    d.set_item(
        "ranges",
        Array2::from_shape_fn((n, 2), |(k, i)| {
            if i == 0 {
                tr.ranges[k].r1
            } else {
                tr.ranges[k].r2
            }
        })
        .into_pyarray(py),
    )?;
    d.set_item(
        "one_minus_c2",
        Array1::from_iter(tr.ranges.iter().map(|r| r.one_minus_c2)).into_pyarray(py),
    )?;
    d.set_item(
        "range_status",
        Array1::from_iter(tr.ranges.iter().map(|r| r.status as u8)).into_pyarray(py),
    )?;
    d.set_item("earth_hidden_mask", EARTH_HIDDEN)?;
    d.set_item("moon_hidden_mask", MOON_HIDDEN)?;
    d.set_item("dropped_mask", DROPPED)?;
    Ok(d)
}

/// The paper's numbers (`src/paper.rs`), for `cislunar_nav.paper`.
#[pyfunction(name = "_paper")]
pub fn paper_py(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    use crate::paper;
    let d = PyDict::new(py);
    d.set_item("MU", paper::MU)?;
    d.set_item("X0", paper::X0.to_vec())?;
    d.set_item("X0_ERROR", paper::X0_ERROR.to_vec())?;
    let b = paper::TABLE_I;
    d.set_item("TABLE_I", (b.r1_min, b.r1_max, b.r2_min, b.r2_max))?;
    d.set_item("ETA_ARCSEC", paper::ETA_ARCSEC)?;
    d.set_item("REVOLUTION", paper::REVOLUTION)?;
    d.set_item("PERIOD", paper::PERIOD)?;
    Ok(d)
}

/// The constants of the truth models (`src/truth.rs`).
#[pyfunction(name = "_truth_constants")]
pub fn truth_constants_py(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("SUN_MASS", crate::truth::SUN_MASS)?;
    d.set_item("SUN_DISTANCE", crate::truth::SUN_DISTANCE)?;
    d.set_item("KEPLER_SUN_RATE", crate::truth::KEPLER_SUN_RATE)?;
    d.set_item("FAULT_STREAM", crate::sensing::faults::FAULT_STREAM)?;
    Ok(d)
}

/// The settings of an H∞ observer (`filters.HinfObserver`'s, as a dict), read once into the
/// core's.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct ObserverSpec {
    pub range_threshold: f64,
    pub clamp_box: Option<(f64, f64, f64, f64)>,
    pub discretization: String,
    pub one_body: String,
    pub saturation: Option<f64>,
    pub range_policy: String,
    pub range_tolerance: f64,
}

/// The H∞ observer of paper eq. `obs`, built once and held by
/// `cislunar_nav.filters.HinfObserver` (and passed to `_monte_carlo`).
#[pyclass(name = "HinfObserverCore", module = "cislunar_nav._core", frozen)]
pub struct PyHinfObserver {
    pub inner: HinfObserver,
}

#[pymethods]
impl PyHinfObserver {
    /// The observer with gain `L` (6, 6) for the design's LPV model (μ and the noise weights a
    /// saturated injection is measured in); see `filters.HinfObserver`. With `dmc` = (τ, σ_a)
    /// `L` is (9, 6), the gain of a compensated design (`observer::compensated`).
    #[new]
    #[pyo3(signature = (model, L, settings, dmc=None))]
    #[allow(non_snake_case)]
    fn new(
        model: ModelSpec,
        L: PyReadonlyArray2<'_, f64>,
        settings: ObserverSpec,
        dmc: Option<(f64, f64)>,
    ) -> PyResult<Self> {
        let s = settings;
        let clamp = match s.clamp_box {
            Some(b) => Some(RangeBox::new(b.0, b.1, b.2, b.3)?),
            None => None,
        };
        let (l, l_a) = match dmc {
            None => (matrix6(&L, "L")?, None),
            Some(_) => {
                let v = L.as_array();
                if v.shape() != [9, 6] {
                    return Err(input_error(format!(
                        "L of a compensated design must have shape (9, 6), got {:?}",
                        v.shape()
                    )));
                }
                let l = nalgebra::Matrix6::from_fn(|i, j| v[(i, j)]);
                (
                    l,
                    Some(nalgebra::SMatrix::<f64, 3, 6>::from_fn(|i, j| {
                        v[(6 + i, j)]
                    })),
                )
            }
        };
        let mut obs = HinfObserver::new(
            model.to_internal()?,
            l,
            RangeSettings::new(s.range_threshold, None)?,
            clamp,
        )?;
        obs.discretization = Discretization::parse("discretization", &s.discretization)?;
        obs.one_body = OneBody::parse("one_body", &s.one_body)?;
        obs.robust = Robustness::new(
            s.saturation,
            RangePolicy::parse("range_policy", &s.range_policy)?,
            s.range_tolerance,
        )?;
        if let (Some((tau, sigma)), Some(l_a)) = (dmc, l_a) {
            obs = obs.with_dmc(GaussMarkovAccel::new(tau, sigma)?, l_a)?;
        }
        Ok(Self { inner: obs })
    }

    /// The observer over whole arrays; see `cislunar_nav.filters.HinfObserver.run`.
    #[pyo3(signature = (t, measurements, visible, x0_hat, *, rho))]
    fn run<'py>(
        &self,
        py: Python<'py>,
        t: PyReadonlyArray1<'py, f64>,
        measurements: PyReadonlyArray2<'py, f64>,
        visible: PyReadonlyArray2<'py, bool>,
        x0_hat: PyReadonlyArray1<'py, f64>,
        rho: Option<PyReadonlyArray2<'py, f64>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        run_observer(
            py,
            &self.inner,
            (&t, &measurements, &visible),
            &x0_hat,
            (rho.as_ref(), None),
        )
    }

    /// One observer step; see `cislunar_nav.filters.HinfObserver.step`.
    #[pyo3(signature = (x_hat, y, dt, *, visible, rho))]
    fn step<'py>(
        &self,
        py: Python<'py>,
        x_hat: PyReadonlyArray1<'py, f64>,
        y: PyReadonlyArray1<'py, f64>,
        dt: f64,
        visible: (bool, bool),
        rho: Option<(f64, f64)>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let obs = &self.inner;
        let xa = x_hat.as_array();
        // A compensated observer's state is [x; a] (9,).
        let n = if obs.dmc().is_some() { 9 } else { 6 };
        if xa.len() != n {
            return Err(input_error(format!(
                "x_hat must have shape ({n},), got {:?}",
                xa.shape()
            )));
        }
        let x = Vector6::from_iterator(xa.iter().take(6).copied());
        // The length was checked: the accelerations are x_hat[6..9], or zero for a plain one.
        let a = nalgebra::Vector3::from_fn(|i, _| if n == 9 { xa[6 + i] } else { 0.0 });
        if !x.iter().chain(a.iter()).all(|v| v.is_finite()) {
            return Err(input_error("x_hat must be finite"));
        }
        obs.check_estimate(&x)?;
        let ya = y.as_array();
        if ya.len() != 6 {
            return Err(input_error(format!(
                "y must have shape (6,), got {:?}",
                ya.shape()
            )));
        }
        let yv = Vector6::from_iterator(ya.iter().copied());
        crate::sensing::check_measurements(&[yv], &[visible])?;
        let s = obs.select_rho(&x, &yv, visible, rho);
        // A long Δt runs many predictor substeps: let Ctrl-C stop it.
        let (next, a_next) =
            interruptible_here(py, || obs.step_dmc(&x, &a, &yv, visible, (s.rho, None), dt))?;
        let d = PyDict::new(py);
        let out = next.iter().chain(a_next.iter().take(n - 6));
        d.set_item("x", Array1::from_iter(out.copied()).into_pyarray(py))?;
        d.set_item("rho", (s.rho.0, s.rho.1))?;
        d.set_item("status", s.status as u8)?;
        d.set_item("clamped", s.clamped)?;
        d.set_item("rejected", s.rejected)?;
        Ok(d)
    }
}

/// The arrays of one observer run: t, measurements, visible.
pub(crate) type RunInputs<'a, 'py> = (
    &'a PyReadonlyArray1<'py, f64>,
    &'a PyReadonlyArray2<'py, f64>,
    &'a PyReadonlyArray2<'py, bool>,
);

/// Ranges (N, 2) and lines of sight (N, 6) given to an observer run instead of measured.
pub(crate) type RunGiven<'a, 'py> = (
    Option<&'a PyReadonlyArray2<'py, f64>>,
    Option<&'a PyReadonlyArray2<'py, f64>>,
);

/// `obs` over whole arrays, as a dict (x, rho, status, clamped, structured); the lines of
/// sight in `given` are those a scheduled gain is evaluated at.
pub(crate) fn run_observer<'py>(
    py: Python<'py>,
    obs: &HinfObserver,
    (t, measurements, visible): RunInputs<'_, 'py>,
    x0_hat: &PyReadonlyArray1<'py, f64>,
    (rho, los): RunGiven<'_, 'py>,
) -> PyResult<Bound<'py, PyDict>> {
    let (ts, ys, vs) = run_arrays(t, measurements, visible)?;
    let los = match los {
        Some(u) => Some(states6(&u.as_array().into_dyn(), "los")?.0),
        None => None,
    };
    let n = ts.len();
    let given = match rho {
        Some(r) => {
            let a = r.as_array();
            if a.shape() != [n, 2] {
                return Err(input_error(format!(
                    "rho must have shape ({n}, 2), got {:?}",
                    a.shape()
                )));
            }
            Some(rows2(a, "rho")?)
        }
        None => None,
    };
    let x0 = state6(&x0_hat.as_array().into_dyn(), "x0")?;
    let (xs, accels, info) = interruptible_here(py, || {
        obs.run_full(&x0, &ts, &ys, &vs, (given.as_deref(), los.as_deref()))
    })?;
    let d = PyDict::new(py);
    d.set_item(
        "x",
        Array2::from_shape_fn((n, 6), |(k, i)| xs[k][i]).into_pyarray(py),
    )?;
    d.set_item(
        "rho",
        Array2::from_shape_fn(
            (n, 2),
            |(k, i)| if i == 0 { info[k].rho.0 } else { info[k].rho.1 },
        )
        .into_pyarray(py),
    )?;
    d.set_item(
        "status",
        Array1::from_iter(info.iter().map(|s| s.status as u8)).into_pyarray(py),
    )?;
    d.set_item(
        "clamped",
        Array1::from_iter(info.iter().map(|s| s.clamped)).into_pyarray(py),
    )?;
    d.set_item(
        "rejected",
        Array1::from_iter(info.iter().map(|s| s.rejected)).into_pyarray(py),
    )?;
    d.set_item("structured", obs.is_structured())?;
    if obs.dmc().is_some() {
        d.set_item(
            "accel",
            Array2::from_shape_fn((n, 3), |(k, i)| accels[k][i]).into_pyarray(py),
        )?;
    }
    Ok(d)
}
