//! Truth dynamics beyond the filters' CR3BP: the bicircular restricted four-body problem and
//! unmodeled accelerations. The filters keep the CR3BP of [`crate::dynamics`]; only the truth
//! simulation ([`crate::simulation`]) flies these, so a study measures model mismatch.
//!
//! **Bicircular restricted four-body problem (BCR4BP)** in the Earth–Moon synodic frame
//! (Simó, Gómez, Jorba & Masdemont 1995, "The bicircular model near the triangular libration
//! points of the RTBP"; Boudad, Howell & Davis 2020, "Dynamics of synodic resonant near
//! rectilinear halo orbits in the bicircular four-body problem", Adv. Space Res. 66):
//! the Earth and the Moon move as in the CR3BP, and the Sun, of mass m_s (Earth–Moon masses),
//! moves on a circle of radius a_s (DU) about the Earth–Moon barycentre, at
//! r_s(t) = a_s (cos θ_s, sin θ_s, 0). The equations of motion are the CR3BP's plus the Sun's
//! direct attraction minus its attraction on the barycentre (the frame's origin):
//!
//! ```text
//! r̈ + 2 ẑ × ṙ = ∇U_CR3BP(r) − m_s (r − r_s)/|r − r_s|³ − m_s r_s / a_s³,
//! ```
//!
//! the gradient of Υ = U_CR3BP + m_s/|r − r_s| − m_s (x cos θ_s + y sin θ_s)/a_s² (Boudad et
//! al.'s pseudo-potential). Constants: m_s = 328 900.54 and a_s = 388.811 14, the standard
//! values of the bicircular literature (Simó et al. 1995; Andreu 1998, "The quasi-bicircular
//! problem", thesis, Univ. Barcelona; Boudad et al. 2020; Rosales, Jorba & Jorba-Cuscó
//! 2021, Table 1): m_s is the Sun's mass over the Earth's plus the Moon's, a_s about 1 AU
//! over the Earth–Moon distance (149.6e6 km / 384 400 km = 389.2; the published value is
//! 0.09 % smaller, a change of the Sun's tidal term m_s/a_s³ by 0.3 %).
//!
//! **The Sun's angle** θ_s(t) is the one Sun of the scenario: the same direction as the Sun
//! exclusion of [`crate::sensing::visibility`] (`VisibilitySettings::sun_direction`),
//! θ_s(t) = θ₀ − ω t with ω the synodic-month rate (≈ 0.92394 rad/TU) and θ₀ the scenario's
//! `sun_phase`; so Boudad et al.'s ω_s is −ω. Their ω_s = −0.925 195 985 520 347 is Kepler's
//! third law for m_s and a_s (ω_s = √((1 + m_s)/a_s³) − 1, [`KEPLER_SUN_RATE`]); the rate used
//! here puts the Sun where it really is after a given number of days (see the visibility
//! module). They differ by 0.14 %, a Sun angle of 0.2° after 3 TU (13 days), small beside what
//! the bicircular model itself neglects (the 5.1° tilt of the lunar orbit, both
//! eccentricities).
//!
//! **Unmodeled accelerations** ([`Unmodeled`], levels in DU/TU²):
//! - `Constant`: a fixed vector in the synodic frame (a thruster leak or outgassing that the
//!   attitude keeps fixed relative to the Earth–Moon line);
//! - `Srp`: a constant magnitude along the Sun-to-spacecraft direction −ŝ(t), ŝ the Sun
//!   direction of the visibility module (the Sun at infinity: its parallax across the cislunar
//!   region, ≤ 1/389 rad, and the ±0.26 % change of the flux with distance are neglected, and
//!   there is no eclipse model: a cannonball solar-radiation pressure).

use nalgebra::{Vector3, Vector6};

use crate::dynamics::Cr3bp;
use crate::error::{ensure, Result};
use crate::ode::OdeSystem;
use crate::sensing::visibility::VisibilitySettings;

/// Sun mass in Earth–Moon masses (module notes for the sources).
pub const SUN_MASS: f64 = 328_900.54;
/// Radius of the Sun's circle about the Earth–Moon barycentre, DU (same source).
pub const SUN_DISTANCE: f64 = 388.811_14;
/// The Sun's synodic angular rate ω_s of Boudad et al. (rad/TU, negative: clockwise), which is
/// Kepler's third law for [`SUN_MASS`] and [`SUN_DISTANCE`]. Documented for comparison; the
/// truth uses the scenario's Sun rate (module notes).
pub const KEPLER_SUN_RATE: f64 = -0.925_195_985_520_347;

/// The Sun of the bicircular problem: its mass and the radius of its circle. Its angle comes
/// from the scenario's Sun direction (module notes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bicircular {
    /// m_s, Earth–Moon masses (may be 0: then the model is the CR3BP).
    pub sun_mass: f64,
    /// a_s, DU.
    pub sun_distance: f64,
}

impl Default for Bicircular {
    /// The published constants ([`SUN_MASS`], [`SUN_DISTANCE`]).
    fn default() -> Self {
        Self {
            sun_mass: SUN_MASS,
            sun_distance: SUN_DISTANCE,
        }
    }
}

impl Bicircular {
    /// Checks the constants: m_s ≥ 0, a_s > 2 DU (outside the Earth–Moon system), finite.
    pub fn validate(&self) -> Result<()> {
        ensure(self.sun_mass.is_finite() && self.sun_mass >= 0.0, || {
            format!("sun mass must be finite and >= 0, got {}", self.sun_mass)
        })?;
        ensure(
            self.sun_distance.is_finite() && self.sun_distance > 2.0,
            || {
                format!(
                    "sun distance must be finite and > 2 DU, got {}",
                    self.sun_distance
                )
            },
        )
    }

    /// The Sun's acceleration on the spacecraft at position `r` relative to the frame (the
    /// BCR4BP terms of the module notes), with the Sun's unit direction `s_hat`.
    #[inline]
    pub fn acceleration(&self, r: &Vector3<f64>, s_hat: &Vector3<f64>) -> Vector3<f64> {
        let rs = s_hat * self.sun_distance;
        let d = r - rs;
        let d3 = d.norm_squared() * d.norm();
        -(d * (self.sun_mass / d3)) - rs * (self.sun_mass / self.sun_distance.powi(3))
    }

    /// The Sun's part of the pseudo-potential Υ: m_s/|r − r_s| − m_s (r · r_s)/a_s³.
    pub fn potential(&self, r: &Vector3<f64>, s_hat: &Vector3<f64>) -> f64 {
        let rs = s_hat * self.sun_distance;
        self.sun_mass / (r - rs).norm() - self.sun_mass * r.dot(&rs) / self.sun_distance.powi(3)
    }
}

/// An acceleration the filters do not model (DU/TU²).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Unmodeled {
    /// None.
    #[default]
    None,
    /// A fixed vector in the synodic frame.
    Constant(Vector3<f64>),
    /// Cannonball solar-radiation pressure: this magnitude along −ŝ(t) (module notes).
    Srp(f64),
}

impl Unmodeled {
    fn validate(&self) -> Result<()> {
        match *self {
            Unmodeled::None => Ok(()),
            Unmodeled::Constant(a) => ensure(a.iter().all(|v| v.is_finite()), || {
                format!(
                    "unmodeled acceleration must be finite, got {:?}",
                    a.as_slice()
                )
            }),
            Unmodeled::Srp(a) => ensure(a.is_finite() && a >= 0.0, || {
                format!("solar-radiation-pressure acceleration must be finite and >= 0, got {a}")
            }),
        }
    }
}

/// The truth's dynamics: the CR3BP or the BCR4BP, and an unmodeled acceleration.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TruthModel {
    /// The Sun's gravity (the BCR4BP), or `None` for the CR3BP.
    pub sun: Option<Bicircular>,
    /// The unmodeled acceleration.
    pub unmodeled: Unmodeled,
}

/// The truth's dynamics by name: the CR3BP alone or with the Sun.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TruthKind {
    /// The CR3BP.
    Cr3bp,
    /// The bicircular four-body model ([`Bicircular::default`]).
    Bicircular,
    /// The ephemeris ([`crate::ephemeris::truth`]): set up by the scenario, with its epoch and
    /// kernel; as a [`TruthModel`] it adds nothing to the CR3BP.
    Ephemeris,
}

impl crate::options::Choice for TruthKind {
    const CHOICES: &'static [(&'static str, Self)] = &[
        ("cr3bp", TruthKind::Cr3bp),
        ("bicircular", TruthKind::Bicircular),
        ("ephemeris", TruthKind::Ephemeris),
    ];
}

/// The unmodeled acceleration by name, its level apart ([`TruthModel::new`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UnmodeledKind {
    /// A fixed vector in the synodic frame.
    Constant,
    /// Cannonball solar-radiation pressure.
    Srp,
}

impl crate::options::Choice for UnmodeledKind {
    const CHOICES: &'static [(&'static str, Self)] = &[
        ("constant", UnmodeledKind::Constant),
        ("srp", UnmodeledKind::Srp),
    ];
}

impl TruthModel {
    /// The truth model of a scenario: `kind`, and an unmodeled acceleration of magnitude
    /// `level` (DU/TU²), along `direction` (any non-zero length) when constant. A zero level
    /// is no acceleration at all (the nominal path, bit for bit), whatever the kind.
    pub fn new(
        kind: TruthKind,
        unmodeled: UnmodeledKind,
        level: f64,
        direction: Vector3<f64>,
    ) -> Result<Self> {
        let sun = match kind {
            TruthKind::Cr3bp | TruthKind::Ephemeris => None,
            TruthKind::Bicircular => Some(Bicircular::default()),
        };
        ensure(level.is_finite() && level >= 0.0, || {
            format!("unmodeled_level must be finite and >= 0, got {level}")
        })?;
        let unmodeled = match unmodeled {
            UnmodeledKind::Constant => {
                let n = direction.norm();
                ensure(n.is_finite() && n > 0.0, || {
                    format!(
                        "unmodeled_direction must be finite and non-zero, got {:?}",
                        (direction.x, direction.y, direction.z)
                    )
                })?;
                Unmodeled::Constant(direction * (level / n))
            }
            UnmodeledKind::Srp => Unmodeled::Srp(level),
        };
        let unmodeled = if level == 0.0 {
            Unmodeled::None
        } else {
            unmodeled
        };
        Ok(TruthModel { sun, unmodeled })
    }

    /// Checks the model.
    pub fn validate(&self) -> Result<()> {
        if let Some(b) = &self.sun {
            b.validate()?;
        }
        self.unmodeled.validate()
    }

    /// Whether the model is the filters' CR3BP (no Sun, nothing unmodeled).
    pub fn is_cr3bp(&self) -> bool {
        self.sun.is_none() && self.unmodeled == Unmodeled::None
    }
}

/// The truth's vector field on one sample interval: [`TruthModel`] with the Sun of `clock`
/// and the process disturbance `held` (constant over the interval, paper eq. `lft_system`).
#[derive(Debug, Clone, Copy)]
pub struct TruthDynamics<'a> {
    /// The Earth–Moon CR3BP.
    pub sys: &'a Cr3bp,
    /// Sun's gravity and unmodeled acceleration.
    pub model: &'a TruthModel,
    /// Where the Sun is (its phase and rate).
    pub clock: &'a VisibilitySettings,
    /// The held disturbance added to (ẍ, ÿ, z̈).
    pub held: Vector3<f64>,
}

impl TruthDynamics<'_> {
    /// The acceleration beyond the CR3BP and the held disturbance at time t and position r.
    #[inline]
    pub fn extra_acceleration(&self, t: f64, r: &Vector3<f64>) -> Vector3<f64> {
        let mut a = Vector3::zeros();
        let needs_sun =
            self.model.sun.is_some() || matches!(self.model.unmodeled, Unmodeled::Srp(_));
        let s_hat = if needs_sun {
            self.clock.sun_direction(t)
        } else {
            Vector3::zeros()
        };
        if let Some(b) = &self.model.sun {
            a += b.acceleration(r, &s_hat);
        }
        match self.model.unmodeled {
            Unmodeled::None => {}
            Unmodeled::Constant(c) => a += c,
            Unmodeled::Srp(m) => a -= s_hat * m,
        }
        a
    }
}

impl OdeSystem<6> for TruthDynamics<'_> {
    #[inline]
    fn rhs(&self, t: f64, y: &Vector6<f64>) -> Vector6<f64> {
        let mut f = self.sys.eom(y);
        // The nominal case adds exactly what `simulation::Forced` adds, in the same order, so
        // the CR3BP truth is bit-identical to it.
        if !self.model.is_cr3bp() {
            let a = self.extra_acceleration(t, &Vector3::new(y[0], y[1], y[2]));
            f[3] += a[0];
            f[4] += a[1];
            f[5] += a[2];
        }
        f[3] += self.held[0];
        f[4] += self.held[1];
        f[5] += self.held[2];
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::MU_EARTH_MOON;
    use crate::integration::{solve_dop853, Tolerances};

    fn paper_state() -> Vector6<f64> {
        Vector6::new(1.02950089, 0.0, -0.18680810, 0.0, -0.11898000, 0.0)
    }

    #[test]
    fn published_rate_is_keplers_law_for_the_published_constants() {
        // ω_s = √((1 + m_s)/a_s³) − 1; the constants are rounded to 8 digits, so 1e-9.
        let w = ((1.0 + SUN_MASS) / SUN_DISTANCE.powi(3)).sqrt() - 1.0;
        assert!((w - KEPLER_SUN_RATE).abs() < 1e-9, "{w}");
        // The scenario's synodic-month rate is within 0.14 % of it.
        let clock = VisibilitySettings::default();
        assert!((clock.sun_rate + KEPLER_SUN_RATE).abs() / clock.sun_rate < 1.5e-3);
    }

    #[test]
    fn zero_sun_mass_is_the_cr3bp() {
        let sys = Cr3bp::new(MU_EARTH_MOON).unwrap();
        let clock = VisibilitySettings {
            sun_phase: 0.7,
            ..Default::default()
        };
        let model = TruthModel {
            sun: Some(Bicircular {
                sun_mass: 0.0,
                ..Default::default()
            }),
            unmodeled: Unmodeled::None,
        };
        let f = TruthDynamics {
            sys: &sys,
            model: &model,
            clock: &clock,
            held: Vector3::zeros(),
        };
        let x = paper_state();
        for t in [0.0, 0.3, 2.0] {
            assert!((f.rhs(t, &x) - sys.eom(&x)).amax() <= 1e-14);
        }
        let tol = Tolerances::default();
        let a = solve_dop853(&f, 0.0, x, 1.0, &tol, Some(&[1.0]), &[], &sys).unwrap();
        let b = solve_dop853(&sys, 0.0, x, 1.0, &tol, Some(&[1.0]), &[], &sys).unwrap();
        assert!((a.y[0] - b.y[0]).amax() <= 1e-14);
    }

    #[test]
    fn sun_acceleration_is_the_gradient_of_its_potential() {
        let b = Bicircular::default();
        let clock = VisibilitySettings {
            sun_phase: 0.4,
            ..Default::default()
        };
        let s_hat = clock.sun_direction(1.3);
        let r = paper_state().fixed_rows::<3>(0).into_owned();
        let a = b.acceleration(&r, &s_hat);
        let h = 1e-4;
        for i in 0..3 {
            let mut rp = r;
            let mut rm = r;
            rp[i] += h;
            rm[i] -= h;
            let g = (b.potential(&rp, &s_hat) - b.potential(&rm, &s_hat)) / (2.0 * h);
            // Υ_sun ≈ 846 (m_s/a_s); its roundoff over 2h is ~1e-13/1e-4 = 1e-9, the O(h²)
            // truncation (third derivatives ~ m_s/a_s⁴) ~ 1e-13.
            assert!((g - a[i]).abs() < 1e-8, "{i}: {g} vs {}", a[i]);
        }
        // The tidal size: |a| ~ m_s/a_s³ · |r| · (up to 2), about 5.6e-3 per DU.
        let k = SUN_MASS / SUN_DISTANCE.powi(3);
        assert!(a.norm() > 0.5 * k * r.norm() && a.norm() < 2.1 * k * r.norm());
    }

    #[test]
    fn unmodeled_accelerations_point_where_documented() {
        let sys = Cr3bp::new(MU_EARTH_MOON).unwrap();
        let clock = VisibilitySettings {
            sun_phase: 1.0,
            ..Default::default()
        };
        let x = paper_state();
        let r = x.fixed_rows::<3>(0).into_owned();
        let srp = TruthModel {
            sun: None,
            unmodeled: Unmodeled::Srp(2e-5),
        };
        let f = TruthDynamics {
            sys: &sys,
            model: &srp,
            clock: &clock,
            held: Vector3::zeros(),
        };
        let t = 0.5;
        let a = f.extra_acceleration(t, &r);
        let th = 1.0 - clock.sun_rate * t;
        let away = -Vector3::new(th.cos(), th.sin(), 0.0);
        assert!((a - away * 2e-5).amax() < 1e-20);
        let c = TruthModel {
            sun: None,
            unmodeled: Unmodeled::Constant(Vector3::new(0.0, 0.0, 3e-5)),
        };
        let f = TruthDynamics { model: &c, ..f };
        // (f + a) − f is a up to the roundoff of f (|f| ≲ 1): 1e-16 absolute.
        let d = f.rhs(t, &x) - sys.eom(&x);
        assert!((d - Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 3e-5)).amax() < 1e-15);
        assert!(TruthModel {
            sun: None,
            unmodeled: Unmodeled::Srp(-1.0)
        }
        .validate()
        .is_err());
        assert!(TruthModel {
            sun: Some(Bicircular {
                sun_mass: 1.0,
                sun_distance: 1.0
            }),
            unmodeled: Unmodeled::None
        }
        .validate()
        .is_err());
    }
}
