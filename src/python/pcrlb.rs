//! Bindings of the posterior Cramér–Rao bound (`cislunar_nav.analysis.pcrlb`) and of its generic
//! recursion on given matrices (`_pcrlb_linear`, for checks against a Kalman filter).

use nalgebra::{DMatrix, Matrix6, Vector3, Vector6};
use numpy::ndarray::{Array3, ArrayView3};
use numpy::{IntoPyArray, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3};
use pyo3::prelude::*;

use super::interrupt::interruptible;
use pyo3::types::PyDict;

use super::convert::mats6_out;
use super::dynamics::PyCr3bp;
use super::errors::input_error;
use super::scenario::NoiseSpec;
use crate::integration::Tolerances;
use crate::options::Choice;
use crate::pcrlb::{averaged, linear_gaussian, BoundModel, TruthView};
use crate::sensing::noise::NoiseMode;

fn matrices(a: ArrayView3<'_, f64>) -> Vec<DMatrix<f64>> {
    a.outer_iter()
        .map(|m| DMatrix::from_fn(m.shape()[0], m.shape()[1], |i, j| m[(i, j)]))
        .collect()
}

/// The generic PCRLB recursion on sequences; see `crate::pcrlb::linear_gaussian`.
#[pyfunction(name = "_pcrlb_linear")]
#[pyo3(signature = (P0, F, Q, H, R))]
#[allow(non_snake_case)]
pub fn pcrlb_linear_py<'py>(
    py: Python<'py>,
    P0: PyReadonlyArray2<'py, f64>,
    F: PyReadonlyArray3<'py, f64>,
    Q: PyReadonlyArray3<'py, f64>,
    H: PyReadonlyArray3<'py, f64>,
    R: PyReadonlyArray3<'py, f64>,
) -> PyResult<Bound<'py, numpy::PyArray3<f64>>> {
    let p0 = P0.as_array();
    let p0 = DMatrix::from_fn(p0.shape()[0], p0.shape()[1], |i, j| p0[(i, j)]);
    let (f, q, h, r) = (
        matrices(F.as_array()),
        matrices(Q.as_array()),
        matrices(H.as_array()),
        matrices(R.as_array()),
    );
    let out = interruptible(py, || linear_gaussian(&p0, &f, &q, &h, &r))?;
    let n = p0.nrows();
    Ok(Array3::from_shape_fn((out.len(), n, n), |(k, i, j)| out[k][(i, j)]).into_pyarray(py))
}

/// One run's arrays, owned.
struct OwnedTruth {
    states: Vec<Vector6<f64>>,
    process: Vec<Vector3<f64>>,
    visible: Vec<(bool, bool)>,
}

/// Truth runs sharing their sample times: `states` (R, n, 6), `process` (R, n − 1, 3),
/// `visible` (R, n, 2), and the prior covariance.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
#[allow(non_snake_case)]
pub struct TruthRuns<'py> {
    pub t: PyReadonlyArray1<'py, f64>,
    pub states: PyReadonlyArray3<'py, f64>,
    pub process: PyReadonlyArray3<'py, f64>,
    pub visible: PyReadonlyArray3<'py, bool>,
    pub P0: PyReadonlyArray2<'py, f64>,
}

/// The model the bound is computed for (`pcrlb::BoundModel` without the system).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct BoundSpec {
    pub noise: NoiseSpec,
    pub mode: String,
    pub process_sigma: f64,
    pub noise_information: bool,
    pub student_t_dof: Option<f64>,
    pub rtol: f64,
    pub atol: f64,
}

/// The bound along truth runs of one scenario; see `cislunar_nav.analysis.pcrlb`.
///
/// `states` (R, n, 6), `process` (R, n − 1, 3) and `visible` (R, n, 2) stack R runs that share
/// the times `t` (n,); the runs' information is averaged.
#[pyfunction(name = "_pcrlb")]
pub fn pcrlb_py<'py>(
    py: Python<'py>,
    system: &PyCr3bp,
    runs: TruthRuns<'py>,
    model: BoundSpec,
) -> PyResult<Bound<'py, PyDict>> {
    let TruthRuns {
        t,
        states,
        process,
        visible,
        P0,
    } = runs;
    let ts: Vec<f64> = t.as_array().iter().copied().collect();
    let n = ts.len();
    let (s, d, v) = (states.as_array(), process.as_array(), visible.as_array());
    let runs = s.shape()[0];
    if s.shape() != [runs, n, 6] {
        return Err(input_error(format!(
            "states must have shape (runs, {n}, 6), got {:?}",
            s.shape()
        )));
    }
    if d.shape() != [runs, n.saturating_sub(1), 3] {
        return Err(input_error(format!(
            "process must have shape ({runs}, {}, 3), got {:?}",
            n.saturating_sub(1),
            d.shape()
        )));
    }
    if v.shape() != [runs, n, 2] {
        return Err(input_error(format!(
            "visible must have shape ({runs}, {n}, 2), got {:?}",
            v.shape()
        )));
    }
    let p0v = P0.as_array();
    if p0v.shape() != [6, 6] {
        return Err(input_error(format!(
            "P0 must have shape (6, 6), got {:?}",
            p0v.shape()
        )));
    }
    let p0 = Matrix6::from_fn(|i, j| p0v[(i, j)]);
    let owned: Vec<OwnedTruth> = (0..runs)
        .map(|r| OwnedTruth {
            states: (0..n)
                .map(|k| Vector6::from_fn(|i, _| s[(r, k, i)]))
                .collect(),
            process: (0..n.saturating_sub(1))
                .map(|k| Vector3::from_fn(|i, _| d[(r, k, i)]))
                .collect(),
            visible: (0..n).map(|k| (v[(r, k, 0)], v[(r, k, 1)])).collect(),
        })
        .collect();
    let model = BoundModel {
        sys: system.inner,
        noise: model.noise.to_internal()?,
        mode: NoiseMode::parse("noise_mode", &model.mode)?,
        process_sigma: model.process_sigma,
        noise_information: model.noise_information,
        student_t_dof: model.student_t_dof,
        tol: Tolerances {
            rtol: model.rtol,
            atol: model.atol,
            ..Default::default()
        },
    };
    let (p, mismatch) = interruptible(py, || {
        let views: Vec<TruthView> = owned
            .iter()
            .map(|o| TruthView {
                t: &ts,
                states: &o.states,
                process: &o.process,
                visible: &o.visible,
            })
            .collect();
        averaged(&model, &p0, &views)
    })?;
    let out = PyDict::new(py);
    out.set_item("P", mats6_out(py, &p))?;
    out.set_item("mismatch", mismatch)?;
    Ok(out)
}
