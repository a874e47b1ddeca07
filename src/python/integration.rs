//! Bindings of the integrators: `_propagate` (the core of `cislunar_nav.propagate`),
//! `_propagate_batch`, and the built-in event descriptions.

use nalgebra::{SVector, Vector6};
use numpy::ndarray::{Array1, Array2};
use numpy::{AllowTypeChange, IntoPyArray, PyArray2, PyArrayLike1, PyArrayLike2};
use pyo3::prelude::*;

use super::interrupt::{interruptible, interruptible_here};
use pyo3::types::PyDict;

use super::convert::{mats6_out, state6};
use super::dynamics::PyCr3bp;
use super::errors::input_error;
use crate::dynamics::{augment_with_identity, Body, Cr3bp, Variational, STM_DIM};
use crate::integration::{self, Event, EventKind, Method, Solution, Tolerances};
use crate::options::Choice;

/// A built-in event: a scalar function of the state whose zeros the integrator locates.
///
/// Built by `cislunar_nav.events.plane_crossing`, `distance` and `range_extremum`.
///
/// Attributes
/// ----------
/// direction : int
///     −1, 0 or +1: the sign of the event function's slope at a reported zero (0: both).
/// terminal : int
///     Stop at this occurrence (0: never).
#[pyclass(name = "Event", module = "cislunar_nav._core", frozen)]
#[derive(Clone)]
pub struct PyEvent {
    pub inner: Event,
}

#[pymethods]
impl PyEvent {
    /// State component `index` (0..5) crossing `value`.
    #[staticmethod]
    #[pyo3(signature = (index, value, direction = 0, terminal = 0))]
    fn component(index: usize, value: f64, direction: i8, terminal: u32) -> PyResult<Self> {
        Ok(Self {
            inner: Event::new(EventKind::Component { index, value }, direction, terminal)?,
        })
    }

    /// Distance to a primary crossing `radius`.
    #[staticmethod]
    #[pyo3(
        signature = (body, radius, direction = -1, terminal = 0),
        text_signature = "(body, radius, direction=-1, terminal=0)"
    )]
    fn distance(body: &str, radius: f64, direction: i8, terminal: u32) -> PyResult<Self> {
        let body = Body::parse("body", body)?;
        Ok(Self {
            inner: Event::new(EventKind::Distance { body, radius }, direction, terminal)?,
        })
    }

    /// Extremum of the range to a primary (dr/dt = 0); direction +1 finds minima, −1 maxima.
    #[staticmethod]
    #[pyo3(signature = (body, direction = 0, terminal = 0))]
    fn range_extremum(body: &str, direction: i8, terminal: u32) -> PyResult<Self> {
        let body = Body::parse("body", body)?;
        Ok(Self {
            inner: Event::new(EventKind::RangeRate { body }, direction, terminal)?,
        })
    }

    /// +1, −1 or 0.
    #[getter]
    fn direction(&self) -> i8 {
        self.inner.direction
    }

    /// 0 for a recording event, k to stop at the k-th occurrence.
    #[getter]
    fn terminal(&self) -> u32 {
        self.inner.terminal
    }

    /// Value of the event function at a state.
    fn __call__(
        &self,
        system: &PyCr3bp,
        state: PyArrayLike1<'_, f64, AllowTypeChange>,
    ) -> PyResult<f64> {
        let x = state6(&state.as_array().into_dyn(), "state")?;
        Ok(self.inner.g(&system.inner, x.as_slice()))
    }

    fn __repr__(&self) -> String {
        let kind = match self.inner.kind {
            EventKind::Component { index, value } => {
                let names = ["x", "y", "z", "vx", "vy", "vz"];
                format!("plane_crossing({:?}, {value})", names[index])
            }
            EventKind::Distance { body, radius } => {
                format!("distance({:?}, {radius})", body.name().to_lowercase())
            }
            EventKind::RangeRate { body } => {
                format!("range_extremum({:?})", body.name().to_lowercase())
            }
        };
        format!(
            "Event.{kind} [direction={}, terminal={}]",
            self.inner.direction, self.inner.terminal
        )
    }
}

pub(super) fn times(t_eval: &Option<PyArrayLike1<'_, f64, AllowTypeChange>>) -> Option<Vec<f64>> {
    t_eval
        .as_ref()
        .map(|a| a.as_array().iter().copied().collect())
}

/// Puts a solution into the dict that `cislunar_nav.propagate` turns into its result.
pub(super) fn solution_dict<'py, const N: usize>(
    py: Python<'py>,
    sol: &Solution<N>,
    with_stm: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let n = sol.t.len();
    d.set_item("t", Array1::from_vec(sol.t.clone()).into_pyarray(py))?;
    // solve_ivp's layout: y has shape (6, n), one column per output time.
    d.set_item(
        "y",
        Array2::from_shape_fn((6, n), |(i, k)| sol.y[k][i]).into_pyarray(py),
    )?;
    if with_stm {
        let mats: Vec<_> = sol
            .y
            .iter()
            .map(|y| nalgebra::Matrix6::from_column_slice(&y.as_slice()[6..42]))
            .collect();
        d.set_item("stm", mats6_out(py, &mats))?;
    } else {
        d.set_item("stm", py.None())?;
    }
    let te: Vec<_> = sol
        .t_events
        .iter()
        .map(|v| Array1::from_vec(v.clone()).into_pyarray(py))
        .collect();
    let ye: Vec<Bound<'py, PyArray2<f64>>> = sol
        .y_events
        .iter()
        .map(|v| Array2::from_shape_fn((v.len(), 6), |(k, i)| v[k][i]).into_pyarray(py))
        .collect();
    d.set_item("t_events", te)?;
    d.set_item("y_events", ye)?;
    d.set_item("nfev", sol.nfev)?;
    d.set_item("n_steps", sol.n_steps)?;
    d.set_item("status", sol.status.code())?;
    d.set_item("message", sol.status.message())?;
    Ok(d)
}

/// What `cislunar_nav.propagate` passes besides the state and the span.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct PropagateSpec<'py> {
    pub rtol: f64,
    pub atol: f64,
    pub method: String,
    pub stm: bool,
    pub events: Vec<PyRef<'py, PyEvent>>,
    pub max_step: f64,
    pub step: Option<f64>,
}

/// One propagation; see `cislunar_nav.propagate`.
#[pyfunction(name = "_propagate")]
pub fn propagate_py<'py>(
    py: Python<'py>,
    system: &PyCr3bp,
    y0: PyArrayLike1<'py, f64, AllowTypeChange>,
    t_span: (f64, f64),
    t_eval: Option<PyArrayLike1<'py, f64, AllowTypeChange>>,
    options: PropagateSpec<'py>,
) -> PyResult<Bound<'py, PyDict>> {
    let (t0, tf) = t_span;
    let PropagateSpec {
        rtol,
        atol,
        method,
        stm,
        events,
        max_step,
        step,
    } = options;
    let sys: Cr3bp = system.inner;
    let x0: Vector6<f64> = state6(&y0.as_array().into_dyn(), "y0")?;
    sys.check_state(&x0)?;
    let te = times(&t_eval);
    let evs: Vec<Event> = events.iter().map(|e| e.inner).collect();
    let tol = Tolerances {
        rtol,
        atol,
        max_step,
        ..Default::default()
    };
    match Method::parse("method", &method)? {
        Method::Dop853 => {
            if step.is_some() {
                return Err(input_error(
                    "step is for method='RK4'; DOP853 chooses its own steps",
                ));
            }
            if stm {
                let y = augment_with_identity(&x0);
                let sol = interruptible_here(py, || {
                    integration::solve_dop853(
                        &Variational(&sys),
                        t0,
                        y,
                        tf,
                        &tol,
                        te.as_deref(),
                        &evs,
                        &sys,
                    )
                })?;
                solution_dict(py, &sol, true)
            } else {
                let sol = interruptible_here(py, || {
                    integration::solve_dop853(&sys, t0, x0, tf, &tol, te.as_deref(), &evs, &sys)
                })?;
                solution_dict(py, &sol, false)
            }
        }
        Method::Rk4 => {
            let h =
                step.ok_or_else(|| input_error("method='RK4' needs a fixed step: pass step=..."))?;
            if !evs.is_empty() {
                return Err(input_error(
                    "events need method='DOP853' (dense output); RK4 has none",
                ));
            }
            if stm {
                let y: SVector<f64, STM_DIM> = augment_with_identity(&x0);
                let sol = interruptible_here(py, || {
                    integration::solve_rk4(&Variational(&sys), t0, y, tf, h, te.as_deref())
                })?;
                solution_dict(py, &sol, true)
            } else {
                let sol = interruptible_here(py, || {
                    integration::solve_rk4(&sys, t0, x0, tf, h, te.as_deref())
                })?;
                solution_dict(py, &sol, false)
            }
        }
        Method::Taylor => {
            if step.is_some() {
                return Err(input_error(
                    "step is for method='RK4'; the Taylor method chooses its own steps",
                ));
            }
            if !evs.is_empty() {
                return Err(input_error(
                    "events need method='DOP853' (event location); taylor has none",
                ));
            }
            if stm {
                return Err(input_error(
                    "stm=True needs method='DOP853' or 'RK4'; taylor integrates the state only",
                ));
            }
            let sol = interruptible_here(py, || {
                integration::solve_taylor(&sys, t0, x0, tf, &tol, te.as_deref())
            })?;
            solution_dict(py, &sol, false)
        }
    }
}

/// Final states of many initial states (N, 6) propagated in parallel to `tf`.
/// What `cislunar_nav.propagate_batch` passes besides the states and the span.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct BatchSpec {
    pub rtol: f64,
    pub atol: f64,
    pub max_step: f64,
    pub n_threads: Option<usize>,
}

/// Final states of many initial states (N, 6) propagated in parallel to `tf`.
#[pyfunction(name = "_propagate_batch")]
pub fn propagate_batch_py<'py>(
    py: Python<'py>,
    system: &PyCr3bp,
    y0s: PyArrayLike2<'py, f64, AllowTypeChange>,
    t_span: (f64, f64),
    options: BatchSpec,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (t0, tf) = t_span;
    let BatchSpec {
        rtol,
        atol,
        max_step,
        n_threads,
    } = options;
    let sys = system.inner;
    let a = y0s.as_array();
    if a.ncols() != 6 {
        return Err(input_error(format!(
            "y0s must have shape (N, 6), got {:?}",
            a.shape()
        )));
    }
    let mut xs = Vec::with_capacity(a.nrows());
    for (i, row) in a.outer_iter().enumerate() {
        let x = Vector6::from_iterator(row.iter().copied());
        if !x.iter().all(|v| v.is_finite()) {
            return Err(input_error(format!(
                "y0s[{i}] must be finite, got {:?}",
                x.as_slice()
            )));
        }
        sys.check_state(&x)
            .map_err(|e| input_error(format!("y0s[{i}]: {e}")))?;
        xs.push(x);
    }
    let tol = Tolerances {
        rtol,
        atol,
        max_step,
        ..Default::default()
    };
    let out = interruptible(py, || {
        integration::propagate_batch(&sys, &xs, t0, tf, &tol, n_threads, &sys)
    })?;
    Ok(Array2::from_shape_fn((out.len(), 6), |(i, j)| out[i][j]).into_pyarray(py))
}
