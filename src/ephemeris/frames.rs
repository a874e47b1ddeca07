//! The instantaneous Earth–Moon rotating frame of the ephemeris, and conversions between it and
//! the inertial frame of [`super::dynamics`] (ICRF axes, Earth–Moon barycentre B).
//!
//! With r = r_M − r_E and v = v_M − v_E the Moon's state relative to the Earth at an epoch,
//! l = |r|, h = r × v: x̂ = r/l, ẑ = h/|h|, ŷ = ẑ × x̂, C = [x̂ ŷ ẑ] (rotating → inertial).
//! The frame is *pulsating*: its length unit is the real distance l(t), so the Earth sits at
//! (−μ, 0, 0) and the Moon at (1 − μ, 0, 0) at every epoch, as in the CR3BP, and its time unit
//! is 1/n(t), n = √(G(M_E + M_M)/l³) the instantaneous Kepler mean motion, so that a CR3BP
//! state (whose unit of time is the inverse mean motion at unit distance) reads as a state of
//! this frame with the right speeds at every Earth–Moon distance (reading CR3BP velocities in a
//! fixed TU at l = 1.05 would make them 7.6 % too fast at perilune). Its angular velocity, in
//! rotating components and per TU, is ω = (ω_x, 0, ω_z) with
//! ω_z = |h|/l² and ω_x = l (a · ẑ)/|h| (a the Moon's acceleration relative to the Earth; only
//! the Sun's tide has a component along ẑ, taken from the point-mass model's masses). A state
//! (R, V) about B (DU, DU/TU) maps to (ρ, ρ') by
//!
//! ```text
//! ρ  = Cᵀ (R − b) / l,
//! ρ' = [Cᵀ (V − b') / l − (l'/l) ρ − ω × ρ] / n,      l' = r · v / l,
//! ```
//!
//! b the barycentre of the Earth and the Moon with the model's masses (zero up to DE421's own
//! rounding) and the inverse R = b + l C ρ, V = b' + C (l (n ρ' + ω × ρ) + l' ρ) (Gómez et al.
//! 2002; Dei Tos & Topputo 2017, "On the advantages of exploiting the hierarchical structure of
//! astrodynamical models", Acta Astronautica 136, §2.2). Unit vectors (bearings) map by C
//! alone. Under the [`super::CircularMoon`] ephemeris C is the rotation by the CR3BP's angle,
//! l = 1, ω = ẑ: the CR3BP's synodic frame.
//!
//! **Origins.** The rotating frame can be centred on B (the CR3BP's barycentre, default), the
//! Earth or the Moon (a shift of ρ by μ or μ − 1); the inertial views on the Earth or the Moon
//! shift R and V by that body's state.

use nalgebra::{Matrix3, Vector3, Vector6};
use rayon::prelude::*;

use super::{BodyStates, EphemerisSource, Gm};
use crate::error::{ensure, Result};

/// The centre of a view.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Origin {
    /// The Earth–Moon barycentre.
    Barycentre,
    /// The Earth's centre.
    Earth,
    /// The Moon's centre.
    Moon,
}

impl crate::options::Choice for Origin {
    const CHOICES: &'static [(&'static str, Self)] = &[
        ("barycentre", Origin::Barycentre),
        ("barycenter", Origin::Barycentre),
        ("earth", Origin::Earth),
        ("moon", Origin::Moon),
    ];
    const IGNORE_CASE: bool = true;
}

/// The rotating frame at one epoch (module notes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotatingFrame {
    /// Rotating → inertial axes, columns x̂, ŷ, ẑ.
    pub c: Matrix3<f64>,
    /// Earth–Moon distance l (DU).
    pub l: f64,
    /// Its rate l' (DU/TU).
    pub l_dot: f64,
    /// The Kepler mean motion n = √((GM_E + GM_M)/l³) (1/TU): the frame's time runs at n.
    pub n: f64,
    /// Angular velocity in rotating components (rad/TU).
    pub omega: Vector3<f64>,
    /// The barycentre's inertial state b, b' (DU, DU/TU).
    pub origin: Vector6<f64>,
    /// The Moon's mass ratio μ of the masses used.
    pub mu: f64,
}

impl RotatingFrame {
    /// The frame of the bodies' states `s` with masses `gm`.
    pub fn new(s: &BodyStates, gm: &Gm) -> Result<Self> {
        let pos = |x: &Vector6<f64>| x.fixed_rows::<3>(0).into_owned();
        let vel = |x: &Vector6<f64>| x.fixed_rows::<3>(3).into_owned();
        let r = pos(&s.moon) - pos(&s.earth);
        let v = vel(&s.moon) - vel(&s.earth);
        let l = r.norm();
        let h = r.cross(&v);
        let hn = h.norm();
        ensure(l.is_finite() && l > 0.0 && hn > 0.0, || {
            format!("the Earth and the Moon give no rotating frame (distance {l}, |h| = {hn})")
        })?;
        let x = r / l;
        let z = h / hn;
        let y = z.cross(&x);
        // The Sun's tide on the Moon relative to the Earth: its ẑ component turns the plane.
        let a_z = if gm.sun > 0.0 {
            let pull = |p: Vector3<f64>| {
                let d = p - pos(&s.sun);
                d * (-gm.sun / (d.norm_squared() * d.norm()))
            };
            (pull(pos(&s.moon)) - pull(pos(&s.earth))).dot(&z)
        } else {
            0.0
        };
        let mu = gm.mu();
        let origin = s.earth * (1.0 - mu) + s.moon * mu;
        Ok(Self {
            c: Matrix3::from_columns(&[x, y, z]),
            l,
            l_dot: r.dot(&v) / l,
            n: ((gm.earth + gm.moon) / (l * l * l)).sqrt(),
            omega: Vector3::new(l * a_z / hn, 0.0, hn / (l * l)),
            origin,
            mu,
        })
    }

    /// The rotating position of `origin` relative to the barycentre (DU of l).
    fn shift(&self, origin: Origin) -> Vector3<f64> {
        match origin {
            Origin::Barycentre => Vector3::zeros(),
            Origin::Earth => Vector3::new(-self.mu, 0.0, 0.0),
            Origin::Moon => Vector3::new(1.0 - self.mu, 0.0, 0.0),
        }
    }

    /// Inertial state about B → rotating state about `origin`.
    pub fn to_rotating(&self, x: &Vector6<f64>, origin: Origin) -> Vector6<f64> {
        let rb = Vector3::new(x[0], x[1], x[2]) - self.origin.fixed_rows::<3>(0);
        let vb = Vector3::new(x[3], x[4], x[5]) - self.origin.fixed_rows::<3>(3);
        let ct = self.c.transpose();
        let rho = ct * rb / self.l;
        let rho_dot =
            (ct * vb / self.l - rho * (self.l_dot / self.l) - self.omega.cross(&rho)) / self.n;
        let p = rho - self.shift(origin);
        Vector6::new(p[0], p[1], p[2], rho_dot[0], rho_dot[1], rho_dot[2])
    }

    /// Rotating state about `origin` → inertial state about B.
    pub fn to_inertial(&self, x: &Vector6<f64>, origin: Origin) -> Vector6<f64> {
        let rho = Vector3::new(x[0], x[1], x[2]) + self.shift(origin);
        let rho_dot = Vector3::new(x[3], x[4], x[5]);
        let r = self.c * rho * self.l;
        let v = self.c * ((rho_dot * self.n + self.omega.cross(&rho)) * self.l + rho * self.l_dot);
        Vector6::new(r[0], r[1], r[2], v[0], v[1], v[2]) + self.origin
    }

    /// The inertial state of a CR3BP state `x` (mass ratio `mu`) placed about the real Moon
    /// without pulsation: R = r_M + C (ρ − ρ_M), V = v_M + C (ρ' + ω × (ρ − ρ_M)), ρ_M =
    /// (1 − μ, 0, 0), in the fixed DU and TU. Near the Moon this keeps the orbit's size and
    /// period (the Moon's pull does not depend on the Earth–Moon distance), which is how a
    /// CR3BP NRHO seeds an ephemeris model (Zimovan-Spreen, Howell & Davis 2020; Pavlak 2013).
    pub fn moon_fixed_to_inertial(
        &self,
        x: &Vector6<f64>,
        moon: &Vector6<f64>,
        mu: f64,
    ) -> Vector6<f64> {
        let d = Vector3::new(x[0] - (1.0 - mu), x[1], x[2]);
        let w = Vector3::new(self.omega[0], self.omega[1], self.omega[2]);
        let r = self.c * d;
        let v = self.c * (Vector3::new(x[3], x[4], x[5]) + w.cross(&d));
        Vector6::new(r[0], r[1], r[2], v[0], v[1], v[2]) + moon
    }

    /// A rotating direction (unit vector) in inertial axes.
    pub fn direction_to_inertial(&self, u: &Vector3<f64>) -> Vector3<f64> {
        self.c * u
    }

    /// An inertial direction in rotating axes.
    pub fn direction_to_rotating(&self, u: &Vector3<f64>) -> Vector3<f64> {
        self.c.transpose() * u
    }
}

/// Which way a conversion goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// Inertial → rotating.
    ToRotating,
    /// Rotating → inertial.
    ToInertial,
}

/// The inertial state about B of a state about `origin` (or the reverse with `to_origin`):
/// a shift by that body's state.
pub fn shift_inertial(
    x: &Vector6<f64>,
    bodies: &BodyStates,
    origin: Origin,
    to_origin: bool,
) -> Vector6<f64> {
    let o = match origin {
        Origin::Barycentre => return *x,
        Origin::Earth => bodies.earth,
        Origin::Moon => bodies.moon,
    };
    if to_origin {
        x - o
    } else {
        x + o
    }
}

/// Converts states at TDB epochs `ets` between the inertial frame about B and the rotating
/// frame about `origin`, in parallel (each row independent: any thread count gives the same
/// numbers).
pub fn convert_states(
    source: &dyn EphemerisSource,
    gm: &Gm,
    ets: &[f64],
    states: &[Vector6<f64>],
    origin: Origin,
    direction: Direction,
) -> Result<Vec<Vector6<f64>>> {
    ensure(ets.len() == states.len(), || {
        format!("{} epochs for {} states", ets.len(), states.len())
    })?;
    ets.par_iter()
        .zip(states.par_iter())
        .map(|(&et, x)| {
            crate::cancel::check()?;
            let f = RotatingFrame::new(&source.states(et)?, gm)?;
            Ok(match direction {
                Direction::ToRotating => f.to_rotating(x, origin),
                Direction::ToInertial => f.to_inertial(x, origin),
            })
        })
        .collect()
}

/// Converts unit vectors at TDB epochs `ets` between inertial and rotating axes, in parallel.
pub fn convert_directions(
    source: &dyn EphemerisSource,
    gm: &Gm,
    ets: &[f64],
    dirs: &[Vector3<f64>],
    direction: Direction,
) -> Result<Vec<Vector3<f64>>> {
    ensure(ets.len() == dirs.len(), || {
        format!("{} epochs for {} directions", ets.len(), dirs.len())
    })?;
    ets.par_iter()
        .zip(dirs.par_iter())
        .map(|(&et, u)| {
            let f = RotatingFrame::new(&source.states(et)?, gm)?;
            Ok(match direction {
                Direction::ToRotating => f.direction_to_rotating(u),
                Direction::ToInertial => f.direction_to_inertial(u),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::Cr3bp;
    use crate::ephemeris::dynamics::EphemerisModel;
    use crate::ephemeris::{seconds_per_tu, CircularMoon};
    use crate::integration::{solve_dop853, Tolerances};

    #[test]
    fn circular_frame_is_the_cr3bp_rotation_and_round_trips() {
        let mu = 0.01215;
        let src = CircularMoon { mu, et_ref: 100.0 };
        let gm = Gm::cr3bp(mu);
        let x = Vector6::new(1.0295, 0.01, -0.1868, 0.002, -0.119, 0.003);
        for t in [0.0, 0.7, 2.5] {
            let et = 100.0 + t * seconds_per_tu();
            let f = RotatingFrame::new(&src.states(et).unwrap(), &gm).unwrap();
            // By hand: the rotation by θ = t about z, l = 1, ω = ẑ.
            let (s, c) = t.sin_cos();
            let rot = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
            assert!((f.c - rot).amax() < 1e-15);
            assert!((f.l - 1.0).abs() < 1e-15 && f.l_dot.abs() < 1e-15);
            assert!((f.n - 1.0).abs() < 1e-15);
            assert!((f.omega - Vector3::z()).amax() < 1e-15);
            let xi = f.to_inertial(&x, Origin::Barycentre);
            let r = rot * Vector3::new(x[0], x[1], x[2]);
            let v = rot
                * (Vector3::new(x[3], x[4], x[5])
                    + Vector3::z().cross(&Vector3::new(x[0], x[1], x[2])));
            assert!((xi - Vector6::new(r[0], r[1], r[2], v[0], v[1], v[2])).amax() < 1e-15);
            for o in [Origin::Barycentre, Origin::Earth, Origin::Moon] {
                let back = f.to_rotating(&f.to_inertial(&x, o), o);
                // A few roundings of O(1) numbers each way.
                assert!((back - x).amax() < 1e-15, "{o:?}");
            }
        }
    }

    #[test]
    fn circular_ephemeris_model_is_the_cr3bp() {
        // The inertial model under the circular Moon, mapped to the rotating frame, flies the
        // CR3BP's trajectory to integration accuracy (1e-13 tolerances over a revolution of the
        // NRHO: the two integrations differ by ~1e-11).
        let mu = 0.01215;
        let src = CircularMoon { mu, et_ref: 0.0 };
        let gm = Gm::cr3bp(mu);
        let model = EphemerisModel::new(&src, gm, 0.0).unwrap();
        let sys = Cr3bp::new(mu).unwrap();
        let x0 = Vector6::new(1.02950089, 0.0, -0.18680810, 0.0, -0.11898000, 0.0);
        let tol = Tolerances {
            rtol: 1e-13,
            atol: 1e-13,
            ..Default::default()
        };
        let tf = 1.6099457;
        let f0 = RotatingFrame::new(&src.states(0.0).unwrap(), &gm).unwrap();
        let xi = f0.to_inertial(&x0, Origin::Barycentre);
        let a = solve_dop853(&model, 0.0, xi, tf, &tol, Some(&[tf]), &[], &sys).unwrap();
        let b = solve_dop853(&sys, 0.0, x0, tf, &tol, Some(&[tf]), &[], &sys).unwrap();
        let f1 = RotatingFrame::new(&src.states(tf * seconds_per_tu()).unwrap(), &gm).unwrap();
        let xr = f1.to_rotating(&a.y[0], Origin::Barycentre);
        assert!((xr - b.y[0]).amax() < 1e-9, "{:e}", (xr - b.y[0]).amax());
    }
}
