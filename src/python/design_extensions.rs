//! Bindings of the sampled-data H2 design (`cislunar_nav.discrete_synthesis`), the
//! sensor-precision design (`cislunar_nav.sensing_precision`) and the LMIs of the Kalman
//! bound (`cislunar_nav.kalman_bound`). Results cross as dicts.

use numpy::{IntoPyArray, PyReadonlyArray2, PyReadonlyArray3};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::convert::{mat_out, mats6_out};
use super::errors::input_error;
use super::interrupt::interruptible;
use super::scenario::matrix6;
use super::scheduled::matrices6;
use super::synthesis::{
    dmat_out, h2_dict, observer_dict, problem, scaling_dict, stack_out, ModelSpec, SynthesisSpec,
};
use crate::discrete_synthesis::{synthesize_sampled_h2, synthesize_sampled_hinf, SampledProblem};
use crate::kalman_bound::{solve_kalman_bound, BoundPoint, BoundStart, KalmanBoundLmis};
use crate::sensing_precision::{synthesize_precision, PrecisionSpec};

/// What a precision design must meet: `sensing_precision.design_precision`'s
/// (required, weights, factors, dt).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct PrecisionSpecPy {
    pub required: f64,
    pub weights: (f64, f64),
    pub factors: ((f64, f64), (f64, f64)),
    pub dt: f64,
}

/// Sampled-data H2 (or, with `gamma_bound`, mixed H2/H∞) synthesis; see
/// `cislunar_nav.discrete_synthesis.synthesize_sampled`.
#[pyfunction(name = "_synthesize_sampled_h2")]
#[pyo3(signature = (model, box_, options, dt, gamma_bound=None))]
pub fn synthesize_sampled_h2_py<'py>(
    py: Python<'py>,
    model: ModelSpec,
    box_: (f64, f64, f64, f64),
    options: SynthesisSpec<'py>,
    dt: f64,
    gamma_bound: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let (m, bx, opts) = problem(&model, box_, &options)?;
    let design = interruptible(py, || {
        synthesize_sampled_h2(&m, &bx, &opts, dt, gamma_bound)
    })?;
    let d = h2_dict(py, &design.design)?;
    d.set_item("dt", design.dt)?;
    Ok(d)
}

/// Sampled-data H∞ synthesis; see `cislunar_nav.discrete_synthesis.synthesize_sampled_hinf`.
#[pyfunction(name = "_synthesize_sampled_hinf")]
pub fn synthesize_sampled_hinf_py<'py>(
    py: Python<'py>,
    model: ModelSpec,
    box_: (f64, f64, f64, f64),
    options: SynthesisSpec<'py>,
    dt: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let (m, bx, opts) = problem(&model, box_, &options)?;
    let s = interruptible(py, || synthesize_sampled_hinf(&m, &bx, &opts, dt))?;
    let d = observer_dict(py, &s.design, mat_out)?;
    d.set_item("dt", s.dt)?;
    Ok(d)
}

/// The balanced delta-form data of the sampled design, for the cvxpy cross-check.
#[pyfunction(name = "_sampled_problem")]
pub fn sampled_problem_py<'py>(
    py: Python<'py>,
    model: ModelSpec,
    box_: (f64, f64, f64, f64),
    options: SynthesisSpec<'py>,
    dt: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let (m, bx, mut opts) = problem(&model, box_, &options)?;
    opts.decouple = false;
    let dp = SampledProblem::new(&m, &bx, &opts, dt)?;
    let d = PyDict::new(py);
    d.set_item("A_delta", stack_out(py, &dp.a_delta))?;
    d.set_item("B_delta", stack_out(py, &dp.b_delta))?;
    d.set_item("C", stack_out(py, &dp.sp.c))?;
    d.set_item("D_w", stack_out(py, &dp.sp.d_w))?;
    d.set_item("C_z", dmat_out(py, &dp.sp.c_z))?;
    d.set_item("dtau", dp.dtau)?;
    d.set_item("epsilon", dp.sp.epsilon)?;
    d.set_item("scaling", scaling_dict(py, &dp.sp.scaling)?)?;
    Ok(d)
}

/// Sensor-precision design; see `cislunar_nav.sensing_precision.design_precision`.
#[pyfunction(name = "_synthesize_precision")]
pub fn synthesize_precision_py<'py>(
    py: Python<'py>,
    model: ModelSpec,
    box_: (f64, f64, f64, f64),
    options: SynthesisSpec<'py>,
    spec: PrecisionSpecPy,
) -> PyResult<Bound<'py, PyDict>> {
    let (m, bx, opts) = problem(&model, box_, &options)?;
    let f = spec.factors;
    let core_spec = PrecisionSpec {
        required: spec.required,
        weights: [spec.weights.0, spec.weights.1],
        factors: [[f.0 .0, f.0 .1], [f.1 .0, f.1 .1]],
        dt: spec.dt,
    };
    let design = interruptible(py, || synthesize_precision(&m, &bx, &opts, &core_spec))?;
    let d = h2_dict(py, &design.design)?;
    d.set_item(
        "sigma",
        numpy::ndarray::Array1::from_iter(design.sigma).into_pyarray(py),
    )?;
    Ok(d)
}

/// One scaled piece of the Kalman bound, as `kalman_bound._scaled_lmis` builds it: nodes
/// (K + 1,), per point its segment, u, A and M (P,), (P, 6, 6); balance (K, 6, 6); G (6, 3);
/// E (3, 6); start (6, 6), fixed or an upper bound; the two margins; Clarabel's settings.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct KalmanBoundSpec<'py> {
    pub nodes: Vec<f64>,
    pub segment: Vec<usize>,
    pub u: Vec<f64>,
    pub a: PyReadonlyArray3<'py, f64>,
    pub m: PyReadonlyArray3<'py, f64>,
    pub balance: PyReadonlyArray3<'py, f64>,
    pub g: PyReadonlyArray2<'py, f64>,
    pub e: PyReadonlyArray2<'py, f64>,
    pub start: PyReadonlyArray2<'py, f64>,
    pub start_fixed: bool,
    pub margin: f64,
    pub z_margin: f64,
    pub max_iter: u32,
    pub tol: f64,
}

fn fixed_shape<const R: usize, const C: usize>(
    a: &PyReadonlyArray2<'_, f64>,
    what: &str,
) -> PyResult<nalgebra::SMatrix<f64, R, C>> {
    let v = a.as_array();
    if v.shape() != [R, C] {
        return Err(input_error(format!(
            "{what} must have shape ({R}, {C}), got {:?}",
            v.shape()
        )));
    }
    Ok(nalgebra::SMatrix::from_fn(|i, j| v[(i, j)]))
}

/// The Kalman bound's LMIs on one piece, solved by the core's LMI layer; see
/// `cislunar_nav.kalman_bound.solve_bound`.
#[pyfunction(name = "_kalman_bound_lmis")]
pub fn kalman_bound_lmis_py<'py>(
    py: Python<'py>,
    spec: KalmanBoundSpec<'py>,
) -> PyResult<Bound<'py, PyDict>> {
    let a = matrices6(&spec.a, "A")?;
    let m = matrices6(&spec.m, "M")?;
    let n = spec.segment.len();
    if spec.u.len() != n || a.len() != n || m.len() != n {
        return Err(input_error(format!(
            "segment, u, A and M must have one entry per point, got {n}, {}, {} and {}",
            spec.u.len(),
            a.len(),
            m.len()
        )));
    }
    let points = (0..n)
        .map(|i| BoundPoint {
            segment: spec.segment[i],
            u: spec.u[i],
            a: a[i],
            m: m[i],
        })
        .collect();
    let start = matrix6(&spec.start, "start")?;
    let lmis = KalmanBoundLmis {
        nodes: spec.nodes,
        points,
        balance: matrices6(&spec.balance, "balance")?,
        g: fixed_shape::<6, 3>(&spec.g, "G")?,
        e: fixed_shape::<3, 6>(&spec.e, "E")?,
        start: if spec.start_fixed {
            BoundStart::Fixed(start)
        } else {
            BoundStart::Below(start)
        },
        margin: spec.margin,
        z_margin: spec.z_margin,
    };
    let settings = super::synthesis::solve_settings(spec.max_iter, spec.tol)?;
    let sol = interruptible(py, || solve_kalman_bound(&lmis, &settings))?;
    let d = PyDict::new(py);
    d.set_item("Y", mats6_out(py, &sol.y))?;
    let z =
        numpy::ndarray::Array3::from_shape_fn((sol.z.len(), 3, 3), |(k, i, j)| sol.z[k][(i, j)]);
    d.set_item("Z", z.into_pyarray(py))?;
    d.set_item("objective", sol.objective)?;
    d.set_item("status", sol.status)?;
    d.set_item("solved", sol.solved)?;
    d.set_item("iterations", sol.iterations)?;
    d.set_item("solve_time", sol.solve_time)?;
    Ok(d)
}

/// Adds the bindings to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(synthesize_sampled_h2_py, m)?)?;
    m.add_function(wrap_pyfunction!(synthesize_sampled_hinf_py, m)?)?;
    m.add_function(wrap_pyfunction!(sampled_problem_py, m)?)?;
    m.add_function(wrap_pyfunction!(synthesize_precision_py, m)?)?;
    m.add_function(wrap_pyfunction!(kalman_bound_lmis_py, m)?)?;
    Ok(())
}
