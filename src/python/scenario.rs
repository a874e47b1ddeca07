//! The scenario as one typed value across the boundary: `Scenario._truth_spec()` builds the
//! dict that [`TruthSpec`] reads (Clarabel.rs's `DefaultSettings` pattern: convert once with
//! `to_internal`), and `trade.monte_carlo` the dict that [`StudySpec`] reads. Options arrive
//! as strings and are parsed by the core ([`crate::options::Choice`]); the checks of values
//! are the core's own constructors'.

use nalgebra::{Matrix6, Vector3};
use numpy::{PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use super::convert::state6;
use super::errors::input_error;
use super::sensing::rows2;
use super::sensing::PyNoiseModel;
use super::simulation::PyHinfObserver;
use crate::dynamics::{Body, Cr3bp};
use crate::ephemeris::truth::EphemerisTruth;
use crate::ephemeris::{Source, SourceKind};
use crate::filters::FilterModel;
use crate::integration::Tolerances;
use crate::options::Choice;
use crate::sensing::faults::MeasurementFaults;
use crate::sensing::noise::{GaussMarkov, NoiseMode, NoiseModel};
use crate::sensing::range::RangeSettings;
use crate::sensing::visibility::VisibilitySettings;
use crate::simulation::{ProcessKind, ProcessNoise, SimulationConfig};
use crate::trade::{ErrorHistory, ErrorPrecision, FilterKind, InitialError, TradeSettings};
use crate::truth::{TruthKind, TruthModel, UnmodeledKind};

/// A noise model held by a Python noise class (`_core.NoiseModel`, built and checked once
/// when the class is constructed); the specs read the core's value from it.
pub struct NoiseSpec(pub NoiseModel);

impl<'a, 'py> FromPyObject<'a, 'py> for NoiseSpec {
    type Error = PyErr;

    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        let m = obj.cast::<PyNoiseModel>().map_err(|_| {
            input_error(format!(
                "noise model must be a cislunar_nav noise model, got {}",
                obj.get_type()
                    .name()
                    .map_or_else(|_| "?".into(), |n| n.to_string())
            ))
        })?;
        Ok(Self(m.get().inner))
    }
}

impl NoiseSpec {
    /// The core's noise model.
    pub fn to_internal(&self) -> PyResult<NoiseModel> {
        Ok(self.0)
    }
}

/// The truth of a scenario in the core's units (DU, TU, rad, DU/TU²).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct TruthSpec<'py> {
    pub x0: PyReadonlyArray1<'py, f64>,
    pub duration: f64,
    pub dt: f64,
    pub truth_model: String,
    pub unmodeled_kind: String,
    pub unmodeled_level: f64,
    pub unmodeled_direction: (f64, f64, f64),
    pub los_bias: f64,
    pub los_bias_body: String,
    pub student_t_dof: Option<f64>,
    pub dropout_probability: f64,
    pub earth_outages: PyReadonlyArray2<'py, f64>,
    pub process_kind: String,
    pub process_level: f64,
    pub noise: NoiseSpec,
    pub mode: String,
    pub correlation_time: Option<f64>,
    pub earth_radius: f64,
    pub moon_radius: f64,
    pub sun_exclusion: Option<f64>,
    pub sun_phase: f64,
    pub sun_rate: f64,
    pub outages: PyReadonlyArray2<'py, f64>,
    pub range_threshold: f64,
    pub rtol: f64,
    pub atol: f64,
    /// The ephemeris truth's epoch (TDB seconds past J2000) and kernel.
    pub epoch: f64,
    pub ephemeris_path: Option<String>,
}

impl TruthSpec<'_> {
    /// The integration tolerances of the truth (and of the filters' predictions).
    pub fn tolerances(&self) -> Tolerances {
        Tolerances {
            rtol: self.rtol,
            atol: self.atol,
            ..Default::default()
        }
    }

    /// The core's configuration of a truth run.
    pub fn to_internal(&self) -> PyResult<SimulationConfig> {
        let (a, b, c) = self.unmodeled_direction;
        let kind = TruthKind::parse("truth_model", &self.truth_model)?;
        let ephemeris = match kind {
            TruthKind::Ephemeris => {
                let source = Source::open(SourceKind::Spk, self.ephemeris_path.as_deref(), 0.0)?;
                Some(EphemerisTruth {
                    source,
                    gm: source.gm(true),
                    epoch: self.epoch,
                })
            }
            _ => None,
        };
        let truth = TruthModel::new(
            kind,
            UnmodeledKind::parse("unmodeled_kind", &self.unmodeled_kind)?,
            self.unmodeled_level,
            Vector3::new(a, b, c),
        )?;
        let body = Body::parse("los_bias_body", &self.los_bias_body)?;
        let correlation = match self.correlation_time {
            None => None,
            Some(tau) => Some(GaussMarkov::new(tau, self.dt)?),
        };
        Ok(SimulationConfig {
            x0: state6(&self.x0.as_array().into_dyn(), "x0")?,
            duration: self.duration,
            dt: self.dt,
            process: ProcessNoise::new(
                ProcessKind::parse("process_noise", &self.process_kind)?,
                self.process_level,
            ),
            noise: self.noise.to_internal()?,
            mode: NoiseMode::parse("noise_mode", &self.mode)?,
            correlation,
            visibility: VisibilitySettings {
                earth_radius: self.earth_radius,
                moon_radius: self.moon_radius,
                sun_exclusion: self.sun_exclusion,
                sun_phase: self.sun_phase,
                sun_rate: self.sun_rate,
                outages: rows2(self.outages.as_array(), "outages")?,
                earth_outages: rows2(self.earth_outages.as_array(), "earth_outages")?,
            },
            range: RangeSettings::new(self.range_threshold, None)?,
            tol: self.tolerances(),
            truth,
            faults: MeasurementFaults {
                bias: (self.los_bias != 0.0).then_some((body, self.los_bias)),
                student_t_dof: self.student_t_dof,
                dropout_probability: self.dropout_probability,
            },
            ephemeris,
        })
    }
}

/// What a Monte Carlo study needs besides the truth: runs, filters and their settings.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
#[allow(non_snake_case)]
pub struct StudySpec<'py> {
    pub seed: u64,
    pub first_run: u64,
    pub n_runs: u64,
    /// "hinf", "ekf", "ukf" or "estimator", each "hinf" taking the next of `observers` and
    /// each "estimator" the next of `estimators`.
    pub filters: Vec<String>,
    pub observers: Vec<PyRef<'py, PyHinfObserver>>,
    pub estimators: Vec<super::estimator::EstimatorSpec<'py>>,
    /// x̃(0): x̂(0) = x(0) − x̃(0) with x(0) the truth's first state.
    pub x0_error: PyReadonlyArray1<'py, f64>,
    pub initial_error: String,
    pub P0: PyReadonlyArray2<'py, f64>,
    pub process_sigma: f64,
    /// The UKF's Merwe points (α, β, κ).
    pub sigma_points: (f64, f64, f64),
    pub nees_bounds: (f64, f64),
    pub divergence_threshold: f64,
    pub n_threads: Option<usize>,
    pub keep_errors: bool,
    /// Keep every n-th sample of the error histories.
    pub errors_every: usize,
    /// "float64" or "float32".
    pub errors_dtype: String,
}

impl StudySpec<'_> {
    /// The filter kinds, parsed.
    pub fn filter_kinds(&self) -> PyResult<Vec<FilterKind>> {
        self.filters
            .iter()
            .map(|f| Ok(FilterKind::parse("filters", f)?))
            .collect()
    }

    /// The core's study settings.
    pub fn settings(&self) -> PyResult<TradeSettings> {
        Ok(TradeSettings {
            x0_error: state6(&self.x0_error.as_array().into_dyn(), "x0_error")?,
            initial_error: InitialError::parse("initial_error", &self.initial_error)?,
            p0: matrix6(&self.P0, "P0")?,
            nees_bounds: self.nees_bounds,
            divergence_threshold: self.divergence_threshold,
            errors: ErrorHistory {
                keep: self.keep_errors,
                every: self.errors_every,
                precision: ErrorPrecision::parse("errors_dtype", &self.errors_dtype)?,
            },
        })
    }
}

/// A filter's model as `filters._setup` describes it (`filters.ekf`, `filters.ukf`): the
/// noise model for R, the held-disturbance σ for Q, or constant Q and R, and the tolerances.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
#[allow(non_snake_case)]
pub struct FilterModelSpec<'py> {
    pub noise: NoiseSpec,
    pub process_sigma: f64,
    pub Q: Option<PyReadonlyArray2<'py, f64>>,
    pub R: Option<PyReadonlyArray2<'py, f64>>,
    pub rtol: f64,
    pub atol: f64,
}

impl FilterModelSpec<'_> {
    /// The core's filter model on `sys`.
    pub fn to_internal(&self, sys: Cr3bp) -> PyResult<FilterModel> {
        Ok(FilterModel {
            sys,
            noise: self.noise.to_internal()?,
            process_sigma: self.process_sigma,
            q: self.Q.as_ref().map(|m| matrix6(m, "Q")).transpose()?,
            r: self.R.as_ref().map(|m| matrix6(m, "R")).transpose()?,
            tol: Tolerances {
                rtol: self.rtol,
                atol: self.atol,
                ..Default::default()
            },
        })
    }
}

/// A 6 × 6 matrix from a NumPy array; `what` names it in errors.
pub fn matrix6(m: &PyReadonlyArray2<'_, f64>, what: &str) -> PyResult<Matrix6<f64>> {
    let v = m.as_array();
    if v.shape() != [6, 6] {
        return Err(input_error(format!(
            "{what} must have shape (6, 6), got {:?}",
            v.shape()
        )));
    }
    Ok(Matrix6::from_fn(|i, j| v[(i, j)]))
}
