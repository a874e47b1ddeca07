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

/// The NEES eᵀP⁻¹e from P = L D Lᵀ (unit lower L from P's lower triangle, no square roots):
/// Σ zᵢ²/dᵢ with L z = e, a third of the work of the LU solve it replaces and the same value
/// to rounding (relative 1e-15 for the filters' well-conditioned P). A P that is not
/// numerically positive definite (a pivot dᵢ ≤ 0 or not finite) goes through the LU solve,
/// as before, whose value may then be negative or NaN.
#[inline]
fn nees(p: &Matrix6<f64>, e: &Vector6<f64>) -> f64 {
    let mut l = [[0.0; 6]; 6];
    let mut d = [0.0; 6];
    for j in 0..6 {
        let mut dj = p[(j, j)];
        for k in 0..j {
            dj -= l[j][k] * l[j][k] * d[k];
        }
        if !(dj > 0.0 && dj.is_finite()) {
            return p.lu().solve(e).map_or(f64::NAN, |s| e.dot(&s));
        }
        d[j] = dj;
        for i in (j + 1)..6 {
            let mut s = p[(i, j)];
            for k in 0..j {
                s -= l[i][k] * l[j][k] * d[k];
            }
            l[i][j] = s / dj;
        }
    }
    let mut z = [0.0; 6];
    let mut sum = 0.0;
    for i in 0..6 {
        let mut zi = e[i];
        for k in 0..i {
            zi -= l[i][k] * z[k];
        }
        z[i] = zi;
        sum += zi * zi / d[i];
    }
    sum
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The LDLᵀ NEES against the LU solve on SPD matrices from well to badly conditioned
    /// (condition up to ~1e13, where the two differ by rounding amplified by the condition), and an
    /// indefinite P falls back to the LU value.
    #[test]
    fn nees_is_the_lu_value_to_rounding() {
        let e = Vector6::new(1e-4, -3e-5, 2e-4, 1e-7, -4e-7, 2e-6);
        for (spread, tol) in [(1.0f64, 1e-14), (1e3, 1e-12), (1e6, 1e-9)] {
            // P = W K W: K_ij = 0.5^|i−j| (SPD, condition ≈ 9), W = diag of σ's spread over
            // `spread`: the condition is about 9 · spread².
            let k = Matrix6::from_fn(|i, j| 0.5f64.powi((i as i32 - j as i32).abs()));
            let w = Matrix6::from_diagonal(&Vector6::from_fn(|i, _| {
                1e-4 * spread.powf(i as f64 / 5.0)
            }));
            let p = w * k * w;
            let lu = e.dot(&p.lu().solve(&e).unwrap());
            let v = nees(&p, &e);
            assert!(((v - lu) / lu).abs() < tol, "spread {spread}: {v} vs {lu}");
        }
        let mut p = Matrix6::identity();
        p[(2, 2)] = -1.0;
        let lu = e.dot(&p.lu().solve(&e).unwrap());
        assert_eq!(nees(&p, &e), lu);
        assert!(nees(&Matrix6::zeros(), &e).is_nan());
    }
}
