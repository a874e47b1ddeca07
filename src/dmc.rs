//! Dynamic model compensation: three first-order Gauss–Markov acceleration states appended to
//! the filters' state (Tapley, Schutz & Born 2004, *Statistical Orbit Determination*, §4.9;
//! Tapley & Ingram 1973), so that a filter can absorb a persistent unmodeled acceleration
//! (the Sun of the bicircular truth) that its white process noise does not cover.
//!
//! Model, with c = 1/τ and B = [0; I₃] (the acceleration enters the velocity rates):
//!
//! - ẋ = f(x) + B a,  ȧ = −c a + w,  E[w(t) w(s)ᵀ] = q δ(t − s) I₃,  q = 2σ_a²/τ,
//!   so that a is stationary with per-axis standard deviation σ_a and correlation time τ.
//! - Mean over an interval Δt: the CR3BP with the extra acceleration a(t) = a_k e^(−c (t − t_k))
//!   ([`Compensated`]), and a_{k+1} = e^(−cΔt) a_k.
//! - Discrete transition of the augmented error state (A the CR3BP Jacobian, frozen):
//!   F = [Φ Ψ; 0 e^(−cΔt) I₃] with Ψ = ∫₀^Δt e^(A(Δt−s)) B e^(−cs) ds
//!   = e^(−cΔt) Σ_k (A + cI)^k Δt^(k+1)/(k+1)! B (the identity e^(A u) e^(−c(Δt−u)) =
//!   e^(−cΔt) e^((A+cI)u)); the filters take Φ from their own prediction (Magnus or the
//!   variational equations) and Ψ from this series, summed to rounding (five terms at 10 s).
//! - Discrete process noise (Van Loan 1978): Q_gm = ∫₀^Δt M(s) q M(s)ᵀ ds, M(s) = e^(F s) G =
//!   [Ψ(s); e^(−cs) I₃], G = [0; 0; I₃], by 6-point Gauss–Legendre quadrature (exact for the
//!   polynomial part up to degree 11; the integrand is analytic on a scale far longer than
//!   Δt). `tests` check F and Q_gm against the Van Loan block exponential.
//!
//! The filters' white held-disturbance Q of the 6-state is added on top (in the position–velocity
//! block). With σ_a = 0 the accelerations stay exactly zero and the filters reduce to the
//! plain ones.

use nalgebra::{Matrix3, Matrix6, SMatrix, Vector3, Vector6};

use crate::dynamics::Cr3bp;
use crate::error::{ensure, Result};
use crate::ode::OdeSystem;

/// State dimension with the three acceleration states.
pub const N_AUG: usize = 9;

/// Default correlation time τ in TU (about 8.7 days).
pub const DEFAULT_TAU: f64 = 2.0;
/// Default steady-state 1-σ of each acceleration component, normalized (≈ 1.1e-5 m/s²).
pub const DEFAULT_SIGMA: f64 = 4e-3;

/// Three first-order Gauss–Markov acceleration states (module notes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaussMarkovAccel {
    /// Correlation time τ (TU), positive.
    pub tau: f64,
    /// Steady-state 1-σ per axis (DU/TU²), non-negative.
    pub sigma: f64,
}

impl Default for GaussMarkovAccel {
    fn default() -> Self {
        Self {
            tau: DEFAULT_TAU,
            sigma: DEFAULT_SIGMA,
        }
    }
}

/// The discrete model of one interval: Ψ, the decay e^(−cΔt) and Q_gm.
#[derive(Debug, Clone, Copy)]
pub struct Discrete {
    /// ∂x(t + Δt)/∂a(t) (6 × 3).
    pub psi: SMatrix<f64, 6, 3>,
    /// e^(−Δt/τ).
    pub decay: f64,
    /// The process noise of the 9-state over the interval.
    pub q: SMatrix<f64, N_AUG, N_AUG>,
}

/// Gauss–Legendre nodes and weights on [−1, 1], 6 points.
const GL6: [(f64, f64); 6] = [
    (-0.932_469_514_203_152, 0.171_324_492_379_170_3),
    (-0.661_209_386_466_264_5, 0.360_761_573_048_138_6),
    (-0.238_619_186_083_196_9, 0.467_913_934_572_691_1),
    (0.238_619_186_083_196_9, 0.467_913_934_572_691_1),
    (0.661_209_386_466_264_5, 0.360_761_573_048_138_6),
    (0.932_469_514_203_152, 0.171_324_492_379_170_3),
];

impl GaussMarkovAccel {
    /// Checked settings: τ positive and finite, σ_a non-negative and finite.
    pub fn new(tau: f64, sigma: f64) -> Result<Self> {
        ensure(tau.is_finite() && tau > 0.0, || {
            format!("dmc tau must be positive and finite, got {tau}")
        })?;
        ensure(sigma.is_finite() && sigma >= 0.0, || {
            format!("dmc sigma must be non-negative and finite, got {sigma}")
        })?;
        Ok(Self { tau, sigma })
    }

    /// Ψ(s) = e^(−cs) Σ_k (A + cI)^k s^(k+1)/(k+1)! B (module notes), summed until a term is
    /// below 1e-17 of the sum (5 terms at 10 s, at most 40).
    pub fn psi(&self, a: &Matrix6<f64>, s: f64) -> SMatrix<f64, 6, 3> {
        PsiSeries::new(a, 1.0 / self.tau, s).at(s)
    }

    /// The discrete model over `dt` with A the Jacobian at the interval's start.
    pub fn discretize(&self, a: &Matrix6<f64>, dt: f64) -> Discrete {
        let c = 1.0 / self.tau;
        let q = 2.0 * self.sigma * self.sigma / self.tau;
        // One series serves Ψ at Δt and at the six nodes (s ≤ Δt converges at least as fast).
        let series = PsiSeries::new(a, c, dt);
        // M(s) M(s)ᵀ = [[Ψ Ψᵀ, e Ψ], [e Ψᵀ, e² I]], e = e^(−cs), by blocks.
        let mut qd = SMatrix::<f64, N_AUG, N_AUG>::zeros();
        for (node, weight) in GL6 {
            let s = 0.5 * dt * (node + 1.0);
            let w = 0.5 * dt * weight * q;
            let psi = series.at(s);
            let e = (-c * s).exp();
            let mut pp = qd.fixed_view_mut::<6, 6>(0, 0);
            pp += psi * psi.transpose() * w;
            let mut pa = qd.fixed_view_mut::<6, 3>(0, 6);
            pa += psi * (e * w);
            for i in 6..N_AUG {
                qd[(i, i)] += e * e * w;
            }
        }
        for i in 0..6 {
            for j in 6..N_AUG {
                qd[(j, i)] = qd[(i, j)];
            }
        }
        Discrete {
            psi: series.at(dt),
            decay: (-c * dt).exp(),
            q: (qd + qd.transpose()) * 0.5,
        }
    }
}

/// Most terms of [`PsiSeries`].
const MAX_TERMS: usize = 40;

/// Ψ's series over one interval: the matrices M_k = (A + cI)^k B / (k+1)!, formed once, and
/// Ψ(s) = e^(−cs) s Σ_k M_k s^k evaluated by Horner's rule at any s of the interval (the six
/// quadrature nodes and Δt cost one product chain instead of seven).
struct PsiSeries {
    m: [SMatrix<f64, 6, 3>; MAX_TERMS],
    len: usize,
    c: f64,
}

impl PsiSeries {
    /// The terms until one is below 1e-17 of the sum at s = `span`, the longest s asked for.
    fn new(a: &Matrix6<f64>, c: f64, span: f64) -> Self {
        let ac = a + Matrix6::identity() * c;
        // B = [0; I₃]: the last three columns of (A + cI)^k.
        let mut term: SMatrix<f64, 6, 3> = SMatrix::zeros();
        term.fixed_view_mut::<3, 3>(3, 0)
            .copy_from(&Matrix3::identity());
        let mut m = [SMatrix::<f64, 6, 3>::zeros(); MAX_TERMS];
        m[0] = term;
        let mut power = span;
        let mut sum = term * span;
        let mut len = MAX_TERMS;
        for (k, mk) in m.iter_mut().enumerate().skip(1) {
            term = ac * term / (k as f64 + 1.0);
            *mk = term;
            power *= span;
            let t = term * power;
            sum += t;
            if t.amax() <= 1e-17 * sum.amax() {
                len = k + 1;
                break;
            }
        }
        Self { m, len, c }
    }

    /// Ψ(s).
    fn at(&self, s: f64) -> SMatrix<f64, 6, 3> {
        let mut acc = self.m[self.len - 1];
        for mk in self.m[..self.len - 1].iter().rev() {
            acc = acc * s + mk;
        }
        acc * (s * (-self.c * s).exp())
    }
}

/// The CR3BP with the extra acceleration a₀ e^(−c t) on the velocity rates (t from the start of
/// the interval).
pub struct Compensated<'a> {
    /// The dynamics.
    pub sys: &'a Cr3bp,
    /// The acceleration at t = 0.
    pub a0: Vector3<f64>,
    /// 1/τ.
    pub c: f64,
}

impl OdeSystem<6> for Compensated<'_> {
    fn rhs(&self, t: f64, y: &Vector6<f64>) -> Vector6<f64> {
        let mut f = self.sys.eom(y);
        let a = self.a0 * (-self.c * t).exp();
        for i in 0..3 {
            f[3 + i] += a[i];
        }
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// e^M by its Taylor series after scaling by 2^-s (‖M‖₁ / 2^s ≤ 1/2, 30 terms), squared
    /// back. Sums and products of block-triangular matrices keep each block's relative accuracy,
    /// so a block many orders below the rest (Q's position block, ~Δt⁵) is not swamped: a
    /// Padé approximant of low degree (`crate::expm` below θ₃) is accurate to ε relative to
    /// the whole matrix only.
    fn expm_series<const D: usize>(m: &SMatrix<f64, D, D>) -> SMatrix<f64, D, D> {
        let norm = (0..D)
            .map(|j| m.column(j).iter().map(|v| v.abs()).sum::<f64>())
            .fold(0.0, f64::max);
        let s = (2.0 * norm).log2().ceil().max(0.0) as i32;
        let a = m * 2f64.powi(-s);
        let mut term = SMatrix::<f64, D, D>::identity();
        let mut e = term;
        for k in 1..30 {
            term = term * a / k as f64;
            e += term;
        }
        for _ in 0..s {
            e = e * e;
        }
        e
    }

    /// F and Q_gm against the Van Loan block exponential of
    /// [−F_c  G q Gᵀ; 0  F_cᵀ] Δt (Van Loan 1978): its lower-right block is e^(F_cᵀΔt) = Fᵀ and
    /// Q_d = F · (upper-right block), the exponential by `expm_series`. Δt from 10 s to an
    /// hour at perilune and apolune; the agreement is to 1e-12 relative (the exponential's own
    /// rounding).
    #[test]
    fn transition_and_noise_match_van_loan() {
        let sys = Cr3bp::new(0.01215).unwrap();
        let gm = GaussMarkovAccel::new(2.0, 4e-3).unwrap();
        let q = 2.0 * gm.sigma * gm.sigma / gm.tau;
        for x in [
            Vector6::new(0.99, 0.0, 0.0115, 0.0, 1.6, 0.0),
            Vector6::new(1.0295, 0.0, -0.1868, 0.0, -0.119, 0.0),
        ] {
            let a = sys.jacobian(&x);
            for dt in [2.665e-5, 2.665e-4, 9.6e-3] {
                let mut fc = SMatrix::<f64, 9, 9>::zeros();
                fc.fixed_view_mut::<6, 6>(0, 0).copy_from(&a);
                fc.fixed_view_mut::<3, 3>(3, 6)
                    .copy_from(&Matrix3::identity());
                fc.fixed_view_mut::<3, 3>(6, 6)
                    .copy_from(&(-Matrix3::identity() / gm.tau));
                let mut big = SMatrix::<f64, 18, 18>::zeros();
                big.fixed_view_mut::<9, 9>(0, 0).copy_from(&(-fc * dt));
                let mut gqg = SMatrix::<f64, 9, 9>::zeros();
                gqg.fixed_view_mut::<3, 3>(6, 6)
                    .copy_from(&(Matrix3::identity() * q * dt));
                big.fixed_view_mut::<9, 9>(0, 9).copy_from(&gqg);
                big.fixed_view_mut::<9, 9>(9, 9)
                    .copy_from(&(fc.transpose() * dt));
                let e = expm_series(&big);
                let f = e.fixed_view::<9, 9>(9, 9).transpose();
                let qd = f * e.fixed_view::<9, 9>(0, 9);
                let d = gm.discretize(&a, dt);
                let psi_err = (d.psi - f.fixed_view::<6, 3>(0, 6)).amax() / d.psi.amax();
                assert!(psi_err < 1e-12, "Psi at dt {dt}: {psi_err:e}");
                let decay_err = (d.decay - f[(6, 6)]).abs();
                assert!(decay_err < 1e-13, "decay at dt {dt}: {decay_err:e}");
                let q_err = (d.q - qd).amax() / qd.amax();
                assert!(q_err < 1e-10, "Q at dt {dt}: {q_err:e}");
                // Each block to its own scale (the position block is ~Δt⁴ below the rest).
                let qp = d.q.fixed_view::<3, 3>(0, 0);
                let qp_ref = qd.fixed_view::<3, 3>(0, 0);
                assert!((qp - qp_ref).amax() < 1e-10 * qp_ref.amax());
            }
        }
        assert!(GaussMarkovAccel::new(0.0, 1.0).is_err());
        assert!(GaussMarkovAccel::new(1.0, -1.0).is_err());
        assert!(GaussMarkovAccel::new(f64::NAN, 1.0).is_err());
    }
}
