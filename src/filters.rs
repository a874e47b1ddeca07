//! Native extended and unscented Kalman filters for the bearing-only problem.
//!
//! The same mathematics as the filterpy 2.0 references in `cislunar_nav.filters` (`ekf`,
//! `ukf`), so that the two can be compared to rounding:
//!
//! - Dynamics: the CR3BP, flown between samples by one Taylor step exact to rounding, as the
//!   truth is ([`flow_taylor`]; DOP853 at the filter's tolerances, [`flow_dop853`], where that
//!   step declines: an interval above `max_step` or too long for one step); the EKF
//!   uses F = Φ(t_{k+1}, t_k), by default ([`StmMethod::Magnus`]) from the fourth-order Magnus
//!   expansion on the integrated arc ([`magnus_stm`], within ~1e-12 of the variational
//!   equations at the paper's 10-s rate and four times cheaper), falling back to, or on request
//!   ([`StmMethod::Variational`]) always using, the 42-state [`Variational`] system.
//! - Measurement: h(x) = (ê₁, ê₂), the noise-free LOS 6-vector; the EKF's H is the analytic
//!   Jacobian (`sensing::measurement_jacobian`). A hidden body's three channels (flagged hidden, or
//!   with a non-finite measurement) are left out of the update; with both hidden the update is
//!   skipped.
//! - R = blkdiag(W₁² I₃, W₂² I₃) at the prior estimate's ranges (or a constant R, subset).
//! - Q = σ² Γ Γᵀ, Γ = Σ_{k=0}^{3} A^k Δt^{k+1}/(k+1)! B with A the Jacobian at the start of the
//!   interval (`disturbance::process_noise_matrix`), or a constant Q.
//! - EKF: P⁻ = F P Fᵀ + Q; update in Joseph form (I − KH) P (I − KH)ᵀ + K R Kᵀ, with
//!   K = P Hᵀ S⁻¹ and the NIS νᵀ S⁻¹ ν by triangular solves with the Cholesky factor of S (the
//!   one its conditioning check computes; filterpy forms S⁻¹, so the two agree to rounding),
//!   and the products with H and I − KH over H's three position columns (`joseph`).
//! - UKF: Merwe's scaled sigma points (x, x + U_k, x − U_k with Uᵀ U = (n + λ) P, U the upper
//!   Cholesky factor, or the clipped symmetric square root when Cholesky fails); filterpy 2.0's
//!   order: draw, propagate, unscented transform + Q, *redraw* from the prior for the update;
//!   update P − K S Kᵀ (K and the NIS by the Cholesky factor of S, as the EKF).
//! - P is symmetrized after every predict and update, as in the references.

use nalgebra::{Cholesky, Matrix6, SMatrix, SVector, SymmetricEigen, Vector3, Vector6};

use crate::disturbance::{check_process_sigma, process_noise_matrix};
use crate::dynamics::{augment_with_identity, magnus_stm, split_augmented, Cr3bp, Variational};
use crate::error::{ensure, CoreError, Result};
use crate::integration::{flow_dop853, flow_taylor, flow_taylor_each, Tolerances};
use crate::limits::ensure_covariance;
use crate::sensing::noise::NoiseModel;
// The channels of one sample: a body is used when flagged visible and its three measurement
// components are finite (the one policy of every estimator).
pub(crate) use crate::sensing::measured_bodies as channels;
use crate::sensing::{
    check_measurements, check_samples, measurement_jacobian, measurement_unchecked,
};

mod lockstep;
pub use lockstep::EkfRunInputs;

/// Number of Merwe sigma points for the 6-state (2n + 1).
pub const N_SIGMA: usize = 13;

/// The model shared by both filters.
#[derive(Debug, Clone, Copy)]
pub struct FilterModel {
    /// The CR3BP.
    pub sys: Cr3bp,
    /// Bearing-noise weights W_k(r_k), for R (unused when `r` is given).
    pub noise: NoiseModel,
    /// 1-σ of each held disturbance component, for Q (unused when `q` is given).
    pub process_sigma: f64,
    /// A constant process-noise matrix instead of the held-disturbance Q.
    pub q: Option<Matrix6<f64>>,
    /// A constant measurement-noise matrix (subset by visibility) instead of the range model.
    pub r: Option<Matrix6<f64>>,
    /// Integrator tolerances.
    pub tol: Tolerances,
}

/// A filter's output over a run.
#[derive(Debug, Clone, Default)]
pub struct FilterRun {
    /// Estimate after the update with each sample (the prediction when both are hidden).
    pub x: Vec<Vector6<f64>>,
    /// Covariances, likewise.
    pub p: Vec<Matrix6<f64>>,
    /// Normalized innovation squared per sample (NaN when the update was skipped).
    pub nis: Vec<f64>,
    /// Which bodies' channels each update used.
    pub used: Vec<(bool, bool)>,
    /// Sigma-point square roots that fell back from Cholesky (UKF only).
    pub sqrt_fallbacks: usize,
}

impl FilterRun {
    /// An empty run with room for `n` samples.
    pub(crate) fn with_capacity(n: usize) -> Self {
        Self {
            x: Vec::with_capacity(n),
            p: Vec::with_capacity(n),
            nis: Vec::with_capacity(n),
            used: Vec::with_capacity(n),
            sqrt_fallbacks: 0,
        }
    }

    /// Stores one sample (the arguments of a `run_each` visitor).
    pub(crate) fn push(
        &mut self,
        x: &Vector6<f64>,
        p: &Matrix6<f64>,
        nis: f64,
        used: (bool, bool),
    ) {
        self.nis.push(nis);
        self.used.push(used);
        self.x.push(*x);
        self.p.push(*p);
    }
}

fn sym(p: &Matrix6<f64>) -> Matrix6<f64> {
    (p + p.transpose()) * 0.5
}

impl FilterModel {
    /// Q over `dt` from the interval's start, where the dynamics' Jacobian is `a` (the
    /// EKF's prediction passes the Magnus A₀ it computes anyway).
    pub(crate) fn q_at(&self, a: &Matrix6<f64>, dt: f64) -> Matrix6<f64> {
        match self.q {
            Some(q) => q,
            None => process_noise_matrix(a, dt, self.process_sigma),
        }
    }

    pub(crate) fn r_at(&self, x: &Vector6<f64>) -> Result<Matrix6<f64>> {
        if let Some(r) = self.r {
            return Ok(r);
        }
        let (r1, r2) = self.sys.ranges(x);
        let (w1, w2) = self.noise.sigmas(r1, r2)?;
        Ok(Matrix6::from_diagonal(&Vector6::new(
            w1 * w1,
            w1 * w1,
            w1 * w1,
            w2 * w2,
            w2 * w2,
            w2 * w2,
        )))
    }

    pub(crate) fn check(&self) -> Result<()> {
        self.tol.validate()?;
        check_process_sigma(self.process_sigma)?;
        for (m, what) in [(self.q, "Q"), (self.r, "R")] {
            if let Some(m) = m {
                ensure(m.iter().all(|v| v.is_finite()), || {
                    format!("{what} must be finite")
                })?;
            }
        }
        if let Some(q) = self.q {
            ensure_covariance(&q, "Q")?;
        }
        if let Some(r) = self.r {
            ensure(Cholesky::new(r).is_some(), || {
                "R must be positive definite".to_string()
            })?;
        }
        Ok(())
    }
}

/// One Taylor step exact to rounding ([`flow_taylor`]), DOP853 at `tol` where it declines.
fn flow_of(sys: &Cr3bp, tol: &Tolerances, x: &Vector6<f64>, dt: f64) -> Result<Vector6<f64>> {
    let taylor = flow_taylor(sys, x, &Vector3::zeros(), 0.0, dt, tol.max_step);
    flown_or_dop853(sys, tol, x, dt, taylor)
}

/// The Taylor step's result, or DOP853 at `tol` from `x` over `dt` where it declined.
fn flown_or_dop853(
    sys: &Cr3bp,
    tol: &Tolerances,
    x: &Vector6<f64>,
    dt: f64,
    taylor: Option<Vector6<f64>>,
) -> Result<Vector6<f64>> {
    match taylor {
        Some(y) => Ok(y),
        None => flow_dop853(sys, 0.0, x, dt, tol, sys),
    }
}

/// [`flow_of`] for every sigma point: one batch of Taylor steps ([`flow_taylor_each`], the same
/// bits as one by one), DOP853 for a point it declines.
fn flow_points(m: &FilterModel, pts: &mut [Vector6<f64>; N_SIGMA], dt: f64) -> Result<()> {
    let mut out = [None; N_SIGMA];
    let a0 = [Vector3::zeros(); N_SIGMA];
    flow_taylor_each(&m.sys, pts, &a0, 0.0, dt, m.tol.max_step, &mut out);
    for (s, y) in pts.iter_mut().zip(out) {
        *s = flown_or_dop853(&m.sys, &m.tol, s, dt, y)?;
    }
    Ok(())
}

/// The state and Φ over `dt`.
pub(crate) fn flow_stm(
    sys: &Cr3bp,
    tol: &Tolerances,
    x: &Vector6<f64>,
    dt: f64,
) -> Result<(Vector6<f64>, Matrix6<f64>)> {
    let var = Variational(sys);
    let y = flow_dop853(&var, 0.0, &augment_with_identity(x), dt, tol, sys)?;
    Ok(split_augmented(&y))
}

/// How the EKF's prediction forms F = Φ(t_{k+1}, t_k).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StmMethod {
    /// Integrate the state alone, then Φ by [`magnus_stm`] on that arc; arcs too long for the
    /// expansion fall back to the variational equations.
    #[default]
    Magnus,
    /// Integrate the state with Φ (the 42-state variational equations).
    Variational,
}

impl crate::options::Choice for StmMethod {
    const CHOICES: &'static [(&'static str, Self)] = &[
        ("magnus", StmMethod::Magnus),
        ("variational", StmMethod::Variational),
    ];
}

/// The EKF's state prediction over `dt` with F = Φ(t + dt, t); `a` is the Jacobian at `x`
/// (`Cr3bp::jacobian`, shared with Q).
pub fn predict_with_stm(
    sys: &Cr3bp,
    tol: &Tolerances,
    x: &Vector6<f64>,
    a: &Matrix6<f64>,
    dt: f64,
    stm: StmMethod,
) -> Result<(Vector6<f64>, Matrix6<f64>)> {
    if stm == StmMethod::Magnus {
        return magnus_on_arc(sys, tol, x, a, flow_of(sys, tol, x, dt)?, dt);
    }
    flow_stm(sys, tol, x, dt)
}

/// [`predict_with_stm`]'s Magnus path once the state is flown to `x1`: Φ by [`magnus_stm`]
/// on that arc, or, for an arc too long for the expansion, the state and Φ of the
/// variational equations.
fn magnus_on_arc(
    sys: &Cr3bp,
    tol: &Tolerances,
    x: &Vector6<f64>,
    a: &Matrix6<f64>,
    x1: Vector6<f64>,
    dt: f64,
) -> Result<(Vector6<f64>, Matrix6<f64>)> {
    match magnus_stm(sys, x, a, &x1, dt) {
        Some(phi) => Ok((x1, phi)),
        None => flow_stm(sys, tol, x, dt),
    }
}

/// Checks the arrays of a run (the filterpy references call it too, `check_filter_inputs`).
pub(crate) fn check_run(
    sys: &Cr3bp,
    x0: &Vector6<f64>,
    p0: &Matrix6<f64>,
    t: &[f64],
    ys: &[Vector6<f64>],
    visible: &[(bool, bool)],
) -> Result<()> {
    check_samples(t, ys, visible)?;
    ensure(x0.iter().all(|v| v.is_finite()), || {
        "x0 must be finite".to_string()
    })?;
    // In the CR3BP's domain (not beyond 1e50, not at a primary's centre), as every state.
    sys.check_state(x0)?;
    ensure(
        p0.iter().all(|v| v.is_finite()) && Cholesky::new(*p0).is_some(),
        || "P0 must be finite and positive definite".to_string(),
    )?;
    ensure_covariance(p0, "P0")?;
    check_measurements(ys, visible)
}

/// An innovation covariance S = L Lᵀ, checked as [`check_innovation`] checks it. The gain and
/// the NIS come from triangular solves with its Cholesky factor (the one the check computes)
/// instead of a separate inverse of S: the same K and νᵀ S⁻¹ ν to rounding, at a fraction of
/// the cost.
pub(crate) struct Innovation<const M: usize>(crate::cholesky::Cholesky<M>);

impl<const M: usize> Innovation<M> {
    /// The factor of S, or the refusal of [`check_innovation`].
    pub(crate) fn new(s: &SMatrix<f64, M, M>) -> Result<Self> {
        // S = H P Hᵀ + R is symmetric positive definite in exact arithmetic; when it is not so
        // numerically, or its Cholesky pivots span more than 1/ε (a lower bound of its
        // condition number), its inverse has no correct digit: an R of 1e-300 against
        // H P Hᵀ ~ 1e-9 made scipy's inv (filterpy's) warn "ill-conditioned" and return noise.
        // Refused instead.
        let c = Self::factor(s).filter(|c| {
            let d = c.0.l().diagonal();
            let d2 = d.component_mul(&d);
            d2.min() > d2.max() * f64::EPSILON
        });
        c.ok_or_else(|| {
            CoreError::InvalidInput(
                "the innovation covariance S is singular to working precision; R is too small \
                 against H P Hᵀ (or P0 or Q too large)"
                    .to_string(),
            )
        })
    }

    /// The Cholesky factor of (S + Sᵀ)/2 without the conditioning test (None when it fails).
    pub(crate) fn factor(s: &SMatrix<f64, M, M>) -> Option<Self> {
        crate::cholesky::Cholesky::new(&((s + s.transpose()) * 0.5)).map(Self)
    }

    /// ln det S.
    pub(crate) fn log_det(&self) -> f64 {
        self.0.log_det()
    }

    /// K = P_xz S⁻¹, row by row (S symmetric).
    pub(crate) fn gain<const N: usize>(&self, pxz: &SMatrix<f64, N, M>) -> SMatrix<f64, N, M> {
        self.0.solve_rows(pxz)
    }

    /// The NIS νᵀ S⁻¹ ν = |L⁻¹ ν|².
    pub(crate) fn nis(&self, nu: &SVector<f64, M>) -> f64 {
        self.0.quadratic_form(nu)
    }
}

/// Refuses an innovation covariance S that is not positive definite to working precision
/// (see [`Innovation::new`]).
pub fn check_innovation<const M: usize>(s: &SMatrix<f64, M, M>) -> Result<()> {
    Innovation::new(s).map(|_| ())
}

fn gather<const M: usize>(v: &Vector6<f64>, idx: &[usize; M]) -> SVector<f64, M> {
    SVector::<f64, M>::from_fn(|i, _| v[idx[i]])
}

/// One sample's update dispatched on the used channels (6, or 3 at offset 0 or 3).
macro_rules! dispatch {
    ($used:expr, $f:ident, $($arg:expr),*) => {
        match $used {
            (true, true) => Some($f::<6>($($arg,)* &[0, 1, 2, 3, 4, 5])),
            (true, false) => Some($f::<3>($($arg,)* &[0, 1, 2])),
            (false, true) => Some($f::<3>($($arg,)* &[3, 4, 5])),
            (false, false) => None,
        }
    };
}

/// P H ᵀ for H = [H_p 0] (the bearings depend on the position only): the product over the
/// three position columns; the skipped terms are exact zeros, so each entry is the full
/// product's to the bit.
pub(crate) fn p_ht<const N: usize, const M: usize>(
    p: &SMatrix<f64, N, N>,
    hp: &SMatrix<f64, M, 3>,
) -> SMatrix<f64, N, M> {
    p.fixed_columns::<3>(0) * hp.transpose()
}

/// The Joseph form (I − K H) P (I − K H)ᵀ + K R Kᵀ for H = [H_p 0], not yet symmetrized.
///
/// I − K H = [L | I's last N − 3 columns] with L = I₃-padded − K H_p (N × 3), so each product
/// with it runs over three columns and adds the identity's one exact term where the full
/// product adds it; K R Kᵀ scales K's columns when R is diagonal (the range model's R). Every
/// entry is rounded as in the full 6 × 6 (9 × 9) products, to the bit
/// (`joseph_form_is_the_full_products_to_the_bit`), at about half their cost.
pub(crate) fn joseph<const N: usize, const M: usize>(
    p: &SMatrix<f64, N, N>,
    k: &SMatrix<f64, N, M>,
    hp: &SMatrix<f64, M, 3>,
    r: &SMatrix<f64, M, M>,
) -> SMatrix<f64, N, N> {
    let kh = k * hp;
    let l = SMatrix::<f64, N, 3>::from_fn(|i, j| {
        if i == j {
            1.0 - kh[(i, j)]
        } else {
            -kh[(i, j)]
        }
    });
    let mut a = l * p.fixed_rows::<3>(0);
    for i in 3..N {
        for j in 0..N {
            a[(i, j)] += p[(i, j)];
        }
    }
    let mut out = a.fixed_columns::<3>(0) * l.transpose();
    for i in 0..N {
        for j in 3..N {
            out[(i, j)] += a[(i, j)];
        }
    }
    let kr = if is_diagonal(r) {
        SMatrix::<f64, N, M>::from_fn(|i, j| k[(i, j)] * r[(j, j)])
    } else {
        k * r
    };
    out + kr * k.transpose()
}

/// Whether every off-diagonal entry of `r` is an exact zero (the range model's R; a constant
/// R given by the user may be full).
pub(crate) fn is_diagonal<const M: usize>(r: &SMatrix<f64, M, M>) -> bool {
    (0..M).all(|i| (0..M).all(|j| i == j || r[(i, j)] == 0.0))
}

/// The EKF update of [`sequential_update`]: the correction Δx = x⁺ − x⁻, P⁺ and the NIS, with
/// the innovation variances s_i of the scalar steps (the squared Cholesky pivots of S).
pub(crate) struct ScalarSteps<const N: usize, const M: usize> {
    pub dx: SVector<f64, N>,
    pub p: SMatrix<f64, N, N>,
    pub nis: f64,
    pub s: SVector<f64, M>,
}

impl<const N: usize, const M: usize> ScalarSteps<N, M> {
    /// ln det S = Σ ln s_i (det S = Π s_i, the pivots of S's LDLᵀ in channel order), by one
    /// logarithm of the product when that is a normal number.
    pub(crate) fn log_det(&self) -> f64 {
        let prod = self.s.product();
        if prod.is_normal() {
            prod.ln()
        } else {
            self.s.map(f64::ln).sum()
        }
    }
}

/// The EKF's Joseph-form update with a diagonal R as M scalar updates, one channel after the
/// other (the sequential processing of uncorrelated measurements; Bar-Shalom, Li &
/// Kirubarajan 2001, §3.4; Simon 2006, §7.1): the same posterior and NIS as the batch update
/// ([`joseph`], [`Innovation`]) in exact arithmetic, without the M × M factor, its triangular
/// solves and the M-column products. Returns None when a step's s_i is not positive or the
/// s_i span more than 1/ε (the refusal of [`Innovation::new`]; the caller then runs the batch
/// update, which decides).
///
/// With H = [H_p 0] and ν = z − h(x⁻) linearized once at the prior (an EKF, not an iterated
/// one: H, h(x⁻) and R are the batch update's), step i with row h_i, the covariance P_{i−1}
/// and the correction so far δ_{i−1} (δ₀ = 0) is
///
///   u = P_{i−1} h_iᵀ,  s_i = h_i u + r_i,  k = u / s_i,
///   ν_i = ν_i⁰ − h_i δ_{i−1}    (= z_i − h_i(x⁻) − h_i (x_{i−1} − x⁻)),
///   δ_i = δ_{i−1} + k ν_i,  NIS += ν_i² / s_i,
///   P_i = (I − k h_i) P_{i−1} (I − k h_i)ᵀ + r_i k kᵀ = P_{i−1} − k uᵀ − u kᵀ + s_i k kᵀ
///
/// (expand the product: k h_i P_{i−1} = k uᵀ as P_{i−1} is symmetric, and
/// k h_i P_{i−1} h_iᵀ kᵀ + r_i k kᵀ = s_i k kᵀ). Step i is the Kalman update of channel i
/// given channels 1 … i − 1, whose noise is independent of it (R diagonal), so the steps
/// compose to the batch update, and ν_i, s_i are the conditional innovation and its variance:
/// the NIS is νᵀ S⁻¹ ν = Σ ν_i² / s_i and det S = Π s_i by the chain rule of the Gaussian
/// likelihood (s_i are the squared pivots of the Cholesky factor of S in channel order).
///
/// The rank-2 term is formed as g kᵀ + k gᵀ with g = s_i k / 2 − u (the same matrix: expand
/// it), two products an entry instead of four, and each entry P_ab + (g_a k_b + k_a g_b) is
/// symmetric in (a, b) to the bit, so a symmetric P stays exactly symmetric. It keeps the
/// Joseph form's first-order insensitivity to an error δk of the gain (with k = u/s_i + δk
/// the term is −u uᵀ/s_i + s_i δk δkᵀ for any δk). k = u · (1/s_i): one rounding more than a
/// division.
pub(crate) fn sequential_update<const N: usize, const M: usize>(
    p: &SMatrix<f64, N, N>,
    hp: &SMatrix<f64, M, 3>,
    r: &SMatrix<f64, M, M>,
    nu: &SVector<f64, M>,
) -> Option<ScalarSteps<N, M>> {
    let mut p = *p;
    let mut dx = SVector::<f64, N>::zeros();
    let mut nis = 0.0;
    let mut s = SVector::<f64, M>::zeros();
    for i in 0..M {
        let h = hp.fixed_rows::<1>(i).transpose();
        let u: SVector<f64, N> = p.fixed_columns::<3>(0) * h;
        let si = h.dot(&u.fixed_rows::<3>(0)) + r[(i, i)];
        if si.is_nan() || si <= 0.0 {
            return None;
        }
        s[i] = si;
        let inv = 1.0 / si;
        let k = u * inv;
        let nui = nu[i] - h.dot(&dx.fixed_rows::<3>(0));
        nis += nui * nui * inv;
        dx += k * nui;
        // −k uᵀ − u kᵀ + s k kᵀ = g kᵀ + k gᵀ with g = s k / 2 − u: two products a entry.
        let g = k * (0.5 * si) - u;
        for b in 0..N {
            for a in 0..N {
                p[(a, b)] += g[a] * k[b] + k[a] * g[b];
            }
        }
    }
    (s.min() > s.max() * f64::EPSILON).then_some(ScalarSteps { dx, p, nis, s })
}

/// filterpy's EKF update on the channels `idx`, Joseph form. Returns the NIS.
///
/// With a diagonal R (the range model's, or a diagonal constant one) it is computed as
/// [`sequential_update`]: the same update to rounding, faster (docs/performance.md,
/// "The sequential scalar update"); a full R, or a step it refuses, takes the batch form.
fn ekf_update<const M: usize>(
    m: &FilterModel,
    x: &mut Vector6<f64>,
    p: &mut Matrix6<f64>,
    z: &Vector6<f64>,
    idx: &[usize; M],
) -> Result<f64> {
    let r6 = m.r_at(x)?;
    let h6 = measurement_jacobian(&m.sys, x);
    let hx6 = measurement_unchecked(&m.sys, x);
    let r = SMatrix::<f64, M, M>::from_fn(|i, j| r6[(idx[i], idx[j])]);
    let hp = SMatrix::<f64, M, 3>::from_fn(|i, j| h6[(idx[i], j)]);
    let y = gather(z, idx) - gather(&hx6, idx);
    if is_diagonal(&r) {
        if let Some(u) = sequential_update(p, &hp, &r, &y) {
            *x += u.dx;
            // A no-op on the bits for the symmetric P of every step after a prediction; a P0
            // given unsymmetric is averaged as the batch form averages it.
            *p = sym(&u.p);
            return Ok(u.nis);
        }
    }
    let pht = p_ht(p, &hp);
    let s = Innovation::new(&(hp * pht.fixed_rows::<3>(0) + r))?;
    let k = s.gain(&pht);
    *x += k * y;
    *p = sym(&joseph(p, &k, &hp, &r));
    Ok(s.nis(&y))
}

/// Everything a filter run checks before its first step (the model, x0, P0, the times and the
/// arrays), for callers that run the same filter elsewhere (the filterpy references).
pub fn check_filter_inputs(
    model: &FilterModel,
    x0: &Vector6<f64>,
    p0: &Matrix6<f64>,
    t: &[f64],
    ys: &[Vector6<f64>],
    visible: &[(bool, bool)],
) -> Result<()> {
    model.check()?;
    check_run(&model.sys, x0, p0, t, ys, visible)
}

/// The extended Kalman filter.
#[derive(Debug, Clone, Copy)]
pub struct Ekf {
    /// The filter model.
    pub model: FilterModel,
    /// How the prediction forms F.
    pub stm: StmMethod,
}

impl Ekf {
    /// Runs over a truth's arrays from (x0, P0).
    pub fn run(
        &self,
        x0: &Vector6<f64>,
        p0: &Matrix6<f64>,
        t: &[f64],
        ys: &[Vector6<f64>],
        visible: &[(bool, bool)],
    ) -> Result<FilterRun> {
        let mut out = FilterRun::with_capacity(t.len());
        self.run_each(x0, p0, t, ys, visible, |x, p, nis, used| {
            out.push(x, p, nis, used)
        })?;
        Ok(out)
    }

    /// [`Self::run`] handing each sample's estimate, covariance, NIS (NaN when the update was
    /// skipped) and used channels to `visit` instead of storing them (a study's metrics need
    /// no history).
    pub fn run_each(
        &self,
        x0: &Vector6<f64>,
        p0: &Matrix6<f64>,
        t: &[f64],
        ys: &[Vector6<f64>],
        visible: &[(bool, bool)],
        mut visit: impl FnMut(&Vector6<f64>, &Matrix6<f64>, f64, (bool, bool)),
    ) -> Result<()> {
        let m = &self.model;
        m.check()?;
        check_run(&m.sys, x0, p0, t, ys, visible)?;
        let (mut x, mut p) = (*x0, *p0);
        for k in 0..t.len() {
            crate::cancel::check()?;
            if k > 0 {
                let dt = t[k] - t[k - 1];
                // One Jacobian at x for Q and the Magnus Φ.
                let a = m.sys.jacobian(&x);
                let pred = predict_with_stm(&m.sys, &m.tol, &x, &a, dt, self.stm)?;
                (x, p) = self.propagate(pred, &p, &a, dt);
            }
            let (nis, used) = self.correct(&mut x, &mut p, &ys[k], visible[k])?;
            visit(&x, &p, nis, used);
        }
        Ok(())
    }

    /// The prediction's covariance step: the predicted state and F = Φ (`pred`), and
    /// F P Fᵀ + Q(A, dt) with A the Jacobian at the prior state.
    #[inline]
    fn propagate(
        &self,
        pred: (Vector6<f64>, Matrix6<f64>),
        p: &Matrix6<f64>,
        a: &Matrix6<f64>,
        dt: f64,
    ) -> (Vector6<f64>, Matrix6<f64>) {
        let (x, f) = pred;
        let q = self.model.q_at(a, dt);
        (x, sym(&(f * p * f.transpose() + q)))
    }

    /// The update with sample `y` on its visible channels: the NIS (NaN when both bodies are
    /// hidden and the update is skipped) and the channels used.
    #[inline]
    fn correct(
        &self,
        x: &mut Vector6<f64>,
        p: &mut Matrix6<f64>,
        y: &Vector6<f64>,
        visible: (bool, bool),
    ) -> Result<(f64, (bool, bool))> {
        let used = channels(y, visible);
        let nis = dispatch!(used, ekf_update, &self.model, x, p, y).transpose()?;
        Ok((nis.unwrap_or(f64::NAN), used))
    }
}

/// Merwe's scaled sigma points and weights (filterpy's `MerweScaledSigmaPoints`, n = 6).
#[derive(Debug, Clone, Copy)]
pub struct MerwePoints {
    lambda: f64,
    /// Mean weights.
    pub wm: [f64; N_SIGMA],
    /// Covariance weights.
    pub wc: [f64; N_SIGMA],
}

impl MerwePoints {
    /// The points for (α, β, κ); α > 0 and α²(n + κ) > 0.
    pub fn new(alpha: f64, beta: f64, kappa: f64) -> Result<Self> {
        ensure(
            alpha.is_finite() && beta.is_finite() && kappa.is_finite(),
            || "alpha, beta and kappa must be finite".to_string(),
        )?;
        let n = 6.0;
        let lambda = alpha * alpha * (n + kappa) - n;
        // n + λ as the weights use it: α = 2e-40 gives λ = −6 exactly, n + λ = 0 and infinite
        // weights; α = 1e200 overflows.
        ensure(
            alpha > 0.0 && (n + lambda).is_finite() && n + lambda > 0.0,
            || {
                format!(
                "alpha must be > 0 and n + lambda = alpha^2 (n + kappa) must be finite and > 0 \
                 in floating point, got alpha = {alpha:e}, kappa = {kappa:e}"
            )
            },
        )?;
        let c = 0.5 / (n + lambda);
        let mut wm = [c; N_SIGMA];
        let mut wc = [c; N_SIGMA];
        wc[0] = lambda / (n + lambda) + (1.0 - alpha * alpha + beta);
        wm[0] = lambda / (n + lambda);
        Ok(Self { lambda, wm, wc })
    }

    /// x, x + U_k, x − U_k with U the rows of the upper square root of (n + λ) P; the clipped
    /// symmetric square root when Cholesky fails (counted in `fallbacks`).
    pub fn sigma_points(
        &self,
        x: &Vector6<f64>,
        p: &Matrix6<f64>,
        fallbacks: &mut usize,
    ) -> [Vector6<f64>; N_SIGMA] {
        let scaled = p * (self.lambda + 6.0);
        // Rows of Uᵀ U = M: with Cholesky M = L Lᵀ, U = Lᵀ and row k of U is column k of L.
        let cols: Matrix6<f64> = match crate::cholesky::Cholesky::new(&scaled) {
            Some(c) => *c.l(),
            None => {
                *fallbacks += 1;
                let e = SymmetricEigen::new(sym(&scaled));
                let mut u = e.eigenvectors;
                for (k, mut c) in u.column_iter_mut().enumerate() {
                    c *= e.eigenvalues[k].max(0.0).sqrt();
                }
                u
            }
        };
        let mut s = [*x; N_SIGMA];
        for k in 0..6 {
            let c = cols.column(k);
            s[k + 1] = x + c;
            s[k + 7] = x - c;
        }
        s
    }
}

/// filterpy's UKF update on the channels `idx`. Returns the NIS.
fn ukf_update<const M: usize>(
    m: &FilterModel,
    w: &MerwePoints,
    sigmas: &[Vector6<f64>; N_SIGMA],
    x: &mut Vector6<f64>,
    p: &mut Matrix6<f64>,
    z: &Vector6<f64>,
    idx: &[usize; M],
) -> Result<f64> {
    let r6 = m.r_at(x)?;
    let r = SMatrix::<f64, M, M>::from_fn(|i, j| r6[(idx[i], idx[j])]);
    let mut zs = [SVector::<f64, M>::zeros(); N_SIGMA];
    for (zi, s) in zs.iter_mut().zip(sigmas) {
        *zi = gather(&measurement_unchecked(&m.sys, s), idx);
    }
    let mut zp = SVector::<f64, M>::zeros();
    for (i, zi) in zs.iter().enumerate() {
        zp += zi * w.wm[i];
    }
    let mut s = r;
    let mut pxz = SMatrix::<f64, 6, M>::zeros();
    for i in 0..N_SIGMA {
        let dz = zs[i] - zp;
        s += dz * dz.transpose() * w.wc[i];
        pxz += (sigmas[i] - *x) * dz.transpose() * w.wc[i];
    }
    let factor = Innovation::new(&s)?;
    let k = factor.gain(&pxz);
    let y = gather(z, idx) - zp;
    *x += k * y;
    *p = sym(&(*p - k * s * k.transpose()));
    Ok(factor.nis(&y))
}

/// The unscented Kalman filter.
#[derive(Debug, Clone, Copy)]
pub struct Ukf {
    /// The filter model.
    pub model: FilterModel,
    /// Sigma points and weights.
    pub points: MerwePoints,
}

impl Ukf {
    /// Runs over a truth's arrays from (x0, P0).
    pub fn run(
        &self,
        x0: &Vector6<f64>,
        p0: &Matrix6<f64>,
        t: &[f64],
        ys: &[Vector6<f64>],
        visible: &[(bool, bool)],
    ) -> Result<FilterRun> {
        let mut out = FilterRun::with_capacity(t.len());
        out.sqrt_fallbacks = self.run_each(x0, p0, t, ys, visible, |x, p, nis, used| {
            out.push(x, p, nis, used)
        })?;
        Ok(out)
    }

    /// [`Self::run`] handing each sample to `visit` as [`Ekf::run_each`] does, instead of
    /// storing it; returns the number of sigma-point square roots that fell back from Cholesky.
    pub fn run_each(
        &self,
        x0: &Vector6<f64>,
        p0: &Matrix6<f64>,
        t: &[f64],
        ys: &[Vector6<f64>],
        visible: &[(bool, bool)],
        mut visit: impl FnMut(&Vector6<f64>, &Matrix6<f64>, f64, (bool, bool)),
    ) -> Result<usize> {
        let m = &self.model;
        let w = &self.points;
        m.check()?;
        check_run(&m.sys, x0, p0, t, ys, visible)?;
        let n = t.len();
        let mut fb = 0usize;
        let (mut x, mut p) = (*x0, *p0);
        let mut sigmas = w.sigma_points(&x, &p, &mut fb);
        for k in 0..n {
            crate::cancel::check()?;
            if k > 0 {
                let dt = t[k] - t[k - 1];
                let q = m.q_at(&m.sys.jacobian(&x), dt);
                let mut f = w.sigma_points(&x, &p, &mut fb);
                flow_points(m, &mut f, dt)?;
                let mut xm = Vector6::zeros();
                for (i, s) in f.iter().enumerate() {
                    xm += s * w.wm[i];
                }
                let mut pm = Matrix6::zeros();
                for (i, s) in f.iter().enumerate() {
                    let d = s - xm;
                    pm += d * d.transpose() * w.wc[i];
                }
                pm += q;
                x = xm;
                // filterpy 2.0 redraws the points from the prior before it is symmetrized.
                sigmas = w.sigma_points(&x, &pm, &mut fb);
                p = sym(&pm);
            }
            let used = channels(&ys[k], visible[k]);
            let nis =
                dispatch!(used, ukf_update, m, w, &sigmas, &mut x, &mut p, &ys[k]).transpose()?;
            visit(&x, &p, nis.unwrap_or(f64::NAN), used);
        }
        Ok(fb)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::random::Rng;

    pub(crate) fn model() -> FilterModel {
        FilterModel {
            sys: Cr3bp::new(0.01215).unwrap(),
            noise: NoiseModel::constant(1e-5, 2e-5).unwrap(),
            process_sigma: 1e-6,
            q: None,
            r: None,
            tol: Tolerances {
                rtol: 1e-12,
                atol: 1e-14,
                ..Default::default()
            },
        }
    }

    #[test]
    fn jacobian_matches_central_difference() {
        let sys = Cr3bp::new(0.01215).unwrap();
        let x = Vector6::new(1.0295, 0.001, -0.1868, 0.001, -0.119, 0.0);
        let h = measurement_jacobian(&sys, &x);
        let eps = 1e-6;
        for j in 0..6 {
            let mut a = x;
            let mut b = x;
            a[j] += eps;
            b[j] -= eps;
            let d =
                (measurement_unchecked(&sys, &a) - measurement_unchecked(&sys, &b)) / (2.0 * eps);
            assert!((d - h.column(j)).amax() < 1e-6, "column {j}");
        }
    }

    /// The structured P Hᵀ, H P Hᵀ and Joseph form equal the full products (H with its zero
    /// velocity columns, I − K H, K R Kᵀ) to the bit, for a diagonal and a full R, on the
    /// 6-state and the 9-state of the compensated estimators.
    #[test]
    fn joseph_form_is_the_full_products_to_the_bit() {
        fn check<const N: usize, const M: usize>(seed: f64) {
            let v = |i: usize, j: usize, c: f64| ((i * 31 + j * 17) as f64 * c + seed).sin();
            let a = SMatrix::<f64, N, N>::from_fn(|i, j| v(i, j, 0.37) * 1e-4);
            let p = a * a.transpose() + SMatrix::<f64, N, N>::identity() * 1e-9;
            let hp = SMatrix::<f64, M, 3>::from_fn(|i, j| v(i, j, 1.3) * 40.0);
            let h = SMatrix::<f64, M, N>::from_fn(|i, j| if j < 3 { hp[(i, j)] } else { 0.0 });
            let k = SMatrix::<f64, N, M>::from_fn(|i, j| v(i, j, 0.71) * 1e-3);
            let b = SMatrix::<f64, M, M>::from_fn(|i, j| v(i, j, 2.1) * 1e-5);
            let full_r = b * b.transpose();
            let diag_r = SMatrix::<f64, M, M>::from_diagonal(&full_r.diagonal());
            assert_eq!(p_ht(&p, &hp), p * h.transpose());
            assert_eq!(
                hp * p_ht(&p, &hp).fixed_rows::<3>(0),
                h * (p * h.transpose())
            );
            for r in [full_r, diag_r] {
                let ikh = SMatrix::<f64, N, N>::identity() - k * h;
                let full = ikh * p * ikh.transpose() + k * r * k.transpose();
                assert_eq!(joseph(&p, &k, &hp, &r), full);
            }
        }
        for seed in [0.1, 0.7, 2.3] {
            check::<6, 6>(seed);
            check::<6, 3>(seed);
            check::<9, 6>(seed);
            check::<9, 3>(seed);
        }
    }

    /// The sequential scalar update against the batch Joseph update (the M × M Cholesky
    /// factor of S, its gain, `joseph`, symmetrized) on random cases: P = A Aᵀ with A's rows
    /// graded over two orders of magnitude (position against velocity), H_p with rows of
    /// size 1 … 100 (the Moon's 1/r₂ near perilune), R diagonal with variances spread over
    /// two orders of magnitude; the 6- and 9-state, 6 and 3 channels. The two round
    /// differently (different operations). Each difference is measured in the posterior's
    /// own scale: |Δ(δx)_a| / √P⁺_aa, |ΔP_ab| / √(P⁺_aa P⁺_bb), |ΔNIS| / NIS and
    /// |Δ ln det S| / |ln det S|, and must stay within C ε max(κ(S), ρ): κ(S) the ratio of S's
    /// extreme eigenvalues (how much the gain's solve can amplify a rounding) and
    /// ρ = maxₐ P⁻_aa / P⁺_aa (how many digits P⁻ − K S Kᵀ cancels); C = 32 against a
    /// measured largest 1.9 over these 2 000 cases, max(κ(S), ρ) up to 2e5. Not vacuous: the batch
    /// update with R changed by 1e-6 relative is outside the bound in every case.
    #[test]
    fn sequential_update_is_the_batch_joseph_update_to_rounding() {
        // The largest scaled difference of (δx, P, NIS, ln det S) between `q` and the batch
        // update with R, and the bound's ε max(κ(S), ρ).
        fn difference<const N: usize, const M: usize>(
            q: &ScalarSteps<N, M>,
            p: &SMatrix<f64, N, N>,
            hp: &SMatrix<f64, M, 3>,
            r: &SMatrix<f64, M, M>,
            nu: &SVector<f64, M>,
        ) -> (f64, f64) {
            let pht = p_ht(p, hp);
            let s = hp * pht.fixed_rows::<3>(0) + r;
            let f = Innovation::new(&s).unwrap();
            let k = f.gain(&pht);
            let pj = joseph(p, &k, hp, r);
            let pb = (pj + pj.transpose()) * 0.5;
            let dx = k * nu;
            let sd = pb.diagonal().map(f64::sqrt);
            let mut err = 0.0f64;
            for a in 0..N {
                err = err.max((q.dx[a] - dx[a]).abs() / sd[a]);
                for b in 0..N {
                    err = err.max((q.p[(a, b)] - pb[(a, b)]).abs() / (sd[a] * sd[b]));
                }
            }
            err = err.max((q.nis - f.nis(nu)).abs() / f.nis(nu));
            err = err.max((q.log_det() - f.log_det()).abs() / f.log_det().abs());
            let e = nalgebra::DMatrix::from_fn(M, M, |i, j| s[(i, j)]).symmetric_eigenvalues();
            let kappa = e.max() / e.min();
            let rho = (0..N).map(|a| p[(a, a)] / pb[(a, a)]).fold(1.0, f64::max);
            (err, f64::EPSILON * kappa.max(rho))
        }
        fn check<const N: usize, const M: usize>(rng: &mut Rng, worst: &mut f64) {
            let a = SMatrix::<f64, N, N>::from_fn(|i, _| {
                let scale = if i < 3 { 1e-5 } else { 1e-3 };
                scale * rng.normal()
            });
            let a = a * SMatrix::<f64, N, N>::from_fn(|_, _| rng.normal());
            let p = a * a.transpose() + SMatrix::<f64, N, N>::identity() * 1e-14;
            let p = (p + p.transpose()) * 0.5;
            let hp = SMatrix::<f64, M, 3>::from_fn(|i, _| {
                let size = 10f64.powf(2.0 * ((i * 7 % M) as f64) / M as f64);
                size * rng.normal()
            });
            let r = SMatrix::<f64, M, M>::from_diagonal(&SVector::<f64, M>::from_fn(|_, _| {
                1e-9 * 10f64.powf(2.0 * rng.uniform())
            }));
            let nu = SVector::<f64, M>::from_fn(|_, _| 3e-4 * rng.normal());
            let q = sequential_update(&p, &hp, &r, &nu).unwrap();
            assert!(q.p == q.p.transpose());
            let (err, unit) = difference(&q, &p, &hp, &r, &nu);
            *worst = worst.max(err / unit);
            assert!(err <= 32.0 * unit, "N {N} M {M}: {err:e} against {unit:e}");
            let (moved, _) = difference(&q, &p, &hp, &(r * (1.0 + 1e-6)), &nu);
            assert!(
                moved > 32.0 * unit,
                "N {N} M {M}: {moved:e} against {unit:e}"
            );
        }
        let mut rng = Rng::new(17);
        let mut worst = 0.0f64;
        for _ in 0..500 {
            check::<6, 6>(&mut rng, &mut worst);
            check::<6, 3>(&mut rng, &mut worst);
            check::<9, 6>(&mut rng, &mut worst);
            check::<9, 3>(&mut rng, &mut worst);
        }
        eprintln!("largest difference / (ε max(κ(S), ρ)): {worst}");
    }

    #[test]
    fn sigma_points_reproduce_mean_and_covariance() {
        let w = MerwePoints::new(1.0, 2.0, 0.0).unwrap();
        let x = Vector6::new(1.0, 0.1, -0.2, 0.0, 0.3, 0.0);
        let mut p = Matrix6::from_diagonal(&Vector6::new(1e-8, 2e-8, 3e-8, 1e-6, 2e-6, 3e-6));
        p[(0, 3)] = 1e-7;
        p[(3, 0)] = 1e-7;
        let mut fb = 0;
        let s = w.sigma_points(&x, &p, &mut fb);
        let mean: Vector6<f64> = s.iter().zip(w.wm).map(|(v, c)| v * c).sum();
        let cov: Matrix6<f64> = s
            .iter()
            .zip(w.wm)
            .map(|(v, c)| (v - x) * (v - x).transpose() * c)
            .sum();
        assert!((mean - x).amax() < 1e-15);
        assert!((cov - p).amax() < 1e-13 * p.amax(), "{}", (cov - p).amax());
        assert_eq!(fb, 0);
        // A semidefinite P takes the fallback and still reproduces it.
        let mut q = p;
        q[(2, 2)] = 0.0;
        q[(5, 5)] = 0.0;
        let s = w.sigma_points(&x, &q, &mut fb);
        let cov: Matrix6<f64> = s
            .iter()
            .zip(w.wm)
            .map(|(v, c)| (v - x) * (v - x).transpose() * c)
            .sum();
        assert_eq!(fb, 1);
        assert!((cov - q).amax() < 1e-13 * q.amax());
    }

    /// The Taylor prediction against DOP853 at the filter's tolerances (forced by a `max_step`
    /// just below the sample interval, so that the Taylor step declines and DOP853 takes two
    /// steps): the paper's 10-s rate over 3 TU of the NRHO (six perilune passes), bearings
    /// with a deterministic 1e-5 rad error. Both predictions are exact to a few roundings per
    /// interval, so the filters differ by rounding carried through their feedback. Measured:
    /// max |Δx| 5.3e-14 DU and 7.3e-13 DU/TU, max |ΔP_ij| / √(P_ii P_jj) 6.2e-10 (EKF);
    /// 4.1e-14, 1.2e-12 and 3.5e-6 (UKF, whose P is formed from differences of flown sigma
    /// points of size 1 spread by √6 σ, σ down to 6.6e-10 DU/TU here: a rounding of the flown
    /// states is 1e-7 of that spread, carried through 112 558 samples). The bounds leave a
    /// factor of about 10.
    #[test]
    fn taylor_prediction_is_the_dop853_filter_to_rounding() {
        let m = model();
        let dt = 10.0 / 375_699.0;
        let n = (3.0 / dt) as usize;
        let x_true = Vector6::new(1.02950089, 0.0, -0.18680810, 0.0, -0.11898000, 0.0);
        let (mut t, mut ys, mut xt) = (Vec::new(), Vec::new(), x_true);
        for k in 0..n {
            if k > 0 {
                xt = flow_of(&m.sys, &m.tol, &xt, dt).unwrap();
            }
            t.push(k as f64 * dt);
            let y = measurement_unchecked(&m.sys, &xt);
            ys.push(y.map_with_location(|i, _, v| v + 1e-5 * (k as f64 * 0.7 + i as f64).sin()));
        }
        let vis = vec![(true, true); n];
        let e0 = Vector6::new(1e-5, -1e-5, 1e-5, 1e-4, 1e-4, -1e-4);
        let p0 = Matrix6::from_diagonal(&e0.component_mul(&e0));
        let mut dop = m;
        dop.tol.max_step = 0.99 * dt;
        // Largest |Δ position|, |Δ velocity| and |ΔP_ij| / √(P_ii P_jj) over the run.
        let compare = |a: &FilterRun, b: &FilterRun| {
            let (mut dx, mut dv, mut dp) = (0.0f64, 0.0f64, 0.0f64);
            for k in 0..n {
                let d = a.x[k] - b.x[k];
                dx = dx.max(d.fixed_rows::<3>(0).amax());
                dv = dv.max(d.fixed_rows::<3>(3).amax());
                let pk = &a.p[k];
                let scale = Matrix6::from_fn(|i, j| (pk[(i, i)] * pk[(j, j)]).sqrt());
                dp = dp.max((pk - b.p[k]).zip_map(&scale, |e, s| (e / s).abs()).max());
            }
            [dx, dv, dp]
        };
        let ekf = |model| Ekf {
            model,
            stm: StmMethod::Magnus,
        };
        let run = |f: &Ekf| f.run(&(x_true - e0), &p0, &t, &ys, &vis).unwrap();
        let e = compare(&run(&ekf(m)), &run(&ekf(dop)));
        let ukf = |model| Ukf {
            model,
            points: MerwePoints::new(1.0, 2.0, 0.0).unwrap(),
        };
        let run = |f: &Ukf| f.run(&(x_true - e0), &p0, &t, &ys, &vis).unwrap();
        let u = compare(&run(&ukf(m)), &run(&ukf(dop)));
        eprintln!("EKF {e:?}, UKF {u:?}");
        for ([dx, dv, dp], p_bound) in [(e, 1e-8), (u, 3e-5)] {
            assert!(dx > 0.0, "the two paths are not different arithmetic");
            assert!(
                dx < 1e-12 && dv < 1e-11 && dp < p_bound,
                "{dx:e} {dv:e} {dp:e}"
            );
        }
    }

    #[test]
    fn filters_track_a_noise_free_truth_and_skip_hidden_samples() {
        let m = model();
        let x_true = Vector6::new(1.0295, 0.0, -0.1868, 0.0, -0.119, 0.0);
        let dt = 1e-4;
        let n = 30;
        let mut t = Vec::new();
        let mut ys = Vec::new();
        let mut vis = Vec::new();
        let mut xt = x_true;
        for k in 0..n {
            if k > 0 {
                xt = flow_of(&m.sys, &m.tol, &xt, dt).unwrap();
            }
            t.push(k as f64 * dt);
            let mut y = measurement_unchecked(&m.sys, &xt);
            let v = (k % 7 != 3, k % 5 != 2);
            if !v.1 {
                y[4] = f64::NAN;
            }
            ys.push(y);
            vis.push(v);
        }
        let e0 = Vector6::new(1e-5, -1e-5, 1e-5, 1e-4, 1e-4, -1e-4);
        let p0 = Matrix6::from_diagonal(&e0.component_mul(&e0));
        let x0 = x_true - e0;
        let ekf = Ekf {
            model: m,
            stm: StmMethod::Variational,
        }
        .run(&x0, &p0, &t, &ys, &vis)
        .unwrap();
        let ukf = Ukf {
            model: m,
            points: MerwePoints::new(1.0, 2.0, 0.0).unwrap(),
        }
        .run(&x0, &p0, &t, &ys, &vis)
        .unwrap();
        // The Magnus prediction gives the same filter to well below the filter's accuracy.
        let magnus = Ekf {
            model: m,
            stm: StmMethod::Magnus,
        }
        .run(&x0, &p0, &t, &ys, &vis)
        .unwrap();
        for k in 0..n {
            assert!((magnus.x[k] - ekf.x[k]).amax() < 1e-13, "x at {k}");
            let scale = ekf.p[k].diagonal().amax();
            assert!((magnus.p[k] - ekf.p[k]).amax() < 1e-10 * scale, "P at {k}");
        }
        for r in [&ekf, &ukf] {
            let err0 = e0.fixed_rows::<3>(0).amax();
            let err = (r.x[n - 1] - xt).fixed_rows::<3>(0).amax();
            assert!(err < 0.1 * err0, "{err} vs {err0}");
            for (k, v) in vis.iter().enumerate() {
                assert_eq!(r.used[k], *v);
                assert_eq!(r.nis[k].is_nan(), !v.0 && !v.1);
                assert!(r.p[k] == r.p[k].transpose());
            }
        }
        let bad = Ekf {
            model: m,
            stm: StmMethod::Variational,
        }
        .run(&x0, &(-p0), &t, &ys, &vis);
        assert!(bad.is_err());
    }
}
