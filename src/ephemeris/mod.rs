//! The real sky: the spacecraft under point-mass Earth, Moon and Sun whose positions come from
//! an ephemeris (JPL's DE421), in an inertial frame with ICRF axes centred on the Earth–Moon
//! barycentre.
//!
//! - [`EphemerisSource`]: where the bodies are: [`spk::SpkEphemeris`] reads a JPL SPK kernel
//!   (DE421 ships on PyPI in `skyfield-data`); [`CircularMoon`] is an analytic test ephemeris,
//!   the Earth and the Moon on circles about their barycentre and no Sun, under which the model
//!   is the CR3BP seen from an inertial frame.
//! - [`dynamics::EphemerisModel`]: the equations of motion and their variational equations.
//! - [`frames`]: the instantaneous Earth–Moon rotating frame (pulsating: the real Earth–Moon
//!   distance is its length unit) ↔ inertial, for states and unit vectors.
//! - [`shooting`]: multiple shooting of a CR3BP periodic orbit (the 9:2 NRHO) into the model.
//!
//! **Units and time.** Positions in DU (L* = 384 400 km), velocities in DU/TU, time in TU (T* =
//! √(L*³/GM), the units of the rest of the core) counted from an epoch; epochs are TDB seconds
//! past J2000 (2000-01-01 12:00:00 TDB), the time argument of SPK kernels ("ET" in SPICE), as
//! plain `f64` (a 1e-16 relative resolution is 0.1 µs at 2040; the Moon moves 0.1 mm in it).
//! An epoch in UTC differs from TDB by 69.2 s in 2025 (leap seconds plus TT − TAI = 32.184 s).
//!
//! **Masses** (DE421, Folkner, Williams & Boggs 2008, "The Planetary and Lunar Ephemeris
//! DE 421", IPN Progress Report 42-178, Table 4): GM_Earth = 398 600.436 233, GM_Moon =
//! 4 902.800 076, GM_Sun = 132 712 440 040.944 km³/s². Their Earth–Moon sum, 403 503.236 309,
//! is 1.4e-8 below the 403 503.2418 that defines T*; the Moon's mass ratio is μ = 0.012 150 584
//! (the paper's 0.01215 is its rounding).

pub mod dynamics;
pub mod frames;
pub mod shooting;
pub mod spk;
pub mod truth;

use nalgebra::{Vector3, Vector6};

use crate::error::{ensure, Result};
use crate::sensing::visibility::{time_unit_s, GM_KM3_S2, L_STAR_KM};

/// GM of the Earth, DE421 (km³/s²; module notes).
pub const GM_EARTH_KM3_S2: f64 = 398_600.436_233;
/// GM of the Moon, DE421 (km³/s²).
pub const GM_MOON_KM3_S2: f64 = 4_902.800_076;
/// GM of the Sun, DE421 (km³/s²).
pub const GM_SUN_KM3_S2: f64 = 132_712_440_040.944;

/// Seconds per TU.
pub fn seconds_per_tu() -> f64 {
    time_unit_s()
}

/// Kilometres per DU.
pub const KM_PER_DU: f64 = L_STAR_KM;

/// Gravitational parameters in DU³/TU² (GM · T*²/L*³ = GM / GM*).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gm {
    /// The Earth.
    pub earth: f64,
    /// The Moon.
    pub moon: f64,
    /// The Sun (0: no Sun).
    pub sun: f64,
}

impl Gm {
    /// DE421's values (module notes) in DU³/TU².
    pub fn de421() -> Self {
        Self {
            earth: GM_EARTH_KM3_S2 / GM_KM3_S2,
            moon: GM_MOON_KM3_S2 / GM_KM3_S2,
            sun: GM_SUN_KM3_S2 / GM_KM3_S2,
        }
    }

    /// The CR3BP's: Earth 1 − μ, Moon μ, no Sun.
    pub fn cr3bp(mu: f64) -> Self {
        Self {
            earth: 1.0 - mu,
            moon: mu,
            sun: 0.0,
        }
    }

    /// The Moon's mass ratio μ = GM_M / (GM_E + GM_M).
    pub fn mu(&self) -> f64 {
        self.moon / (self.earth + self.moon)
    }

    /// Checks that every value is finite, the Earth's and the Moon's positive, the Sun's ≥ 0.
    pub fn validate(&self) -> Result<()> {
        ensure(
            self.earth.is_finite()
                && self.moon.is_finite()
                && self.sun.is_finite()
                && self.earth > 0.0
                && self.moon > 0.0
                && self.sun >= 0.0,
            || {
                format!("gravitational parameters must be finite, Earth and Moon > 0, Sun >= 0, got {self:?}")
            },
        )
    }
}

/// States of the Earth, the Moon and the Sun relative to the Earth–Moon barycentre, ICRF axes,
/// in DU and DU/TU.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyStates {
    /// The Earth.
    pub earth: Vector6<f64>,
    /// The Moon.
    pub moon: Vector6<f64>,
    /// The Sun.
    pub sun: Vector6<f64>,
}

/// Positions only (what the vector field needs), DU.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyPositions {
    /// The Earth.
    pub earth: Vector3<f64>,
    /// The Moon.
    pub moon: Vector3<f64>,
    /// The Sun.
    pub sun: Vector3<f64>,
}

impl BodyStates {
    /// The positions.
    pub fn positions(&self) -> BodyPositions {
        BodyPositions {
            earth: self.earth.fixed_rows::<3>(0).into_owned(),
            moon: self.moon.fixed_rows::<3>(0).into_owned(),
            sun: self.sun.fixed_rows::<3>(0).into_owned(),
        }
    }
}

/// Where the bodies are at a TDB epoch (seconds past J2000).
pub trait EphemerisSource: Sync + Send + std::fmt::Debug {
    /// States relative to the Earth–Moon barycentre (DU, DU/TU, ICRF axes).
    fn states(&self, et: f64) -> Result<BodyStates>;

    /// Positions only; the default takes them from [`EphemerisSource::states`].
    fn positions(&self, et: f64) -> Result<BodyPositions> {
        Ok(self.states(et)?.positions())
    }

    /// The epochs covered, [first, last] (TDB seconds past J2000).
    fn coverage(&self) -> (f64, f64);

    /// Checks that [et0, et1] (either order) lies inside the coverage.
    fn check_span(&self, et0: f64, et1: f64) -> Result<()> {
        let (a, b) = self.coverage();
        let (lo, hi) = (et0.min(et1), et0.max(et1));
        ensure(
            lo.is_finite() && hi.is_finite() && lo >= a && hi <= b,
            || {
                format!(
                    "epochs [{lo}, {hi}] s TDB past J2000 lie outside the ephemeris, which covers \
                 [{a}, {b}]"
                )
            },
        )
    }
}

/// An analytic ephemeris: the Earth and the Moon on circles of radii μ and 1 − μ (DU) about
/// their barycentre, in the ICRF x–y plane, turning at 1 rad/TU from the +x axis at `et_ref`;
/// the Sun absent (at the origin with no mass: pair it with [`Gm::cr3bp`]). Under it the model
/// is the CR3BP of mass ratio μ, seen from an inertial frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CircularMoon {
    /// The mass ratio μ.
    pub mu: f64,
    /// Epoch at which the Moon is on +x (TDB s).
    pub et_ref: f64,
}

impl EphemerisSource for CircularMoon {
    fn states(&self, et: f64) -> Result<BodyStates> {
        let th = (et - self.et_ref) / seconds_per_tu();
        let (s, c) = th.sin_cos();
        let unit = Vector6::new(c, s, 0.0, -s, c, 0.0);
        Ok(BodyStates {
            earth: unit * -self.mu,
            moon: unit * (1.0 - self.mu),
            sun: Vector6::zeros(),
        })
    }

    fn coverage(&self) -> (f64, f64) {
        (f64::MIN, f64::MAX)
    }
}

/// Which ephemeris a model flies in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SourceKind {
    /// A JPL SPK kernel ([`spk::SpkEphemeris`]).
    Spk,
    /// The analytic [`CircularMoon`] (a test ephemeris: the CR3BP).
    Circular,
}

impl crate::options::Choice for SourceKind {
    const CHOICES: &'static [(&'static str, Self)] =
        &[("spk", SourceKind::Spk), ("circular", SourceKind::Circular)];
    const IGNORE_CASE: bool = true;
}

/// An opened ephemeris: a shared SPK kernel or the circular test ephemeris.
#[derive(Debug, Clone, Copy)]
pub enum Source {
    /// A kernel, loaded once per process.
    Spk(&'static spk::SpkEphemeris),
    /// The circular Moon.
    Circular(CircularMoon),
}

impl Source {
    /// Opens `kind`: the kernel at `path` (required for an SPK), or the circular Moon of mass
    /// ratio `mu` (on +x at J2000).
    pub fn open(kind: SourceKind, path: Option<&str>, mu: f64) -> Result<Self> {
        match kind {
            SourceKind::Spk => {
                let p = path.ok_or_else(|| {
                    crate::error::CoreError::InvalidInput(
                        "ephemeris_path is required for an SPK ephemeris".to_string(),
                    )
                })?;
                Ok(Source::Spk(spk::SpkEphemeris::load(p)?))
            }
            SourceKind::Circular => {
                crate::dynamics::Cr3bp::new(mu)?;
                Ok(Source::Circular(CircularMoon { mu, et_ref: 0.0 }))
            }
        }
    }

    /// The source as a trait object.
    pub fn as_dyn(&self) -> &dyn EphemerisSource {
        match self {
            Source::Spk(s) => *s,
            Source::Circular(c) => c,
        }
    }

    /// The masses that go with it: DE421's for a kernel (the Sun's only if `sun`), the CR3BP's
    /// for the circular Moon.
    pub fn gm(&self, sun: bool) -> Gm {
        match self {
            Source::Spk(_) => Gm {
                sun: if sun { Gm::de421().sun } else { 0.0 },
                ..Gm::de421()
            },
            Source::Circular(c) => Gm::cr3bp(c.mu),
        }
    }
}
