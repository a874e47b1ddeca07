//! Bindings of the arc-scheduled gain (`cislunar_nav.arc_scheduled`).

use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3};
use pyo3::prelude::*;

use super::convert::states6;
use super::errors::input_error;
use super::scheduled::matrices6;
use super::simulation::PyHinfObserver;
use crate::arc_schedule::{ArcGain, ClockGain, Phase};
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
    let settings =
        super::synthesis::solve_settings(crate::lmi::SolveSettings::default().max_iter, tol)?;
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

/// The clock gain as `periodic_h2.PeriodicDesign._spec()` describes it: K + 1 nodes, P and Y
/// (K, 6, 6) periodic or (K + 1, 6, 6) on a finite horizon, K boxes (K, 4), the run's t = 0 on
/// the reference clock, whether the clock wraps.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct ClockSpec<'py> {
    pub nodes: PyReadonlyArray1<'py, f64>,
    pub p: PyReadonlyArray3<'py, f64>,
    pub y: PyReadonlyArray3<'py, f64>,
    pub boxes: PyReadonlyArray2<'py, f64>,
    pub offset: f64,
    pub periodic: bool,
}

/// K boxes from a (K, 4) array.
fn boxes_of(b: &PyReadonlyArray2<'_, f64>) -> PyResult<Vec<RangeBox>> {
    let b = b.as_array();
    if b.shape()[1] != 4 {
        return Err(input_error(format!(
            "boxes must have shape (K, 4), got {:?}",
            b.shape()
        )));
    }
    Ok(b.outer_iter()
        .map(|r| RangeBox::new(r[0], r[1], r[2], r[3]))
        .collect::<crate::error::Result<Vec<_>>>()?)
}

impl ClockSpec<'_> {
    fn to_internal(&self) -> PyResult<ClockGain> {
        Ok(ClockGain::new(
            self.nodes.as_array().to_vec(),
            matrices6(&self.p, "P")?,
            matrices6(&self.y, "Y")?,
            boxes_of(&self.boxes)?,
            (self.offset, self.periodic),
        )?)
    }
}

/// `observer` with the clock gain L(t) and its segment's box at each sample; see
/// `cislunar_nav.periodic_h2.PeriodicDesign.wrap_core`.
#[pyfunction(name = "_clock_observer")]
pub fn clock_observer_py(
    observer: &PyHinfObserver,
    spec: ClockSpec<'_>,
) -> PyResult<PyHinfObserver> {
    Ok(PyHinfObserver {
        inner: observer.inner.clone().with_clock(spec.to_internal()?),
    })
}

/// The gains L(t) (N, 6, 6) and segments (N,) at run times t (N,), as the observer uses them.
#[pyfunction(name = "_clock_gain")]
pub fn clock_gain_py<'py>(
    py: Python<'py>,
    spec: ClockSpec<'py>,
    t: PyReadonlyArray1<'py, f64>,
) -> PyResult<(Bound<'py, numpy::PyArray3<f64>>, Vec<usize>)> {
    let g = spec.to_internal()?;
    let t = t.as_array();
    let gains =
        numpy::ndarray::Array3::from_shape_fn((t.len(), 6, 6), |(k, i, j)| g.gain(t[k])[(i, j)]);
    let seg = t.iter().map(|&tk| g.segment(tk).0).collect();
    Ok((gains.into_pyarray(py), seg))
}

/// The periodic H2 design (`guaranteed_cost::periodic`) on K segments: boxes (K, 4), noise
/// roots (K, 6, 6), nodes (K + 1,); with `sigma0` (6, 6) the finite-horizon design from that
/// initial second moment instead. See `cislunar_nav.periodic_h2.synthesize_periodic` and
/// `cislunar_nav.finite_horizon_h2.synthesize_finite_horizon`.
#[pyfunction(name = "_synthesize_periodic", signature = (model, boxes, roots, nodes, options, sigma0=None))]
pub fn synthesize_periodic_py<'py>(
    py: Python<'py>,
    model: super::synthesis::ModelSpec,
    boxes: PyReadonlyArray2<'py, f64>,
    roots: PyReadonlyArray3<'py, f64>,
    nodes: PyReadonlyArray1<'py, f64>,
    options: super::synthesis::SynthesisSpec<'py>,
    sigma0: Option<PyReadonlyArray2<'py, f64>>,
) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
    use super::convert::mat_out;
    let bx = boxes_of(&boxes)?;
    let first = bx.first().map_or((0.9, 1.1, 0.01, 0.2), |b| {
        (b.r1_min, b.r1_max, b.r2_min, b.r2_max)
    });
    let (m, _, opts) = super::synthesis::problem(&model, first, &options)?;
    let r = matrices6(&roots, "noise_roots")?;
    let t = nodes.as_array().to_vec();
    let sigma0 = sigma0
        .map(|s| super::scenario::matrix6(&s, "sigma0"))
        .transpose()?;
    let d = super::interrupt::interruptible(py, || {
        use crate::guaranteed_cost::periodic::{synthesize_finite_horizon, synthesize_periodic};
        match &sigma0 {
            None => synthesize_periodic(&m, &bx, &r, &t, &opts),
            Some(s0) => synthesize_finite_horizon(&m, &bx, &r, &t, s0, &opts),
        }
    })?;
    let out = pyo3::types::PyDict::new(py);
    let stack = |ms: &[nalgebra::Matrix6<f64>]| {
        numpy::ndarray::Array3::from_shape_fn((ms.len(), 6, 6), |(k, i, j)| ms[k][(i, j)])
            .into_pyarray(py)
    };
    out.set_item("P", stack(&d.p))?;
    out.set_item("Y", stack(&d.y))?;
    let z: Vec<_> = d.z.iter().map(|z| mat_out(py, z)).collect();
    out.set_item("Z", z)?;
    out.set_item("bound", d.bound)?;
    let verts: Vec<_> = d
        .vertices
        .iter()
        .map(|v| super::synthesis::thetas_out(py, v))
        .collect();
    out.set_item("vertices", verts)?;
    out.set_item("status", d.status)?;
    out.set_item("iterations", d.iterations)?;
    out.set_item("solve_time", d.solve_time)?;
    let sc = super::synthesis::scaling_dict(py, &d.scaling)?;
    sc.set_item("h2_scale", d.h2_scale)?;
    out.set_item("scaling", sc)?;
    Ok(out)
}
