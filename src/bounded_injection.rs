//! A bounded output injection and robust range handling for the H∞ observer, and the
//! certificate that still holds with them.
//!
//! **Why.** Under heavy-tailed bearings (Student-t, ν = 3) a single outlier of 20–80 σ enters
//! the observer twice: through the gain, and first through the ranges triangulated from it
//! (one 5 700″ Earth outlier took r₂ from 0.032 to 0.012 DU, still inside the paper's box, so
//! that A(ρ) and C_y(ρ) jumped by a factor 17 in s). With poles of 1e4 … 1e9 per TU the estimate
//! follows within a sample: 25 % of the 3 TU stress runs crossed the 3 844 km divergence
//! threshold for a few minutes.
//!
//! **Saturated injection** ("stubborn" observers, Alessandri & Zaccarian 2018): each body's
//! innovation ν_b (three components, at the sample's ρ) is scaled by
//! c_b = min(1, δ W_b(r_b) / ‖ν_b‖), W_b the design's noise weight of that body, so that one
//! sample moves the estimate by at most ‖L_b‖ δ W_b. It is applied as a gain: the step uses
//! L diag(c₁I₃, c₂I₃), frozen over the interval like ρ.
//!
//! **The certificate it keeps** (`injection_certificate`). With c_b ∈ [α, 1] the error system is
//! e' = (A(θ) + L C_b C_y(θ)) e + (B_w + L C_b D_w(θ)) w, C_b = diag(c₁I₃, c₂I₃), affine in
//! (θ, c₁, c₂). If one P ≻ 0 satisfies the bounded real lemma of `synthesis` (with L fixed) at
//! every vertex of θ's polytope times {α, 1}², the saturated observer has ‖z̃‖₂ ≤ γ_α ‖w‖₂ for
//! every parameter trajectory and every time-varying c_b ∈ [α, 1] (quadratic stability; a
//! sector [α, 1] condition on each body's injection, handled exactly by the polytope, not by an
//! S-procedure). Saturation at level δ keeps c_b ≥ α exactly while ‖ν_b‖ ≤ δ W_b / α, so the
//! certificate covers every trajectory whose innovations stay below δ / α_min noise weights,
//! where α_min is the smallest α with a feasible LMI; at α = 1 it
//! is the design's own certificate. Beyond that the loop is not certified, but each sample's
//! injection is bounded.
//!
//! **Range policy** ([`RangePolicy`]): `Clamp` (the default) moves the closed-form ρ onto the
//! box. `Reject` uses the estimate's ranges instead whenever the closed form leaves the box or
//! departs from the estimate's ranges by more than a relative tolerance (the bearing noise
//! makes ~0.3 % at 500″; an outlier tens of per cent). Both keep ρ in the box, where the vertex
//! certificate holds.

use nalgebra::{SMatrix, Vector6};

use crate::error::{ensure, Result};
use crate::model::{RangeBox, Theta};

/// What the observer does with ranges from the closed form (module notes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RangePolicy {
    /// Clamp to the box (when a box is given).
    #[default]
    Clamp,
    /// The estimate's ranges when the closed form is outside the box or departs from them by
    /// more than the tolerance.
    Reject,
}

impl crate::options::Choice for RangePolicy {
    const CHOICES: &'static [(&'static str, Self)] = &[
        ("clamp", RangePolicy::Clamp),
        ("reject", RangePolicy::Reject),
    ];
}

/// The robust settings of an observer: the injection's saturation level and the range policy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Robustness {
    /// δ: each body's innovation norm is capped at δ W_b (`None`: linear injection).
    pub saturation: Option<f64>,
    /// The range policy.
    pub range_policy: RangePolicy,
    /// Relative departure from the estimate's ranges beyond which `Reject` rejects.
    pub range_tolerance: f64,
}

impl Default for Robustness {
    fn default() -> Self {
        Self {
            saturation: None,
            range_policy: RangePolicy::Clamp,
            range_tolerance: Self::DEFAULT_RANGE_TOLERANCE,
        }
    }
}

impl Robustness {
    /// Default relative tolerance of `Reject`: 5 %, fifteen times the range error that 500″
    /// bearings make at the NRHO's worst geometry.
    pub const DEFAULT_RANGE_TOLERANCE: f64 = 0.05;

    /// Checked settings: δ and the tolerance positive and finite.
    pub fn new(
        saturation: Option<f64>,
        range_policy: RangePolicy,
        range_tolerance: f64,
    ) -> Result<Self> {
        if let Some(d) = saturation {
            ensure(d.is_finite() && d > 0.0, || {
                format!("saturation must be positive and finite, got {d}")
            })?;
        }
        ensure(range_tolerance.is_finite() && range_tolerance > 0.0, || {
            format!("range_tolerance must be positive and finite, got {range_tolerance}")
        })?;
        Ok(Self {
            saturation,
            range_policy,
            range_tolerance,
        })
    }

    /// Whether `Reject` refuses closed-form ranges `rho` against the estimate's `est`.
    pub fn rejects(&self, rho: (f64, f64), est: (f64, f64), bx: Option<&RangeBox>) -> bool {
        if self.range_policy != RangePolicy::Reject {
            return false;
        }
        let outside = bx.is_some_and(|b| {
            !(b.r1_min..=b.r1_max).contains(&rho.0) || !(b.r2_min..=b.r2_max).contains(&rho.1)
        });
        // A NaN range is not near: rejected.
        let near = |r: f64, e: f64| (r - e).abs() <= self.range_tolerance * e;
        outside || !near(rho.0, est.0) || !near(rho.1, est.1)
    }

    /// The factors (c₁, c₂) of each body's injection for innovation ν at θ (1 without
    /// saturation or for a zero innovation).
    pub fn factors(&self, nu: &Vector6<f64>, th: &Theta) -> (f64, f64) {
        let Some(delta) = self.saturation else {
            return (1.0, 1.0);
        };
        let cap = |n: f64, w: f64| {
            if n > delta * w {
                delta * w / n
            } else {
                1.0
            }
        };
        (
            cap(nu.fixed_rows::<3>(0).norm(), th.w1),
            cap(nu.fixed_rows::<3>(3).norm(), th.w2),
        )
    }
}

/// Scales each body's three columns of `l` by its factor.
pub fn scale_columns<const R: usize>(l: &mut SMatrix<f64, R, 6>, (c1, c2): (f64, f64)) {
    for j in 0..3 {
        l.column_mut(j).scale_mut(c1);
        l.column_mut(j + 3).scale_mut(c2);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::LpvModel;
    use crate::sensing::noise::NoiseModel;

    #[test]
    fn factors_cap_each_body_and_are_one_without_saturation() {
        let m = LpvModel::new(0.01215, 1.0, NoiseModel::constant(1e-3, 2e-3).unwrap()).unwrap();
        let th = m.theta(1.0, 0.1);
        let nu = Vector6::new(3e-3, 4e-3, 0.0, 1e-3, 0.0, 0.0);
        assert_eq!(Robustness::default().factors(&nu, &th), (1.0, 1.0));
        let r = Robustness::new(Some(2.0), RangePolicy::Clamp, 0.05).unwrap();
        // Earth: ‖ν₁‖ = 5e-3 > 2 · 1e-3, scaled to 2e-3; Moon: 1e-3 < 4e-3, unchanged.
        let (c1, c2) = r.factors(&nu, &th);
        assert!((c1 - 0.4).abs() < 1e-15 && c2 == 1.0, "{c1} {c2}");
        let mut l = nalgebra::Matrix6::from_element(1.0);
        scale_columns(&mut l, (c1, c2));
        assert!((l[(5, 2)] - 0.4).abs() < 1e-15 && l[(0, 3)] == 1.0);
        assert!(Robustness::new(Some(0.0), RangePolicy::Clamp, 0.05).is_err());
        assert!(Robustness::new(None, RangePolicy::Reject, f64::NAN).is_err());
    }

    #[test]
    fn reject_refuses_ranges_outside_the_box_or_far_from_the_estimate() {
        let r = Robustness::new(None, RangePolicy::Reject, 0.05).unwrap();
        let bx = RangeBox::PAPER;
        let est = (1.0, 0.1);
        assert!(!r.rejects((1.01, 0.104), est, Some(&bx)));
        assert!(r.rejects((1.0, 0.06), est, Some(&bx)));
        assert!(r.rejects((1.0, f64::NAN), est, None));
        assert!(r.rejects((bx.r1_max * 1.01, 0.1), (bx.r1_max, 0.1), Some(&bx)));
        assert!(!Robustness::default().rejects((9.0, 9.0), est, Some(&bx)));
    }
}
