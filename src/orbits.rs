//! Symmetric periodic orbits of the CR3BP (the L2 halo family, NRHOs among them) and the range
//! envelope of a trajectory.
//!
//! - [`correct_periodic`]: single-shooting differential correction of an orbit symmetric about
//!   the x–z plane. From (x₀, 0, z₀, 0, ẏ₀, 0) the trajectory and its state transition matrix
//!   (paper eq. `normalized_dynamics` and its linearization) are integrated to the first y = 0
//!   crossing, where a perpendicular crossing (ẋ = ż = 0) closes the orbit by the symmetry
//!   (x, y, z, t) → (x, −y, z, −t). Two of (x₀, z₀, ẏ₀) vary, the third is held.
//! - [`HaloFamily::continue_from`]: pseudo-arclength continuation of the family through a seed
//!   orbit, with a step controller, from near-planar halos down through the NRHO region; members
//!   can be searched for an exact period or perilune radius by a 1-D root search on the
//!   arclength, each trial point re-corrected (no interpolation between members).
//! - [`range_extremes`]: the extremes of r₁ and r₂ (paper eq. `r1r2`) along a trajectory, located
//!   as events dr/dt = 0, which bound the LPV parameter ρ = (r₁, r₂) of the paper's Table I.

use nalgebra::{Complex, Matrix4, Matrix6, SMatrix, Schur, Vector3, Vector4, Vector6};
use rayon::prelude::*;

use crate::dynamics::{augment_with_identity, split_augmented, Body, Cr3bp, Variational};
use crate::error::{ensure, CoreError, Result};
use crate::integration::{solve_dop853, Event, EventKind, Status, Tolerances};

/// Which initial coordinate a single-shooting correction holds fixed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fix {
    /// Hold x₀, vary (z₀, ẏ₀): suits orbits whose crossing x changes slowly along the family.
    X,
    /// Hold z₀, vary (x₀, ẏ₀).
    Z,
}

impl crate::options::Choice for Fix {
    const CHOICES: &'static [(&'static str, Self)] = &[("x", Fix::X), ("z", Fix::Z)];
    const IGNORE_CASE: bool = true;
}

/// Settings of the differential correction and of the integrations it runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrbitSettings {
    /// Convergence threshold on max(|ẋ|, |ż|) at the half-period crossing (DU/TU).
    pub tol: f64,
    /// Newton updates allowed before giving up.
    pub max_iter: usize,
    /// Integrator settings. The default rtol = atol = 1e-13 leaves the shooting map smooth to
    /// ~1e-14, so a 1e-12 residual is reachable; with 1e-12 tolerances the noise in the map
    /// (step-sequence changes between iterations) is too close to the target.
    pub integration: Tolerances,
    /// Longest time searched for the half-period crossing (TU). Halo half periods are below 2.
    pub t_max: f64,
    /// Largest Newton update (max norm, DU or DU/TU); larger ones are scaled down so that a bad
    /// guess wanders instead of jumping into a primary.
    pub max_update: f64,
}

impl Default for OrbitSettings {
    fn default() -> Self {
        Self {
            tol: 1e-12,
            max_iter: 50,
            integration: Tolerances {
                rtol: 1e-13,
                atol: 1e-13,
                max_step: f64::INFINITY,
                max_steps: 200_000,
            },
            t_max: std::f64::consts::TAU,
            max_update: 0.05,
        }
    }
}

impl OrbitSettings {
    /// Checks the settings.
    pub fn validate(&self) -> Result<()> {
        ensure(self.tol.is_finite() && self.tol > 0.0, || {
            format!("tol must be positive, got {}", self.tol)
        })?;
        ensure(self.max_iter > 0, || {
            "max_iter must be positive".to_string()
        })?;
        ensure(self.t_max.is_finite() && self.t_max > 0.0, || {
            format!("t_max must be positive, got {}", self.t_max)
        })?;
        ensure(self.max_update.is_finite() && self.max_update > 0.0, || {
            format!("max_update must be positive, got {}", self.max_update)
        })?;
        self.integration.validate()
    }
}

/// A corrected periodic orbit and its stability.
#[derive(Debug, Clone, PartialEq)]
pub struct PeriodicOrbit {
    /// Initial state on the x–z plane: (x₀, 0, z₀, 0, ẏ₀, 0).
    pub state0: Vector6<f64>,
    /// Period (TU).
    pub period: f64,
    /// Monodromy matrix Φ(T, 0), with the rank-one correction described at
    /// [`PeriodicOrbit::monodromy_defect`].
    pub monodromy: Matrix6<f64>,
    /// ‖Φ f₀ − f₀‖ / ‖f₀‖ of the integrated monodromy Φ, f₀ = f(x₀) the flow direction. For an
    /// exactly periodic orbit it is zero; integration error makes it ~1e-11. Because the
    /// eigenvalue 1 of a monodromy is a 2×2 Jordan block (the period changes along the family),
    /// that error splits the unit pair by its square root (~5e-6 for the paper's orbit at the
    /// best double-precision tolerances). [`PeriodicOrbit::monodromy`] is Φ plus the
    /// minimal-norm rank-one term (f₀ − Φ f₀) f₀ᵀ / ‖f₀‖² that restores Φ f₀ = f₀; its norm is
    /// this defect, so the matrix moves by no more than the integration error.
    pub monodromy_defect: f64,
    /// Eigenvalues of the monodromy, by decreasing modulus.
    pub eigenvalues: [Complex<f64>; 6],
    /// Largest Broucke stability index ½|λ + 1/λ| over the four nontrivial eigenvalues; above 1
    /// the orbit is unstable.
    pub stability_index: f64,
    /// Jacobi constant C = 2U − |v|².
    pub jacobi: f64,
    /// Smallest distance to the Moon over one period (DU).
    pub perilune: f64,
    /// Largest distance to the Moon over one period (DU).
    pub apolune: f64,
    /// max |x(T) − x(0)| after one period.
    pub closure_error: f64,
    /// Newton updates the correction took.
    pub iterations: usize,
    /// max(|ẋ|, |ż|) at the half-period crossing.
    pub residual: f64,
}

impl PeriodicOrbit {
    /// The mirror image under z → −z (a northern orbit from a southern one, and back). The
    /// CR3BP is symmetric under it, so the mirrored orbit is periodic with the same period,
    /// Jacobi constant, ranges and spectrum; its monodromy is S Φ S with S = diag(1,1,−1,1,1,−1).
    pub fn mirrored(&self) -> Self {
        let s = Matrix6::from_diagonal(&Vector6::new(1.0, 1.0, -1.0, 1.0, 1.0, -1.0));
        let mut out = self.clone();
        out.state0 = s * self.state0;
        out.monodromy = s * self.monodromy * s;
        out
    }
}

/// The state at the first y = 0 crossing and the STM there.
struct Crossing {
    tau: f64,
    x: Vector6<f64>,
    phi: Matrix6<f64>,
}

fn symmetric_state(x0: f64, z0: f64, vy0: f64) -> Vector6<f64> {
    Vector6::new(x0, 0.0, z0, 0.0, vy0, 0.0)
}

/// Integrates the state and STM from a state on y = 0 to the next y = 0 crossing.
fn first_crossing(sys: &Cr3bp, x0: &Vector6<f64>, s: &OrbitSettings) -> Result<Crossing> {
    let ev = Event::new(
        EventKind::Component {
            index: 1,
            value: 0.0,
        },
        0,
        1,
    )?;
    let sol = solve_dop853(
        &Variational(sys),
        0.0,
        augment_with_identity(x0),
        s.t_max,
        &s.integration,
        Some(&[]),
        &[ev],
        sys,
    )?;
    match sol.status {
        Status::TerminalEvent => {
            let (x, phi) = split_augmented(&sol.y_events[0][0]);
            Ok(Crossing {
                tau: sol.t_events[0][0],
                x,
                phi,
            })
        }
        Status::Finished => Err(CoreError::InvalidInput(format!(
            "no y = 0 crossing within t_max = {}",
            s.t_max
        ))),
        Status::Failed(m) => Err(CoreError::IntegrationFailed {
            t: f64::NAN,
            reason: m,
        }),
    }
}

/// Scales an update so that its largest component is at most `cap`.
fn capped<const N: usize>(d: nalgebra::SVector<f64, N>, cap: f64) -> nalgebra::SVector<f64, N> {
    let m = d.amax();
    if m > cap {
        d * (cap / m)
    } else {
        d
    }
}

fn check_symmetric_start(sys: &Cr3bp, x0: &Vector6<f64>) -> Result<Vector6<f64>> {
    sys.check_state(x0)?;
    // A symmetric orbit crosses y = 0 perpendicularly. Components that should be zero but carry
    // rounding (a state typed from a table) are accepted up to 1e-8 and set to zero.
    ensure(
        x0[1].abs() <= 1e-8 && x0[3].abs() <= 1e-8 && x0[5].abs() <= 1e-8,
        || {
            format!(
            "a symmetric periodic orbit starts on y = 0 with vx = vz = 0; got y = {:e}, vx = {:e}, vz = {:e}",
            x0[1], x0[3], x0[5]
        )
        },
    )?;
    ensure(x0[4].abs() > 1e-8, || {
        "vy0 must be nonzero: the orbit must cross y = 0".to_string()
    })?;
    Ok(symmetric_state(x0[0], x0[2], x0[4]))
}

/// Differential correction of a symmetric periodic orbit by single shooting to the first y = 0
/// crossing, targeting ẋ = ż = 0 there.
///
/// With δx₀ the two free initial coordinates (per `fix`) and the crossing time free, the
/// first-order change of the crossing state is Φ δx₀ + f δt with δy = 0, so
/// δ(ẋ, ż) = [Φ_{(ẋ,ż),free} − f_{(ẋ,ż)} Φ_{y,free} / ẏ] δx₀. Newton on that 2×2 system
/// converges quadratically near a halo.
pub fn correct_periodic(
    sys: &Cr3bp,
    x0: &Vector6<f64>,
    fix: Fix,
    s: &OrbitSettings,
) -> Result<PeriodicOrbit> {
    s.validate()?;
    let mut x = check_symmetric_start(sys, x0)?;
    let cols = match fix {
        Fix::X => [2, 4],
        Fix::Z => [0, 4],
    };
    let mut residual = f64::INFINITY;
    let fail = |iterations, residual, reason: String| CoreError::Convergence {
        iterations,
        residual,
        reason,
    };
    for it in 0..=s.max_iter {
        let c = first_crossing(sys, &x, s).map_err(|e| {
            let why = match e {
                // The integrator's own message says where it stopped.
                CoreError::IntegrationFailed { reason, .. } => {
                    format!("integration failed: {reason}")
                }
                other => other.to_string(),
            };
            fail(it, residual, why)
        })?;
        residual = c.x[3].abs().max(c.x[5].abs());
        if residual < s.tol {
            return finish(sys, &x, 2.0 * c.tau, it, residual, s);
        }
        if it == s.max_iter {
            break;
        }
        let f = sys.eom(&c.x);
        let vy = c.x[4];
        if vy.abs() < 1e-12 {
            return Err(fail(
                it,
                residual,
                "the crossing is tangent to y = 0 (vy = 0)".into(),
            ));
        }
        let rows = [3, 5];
        let d = nalgebra::Matrix2::from_fn(|i, j| {
            c.phi[(rows[i], cols[j])] - f[rows[i]] * c.phi[(1, cols[j])] / vy
        });
        let step = d
            .lu()
            .solve(&nalgebra::Vector2::new(-c.x[3], -c.x[5]))
            .filter(|v| v.iter().all(|e| e.is_finite()))
            .ok_or_else(|| fail(it, residual, "singular correction matrix".into()))?;
        let step = capped(step, s.max_update);
        x[cols[0]] += step[0];
        x[cols[1]] += step[1];
        if sys.check_state(&x).is_err() {
            return Err(fail(
                it + 1,
                residual,
                "the update reached a primary".into(),
            ));
        }
    }
    Err(fail(s.max_iter, residual, "iteration limit reached".into()))
}

/// Eigenvalues of a 6×6 matrix by decreasing modulus, or an error if the QR iteration fails.
pub fn eigenvalues6(m: &Matrix6<f64>) -> Result<[Complex<f64>; 6]> {
    ensure(m.iter().all(|v| v.is_finite()), || {
        "matrix must be finite".to_string()
    })?;
    let schur = Schur::try_new(*m, f64::EPSILON, 10_000).ok_or_else(|| CoreError::Convergence {
        iterations: 10_000,
        residual: f64::NAN,
        reason: "Schur decomposition of the monodromy did not converge".into(),
    })?;
    let ev = schur.complex_eigenvalues();
    let mut out: [Complex<f64>; 6] = std::array::from_fn(|i| ev[i]);
    out.sort_by(|a, b| {
        b.norm()
            .partial_cmp(&a.norm())
            .unwrap_or(std::cmp::Ordering::Equal)
            .then(b.im.partial_cmp(&a.im).unwrap_or(std::cmp::Ordering::Equal))
    });
    Ok(out)
}

/// Largest ½|λ + 1/λ| over the eigenvalues other than the two closest to 1.
fn stability_index(ev: &[Complex<f64>; 6]) -> f64 {
    let mut idx: Vec<usize> = (0..6).collect();
    idx.sort_by(|&a, &b| {
        (ev[a] - 1.0)
            .norm()
            .partial_cmp(&(ev[b] - 1.0).norm())
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    idx[2..]
        .iter()
        .map(|&i| 0.5 * (ev[i] + ev[i].inv()).norm())
        .fold(0.0, f64::max)
}

/// Integrates one period from a corrected state: monodromy, closure, Moon-range extremes.
fn finish(
    sys: &Cr3bp,
    x0: &Vector6<f64>,
    period: f64,
    iterations: usize,
    residual: f64,
    s: &OrbitSettings,
) -> Result<PeriodicOrbit> {
    let ev = Event::new(EventKind::RangeRate { body: Body::Moon }, 0, 0)?;
    let sol = solve_dop853(
        &Variational(sys),
        0.0,
        augment_with_identity(x0),
        period,
        &s.integration,
        Some(&[period]),
        &[ev],
        sys,
    )?
    .finished(0.0)?;
    let (xt, phi) = split_augmented(&sol.y[0]);
    let r2 = |x: &Vector6<f64>| sys.ranges(x).1;
    let (mut rmin, mut rmax) = (r2(x0).min(r2(&xt)), r2(x0).max(r2(&xt)));
    for y in &sol.y_events[0] {
        let r = r2(&y.fixed_rows::<6>(0).into_owned());
        rmin = rmin.min(r);
        rmax = rmax.max(r);
    }
    let f0 = sys.eom(x0);
    let defect_vec = f0 - phi * f0;
    let monodromy = phi + defect_vec * f0.transpose() / f0.norm_squared();
    let eigenvalues = eigenvalues6(&monodromy)?;
    Ok(PeriodicOrbit {
        state0: *x0,
        period,
        monodromy,
        monodromy_defect: defect_vec.norm() / f0.norm(),
        eigenvalues,
        stability_index: stability_index(&eigenvalues),
        jacobi: sys.jacobi(x0),
        perilune: rmin,
        apolune: rmax,
        closure_error: (xt - x0).amax(),
        iterations,
        residual,
    })
}

/// Extremes of the ranges to the Earth (r₁) and the Moon (r₂) along a trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeExtremes {
    /// Smallest r₁.
    pub r1_min: f64,
    /// Largest r₁.
    pub r1_max: f64,
    /// Smallest r₂.
    pub r2_min: f64,
    /// Largest r₂.
    pub r2_max: f64,
}

/// Extremes of r₁ and r₂ over [0, `duration`] from `x0`: the zeros of r·ṙ located as events
/// (Brent on the 7th-order dense output, so to ~1e-15 in time, not limited by any sampling),
/// together with the two end points of the span.
pub fn range_extremes(
    sys: &Cr3bp,
    x0: &Vector6<f64>,
    duration: f64,
    tol: &Tolerances,
) -> Result<RangeExtremes> {
    sys.check_state(x0)?;
    ensure(duration.is_finite() && duration > 0.0, || {
        format!("duration must be positive and finite, got {duration}")
    })?;
    let events = [
        Event::new(EventKind::RangeRate { body: Body::Earth }, 0, 0)?,
        Event::new(EventKind::RangeRate { body: Body::Moon }, 0, 0)?,
    ];
    let sol = solve_dop853(
        sys,
        0.0,
        *x0,
        duration,
        tol,
        Some(&[duration]),
        &events,
        sys,
    )?
    .finished(0.0)?;
    let ends = [*x0, sol.y[0]];
    let mut out = RangeExtremes {
        r1_min: f64::INFINITY,
        r1_max: 0.0,
        r2_min: f64::INFINITY,
        r2_max: 0.0,
    };
    let mut take1 = |r: f64| {
        out.r1_min = out.r1_min.min(r);
        out.r1_max = out.r1_max.max(r);
    };
    for x in ends.iter().chain(sol.y_events[0].iter()) {
        take1(sys.ranges(x).0);
    }
    for x in ends.iter().chain(sol.y_events[1].iter()) {
        let r = sys.ranges(x).1;
        out.r2_min = out.r2_min.min(r);
        out.r2_max = out.r2_max.max(r);
    }
    Ok(out)
}

// ---------------------------------------------------------------------------------------------
// Continuation

/// Settings of the pseudo-arclength continuation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContinuationSettings {
    /// Correction and integration settings for every member.
    pub orbit: OrbitSettings,
    /// First arclength step, in the unknowns u = (x₀, z₀, ẏ₀, T/2).
    pub ds0: f64,
    /// The controller never goes below this step; reaching it ends a branch.
    pub ds_min: f64,
    /// Nor above this one; it sets how densely the family is sampled.
    pub ds_max: f64,
    /// Newton iterations allowed per member before the step is halved.
    pub max_newton: usize,
    /// Cap on the number of members of each branch (ascending and descending).
    pub max_members: usize,
    /// The descending branch stops once the perilune radius falls below this (DU).
    pub perilune_min: f64,
    /// The ascending branch stops once |z₀| falls below this (DU): near-planar halos, close to
    /// the bifurcation from the planar Lyapunov family.
    pub z_planar: f64,
}

impl Default for ContinuationSettings {
    fn default() -> Self {
        Self {
            // Members are corrected to 1e-11: near the lowest perilunes velocities reach 2-3
            // DU/TU and the shooting map's integration noise approaches 1e-12 in absolute terms.
            orbit: OrbitSettings {
                tol: 1e-11,
                ..Default::default()
            },
            ds0: 2e-3,
            ds_min: 1e-7,
            ds_max: 1.5e-2,
            max_newton: 8,
            max_members: 1000,
            // 1 800 km: just above the Moon's mean radius (1 737.4 km).
            perilune_min: 1_800.0 / 384_400.0,
            z_planar: 5e-3,
        }
    }
}

impl ContinuationSettings {
    /// Checks the settings.
    pub fn validate(&self) -> Result<()> {
        self.orbit.validate()?;
        ensure(
            self.ds_min > 0.0
                && self.ds_min <= self.ds0
                && self.ds0 <= self.ds_max
                && self.ds_max.is_finite(),
            || {
                format!(
                    "need 0 < ds_min <= ds0 <= ds_max < inf, got {}, {}, {}",
                    self.ds_min, self.ds0, self.ds_max
                )
            },
        )?;
        ensure(self.max_newton > 0, || {
            "max_newton must be positive".to_string()
        })?;
        ensure(self.max_members > 0, || {
            "max_members must be positive".to_string()
        })?;
        ensure(
            self.perilune_min.is_finite() && self.perilune_min > 0.0,
            || format!("perilune_min must be positive, got {}", self.perilune_min),
        )?;
        ensure(self.z_planar.is_finite() && self.z_planar >= 0.0, || {
            format!("z_planar must be non-negative, got {}", self.z_planar)
        })
    }
}

/// A point of the family in the continuation unknowns and its unit tangent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FamilyPoint {
    /// u = (x₀, z₀, ẏ₀, T/2).
    pub u: Vector4<f64>,
    /// Unit tangent of the family at u, pointing from the near-planar end to the NRHO end.
    pub tangent: Vector4<f64>,
    /// Residual max(|y|, |ẋ|, |ż|) at T/2.
    pub residual: f64,
}

/// The L2 halo family as computed by continuation: points ordered from the near-planar end
/// (long periods) to the low-perilune end, and the finished orbits.
#[derive(Debug, Clone)]
pub struct HaloFamily {
    /// Continuation points, one per member.
    pub points: Vec<FamilyPoint>,
    /// The members (southern if the seed is southern).
    pub members: Vec<PeriodicOrbit>,
    /// Index of the seed among the members.
    pub seed_index: usize,
    /// Why the near-planar end stopped.
    pub stop_ascending: String,
    /// Why the low-perilune end stopped.
    pub stop_descending: String,
}

/// Residuals F(u) = (y, ẋ, ż) at t = T/2 from (x₀, 0, z₀, 0, ẏ₀, 0), their Jacobian (3×4) and
/// the state at T/2.
fn shoot_fixed(
    sys: &Cr3bp,
    u: &Vector4<f64>,
    s: &OrbitSettings,
) -> Result<(Vector3<f64>, SMatrix<f64, 3, 4>, Vector6<f64>)> {
    let tau = u[3];
    ensure(tau.is_finite() && tau > 0.0 && tau <= s.t_max, || {
        format!("half period {tau} outside (0, t_max]")
    })?;
    let x0 = symmetric_state(u[0], u[1], u[2]);
    sys.check_state(&x0)?;
    let sol = solve_dop853(
        &Variational(sys),
        0.0,
        augment_with_identity(&x0),
        tau,
        &s.integration,
        Some(&[tau]),
        &[],
        sys,
    )?
    .finished(0.0)?;
    let (x, phi) = split_augmented(&sol.y[0]);
    let f = sys.eom(&x);
    let rows = [1, 3, 5];
    let cols = [0, 2, 4];
    let df = SMatrix::<f64, 3, 4>::from_fn(|i, j| {
        if j < 3 {
            phi[(rows[i], cols[j])]
        } else {
            f[rows[i]]
        }
    });
    Ok((Vector3::new(x[1], x[3], x[5]), df, x))
}

/// The unit null vector of a full-rank 3×4 matrix: its components are the signed 3×3 minors
/// (the generalized cross product of the three rows).
fn null_vector(df: &SMatrix<f64, 3, 4>) -> Result<Vector4<f64>> {
    let mut n = Vector4::zeros();
    for j in 0..4 {
        let keep: Vec<usize> = (0..4).filter(|&k| k != j).collect();
        let m = nalgebra::Matrix3::from_fn(|r, c| df[(r, keep[c])]);
        n[j] = if j % 2 == 0 {
            m.determinant()
        } else {
            -m.determinant()
        };
    }
    let norm = n.norm();
    ensure(norm.is_finite() && norm > 0.0, || {
        "the family's Jacobian is rank deficient (a bifurcation?)".to_string()
    })?;
    Ok(n / norm)
}

/// A point corrected onto the family.
struct Corrected {
    /// The unknowns u = (x₀, z₀, ẏ₀, T/2).
    u: Vector4<f64>,
    /// Newton iterations used.
    iterations: usize,
    /// ∂F/∂u at the solution.
    df: SMatrix<f64, 3, 4>,
    /// The state at T/2.
    x_half: Vector6<f64>,
    /// max |F| at the solution.
    residual: f64,
}

/// Pseudo-arclength corrector: solves F(u) = 0 and tᵀ(u − u_base) = ds by Newton from
/// u_base + ds t.
fn correct_arclength(
    sys: &Cr3bp,
    base: &FamilyPoint,
    ds: f64,
    s: &ContinuationSettings,
) -> Result<Corrected> {
    let t = base.tangent;
    let mut u = base.u + t * ds;
    let mut residual = f64::INFINITY;
    for it in 0..=s.max_newton {
        let (f, df, xh) = shoot_fixed(sys, &u, &s.orbit).map_err(|e| CoreError::Convergence {
            iterations: it,
            residual,
            reason: e.to_string(),
        })?;
        residual = f.amax();
        if residual < s.orbit.tol {
            return Ok(Corrected {
                u,
                iterations: it,
                df,
                x_half: xh,
                residual,
            });
        }
        if it == s.max_newton {
            break;
        }
        let mut j = Matrix4::zeros();
        j.fixed_view_mut::<3, 4>(0, 0).copy_from(&df);
        j.fixed_view_mut::<1, 4>(3, 0).copy_from(&t.transpose());
        let g = Vector4::new(f[0], f[1], f[2], t.dot(&(u - base.u)) - ds);
        let d = j
            .lu()
            .solve(&(-g))
            .filter(|v| v.iter().all(|e| e.is_finite()))
            .ok_or_else(|| CoreError::Convergence {
                iterations: it,
                residual,
                reason: "singular continuation Jacobian".into(),
            })?;
        u += capped(d, s.orbit.max_update);
    }
    Err(CoreError::Convergence {
        iterations: s.max_newton,
        residual,
        reason: "continuation corrector did not converge".into(),
    })
}

/// Which end of the family a branch runs to.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Branch {
    /// Towards near-planar halos (the half period grows).
    Ascending,
    /// Towards low perilunes (the half period shrinks).
    Descending,
}

fn perilune_proxy(sys: &Cr3bp, u: &Vector4<f64>, xh: &Vector6<f64>) -> f64 {
    // Both y = 0 crossings are extrema of r₂ (there r·v = y ẏ = 0); on the halo family the
    // perilune is one of them.
    sys.ranges(&symmetric_state(u[0], u[1], u[2]))
        .1
        .min(sys.ranges(xh).1)
}

/// Runs one branch from `start`, whose tangent already points the way to go.
fn run_branch(
    sys: &Cr3bp,
    start: FamilyPoint,
    branch: Branch,
    s: &ContinuationSettings,
) -> (Vec<FamilyPoint>, String) {
    let mut out = Vec::new();
    let mut cur = start;
    let mut ds = s.ds0;
    let mut last_perilune = f64::INFINITY;
    // The family stays on its side of the x–y plane: a step that lands at z0 of the other sign
    // has jumped past the bifurcation with the planar Lyapunov family into the mirror family,
    // and is retried shorter (so the branch ends with |z0| < z_planar on the seed's side).
    let side = start.u[1].signum();
    // Successive tangents may turn by at most ~25°: a larger turn means the step jumped across
    // a fold or onto another branch.
    const MIN_COS: f64 = 0.9;
    while out.len() < s.max_members {
        let attempt = correct_arclength(sys, &cur, ds, s).and_then(|c| {
            let mut t = null_vector(&c.df)?;
            if t.dot(&cur.tangent) < 0.0 {
                t = -t;
            }
            Ok((c, t))
        });
        match attempt {
            Ok((
                Corrected {
                    u,
                    iterations: it,
                    x_half: xh,
                    residual,
                    ..
                },
                t,
            )) if t.dot(&cur.tangent) >= MIN_COS && u[1] * side > 0.0 => {
                let rp = perilune_proxy(sys, &u, &xh);
                let z0 = u[1];
                cur = FamilyPoint {
                    u,
                    tangent: t,
                    residual,
                };
                out.push(cur);
                match branch {
                    Branch::Ascending if z0.abs() < s.z_planar => {
                        return (
                            out,
                            format!("|z0| = {:.3e} below z_planar (near-planar halo)", z0.abs()),
                        )
                    }
                    Branch::Descending if rp < s.perilune_min => {
                        return (out, format!("perilune {rp:.5e} DU below perilune_min"))
                    }
                    Branch::Descending if rp > last_perilune => {
                        return (
                            out,
                            "perilune radius passed its minimum along the family".to_string(),
                        )
                    }
                    _ => {}
                }
                last_perilune = rp;
                if it <= 2 {
                    ds = (ds * 1.5).min(s.ds_max);
                } else if it >= 5 {
                    ds = (ds * 0.6).max(s.ds_min);
                }
            }
            _ => {
                if ds <= s.ds_min {
                    return (
                        out,
                        format!(
                            "step fell to ds_min = {:e} (a fold or a bifurcation)",
                            s.ds_min
                        ),
                    );
                }
                ds = (ds * 0.5).max(s.ds_min);
            }
        }
    }
    (out, format!("max_members = {} reached", s.max_members))
}

/// A scalar along the family to hit exactly.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FamilyTarget {
    /// Period (TU).
    Period(f64),
    /// Perilune radius (DU).
    Perilune(f64),
}

/// What a family search targets, by name ([`FamilyTarget::new`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TargetKind {
    /// [`FamilyTarget::Period`].
    Period,
    /// [`FamilyTarget::Perilune`].
    Perilune,
}

impl crate::options::Choice for TargetKind {
    const CHOICES: &'static [(&'static str, Self)] = &[
        ("period", TargetKind::Period),
        ("perilune", TargetKind::Perilune),
    ];
}

impl FamilyTarget {
    /// The target of this kind at `value`.
    pub fn new(kind: TargetKind, value: f64) -> Self {
        match kind {
            TargetKind::Period => FamilyTarget::Period(value),
            TargetKind::Perilune => FamilyTarget::Perilune(value),
        }
    }
}

impl HaloFamily {
    /// Continues the family through a seed state (corrected first, with x₀ fixed) in both
    /// directions: towards near-planar halos until |z₀| < `z_planar`, and towards low perilunes
    /// until the perilune falls below `perilune_min` or stops decreasing. Members are ordered
    /// from the near-planar end to the low-perilune end; their monodromies and ranges are
    /// computed in parallel.
    pub fn continue_from(
        sys: &Cr3bp,
        seed: &Vector6<f64>,
        s: &ContinuationSettings,
    ) -> Result<Self> {
        s.validate()?;
        let orbit = correct_periodic(sys, seed, Fix::X, &s.orbit)?;
        let u0 = Vector4::new(
            orbit.state0[0],
            orbit.state0[2],
            orbit.state0[4],
            0.5 * orbit.period,
        );
        let (_, df, _) = shoot_fixed(sys, &u0, &s.orbit)?;
        let mut t0 = null_vector(&df)?;
        // Orient from the near-planar end (long half period) to the NRHO end.
        if t0[3] > 0.0 {
            t0 = -t0;
        }
        let seed_point = FamilyPoint {
            u: u0,
            tangent: t0,
            residual: orbit.residual,
        };
        let up_start = FamilyPoint {
            tangent: -t0,
            ..seed_point
        };
        let (up, stop_ascending) = run_branch(sys, up_start, Branch::Ascending, s);
        let (down, stop_descending) = run_branch(sys, seed_point, Branch::Descending, s);
        let mut points: Vec<FamilyPoint> = up
            .into_iter()
            .rev()
            .map(|p| FamilyPoint {
                tangent: -p.tangent,
                ..p
            })
            .collect();
        let seed_index = points.len();
        points.push(seed_point);
        points.extend(down);
        let members = points
            .par_iter()
            .map(|p| {
                finish(
                    sys,
                    &symmetric_state(p.u[0], p.u[1], p.u[2]),
                    2.0 * p.u[3],
                    0,
                    p.residual,
                    &s.orbit,
                )
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            points,
            members,
            seed_index,
            stop_ascending,
            stop_descending,
        })
    }

    fn value(&self, target: FamilyTarget, o: &PeriodicOrbit) -> f64 {
        match target {
            FamilyTarget::Period(p) => o.period - p,
            FamilyTarget::Perilune(r) => o.perilune - r,
        }
    }

    /// The member hitting `target` exactly: the first pair of neighbouring members that
    /// brackets it is refined by the Illinois variant of regula falsi on the arclength from the
    /// first of them, each trial point corrected onto the family (no interpolation). Stops when
    /// the period is within 1e-11 TU (4 µs) or the perilune within 1e-11 DU (4 mm).
    pub fn search(
        &self,
        sys: &Cr3bp,
        target: FamilyTarget,
        s: &ContinuationSettings,
    ) -> Result<PeriodicOrbit> {
        s.validate()?;
        let goal = match target {
            FamilyTarget::Period(p) | FamilyTarget::Perilune(p) => p,
        };
        ensure(goal.is_finite() && goal > 0.0, || {
            format!("the target must be positive and finite, got {goal}")
        })?;
        let g: Vec<f64> = self.members.iter().map(|o| self.value(target, o)).collect();
        if let Some(k) = g.iter().position(|v| *v == 0.0) {
            return Ok(self.members[k].clone());
        }
        let i = (0..g.len().saturating_sub(1))
            .find(|&i| g[i] * g[i + 1] < 0.0)
            .ok_or_else(|| {
                let vals: Vec<f64> = g.iter().map(|v| v + goal).collect();
                let lo = vals.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = vals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                CoreError::InvalidInput(format!(
                    "target {goal} lies outside the family's range [{lo}, {hi}]"
                ))
            })?;
        let base = self.points[i];
        let s_end = base.tangent.dot(&(self.points[i + 1].u - base.u));
        let (mut a, mut ga, mut b, mut gb) = (0.0, g[i], s_end, g[i + 1]);
        let tol = 1e-11;
        let mut side = 0i8;
        let mut last = f64::INFINITY;
        for it in 0..100 {
            let mut m = b - gb * (b - a) / (gb - ga);
            if !(m > a.min(b) && m < a.max(b)) {
                m = 0.5 * (a + b);
            }
            let c = correct_arclength(sys, &base, m, s)?;
            let u = c.u;
            let orbit = finish(
                sys,
                &symmetric_state(u[0], u[1], u[2]),
                2.0 * u[3],
                0,
                c.residual,
                &s.orbit,
            )?;
            let gm = self.value(target, &orbit);
            last = gm.abs();
            if gm.abs() < tol {
                return Ok(PeriodicOrbit {
                    iterations: it + 1,
                    ..orbit
                });
            }
            if (b - a).abs() < 1e-15 {
                break;
            }
            if (gm > 0.0) == (gb > 0.0) {
                b = m;
                gb = gm;
                if side == 1 {
                    ga *= 0.5;
                }
                side = 1;
            } else {
                a = m;
                ga = gm;
                if side == -1 {
                    gb *= 0.5;
                }
                side = -1;
            }
        }
        Err(CoreError::Convergence {
            iterations: 100,
            residual: last,
            reason: "family search did not converge".into(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::MU_EARTH_MOON;

    fn paper_state() -> Vector6<f64> {
        Vector6::new(1.02950089, 0.0, -0.18680810, 0.0, -0.11898000, 0.0)
    }

    fn sys() -> Cr3bp {
        Cr3bp::new(MU_EARTH_MOON).unwrap()
    }

    #[test]
    fn paper_orbit_corrects_and_closes() {
        let o =
            correct_periodic(&sys(), &paper_state(), Fix::X, &OrbitSettings::default()).unwrap();
        assert!(o.iterations <= 5, "{} iterations", o.iterations);
        assert!(o.residual < 1e-12);
        // DOMAIN reference: T ≈ 1.60995 TU.
        assert!((o.period - 1.60995).abs() < 1e-5, "{}", o.period);
        assert!(o.closure_error < 1e-9, "{}", o.closure_error);
        // Moduli 2.63 and 0.380, reciprocal; the unit pair at 1 after the rank-one correction.
        assert!((o.eigenvalues[0].norm() - 2.63).abs() < 0.01);
        assert!((o.eigenvalues[5].norm() - 0.380).abs() < 0.001);
        assert!((o.eigenvalues[0].norm() * o.eigenvalues[5].norm() - 1.0).abs() < 1e-8);
        let near_one = o
            .eigenvalues
            .iter()
            .filter(|l| (**l - 1.0).norm() < 1e-6)
            .count();
        assert_eq!(near_one, 2, "{:?}", o.eigenvalues);
        assert!(o.monodromy_defect < 1e-9, "{}", o.monodromy_defect);
    }

    #[test]
    fn fix_z_reaches_a_nearby_orbit() {
        let o =
            correct_periodic(&sys(), &paper_state(), Fix::Z, &OrbitSettings::default()).unwrap();
        assert_eq!(o.state0[2], paper_state()[2]);
        assert!(o.closure_error < 1e-9);
    }

    #[test]
    fn iteration_limit_is_a_convergence_error() {
        let s = OrbitSettings {
            max_iter: 1,
            ..Default::default()
        };
        match correct_periodic(&sys(), &paper_state(), Fix::X, &s) {
            Err(CoreError::Convergence {
                iterations: 1,
                residual,
                ..
            }) => assert!(residual > 1e-12),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn asymmetric_start_is_rejected() {
        let mut x = paper_state();
        x[3] = 0.1;
        assert!(matches!(
            correct_periodic(&sys(), &x, Fix::X, &OrbitSettings::default()),
            Err(CoreError::InvalidInput(_))
        ));
    }

    #[test]
    fn null_vector_is_orthogonal_to_rows() {
        let m = SMatrix::<f64, 3, 4>::from_row_slice(&[
            1.0, 2.0, 0.5, -1.0, 0.0, 1.0, 3.0, 2.0, 4.0, -1.0, 1.0, 0.0,
        ]);
        let n = null_vector(&m).unwrap();
        assert!((m * n).amax() < 1e-14);
        assert!((n.norm() - 1.0).abs() < 1e-15);
    }

    #[test]
    fn range_extremes_of_paper_orbit() {
        let o =
            correct_periodic(&sys(), &paper_state(), Fix::X, &OrbitSettings::default()).unwrap();
        let e = range_extremes(&sys(), &o.state0, o.period, &Tolerances::default()).unwrap();
        // DOMAIN reference values (5 significant figures).
        assert!(
            (e.r1_min - 0.99942).abs() < 1e-5 && (e.r1_max - 1.05827).abs() < 1e-5,
            "{e:?}"
        );
        assert!(
            (e.r2_min - 0.011692).abs() < 1e-6 && (e.r2_max - 0.19140).abs() < 1e-5,
            "{e:?}"
        );
        assert!((e.r2_min - o.perilune).abs() < 1e-12 && (e.r2_max - o.apolune).abs() < 1e-12);
    }

    #[test]
    fn mirrored_orbit_is_periodic() {
        let o =
            correct_periodic(&sys(), &paper_state(), Fix::X, &OrbitSettings::default()).unwrap();
        let m = o.mirrored();
        let again = correct_periodic(&sys(), &m.state0, Fix::X, &OrbitSettings::default()).unwrap();
        assert_eq!(again.iterations, 0);
        assert!((again.period - o.period).abs() < 1e-12);
    }

    #[test]
    fn small_family_is_smooth_and_searchable() {
        let s = ContinuationSettings {
            max_members: 15,
            ds_max: 1e-2,
            ..Default::default()
        };
        let fam = HaloFamily::continue_from(&sys(), &paper_state(), &s).unwrap();
        assert!(fam.members.len() >= 10);
        for w in fam.members.windows(2) {
            // Ordered from long to short periods.
            assert!(w[1].period < w[0].period);
            assert!((w[1].jacobi - w[0].jacobi).abs() < 0.02);
        }
        // A coarse step must not jump past the bifurcation into the northern family.
        let coarse = ContinuationSettings {
            ds_max: 2e-2,
            ..Default::default()
        };
        let fam2 = HaloFamily::continue_from(&sys(), &paper_state(), &coarse).unwrap();
        assert!(fam2.members.iter().all(|m| m.state0[2] < 0.0));
        assert!(fam2.members[0].state0[2].abs() < coarse.z_planar);
        let target = 1.55;
        let o = fam
            .search(&sys(), FamilyTarget::Period(target), &s)
            .unwrap();
        assert!((o.period - target).abs() < 1e-11);
        assert!(o.closure_error < 1e-9);
    }
}
