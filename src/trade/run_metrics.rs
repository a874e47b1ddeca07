//! The per-run error metrics of a study (module notes of [`crate::trade`]), accumulated one
//! sample at a time so that a study keeps no history of estimates, covariances or errors
//! unless it is asked for one: its memory grows with the runs, not with runs × samples.

use nalgebra::{Matrix6, Vector6};

/// The metrics of one run and filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunMetrics {
    /// RMS error per state component.
    pub rms: [f64; 6],
    /// Maximum absolute error per state component.
    pub max_abs: [f64; 6],
    /// Mean NEES over the samples (NaN without a covariance).
    pub nees_mean: f64,
    /// Fraction of samples with the NEES inside the bounds (NaN without a covariance).
    pub nees_inside: f64,
    /// See the module notes of [`crate::trade`].
    pub diverged: bool,
}

/// The metrics of a failed filter: NaN, diverged.
pub(crate) fn failed() -> RunMetrics {
    RunMetrics {
        rms: [f64::NAN; 6],
        max_abs: [f64::NAN; 6],
        nees_mean: f64::NAN,
        nees_inside: f64::NAN,
        diverged: true,
    }
}

/// Running sums of [`metrics`]: the same sums in the same order, so the result is the same
/// to the bit as [`metrics`] of the whole history.
#[derive(Debug, Clone, Copy)]
pub struct MetricsAccumulator {
    n: usize,
    sq: [f64; 6],
    mx: [f64; 6],
    diverged: bool,
    covariance: bool,
    nees_sum: f64,
    inside: usize,
    nees_bounds: (f64, f64),
    divergence_threshold: f64,
}

impl MetricsAccumulator {
    /// No samples yet; `covariance`: the filter gives a P with each estimate (the NEES).
    pub fn new(covariance: bool, nees_bounds: (f64, f64), divergence_threshold: f64) -> Self {
        Self {
            n: 0,
            sq: [0.0; 6],
            mx: [0.0; 6],
            diverged: false,
            covariance,
            nees_sum: 0.0,
            inside: 0,
            nees_bounds,
            divergence_threshold,
        }
    }

    /// Adds the error e = x − x̂ of one sample, with the filter's P there (if it has one).
    #[inline]
    pub fn add(&mut self, e: &Vector6<f64>, p: Option<&Matrix6<f64>>) {
        self.n += 1;
        for i in 0..6 {
            self.sq[i] += e[i] * e[i];
            // NaN-propagating maximum, like numpy's.
            let a = e[i].abs();
            self.mx[i] = if a.is_nan() || self.mx[i].is_nan() {
                f64::NAN
            } else {
                self.mx[i].max(a)
            };
        }
        let pos = e.fixed_rows::<3>(0).norm();
        // A NaN norm is caught by the finiteness check.
        if pos > self.divergence_threshold || !e.iter().all(|v| v.is_finite()) {
            self.diverged = true;
        }
        if let (true, Some(pk)) = (self.covariance, p) {
            let (lo, hi) = self.nees_bounds;
            let v = nees(pk, e);
            self.nees_sum += v;
            if v >= lo && v <= hi {
                self.inside += 1;
            }
        }
    }

    /// The metrics of the samples added so far.
    pub fn finish(&self) -> RunMetrics {
        let n = self.n as f64;
        let (nees_mean, nees_inside) = if self.covariance {
            (self.nees_sum / n, self.inside as f64 / n)
        } else {
            (f64::NAN, f64::NAN)
        };
        RunMetrics {
            rms: self.sq.map(|s| (s / n).sqrt()),
            max_abs: self.mx,
            nees_mean,
            nees_inside,
            diverged: self.diverged,
        }
    }
}

/// The NEES eᵀ P⁻¹ e: by P's square-root-free L D Lᵀ factor (a covariance;
/// `cholesky::inverse_quadratic_form`), else (P not positive definite numerically) by its LU
/// decomposition; NaN when P is singular.
#[inline]
fn nees(p: &Matrix6<f64>, e: &Vector6<f64>) -> f64 {
    match crate::cholesky::inverse_quadratic_form(p, e) {
        Some(v) => v,
        None => p.lu().solve(e).map_or(f64::NAN, |s| e.dot(&s)),
    }
}

/// The metrics of errors `e` (and covariances `p`, if any, one per error).
pub fn metrics(
    e: &[Vector6<f64>],
    p: Option<&[Matrix6<f64>]>,
    nees_bounds: (f64, f64),
    divergence_threshold: f64,
) -> RunMetrics {
    let mut acc = MetricsAccumulator::new(p.is_some(), nees_bounds, divergence_threshold);
    for (k, ek) in e.iter().enumerate() {
        acc.add(ek, p.and_then(|ps| ps.get(k)));
    }
    acc.finish()
}
