//! The closed-form range solver, paper eq. `range-formula`, with its conditioning diagnostics.
//!
//! With c = ê₁·ê₂, α = ê₁·x̂, β = ê₂·x̂ and the baseline D = 1:
//! r₁ = D(cβ − α)/(1 − c²), r₂ = D(β − cα)/(1 − c²).
//!
//! **A sign in the paper.** With ê₁ = (E − S)/r₁ and ê₂ = (M − S)/r₂ the closure is
//! r₂ê₂ − r₁ê₁ = M − E = D x̂ (the paper writes r₁ê₁ − r₂ê₂, which is −D x̂). Dotting the correct
//! closure with ê₁ and ê₂ gives Dα = c r₂ − r₁, Dβ = r₂ − c r₁, whose solution is exactly the
//! paper's closed form; so the formula is right and only the intermediate closure has the sign
//! flipped. The closure residual here is ‖D x̂ − (r₂ê₂ − r₁ê₁)‖.
//!
//! Those two equations are the normal equations of min ‖D x̂ − (r₂ê₂ − r₁ê₁)‖, so the closed form
//! *is* the least-squares triangulation, and the residual is the distance of x̂ from the plane of
//! ê₁ and ê₂: zero for exact bearings, of the order of the noise otherwise.
//!
//! **Numerics.** The inputs are normalized first (the additive noise model leaves them slightly
//! off unit length; the formula assumes unit vectors). 1 − c² is evaluated as |ê₁ × ê₂|² (=
//! sin² of the angle Earth–spacecraft–Moon), which has no cancellation when c → ±1, unlike
//! 1 − c·c.
//!
//! **Status** (one per sample, for the observer to act on; see [`RangeStatus`]): a body hidden
//! (no measurement), 1 − c² below the conditioning threshold (near-collinear geometry), a
//! non-positive range, or a closure residual above an optional bound. In each case, when a
//! fallback ρ (from the state estimate, the paper's fallback) is given, the ranges come from it
//! and the status is `Fallback`; the diagnostics still describe the measurement.

use nalgebra::{Vector3, Vector6};
use rayon::prelude::*;

use super::noise::{check_measurement, check_measurements};
use crate::error::{ensure, Result};

/// What happened to a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum RangeStatus {
    /// Well conditioned, positive, consistent: the ranges are the closed form.
    Ok = 0,
    /// 1 − c² below the threshold and no fallback: the ranges are the closed form, unreliable.
    IllConditioned = 1,
    /// The ranges come from the fallback (the measurement was hidden, ill-conditioned,
    /// non-positive or inconsistent).
    Fallback = 2,
    /// A closed-form range is ≤ 0 and no fallback: the bearings are inconsistent.
    NonPositive = 3,
    /// A body is hidden (no measurement) and no fallback: the ranges are NaN.
    Hidden = 4,
    /// The closure residual exceeds the bound and no fallback.
    Inconsistent = 5,
}

/// Settings of the solver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeSettings {
    /// Samples with 1 − c² below this are ill-conditioned.
    pub threshold: f64,
    /// Samples with a closure residual above this are inconsistent (`None`: no check).
    pub max_residual: Option<f64>,
}

impl RangeSettings {
    /// Default threshold: 1 − c² = 1e-3, an angle Earth–spacecraft–Moon of 1.8°. Noise of σ rad
    /// per axis gives range errors of order σ/sin∠ESM relative, so at 500″ and the threshold the
    /// ranges would carry ~8 % errors; along the paper's NRHO 1 − c² stays above 0.85 (∠ESM ≥ 67°).
    pub const DEFAULT_THRESHOLD: f64 = 1e-3;

    /// Checked settings: threshold in [0, 1), residual bound positive.
    pub fn new(threshold: f64, max_residual: Option<f64>) -> Result<Self> {
        ensure(
            threshold.is_finite() && (0.0..1.0).contains(&threshold),
            || format!("threshold must lie in [0, 1) (it bounds 1 - c^2), got {threshold}"),
        )?;
        if let Some(m) = max_residual {
            ensure(m.is_finite() && m > 0.0, || {
                format!("max_residual must be positive and finite, got {m}")
            })?;
        }
        Ok(Self {
            threshold,
            max_residual,
        })
    }
}

impl Default for RangeSettings {
    fn default() -> Self {
        Self {
            threshold: Self::DEFAULT_THRESHOLD,
            max_residual: None,
        }
    }
}

/// The solver's output for one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeSample {
    /// Range to the Earth.
    pub r1: f64,
    /// Range to the Moon.
    pub r2: f64,
    /// 1 − c² = |ê₁ × ê₂|² of the measurement (NaN if hidden).
    pub one_minus_c2: f64,
    /// Closure residual ‖x̂ − (r₂ê₂ − r₁ê₁)‖ of the closed form (NaN if hidden).
    pub residual: f64,
    /// Both closed-form ranges are positive.
    pub positive: bool,
    /// What happened.
    pub status: RangeStatus,
}

/// The closed form on two directions (normalized here): (r₁, r₂, 1 − c², residual).
#[inline]
pub fn closed_form(e1: &Vector3<f64>, e2: &Vector3<f64>) -> (f64, f64, f64, f64) {
    let u1 = e1 / e1.norm();
    let u2 = e2 / e2.norm();
    let c = u1.dot(&u2);
    let s = u1.cross(&u2).norm_squared();
    let (alpha, beta) = (u1[0], u2[0]);
    let r1 = (c * beta - alpha) / s;
    let r2 = (beta - c * alpha) / s;
    let res = Vector3::new(
        1.0 - (r2 * u2[0] - r1 * u1[0]),
        -(r2 * u2[1] - r1 * u1[1]),
        -(r2 * u2[2] - r1 * u1[2]),
    );
    (r1, r2, s, res.norm())
}

/// One sample: `visible` says whether each body was seen; `fallback` is the fallback ρ.
#[inline]
pub fn solve_sample(
    y: &Vector6<f64>,
    settings: &RangeSettings,
    visible: (bool, bool),
    fallback: Option<(f64, f64)>,
) -> RangeSample {
    let (fb_r1, fb_r2) = fallback.unwrap_or((f64::NAN, f64::NAN));
    if !(visible.0 && visible.1) {
        return RangeSample {
            r1: fb_r1,
            r2: fb_r2,
            one_minus_c2: f64::NAN,
            residual: f64::NAN,
            positive: false,
            status: if fallback.is_some() {
                RangeStatus::Fallback
            } else {
                RangeStatus::Hidden
            },
        };
    }
    let e1 = y.fixed_rows::<3>(0).into_owned();
    let e2 = y.fixed_rows::<3>(3).into_owned();
    let (r1, r2, s, residual) = closed_form(&e1, &e2);
    let positive = r1 > 0.0 && r2 > 0.0;
    let problem = if s.is_nan() || s < settings.threshold {
        Some(RangeStatus::IllConditioned)
    } else if !positive {
        Some(RangeStatus::NonPositive)
    } else if settings
        .max_residual
        .is_some_and(|m| residual.is_nan() || residual > m)
    {
        Some(RangeStatus::Inconsistent)
    } else {
        None
    };
    match (problem, fallback) {
        (None, _) => RangeSample {
            r1,
            r2,
            one_minus_c2: s,
            residual,
            positive,
            status: RangeStatus::Ok,
        },
        (Some(_), Some((f1, f2))) => RangeSample {
            r1: f1,
            r2: f2,
            one_minus_c2: s,
            residual,
            positive,
            status: RangeStatus::Fallback,
        },
        (Some(st), None) => RangeSample {
            r1,
            r2,
            one_minus_c2: s,
            residual,
            positive,
            status: st,
        },
    }
}

/// Many samples, in parallel. `visible` and `fallback`, when given, have one entry per sample.
pub fn solve_batch(
    ym: &[Vector6<f64>],
    settings: &RangeSettings,
    visible: Option<&[(bool, bool)]>,
    fallback: Option<&[(f64, f64)]>,
) -> Result<Vec<RangeSample>> {
    check_measurements(ym, "y_m")?;
    if let Some(v) = visible {
        ensure(v.len() == ym.len(), || {
            format!("visible has {} rows for {} samples", v.len(), ym.len())
        })?;
    }
    if let Some(f) = fallback {
        ensure(f.len() == ym.len(), || {
            format!("fallback has {} rows for {} samples", f.len(), ym.len())
        })?;
        for (i, &(r1, r2)) in f.iter().enumerate() {
            super::check_rho(r1, r2).map_err(|e| super::at_index("fallback", i, e))?;
        }
    }
    Ok((0..ym.len())
        .into_par_iter()
        .map(|i| {
            let vis = visible.map_or((true, true), |v| v[i]);
            solve_sample(&ym[i], settings, vis, fallback.map(|f| f[i]))
        })
        .collect())
}

/// Output columns of [`solve_into`], one entry per sample (the fields of [`RangeSample`]).
#[derive(Debug)]
pub struct RangeColumns<'a> {
    /// r₁.
    pub r1: &'a mut [f64],
    /// r₂.
    pub r2: &'a mut [f64],
    /// 1 − c².
    pub one_minus_c2: &'a mut [f64],
    /// Closure residual.
    pub residual: &'a mut [f64],
    /// Both closed-form ranges positive.
    pub positive: &'a mut [bool],
    /// [`RangeStatus`] as its code.
    pub status: &'a mut [u8],
}

/// [`solve_batch`] on row-major buffers, as NumPy holds them: `ym` is (N, 6), `visible` (N, 2)
/// with non-zero for seen, `fallback` (N, 2) ranges. Writes the columns in place (no copies).
pub fn solve_into(
    ym: &[f64],
    settings: &RangeSettings,
    visible: Option<&[u8]>,
    fallback: Option<&[f64]>,
    out: RangeColumns<'_>,
) -> Result<()> {
    let n = ym.len() / 6;
    ensure(ym.len().is_multiple_of(6), || {
        format!(
            "y_m must be a row-major (N, 6) buffer, got length {}",
            ym.len()
        )
    })?;
    let lens = [
        out.r1.len(),
        out.r2.len(),
        out.one_minus_c2.len(),
        out.residual.len(),
    ];
    ensure(
        lens.iter().all(|&l| l == n) && out.positive.len() == n && out.status.len() == n,
        || format!("output columns must have {n} entries"),
    )?;
    let row = |i: usize| Vector6::from_row_slice(&ym[6 * i..6 * i + 6]);
    if let Some(i) = (0..n)
        .into_par_iter()
        .position_first(|i| check_measurement(&row(i)).is_err())
    {
        return check_measurement(&row(i)).map_err(|e| super::at_index("y_m", i, e));
    }
    if let Some(v) = visible {
        ensure(v.len() == 2 * n, || {
            format!("visible has {} rows for {n} samples", v.len() / 2)
        })?;
    }
    if let Some(f) = fallback {
        ensure(f.len() == 2 * n, || {
            format!("fallback has {} rows for {n} samples", f.len() / 2)
        })?;
        for i in 0..n {
            super::check_rho(f[2 * i], f[2 * i + 1])
                .map_err(|e| super::at_index("fallback", i, e))?;
        }
    }
    const CHUNK: usize = 4096;
    out.r1
        .par_chunks_mut(CHUNK)
        .zip(out.r2.par_chunks_mut(CHUNK))
        .zip(out.one_minus_c2.par_chunks_mut(CHUNK))
        .zip(out.residual.par_chunks_mut(CHUNK))
        .zip(out.positive.par_chunks_mut(CHUNK))
        .zip(out.status.par_chunks_mut(CHUNK))
        .enumerate()
        .try_for_each(|(k, (((((r1, r2), s), res), pos), st))| {
            crate::cancel::check()?;
            for j in 0..r1.len() {
                let i = k * CHUNK + j;
                let vis = visible.map_or((true, true), |v| (v[2 * i] != 0, v[2 * i + 1] != 0));
                let fb = fallback.map(|f| (f[2 * i], f[2 * i + 1]));
                let sample = solve_sample(&row(i), settings, vis, fb);
                r1[j] = sample.r1;
                r2[j] = sample.r2;
                s[j] = sample.one_minus_c2;
                res[j] = sample.residual;
                pos[j] = sample.positive;
                st[j] = sample.status as u8;
            }
            Ok(())
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::{Cr3bp, MU_EARTH_MOON};
    use crate::random::Rng;
    use crate::sensing::measurement;

    #[test]
    fn noise_free_round_trip() {
        let sys = Cr3bp::new(MU_EARTH_MOON).unwrap();
        let mut rng = Rng::new(9);
        let mut n = 0;
        while n < 2000 {
            let x = Vector6::from_fn(|i, _| {
                if i < 3 {
                    1.5 * (2.0 * rng.uniform() - 1.0)
                } else {
                    0.0
                }
            });
            let (r1, r2) = sys.ranges(&x);
            // Away from the Earth–Moon line: sin ∠ESM ≥ 0.1 (computed from the geometry).
            let p = x.fixed_rows::<3>(0).into_owned();
            let de = (sys.primary(crate::dynamics::Body::Earth) - p) / r1;
            let dm = (sys.primary(crate::dynamics::Body::Moon) - p) / r2;
            if de.cross(&dm).norm() < 0.1 {
                continue;
            }
            n += 1;
            let y = measurement(&sys, &x).unwrap();
            let s = solve_sample(&y, &RangeSettings::default(), (true, true), None);
            assert_eq!(s.status, RangeStatus::Ok);
            // Range errors ≈ a few ε · r / sin²∠ESM ≤ ~1e-13 · r here; 1e-12 · max(r, 1).
            let tol = 1e-12 * r1.max(1.0);
            assert!(
                (s.r1 - r1).abs() < tol && (s.r2 - r2).abs() < tol,
                "{x:?}: {s:?} vs {r1}, {r2}"
            );
            assert!(s.residual < 1e-12);
        }
    }

    #[test]
    fn results_do_not_depend_on_the_thread_count() {
        let sys = Cr3bp::new(MU_EARTH_MOON).unwrap();
        let mut rng = Rng::new(21);
        let xs: Vec<Vector6<f64>> = (0..20_000)
            .map(|_| {
                Vector6::from_fn(|i, _| {
                    if i < 3 {
                        1.5 * (2.0 * rng.uniform() - 1.0)
                    } else {
                        0.0
                    }
                })
            })
            .collect();
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let ym = crate::sensing::measurements(&sys, &xs).unwrap();
                solve_batch(&ym, &RangeSettings::default(), None, None).unwrap()
            })
        };
        let one = run(1);
        let four = run(4);
        assert!(one.iter().zip(&four).all(|(a, b)| {
            a.status == b.status
                && a.r1.to_bits() == b.r1.to_bits()
                && a.r2.to_bits() == b.r2.to_bits()
        }));
    }

    #[test]
    fn collinear_geometry_is_flagged_and_falls_back() {
        let sys = Cr3bp::new(MU_EARTH_MOON).unwrap();
        // Beyond the Moon, 1e-4 DU off the x-axis: 1 − c² ~ 1e-7.
        let x = Vector6::new(1.2, 1e-4, 0.0, 0.0, 0.0, 0.0);
        let y = measurement(&sys, &x).unwrap();
        let st = RangeSettings::new(1e-3, None).unwrap();
        let s = solve_sample(&y, &st, (true, true), None);
        assert_eq!(s.status, RangeStatus::IllConditioned);
        assert!(s.one_minus_c2 < 1e-6);
        let s = solve_sample(&y, &st, (true, true), Some((1.2, 0.2)));
        assert_eq!((s.status, s.r1, s.r2), (RangeStatus::Fallback, 1.2, 0.2));
        // The threshold is respected: a lower one accepts the same sample.
        let st = RangeSettings::new(1e-8, None).unwrap();
        assert_eq!(
            solve_sample(&y, &st, (true, true), None).status,
            RangeStatus::Ok
        );
        // Hidden: NaN without fallback, the fallback with it.
        let s = solve_sample(&y, &st, (false, true), None);
        assert!(s.status == RangeStatus::Hidden && s.r1.is_nan());
        // Reversed bearings (both negated) give negative ranges.
        let x = Vector6::new(0.5, 0.5, 0.1, 0.0, 0.0, 0.0);
        let y = measurement(&sys, &x).unwrap();
        let ys = Vector6::new(-y[0], -y[1], -y[2], -y[3], -y[4], -y[5]);
        let s = solve_sample(&ys, &RangeSettings::default(), (true, true), None);
        assert_eq!(s.status, RangeStatus::NonPositive);
        assert!(RangeSettings::new(1.0, None).is_err());
        // The row-major form agrees with the per-sample one.
        let ys = [y, ys, y];
        let flat: Vec<f64> = ys.iter().flat_map(|v| v.iter().copied()).collect();
        let (mut r1, mut r2, mut s, mut res) = ([0.0; 3], [0.0; 3], [0.0; 3], [0.0; 3]);
        let (mut pos, mut status) = ([false; 3], [0u8; 3]);
        let cols = RangeColumns {
            r1: &mut r1,
            r2: &mut r2,
            one_minus_c2: &mut s,
            residual: &mut res,
            positive: &mut pos,
            status: &mut status,
        };
        solve_into(
            &flat,
            &RangeSettings::default(),
            Some(&[1, 1, 1, 1, 0, 1]),
            None,
            cols,
        )
        .unwrap();
        for (i, y) in ys.iter().enumerate() {
            let vis = if i == 2 { (false, true) } else { (true, true) };
            let e = solve_sample(y, &RangeSettings::default(), vis, None);
            assert_eq!(status[i], e.status as u8);
            assert!(r1[i] == e.r1 || (r1[i].is_nan() && e.r1.is_nan()));
        }
        assert!(solve_batch(&[Vector6::zeros()], &RangeSettings::default(), None, None).is_err());
    }
}
