//! Bindings of the LPV model and the H∞ synthesis (`cislunar_nav.model`,
//! `cislunar_nav.synthesis`). Results cross as dicts of NumPy arrays.

use nalgebra::{DMatrix, Matrix6};
use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{IntoPyArray, PyArray2, PyReadonlyArray2};
use pyo3::prelude::*;

use super::interrupt::interruptible;
use pyo3::types::PyDict;

use super::convert::{count_arg, mat_out};
use super::errors::input_error;
use super::scenario::NoiseSpec;
use crate::dmc::GaussMarkovAccel;
use crate::dmc_design;
use crate::lmi::SolveSettings;
use crate::model::{LpvModel, RangeBox, Theta};
use crate::options::Choice;
use crate::synthesis::{self, Polytope, PolytopeKind, ScaledProblem, SynthesisOptions};

/// An LPV model as `model.LpvModel._spec()` describes it: (μ, process weight, noise model).
#[derive(FromPyObject)]
pub struct ModelSpec(pub f64, pub f64, pub NoiseSpec);

impl ModelSpec {
    /// The core's model.
    pub fn to_internal(&self) -> PyResult<LpvModel> {
        Ok(LpvModel::new(self.0, self.1, self.2.to_internal()?)?)
    }
}

/// The options of a synthesis (`synthesis.synthesize`'s, as `ObserverDesign.options` keeps
/// them), read once into the core's `SynthesisOptions`.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct SynthesisSpec<'py> {
    pub decay_rate: Option<f64>,
    pub disk_radius: Option<f64>,
    pub gain_bound: Option<f64>,
    pub epsilon: f64,
    pub polytope: String,
    pub segments: (Bound<'py, PyAny>, Bound<'py, PyAny>),
    pub scale: bool,
    pub decouple: bool,
    pub max_iter: u32,
    pub tol: f64,
}

/// The model, box and options of a synthesis, converted and checked.
pub(crate) fn problem(
    model: &ModelSpec,
    b: (f64, f64, f64, f64),
    options: &SynthesisSpec<'_>,
) -> PyResult<(LpvModel, RangeBox, SynthesisOptions)> {
    Ok((
        model.to_internal()?,
        RangeBox::new(b.0, b.1, b.2, b.3)?,
        options.to_internal()?,
    ))
}

pub(super) fn dmat_out<'py>(py: Python<'py>, m: &DMatrix<f64>) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn(m.shape(), |(i, j)| m[(i, j)]).into_pyarray(py)
}

pub(super) fn stack_out<'py>(
    py: Python<'py>,
    ms: &[DMatrix<f64>],
) -> Bound<'py, numpy::PyArray3<f64>> {
    let (r, c) = ms.first().map_or((0, 0), |m| m.shape());
    Array3::from_shape_fn((ms.len(), r, c), |(k, i, j)| ms[k][(i, j)]).into_pyarray(py)
}

/// Clarabel's settings from the caller's, checked: `tol` in [MIN_SOLVER_TOL, MAX_SOLVER_TOL]
/// (Clarabel panics on a tolerance it cannot reach in double precision, 1e-17 on the noise
/// bound, and a looser one certifies nothing), `max_iter` > 0.
pub(super) fn solve_settings(max_iter: u32, tol: f64) -> PyResult<SolveSettings> {
    if !(MIN_SOLVER_TOL..=MAX_SOLVER_TOL).contains(&tol) {
        return Err(input_error(format!(
            "tol must lie in [{MIN_SOLVER_TOL:e}, {MAX_SOLVER_TOL:e}], got {tol:?}"
        )));
    }
    if max_iter == 0 {
        return Err(input_error("max_iter must be positive"));
    }
    Ok(SolveSettings { max_iter, tol })
}

pub(crate) fn thetas_out<'py>(py: Python<'py>, v: &[Theta]) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((v.len(), 5), |(k, i)| v[k].to_array()[i]).into_pyarray(py)
}

/// The LPV matrices of eq. `lft_system` at ranges rho (N, 2).
#[pyfunction(name = "_lpv_matrices")]
pub fn lpv_matrices_py<'py>(
    py: Python<'py>,
    model: ModelSpec,
    rho: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let m = model.to_internal()?;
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
/// Tightest one: below it Clarabel cannot converge in double precision (1e-17 made it panic).
const MIN_SOLVER_TOL: f64 = 1e-12;

impl SynthesisSpec<'_> {
    /// The core's options.
    pub fn to_internal(&self) -> PyResult<SynthesisOptions> {
        let (tol, max_iter) = (self.tol, self.max_iter);
        let segments = (
            count_arg(&self.segments.0, "segments")?,
            count_arg(&self.segments.1, "segments")?,
        );
        let polytope = Polytope::new(PolytopeKind::parse("polytope", &self.polytope)?, segments);
        // Clarabel stops when its relative gap and feasibility residuals are below `tol`. The
        // LMIs are posed in balanced units (O(1) entries, margin ε = 1e-7), so residuals of 1e-3
        // still leave the paper's design certified (worst LMI eigenvalue −1e-5, γ within 0.1 %
        // of the 1e-9 optimum); at tol ≥ 1 the starting point passes the test and "Solved" after
        // 0 iterations returned an unstable gain. Above 1e-3 nothing is gained but risk.
        let settings = solve_settings(max_iter, tol)?;
        Ok(SynthesisOptions {
            decay_rate: self.decay_rate,
            disk_radius: self.disk_radius,
            gain_bound: self.gain_bound,
            epsilon: self.epsilon,
            polytope,
            scale_states: self.scale,
            decouple: self.decouple,
            settings,
        })
    }
}

pub(crate) fn scaling_dict<'py>(
    py: Python<'py>,
    sp: &synthesis::Scaling,
) -> PyResult<Bound<'py, PyDict>> {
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

/// H∞ observer synthesis; see `cislunar_nav.synthesis.synthesize`. With `dmc` = (τ, σ_a) on
/// the compensated model (`dmc_design`): L is (9, 6), P (9, 9).
#[pyfunction(name = "_synthesize")]
#[pyo3(signature = (model, box_, options, dmc=None))]
pub fn synthesize_py<'py>(
    py: Python<'py>,
    model: ModelSpec,
    box_: (f64, f64, f64, f64),
    options: SynthesisSpec<'py>,
    dmc: Option<(f64, f64)>,
) -> PyResult<Bound<'py, PyDict>> {
    let (m, bx, opts) = problem(&model, box_, &options)?;
    let Some((tau, sigma)) = dmc else {
        let design = interruptible(py, || synthesis::synthesize(&m, &bx, &opts))?;
        return observer_dict(py, &design, mat_out);
    };
    let gm = GaussMarkovAccel::new(tau, sigma)?;
    let design = interruptible(py, || dmc_design::synthesize_hinf_dmc(&m, &bx, &opts, &gm))?;
    observer_dict(py, &design, dmat_out)
}

/// The dict of an H∞ design (`synthesize_py`'s and the sampled design's), L and P by `out`:
/// `mat_out` on the plain model, `dmat_out` with acceleration states.
pub(super) fn observer_dict<'py, M>(
    py: Python<'py>,
    design: &synthesis::ObserverDesign<M>,
    out: fn(Python<'py>, &M) -> Bound<'py, PyArray2<f64>>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("L", out(py, &design.l))?;
    d.set_item("P", out(py, &design.p))?;
    d.set_item("gamma", design.gamma)?;
    d.set_item("vertices", thetas_out(py, &design.vertices))?;
    d.set_item("status", design.status.as_str())?;
    d.set_item("iterations", design.iterations)?;
    d.set_item("solve_time", design.solve_time)?;
    let sc = scaling_dict(py, &design.scaling)?;
    if let Some(a) = design.accel {
        sc.set_item("accel_scale", a.scale)?;
    }
    d.set_item("scaling", sc)?;
    Ok(d)
}

/// The scaled LMI data the synthesis solves, for the cvxpy cross-check; with `dmc` = (τ, σ_a)
/// the compensated model's (`dmc_design`), whose scaling's T has the nine states.
#[pyfunction(name = "_synthesis_problem")]
#[pyo3(signature = (model, box_, options, dmc=None))]
pub fn synthesis_problem_py<'py>(
    py: Python<'py>,
    model: ModelSpec,
    box_: (f64, f64, f64, f64),
    options: SynthesisSpec<'py>,
    dmc: Option<(f64, f64)>,
) -> PyResult<Bound<'py, PyDict>> {
    let (m, bx, mut opts) = problem(&model, box_, &options)?;
    // The full problem, as the cvxpy cross-check poses it.
    opts.decouple = false;
    let mut sp = ScaledProblem::new(&m, &bx, &opts)?;
    let mut t_aug = None;
    if let Some((tau, sigma)) = dmc {
        sp = dmc_design::augment(&sp, &GaussMarkovAccel::new(tau, sigma)?);
        t_aug = Some(dmc_design::augmented_t(&sp.scaling));
    }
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
    let sc = scaling_dict(py, &sp.scaling)?;
    if let Some(t) = t_aug {
        sc.set_item("T", Array1::from_iter(t).into_pyarray(py))?;
    }
    d.set_item("scaling", sc)?;
    Ok(d)
}

/// The H2 design on the compensated model, `dmc` = (τ, σ_a); see
/// `cislunar_nav.guaranteed_cost.synthesize_h2` (its ``dmc``).
#[pyfunction(name = "_synthesize_h2_dmc")]
pub fn synthesize_h2_dmc_py<'py>(
    py: Python<'py>,
    model: ModelSpec,
    box_: (f64, f64, f64, f64),
    options: SynthesisSpec<'py>,
    gamma_bound: Option<f64>,
    dmc: (f64, f64),
) -> PyResult<Bound<'py, PyDict>> {
    let (m, bx, opts) = problem(&model, box_, &options)?;
    let gm = GaussMarkovAccel::new(dmc.0, dmc.1)?;
    let design = interruptible(py, || {
        dmc_design::synthesize_h2_dmc(&m, &bx, &opts, &gm, gamma_bound)
    })?;
    let d = PyDict::new(py);
    d.set_item("L", dmat_out(py, &design.l))?;
    d.set_item("P", dmat_out(py, &design.p))?;
    let sc = scaling_dict(py, &design.scaling)?;
    sc.set_item("h2_scale", design.h2_scale)?;
    if let Some(a) = design.accel {
        sc.set_item("accel_scale", a.scale)?;
    }
    let common = (
        &design.z,
        design.bound,
        design.gamma_bound,
        &design.vertices[..],
    );
    let report = (&design.status[..], design.iterations, design.solve_time);
    h2_fields(py, &d, common, report, sc)?;
    Ok(d)
}

/// Z, bound, γ, vertices; (status, iterations, solve time); scaling: the fields every H2-type
/// design's dict has besides L and P.
type H2Common<'a> = (&'a nalgebra::Matrix3<f64>, f64, Option<f64>, &'a [Theta]);

fn h2_fields<'py>(
    py: Python<'py>,
    d: &Bound<'py, PyDict>,
    (z, bound, gamma_bound, vertices): H2Common<'_>,
    (status, iterations, solve_time): (&str, u32, f64),
    scaling: Bound<'py, PyDict>,
) -> PyResult<()> {
    d.set_item("Z", mat_out(py, z))?;
    d.set_item("bound", bound)?;
    d.set_item("gamma_bound", gamma_bound)?;
    d.set_item("vertices", thetas_out(py, vertices))?;
    d.set_item("status", status)?;
    d.set_item("iterations", iterations)?;
    d.set_item("solve_time", solve_time)?;
    d.set_item("scaling", scaling)?;
    Ok(())
}

/// H2 (guaranteed-cost) and mixed H2/H∞ synthesis; see
/// `cislunar_nav.guaranteed_cost.synthesize_h2`.
/// `noise_root` (6, 6): the full measurement noise R of `synthesize_h2_noise`.
#[pyfunction(name = "_synthesize_h2")]
#[pyo3(signature = (model, box_, options, gamma_bound, noise_root=None, position_weight=None))]
pub fn synthesize_h2_py<'py>(
    py: Python<'py>,
    model: ModelSpec,
    box_: (f64, f64, f64, f64),
    options: SynthesisSpec<'py>,
    gamma_bound: Option<f64>,
    noise_root: Option<PyReadonlyArray2<'py, f64>>,
    position_weight: Option<PyReadonlyArray2<'py, f64>>,
) -> PyResult<Bound<'py, PyDict>> {
    let (m, bx, opts) = problem(&model, box_, &options)?;
    let root = noise_root
        .map(|r| {
            let a = r.as_array();
            if a.shape() != [6, 6] {
                return Err(input_error(format!(
                    "noise_root must have shape (6, 6), got {:?}",
                    a.shape()
                )));
            }
            Ok(Matrix6::from_fn(|i, j| a[(i, j)]))
        })
        .transpose()?;
    let weight = position_weight
        .map(|w| {
            let a = w.as_array();
            if a.shape() != [3, 3] {
                return Err(input_error(format!(
                    "position_weight must have shape (3, 3), got {:?}",
                    a.shape()
                )));
            }
            Ok(nalgebra::Matrix3::from_fn(|i, j| a[(i, j)]))
        })
        .transpose()?;
    let design = interruptible(py, || {
        crate::guaranteed_cost::synthesize_h2_weighted(
            &m,
            &bx,
            &opts,
            gamma_bound,
            root.as_ref(),
            weight.as_ref(),
        )
    })?;
    h2_dict(py, &design)
}

/// The dict of an H2-type design: L, P, Z, bound, gamma_bound, vertices, status, iterations,
/// solve_time, scaling (with h2_scale).
pub(super) fn h2_dict<'py>(
    py: Python<'py>,
    design: &crate::guaranteed_cost::H2Design,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("L", mat_out(py, &design.l))?;
    d.set_item("P", mat_out(py, &design.p))?;
    let sc = scaling_dict(py, &design.scaling)?;
    sc.set_item("h2_scale", design.h2_scale)?;
    let common = (
        &design.z,
        design.bound,
        design.gamma_bound,
        &design.vertices[..],
    );
    let report = (&design.status[..], design.iterations, design.solve_time);
    h2_fields(py, &d, common, report, sc)?;
    Ok(d)
}
