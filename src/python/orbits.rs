//! Bindings of the periodic-orbit tools (`cislunar_nav.orbits`): `_correct_periodic`,
//! `_range_extremes` and the `_HaloFamily` class. Orbits cross the boundary as dicts of NumPy
//! arrays that `cislunar_nav.orbits.PeriodicOrbit` wraps.

use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{AllowTypeChange, Complex64, IntoPyArray, PyArrayLike1};
use pyo3::prelude::*;

use super::interrupt::{interruptible, interruptible_here};
use pyo3::types::PyDict;

use super::convert::{mat_out, state6, vec6_out};
use super::dynamics::PyCr3bp;
use super::errors::input_error;
use crate::integration::Tolerances;
use crate::options::Choice;
use crate::orbits::{
    self, ContinuationSettings, FamilyTarget, Fix, HaloFamily, OrbitSettings, PeriodicOrbit,
    TargetKind,
};

/// An orbit as the dict `PeriodicOrbit` is built from.
fn orbit_dict<'py>(py: Python<'py>, o: &PeriodicOrbit) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("state0", vec6_out(py, &o.state0))?;
    d.set_item("period", o.period)?;
    d.set_item("monodromy", mat_out(py, &o.monodromy))?;
    d.set_item("monodromy_defect", o.monodromy_defect)?;
    let ev: Array1<Complex64> = o
        .eigenvalues
        .iter()
        .map(|c| Complex64::new(c.re, c.im))
        .collect();
    d.set_item("eigenvalues", ev.into_pyarray(py))?;
    d.set_item("stability_index", o.stability_index)?;
    d.set_item("jacobi", o.jacobi)?;
    d.set_item("perilune", o.perilune)?;
    d.set_item("apolune", o.apolune)?;
    d.set_item("closure_error", o.closure_error)?;
    d.set_item("iterations", o.iterations)?;
    d.set_item("residual", o.residual)?;
    Ok(d)
}

/// Differential correction of a symmetric periodic orbit; see `cislunar_nav.orbits.correct_periodic`.
#[pyfunction(name = "_correct_periodic")]
#[pyo3(signature = (system, y0, *, fix, tol, max_iter))]
pub fn correct_periodic_py<'py>(
    py: Python<'py>,
    system: &PyCr3bp,
    y0: PyArrayLike1<'py, f64, AllowTypeChange>,
    fix: &str,
    tol: f64,
    max_iter: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let sys = system.inner;
    let x0 = state6(&y0.as_array().into_dyn(), "y0")?;
    let fix = Fix::parse("fix", fix)?;
    let s = OrbitSettings {
        tol,
        max_iter,
        ..Default::default()
    };
    let o = interruptible_here(py, || orbits::correct_periodic(&sys, &x0, fix, &s))?;
    orbit_dict(py, &o)
}

/// Extremes (r1_min, r1_max, r2_min, r2_max) along the trajectory from `y0` over `duration`.
#[pyfunction(name = "_range_extremes")]
#[pyo3(signature = (system, y0, duration, *, rtol, atol))]
pub fn range_extremes_py(
    py: Python<'_>,
    system: &PyCr3bp,
    y0: PyArrayLike1<'_, f64, AllowTypeChange>,
    duration: f64,
    rtol: f64,
    atol: f64,
) -> PyResult<(f64, f64, f64, f64)> {
    let sys = system.inner;
    let x0 = state6(&y0.as_array().into_dyn(), "y0")?;
    let tol = Tolerances {
        rtol,
        atol,
        ..Default::default()
    };
    let e = interruptible_here(py, || orbits::range_extremes(&sys, &x0, duration, &tol))?;
    Ok((e.r1_min, e.r1_max, e.r2_min, e.r2_max))
}

/// The L2 halo family computed by pseudo-arclength continuation (see `cislunar_nav.orbits.HaloFamily`).
#[pyclass(name = "_HaloFamily", module = "cislunar_nav._core", frozen)]
pub struct PyHaloFamily {
    sys: crate::dynamics::Cr3bp,
    settings: ContinuationSettings,
    inner: HaloFamily,
}

/// The continuation settings `orbits.HaloFamily` passes (pseudo-arclength steps, the member
/// cap, the low-perilune and near-planar stops, the corrector's tolerance).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct ContinuationSpec {
    pub ds0: f64,
    pub ds_max: f64,
    pub ds_min: f64,
    pub max_members: usize,
    pub perilune_min: f64,
    pub z_planar: f64,
    pub tol: f64,
}

#[pymethods]
impl PyHaloFamily {
    /// Continues the family through `seed` with the steps and stops of `settings`.
    #[new]
    fn new(
        py: Python<'_>,
        system: &PyCr3bp,
        seed: PyArrayLike1<'_, f64, AllowTypeChange>,
        settings: ContinuationSpec,
    ) -> PyResult<Self> {
        let ContinuationSpec {
            ds0,
            ds_max,
            ds_min,
            max_members,
            perilune_min,
            z_planar,
            tol,
        } = settings;
        let sys = system.inner;
        let x0 = state6(&seed.as_array().into_dyn(), "seed")?;
        let d = ContinuationSettings::default();
        let settings = ContinuationSettings {
            orbit: OrbitSettings { tol, ..d.orbit },
            ds0,
            ds_min,
            ds_max,
            max_members,
            perilune_min,
            z_planar,
            ..d
        };
        let inner = interruptible(py, || HaloFamily::continue_from(&sys, &x0, &settings))?;
        Ok(Self {
            sys,
            settings,
            inner,
        })
    }

    fn __len__(&self) -> usize {
        self.inner.members.len()
    }

    /// Index of the seed orbit among the members.
    #[getter]
    fn seed_index(&self) -> usize {
        self.inner.seed_index
    }

    /// Why the continuation stopped at the near-planar and at the low-perilune end.
    #[getter]
    fn stop_reasons(&self) -> (String, String) {
        (
            self.inner.stop_ascending.clone(),
            self.inner.stop_descending.clone(),
        )
    }

    /// Member `i` as an orbit dict.
    fn orbit<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyDict>> {
        let o = self.inner.members.get(i).ok_or_else(|| {
            input_error(format!(
                "member index {i} out of range for {} members",
                self.inner.members.len()
            ))
        })?;
        orbit_dict(py, o)
    }

    /// Columns of the member table: state0 (N, 6), period, jacobi, perilune, apolune,
    /// stability_index (N,), eigenvalues (N, 6) complex, monodromy (N, 6, 6), and the
    /// continuation tangent (N, 4) in (x0, z0, vy0, T/2).
    fn table<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let m = &self.inner.members;
        let n = m.len();
        let col = |f: &dyn Fn(&PeriodicOrbit) -> f64| Array1::from_iter(m.iter().map(f));
        let d = PyDict::new(py);
        d.set_item(
            "state0",
            Array2::from_shape_fn((n, 6), |(i, j)| m[i].state0[j]).into_pyarray(py),
        )?;
        d.set_item("period", col(&|o| o.period).into_pyarray(py))?;
        d.set_item("jacobi", col(&|o| o.jacobi).into_pyarray(py))?;
        d.set_item("perilune", col(&|o| o.perilune).into_pyarray(py))?;
        d.set_item("apolune", col(&|o| o.apolune).into_pyarray(py))?;
        d.set_item(
            "stability_index",
            col(&|o| o.stability_index).into_pyarray(py),
        )?;
        d.set_item("closure_error", col(&|o| o.closure_error).into_pyarray(py))?;
        d.set_item(
            "eigenvalues",
            Array2::from_shape_fn((n, 6), |(i, j)| {
                Complex64::new(m[i].eigenvalues[j].re, m[i].eigenvalues[j].im)
            })
            .into_pyarray(py),
        )?;
        d.set_item(
            "monodromy",
            Array3::from_shape_fn((n, 6, 6), |(k, i, j)| m[k].monodromy[(i, j)]).into_pyarray(py),
        )?;
        let p = &self.inner.points;
        d.set_item(
            "tangent",
            Array2::from_shape_fn((n, 4), |(i, j)| p[i].tangent[j]).into_pyarray(py),
        )?;
        Ok(d)
    }

    /// The orbit of the family with exactly this `period` (TU) or `perilune` radius (DU),
    /// re-corrected from the bracketing member.
    fn search<'py>(&self, py: Python<'py>, kind: &str, value: f64) -> PyResult<Bound<'py, PyDict>> {
        let target = FamilyTarget::new(TargetKind::parse("kind", kind)?, value);
        let o = interruptible_here(py, || self.inner.search(&self.sys, target, &self.settings))?;
        orbit_dict(py, &o)
    }
}
