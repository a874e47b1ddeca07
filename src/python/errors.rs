//! The one place where core errors become Python exceptions. Bad input is a `ValueError`
//! subclass (as python-control does), numerical failures are `RuntimeError` subclasses.

use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

use crate::error::CoreError;

create_exception!(
    cislunar_nav,
    InputError,
    PyValueError,
    "An argument is outside its domain: a shape, a sign, a non-finite value, a range."
);
create_exception!(
    cislunar_nav,
    IntegrationError,
    PyRuntimeError,
    "The integrator could not follow the trajectory within tolerance."
);
create_exception!(
    cislunar_nav,
    SynthesisError,
    PyRuntimeError,
    "An observer synthesis is infeasible or its LMI solve failed; the message has the solver status."
);
create_exception!(
    cislunar_nav,
    SolverError,
    PyRuntimeError,
    "A conic solve ended without a solution."
);
create_exception!(
    cislunar_nav,
    ConvergenceError,
    PyRuntimeError,
    "An iterative method (differential correction, continuation, a family search) stopped without \
meeting its tolerance. Attributes: `iterations` (updates applied) and `residual` (the last one)."
);

create_exception!(
    cislunar_nav,
    HinfInfeasibleError,
    PyRuntimeError,
    "The H-infinity filter's existence condition failed. Attributes: `step` (the sample index), \
`t` (its time) and `gamma`."
);

impl From<CoreError> for PyErr {
    fn from(e: CoreError) -> Self {
        match e {
            CoreError::InvalidInput(_) | CoreError::Singularity { .. } => {
                InputError::new_err(e.to_string())
            }
            CoreError::IntegrationFailed { .. } => IntegrationError::new_err(e.to_string()),
            CoreError::Interrupted => pyo3::exceptions::PyKeyboardInterrupt::new_err(e.to_string()),
            CoreError::Solver(_) => SolverError::new_err(e.to_string()),
            CoreError::Synthesis(_) => SynthesisError::new_err(e.to_string()),
            CoreError::HinfInfeasible { step, t, gamma } => {
                let err = HinfInfeasibleError::new_err(e.to_string());
                Python::attach(|py| {
                    let v = err.value(py);
                    let _ = v.setattr("step", step);
                    let _ = v.setattr("t", t);
                    let _ = v.setattr("gamma", gamma);
                });
                err
            }
            CoreError::Convergence {
                iterations,
                residual,
                ..
            } => {
                let err = ConvergenceError::new_err(e.to_string());
                // The attributes let callers react (retry from another guess, report the
                // residual) without parsing the message.
                Python::attach(|py| {
                    let v = err.value(py);
                    let _ = v.setattr("iterations", iterations);
                    let _ = v.setattr("residual", residual);
                });
                err
            }
        }
    }
}

/// Registers the exception classes on the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("InputError", py.get_type::<InputError>())?;
    m.add("IntegrationError", py.get_type::<IntegrationError>())?;
    m.add("SolverError", py.get_type::<SolverError>())?;
    m.add("SynthesisError", py.get_type::<SynthesisError>())?;
    m.add("ConvergenceError", py.get_type::<ConvergenceError>())?;
    m.add("HinfInfeasibleError", py.get_type::<HinfInfeasibleError>())?;
    Ok(())
}

/// An input error with a message.
pub fn input_error(msg: impl Into<String>) -> PyErr {
    InputError::new_err(msg.into())
}
