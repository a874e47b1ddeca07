//! Measurement noise of the line-of-sight vectors, paper eqs. `noise_model` and `sensor-noises`.
//!
//! **Models** (each gives the weights W₁(r₁), W₂(r₂) in radians):
//! - [`NoiseModel::RangeLinear`], eq. `sensor-noises`: W_k(r_k) = η_min + (r_k − r_k,min) /
//!   (r_k,max − r_k,min) · (η_max − η_min) across the parameter box (the paper: η_min = 50″,
//!   η_max = 500″, Table I). Outside the box the weight is clamped to [η_min, η_max] by default
//!   (the NRHO stays inside the box, so this changes nothing there); unclamped, a negative
//!   extrapolated weight is an error.
//! - [`NoiseModel::SqrtAlpha`], eq. `noise_model`: W_k(r_k) = √α_k · r_k.
//! - [`NoiseModel::Constant`]: W_k = σ_k.
//!
//! **Meaning of W (and of η)**: the 1-σ noise *per axis*. Additively (eq. `noise_model`,
//! v = blkdiag(W₁ I₃, W₂ I₃) v̄), each of the three components of ê_k gets noise of standard
//! deviation W_k; its two components across the line of sight are, to first order, angular
//! errors of W_k radians per tangent axis, so the total angular error has RMS √2 · W_k (a
//! Rayleigh distribution). The tangent mode keeps exactly that meaning: the direction is rotated
//! by the angle |δ| towards δ, where δ is a 2-D isotropic Gaussian in the tangent plane with
//! standard deviation W_k per axis, so |δ|²/W_k² ~ χ²(2) exactly.
//!
//! **Two ways to apply it** ([`NoiseMode`]):
//! - `Additive`: ê_k + W_k g_k with g_k ∈ ℝ³ standard normal (the paper, for reproduction; the
//!   result is not a unit vector);
//! - `Tangent`: δ = W_k (g_k − (g_k·ê_k) ê_k) (the projection of an isotropic 3-D Gaussian on the
//!   tangent plane is isotropic there with the same per-axis variance, and needs no tangent
//!   basis, which could not be continuous over the sphere), then ê'_k = cos|δ| ê_k +
//!   sin|δ| δ/|δ|, renormalized, so |ê'_k| = 1 to the last bit.
//!
//! Both modes draw the same six normals per sample (Earth x, y, z, then Moon x, y, z) from the
//! same stream, so for one seed they differ only in how the noise is applied, and a hidden body
//! (see `visibility`) does not shift the stream.
//!
//! **Time correlation** (the paper's band-limited noise): each of the six g components can be a
//! first-order Gauss–Markov process sampled exactly at interval Δt:
//! g_{k+1} = φ g_k + √(1 − φ²) ξ_k, φ = e^{−Δt/τ}, g₀ ~ N(0, 1) (started stationary), with
//! unit stationary variance, so the noise W_k(r_k) g_k has variance W_k² at every sample. The
//! exact discretization of dg = −g/τ dt + √(2/τ) dW is used, not an Euler step, so any Δt/τ is
//! right. For a cutoff f_c, τ = 1/(2π f_c) (the −3 dB point of the process's spectrum).

use nalgebra::{Vector3, Vector6};
use rayon::prelude::*;

use crate::error::{ensure, Result};
use crate::random::Rng;
pub use crate::range_box::RangeBox;

/// One arcsecond in radians, π/648 000.
pub const ARCSEC: f64 = std::f64::consts::PI / 648_000.0;

/// How the noise weight depends on the range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NoiseModel {
    /// Eq. `sensor-noises`: linear in r_k from η_min at r_k,min to η_max at r_k,max (radians).
    RangeLinear {
        /// Weight at the lower bound of each range (rad).
        eta_min: f64,
        /// Weight at the upper bound (rad).
        eta_max: f64,
        /// The parameter box.
        bounds: RangeBox,
        /// Clamp the weight to [η_min, η_max] outside the box (else extrapolate linearly).
        clamp: bool,
    },
    /// Eq. `noise_model`: W_k = √α_k r_k.
    SqrtAlpha {
        /// α₁ (rad² per DU²).
        alpha1: f64,
        /// α₂ (rad² per DU²).
        alpha2: f64,
    },
    /// W_k = σ_k, independent of range (rad).
    Constant {
        /// Earth weight.
        sigma1: f64,
        /// Moon weight.
        sigma2: f64,
    },
}

/// The box's range interval of one channel (Earth: r₁, Moon: r₂).
fn channel_range(bounds: &RangeBox, earth: bool) -> (f64, f64) {
    if earth {
        (bounds.r1_min, bounds.r1_max)
    } else {
        (bounds.r2_min, bounds.r2_max)
    }
}

fn check_nonneg(name: &str, v: f64) -> Result<()> {
    ensure(v.is_finite() && v >= 0.0, || {
        format!("{name} must be non-negative and finite, got {v}")
    })
}

impl NoiseModel {
    /// Eq. `sensor-noises` with weights in radians.
    pub fn range_linear(eta_min: f64, eta_max: f64, bounds: RangeBox, clamp: bool) -> Result<Self> {
        check_nonneg("eta_min", eta_min)?;
        check_nonneg("eta_max", eta_max)?;
        ensure(eta_min <= eta_max, || {
            format!("eta_min must not exceed eta_max, got {eta_min} > {eta_max}")
        })?;
        let bounds = RangeBox::new(bounds.r1_min, bounds.r1_max, bounds.r2_min, bounds.r2_max)?;
        Ok(Self::RangeLinear {
            eta_min,
            eta_max,
            bounds,
            clamp,
        })
    }

    /// Eq. `noise_model`, W_k = √α_k r_k.
    pub fn sqrt_alpha(alpha1: f64, alpha2: f64) -> Result<Self> {
        check_nonneg("alpha1", alpha1)?;
        check_nonneg("alpha2", alpha2)?;
        Ok(Self::SqrtAlpha { alpha1, alpha2 })
    }

    /// Constant weights (rad).
    pub fn constant(sigma1: f64, sigma2: f64) -> Result<Self> {
        check_nonneg("sigma1", sigma1)?;
        check_nonneg("sigma2", sigma2)?;
        Ok(Self::Constant { sigma1, sigma2 })
    }

    /// The weight of one channel (Earth: `earth = true`, with r = r₁; Moon with r = r₂), in
    /// radians, unchecked: may be negative far outside the box when not clamped.
    #[inline]
    pub fn weight(&self, earth: bool, r: f64) -> f64 {
        match *self {
            NoiseModel::RangeLinear {
                eta_min,
                eta_max,
                bounds,
                clamp,
            } => {
                let (lo, hi) = channel_range(&bounds, earth);
                let w = eta_min + (r - lo) / (hi - lo) * (eta_max - eta_min);
                if clamp {
                    w.clamp(eta_min, eta_max)
                } else {
                    w
                }
            }
            NoiseModel::SqrtAlpha { alpha1, alpha2 } => {
                (if earth { alpha1 } else { alpha2 }).sqrt() * r
            }
            NoiseModel::Constant { sigma1, sigma2 } => {
                if earth {
                    sigma1
                } else {
                    sigma2
                }
            }
        }
    }

    /// dW/dr of one channel at range r (the slope of [`NoiseModel::weight`]): zero for a
    /// constant weight and where the range-linear weight is clamped (outside the box; at a box
    /// edge the one-sided slope inside the box is taken).
    #[inline]
    pub fn weight_slope(&self, earth: bool, r: f64) -> f64 {
        match *self {
            NoiseModel::RangeLinear {
                eta_min,
                eta_max,
                bounds,
                clamp,
            } => {
                let (lo, hi) = channel_range(&bounds, earth);
                if clamp && !(lo..=hi).contains(&r) {
                    0.0
                } else {
                    (eta_max - eta_min) / (hi - lo)
                }
            }
            NoiseModel::SqrtAlpha { alpha1, alpha2 } => {
                (if earth { alpha1 } else { alpha2 }).sqrt()
            }
            NoiseModel::Constant { .. } => 0.0,
        }
    }

    /// The weights (W₁(r₁), W₂(r₂)) in radians: the 1-σ noise per axis.
    pub fn sigmas(&self, r1: f64, r2: f64) -> Result<(f64, f64)> {
        super::check_rho(r1, r2)?;
        let (w1, w2) = (self.weight(true, r1), self.weight(false, r2));
        ensure(w1 >= 0.0 && w2 >= 0.0, || {
            format!(
                "range-linear noise weight is negative at (r1, r2) = ({r1}, {r2}), far outside the \
                 parameter box; use clamp=True or a wider box"
            )
        })?;
        Ok((w1, w2))
    }
}

/// How a noise sample is applied to a line-of-sight vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoiseMode {
    /// ê + W g, g ∈ ℝ³ standard normal (the paper's eq. `noise_model`).
    Additive,
    /// Rotation of ê by a small random angle in the tangent plane; the result is a unit vector.
    Tangent,
}

/// A noise model's form by name, its parameters apart ([`NoiseModel::from_params`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoiseKind {
    /// [`NoiseModel::RangeLinear`]: (η_min, η_max, r1_min, r1_max, r2_min, r2_max, clamp).
    RangeLinear,
    /// [`NoiseModel::SqrtAlpha`]: (α₁, α₂).
    SqrtAlpha,
    /// [`NoiseModel::Constant`]: (σ₁, σ₂).
    Constant,
}

impl crate::options::Choice for NoiseKind {
    const CHOICES: &'static [(&'static str, Self)] = &[
        ("range_linear", NoiseKind::RangeLinear),
        ("sqrt_alpha", NoiseKind::SqrtAlpha),
        ("constant", NoiseKind::Constant),
    ];
}

impl NoiseModel {
    /// The model of this kind from its parameters, in the order [`NoiseKind`] lists them
    /// (a non-zero clamp means true).
    pub fn from_params(kind: NoiseKind, p: &[f64]) -> Result<Self> {
        let n = match kind {
            NoiseKind::RangeLinear => 7,
            NoiseKind::SqrtAlpha | NoiseKind::Constant => 2,
        };
        ensure(p.len() == n, || {
            format!(
                "noise model {:?} takes {n} parameters, got {}",
                crate::options::Choice::name(kind),
                p.len()
            )
        })?;
        match kind {
            NoiseKind::RangeLinear => {
                let bounds = RangeBox::new(p[2], p[3], p[4], p[5])?;
                NoiseModel::range_linear(p[0], p[1], bounds, p[6] != 0.0)
            }
            NoiseKind::SqrtAlpha => NoiseModel::sqrt_alpha(p[0], p[1]),
            NoiseKind::Constant => NoiseModel::constant(p[0], p[1]),
        }
    }
}

impl crate::options::Choice for NoiseMode {
    const CHOICES: &'static [(&'static str, Self)] = &[
        ("additive", NoiseMode::Additive),
        ("tangent", NoiseMode::Tangent),
    ];
}

/// First-order Gauss–Markov process of unit stationary variance, sampled at a fixed interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaussMarkov {
    /// φ = e^{−Δt/τ}.
    pub phi: f64,
    /// √(1 − φ²), the gain on the driving normal.
    pub gain: f64,
}

impl GaussMarkov {
    /// Correlation time τ and sample interval Δt, both positive and finite (same time unit).
    pub fn new(tau: f64, dt: f64) -> Result<Self> {
        ensure(tau.is_finite() && tau > 0.0, || {
            format!("correlation_time must be positive and finite, got {tau}")
        })?;
        ensure(dt.is_finite() && dt > 0.0, || {
            format!("dt must be positive and finite, got {dt}")
        })?;
        let phi = (-dt / tau).exp();
        // 1 − φ² = −expm1(−2Δt/τ), exact also when Δt ≪ τ.
        let gain = (-(-2.0 * dt / tau).exp_m1()).sqrt();
        Ok(Self { phi, gain })
    }

    /// τ = 1/(2π f_c) for a cutoff frequency f_c.
    pub fn tau_from_cutoff(cutoff: f64) -> f64 {
        1.0 / (2.0 * std::f64::consts::PI * cutoff)
    }
}

/// Applies one noise sample to the direction `e` (3 components) with weight `sigma` and the
/// standard-normal 3-vector `g`.
#[inline]
fn apply_one(e: Vector3<f64>, sigma: f64, g: Vector3<f64>, mode: NoiseMode) -> Vector3<f64> {
    match mode {
        NoiseMode::Additive => e + g * sigma,
        NoiseMode::Tangent => {
            let u = e / e.norm();
            let delta = (g - u * g.dot(&u)) * sigma;
            let theta = delta.norm();
            if theta == 0.0 {
                return u;
            }
            let v = u * theta.cos() + delta * (theta.sin() / theta);
            v / v.norm()
        }
    }
}

/// Checks one measurement: finite, each line of sight of non-zero length.
pub fn check_measurement(y: &Vector6<f64>) -> Result<()> {
    ensure(y.iter().all(|v| v.is_finite()), || {
        format!("must be finite, got {:?}", y.as_slice())
    })?;
    ensure(y.fixed_rows::<3>(0).norm() > 0.0, || {
        "the Earth line-of-sight vector is zero".to_string()
    })?;
    ensure(y.fixed_rows::<3>(3).norm() > 0.0, || {
        "the Moon line-of-sight vector is zero".to_string()
    })
}

/// Checks a batch of measurements in parallel; the first bad one (lowest index) is named.
pub fn check_measurements(ym: &[Vector6<f64>], what: &str) -> Result<()> {
    match ym
        .par_iter()
        .position_first(|y| check_measurement(y).is_err())
    {
        None => Ok(()),
        Some(i) => check_measurement(&ym[i]).map_err(|e| super::at_index(what, i, e)),
    }
}

/// Draws the six driving normals of sample `k` into `g` (white, or the Gauss–Markov update).
#[inline]
pub(crate) fn next_driving(
    g: &mut Vector6<f64>,
    k: usize,
    correlation: Option<GaussMarkov>,
    rng: &mut Rng,
) {
    match correlation {
        Some(gm) if k > 0 => {
            for gj in g.iter_mut() {
                *gj = gm.phi * *gj + gm.gain * rng.normal();
            }
        }
        _ => {
            for gj in g.iter_mut() {
                *gj = rng.normal();
            }
        }
    }
}

/// Noise on one 6-row (Earth then Moon vector), in place.
#[inline]
pub(crate) fn noisy_row(y: &mut [f64], s1: f64, s2: f64, g: &Vector6<f64>, mode: NoiseMode) {
    let e1 = apply_one(
        Vector3::new(y[0], y[1], y[2]),
        s1,
        g.fixed_rows::<3>(0).into_owned(),
        mode,
    );
    let e2 = apply_one(
        Vector3::new(y[3], y[4], y[5]),
        s2,
        g.fixed_rows::<3>(3).into_owned(),
        mode,
    );
    y[..3].copy_from_slice(e1.as_slice());
    y[3..].copy_from_slice(e2.as_slice());
}

fn check_sigmas(sigmas: impl Iterator<Item = (f64, f64)>) -> Result<()> {
    for (i, (s1, s2)) in sigmas.enumerate() {
        check_nonneg(&format!("sigma[{i}][0]"), s1)?;
        check_nonneg(&format!("sigma[{i}][1]"), s2)?;
    }
    Ok(())
}

/// Adds noise to measurements in place. `sigmas[i]` are the weights (W₁, W₂) of sample i (from
/// [`NoiseModel::sigmas`]); `correlation` makes the driving noise Gauss–Markov across samples
/// (which must then be equally spaced in time). Sequential by design: one stream, one order.
pub fn apply_noise(
    ym: &mut [Vector6<f64>],
    sigmas: &[(f64, f64)],
    mode: NoiseMode,
    correlation: Option<GaussMarkov>,
    rng: &mut Rng,
) -> Result<()> {
    ensure(ym.len() == sigmas.len(), || {
        format!(
            "need one weight pair per sample, got {} samples and {} pairs",
            ym.len(),
            sigmas.len()
        )
    })?;
    check_measurements(ym, "y_m")?;
    check_sigmas(sigmas.iter().copied())?;
    let mut g = Vector6::<f64>::zeros();
    for (k, (y, &(s1, s2))) in ym.iter_mut().zip(sigmas).enumerate() {
        next_driving(&mut g, k, correlation, rng);
        noisy_row(y.as_mut_slice(), s1, s2, &g, mode);
    }
    Ok(())
}

/// [`apply_noise`] on row-major buffers as NumPy holds them: `ym` (N, 6), `sigmas` (N, 2).
/// Same draws in the same order, so the same numbers.
pub fn apply_noise_into(
    ym: &mut [f64],
    sigmas: &[f64],
    mode: NoiseMode,
    correlation: Option<GaussMarkov>,
    rng: &mut Rng,
) -> Result<()> {
    ensure(
        ym.len().is_multiple_of(6) && sigmas.len() * 3 == ym.len(),
        || {
            format!(
                "row-major (N, 6) and (N, 2) buffers expected, got lengths {} and {}",
                ym.len(),
                sigmas.len()
            )
        },
    )?;
    let n = ym.len() / 6;
    let row = |i: usize| Vector6::from_row_slice(&ym[6 * i..6 * i + 6]);
    if let Some(i) = (0..n)
        .into_par_iter()
        .position_first(|i| check_measurement(&row(i)).is_err())
    {
        return check_measurement(&row(i)).map_err(|e| super::at_index("y_m", i, e));
    }
    check_sigmas(sigmas.chunks_exact(2).map(|p| (p[0], p[1])))?;
    let mut g = Vector6::<f64>::zeros();
    for (k, (y, s)) in ym
        .chunks_exact_mut(6)
        .zip(sigmas.chunks_exact(2))
        .enumerate()
    {
        next_driving(&mut g, k, correlation, rng);
        noisy_row(y, s[0], s[1], &g, mode);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn range_linear_matches_the_paper_at_the_box_corners() {
        let m =
            NoiseModel::range_linear(50.0 * ARCSEC, 500.0 * ARCSEC, RangeBox::PAPER, true).unwrap();
        let b = RangeBox::PAPER;
        let (w1, w2) = m.sigmas(b.r1_min, b.r2_max).unwrap();
        assert!((w1 - 50.0 * ARCSEC).abs() < 1e-18 && (w2 - 500.0 * ARCSEC).abs() < 1e-18);
        let (w1, _) = m.sigmas(0.5 * (b.r1_min + b.r1_max), 0.1).unwrap();
        assert!((w1 - 275.0 * ARCSEC).abs() < 1e-17);
        // Clamped outside, extrapolated when asked, negative extrapolation is an error.
        assert_eq!(m.sigmas(0.5, 0.1).unwrap().0, 50.0 * ARCSEC);
        let u = NoiseModel::range_linear(50.0 * ARCSEC, 500.0 * ARCSEC, b, false).unwrap();
        assert!(u.sigmas(1.2, 0.1).unwrap().0 > 500.0 * ARCSEC);
        assert!(u.sigmas(0.5, 0.1).is_err());
    }

    #[test]
    fn bad_parameters_are_errors() {
        assert!(NoiseModel::range_linear(2.0, 1.0, RangeBox::PAPER, true).is_err());
        assert!(RangeBox::new(1.0, 1.0, 0.1, 0.2).is_err());
        assert!(RangeBox::new(0.9, 1.1, 0.3, 0.2).is_err());
        assert!(NoiseModel::sqrt_alpha(-1.0, 0.0).is_err());
        assert!(NoiseModel::constant(f64::NAN, 0.0).is_err());
        assert!(GaussMarkov::new(0.0, 1.0).is_err());
        let m = NoiseModel::constant(1e-3, 1e-3).unwrap();
        assert!(m.sigmas(-1.0, 0.1).is_err());
    }

    #[test]
    fn tangent_mode_keeps_unit_norm_and_angle_statistics() {
        let mut rng = Rng::new(11);
        let n = 20_000;
        let e = Vector3::new(0.3, -0.4, 0.5).normalize();
        let y0 = Vector6::new(e[0], e[1], e[2], e[2], e[0], e[1]);
        let mut ym = vec![y0; n];
        let sigma = 1e-3;
        apply_noise(
            &mut ym,
            &vec![(sigma, sigma); n],
            NoiseMode::Tangent,
            None,
            &mut rng,
        )
        .unwrap();
        let mut sum = 0.0;
        for y in &ym {
            let v = y.fixed_rows::<3>(0).into_owned();
            assert!((v.norm() - 1.0).abs() <= 2.0 * f64::EPSILON);
            let theta = v.cross(&e).norm().atan2(v.dot(&e));
            sum += theta * theta;
        }
        // θ²/σ² ~ χ²(2): mean 2, standard error of the mean 2/√n = 0.014; bound five of them.
        let m = sum / (n as f64 * sigma * sigma);
        assert!((m - 2.0).abs() < 0.07, "{m}");
    }

    #[test]
    fn gauss_markov_has_the_requested_correlation() {
        let gm = GaussMarkov::new(10.0, 1.0).unwrap();
        let mut rng = Rng::new(5);
        let n = 50_000;
        let mut ym = vec![Vector6::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0); n];
        apply_noise(
            &mut ym,
            &vec![(1.0, 1.0); n],
            NoiseMode::Additive,
            Some(gm),
            &mut rng,
        )
        .unwrap();
        // Component y of the Earth vector is pure noise: unit variance, lag-1 correlation φ.
        let g: Vec<f64> = ym.iter().map(|y| y[1]).collect();
        let var = g.iter().map(|v| v * v).sum::<f64>() / n as f64;
        let lag1 = g.windows(2).map(|w| w[0] * w[1]).sum::<f64>() / (n - 1) as f64;
        // Effective sample size n(1−φ)/(1+φ) ≈ 2400: standard error of the variance ≈ 0.03.
        assert!((var - 1.0).abs() < 0.15, "{var}");
        assert!(
            (lag1 / var - gm.phi).abs() < 0.01,
            "{} vs {}",
            lag1 / var,
            gm.phi
        );
    }
}
