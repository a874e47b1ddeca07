//! Bearing-only sensing: what the optical sensor sees and what can be recovered from it.
//!
//! - here: the line-of-sight unit vectors from the spacecraft to the Earth and the Moon (paper
//!   eq. `unit_vectors`), the 6-vector y_m = (ê₁, ê₂), and the same measurement in the paper's
//!   linear-in-state form y = C_y(ρ) x + d(ρ) with ρ = (r₁, r₂) (eq. `sensor`);
//! - [`noise`]: the range-weighted noise models (eqs. `noise_model`, `sensor-noises`), applied
//!   additively (the paper) or as a rotation in the tangent plane, white or Gauss–Markov;
//! - [`range`]: the closed-form range solver (eq. `range-formula`) with its diagnostics;
//! - [`visibility`]: occultations, Sun exclusion and outage windows;
//! - [`faults`]: the truth's measurement faults (LOS bias, Student-t noise, dropped samples).
//!
//! Batch functions validate every sample first (sequentially, so the first bad index is the
//! one reported) and then compute in parallel with rayon; each sample is independent, so the
//! results do not depend on the thread count. Per-sample work uses nalgebra's static types only.
//! Each batch function has a `*_into` twin on row-major `&[f64]` buffers (NumPy's layout) that
//! writes into a caller-owned output: the bindings use those to avoid intermediate copies.

pub mod faults;
pub mod noise;
pub mod range;
pub mod visibility;

use nalgebra::{Matrix6, Vector3, Vector6};
use rayon::prelude::*;

use crate::dynamics::Cr3bp;
use crate::error::{ensure, CoreError, Result};

/// Prefixes an error with the index of the sample it came from.
pub(crate) fn at_index(what: &str, i: usize, e: CoreError) -> CoreError {
    match e {
        CoreError::InvalidInput(m) => CoreError::InvalidInput(format!("{what}[{i}]: {m}")),
        CoreError::Singularity { body, distance } => CoreError::InvalidInput(format!(
            "{what}[{i}]: state is at the centre of the {body} (distance {distance:e}); the line of sight is undefined"
        )),
        other => other,
    }
}

/// Checks the sample arrays an estimator runs over: at least one sample, one measurement and
/// one visibility pair per time, finite times that increase strictly. (Measurement values are
/// each estimator's own policy.)
pub fn check_samples(t: &[f64], ys: &[Vector6<f64>], visible: &[(bool, bool)]) -> Result<()> {
    let n = t.len();
    ensure(n > 0, || "need at least one sample".to_string())?;
    ensure(ys.len() == n && visible.len() == n, || {
        format!(
            "need one measurement and visibility per time, got {n}, {} and {}",
            ys.len(),
            visible.len()
        )
    })?;
    ensure(t.iter().all(|v| v.is_finite()), || {
        "times must be finite".to_string()
    })?;
    for k in 1..n {
        ensure(t[k] > t[k - 1], || {
            format!("times must increase, t[{k}] = {} after {}", t[k], t[k - 1])
        })?;
    }
    Ok(())
}

/// Line-of-sight unit vectors (ê₁ to the Earth, ê₂ to the Moon) at a state, paper eq.
/// `unit_vectors`: ê₁ = −r₁/r₁, ê₂ = −r₂/r₂ with r_k the vector from the body to the spacecraft.
/// Unchecked: at a primary's centre the result is not finite (see [`Cr3bp::check_state`]).
#[inline]
pub fn line_of_sight_unchecked(sys: &Cr3bp, x: &Vector6<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let mu = sys.mu();
    let (r1, r2) = sys.ranges(x);
    let e1 = Vector3::new(-(x[0] + mu) / r1, -x[1] / r1, -x[2] / r1);
    let e2 = Vector3::new(-(x[0] - 1.0 + mu) / r2, -x[1] / r2, -x[2] / r2);
    (e1, e2)
}

/// Checked line-of-sight unit vectors: the state must be finite and away from both centres.
pub fn line_of_sight(sys: &Cr3bp, x: &Vector6<f64>) -> Result<(Vector3<f64>, Vector3<f64>)> {
    sys.check_state(x)?;
    Ok(line_of_sight_unchecked(sys, x))
}

/// The measurement y_m = (ê₁, ê₂) as a 6-vector (eq. `sensor` without noise).
#[inline]
pub fn measurement_unchecked(sys: &Cr3bp, x: &Vector6<f64>) -> Vector6<f64> {
    let (e1, e2) = line_of_sight_unchecked(sys, x);
    Vector6::new(e1[0], e1[1], e1[2], e2[0], e2[1], e2[2])
}

/// The bodies a sample measures: flagged visible *and* with three finite components.
///
/// One policy for every estimator (EKF, UKF, H∞ observer): a non-finite measurement on a body
/// flagged visible is a missing measurement of that body, exactly as if it were hidden (the
/// convention of state-space tools where NaN marks a missing observation). The Python
/// estimators count such samples in ``info["nonfinite"]``.
#[inline]
pub fn measured_bodies(y: &Vector6<f64>, visible: (bool, bool)) -> (bool, bool) {
    let fin = |a: usize| (a..a + 3).all(|i| y[i].is_finite());
    (visible.0 && fin(0), visible.1 && fin(3))
}

/// Largest magnitude of a measured component: 10³. A measurement is a unit vector plus bearing
/// noise, so a component of 10³ (or the 1e300 a corrupted record can hold, which overflowed
/// the filters' innovation products) carries no bearing; NaN marks a missing one instead
/// ([`measured_bodies`]).
pub const MAX_MEASUREMENT_COMPONENT: f64 = 1e3;

/// Refuses a run whose measured bodies (visible, finite) have a component above
/// [`MAX_MEASUREMENT_COMPONENT`] in magnitude, naming the first such sample.
pub fn check_measurements(ys: &[Vector6<f64>], visible: &[(bool, bool)]) -> Result<()> {
    for (k, (y, &vis)) in ys.iter().zip(visible).enumerate() {
        let (e, m) = measured_bodies(y, vis);
        for (used, range, body) in [(e, 0..3, "Earth"), (m, 3..6, "Moon")] {
            let bad = used
                && range
                    .clone()
                    .any(|i| y[i].abs() > MAX_MEASUREMENT_COMPONENT);
            ensure(!bad, || {
                format!(
                    "measurement {k} ({body}) has a component above \
                     {MAX_MEASUREMENT_COMPONENT:e} in magnitude: {:?}; a bearing is a unit \
                     vector (mark a missing one NaN)",
                    &y.as_slice()[range.clone()]
                )
            })?;
        }
    }
    Ok(())
}

/// Checked measurement y_m of one state.
pub fn measurement(sys: &Cr3bp, x: &Vector6<f64>) -> Result<Vector6<f64>> {
    sys.check_state(x)?;
    Ok(measurement_unchecked(sys, x))
}

/// The analytic Jacobian ∂h/∂x of the LOS measurement: ∂ê_k/∂r = (u_k u_kᵀ − I)/|r_k|.
pub fn measurement_jacobian(sys: &Cr3bp, x: &Vector6<f64>) -> Matrix6<f64> {
    let mu = sys.mu();
    let mut h = Matrix6::zeros();
    for (k, xp) in [-mu, 1.0 - mu].into_iter().enumerate() {
        let r = nalgebra::Vector3::new(x[0] - xp, x[1], x[2]);
        let n = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
        let u = r / n;
        for i in 0..3 {
            for j in 0..3 {
                let d = if i == j { 1.0 } else { 0.0 };
                h[(3 * k + i, j)] = (u[i] * u[j] - d) / n;
            }
        }
    }
    h
}

/// Checks that a range pair ρ = (r₁, r₂) is finite and positive.
pub fn check_rho(r1: f64, r2: f64) -> Result<()> {
    ensure(r1.is_finite() && r1 > 0.0, || {
        format!("r1 must be positive and finite, got {r1}")
    })?;
    ensure(r2.is_finite() && r2 > 0.0, || {
        format!("r2 must be positive and finite, got {r2}")
    })?;
    ensure(
        (MIN_RANGE..=MAX_RANGE).contains(&r1) && (MIN_RANGE..=MAX_RANGE).contains(&r2),
        || {
            format!(
                "ranges must lie in [{MIN_RANGE:e}, {MAX_RANGE:e}] DU, where 1/r and μ/r are \
                 finite, got ({r1:e}, {r2:e})"
            )
        },
    )
}

/// Smallest range accepted as an input (DU): below it 1/r and μ/r overflow.
pub const MIN_RANGE: f64 = 1e-150;
/// Largest range accepted as an input (DU).
pub const MAX_RANGE: f64 = 1e150;

/// The paper's linear-in-state measurement form (eq. `sensor`): y = C_y(ρ) x + d(ρ) with
/// C_y(ρ) = −[I₃/r₁ 0; I₃/r₂ 0] and d(ρ) = (−μ/r₁, 0, 0, (1−μ)/r₂, 0, 0).
pub fn linear_form(sys: &Cr3bp, r1: f64, r2: f64) -> Result<(Matrix6<f64>, Vector6<f64>)> {
    check_rho(r1, r2)?;
    Ok(linear_form_unchecked(sys, r1, r2))
}

/// [`linear_form`] without the range check.
#[inline]
pub fn linear_form_unchecked(sys: &Cr3bp, r1: f64, r2: f64) -> (Matrix6<f64>, Vector6<f64>) {
    let mu = sys.mu();
    let mut c = Matrix6::zeros();
    for i in 0..3 {
        c[(i, i)] = -1.0 / r1;
        c[(i + 3, i)] = -1.0 / r2;
    }
    let d = Vector6::new(-mu / r1, 0.0, 0.0, (1.0 - mu) / r2, 0.0, 0.0);
    (c, d)
}

/// Validates a batch of states (finite, off the primaries' centres), in parallel; the first
/// bad one (lowest index, whatever the thread count) is named.
pub fn check_states(sys: &Cr3bp, xs: &[Vector6<f64>], what: &str) -> Result<()> {
    match xs
        .par_iter()
        .position_first(|x| sys.check_state(x).is_err())
    {
        None => Ok(()),
        Some(i) => sys.check_state(&xs[i]).map_err(|e| at_index(what, i, e)),
    }
}

/// Measurements y_m of many states, in parallel.
pub fn measurements(sys: &Cr3bp, xs: &[Vector6<f64>]) -> Result<Vec<Vector6<f64>>> {
    check_states(sys, xs, "states")?;
    Ok(xs
        .par_iter()
        .map(|x| measurement_unchecked(sys, x))
        .collect())
}

/// Ranges ρ = (r₁, r₂) of many states, in parallel.
pub fn ranges(sys: &Cr3bp, xs: &[Vector6<f64>]) -> Result<Vec<(f64, f64)>> {
    check_states(sys, xs, "states")?;
    Ok(xs.par_iter().map(|x| sys.ranges(x)).collect())
}

/// Measurements of states held row-major as NumPy holds an (N, 6) array, written row-major
/// into `out` (same length). The bindings use this form: it reads and writes the arrays in
/// place, with no intermediate copies (at 10⁶ samples the copies cost more than the numerics).
pub fn measurements_into(sys: &Cr3bp, xs: &[f64], out: &mut [f64]) -> Result<()> {
    ensure(xs.len().is_multiple_of(6) && out.len() == xs.len(), || {
        format!(
            "row-major (N, 6) buffers expected, got lengths {} and {}",
            xs.len(),
            out.len()
        )
    })?;
    check_rows(sys, xs, "states")?;
    out.par_chunks_exact_mut(6)
        .zip(xs.par_chunks_exact(6))
        .for_each(|(o, x)| {
            o.copy_from_slice(measurement_unchecked(sys, &Vector6::from_row_slice(x)).as_slice());
        });
    Ok(())
}

/// Ranges (r₁, r₂) of row-major (N, 6) states into a row-major (N, 2) buffer.
pub fn ranges_into(sys: &Cr3bp, xs: &[f64], out: &mut [f64]) -> Result<()> {
    ensure(
        xs.len().is_multiple_of(6) && out.len() * 3 == xs.len(),
        || {
            format!(
                "row-major (N, 6) and (N, 2) buffers expected, got lengths {} and {}",
                xs.len(),
                out.len()
            )
        },
    )?;
    check_rows(sys, xs, "states")?;
    out.par_chunks_exact_mut(2)
        .zip(xs.par_chunks_exact(6))
        .for_each(|(o, x)| {
            let (r1, r2) = sys.ranges(&Vector6::from_row_slice(x));
            o[0] = r1;
            o[1] = r2;
        });
    Ok(())
}

/// Validates row-major states in parallel; the first bad row (lowest index) is named.
fn check_rows(sys: &Cr3bp, xs: &[f64], what: &str) -> Result<()> {
    let check = |x: &[f64]| sys.check_state(&Vector6::from_row_slice(x));
    match xs.par_chunks_exact(6).position_first(|x| check(x).is_err()) {
        None => Ok(()),
        Some(i) => check(&xs[6 * i..6 * i + 6]).map_err(|e| at_index(what, i, e)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::MU_EARTH_MOON;
    use crate::random::Rng;

    fn random_state(rng: &mut Rng) -> Vector6<f64> {
        Vector6::from_fn(|i, _| {
            if i < 3 {
                1.5 * (2.0 * rng.uniform() - 1.0)
            } else {
                rng.normal()
            }
        })
    }

    #[test]
    fn two_measurement_forms_agree() {
        let sys = Cr3bp::new(MU_EARTH_MOON).unwrap();
        let mut rng = Rng::new(3);
        for _ in 0..1000 {
            let x = random_state(&mut rng);
            let y = measurement(&sys, &x).unwrap();
            let (r1, r2) = sys.ranges(&x);
            let (c, d) = linear_form(&sys, r1, r2).unwrap();
            let y2 = c * x + d;
            // Both forms are a few roundings of the same quotients: |y| ≤ 1, so 1e-14 is
            // about 45 ulp of margin.
            assert!((y - y2).amax() < 1e-14, "{y:?} vs {y2:?}");
            assert!((y.fixed_rows::<3>(0).norm() - 1.0).abs() < 1e-15);
            assert!((y.fixed_rows::<3>(3).norm() - 1.0).abs() < 1e-15);
            // The row-major batch form gives the same numbers bit for bit.
            let mut out = [0.0; 6];
            measurements_into(&sys, x.as_slice(), &mut out).unwrap();
            assert_eq!(&out[..], y.as_slice());
            let mut rho = [0.0; 2];
            ranges_into(&sys, x.as_slice(), &mut rho).unwrap();
            assert_eq!((rho[0], rho[1]), (r1, r2));
        }
    }

    #[test]
    fn lines_of_sight_point_at_the_bodies() {
        let sys = Cr3bp::new(MU_EARTH_MOON).unwrap();
        let x = Vector6::new(0.5, 0.3, -0.2, 0.0, 0.0, 0.0);
        let (e1, e2) = line_of_sight(&sys, &x).unwrap();
        let s = x.fixed_rows::<3>(0).into_owned();
        let (r1, r2) = sys.ranges(&x);
        let earth = sys.primary(crate::dynamics::Body::Earth);
        let moon = sys.primary(crate::dynamics::Body::Moon);
        assert!((s + e1 * r1 - earth).norm() < 1e-15);
        assert!((s + e2 * r2 - moon).norm() < 1e-15);
    }

    #[test]
    fn bad_input_is_an_error() {
        let sys = Cr3bp::new(MU_EARTH_MOON).unwrap();
        assert!(linear_form(&sys, -1.0, 0.1).is_err());
        assert!(linear_form(&sys, 1.0, f64::NAN).is_err());
        let at_moon = Vector6::new(1.0 - MU_EARTH_MOON, 0.0, 0.0, 0.0, 0.0, 0.0);
        let err = measurements(&sys, &[Vector6::repeat(0.1), at_moon]).unwrap_err();
        assert!(err.to_string().contains("states[1]"), "{err}");
        let nan = Vector6::repeat(f64::NAN);
        assert!(measurement(&sys, &nan).is_err());
        let mut out = [0.0; 12];
        let mut flat = [0.1; 12];
        flat[6..].copy_from_slice(at_moon.as_slice());
        let err = measurements_into(&sys, &flat, &mut out).unwrap_err();
        assert!(err.to_string().contains("states[1]"), "{err}");
        assert!(measurements_into(&sys, &flat[..7], &mut out[..7]).is_err());
    }
}
