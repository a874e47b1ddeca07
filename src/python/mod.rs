//! The binding layer: only conversions and argument checks live here; the numerics are in the
//! core modules. Compiled with the `python` feature into `cislunar_nav._core`.

mod arc_schedule;
mod convert;
mod design_extensions;
mod dynamics;
mod ephemeris;
mod errors;
mod estimator;
mod filters;
mod injection;
mod integration;
mod interrupt;
mod orbits;
mod pcrlb;
mod scenario;
mod scheduled;
mod sensing;
mod simulation;
mod synthesis;
mod trade;

use pyo3::prelude::*;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    errors::register(m)?;
    m.add_class::<dynamics::PyCr3bp>()?;
    m.add_class::<integration::PyEvent>()?;
    m.add_function(wrap_pyfunction!(integration::propagate_py, m)?)?;
    m.add_function(wrap_pyfunction!(integration::propagate_batch_py, m)?)?;
    m.add_class::<orbits::PyHaloFamily>()?;
    m.add_function(wrap_pyfunction!(orbits::correct_periodic_py, m)?)?;
    m.add_function(wrap_pyfunction!(orbits::range_extremes_py, m)?)?;
    sensing::register(m)?;
    ephemeris::register(m)?;
    m.add_function(wrap_pyfunction!(convert::range_box_py, m)?)?;
    m.add_function(wrap_pyfunction!(simulation::check_truth_py, m)?)?;
    m.add_function(wrap_pyfunction!(simulation::simulate_py, m)?)?;
    m.add_function(wrap_pyfunction!(simulation::initial_estimate_py, m)?)?;
    m.add_function(wrap_pyfunction!(simulation::truth_constants_py, m)?)?;
    m.add_function(wrap_pyfunction!(simulation::paper_py, m)?)?;
    m.add_class::<simulation::PyHinfObserver>()?;
    m.add_function(wrap_pyfunction!(filters::ekf_run_py, m)?)?;
    m.add_function(wrap_pyfunction!(filters::filter_check_py, m)?)?;
    m.add_function(wrap_pyfunction!(filters::innovation_check_py, m)?)?;
    m.add_function(wrap_pyfunction!(filters::ekf_predict_py, m)?)?;
    m.add_function(wrap_pyfunction!(filters::ukf_run_py, m)?)?;
    m.add_function(wrap_pyfunction!(estimator::estimator_run_py, m)?)?;
    m.add_function(wrap_pyfunction!(estimator::smallest_feasible_gamma_py, m)?)?;
    m.add_function(wrap_pyfunction!(estimator::hinf_linear_run_py, m)?)?;
    m.add_function(wrap_pyfunction!(synthesis::lpv_matrices_py, m)?)?;
    m.add_function(wrap_pyfunction!(synthesis::synthesize_py, m)?)?;
    m.add_function(wrap_pyfunction!(synthesis::synthesis_problem_py, m)?)?;
    m.add_function(wrap_pyfunction!(synthesis::synthesize_h2_py, m)?)?;
    m.add_function(wrap_pyfunction!(synthesis::synthesize_h2_dmc_py, m)?)?;
    design_extensions::register(m)?;
    m.add_function(wrap_pyfunction!(injection::sector_certificate_py, m)?)?;
    m.add_function(wrap_pyfunction!(injection::smallest_certified_alpha_py, m)?)?;
    m.add_function(wrap_pyfunction!(scheduled::synthesize_scheduled_py, m)?)?;
    m.add_function(wrap_pyfunction!(scheduled::fit_information_py, m)?)?;
    m.add_function(wrap_pyfunction!(scheduled::schedule_theta_py, m)?)?;
    m.add_function(wrap_pyfunction!(scheduled::schedule_observer_py, m)?)?;
    m.add_function(wrap_pyfunction!(scheduled::run_with_los_py, m)?)?;
    m.add_function(wrap_pyfunction!(arc_schedule::arc_observer_py, m)?)?;
    m.add_function(wrap_pyfunction!(arc_schedule::arc_index_py, m)?)?;
    m.add_function(wrap_pyfunction!(arc_schedule::noise_bound_py, m)?)?;
    m.add_function(wrap_pyfunction!(arc_schedule::clock_observer_py, m)?)?;
    m.add_function(wrap_pyfunction!(arc_schedule::clock_gain_py, m)?)?;
    m.add_function(wrap_pyfunction!(arc_schedule::synthesize_periodic_py, m)?)?;
    m.add_function(wrap_pyfunction!(trade::monte_carlo_py, m)?)?;
    m.add_function(wrap_pyfunction!(trade::time_study_py, m)?)?;
    m.add_function(wrap_pyfunction!(trade::study_group_size_py, m)?)?;
    // Runs a study advances in lockstep at most (`trade::study_group_in`): its progress
    // chunks are multiples of it.
    m.add("_LOCKSTEP_RUNS", crate::integration::LANES)?;
    m.add_function(wrap_pyfunction!(pcrlb::pcrlb_py, m)?)?;
    m.add_function(wrap_pyfunction!(pcrlb::pcrlb_linear_py, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
