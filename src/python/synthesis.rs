//! Bindings of the LPV model and the H∞ synthesis (`cislunar_nav.model`,
//! `cislunar_nav.synthesis`). Results cross as dicts of NumPy arrays.

use nalgebra::DMatrix;
use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{IntoPyArray, PyArray2, PyReadonlyArray2};
use pyo3::prelude::*;

use super::interrupt::interruptible;
use pyo3::types::PyDict;

use super::convert::{count_arg, mat_out};
use super::errors::input_error;
use super::sensing::noise_model;
use crate::lmi::SolveSettings;
use crate::model::{LpvModel, RangeBox, Theta};
use crate::options::Choice;
use crate::synthesis::{self, Polytope, PolytopeKind, ScaledProblem, SynthesisOptions};

fn model_from(mu: f64, process_weight: f64, kind: &str, params: &[f64]) -> PyResult<LpvModel> {
    Ok(LpvModel::new(
        mu,
        process_weight,
        noise_model(kind, params)?,
    )?)
}

fn box_from(b: (f64, f64, f64, f64)) -> PyResult<RangeBox> {
    Ok(RangeBox::new(b.0, b.1, b.2, b.3)?)
}

fn dmat_out<'py>(py: Python<'py>, m: &DMatrix<f64>) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn(m.shape(), |(i, j)| m[(i, j)]).into_pyarray(py)
}

fn stack_out<'py>(py: Python<'py>, ms: &[DMatrix<f64>]) -> Bound<'py, numpy::PyArray3<f64>> {
    let (r, c) = ms.first().map_or((0, 0), |m| m.shape());
    Array3::from_shape_fn((ms.len(), r, c), |(k, i, j)| ms[k][(i, j)]).into_pyarray(py)
}

fn thetas_out<'py>(py: Python<'py>, v: &[Theta]) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((v.len(), 5), |(k, i)| v[k].to_array()[i]).into_pyarray(py)
}

/// The LPV matrices of eq. `lft_system` at ranges rho (N, 2).
#[pyfunction(name = "_lpv_matrices")]
#[pyo3(signature = (mu, process_weight, noise_kind, noise_params, rho))]
pub fn lpv_matrices_py<'py>(
    py: Python<'py>,
    mu: f64,
    process_weight: f64,
    noise_kind: &str,
    noise_params: Vec<f64>,
    rho: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let m = model_from(mu, process_weight, noise_kind, &noise_params)?;
    let r = rho.as_array();
    if r.ncols() != 2 {
        return Err(input_error(format!(
            "rho must have shape (N, 2), got {:?}",
            r.shape()
        )));
    }
    let n = r.nrows();
    let mut th = Vec::with_capacity(n);
    for (i, row) in r.outer_iter().enumerate() {
        let (r1, r2) = (row[0], row[1]);
        if !(r1.is_finite() && r2.is_finite() && r1 > 0.0 && r2 > 0.0) {
            return Err(input_error(format!(
                "rho[{i}] must be positive and finite, got ({r1}, {r2})"
            )));
        }
        th.push((r1, r2, m.theta(r1, r2)));
    }
    let d = PyDict::new(py);
    d.set_item(
        "theta",
        thetas_out(py, &th.iter().map(|t| t.2).collect::<Vec<_>>()),
    )?;
    d.set_item(
        "A",
        Array3::from_shape_fn((n, 6, 6), |(k, i, j)| m.a(&th[k].2)[(i, j)]).into_pyarray(py),
    )?;
    d.set_item(
        "b",
        Array2::from_shape_fn((n, 6), |(k, i)| m.b(th[k].0, th[k].1)[i]).into_pyarray(py),
    )?;
    d.set_item(
        "C_y",
        Array3::from_shape_fn((n, 6, 6), |(k, i, j)| m.c_y(&th[k].2)[(i, j)]).into_pyarray(py),
    )?;
    d.set_item(
        "d",
        Array2::from_shape_fn((n, 6), |(k, i)| m.d(th[k].0, th[k].1)[i]).into_pyarray(py),
    )?;
    d.set_item(
        "D_w",
        Array3::from_shape_fn((n, 6, 9), |(k, i, j)| m.d_w(&th[k].2)[(i, j)]).into_pyarray(py),
    )?;
    d.set_item("B_w", mat_out(py, &m.b_w()))?;
    d.set_item("C_z", mat_out(py, &m.c_z()))?;
    Ok(d)
}

/// Loosest solver tolerance a synthesis accepts (see `options`).
const MAX_SOLVER_TOL: f64 = 1e-3;

#[allow(clippy::too_many_arguments)]
fn options(
    decay_rate: Option<f64>,
    disk_radius: Option<f64>,
    gain_bound: Option<f64>,
    epsilon: f64,
    polytope: &str,
    segments: (Bound<'_, PyAny>, Bound<'_, PyAny>),
    scale: bool,
    decouple: bool,
    max_iter: u32,
    tol: f64,
) -> PyResult<SynthesisOptions> {
    let segments = (
        count_arg(&segments.0, "segments")?,
        count_arg(&segments.1, "segments")?,
    );
    let polytope = Polytope::new(PolytopeKind::parse("polytope", polytope)?, segments);
    // Clarabel stops when its relative gap and feasibility residuals are below `tol`. The
    // LMIs are posed in balanced units (O(1) entries, margin ε = 1e-7), so residuals of 1e-3
    // still leave the paper's design certified (worst LMI eigenvalue −1e-5, γ within 0.1 %
    // of the 1e-9 optimum); at tol ≥ 1 the starting point passes the test and "Solved" after
    // 0 iterations returned an unstable gain. Above 1e-3 nothing is gained but risk.
    if !(tol.is_finite() && tol > 0.0 && tol <= MAX_SOLVER_TOL) {
        return Err(input_error(format!(
            "tol must be positive and at most {MAX_SOLVER_TOL:e}, got {tol:?}"
        )));
    }
    if max_iter == 0 {
        return Err(input_error("max_iter must be positive"));
    }
    Ok(SynthesisOptions {
        decay_rate,
        disk_radius,
        gain_bound,
        epsilon,
        polytope,
        scale_states: scale,
        decouple,
        settings: SolveSettings { max_iter, tol },
    })
}

fn scaling_dict<'py>(py: Python<'py>, sp: &synthesis::Scaling) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("omega", sp.omega)?;
    d.set_item(
        "T",
        Array1::from_iter(sp.t.iter().copied()).into_pyarray(py),
    )?;
    d.set_item("p", sp.p)?;
    d.set_item("eta", sp.eta)?;
    Ok(d)
}

/// H∞ observer synthesis; see `cislunar_nav.synthesis.synthesize`.
#[pyfunction(name = "_synthesize")]
#[pyo3(signature = (mu, process_weight, noise_kind, noise_params, box_, *, decay_rate, disk_radius,
                    gain_bound, epsilon, polytope, segments, scale, decouple, max_iter, tol))]
#[allow(clippy::too_many_arguments)]
pub fn synthesize_py<'py>(
    py: Python<'py>,
    mu: f64,
    process_weight: f64,
    noise_kind: &str,
    noise_params: Vec<f64>,
    box_: (f64, f64, f64, f64),
    decay_rate: Option<f64>,
    disk_radius: Option<f64>,
    gain_bound: Option<f64>,
    epsilon: f64,
    polytope: &str,
    segments: (Bound<'_, PyAny>, Bound<'_, PyAny>),
    scale: bool,
    decouple: bool,
    max_iter: u32,
    tol: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let m = model_from(mu, process_weight, noise_kind, &noise_params)?;
    let bx = box_from(box_)?;
    let opts = options(
        decay_rate,
        disk_radius,
        gain_bound,
        epsilon,
        polytope,
        segments,
        scale,
        decouple,
        max_iter,
        tol,
    )?;
    let design = interruptible(py, || synthesis::synthesize(&m, &bx, &opts))?;
    let d = PyDict::new(py);
    d.set_item("L", mat_out(py, &design.l))?;
    d.set_item("P", mat_out(py, &design.p))?;
    d.set_item("gamma", design.gamma)?;
    d.set_item("vertices", thetas_out(py, &design.vertices))?;
    d.set_item("status", design.status)?;
    d.set_item("iterations", design.iterations)?;
    d.set_item("solve_time", design.solve_time)?;
    d.set_item("scaling", scaling_dict(py, &design.scaling)?)?;
    Ok(d)
}

/// The scaled LMI data the synthesis solves, for the cvxpy cross-check.
#[pyfunction(name = "_synthesis_problem")]
#[pyo3(signature = (mu, process_weight, noise_kind, noise_params, box_, *, decay_rate, disk_radius,
                    gain_bound, epsilon, polytope, segments, scale))]
#[allow(clippy::too_many_arguments)]
pub fn synthesis_problem_py<'py>(
    py: Python<'py>,
    mu: f64,
    process_weight: f64,
    noise_kind: &str,
    noise_params: Vec<f64>,
    box_: (f64, f64, f64, f64),
    decay_rate: Option<f64>,
    disk_radius: Option<f64>,
    gain_bound: Option<f64>,
    epsilon: f64,
    polytope: &str,
    segments: (Bound<'py, PyAny>, Bound<'py, PyAny>),
    scale: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let m = model_from(mu, process_weight, noise_kind, &noise_params)?;
    let bx = box_from(box_)?;
    let opts = options(
        decay_rate,
        disk_radius,
        gain_bound,
        epsilon,
        polytope,
        segments,
        scale,
        false,
        200,
        1e-9,
    )?;
    let sp = ScaledProblem::new(&m, &bx, &opts)?;
    let d = PyDict::new(py);
    d.set_item("vertices", thetas_out(py, &sp.vertices))?;
    d.set_item("A", stack_out(py, &sp.a))?;
    d.set_item("C", stack_out(py, &sp.c))?;
    d.set_item("D_w", stack_out(py, &sp.d_w))?;
    d.set_item("B_w", dmat_out(py, &sp.b_w))?;
    d.set_item("C_z", dmat_out(py, &sp.c_z))?;
    d.set_item("decay_rate", sp.decay_rate)?;
    d.set_item("disk_radius", sp.disk_radius)?;
    d.set_item("gain_bound", sp.gain_bound)?;
    d.set_item("epsilon", sp.epsilon)?;
    d.set_item("scaling", scaling_dict(py, &sp.scaling)?)?;
    Ok(d)
}
