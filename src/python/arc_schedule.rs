//! Bindings of the arc-scheduled gain (`cislunar_nav.arc_scheduled`).

use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3};
use pyo3::prelude::*;

use super::convert::states6;
use super::errors::input_error;
use super::scheduled::matrices6;
use super::simulation::PyHinfObserver;
use crate::arc_schedule::{ArcGain, Phase};
use crate::range_box::RangeBox;

/// The arcs as `arc_scheduled.ArcDesign._spec()` describes them: μ, the phase's
/// (r2_min, r2_max), K + 1 edges, K gains (K, 6, 6) and K boxes (K, 4).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct ArcSpec<'py> {
    pub mu: f64,
    pub r2_range: (f64, f64),
    pub edges: PyReadonlyArray1<'py, f64>,
    pub gains: PyReadonlyArray3<'py, f64>,
    pub boxes: PyReadonlyArray2<'py, f64>,
}

impl ArcSpec<'_> {
    fn to_internal(&self) -> PyResult<ArcGain> {
        let phase = Phase::new(self.mu, self.r2_range.0, self.r2_range.1)?;
        let b = self.boxes.as_array();
        if b.shape()[1] != 4 {
            return Err(input_error(format!(
                "boxes must have shape (K, 4), got {:?}",
                b.shape()
            )));
        }
        let boxes = b
            .outer_iter()
            .map(|r| RangeBox::new(r[0], r[1], r[2], r[3]))
            .collect::<crate::error::Result<Vec<_>>>()?;
        let gains = matrices6(&self.gains, "gains")?;
        Ok(ArcGain::new(
            phase,
            self.edges.as_array().to_vec(),
            gains,
            boxes,
        )?)
    }
}

/// `observer` with the gain and range box of the estimate's arc at each sample; see
/// `cislunar_nav.arc_scheduled.ArcDesign.wrap_core`.
#[pyfunction(name = "_arc_observer")]
pub fn arc_observer_py(observer: &PyHinfObserver, spec: ArcSpec<'_>) -> PyResult<PyHinfObserver> {
    Ok(PyHinfObserver {
        inner: observer.inner.clone().with_arcs(spec.to_internal()?),
    })
}

/// The phase ψ (N,) and the arc (N,) of states (N, 6), as the observer picks them.
#[pyfunction(name = "_arc_index")]
pub fn arc_index_py<'py>(
    py: Python<'py>,
    spec: ArcSpec<'py>,
    states: PyReadonlyArray2<'py, f64>,
) -> PyResult<(Bound<'py, PyArray1<f64>>, Vec<usize>)> {
    let arcs = spec.to_internal()?;
    let (xs, _) = states6(&states.as_array().into_dyn(), "states")?;
    let psi: Vec<f64> = xs.iter().map(|x| arcs.phase.at(x)).collect();
    let idx = xs.iter().map(|x| arcs.arc(x)).collect();
    Ok((psi.into_pyarray(py), idx))
}

/// S̄, tr(M⁻¹S̄), the cover factor, status and iterations of `noise_bound_py`.
type NoiseBoundOut<'py> = (Bound<'py, numpy::PyArray2<f64>>, f64, f64, String, u32);

/// The least relative-trace bound S̄ ≽ Sₖ of samples (N, 6, 6), posed on every `every`-th,
/// covering all: (S̄, tr(M⁻¹S̄), the cover factor c, status, iterations); see
/// `sensing.range_noise.full_bound`.
#[pyfunction(name = "_noise_bound")]
pub fn noise_bound_py<'py>(
    py: Python<'py>,
    samples: PyReadonlyArray3<'py, f64>,
    every: usize,
    margin: f64,
    tol: f64,
) -> PyResult<NoiseBoundOut<'py>> {
    let s = matrices6(&samples, "samples")?;
    if !(tol.is_finite() && tol > 0.0 && tol <= 1e-3) {
        return Err(input_error(format!(
            "tol must be positive and at most 1e-3, got {tol:?}"
        )));
    }
    let settings = crate::lmi::SolveSettings {
        tol,
        ..Default::default()
    };
    let b = super::interrupt::interruptible(py, || {
        crate::guaranteed_cost::noise_bound(&s, every, margin, &settings)
    })?;
    Ok((
        super::convert::mat_out(py, &b.s),
        b.relative_trace,
        b.scale,
        b.status,
        b.iterations,
    ))
}
