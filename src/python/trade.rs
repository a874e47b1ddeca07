//! Bindings of the Monte Carlo study (`cislunar_nav.trade.monte_carlo`).

use numpy::ndarray::{Array2, Array3, Array4};
use numpy::IntoPyArray;
use pyo3::prelude::*;

use super::interrupt::interruptible;
use pyo3::types::PyDict;

use super::dynamics::PyCr3bp;
use super::errors::input_error;
use super::scenario::{StudySpec, TruthSpec};
use crate::estimator::Estimator;
use crate::filters::{Ekf, FilterModel, MerwePoints, StmMethod, Ukf};
use crate::trade::{self, Errors, FilterKind, TradeFilter};

/// A whole Monte Carlo study; see `cislunar_nav.trade.monte_carlo`.
#[pyfunction(name = "_monte_carlo")]
pub fn monte_carlo_py<'py>(
    py: Python<'py>,
    system: &PyCr3bp,
    truth: TruthSpec<'py>,
    study: StudySpec<'py>,
) -> PyResult<Bound<'py, PyDict>> {
    let (sys, cfg, fs, settings) = study_inputs(system, &truth, &study)?;
    let (seed, first_run, n_runs, n_threads) =
        (study.seed, study.first_run, study.n_runs, study.n_threads);
    let keep_errors = study.keep_errors;
    let runs = interruptible(py, || {
        trade::monte_carlo(
            &sys, &cfg, &fs, &settings, seed, first_run, n_runs, n_threads,
        )
    })?;
    let (nr, nf) = (runs.len(), fs.len());
    // Metrics first: the histories are then moved out run by run.
    let m = |r: usize, f: usize| &runs[r].metrics[f];
    let d = PyDict::new(py);
    d.set_item(
        "metrics",
        Array3::from_shape_fn((nr, nf, 12), |(r, f, i)| {
            let x = m(r, f);
            if i < 6 {
                x.rms[i]
            } else {
                x.max_abs[i - 6]
            }
        })
        .into_pyarray(py),
    )?;
    d.set_item(
        "nees_mean",
        Array2::from_shape_fn((nr, nf), |(r, f)| m(r, f).nees_mean).into_pyarray(py),
    )?;
    d.set_item(
        "nees_inside",
        Array2::from_shape_fn((nr, nf), |(r, f)| m(r, f).nees_inside).into_pyarray(py),
    )?;
    d.set_item(
        "diverged",
        Array2::from_shape_fn((nr, nf), |(r, f)| m(r, f).diverged).into_pyarray(py),
    )?;
    if keep_errors {
        d.set_item("errors", errors_array(py, runs, nf)?)?;
    } else {
        d.set_item("errors", py.None())?;
    }
    Ok(d)
}

/// What the core's study takes: the dynamics, the truth, the filters and the settings.
fn study_inputs(
    system: &PyCr3bp,
    truth: &TruthSpec<'_>,
    study: &StudySpec<'_>,
) -> PyResult<(
    crate::dynamics::Cr3bp,
    crate::simulation::SimulationConfig,
    Vec<TradeFilter>,
    trade::TradeSettings,
)> {
    let sys = system.inner;
    let cfg = truth.to_internal()?;
    let fs = study_filters(&sys, &cfg, truth, study)?;
    Ok((sys, cfg, fs, study.settings()?))
}

/// The study's filters, built from its spec (observers and estimators in the order of
/// their filter names).
fn study_filters(
    sys: &crate::dynamics::Cr3bp,
    cfg: &crate::simulation::SimulationConfig,
    truth: &TruthSpec<'_>,
    study: &StudySpec<'_>,
) -> PyResult<Vec<TradeFilter>> {
    let sys = *sys;
    let model = FilterModel {
        sys,
        noise: cfg.noise,
        process_sigma: study.process_sigma,
        q: None,
        r: None,
        tol: truth.tolerances(),
    };
    let mut obs = study.observers.iter();
    let mut ests = study.estimators.iter();
    let mut fs = Vec::with_capacity(study.filters.len());
    for kind in study.filter_kinds()? {
        fs.push(match kind {
            FilterKind::Hinf => {
                let o = obs.next().ok_or_else(|| {
                    input_error("filters: more 'hinf' entries than observers".to_string())
                })?;
                TradeFilter::Hinf(o.inner.clone())
            }
            FilterKind::Ekf => TradeFilter::Ekf(Ekf {
                model,
                stm: StmMethod::default(),
            }),
            FilterKind::Ukf => {
                let (alpha, beta, kappa) = study.sigma_points;
                TradeFilter::Ukf(Ukf {
                    model,
                    points: MerwePoints::new(alpha, beta, kappa)?,
                })
            }
            FilterKind::Estimator => {
                let e = ests.next().ok_or_else(|| {
                    input_error("filters: more 'estimator' entries than estimators".to_string())
                })?;
                TradeFilter::Estimator(Estimator::new(model, e.to_internal()?)?)
            }
        });
    }
    if ests.next().is_some() {
        return Err(input_error(
            "estimators: more estimators than 'estimator' filters".to_string(),
        ));
    }
    if obs.next().is_some() {
        return Err(input_error(
            "observers: more observers than 'hinf' filters".to_string(),
        ));
    }
    Ok(fs)
}

/// Per-phase seconds of a study's runs on the calling thread (`trade::time_study`), for the
/// benchmarks' per-sample budget.
#[pyfunction(name = "_time_study")]
pub fn time_study_py<'py>(
    py: Python<'py>,
    system: &PyCr3bp,
    truth: TruthSpec<'py>,
    study: StudySpec<'py>,
) -> PyResult<Bound<'py, PyDict>> {
    let (sys, cfg, fs, settings) = study_inputs(system, &truth, &study)?;
    let (seed, first_run) = (study.seed, study.first_run);
    let end = first_run.saturating_add(study.n_runs);
    let t = interruptible(py, || {
        trade::time_study(&sys, &cfg, &fs, &settings, seed, first_run..end)
    })?;
    let d = PyDict::new(py);
    d.set_item("samples", t.samples)?;
    d.set_item("study", t.study)?;
    d.set_item("truth", t.truth)?;
    d.set_item("bookkeeping", t.bookkeeping)?;
    d.set_item("filters", t.filters)?;
    d.set_item("metrics", t.metrics)?;
    Ok(d)
}

/// Runs per lockstep group of a study (`trade::group_size`), for `study_memory`.
#[pyfunction(name = "_study_group_size")]
pub fn study_group_size_py(n_runs: u64, n_threads: usize, n_samples: usize) -> u64 {
    trade::group_size(n_runs, n_threads, n_samples)
}

/// The kept error histories as one (runs, filters, kept samples, 6) array of their own type,
/// filled run by run while each run's own copy is dropped, so that the peak is one copy of
/// the histories, not two.
fn errors_array<'py>(
    py: Python<'py>,
    runs: Vec<trade::RunResult>,
    nf: usize,
) -> PyResult<Bound<'py, PyAny>> {
    let nr = runs.len();
    let ns = runs[0].errors.first().map_or(0, |e| e.len());
    let single = matches!(runs[0].errors.first(), Some(Errors::F32(_)));
    macro_rules! fill {
        ($t:ty, $variant:ident, $conv:expr) => {{
            let mut a = Array4::<$t>::zeros((nr, nf, ns, 6));
            for (r, run) in runs.into_iter().enumerate() {
                for (f, e) in run.errors.into_iter().enumerate() {
                    if let Errors::$variant(v) = e {
                        for (k, row) in v.iter().enumerate() {
                            for i in 0..6 {
                                a[[r, f, k, i]] = $conv(row, i);
                            }
                        }
                    }
                }
            }
            a.into_pyarray(py).into_any()
        }};
    }
    Ok(if single {
        fill!(f32, F32, |row: &[f32; 6], i: usize| row[i])
    } else {
        fill!(f64, F64, |row: &nalgebra::Vector6<f64>, i: usize| row[i])
    })
}
