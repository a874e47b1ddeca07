//! cislunar_nav core: the numerical parts of bearing-only cislunar navigation, free of Python.
//!
//! Modules follow the data flow of the paper ("Robust Cislunar Navigation via LFT-Based H∞
//! Filtering with Bearing-Only Measurements"): CR3BP dynamics, integration, periodic orbits and
//! the range envelope, sensing (with the seeded random numbers in `random`), the LPV model, the
//! LMI layer and the H∞ synthesis; the truth simulation with its models beyond the CR3BP
//! (`truth`) and the Monte Carlo studies (`trade`).
//! The pyo3 bindings sit in `python/` behind the `python` feature.

// Link the system OpenBLAS that Clarabel's SDP support needs.
extern crate openblas_src;

pub mod arc_schedule;
pub mod bounded_injection;
pub mod cancel;
pub mod cholesky;
pub mod discrete_synthesis;
pub mod disturbance;
pub mod dmc;
pub mod dmc_design;
pub mod dynamics;
pub mod ephemeris;
pub mod error;
pub mod estimator;
pub mod expm;
pub mod filters;
pub mod guaranteed_cost;
pub mod hinf_filter;
pub mod imm;
pub mod injection_certificate;
pub mod integration;
pub mod kalman_bound;
pub mod limits;
pub mod lmi;
pub mod model;
pub mod observer;
pub mod ode;
pub mod options;
pub mod orbits;
pub mod paper;
pub mod parallel;
pub mod pcrlb;
pub mod random;
pub mod range_box;
pub mod robust_update;
pub mod scheduled_gain;
pub mod scheduled_lmis;
pub mod scheduled_synthesis;
pub mod sensing;
pub mod sensing_precision;
pub mod simulation;
pub mod small_expm;
pub mod synthesis;
pub mod trade;
pub mod truth;

#[cfg(feature = "python")]
mod python;

pub use dynamics::Cr3bp;
pub use error::CoreError;
