//! Visibility of the Earth and the Moon from the spacecraft: occultations, Sun exclusion and
//! outage windows. A sample with a body hidden carries no measurement of it. (The paper's
//! introduction names 8–14 hour occultations per orbit; trade studies need these gaps.)
//!
//! - **Occultation**: the Earth is hidden when the line of sight from the spacecraft to the
//!   Earth's centre passes within the Moon's radius of the Moon's centre with the Moon in front
//!   (between the spacecraft and the Earth); the Moon is hidden behind the Earth likewise. The
//!   criterion is the centre line, not the limb (a partly covered disc still gives a centroid).
//! - **Sun exclusion**: a body is not measured when its line of sight is within the exclusion
//!   angle ψ of the Sun direction. The Sun is taken in the Earth–Moon plane (the 5.1° tilt of the
//!   lunar orbit is neglected) and at infinity (its parallax across the cislunar region, ≤ 1/389
//!   rad = 0.15°, is neglected): ŝ(t) = (cos θ, sin θ, 0) with θ(t) = θ₀ − ω_s t. The frame turns
//!   with the Moon's mean motion (n = 1), the Sun direction inertially at n_sun, so relative to
//!   the frame it turns at −(n_moon − n_sun) = −(1 − n_sun/n_moon) in normalized units: one turn
//!   per synodic month (29.530589 d), ω_s = 2π T*/P_syn ≈ 0.92394 rad/TU with T* =
//!   √(L*³/GM) from L* = 384 400 km and GM = 403 503.2418 km³/s². (Evaluated as 1 − T* n_sun with
//!   a sidereal year this would give 0.92530: the CR3BP's n = 1/T* is not exactly the Moon's
//!   mean motion. The synodic month is used because it puts the Sun where it really is after a
//!   given number of days.) Phase θ₀ at t = 0: 0 puts the Sun along +x (beyond the Moon: new
//!   moon), π behind the Earth (full moon).
//! - **Outages**: user-given windows [t_start, t_end) with no measurement of either body.
//! - **Earth outages**: windows [t_start, t_end) with no measurement of the Earth only (an
//!   imposed Earth occultation, such as the 8–14 hour ones of the paper's introduction).
//! - **Dropped samples** (bit [`DROPPED`]): set by the truth simulation's random faults
//!   (`sensing::faults`), never by [`visibility_code`].
//!
//! Physical constants: Earth equatorial radius 6378.1366 km (IAU 2015 nominal), Moon mean radius
//! 1737.4 km (IAU/IAG), both normalized by L*.

use nalgebra::{Vector3, Vector6};
use rayon::prelude::*;

use crate::dynamics::{Body, Cr3bp};
use crate::error::{ensure, Result};

/// Earth–Moon distance L* (km).
pub const L_STAR_KM: f64 = 384_400.0;
/// GM of the Earth plus the Moon (km³/s²).
pub const GM_KM3_S2: f64 = 403_503.241_8;
/// Earth equatorial radius (km).
pub const EARTH_RADIUS_KM: f64 = 6378.1366;
/// Moon mean radius (km).
pub const MOON_RADIUS_KM: f64 = 1737.4;
/// Synodic month (days).
pub const SYNODIC_MONTH_DAYS: f64 = 29.530589;

/// Time unit T* = √(L*³/GM) in seconds.
pub fn time_unit_s() -> f64 {
    (L_STAR_KM.powi(3) / GM_KM3_S2).sqrt()
}

/// Rate ω_s at which the Sun direction turns (clockwise) in the synodic frame, rad per TU.
pub fn sun_rate() -> f64 {
    2.0 * std::f64::consts::PI * time_unit_s() / (SYNODIC_MONTH_DAYS * 86_400.0)
}

/// Bit of a visibility code: the Earth is behind the Moon.
pub const EARTH_OCCULTED: u8 = 1;
/// Bit: the Moon is behind the Earth.
pub const MOON_OCCULTED: u8 = 2;
/// Bit: the Earth's line of sight is inside the Sun-exclusion cone.
pub const EARTH_SUN: u8 = 4;
/// Bit: the Moon's line of sight is inside the Sun-exclusion cone.
pub const MOON_SUN: u8 = 8;
/// Bit: the sample lies in an outage window.
pub const OUTAGE: u8 = 16;
/// Bit: the sample lies in an Earth-outage window (the Earth only).
pub const EARTH_OUTAGE: u8 = 32;
/// Bit: the sample was dropped (a random fault of the truth; both bodies).
pub const DROPPED: u8 = 64;
/// Any reason for the Earth to be unmeasured.
pub const EARTH_HIDDEN: u8 = EARTH_OCCULTED | EARTH_SUN | OUTAGE | EARTH_OUTAGE | DROPPED;
/// Any reason for the Moon to be unmeasured.
pub const MOON_HIDDEN: u8 = MOON_OCCULTED | MOON_SUN | OUTAGE | DROPPED;

/// What hides what.
#[derive(Debug, Clone, PartialEq)]
pub struct VisibilitySettings {
    /// Earth radius (DU).
    pub earth_radius: f64,
    /// Moon radius (DU).
    pub moon_radius: f64,
    /// Sun-exclusion half-angle ψ (rad); `None`: no exclusion.
    pub sun_exclusion: Option<f64>,
    /// Sun direction angle θ₀ at t = 0 (rad from +x).
    pub sun_phase: f64,
    /// ω_s (rad/TU), the clockwise rate of the Sun direction.
    pub sun_rate: f64,
    /// Outage windows [start, end) in TU.
    pub outages: Vec<(f64, f64)>,
    /// Earth-outage windows [start, end) in TU (the Earth only).
    pub earth_outages: Vec<(f64, f64)>,
}

impl Default for VisibilitySettings {
    fn default() -> Self {
        Self {
            earth_radius: EARTH_RADIUS_KM / L_STAR_KM,
            moon_radius: MOON_RADIUS_KM / L_STAR_KM,
            sun_exclusion: None,
            sun_phase: 0.0,
            sun_rate: sun_rate(),
            outages: Vec::new(),
            earth_outages: Vec::new(),
        }
    }
}

impl VisibilitySettings {
    /// Checks the settings.
    pub fn validate(&self) -> Result<()> {
        for (name, r) in [
            ("earth_radius", self.earth_radius),
            ("moon_radius", self.moon_radius),
        ] {
            ensure(r.is_finite() && r >= 0.0, || {
                format!("{name} must be non-negative and finite, got {r}")
            })?;
        }
        if let Some(psi) = self.sun_exclusion {
            ensure(
                psi.is_finite() && psi > 0.0 && psi < std::f64::consts::PI,
                || {
                    format!(
                        "sun exclusion angle must lie in (0, 180) degrees, got {} deg",
                        psi.to_degrees()
                    )
                },
            )?;
        }
        ensure(self.sun_phase.is_finite(), || {
            format!("sun_phase must be finite, got {}", self.sun_phase)
        })?;
        ensure(self.sun_rate.is_finite(), || {
            format!("sun_rate must be finite, got {}", self.sun_rate)
        })?;
        for (name, windows) in [
            ("outages", &self.outages),
            ("earth_outages", &self.earth_outages),
        ] {
            for (i, &(a, b)) in windows.iter().enumerate() {
                ensure(a.is_finite() && b.is_finite() && a < b, || {
                    format!("{name}[{i}] must be a finite window with start < end, got ({a}, {b})")
                })?;
            }
        }
        Ok(())
    }

    /// The Sun direction at time t.
    #[inline]
    pub fn sun_direction(&self, t: f64) -> Vector3<f64> {
        let th = self.sun_phase - self.sun_rate * t;
        Vector3::new(th.cos(), th.sin(), 0.0)
    }
}

/// Whether `occulter` (centre `c`, radius `radius`) hides the target at `target` seen from `s`.
#[inline]
fn occults(s: &Vector3<f64>, target: &Vector3<f64>, c: &Vector3<f64>, radius: f64) -> bool {
    let d = target - s;
    let dist = d.norm();
    let u = d / dist;
    let m = c - s;
    let along = m.dot(&u);
    along > 0.0 && along < dist && (m - u * along).norm_squared() < radius * radius
}

/// The visibility code (bits above) of one state at time t. Unchecked.
#[inline]
pub fn visibility_code(sys: &Cr3bp, settings: &VisibilitySettings, t: f64, x: &Vector6<f64>) -> u8 {
    let geometry = Geometry {
        earth: sys.primary(Body::Earth),
        moon: sys.primary(Body::Moon),
        earth_radius: settings.earth_radius,
        moon_radius: settings.moon_radius,
        sun: None,
    };
    visibility_code_in(&geometry, settings, t, x)
}

/// Where the bodies are, how large, and (if not the scenario's own) the Sun's direction: the
/// CR3BP's for [`visibility_code`]; the ephemeris truth passes the real ones (in its pulsating
/// frame the radii shrink by the Earth–Moon distance, and the Sun comes from the ephemeris).
#[derive(Debug, Clone, Copy)]
pub struct Geometry {
    /// The Earth's centre.
    pub earth: Vector3<f64>,
    /// The Moon's centre.
    pub moon: Vector3<f64>,
    /// The Earth's radius (same unit).
    pub earth_radius: f64,
    /// The Moon's radius.
    pub moon_radius: f64,
    /// The Sun's unit direction, or `None` for [`VisibilitySettings::sun_direction`].
    pub sun: Option<Vector3<f64>>,
}

/// The visibility code of one state with the bodies of `geometry`. Unchecked.
#[inline]
pub fn visibility_code_in(
    geometry: &Geometry,
    settings: &VisibilitySettings,
    t: f64,
    x: &Vector6<f64>,
) -> u8 {
    let s = Vector3::new(x[0], x[1], x[2]);
    let earth = geometry.earth;
    let moon = geometry.moon;
    let mut code = 0u8;
    if occults(&s, &earth, &moon, geometry.moon_radius) {
        code |= EARTH_OCCULTED;
    }
    if occults(&s, &moon, &earth, geometry.earth_radius) {
        code |= MOON_OCCULTED;
    }
    if let Some(psi) = settings.sun_exclusion {
        let sun = geometry.sun.unwrap_or_else(|| settings.sun_direction(t));
        let cos_psi = psi.cos();
        if (earth - s).normalize().dot(&sun) > cos_psi {
            code |= EARTH_SUN;
        }
        if (moon - s).normalize().dot(&sun) > cos_psi {
            code |= MOON_SUN;
        }
    }
    if settings.outages.iter().any(|&(a, b)| t >= a && t < b) {
        code |= OUTAGE;
    }
    if settings.earth_outages.iter().any(|&(a, b)| t >= a && t < b) {
        code |= EARTH_OUTAGE;
    }
    code
}

/// Visibility codes of many (time, state) samples, in parallel. States must be finite and
/// outside both bodies.
pub fn visibility_batch(
    sys: &Cr3bp,
    settings: &VisibilitySettings,
    t: &[f64],
    xs: &[Vector6<f64>],
) -> Result<Vec<u8>> {
    settings.validate()?;
    ensure(t.len() == xs.len(), || {
        format!("t has {} samples and states {}", t.len(), xs.len())
    })?;
    for (i, (&ti, x)) in t.iter().zip(xs).enumerate() {
        ensure(ti.is_finite(), || {
            format!("t[{i}] must be finite, got {ti}")
        })?;
        sys.check_state(x)
            .map_err(|e| super::at_index("states", i, e))?;
        let (r1, r2) = sys.ranges(x);
        ensure(r1 > settings.earth_radius, || {
            format!("states[{i}] is inside the Earth (r1 = {r1})")
        })?;
        ensure(r2 > settings.moon_radius, || {
            format!("states[{i}] is inside the Moon (r2 = {r2})")
        })?;
    }
    Ok((0..xs.len())
        .into_par_iter()
        .map(|i| visibility_code(sys, settings, t[i], &xs[i]))
        .collect())
}

/// [`visibility_batch`] on a row-major (N, 6) state buffer, codes written into `out` (N).
pub fn visibility_into(
    sys: &Cr3bp,
    settings: &VisibilitySettings,
    t: &[f64],
    xs: &[f64],
    out: &mut [u8],
) -> Result<()> {
    settings.validate()?;
    let n = t.len();
    ensure(xs.len() == 6 * n && out.len() == n, || {
        format!(
            "t has {n} samples, states {} values (need 6 per sample)",
            xs.len()
        )
    })?;
    let row = |i: usize| Vector6::from_row_slice(&xs[6 * i..6 * i + 6]);
    let check = |i: usize| -> Result<()> {
        let x = row(i);
        ensure(t[i].is_finite(), || {
            format!("t[{i}] must be finite, got {}", t[i])
        })?;
        sys.check_state(&x)
            .map_err(|e| super::at_index("states", i, e))?;
        let (r1, r2) = sys.ranges(&x);
        ensure(r1 > settings.earth_radius, || {
            format!("states[{i}] is inside the Earth (r1 = {r1})")
        })?;
        ensure(r2 > settings.moon_radius, || {
            format!("states[{i}] is inside the Moon (r2 = {r2})")
        })
    };
    if let Some(i) = (0..n).into_par_iter().position_first(|i| check(i).is_err()) {
        return check(i);
    }
    out.par_iter_mut()
        .enumerate()
        .for_each(|(i, o)| *o = visibility_code(sys, settings, t[i], &row(i)));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::MU_EARTH_MOON;

    #[test]
    fn constants_match_the_shared_units() {
        assert!((time_unit_s() - 375_190.0).abs() < 5.0);
        assert!((sun_rate() - 0.92394).abs() < 1e-4, "{}", sun_rate());
    }

    #[test]
    fn behind_the_moon_and_behind_the_earth() {
        let sys = Cr3bp::new(MU_EARTH_MOON).unwrap();
        let st = VisibilitySettings::default();
        let mu = MU_EARTH_MOON;
        // On the far side of the Moon, 1000 km off the Earth–Moon line: Earth hidden.
        let x = Vector6::new(1.0 - mu + 0.02, 1000.0 / L_STAR_KM, 0.0, 0.0, 0.0, 0.0);
        assert_eq!(visibility_code(&sys, &st, 0.0, &x), EARTH_OCCULTED);
        // 3000 km off the line: the LOS passes ~2900 km from the Moon's centre, visible.
        let x = Vector6::new(1.0 - mu + 0.02, 3000.0 / L_STAR_KM, 0.0, 0.0, 0.0, 0.0);
        assert_eq!(visibility_code(&sys, &st, 0.0, &x), 0);
        // Between the bodies: nothing hidden.
        let x = Vector6::new(0.5, 0.0, 0.001, 0.0, 0.0, 0.0);
        assert_eq!(visibility_code(&sys, &st, 0.0, &x), 0);
        // Beyond the Earth: the Moon hidden.
        let x = Vector6::new(-mu - 0.1, 0.0, 0.005, 0.0, 0.0, 0.0);
        assert_eq!(visibility_code(&sys, &st, 0.0, &x), MOON_OCCULTED);
    }

    #[test]
    fn sun_cone_turns_with_the_synodic_rate() {
        let sys = Cr3bp::new(MU_EARTH_MOON).unwrap();
        let mut st = VisibilitySettings {
            sun_exclusion: Some(20f64.to_radians()),
            ..Default::default()
        };
        // Between the bodies, the Moon along +x: with the Sun at phase 0 (+x) the Moon is in
        // the cone, the Earth (along −x) is not.
        let x = Vector6::new(0.5, 0.0, 0.05, 0.0, 0.0, 0.0);
        assert_eq!(visibility_code(&sys, &st, 0.0, &x), MOON_SUN);
        // Half a synodic month later the Sun is along −x.
        let t_half = std::f64::consts::PI / st.sun_rate;
        assert_eq!(visibility_code(&sys, &st, t_half, &x), EARTH_SUN);
        st.outages = vec![(1.0, 2.0)];
        assert_eq!(visibility_code(&sys, &st, 1.5, &x) & OUTAGE, OUTAGE);
        assert_eq!(visibility_code(&sys, &st, 2.0, &x) & OUTAGE, 0);
        // The row-major batch form gives the same codes; a state inside the Moon is an error.
        let ts = [0.0, t_half, 1.5];
        let flat = x.as_slice().repeat(3);
        let mut out = [0u8; 3];
        visibility_into(&sys, &st, &ts, &flat, &mut out).unwrap();
        for (k, &t) in ts.iter().enumerate() {
            assert_eq!(out[k], visibility_code(&sys, &st, t, &x));
        }
        let inside = [1.0 - MU_EARTH_MOON + 1e-3, 0.0, 0.0, 0.0, 0.0, 0.0];
        let err = visibility_into(&sys, &st, &[0.0], &inside, &mut out[..1]).unwrap_err();
        assert!(err.to_string().contains("inside the Moon"), "{err}");
        st.earth_outages = vec![(1.0, 2.0)];
        assert_eq!(
            visibility_code(&sys, &st, 1.5, &x) & EARTH_OUTAGE,
            EARTH_OUTAGE
        );
        assert_eq!(visibility_code(&sys, &st, 2.0, &x) & EARTH_OUTAGE, 0);
        assert_eq!(EARTH_OUTAGE & MOON_HIDDEN, 0);
        st.earth_outages = vec![(2.0, 1.0)];
        let err = st.validate().unwrap_err();
        assert!(err.to_string().contains("earth_outages[0]"), "{err}");
        st.earth_outages.clear();
        st.outages = vec![(2.0, 1.0)];
        assert!(st.validate().is_err());
    }
}
