//! Binding of the CR3BP (`cislunar_nav.Cr3bp`).

use numpy::ndarray::Array1;
use numpy::{AllowTypeChange, IntoPyArray, PyArrayLikeDyn};
use pyo3::prelude::*;
use pyo3::IntoPyObjectExt;

use super::convert::{mat_out, mats6_out, reject_complex, rows6_out, states6, vec6_out};
use crate::dynamics::{Body, Cr3bp, MU_EARTH_MOON};

/// Circular restricted three-body problem in the normalized rotating frame.
///
/// Parameters
/// ----------
/// mu : float
///     Mass ratio μ = m₂ / (m₁ + m₂), in (0, 0.5]; default the paper's 0.01215.
#[pyclass(name = "Cr3bp", module = "cislunar_nav._core", frozen)]
#[derive(Clone)]
pub struct PyCr3bp {
    pub inner: Cr3bp,
}

impl PyCr3bp {
    /// States checked for finiteness and for being away from the primaries' centres.
    fn checked_states(
        &self,
        obj: &Bound<'_, PyAny>,
        what: &str,
    ) -> PyResult<(Vec<nalgebra::Vector6<f64>>, bool)> {
        reject_complex(obj, what)?;
        let a: PyArrayLikeDyn<'_, f64, AllowTypeChange> = obj.extract()?;
        let (xs, single) = states6(&a.as_array(), what)?;
        for x in &xs {
            self.inner.check_state(x)?;
        }
        Ok((xs, single))
    }
}

#[pymethods]
impl PyCr3bp {
    #[new]
    #[pyo3(signature = (mu = MU_EARTH_MOON), text_signature = "(mu=0.01215)")]
    fn new(mu: f64) -> PyResult<Self> {
        Ok(Self {
            inner: Cr3bp::new(mu)?,
        })
    }

    /// Mass ratio μ = m₂ / (m₁ + m₂).
    #[getter]
    fn mu(&self) -> f64 {
        self.inner.mu()
    }

    /// State derivative (paper eq. `normalized_dynamics`) of one state (6,) or many (N, 6).
    fn eom<'py>(&self, py: Python<'py>, state: &Bound<'py, PyAny>) -> PyResult<Py<PyAny>> {
        let (xs, single) = self.checked_states(state, "state")?;
        let out: Vec<_> = xs.iter().map(|x| self.inner.eom(x)).collect();
        if single {
            vec6_out(py, &out[0]).into_py_any(py)
        } else {
            rows6_out(py, &out).into_py_any(py)
        }
    }

    /// Analytic Jacobian of the vector field: (6, 6) for one state, (N, 6, 6) for many.
    fn jacobian<'py>(&self, py: Python<'py>, state: &Bound<'py, PyAny>) -> PyResult<Py<PyAny>> {
        let (xs, single) = self.checked_states(state, "state")?;
        let out: Vec<_> = xs.iter().map(|x| self.inner.jacobian(x)).collect();
        if single {
            mat_out(py, &out[0]).into_py_any(py)
        } else {
            mats6_out(py, &out).into_py_any(py)
        }
    }

    /// Jacobi constant C = 2U − |v|²: a float for one state, an (N,) array for many.
    fn jacobi<'py>(&self, py: Python<'py>, states: &Bound<'py, PyAny>) -> PyResult<Py<PyAny>> {
        let (xs, single) = self.checked_states(states, "states")?;
        if single {
            self.inner.jacobi(&xs[0]).into_py_any(py)
        } else {
            Array1::from_iter(xs.iter().map(|x| self.inner.jacobi(x)))
                .into_pyarray(py)
                .into_py_any(py)
        }
    }

    /// Libration points L1..L5 as a (5, 3) array.
    fn lagrange_points<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray2<f64>> {
        let l = self.inner.lagrange_points();
        numpy::ndarray::Array2::from_shape_fn((5, 3), |(i, j)| l[i][j]).into_pyarray(py)
    }

    /// Positions of the Earth and the Moon as a (2, 3) array.
    fn primaries<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray2<f64>> {
        let e = self.inner.primary(Body::Earth);
        let m = self.inner.primary(Body::Moon);
        numpy::ndarray::Array2::from_shape_fn((2, 3), |(i, j)| if i == 0 { e[j] } else { m[j] })
            .into_pyarray(py)
    }

    fn __repr__(&self) -> String {
        format!("Cr3bp(mu={})", self.inner.mu())
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .cast::<PyCr3bp>()
            .is_ok_and(|o| o.get().inner == self.inner)
    }

    fn __hash__(&self) -> u64 {
        self.inner.mu().to_bits()
    }

    fn __getnewargs__(&self) -> (f64,) {
        (self.inner.mu(),)
    }
}
