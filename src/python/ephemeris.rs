//! Bindings of the ephemeris model (`cislunar_nav.ephemeris`): body states, frame conversions,
//! propagation and multiple shooting. Every call takes an [`EphemerisSpec`] (which ephemeris,
//! its masses, the epoch of t = 0) and its own options as a typed value.

use nalgebra::{Vector3, Vector6};
use numpy::ndarray::{Array2, Array3};
use numpy::{AllowTypeChange, IntoPyArray, PyArray2, PyArray3, PyArrayLike1, PyArrayLike2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::convert::state6;
use super::errors::input_error;
use super::integration::{solution_dict, times};
use super::interrupt::{interruptible, interruptible_here};
use crate::dynamics::{augment_with_identity, Cr3bp};
use crate::ephemeris::dynamics::{EphemerisModel, EphemerisVariational};
use crate::ephemeris::frames::{convert_directions, convert_states, Direction, Origin};
use crate::ephemeris::shooting::{shoot_orbit, ShootingResult, ShootingSettings};
use crate::ephemeris::{Source, SourceKind};
use crate::integration::{self, Tolerances};
use crate::options::Choice;

/// Which ephemeris, with what masses, from which epoch.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct EphemerisSpec {
    /// "spk" or "circular".
    pub source: String,
    /// The kernel (for "spk").
    pub path: Option<String>,
    /// The circular Moon's mass ratio.
    pub mu: f64,
    /// Whether the Sun attracts (SPK only).
    pub sun: bool,
    /// Epoch of t = 0, TDB seconds past J2000.
    pub epoch: f64,
}

impl EphemerisSpec {
    fn open(&self) -> PyResult<Source> {
        let kind = SourceKind::parse("ephemeris source", &self.source)?;
        Ok(Source::open(kind, self.path.as_deref(), self.mu)?)
    }
}

fn rows<const N: usize>(
    a: &PyArrayLike2<'_, f64, AllowTypeChange>,
    what: &str,
) -> PyResult<Vec<nalgebra::SVector<f64, N>>> {
    let v = a.as_array();
    if v.ncols() != N {
        return Err(input_error(format!(
            "{what} must have shape (n, {N}), got {:?}",
            v.shape()
        )));
    }
    v.outer_iter()
        .enumerate()
        .map(|(i, r)| {
            let x = nalgebra::SVector::<f64, N>::from_iterator(r.iter().copied());
            if x.iter().all(|c| c.is_finite()) {
                Ok(x)
            } else {
                Err(input_error(format!(
                    "{what}[{i}] must be finite, got {:?}",
                    x.as_slice()
                )))
            }
        })
        .collect()
}

fn epochs(ets: &PyArrayLike1<'_, f64, AllowTypeChange>) -> Vec<f64> {
    ets.as_array().iter().copied().collect()
}

/// Refuses a non-finite time, named as the caller's model times `t` by its index (the SPK
/// reader panics on a NaN epoch, and `f64::min` over the epochs would pass over it).
fn finite_times(ets: &[f64]) -> PyResult<()> {
    match ets.iter().position(|e| !e.is_finite()) {
        Some(i) => Err(input_error(format!(
            "t[{i}] must be finite, got {}",
            ets[i]
        ))),
        None => Ok(()),
    }
}

/// Refuses a non-finite epoch ([`finite_times`]) and epochs outside the span the ephemeris
/// covers (from their extremes).
fn check_epochs(src: &dyn crate::ephemeris::EphemerisSource, ets: &[f64]) -> PyResult<()> {
    finite_times(ets)?;
    if let (Some(a), Some(b)) = (
        ets.iter().copied().reduce(f64::min),
        ets.iter().copied().reduce(f64::max),
    ) {
        src.check_span(a, b)?;
    }
    Ok(())
}

/// States (n, 3, 6) of the Earth, the Moon and the Sun about the Earth–Moon barycentre at TDB
/// epochs `ets` (DU, DU/TU, ICRF axes).
#[pyfunction(name = "_ephemeris_states")]
pub fn ephemeris_states_py<'py>(
    py: Python<'py>,
    spec: EphemerisSpec,
    ets: PyArrayLike1<'py, f64, AllowTypeChange>,
) -> PyResult<Bound<'py, PyArray3<f64>>> {
    let src = spec.open()?;
    let ets = epochs(&ets);
    finite_times(&ets)?;
    let mut out = Array3::<f64>::zeros((ets.len(), 3, 6));
    for (k, &et) in ets.iter().enumerate() {
        src.as_dyn().check_span(et, et)?;
        let s = src.as_dyn().states(et)?;
        for (b, x) in [s.earth, s.moon, s.sun].iter().enumerate() {
            for i in 0..6 {
                out[(k, b, i)] = x[i];
            }
        }
    }
    Ok(out.into_pyarray(py))
}

/// Frame conversion options.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct ConvertSpec {
    /// "barycentre", "earth" or "moon".
    pub origin: String,
    /// True: inertial → rotating.
    pub to_rotating: bool,
}

fn direction(to_rotating: bool) -> Direction {
    if to_rotating {
        Direction::ToRotating
    } else {
        Direction::ToInertial
    }
}

/// States (n, 6) converted between the inertial frame about the barycentre and the rotating
/// frame about `origin` at epochs `ets`.
#[pyfunction(name = "_ephemeris_convert")]
pub fn ephemeris_convert_py<'py>(
    py: Python<'py>,
    spec: EphemerisSpec,
    ets: PyArrayLike1<'py, f64, AllowTypeChange>,
    states: PyArrayLike2<'py, f64, AllowTypeChange>,
    options: ConvertSpec,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let src = spec.open()?;
    let origin = Origin::parse("origin", &options.origin)?;
    let ets = epochs(&ets);
    let xs: Vec<Vector6<f64>> = rows(&states, "states")?;
    let gm = src.gm(spec.sun);
    check_epochs(src.as_dyn(), &ets)?;
    let out = interruptible(py, || {
        convert_states(
            src.as_dyn(),
            &gm,
            &ets,
            &xs,
            origin,
            direction(options.to_rotating),
        )
    })?;
    Ok(Array2::from_shape_fn((out.len(), 6), |(i, j)| out[i][j]).into_pyarray(py))
}

/// Unit vectors (n, 3) converted between inertial and rotating axes at epochs `ets`.
#[pyfunction(name = "_ephemeris_directions")]
pub fn ephemeris_directions_py<'py>(
    py: Python<'py>,
    spec: EphemerisSpec,
    ets: PyArrayLike1<'py, f64, AllowTypeChange>,
    dirs: PyArrayLike2<'py, f64, AllowTypeChange>,
    to_rotating: bool,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let src = spec.open()?;
    let ets = epochs(&ets);
    let us: Vec<Vector3<f64>> = rows(&dirs, "directions")?;
    let gm = src.gm(spec.sun);
    check_epochs(src.as_dyn(), &ets)?;
    let out = interruptible(py, || {
        convert_directions(src.as_dyn(), &gm, &ets, &us, direction(to_rotating))
    })?;
    Ok(Array2::from_shape_fn((out.len(), 3), |(i, j)| out[i][j]).into_pyarray(py))
}

/// Propagation options.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct EphemerisPropagateSpec {
    pub rtol: f64,
    pub atol: f64,
    pub stm: bool,
    pub max_step: f64,
}

/// One propagation of an inertial state over `t_span` (TU from the epoch); the result is the
/// dict of `cislunar_nav.propagate`.
#[pyfunction(name = "_ephemeris_propagate")]
pub fn ephemeris_propagate_py<'py>(
    py: Python<'py>,
    spec: EphemerisSpec,
    y0: PyArrayLike1<'py, f64, AllowTypeChange>,
    t_span: (f64, f64),
    t_eval: Option<PyArrayLike1<'py, f64, AllowTypeChange>>,
    options: EphemerisPropagateSpec,
) -> PyResult<Bound<'py, PyDict>> {
    let src = spec.open()?;
    let model = EphemerisModel::new(src.as_dyn(), src.gm(spec.sun), spec.epoch)?;
    let (t0, tf) = t_span;
    integration::check_times(t0, tf, None)?;
    model.check_span(t0, tf)?;
    let x0 = state6(&y0.as_array().into_dyn(), "y0")?;
    let te = times(&t_eval);
    let tol = Tolerances {
        rtol: options.rtol,
        atol: options.atol,
        max_step: options.max_step,
        ..Default::default()
    };
    let geometry = Cr3bp::new(model.gm.mu())?;
    if options.stm {
        let y = augment_with_identity(&x0);
        let sol = interruptible_here(py, || {
            let var = EphemerisVariational(model);
            integration::solve_dop853(&var, t0, y, tf, &tol, te.as_deref(), &[], &geometry)
        })?;
        solution_dict(py, &sol, true)
    } else {
        let sol = interruptible_here(py, || {
            integration::solve_dop853(&model, t0, x0, tf, &tol, te.as_deref(), &[], &geometry)
        })?;
        solution_dict(py, &sol, false)
    }
}

/// Final inertial states of many initial states (N, 6), in parallel.
#[pyfunction(name = "_ephemeris_propagate_batch")]
pub fn ephemeris_propagate_batch_py<'py>(
    py: Python<'py>,
    spec: EphemerisSpec,
    y0s: PyArrayLike2<'py, f64, AllowTypeChange>,
    t_span: (f64, f64),
    options: super::integration::BatchSpec,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let src = spec.open()?;
    let model = EphemerisModel::new(src.as_dyn(), src.gm(spec.sun), spec.epoch)?;
    let (t0, tf) = t_span;
    integration::check_times(t0, tf, None)?;
    model.check_span(t0, tf)?;
    let xs: Vec<Vector6<f64>> = rows(&y0s, "y0s")?;
    let tol = Tolerances {
        rtol: options.rtol,
        atol: options.atol,
        max_step: options.max_step,
        ..Default::default()
    };
    let geometry = Cr3bp::new(model.gm.mu())?;
    let out = interruptible(py, || {
        integration::propagate_batch(&model, &xs, t0, tf, &tol, options.n_threads, &geometry)
    })?;
    Ok(Array2::from_shape_fn((out.len(), 6), |(i, j)| out[i][j]).into_pyarray(py))
}

/// Multiple-shooting options and the CR3BP orbit to start from.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct ShootSpec<'py> {
    pub x0: numpy::PyReadonlyArray1<'py, f64>,
    pub period: f64,
    pub mu: f64,
    pub revolutions: usize,
    pub per_revolution: usize,
    pub position_tol: f64,
    pub velocity_tol: f64,
    pub max_iterations: usize,
    pub rtol: f64,
    pub atol: f64,
    pub velocity_scale: f64,
}

fn shooting_dict<'py>(py: Python<'py>, r: &ShootingResult) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item(
        "times",
        numpy::ndarray::Array1::from_vec(r.times.clone()).into_pyarray(py),
    )?;
    d.set_item(
        "states",
        Array2::from_shape_fn((r.states.len(), 6), |(i, j)| r.states[i][j]).into_pyarray(py),
    )?;
    d.set_item(
        "position_defects",
        numpy::ndarray::Array1::from_vec(r.position_defects.clone()).into_pyarray(py),
    )?;
    d.set_item(
        "velocity_defects",
        numpy::ndarray::Array1::from_vec(r.velocity_defects.clone()).into_pyarray(py),
    )?;
    d.set_item("iterations", r.iterations)?;
    Ok(d)
}

/// The CR3BP orbit (x0, period) carried into the ephemeris by multiple shooting.
#[pyfunction(name = "_ephemeris_shoot")]
pub fn ephemeris_shoot_py<'py>(
    py: Python<'py>,
    spec: EphemerisSpec,
    options: ShootSpec<'py>,
) -> PyResult<Bound<'py, PyDict>> {
    let src = spec.open()?;
    let model = EphemerisModel::new(src.as_dyn(), src.gm(spec.sun), spec.epoch)?;
    let orbit = Cr3bp::new(options.mu)?;
    let x0 = state6(&options.x0.as_array().into_dyn(), "x0")?;
    let settings = ShootingSettings {
        revolutions: options.revolutions,
        per_revolution: options.per_revolution,
        position_tol: options.position_tol,
        velocity_tol: options.velocity_tol,
        max_iterations: options.max_iterations,
        tol: Tolerances {
            rtol: options.rtol,
            atol: options.atol,
            ..Default::default()
        },
        velocity_scale: options.velocity_scale,
    };
    let period = options.period;
    let r = interruptible(py, || shoot_orbit(&model, &orbit, &x0, period, &settings))?;
    shooting_dict(py, &r)
}

/// Inertial states at times `ts` of a trajectory given by patch points (times, states).
#[pyfunction(name = "_ephemeris_sample")]
pub fn ephemeris_sample_py<'py>(
    py: Python<'py>,
    spec: EphemerisSpec,
    patch_times: PyArrayLike1<'py, f64, AllowTypeChange>,
    patch_states: PyArrayLike2<'py, f64, AllowTypeChange>,
    ts: PyArrayLike1<'py, f64, AllowTypeChange>,
    options: EphemerisPropagateSpec,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let src = spec.open()?;
    let model = EphemerisModel::new(src.as_dyn(), src.gm(spec.sun), spec.epoch)?;
    let times = epochs(&patch_times);
    let states: Vec<Vector6<f64>> = rows(&patch_states, "patch_states")?;
    if times.len() < 2
        || times.len() != states.len()
        || times
            .windows(2)
            .any(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater))
    {
        return Err(input_error(format!(
            "patch_times must be increasing, at least two, one per state; got {} times and {} states",
            times.len(),
            states.len()
        )));
    }
    model.check_span(times[0], times[times.len() - 1])?;
    let traj = ShootingResult {
        times,
        states,
        position_defects: Vec::new(),
        velocity_defects: Vec::new(),
        iterations: 0,
    };
    let ts = epochs(&ts);
    finite_times(&ts)?;
    let tol = Tolerances {
        rtol: options.rtol,
        atol: options.atol,
        max_step: options.max_step,
        ..Default::default()
    };
    let out = interruptible(py, || traj.states_at(&model, &ts, &tol))?;
    Ok(Array2::from_shape_fn((out.len(), 6), |(i, j)| out[i][j]).into_pyarray(py))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(ephemeris_states_py, m)?)?;
    m.add_function(wrap_pyfunction!(ephemeris_convert_py, m)?)?;
    m.add_function(wrap_pyfunction!(ephemeris_directions_py, m)?)?;
    m.add_function(wrap_pyfunction!(ephemeris_propagate_py, m)?)?;
    m.add_function(wrap_pyfunction!(ephemeris_propagate_batch_py, m)?)?;
    m.add_function(wrap_pyfunction!(ephemeris_shoot_py, m)?)?;
    m.add_function(wrap_pyfunction!(ephemeris_sample_py, m)?)?;
    Ok(())
}
