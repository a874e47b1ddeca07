//! The ephemeris as the truth of a scenario ([`crate::simulation`]): the spacecraft flies the
//! ephemeris model in the inertial frame, and every sample is seen in the pulsating Earth–Moon
//! frame ([`super::frames`], centred on the barycentre), where the CR3BP filters estimate it:
//! there the Earth and the Moon sit at (−μ, 0, 0) and (1 − μ, 0, 0) with DE421's μ, so the
//! bearings to the real bodies are the CR3BP's bearings of the rotating state. The scenario's
//! x₀ is read as a CR3BP state of that frame at the epoch (velocities per 1/n, the frame's
//! clock); the true states are reported with velocities per TU (dρ/dt on the samples' clock,
//! what the filters' model predicts), so the reported velocity at t = 0 is n x₀'s. The held
//! disturbance d (CR3BP units, rotating axes) is the acceleration l C d, along the rotating axes
//! of the interval's start (the frame turns 2.7e-5 rad in
//! 10 s); occultations use the real radii in units of the real distance, and the Sun's
//! exclusion cone the Sun's direction from the spacecraft in the ephemeris.

use nalgebra::{Vector3, Vector6};

use super::dynamics::EphemerisModel;
use super::frames::{Origin, RotatingFrame};
use super::{Gm, Source};
use crate::dynamics::{Body, Cr3bp};
use crate::error::Result;
use crate::ode::OdeSystem;
use crate::sensing::visibility::{Geometry, VisibilitySettings};

/// The ephemeris truth: its source, masses and the epoch of t = 0.
#[derive(Debug, Clone, Copy)]
pub struct EphemerisTruth {
    /// The ephemeris.
    pub source: Source,
    /// The masses.
    pub gm: Gm,
    /// TDB seconds past J2000 at t = 0.
    pub epoch: f64,
}

/// The frame, the rotating state and the sensing geometry of one truth sample.
#[derive(Debug, Clone, Copy)]
pub struct TruthSample {
    /// The rotating frame at the sample.
    pub frame: RotatingFrame,
    /// The rotating state (what the filters estimate).
    pub state: Vector6<f64>,
    /// The bodies' positions, radii and the Sun's direction, rotating frame.
    pub geometry: Geometry,
}

impl EphemerisTruth {
    /// The model.
    pub fn model(&self) -> EphemerisModel<'_> {
        EphemerisModel {
            source: self.source.as_dyn(),
            gm: self.gm,
            epoch: self.epoch,
        }
    }

    /// The geometry of the rotating frame: a CR3BP with the ephemeris's μ (bearings, ranges).
    pub fn geometry(&self) -> Result<Cr3bp> {
        Cr3bp::new(self.gm.mu())
    }

    /// Checks the span [0, duration] (TU) and the masses.
    pub fn validate(&self, duration: f64) -> Result<()> {
        self.gm.validate()?;
        self.model().check_span(0.0, duration)
    }

    /// The inertial state of a rotating state at model time t.
    pub fn to_inertial(&self, t: f64, x: &Vector6<f64>) -> Result<Vector6<f64>> {
        let m = self.model();
        let f = RotatingFrame::new(&m.source.states(m.et(t))?, &self.gm)?;
        Ok(f.to_inertial(x, Origin::Barycentre))
    }

    /// The sample at model time t of the inertial state `xi`.
    pub fn sample(
        &self,
        geometry: &Cr3bp,
        settings: &VisibilitySettings,
        t: f64,
        xi: &Vector6<f64>,
    ) -> Result<TruthSample> {
        let m = self.model();
        let bodies = m.source.states(m.et(t))?;
        let frame = RotatingFrame::new(&bodies, &self.gm)?;
        // Velocities on the samples' clock (per TU, the filters' time), not the frame's 1/n.
        let mut state = frame.to_rotating(xi, Origin::Barycentre);
        for v in state.fixed_rows_mut::<3>(3).iter_mut() {
            *v *= frame.n;
        }
        let to_sun = bodies.sun.fixed_rows::<3>(0) - xi.fixed_rows::<3>(0);
        let sun = frame.direction_to_rotating(&to_sun.normalize());
        Ok(TruthSample {
            frame,
            state,
            geometry: Geometry {
                earth: geometry.primary(Body::Earth),
                moon: geometry.primary(Body::Moon),
                earth_radius: settings.earth_radius / frame.l,
                moon_radius: settings.moon_radius / frame.l,
                sun: Some(sun),
            },
        })
    }
}

/// The ephemeris model with a constant extra acceleration (the held disturbance, inertial
/// axes).
#[derive(Debug, Clone, Copy)]
pub struct ForcedEphemeris<'a> {
    /// The model.
    pub model: EphemerisModel<'a>,
    /// The acceleration (DU/TU², inertial axes).
    pub accel: Vector3<f64>,
}

impl OdeSystem<6> for ForcedEphemeris<'_> {
    #[inline]
    fn rhs(&self, t: f64, y: &Vector6<f64>) -> Vector6<f64> {
        let mut f = self.model.eom(t, y);
        f[3] += self.accel[0];
        f[4] += self.accel[1];
        f[5] += self.accel[2];
        f
    }
}
