//! Bindings of the sensing core (`cislunar_nav.sensing` is the Python API on top): lines of
//! sight, the linear measurement form, noise, the range solver, visibility and the generator.
//! Batches are read in place from the NumPy buffers (the Python layer passes C-contiguous
//! float64 arrays) and written into NumPy-allocated outputs, with the interpreter lock released
//! during the work: at 10⁶ samples, copies through intermediate Vecs cost more than the
//! numerics. (As with any lock-free NumPy call, another Python thread must not write the input
//! arrays while a call runs.) Only small inputs (settings, outage windows) are copied.

use numpy::ndarray::{Array1, ArrayView2};
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyUntypedArrayMethods,
};
use pyo3::prelude::*;

use super::interrupt::interruptible;
use pyo3::types::PyDict;

use super::dynamics::PyCr3bp;
use super::errors::input_error;
use crate::limits::ensure_output_fits;
use crate::options::Choice;
use crate::random::Rng;
use crate::sensing::noise::{self, GaussMarkov, NoiseKind, NoiseMode, NoiseModel};
use crate::sensing::range::{self, RangeSettings};
use crate::sensing::{self as core, visibility};

/// Rows of an (N, 2) array as pairs.
pub(crate) fn rows2(a: ArrayView2<'_, f64>, what: &str) -> PyResult<Vec<(f64, f64)>> {
    if a.ncols() != 2 {
        return Err(input_error(format!(
            "{what} must have shape (N, 2), got {:?}",
            a.shape()
        )));
    }
    Ok(match a.as_slice() {
        Some(flat) => flat.chunks_exact(2).map(|r| (r[0], r[1])).collect(),
        None => a.outer_iter().map(|r| (r[0], r[1])).collect(),
    })
}

/// The row-major buffer of a C-contiguous (N, `width`) array.
fn flat<'a>(a: &'a PyReadonlyArray2<'_, f64>, width: usize, what: &str) -> PyResult<&'a [f64]> {
    let shape = a.shape();
    if shape[1] != width {
        return Err(input_error(format!(
            "{what} must have shape (N, {width}), got {shape:?}"
        )));
    }
    a.as_slice()
        .map_err(|_| input_error(format!("{what} must be C-contiguous")))
}

/// Measurements y_m = (ê₁, ê₂) of states (N, 6), eq. `unit_vectors`. The output is allocated
/// by NumPy and filled in place with the interpreter lock released.
#[pyfunction(name = "_measurement")]
pub fn measurement_py<'py>(
    py: Python<'py>,
    system: &PyCr3bp,
    states: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    per_state(py, system, &states, 6, core::measurements_into)
}

/// Applies a row-wise core function `f(sys, states, out)` to states (N, 6) into a new NumPy
/// array (N, `width`), filled in place with the interpreter lock released.
fn per_state<'py>(
    py: Python<'py>,
    system: &PyCr3bp,
    states: &PyReadonlyArray2<'py, f64>,
    width: usize,
    f: fn(&crate::dynamics::Cr3bp, &[f64], &mut [f64]) -> crate::error::Result<()>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let sys = system.inner;
    let xs = flat(states, 6, "states")?;
    let out = PyArray2::<f64>::zeros(py, [xs.len() / 6, width], false);
    {
        let mut rw = out.readwrite();
        let o = rw
            .as_slice_mut()
            .map_err(|_| input_error("output array is not contiguous"))?;
        py.detach(|| f(&sys, xs, o))?;
    }
    Ok(out)
}

/// Ranges (r₁, r₂) of states (N, 6) as (N, 2).
#[pyfunction(name = "_ranges")]
pub fn ranges_py<'py>(
    py: Python<'py>,
    system: &PyCr3bp,
    states: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    per_state(py, system, &states, 2, core::ranges_into)
}

/// C_y (N, 6, 6) and d (N, 6) as NumPy arrays.
type LinearForm<'py> = (Bound<'py, PyArray3<f64>>, Bound<'py, PyArray2<f64>>);

/// C_y(ρ) (N, 6, 6) and d(ρ) (N, 6) of eq. `sensor` for ρ (N, 2).
#[pyfunction(name = "_linear_form")]
pub fn linear_form_py<'py>(
    py: Python<'py>,
    system: &PyCr3bp,
    rho: PyReadonlyArray2<'py, f64>,
) -> PyResult<LinearForm<'py>> {
    let sys = system.inner;
    let rs = flat(&rho, 2, "rho")?;
    let n = rs.len() / 2;
    let c = PyArray3::<f64>::zeros(py, [n, 6, 6], false);
    let d = PyArray2::<f64>::zeros(py, [n, 6], false);
    {
        let (mut wc, mut wd) = (c.readwrite(), d.readwrite());
        let contiguous = || input_error("output array is not contiguous");
        let oc = wc.as_slice_mut().map_err(|_| contiguous())?;
        let od = wd.as_slice_mut().map_err(|_| contiguous())?;
        py.detach(|| -> crate::error::Result<()> {
            for (i, ((r, cm), dv)) in rs
                .chunks_exact(2)
                .zip(oc.chunks_exact_mut(36))
                .zip(od.chunks_exact_mut(6))
                .enumerate()
            {
                let (cy, dy) =
                    core::linear_form(&sys, r[0], r[1]).map_err(|e| core::at_index("rho", i, e))?;
                // Row-major for NumPy; nalgebra is column-major.
                for row in 0..6 {
                    for col in 0..6 {
                        cm[6 * row + col] = cy[(row, col)];
                    }
                }
                dv.copy_from_slice(dy.as_slice());
            }
            Ok(())
        })?;
    }
    Ok((c, d))
}

/// A noise model of the core (`NoiseModel::from_params`), built and checked once by the
/// Python noise classes (`sensing.RangeLinearNoise`, ...) and read by every spec that needs
/// one.
#[pyclass(name = "NoiseModel", module = "cislunar_nav._core", frozen)]
pub struct PyNoiseModel {
    pub inner: NoiseModel,
}

#[pymethods]
impl PyNoiseModel {
    /// The model of the form `kind` ("range_linear", "sqrt_alpha", "constant") with the
    /// parameters of `NoiseModel::from_params`.
    #[new]
    fn new(kind: &str, params: Vec<f64>) -> PyResult<Self> {
        let inner = NoiseModel::from_params(NoiseKind::parse("noise model", kind)?, &params)?;
        Ok(Self { inner })
    }

    /// Weights (W₁(r₁), W₂(r₂)) in radians, (N, 2), at ρ (N, 2).
    fn sigmas<'py>(
        &self,
        py: Python<'py>,
        rho: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let model = self.inner;
        let rs = flat(&rho, 2, "rho")?;
        let out = PyArray2::<f64>::zeros(py, [rs.len() / 2, 2], false);
        {
            let mut rw = out.readwrite();
            let o = rw
                .as_slice_mut()
                .map_err(|_| input_error("output array is not contiguous"))?;
            py.detach(|| -> crate::error::Result<()> {
                for (i, (r, w)) in rs.chunks_exact(2).zip(o.chunks_exact_mut(2)).enumerate() {
                    let (w1, w2) = model
                        .sigmas(r[0], r[1])
                        .map_err(|e| core::at_index("rho", i, e))?;
                    w[0] = w1;
                    w[1] = w2;
                }
                Ok(())
            })?;
        }
        Ok(out)
    }
}

/// How `sensing.add_noise` draws the noise: the mode, the random stream (seed, stream) and
/// the Gauss–Markov correlation time with the sample interval (both or neither).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct NoiseDraw {
    pub mode: String,
    pub seed: u64,
    pub stream: u64,
    pub correlation_time: Option<f64>,
    pub dt: Option<f64>,
}

/// Noisy measurements: `y_m` (N, 6) with weights `sigmas` (N, 2), drawn as `draw` says.
#[pyfunction(name = "_add_noise")]
pub fn add_noise_py<'py>(
    py: Python<'py>,
    y_m: PyReadonlyArray2<'py, f64>,
    sigmas: PyReadonlyArray2<'py, f64>,
    draw: NoiseDraw,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let NoiseDraw {
        mode,
        seed,
        stream,
        correlation_time,
        dt,
    } = draw;
    let mode = NoiseMode::parse("mode", &mode)?;
    let corr = match (correlation_time, dt) {
        (None, _) => None,
        (Some(tau), Some(dt)) => Some(GaussMarkov::new(tau, dt)?),
        (Some(_), None) => {
            return Err(input_error("correlation_time needs the sample interval dt"));
        }
    };
    let ym = flat(&y_m, 6, "y_m")?;
    let sig = flat(&sigmas, 2, "sigmas")?;
    let out = PyArray2::<f64>::zeros(py, [ym.len() / 6, 6], false);
    {
        let mut rw = out.readwrite();
        let o = rw
            .as_slice_mut()
            .map_err(|_| input_error("output array is not contiguous"))?;
        py.detach(|| {
            o.copy_from_slice(ym);
            let mut rng = Rng::stream(seed, stream);
            noise::apply_noise_into(o, sig, mode, corr, &mut rng)
        })?;
    }
    Ok(out)
}

/// The range solver on y_m (N, 6); returns a dict of arrays (filled in place, lock released).
#[pyfunction(name = "_solve_ranges")]
#[pyo3(signature = (y_m, *, threshold, max_residual, visible, fallback))]
pub fn solve_ranges_py<'py>(
    py: Python<'py>,
    y_m: PyReadonlyArray2<'py, f64>,
    threshold: f64,
    max_residual: Option<f64>,
    visible: Option<PyReadonlyArray2<'py, u8>>,
    fallback: Option<PyReadonlyArray2<'py, f64>>,
) -> PyResult<Bound<'py, PyDict>> {
    let settings = RangeSettings::new(threshold, max_residual)?;
    let ym = flat(&y_m, 6, "y_m")?;
    let n = ym.len() / 6;
    let vis = match &visible {
        None => None,
        Some(v) => {
            if v.shape() != [n, 2] {
                return Err(input_error(format!(
                    "visible must have shape ({n}, 2), got {:?}",
                    v.shape()
                )));
            }
            Some(
                v.as_slice()
                    .map_err(|_| input_error("visible must be C-contiguous"))?,
            )
        }
    };
    let fb = match &fallback {
        None => None,
        Some(f) => Some(flat(f, 2, "fallback")?),
    };
    let r1 = PyArray1::<f64>::zeros(py, n, false);
    let r2 = PyArray1::<f64>::zeros(py, n, false);
    let s = PyArray1::<f64>::zeros(py, n, false);
    let res = PyArray1::<f64>::zeros(py, n, false);
    let pos = PyArray1::<bool>::zeros(py, n, false);
    let st = PyArray1::<u8>::zeros(py, n, false);
    {
        let (mut w1, mut w2, mut ws, mut wr) = (
            r1.readwrite(),
            r2.readwrite(),
            s.readwrite(),
            res.readwrite(),
        );
        let (mut wp, mut wst) = (pos.readwrite(), st.readwrite());
        let contiguous = || input_error("output array is not contiguous");
        let cols = range::RangeColumns {
            r1: w1.as_slice_mut().map_err(|_| contiguous())?,
            r2: w2.as_slice_mut().map_err(|_| contiguous())?,
            one_minus_c2: ws.as_slice_mut().map_err(|_| contiguous())?,
            residual: wr.as_slice_mut().map_err(|_| contiguous())?,
            positive: wp.as_slice_mut().map_err(|_| contiguous())?,
            status: wst.as_slice_mut().map_err(|_| contiguous())?,
        };
        let work = || range::solve_into(ym, &settings, vis, fb, cols);
        // Many samples take long enough for Ctrl-C to matter; a few are not worth a thread.
        if ym.len() > 6 * 65536 {
            interruptible(py, work)?;
        } else {
            py.detach(work)?;
        }
    }
    let d = PyDict::new(py);
    d.set_item("r1", r1)?;
    d.set_item("r2", r2)?;
    d.set_item("one_minus_c2", s)?;
    d.set_item("residual", res)?;
    d.set_item("positive", pos)?;
    d.set_item("status", st)?;
    Ok(d)
}

/// The visibility settings of `sensing.visibility` in the core's units (DU, rad, rad/TU).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct VisibilitySpec<'py> {
    pub earth_radius: f64,
    pub moon_radius: f64,
    pub sun_exclusion: Option<f64>,
    pub sun_phase: f64,
    pub sun_rate: f64,
    pub outages: PyReadonlyArray2<'py, f64>,
}

/// Visibility codes (N,) u8 of (t, state) samples; see `visibility` for the bits.
#[pyfunction(name = "_visibility")]
pub fn visibility_py<'py>(
    py: Python<'py>,
    system: &PyCr3bp,
    t: PyReadonlyArray1<'py, f64>,
    states: PyReadonlyArray2<'py, f64>,
    settings: VisibilitySpec<'py>,
) -> PyResult<Bound<'py, PyArray1<u8>>> {
    let sys = system.inner;
    let VisibilitySpec {
        earth_radius,
        moon_radius,
        sun_exclusion,
        sun_phase,
        sun_rate,
        outages,
    } = settings;
    let settings = visibility::VisibilitySettings {
        earth_radius,
        moon_radius,
        sun_exclusion,
        sun_phase,
        sun_rate,
        outages: rows2(outages.as_array(), "outages")?,
        earth_outages: Vec::new(),
    };
    let ts = t
        .as_slice()
        .map_err(|_| input_error("t must be C-contiguous"))?;
    let xs = flat(&states, 6, "states")?;
    let out = PyArray1::<u8>::zeros(py, ts.len(), false);
    {
        let mut rw = out.readwrite();
        let o = rw
            .as_slice_mut()
            .map_err(|_| input_error("output array is not contiguous"))?;
        py.detach(|| visibility::visibility_into(&sys, &settings, ts, xs, o))?;
    }
    Ok(out)
}

/// Refuses `n` values (8 bytes each, one array that NumPy then owns) above the stored-output
/// cap of `crate::limits`.
fn check_rng_n(n: usize) -> PyResult<()> {
    Ok(ensure_output_fits(
        n as f64,
        8,
        &format!("`n` = {n}"),
        "ask for fewer values (a smaller `n`)",
    )?)
}

/// The first `n` 64-bit outputs of stream (seed, stream) of the generator.
#[pyfunction(name = "_rng_u64")]
pub fn rng_u64_py(
    py: Python<'_>,
    seed: u64,
    stream: u64,
    n: usize,
) -> PyResult<Bound<'_, PyArray1<u64>>> {
    check_rng_n(n)?;
    let mut rng = Rng::stream(seed, stream);
    Ok(Array1::from_iter((0..n).map(|_| rng.next_u64())).into_pyarray(py))
}

/// The first `n` standard normals of stream (seed, stream).
#[pyfunction(name = "_rng_normal")]
pub fn rng_normal_py(
    py: Python<'_>,
    seed: u64,
    stream: u64,
    n: usize,
) -> PyResult<Bound<'_, PyArray1<f64>>> {
    check_rng_n(n)?;
    let mut rng = Rng::stream(seed, stream);
    Ok(Array1::from_iter((0..n).map(|_| rng.normal())).into_pyarray(py))
}

/// The physical constants and defaults of the sensing core.
#[pyfunction(name = "_sensing_constants")]
pub fn sensing_constants_py(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("L_STAR_KM", visibility::L_STAR_KM)?;
    d.set_item("GM_KM3_S2", visibility::GM_KM3_S2)?;
    d.set_item("EARTH_RADIUS_KM", visibility::EARTH_RADIUS_KM)?;
    d.set_item("MOON_RADIUS_KM", visibility::MOON_RADIUS_KM)?;
    d.set_item("SYNODIC_MONTH_DAYS", visibility::SYNODIC_MONTH_DAYS)?;
    d.set_item("TIME_UNIT_S", visibility::time_unit_s())?;
    d.set_item("SUN_RATE", visibility::sun_rate())?;
    d.set_item("ARCSEC", noise::ARCSEC)?;
    d.set_item("DEFAULT_THRESHOLD", RangeSettings::DEFAULT_THRESHOLD)?;
    d.set_item("EARTH_OCCULTED", visibility::EARTH_OCCULTED)?;
    d.set_item("MOON_OCCULTED", visibility::MOON_OCCULTED)?;
    d.set_item("EARTH_SUN", visibility::EARTH_SUN)?;
    d.set_item("MOON_SUN", visibility::MOON_SUN)?;
    d.set_item("OUTAGE", visibility::OUTAGE)?;
    d.set_item("EARTH_OUTAGE", visibility::EARTH_OUTAGE)?;
    d.set_item("DROPPED", visibility::DROPPED)?;
    Ok(d)
}

/// Registers the sensing functions on the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(measurement_py, m)?)?;
    m.add_function(wrap_pyfunction!(ranges_py, m)?)?;
    m.add_function(wrap_pyfunction!(linear_form_py, m)?)?;
    m.add_class::<PyNoiseModel>()?;
    m.add_function(wrap_pyfunction!(add_noise_py, m)?)?;
    m.add_function(wrap_pyfunction!(solve_ranges_py, m)?)?;
    m.add_function(wrap_pyfunction!(visibility_py, m)?)?;
    m.add_function(wrap_pyfunction!(rng_u64_py, m)?)?;
    m.add_function(wrap_pyfunction!(rng_normal_py, m)?)?;
    m.add_function(wrap_pyfunction!(sensing_constants_py, m)?)?;
    Ok(())
}
