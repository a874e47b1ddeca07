//! The paper's numbers, in one place: μ, the initial state x(0) and its error x̃(0) of the
//! Simulation Setup, Table I, the bearing noise η, and two times of its orbit (the second
//! y = 0 crossing of x(0) itself, and the period after differential correction). The
//! Python module `cislunar_nav.paper` re-exports these values.

use crate::range_box::RangeBox;

/// Earth–Moon mass ratio μ of the paper.
pub const MU: f64 = crate::dynamics::MU_EARTH_MOON;

/// x(0): a southern L2 NRHO state at a y = 0 crossing (Simulation Setup).
pub const X0: [f64; 6] = [1.02950089, 0.0, -0.18680810, 0.0, -0.11898000, 0.0];

/// x̃(0): the initial estimation error, x̂(0) = x(0) − x̃(0) (Simulation Setup).
pub const X0_ERROR: [f64; 6] = [0.26e-4, -0.13e-4, 0.13e-4, 0.68e-4, -0.29e-4, 0.29e-4];

/// Table I: the range box of the design.
pub const TABLE_I: RangeBox = RangeBox::PAPER;

/// η_min and η_max of eq. `sensor-noises`, arcseconds.
pub const ETA_ARCSEC: (f64, f64) = (50.0, 500.0);

/// Second y = 0 crossing of x(0) as printed (TU): one revolution of the uncorrected state,
/// used as a period guess and as the length of one revolution of samples.
pub const REVOLUTION: f64 = 1.60997;

/// Period of the orbit through x(0) after differential correction (TU), to 7 digits
/// (`orbits::correct_periodic` gives 1.6099457…; ≈ 6.99 days).
pub const PERIOD: f64 = 1.6099457;
