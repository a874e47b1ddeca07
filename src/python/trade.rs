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
use crate::trade::{self, FilterKind, TradeFilter};

/// A whole Monte Carlo study; see `cislunar_nav.trade.monte_carlo`.
#[pyfunction(name = "_monte_carlo")]
pub fn monte_carlo_py<'py>(
    py: Python<'py>,
    system: &PyCr3bp,
    truth: TruthSpec<'py>,
    study: StudySpec<'py>,
) -> PyResult<Bound<'py, PyDict>> {
    let sys = system.inner;
    let cfg = truth.to_internal()?;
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
    let settings = study.settings()?;
    let (seed, first_run, n_runs, n_threads) =
        (study.seed, study.first_run, study.n_runs, study.n_threads);
    let keep_errors = study.keep_errors;
    let runs = interruptible(py, || {
        trade::monte_carlo(
            &sys, &cfg, &fs, &settings, seed, first_run, n_runs, n_threads,
        )
    })?;
    let (nr, nf) = (runs.len(), fs.len());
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
        let ns = runs[0].errors.first().map_or(0, |e| e.len());
        d.set_item(
            "errors",
            Array4::from_shape_fn((nr, nf, ns, 6), |(r, f, k, i)| runs[r].errors[f][k][i])
                .into_pyarray(py),
        )?;
    } else {
        d.set_item("errors", py.None())?;
    }
    Ok(d)
}
