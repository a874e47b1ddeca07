//! Circular restricted three-body problem in the normalized rotating frame.
//!
//! Paper eqs. `cr3bp_dynamics` / `normalized_dynamics`: barycentre at the origin, Earth at
//! (−μ, 0, 0), Moon at (1−μ, 0, 0), unit distance, unit mean motion. The state is
//! (x, y, z, ẋ, ẏ, ż). Also the analytic Jacobian of the vector field (for the variational
//! equations and the EKF), the Jacobi constant and the five libration points.

use nalgebra::{Matrix3, Matrix6, SMatrix, SVector, Vector3, Vector6};

use crate::error::{ensure, CoreError, Result};
use crate::ode::OdeSystem;

/// The paper's Earth–Moon mass ratio.
pub const MU_EARTH_MOON: f64 = 0.01215;

/// Size of the state augmented with the state transition matrix (6 + 36).
pub const STM_DIM: usize = 42;

/// A CR3BP with mass ratio μ = m₂ / (m₁ + m₂).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cr3bp {
    mu: f64,
}

/// Which primary an event or a measurement refers to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Body {
    /// The larger primary, at (−μ, 0, 0).
    Earth,
    /// The smaller primary, at (1−μ, 0, 0).
    Moon,
}

impl crate::options::Choice for Body {
    const CHOICES: &'static [(&'static str, Self)] =
        &[("earth", Body::Earth), ("moon", Body::Moon)];
    const IGNORE_CASE: bool = true;
}

impl Body {
    /// Name used in messages.
    pub fn name(self) -> &'static str {
        match self {
            Body::Earth => "Earth",
            Body::Moon => "Moon",
        }
    }
}

impl Cr3bp {
    /// A system with mass ratio `mu`, which must lie in (0, 0.5].
    pub fn new(mu: f64) -> Result<Self> {
        ensure(mu.is_finite() && (MIN_MU..=0.5).contains(&mu), || {
            format!("mu must lie in [{MIN_MU:e}, 0.5], got {mu}")
        })?;
        Ok(Self { mu })
    }

    /// The mass ratio μ.
    pub fn mu(&self) -> f64 {
        self.mu
    }

    /// Position of a primary in the rotating frame.
    pub fn primary(&self, body: Body) -> Vector3<f64> {
        match body {
            Body::Earth => Vector3::new(-self.mu, 0.0, 0.0),
            Body::Moon => Vector3::new(1.0 - self.mu, 0.0, 0.0),
        }
    }

    /// Distances (r₁, r₂) to the Earth and the Moon, paper eq. `r1r2`.
    #[inline]
    pub fn ranges(&self, x: &Vector6<f64>) -> (f64, f64) {
        let mu = self.mu;
        let yz2 = x[1] * x[1] + x[2] * x[2];
        let r1 = ((x[0] + mu).powi(2) + yz2).sqrt();
        let r2 = ((x[0] - 1.0 + mu).powi(2) + yz2).sqrt();
        (r1, r2)
    }

    /// Checks that a state is finite and away from both primaries' centres.
    pub fn check_state(&self, x: &Vector6<f64>) -> Result<()> {
        ensure(x.iter().all(|v| v.is_finite()), || {
            format!("state must be finite, got {:?}", x.as_slice())
        })?;
        ensure(x.iter().all(|v| v.abs() <= MAX_STATE_COMPONENT), || {
            format!(
                "state components must be at most {MAX_STATE_COMPONENT:e} in magnitude (DU, \
                 DU/TU), got {:?}",
                x.as_slice()
            )
        })?;
        let (r1, r2) = self.ranges(x);
        // 1e-10 DU is 3.8 cm: no trajectory of interest comes this close to a centre (both
        // primaries are far larger), and below it 1/r³ is too large for any step size to follow.
        const SINGULAR: f64 = 1e-10;
        if r1 < SINGULAR {
            return Err(CoreError::Singularity {
                body: "Earth",
                distance: r1,
            });
        }
        if r2 < SINGULAR {
            return Err(CoreError::Singularity {
                body: "Moon",
                distance: r2,
            });
        }
        Ok(())
    }

    /// The state derivative, paper eq. `normalized_dynamics`. Unchecked: at a primary's centre
    /// the result is not finite (see [`Cr3bp::check_state`]).
    #[inline]
    pub fn eom(&self, x: &Vector6<f64>) -> Vector6<f64> {
        let mu = self.mu;
        let (r1, r2) = self.ranges(x);
        let k1 = (1.0 - mu) / (r1 * r1 * r1);
        let k2 = mu / (r2 * r2 * r2);
        let ux = x[0] - k1 * (x[0] + mu) - k2 * (x[0] - 1.0 + mu);
        let uy = x[1] - (k1 + k2) * x[1];
        let uz = -(k1 + k2) * x[2];
        Vector6::new(x[3], x[4], x[5], 2.0 * x[4] + ux, -2.0 * x[3] + uy, uz)
    }

    /// Hessian of the effective potential U at a position.
    pub fn potential_hessian(&self, x: &Vector6<f64>) -> Matrix3<f64> {
        let mu = self.mu;
        let (r1, r2) = self.ranges(x);
        let d1 = Vector3::new(x[0] + mu, x[1], x[2]);
        let d2 = Vector3::new(x[0] - 1.0 + mu, x[1], x[2]);
        let a1 = (1.0 - mu) / r1.powi(3);
        let a2 = mu / r2.powi(3);
        let b1 = 3.0 * (1.0 - mu) / r1.powi(5);
        let b2 = 3.0 * mu / r2.powi(5);
        let mut h = d1 * d1.transpose() * b1 + d2 * d2.transpose() * b2;
        for i in 0..3 {
            h[(i, i)] -= a1 + a2;
        }
        h[(0, 0)] += 1.0;
        h[(1, 1)] += 1.0;
        h
    }

    /// Analytic Jacobian ∂f/∂x of the vector field (6×6).
    pub fn jacobian(&self, x: &Vector6<f64>) -> Matrix6<f64> {
        Self::jacobian_of_hessian(&self.potential_hessian(x))
    }

    /// The Jacobian [[0, I], [H, 2Ω]] from the potential's Hessian H (Ω the frame rotation).
    fn jacobian_of_hessian(h: &Matrix3<f64>) -> Matrix6<f64> {
        let mut j = Matrix6::zeros();
        for i in 0..3 {
            j[(i, i + 3)] = 1.0;
            for k in 0..3 {
                j[(i + 3, k)] = h[(i, k)];
            }
        }
        j[(3, 4)] = 2.0;
        j[(4, 3)] = -2.0;
        j
    }

    /// Effective potential U(x, y, z) = (x² + y²)/2 + (1−μ)/r₁ + μ/r₂.
    pub fn potential(&self, x: &Vector6<f64>) -> f64 {
        let (r1, r2) = self.ranges(x);
        0.5 * (x[0] * x[0] + x[1] * x[1]) + (1.0 - self.mu) / r1 + self.mu / r2
    }

    /// Jacobi constant C = 2U − |v|².
    pub fn jacobi(&self, x: &Vector6<f64>) -> f64 {
        2.0 * self.potential(x) - (x[3] * x[3] + x[4] * x[4] + x[5] * x[5])
    }

    /// The five libration points L1..L5. The collinear points are the zeros of ∂U/∂x on the
    /// x-axis; ∂U/∂x is strictly increasing on each of the three intervals cut by the primaries
    /// (its derivative there is 1 + 2(1−μ)/r₁³ + 2μ/r₂³ > 0), so bisection is guaranteed to find
    /// each one to the last bit.
    pub fn lagrange_points(&self) -> [Vector3<f64>; 5] {
        let mu = self.mu;
        // L1 and L2 from their distance γ to the Moon (the quintics of Szebehely 1967,
        // §4.5), so that a small γ ≈ (μ/3)^(1/3) keeps its relative precision.
        let l1 = 1.0 - mu - moon_distance(mu, -1.0);
        let l2 = 1.0 - mu + moon_distance(mu, 1.0);
        let ux = |x: f64| {
            let d1 = x + mu;
            let d2 = x - 1.0 + mu;
            x - (1.0 - mu) * d1 / d1.abs().powi(3) - mu * d2 / d2.abs().powi(3)
        };
        let bisect = |mut lo: f64, mut hi: f64| {
            // ∂U/∂x < 0 at lo, > 0 at hi.
            for _ in 0..200 {
                let mid = 0.5 * (lo + hi);
                if mid <= lo || mid >= hi {
                    break;
                }
                if ux(mid) < 0.0 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            0.5 * (lo + hi)
        };
        let l3 = bisect(-3.0, -mu - 1e-12);
        let h = 3f64.sqrt() / 2.0;
        [
            Vector3::new(l1, 0.0, 0.0),
            Vector3::new(l2, 0.0, 0.0),
            Vector3::new(l3, 0.0, 0.0),
            Vector3::new(0.5 - mu, h, 0.0),
            Vector3::new(0.5 - mu, -h, 0.0),
        ]
    }
}

/// Smallest mass ratio accepted: 10⁻¹² (a 6-kg moon of a 6·10²⁴-kg planet). The L1/L2
/// distance to the smaller primary, ≈ (μ/3)^(1/3), is then 7·10⁻⁵ DU; near μ = 3·10⁻³⁰ it
/// falls below the 10⁻¹⁰ DU singular radius of [`Cr3bp::check_state`], and the Lagrange
/// points could not be propagated.
pub const MIN_MU: f64 = 1e-12;

/// Largest magnitude of a state component accepted by [`Cr3bp::check_state`]: 10⁵⁰ (DU or
/// DU/TU). Inside it r⁵ and v² stay finite, so the vector field, its Jacobian, the potential
/// and the Jacobi constant are finite and the bearings are unit vectors.
pub const MAX_STATE_COMPONENT: f64 = 1e50;

/// Distance γ from the Moon of L1 (`side` = −1) or L2 (`side` = +1): the root in (0, 1) of
/// γ⁵ ± (3−μ)γ⁴ + (3−2μ)γ³ − μγ² ± 2μγ − μ (upper signs L2), by Newton's method kept inside
/// a bisection bracket, from the Hill radius (μ/3)^(1/3).
fn moon_distance(mu: f64, side: f64) -> f64 {
    let s = -side;
    let p = |g: f64| {
        let f =
            ((((g - s * (3.0 - mu)) * g + (3.0 - 2.0 * mu)) * g - mu) * g + s * 2.0 * mu) * g - mu;
        let df = (((5.0 * g - 4.0 * s * (3.0 - mu)) * g + 3.0 * (3.0 - 2.0 * mu)) * g - 2.0 * mu)
            * g
            + s * 2.0 * mu;
        (f, df)
    };
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    let mut g = (mu / 3.0).cbrt().min(0.9);
    for _ in 0..200 {
        let (f, df) = p(g);
        if f == 0.0 {
            return g;
        }
        if f < 0.0 {
            lo = g;
        } else {
            hi = g;
        }
        let newton = g - f / df;
        let next = if newton > lo && newton < hi {
            newton
        } else {
            0.5 * (lo + hi)
        };
        if (next - g).abs() <= 4.0 * f64::EPSILON * g {
            return next;
        }
        g = next;
    }
    g
}

impl OdeSystem<6> for Cr3bp {
    #[inline]
    fn rhs(&self, _t: f64, y: &SVector<f64, 6>) -> SVector<f64, 6> {
        self.eom(y)
    }
}

/// The CR3BP with its variational equations: the state (6) followed by the state transition
/// matrix Φ (36, column-major), with Φ' = J(x) Φ and Φ(t₀) = I.
#[derive(Debug, Clone, Copy)]
pub struct Variational<'a>(pub &'a Cr3bp);

impl OdeSystem<STM_DIM> for Variational<'_> {
    #[inline]
    fn rhs(&self, _t: f64, y: &SVector<f64, STM_DIM>) -> SVector<f64, STM_DIM> {
        let x: Vector6<f64> = y.fixed_rows::<6>(0).into_owned();
        let phi = SMatrix::<f64, 6, 6>::from_column_slice(&y.as_slice()[6..]);
        let dphi = self.0.jacobian(&x) * phi;
        let mut out = SVector::<f64, STM_DIM>::zeros();
        out.fixed_rows_mut::<6>(0).copy_from(&self.0.eom(&x));
        out.as_mut_slice()[6..].copy_from_slice(dphi.as_slice());
        out
    }
}

/// Φ(t₀ + h, t₀) over a short interval by the fourth-order Magnus expansion, from the
/// endpoint states x₀, x₁ of the trajectory (x₁ from an integration of the state alone).
///
/// Φ = exp(Ω), Ω = h/6 (A₀ + 4 A_m + A₁) + h²/12 [A₁, A₀] (Blanes, Casas & Ros 2009, eq. 4.2
/// with Simpson's rule for ∫A): A = ∂f/∂x along the arc, A_m at the cubic Hermite midpoint
/// x_m = (x₀ + x₁)/2 + h/8 (f₀ − f₁). The local error is O(h⁵) in the time scale of A. Returns
/// `None` when the arc is too long for that expansion: when h times the fastest local rate at
/// the three nodes, max(2, √‖G‖) (the frame's Coriolis rate and the gravity-gradient frequency,
/// G the potential's Hessian), exceeds [`MAGNUS_MAX_PHASE`] (the three nodes must resolve the
/// arc: an arc of a whole revolution ends near its start, where every test on the nodes alone
/// passes), or when the second-order Ω₂ = h/2 (A₀ + A₁) differs from Ω by more than
/// [`MAGNUS_ACCEPT`] of |Ω| (Frobenius). Measured along the paper's
/// NRHO against the variational equations, the error of Φ grows about as the cube of that
/// difference; at the threshold it is near 1e-11 relative, and every 10-s interval (the paper's
/// sample rate, perilune included) passes with at most 1.0e-12. Callers then integrate the
/// variational equations. e^Ω is its Taylor polynomial of degree 4, 6 or 8 (`small_expm`:
/// ‖Ω‖₁ ~ 1e-3 over a 10-s sample, accurate to rounding there, no linear solve).
///
/// `a0` is A₀ = [`Cr3bp::jacobian`] at x₀, given by the caller because the EKF's Q over the
/// same interval is formed from it too (`filters::FilterModel::q_at`): one Hessian less per
/// sample, the same numbers.
pub fn magnus_stm(
    sys: &Cr3bp,
    x0: &Vector6<f64>,
    a0: &Matrix6<f64>,
    x1: &Vector6<f64>,
    h: f64,
) -> Option<Matrix6<f64>> {
    let f0 = sys.eom(x0);
    let f1 = sys.eom(x1);
    let xm = (x0 + x1) * 0.5 + (f0 - f1) * (h / 8.0);
    // One Hessian per node serves both the arc-length test and the Jacobians; x₀'s is A₀'s
    // lower-left block.
    let h0: Matrix3<f64> = a0.fixed_view::<3, 3>(3, 0).into_owned();
    let [h1, hm] = [x1, &xm].map(|x| sys.potential_hessian(x));
    // max √‖G‖ = √(max ‖G‖): the square root is monotone and correctly rounded.
    let rate = [&h0, &h1, &hm]
        .iter()
        .map(|g| g.norm())
        .fold(0.0f64, f64::max)
        .sqrt()
        .max(2.0);
    let phase = h.abs() * rate;
    if phase.is_nan() || phase > MAGNUS_MAX_PHASE {
        return None;
    }
    let (omega, n2, d2) = magnus_omega(&h0, &hm, &h1, h);
    let n = n2.sqrt();
    if !n.is_finite() || d2.sqrt() > MAGNUS_ACCEPT * n {
        return None;
    }
    crate::small_expm::expm_small(&omega)
}

/// The fourth-order Magnus Ω = h/6 (A₀ + 4 A_m + A₁) + h²/12 [A₁, A₀] of [`magnus_stm`] from
/// the three Hessians Hₖ of Aₖ = [[0, I], [Hₖ, 2Ω]], block by block, with ‖Ω‖²_F and
/// ‖Ω − Ω₂‖²_F (Ω₂ = h/2 (A₀ + A₁)) for its acceptance test.
///
/// Here 2Ω = [[0, 2, 0], [−2, 0, 0], [0, 0, 0]] is the Coriolis block of each Aₖ. With
/// D = H₀ − H₁ the commutator is [[D, 0], [2Ω D, (H₁ + 4Ω²) − (H₀ + 4Ω²)]] (the identity and
/// 2Ω blocks multiply exactly; 4Ω² = −4 diag(1, 1, 0)), so the Magnus Ω's position rows are
/// [h²/12 D, 6 (h/6) I] and its velocity rows [h/6 (H₀ + 4 H_m + H₁) + h²/12 · 2Ω D,
/// 6 (h/6) · 2Ω + h²/12 (the commutator's last block)]. Each entry is rounded as in that 6 × 6
/// expression evaluated with the Jacobians (sums, scalings and both products: the same
/// numbers, `magnus_omega_is_the_matrix_expression_to_the_bit`), without forming the three
/// Jacobians, the commutator and Ω₂ as matrices and a dozen element-wise passes over them.
/// The two norms only decide whether Φ is taken; they are summed in another order than
/// nalgebra's `norm`.
fn magnus_omega(
    h0: &Matrix3<f64>,
    hm: &Matrix3<f64>,
    h1: &Matrix3<f64>,
    h: f64,
) -> (Matrix6<f64>, f64, f64) {
    let (c6, c12, c2) = (h / 6.0, h * h / 12.0, h / 2.0);
    let mut om = Matrix6::zeros();
    let (mut n2, mut d2) = (0.0, 0.0);
    for j in 0..3 {
        for i in 0..3 {
            let d = h0[(i, j)] - h1[(i, j)];
            // The position block: the commutator's D alone (A's block is zero).
            let ul = d * c12;
            // The commutator's lower-left 2Ω D has the rows (2 D₁ⱼ, −2 D₀ⱼ, 0).
            let cl = match i {
                0 => 2.0 * (h0[(1, j)] - h1[(1, j)]),
                1 => -2.0 * (h0[(0, j)] - h1[(0, j)]),
                _ => 0.0,
            };
            let ll = ((h0[(i, j)] + hm[(i, j)] * 4.0) + h1[(i, j)]) * c6 + cl * c12;
            let cr = if i == j && i < 2 {
                (h1[(i, i)] - 4.0) - (h0[(i, i)] - 4.0)
            } else {
                h1[(i, j)] - h0[(i, j)]
            };
            // 2Ω's entry of every Aₖ's velocity block.
            let w = match (i, j) {
                (0, 1) => 2.0,
                (1, 0) => -2.0,
                _ => 0.0,
            };
            let lr = ((w + w * 4.0) + w) * c6 + cr * c12;
            om[(i, j)] = ul;
            om[(3 + i, j)] = ll;
            om[(3 + i, 3 + j)] = lr;
            let ll2 = ll - (h0[(i, j)] + h1[(i, j)]) * c2;
            let lr2 = lr - (w + w) * c2;
            n2 += ul * ul + ll * ll + lr * lr;
            d2 += ul * ul + ll2 * ll2 + lr2 * lr2;
        }
        // The identity block: ((1 + 4) + 1) h/6, and Ω₂'s (1 + 1) h/2.
        let ur = 6.0 * c6;
        om[(j, 3 + j)] = ur;
        let ur2 = ur - 2.0 * c2;
        n2 += ur * ur;
        d2 += ur2 * ur2;
    }
    (om, n2, d2)
}

/// Relative difference of the second- and fourth-order Magnus Ω above which [`magnus_stm`]
/// declines.
pub const MAGNUS_ACCEPT: f64 = 2e-5;

/// Largest h · (fastest local rate) that [`magnus_stm`] accepts: 0.1 rad. A 10-s interval at
/// the paper's perilune is 0.004; an hour near apolune about 0.03; a revolution (1.61 TU) at
/// least 3.2.
pub const MAGNUS_MAX_PHASE: f64 = 0.1;

/// Packs a state and the identity STM into the augmented 42-vector.
pub fn augment_with_identity(x: &Vector6<f64>) -> SVector<f64, STM_DIM> {
    let mut y = SVector::<f64, STM_DIM>::zeros();
    y.fixed_rows_mut::<6>(0).copy_from(x);
    for i in 0..6 {
        y[6 + i * 6 + i] = 1.0;
    }
    y
}

/// Splits an augmented 42-vector into the state and the STM.
pub fn split_augmented(y: &SVector<f64, STM_DIM>) -> (Vector6<f64>, Matrix6<f64>) {
    (
        y.fixed_rows::<6>(0).into_owned(),
        Matrix6::from_column_slice(&y.as_slice()[6..]),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper_state() -> Vector6<f64> {
        Vector6::new(1.02950089, 0.0, -0.18680810, 0.0, -0.11898000, 0.0)
    }

    #[test]
    fn rejects_bad_mu() {
        for mu in [0.0, -0.1, 0.6, f64::NAN, f64::INFINITY] {
            assert!(Cr3bp::new(mu).is_err(), "mu = {mu}");
        }
        assert!(Cr3bp::new(0.5).is_ok());
    }

    /// The block-by-block Ω equals the 6 × 6 expression with the Jacobians and their two
    /// products, as numbers (a structural zero may carry either sign), and its norms are
    /// nalgebra's to the rounding of the summation order; near the Earth, the Moon and
    /// between them (Hessians over six orders of magnitude), for h of 10 s to an hour and a
    /// negative h.
    #[test]
    fn magnus_omega_is_the_matrix_expression_to_the_bit() {
        let sys = Cr3bp::new(0.01215).unwrap();
        let states = [
            paper_state(),
            Vector6::new(0.9893, 0.0021, 0.0046, 0.01, 1.2, -0.3),
            Vector6::new(-0.31, 0.77, 0.12, 0.0, 0.0, 0.0),
            Vector6::new(1.1557, -0.003, 0.0, 0.0, 0.0, 0.0),
            Vector6::new(0.02, 0.05, -0.01, 0.0, 0.0, 0.0),
        ];
        let mut n = 0;
        for (k, x0) in states.iter().enumerate() {
            let x1 = &states[(k + 1) % states.len()];
            let xm = &states[(k + 2) % states.len()];
            let [g0, g1, gm] = [x0, x1, xm].map(|x| sys.potential_hessian(x));
            let [a0, a1, am] = [x0, x1, xm].map(|x| sys.jacobian(x));
            for h in [2.66e-5, 1e-3, 9.6e-3, -2.66e-5] {
                let (om, n2, d2) = magnus_omega(&g0, &gm, &g1, h);
                let expected =
                    (a0 + am * 4.0 + a1) * (h / 6.0) + (a1 * a0 - a0 * a1) * (h * h / 12.0);
                assert_eq!(om, expected, "{x0} {h}");
                let diff = expected - (a0 + a1) * (h / 2.0);
                // The same entries squared and summed in two orders: within 36 u.
                let rel = |a: f64, b: f64| (a - b).abs() / b;
                assert!(rel(n2.sqrt(), expected.norm()) < 36.0 * f64::EPSILON / 2.0);
                assert!(rel(d2.sqrt(), diff.norm()) < 36.0 * f64::EPSILON / 2.0);
                n += 1;
            }
        }
        assert_eq!(n, 20);
    }

    /// Φ by Magnus against Φ by the variational equations (DOP853 at 1e-13) along the
    /// paper's NRHO, perilune included, at intervals from 10 s to 1 h: every 10-s interval
    /// is accepted and within 1.5e-12 (relative, Frobenius; the largest, 1.0e-12, is at
    /// perilune); every accepted one within 3e-11; long arcs near perilune are declined.
    #[test]
    fn magnus_stm_matches_variational_equations() {
        use crate::integration::{solve_dop853, Tolerances};
        let sys = Cr3bp::new(MU_EARTH_MOON).unwrap();
        let tol = Tolerances {
            rtol: 1e-13,
            atol: 1e-13,
            ..Tolerances::default()
        };
        let tu_s = 375_699.0;
        let mut x = paper_state();
        let mut declined = 0;
        // 40 points 0.04 TU apart over a revolution, then 41 points 0.001 TU apart (22 s)
        // across perilune (t = 0.805).
        let steps: Vec<f64> = std::iter::repeat_n(0.04, 40)
            .chain([0.785 - 1.6])
            .chain(std::iter::repeat_n(0.001, 41))
            .collect();
        for dt_next in steps {
            for dt_s in [10.0, 60.0, 600.0, 3600.0] {
                let h = dt_s / tu_s;
                let y0 = augment_with_identity(&x);
                let s = solve_dop853(&Variational(&sys), 0.0, y0, h, &tol, None, &[], &sys);
                let (x1, phi) = split_augmented(s.unwrap().y.last().unwrap());
                match magnus_stm(&sys, &x, &sys.jacobian(&x), &x1, h) {
                    Some(m) => {
                        let err = (m - phi).norm() / phi.norm();
                        let bound = if dt_s == 10.0 { 1.5e-12 } else { 3e-11 };
                        assert!(err < bound, "dt = {dt_s} s, error {err:e}");
                    }
                    None => {
                        assert!(dt_s > 10.0, "a 10-s interval was declined at {x:?}");
                        declined += 1;
                    }
                }
            }
            let s = solve_dop853(&sys, 0.0, x, dt_next, &tol, None, &[], &sys).unwrap();
            x = *s.y.last().unwrap();
        }
        assert!(declined > 0);
        // Arcs of a revolution (they end where they start) and of several are declined.
        let x = paper_state();
        for h in [1.60995, 0.5 * 1.60995, 3.2199, 0.2] {
            let y0 = augment_with_identity(&x);
            let s = solve_dop853(&Variational(&sys), 0.0, y0, h, &tol, None, &[], &sys).unwrap();
            let (x1, _) = split_augmented(s.y.last().unwrap());
            let a0 = sys.jacobian(&x);
            assert!(magnus_stm(&sys, &x, &a0, &x1, h).is_none(), "h = {h}");
        }
    }

    #[test]
    fn jacobian_matches_central_differences() {
        let sys = Cr3bp::new(MU_EARTH_MOON).unwrap();
        let x = paper_state();
        let j = sys.jacobian(&x);
        let h = 1e-6;
        for k in 0..6 {
            let mut xp = x;
            let mut xm = x;
            xp[k] += h;
            xm[k] -= h;
            let col = (sys.eom(&xp) - sys.eom(&xm)) / (2.0 * h);
            for i in 0..6 {
                // Central differences are O(h²) accurate: third derivatives here are O(10³).
                assert!((col[i] - j[(i, k)]).abs() < 1e-6, "J[{i},{k}]");
            }
        }
    }

    #[test]
    fn lagrange_points_are_equilibria() {
        let sys = Cr3bp::new(MU_EARTH_MOON).unwrap();
        for p in sys.lagrange_points() {
            let x = Vector6::new(p[0], p[1], p[2], 0.0, 0.0, 0.0);
            let f = sys.eom(&x);
            assert!(f.norm() < 1e-12, "{p:?}: {f:?}");
        }
        let l = sys.lagrange_points();
        assert!(((1.0 - MU_EARTH_MOON - l[0][0]) - 0.1509).abs() < 2e-4);
        assert!(((l[1][0] - 1.0 + MU_EARTH_MOON) - 0.1678).abs() < 2e-4);
    }

    #[test]
    fn singular_state_is_an_error() {
        let sys = Cr3bp::new(MU_EARTH_MOON).unwrap();
        let x = Vector6::new(1.0 - MU_EARTH_MOON, 0.0, 0.0, 0.0, 0.0, 0.0);
        assert!(matches!(
            sys.check_state(&x),
            Err(CoreError::Singularity { body: "Moon", .. })
        ));
        assert!(sys.check_state(&paper_state()).is_ok());
    }
}
