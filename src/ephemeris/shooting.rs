//! A CR3BP periodic orbit carried into the ephemeris model by multiple shooting.
//!
//! The CR3BP orbit (state x₀ in the synodic frame, period T) is sampled at m patch points per
//! revolution over N revolutions, t_i = i T/m, patch point i taking the orbit's state half a
//! spacing later, at (i + ½) T/m: x₀ of the NRHO presets is an apolune, so no patch point sits
//! at an apsis and each perilune passage lies inside one arc. (With a patch point at perilune
//! the full Newton updates overshoot there, the damped iteration converges linearly and
//! stalls near 1 000 km over 10 revolutions; with the perilune mid-arc Newton converges
//! quadratically, 10 revolutions at once.) Each sample is placed about the real Moon at
//! epoch + t_i in the instantaneous Earth–Moon axes without pulsation
//! ([`super::frames::RotatingFrame::moon_fixed_to_inertial`]: the orbit keeps its size and
//! period; the seed's arcs then miss by up to 300 km and 7 m/s) and becomes an inertial patch
//! point X_i. With
//! the times fixed, Newton's method drives the continuity defects F_i = φ(X_i; t_i → t_{i+1}) −
//! X_{i+1} (i = 0 … Nm − 1) to zero; the system has 6 more unknowns than equations and each
//! update is the weighted minimum-norm one, δX = −W DFᵀ (DF W DFᵀ)⁻¹ F, W = diag(I, s² I) per
//! patch point, the update of least Σ |δr|² + |δv|²/s² ([`VELOCITY_SCALE`]: s = 100 keeps
//! the seed's positions and so its perilunes), with DF made of the arcs' state transition matrices Φ_i and −I (Pavlak
//! 2013, "Trajectory design and orbit maintenance strategies in multi-body dynamical
//! regimes", PhD thesis, Purdue, §3.3; Zimovan, Howell &
//! Davis 2017 converge the 9:2 NRHO in an ephemeris model this way). The defects come from
//! the state alone at the settings' tolerances, the Φ_i (the direction only) from the
//! variational equations at a looser one ([`STM_TOL`]). All revolutions are converged at once
//! ([`shoot_orbit`]). The result is a
//! quasi-periodic orbit of the ephemeris model near the CR3BP orbit; its states anywhere come
//! from its patch points by propagation ([`ShootingResult::states_at`]).

use nalgebra::{DMatrix, DVector, Matrix6, SVector, Vector6};

use super::dynamics::{EphemerisModel, EphemerisVariational};
use super::frames::RotatingFrame;
use crate::dynamics::{Cr3bp, STM_DIM};
use crate::error::{ensure, CoreError, Result};
use crate::integration::{solve_dop853, Status, Tolerances};

/// Settings of the multiple shooting.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShootingSettings {
    /// Revolutions N.
    pub revolutions: usize,
    /// Patch points per revolution m.
    pub per_revolution: usize,
    /// Stop when every position defect is below this (DU) …
    pub position_tol: f64,
    /// … and every velocity defect below this (DU/TU).
    pub velocity_tol: f64,
    /// Newton updates allowed.
    pub max_iterations: usize,
    /// Integration tolerances of the arcs.
    pub tol: Tolerances,
    /// Scale s of the velocities in the minimum-norm update: it minimises Σ |δr|² + |δv|²/s²
    /// (DU, DU/TU), so s > 1 makes velocity changes cheaper than position changes (module
    /// notes).
    pub velocity_scale: f64,
}

impl Default for ShootingSettings {
    /// 10 revolutions (65.6 days of the 9:2 NRHO), 8 patch points each, defects below 0.5 mm and 0.5 mm/s; arcs with
    /// rtol 3e-14 and atol 1e-15 and fixed steps ([`ARC_MAX_STEP`]).
    fn default() -> Self {
        Self {
            revolutions: 10,
            per_revolution: 8,
            position_tol: 5e-4 / (super::KM_PER_DU * 1e3),
            velocity_tol: 5e-4 / (super::KM_PER_DU * 1e3) * super::seconds_per_tu(),
            max_iterations: 20,
            tol: Tolerances {
                rtol: 3e-14,
                atol: 1e-15,
                ..Default::default()
            },
            velocity_scale: VELOCITY_SCALE,
        }
    }
}

impl ShootingSettings {
    /// Checks the settings.
    pub fn validate(&self) -> Result<()> {
        ensure(
            (1..=200).contains(&self.revolutions) && (1..=64).contains(&self.per_revolution),
            || {
                format!(
                    "revolutions must lie in [1, 200] and per_revolution in [1, 64], got {} and {}",
                    self.revolutions, self.per_revolution
                )
            },
        )?;
        ensure(
            self.position_tol > 0.0
                && self.velocity_tol > 0.0
                && self.max_iterations >= 1
                && self.velocity_scale.is_finite()
                && self.velocity_scale > 0.0,
            || {
                format!(
                    "position_tol, velocity_tol and velocity_scale must be > 0 and \
                     max_iterations >= 1, got {:e}, {:e}, {:e} and {}",
                    self.position_tol, self.velocity_tol, self.velocity_scale, self.max_iterations
                )
            },
        )?;
        self.tol.validate()
    }
}

/// The converged patch points and their defects.
#[derive(Debug, Clone)]
pub struct ShootingResult {
    /// Patch-point times t_i (TU from the model's epoch).
    pub times: Vec<f64>,
    /// Inertial patch points X_i (DU, DU/TU, about the barycentre).
    pub states: Vec<Vector6<f64>>,
    /// Position defect |Δr| at each interior patch point (DU), after the last update.
    pub position_defects: Vec<f64>,
    /// Velocity defect |Δv| at each interior patch point (DU/TU).
    pub velocity_defects: Vec<f64>,
    /// Newton updates applied.
    pub iterations: usize,
}

/// Default [`ShootingSettings::velocity_scale`]: 1 m/s of velocity change costs as much as
/// 3.8 km of position change (1 DU/TU is 1.025 km/s, 1 DU 384 400 km). The plain minimum norm
/// (s = 1) prices 1 m/s like 377 km, so it corrects the seed's velocity mismatches (up to
/// 7 m/s) by moving positions hundreds of km, and the 9:2 NRHO's perilunes moved up to 600 km
/// (3 216–3 849 km over 10 revolutions from 2027-01-01); with s = 30, 100 or 1 000 they stay
/// at 3 303–3 541 km (the same to a few km: the updates then change velocities only).
pub const VELOCITY_SCALE: f64 = 100.0;

/// Tolerances of the arcs' STMs (the Newton direction only): Φ's off-diagonal entries start
/// at 0, so an absolute tolerance of 1e-15 on them cost 145 000 steps on the perilune arc
/// where the state alone takes 80; at 1e-12 Φ takes 72 steps and is within 3e-11 (relative)
/// of the tight one, far below what slows Newton's convergence.
const STM_TOL: f64 = 1e-12;

/// Largest step of the arcs' states (TU, 43 s): below every step DOP853 chooses at rtol
/// 3e-14 along the NRHO, so each arc's step sequence is fixed and the defects are a smooth
/// function of the patch points. With adaptive steps they jitter by about 2 mm (the perilune
/// arc amplifies its local errors 260-fold, and which steps are taken changes with the patch
/// points), a floor Newton's method cannot pass; with fixed steps it converges to the
/// tolerance. 2e-4 TU (87 s) fixed the steps of the plain minimum-norm solution (defects
/// 0.29 mm) but not of the velocity-weighted one, which stalled at 1.3–2.4 mm; at 1e-4 it
/// reaches 0.49 mm. The truncation error of a 43-s step is at rounding.
const ARC_MAX_STEP: f64 = 1e-4;

/// The arcs between fixed patch-point times: what a Newton iteration integrates.
struct Arcs<'a, 'm> {
    model: &'a EphemerisModel<'m>,
    times: &'a [f64],
    tol: Tolerances,
    geometry: Cr3bp,
}

impl Arcs<'_, '_> {
    /// The state at t_{i+1} from `x0` at t_i (fixed steps, [`ARC_MAX_STEP`]).
    fn end(&self, i: usize, x0: &Vector6<f64>) -> Result<Vector6<f64>> {
        let (t0, t1) = (self.times[i], self.times[i + 1]);
        let tol = Tolerances {
            max_step: self.tol.max_step.min(ARC_MAX_STEP),
            ..self.tol
        };
        solve_dop853(
            self.model,
            t0,
            *x0,
            t1,
            &tol,
            Some(&[t1]),
            &[],
            &self.geometry,
        )?
        .final_state(t0)
    }

    /// Φ(t_{i+1}, t_i) from `x0` (tolerance [`STM_TOL`] at least).
    fn stm(&self, i: usize, x0: &Vector6<f64>) -> Result<Matrix6<f64>> {
        let (t0, t1) = (self.times[i], self.times[i + 1]);
        let mut y = SVector::<f64, STM_DIM>::zeros();
        y.fixed_rows_mut::<6>(0).copy_from(x0);
        for k in 0..6 {
            y[6 + 7 * k] = 1.0;
        }
        let var = EphemerisVariational(*self.model);
        let tol = Tolerances {
            rtol: self.tol.rtol.max(STM_TOL),
            atol: self.tol.atol.max(STM_TOL),
            ..self.tol
        };
        let yf = solve_dop853(&var, t0, y, t1, &tol, Some(&[t1]), &[], &self.geometry)?
            .final_state(t0)?;
        Ok(Matrix6::from_column_slice(&yf.as_slice()[6..]))
    }

    /// The defects F_i = φ(X_i) − X_{i+1} of the arcs from `x` (in parallel: each arc is an
    /// independent integration).
    fn defects(&self, x: &[Vector6<f64>]) -> Result<DVector<f64>> {
        use rayon::prelude::*;
        let n = self.times.len() - 1;
        let ends: Vec<Vector6<f64>> = (0..n)
            .into_par_iter()
            .map(|i| self.end(i, &x[i]))
            .collect::<Result<_>>()?;
        let mut f = DVector::<f64>::zeros(6 * n);
        for i in 0..n {
            f.rows_mut(6 * i, 6).copy_from(&(ends[i] - x[i + 1]));
        }
        Ok(f)
    }

    /// The arcs' Φ_i from `x`.
    fn stms(&self, x: &[Vector6<f64>]) -> Result<Vec<Matrix6<f64>>> {
        use rayon::prelude::*;
        (0..self.times.len() - 1)
            .into_par_iter()
            .map(|i| self.stm(i, &x[i]))
            .collect()
    }
}

/// The CR3BP orbit's patch points in the ephemeris's inertial frame (module notes).
pub fn seed_patch_points(
    model: &EphemerisModel<'_>,
    orbit: &Cr3bp,
    x0: &Vector6<f64>,
    period: f64,
    settings: &ShootingSettings,
) -> Result<(Vec<f64>, Vec<Vector6<f64>>)> {
    settings.validate()?;
    orbit.check_state(x0)?;
    ensure(period.is_finite() && period > 0.0, || {
        format!("period must be positive and finite, got {period}")
    })?;
    let n = settings.revolutions * settings.per_revolution;
    let times: Vec<f64> = (0..=n)
        .map(|i| i as f64 * period / settings.per_revolution as f64)
        .collect();
    model.check_span(0.0, times[n])?;
    // One revolution of the CR3BP orbit gives every revolution's samples (it is periodic),
    // half a spacing after the patch times (module notes).
    let m = settings.per_revolution;
    let one: Vec<f64> = (0..m)
        .map(|k| (k as f64 + 0.5) * period / m as f64)
        .collect();
    let sol = solve_dop853(
        orbit,
        0.0,
        *x0,
        period,
        &settings.tol,
        Some(&one),
        &[],
        orbit,
    )?;
    ensure(sol.status == Status::Finished, || {
        format!(
            "the CR3BP orbit could not be propagated: {}",
            sol.status.message()
        )
    })?;
    let mut states = Vec::with_capacity(n + 1);
    for (i, &t) in times.iter().enumerate() {
        let xr = sol.y[i % m];
        let bodies = model.source.states(model.et(t))?;
        let frame = RotatingFrame::new(&bodies, &model.gm)?;
        states.push(frame.moon_fixed_to_inertial(&xr, &bodies.moon, orbit.mu()));
    }
    Ok((times, states))
}

/// A CR3BP periodic orbit carried into the ephemeris over `settings.revolutions`: the seed
/// ([`seed_patch_points`]) converged by [`multiple_shooting`], every revolution at once.
pub fn shoot_orbit(
    model: &EphemerisModel<'_>,
    orbit: &Cr3bp,
    x0: &Vector6<f64>,
    period: f64,
    settings: &ShootingSettings,
) -> Result<ShootingResult> {
    let (times, seeds) = seed_patch_points(model, orbit, x0, period, settings)?;
    multiple_shooting(model, &times, &seeds, settings)
}

/// Multiple shooting from the patch points `states` at `times` (module notes): Newton's
/// method with minimum-norm updates. Each update is damped by halving (down to 1/64) until
/// the defects' norm decreases and every arc integrates: far from the solution a full step
/// can send a perilune arc into the Moon.
pub fn multiple_shooting(
    model: &EphemerisModel<'_>,
    times: &[f64],
    states: &[Vector6<f64>],
    settings: &ShootingSettings,
) -> Result<ShootingResult> {
    settings.validate()?;
    let n = times.len();
    ensure(n >= 2 && states.len() == n, || {
        format!(
            "need at least two patch points and one state per time, got {n} times and {} states",
            states.len()
        )
    })?;
    model.check_span(times[0], times[n - 1])?;
    let arcs = Arcs {
        model,
        times,
        // A failing trial arc (one sent into the Moon) should fail fast: an arc of an eighth
        // of the NRHO takes about two thousand fixed steps.
        tol: Tolerances {
            max_steps: settings.tol.max_steps.min(20_000),
            ..settings.tol
        },
        geometry: Cr3bp::new(model.gm.mu().clamp(crate::dynamics::MIN_MU, 0.5))?,
    };
    let mut x: Vec<Vector6<f64>> = states.to_vec();
    let segments = n - 1;
    let mut iterations = 0;
    let mut f = arcs.defects(&x)?;
    loop {
        crate::cancel::check()?;
        let pos: Vec<f64> = (0..segments)
            .map(|i| f.fixed_rows::<3>(6 * i).norm())
            .collect();
        let vel: Vec<f64> = (0..segments)
            .map(|i| f.fixed_rows::<3>(6 * i + 3).norm())
            .collect();
        let worst_p = pos.iter().cloned().fold(0.0, f64::max);
        let worst_v = vel.iter().cloned().fold(0.0, f64::max);
        if worst_p < settings.position_tol && worst_v < settings.velocity_tol {
            return Ok(ShootingResult {
                times: times.to_vec(),
                states: x,
                position_defects: pos,
                velocity_defects: vel,
                iterations,
            });
        }
        let stop = |reason: String| CoreError::Convergence {
            iterations,
            residual: worst_p.max(worst_v),
            reason: format!(
                "multiple shooting: {reason}; largest defects {worst_p:e} DU and {worst_v:e} DU/TU"
            ),
        };
        if iterations >= settings.max_iterations || !worst_p.is_finite() || !worst_v.is_finite() {
            return Err(stop("iteration limit".to_string()));
        }
        let phis = arcs.stms(&x)?;
        // The weighted minimum-norm update δX = −W DFᵀ (DF W DFᵀ)⁻¹ F, W = diag(1, s²) per
        // patch point: DF W DFᵀ is block tridiagonal, (i, i) = Φ_i W Φ_iᵀ + W,
        // (i, i+1) = −W Φ_{i+1}ᵀ.
        let s2 = settings.velocity_scale * settings.velocity_scale;
        let w = Matrix6::from_diagonal(&Vector6::new(1.0, 1.0, 1.0, s2, s2, s2));
        let m = 6 * segments;
        let mut a = DMatrix::<f64>::zeros(m, m);
        for i in 0..segments {
            let phi = &phis[i];
            let d = phi * w * phi.transpose() + w;
            a.view_mut((6 * i, 6 * i), (6, 6)).copy_from(&d);
            if i + 1 < segments {
                let off = -w * phis[i + 1].transpose();
                a.view_mut((6 * i, 6 * (i + 1)), (6, 6)).copy_from(&off);
                a.view_mut((6 * (i + 1), 6 * i), (6, 6))
                    .copy_from(&off.transpose());
            }
        }
        let lambda = a
            .cholesky()
            .ok_or_else(|| stop("DF DFᵀ is not positive definite".to_string()))?
            .solve(&f);
        // δX = −W DFᵀ λ: patch point j gets W (Φ_jᵀ λ_j (j < segments) − λ_{j−1} (j > 0)).
        let dx: Vec<Vector6<f64>> = (0..n)
            .map(|j| {
                let mut d = Vector6::zeros();
                if j < segments {
                    d += phis[j].transpose() * lambda.fixed_rows::<6>(6 * j);
                }
                if j > 0 {
                    d -= lambda.fixed_rows::<6>(6 * (j - 1));
                }
                w * d
            })
            .collect();
        let f_norm = f.norm();
        let mut alpha = 1.0;
        loop {
            let trial: Vec<Vector6<f64>> = x.iter().zip(&dx).map(|(a, d)| a - d * alpha).collect();
            match arcs.defects(&trial) {
                Ok(g) if g.norm() < f_norm || alpha <= 1.0 / 64.0 => {
                    x = trial;
                    f = g;
                    break;
                }
                Err(CoreError::Interrupted) => return Err(CoreError::Interrupted),
                _ if alpha > 1.0 / 64.0 => alpha *= 0.5,
                _ => return Err(stop("no damped step integrates".to_string())),
            }
        }
        iterations += 1;
    }
}

impl ShootingResult {
    /// Inertial states at model times `ts` (TU, inside the patch span, any order), each
    /// propagated from the patch point at or before it.
    pub fn states_at(
        &self,
        model: &EphemerisModel<'_>,
        ts: &[f64],
        tol: &Tolerances,
    ) -> Result<Vec<Vector6<f64>>> {
        let n = self.times.len();
        let (a, b) = (self.times[0], self.times[n - 1]);
        let geometry = Cr3bp::new(model.gm.mu().clamp(crate::dynamics::MIN_MU, 0.5))?;
        use rayon::prelude::*;
        ts.par_iter()
            .map(|&t| {
                ensure(t.is_finite() && t >= a && t <= b, || {
                    format!("time {t} lies outside the trajectory's span [{a}, {b}]")
                })?;
                let i = match self.times.partition_point(|&ti| ti <= t) {
                    0 => 0,
                    k => (k - 1).min(n - 2),
                };
                // Within rounding of a patch point: that point (no step to take).
                let near = |a: f64| (t - a).abs() <= 1e-12 * t.abs().max(1.0);
                if near(self.times[i]) {
                    return Ok(self.states[i]);
                }
                if near(self.times[i + 1]) {
                    return Ok(self.states[i + 1]);
                }
                let s = solve_dop853(
                    model,
                    self.times[i],
                    self.states[i],
                    t,
                    tol,
                    Some(&[t]),
                    &[],
                    &geometry,
                )?;
                ensure(s.status == Status::Finished, || s.status.message())?;
                Ok(s.y[0])
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ephemeris::{CircularMoon, Gm};

    #[test]
    fn a_periodic_cr3bp_orbit_is_already_converged_under_the_circular_moon() {
        // Under the circular ephemeris the CR3BP orbit is a solution: the seed's defects are
        // the CR3BP orbit's own (corrected to 1e-11), and Newton has (almost) nothing to do.
        let mu = 0.01215;
        let src = CircularMoon { mu, et_ref: 0.0 };
        let model = EphemerisModel::new(&src, Gm::cr3bp(mu), 0.0).unwrap();
        let sys = Cr3bp::new(mu).unwrap();
        let orbit = crate::orbits::correct_periodic(
            &sys,
            &Vector6::new(1.02950089, 0.0, -0.18680810, 0.0, -0.11898000, 0.0),
            crate::orbits::Fix::X,
            &crate::orbits::OrbitSettings::default(),
        )
        .unwrap();
        let settings = ShootingSettings {
            revolutions: 2,
            ..Default::default()
        };
        let (t, x) =
            seed_patch_points(&model, &sys, &orbit.state0, orbit.period, &settings).unwrap();
        let r = multiple_shooting(&model, &t, &x, &settings).unwrap();
        assert!(r.iterations <= 2, "{}", r.iterations);
        // The converged points stay where the CR3BP put them (the minimum-norm update moves
        // them by about the seed's defects, < 1e-9).
        for (a, b) in r.states.iter().zip(&x) {
            assert!((a - b).amax() < 1e-8);
        }
        // shoot_orbit is the seed converged.
        let c = shoot_orbit(&model, &sys, &orbit.state0, orbit.period, &settings).unwrap();
        assert_eq!(c.times.len(), 17);
        assert_eq!(c.position_defects.len(), 16);
        assert!(c
            .position_defects
            .iter()
            .all(|&d| d < settings.position_tol));
        for (a, b) in c.states.iter().zip(&r.states) {
            assert!((a - b).amax() == 0.0);
        }
    }
}
