//! Gain scheduling on the viewing geometry: an H2 (guaranteed-cost) observer whose gain L(θ)
//! follows the lines of sight (the schedule θ and the gain: `scheduled_gain`).
//!
//! What a Kalman gain follows along the orbit is not the ranges but the geometry: the loop's
//! innovation noise is the bearing noise across each line of sight plus the (much larger)
//! error of the triangulated range along it (`sensing.range_noise`), so the information of
//! channel k is a I − b uₖuₖᵀ. The model is affine in the entries of uₖuₖᵀ, so the schedule θ
//! is made of them (their principal directions along the orbit, `scheduled_gain`).
//!
//! THE CERTIFICATE. The innovation-noise intensity is bounded by N(θ)⁻¹, N(θ) = N₀ + Σ θᵢ Nᵢ
//! affine (checked along the orbit in Python). With P(θ) = P₀ + Σ θᵢ Pᵢ ≻ 0, Y(θ) = P(θ) L(θ)
//! = Y₀ + Σ θᵢ Yᵢ, Ṗ = Σ θ̇ᵢ Pᵢ and
//!
//! ```text
//! ⎡ He(P(θ)A(ρ) + Y(θ)C_y(ρ)) + Ṗ   P(θ)B_w   Y(θ)  ⎤
//! ⎢              *                    −I       0    ⎥ ≺ 0,   [Z, C_z; C_zᵀ, P(θ)] ≻ 0,
//! ⎣              *                     *     −N(θ)  ⎦
//! ```
//!
//! the Schur complement is He(P A_cl) + Ṗ + P B_w B_wᵀ P + Y N⁻¹ Yᵀ ≺ 0, i.e. X = P(θ(t))⁻¹
//! satisfies Ẋ ≻ A_cl X + X A_clᵀ + B_w B_wᵀ + L N⁻¹ Lᵀ: the error covariance Σ obeys the same
//! equation with equality, so X − Σ stays positive once it is, and the error covariance stays
//! below P(θ)⁻¹ and the position's below Z, for any trajectory of ρ in the range polytope, θ in
//! the box and θ̇ in the rate box. The matrix is affine in (θ, θ̇) for fixed ρ (A and C_y do
//! not depend on θ, P and Y are affine in it, so no product θᵢθⱼ appears and no
//! multi-convexity condition is needed) and affine in the range parameters for fixed (θ, θ̇):
//! the vertex triples (range polytope × θ box × θ̇ box) suffice (Apkarian & Gahinet's affine
//! quadratic stability). With one constant P (no rate bounds, Pᵢ = 0) the certificate holds
//! for arbitrarily fast θ and L(θ) = P⁻¹Y(θ) is affine; with P(θ), L(θ) = P(θ)⁻¹Y(θ) is
//! rational and the observer solves with P(θ) at each sample (`ScheduledGain::rational`).
//!
//! THE COST WITH P(θ). One Z ≽ C_z P(θ)⁻¹ C_zᵀ on the whole box is a worst case over θ, and
//! the constant P nearly attains it (the hardest corner binds; P(θ) buys 0.01 % there). With
//! P(θ) the bound follows θ instead: Z(θ) = Z₀ + Σ θᵢ Zᵢ with [Z(θ), C_z; C_zᵀ, P(θ)] ≻ 0 at the
//! corners (affine, so on the box) bounds the position covariance at each instant by Z(θ(t)),
//! and its time average along the orbit by tr Z(θ̄), θ̄ the orbit's mean θ (linear in θ): the
//! RMS the loop reports. That is what is minimized; max over the corners of tr Z(θ) is the
//! instantaneous worst case (`worst_bound`).
//!
//! THE INFORMATION FIT ([`fit_information`]). N(θ) is the affine information below the loop's
//! at the orbit's samples: maximize Σ_k tr(S̃_k N(θ_k)) (each sample's fraction of information
//! kept, S̃_k its innovation intensity) subject to N(θ_k) ≼ S̃_k⁻¹ at every sample and
//! N(c) ≽ N_base at the box's corners c (so N ≽ N_base ≻ 0 on the box and the scheduled bound
//! is at most the constant design's). Linear in (N₀, …, Nₘ); `schedule_geometry` balances the
//! data and re-checks the result.
//!
//! Posed in the units of `guaranteed_cost` (H2_SCALE): P̃ = h² T P T, time by ω (so Ṗ enters
//! as Σ (θ̇ᵢ/ω) P̃ᵢ), Ñ = h²η²N/ω; and back Pᵢ = T⁻¹P̃ᵢT⁻¹/h², Yᵢ = (ω/η) T⁻¹Ỹᵢ/h² (so that
//! P(θ)⁻¹Y(θ) = (ω/η) T P̃(θ)⁻¹ Ỹ(θ)), Lᵢ = (ω/η) T P̃⁻¹ Ỹᵢ for a constant P.

use nalgebra::{DMatrix, DVector, Matrix3, Matrix6};

use crate::error::{ensure, CoreError, Result};
use crate::guaranteed_cost::{over_scales, prior_h2_scale};
use crate::lmi::{BlockExpr, LmiProblem, Sense, SolveSettings};
use crate::model::{LpvModel, RangeBox, Theta};
use crate::scheduled_gain::{check_terms, Schedule, ScheduledGain};
use crate::scheduled_lmis::{rate_box_corners, solve, Parameters};
use crate::synthesis::{ScaledProblem, Scaling, SynthesisOptions};

/// The information fit of the module notes on balanced data: θ at the samples, their
/// intensity S̃_k, the box's corners and the constant information the corners must exceed. Returns N₀, …, Nₘ and Clarabel's status; an error when the solve
/// fails (the caller falls back to the constant information).
pub fn fit_information(
    theta: &[Vec<f64>],
    intensity: &[Matrix6<f64>],
    corners: &[Vec<f64>],
    base: &Matrix6<f64>,
    settings: &SolveSettings,
) -> Result<(Vec<Matrix6<f64>>, String)> {
    let k = theta.len();
    ensure(k > 0 && intensity.len() == k, || {
        format!(
            "fit_information needs as many θ as intensity samples, got {k} and {}",
            intensity.len()
        )
    })?;
    let m = theta[0].len();
    ensure(
        theta
            .iter()
            .chain(corners)
            .all(|t| t.len() == m && t.iter().all(|v| v.is_finite())),
        || format!("every θ and corner must have {m} finite entries"),
    )?;
    let finite = |a: &Matrix6<f64>| a.iter().all(|v| v.is_finite());
    ensure(intensity.iter().all(finite) && finite(base), || {
        "the intensities and base must be finite".to_string()
    })?;
    let d = |a: &Matrix6<f64>| DMatrix::from_iterator(6, 6, a.iter().copied());
    let mut pb = LmiProblem::new();
    let n: Vec<_> = (0..=m).map(|_| pb.symmetric(6)).collect();
    // N(w) with sign s: s (N₀ + Σ wᵢ Nᵢ) added to an expression's only block.
    let affine = |e: &mut BlockExpr, w: &[f64], s: f64| -> Result<()> {
        e.symmetric_var(0, n[0], s)?;
        for (i, wi) in w.iter().enumerate() {
            if *wi != 0.0 {
                e.symmetric_var(0, n[i + 1], s * wi)?;
            }
        }
        Ok(())
    };
    for (j, (th, s)) in theta.iter().zip(intensity).enumerate() {
        // N(θ_k) ≼ S̃_k⁻¹ posed as I − Lᵀ N(θ_k) L ≽ 0 with S̃_k = L Lᵀ: every sample's
        // constraint is then of order one, where S̃_k⁻¹ − N(θ_k) spans the samples' seven
        // decades of information (both solvers ended 2–3 % outside it, measured).
        let l = nalgebra::Cholesky::new((s + s.transpose()) * 0.5)
            .ok_or_else(|| {
                CoreError::InvalidInput(format!("intensity {j} is not positive definite"))
            })?
            .l();
        let (lt, ld) = (d(&l.transpose()), d(&l));
        let mut e = BlockExpr::new(&[6]);
        e.constant(0, 0, &DMatrix::identity(6, 6))?;
        // He(½ Lᵀ N L) = Lᵀ N L for a symmetric N.
        e.product(0, 0, &(&lt * -0.5), n[0], &ld)?;
        for (i, wi) in th.iter().enumerate() {
            if *wi != 0.0 {
                e.product(0, 0, &(&lt * (-0.5 * wi)), n[i + 1], &ld)?;
            }
        }
        pb.constrain(&format!("sample {j}"), e, Sense::PositiveDefinite, 0.0)?;
    }
    for (j, c) in corners.iter().enumerate() {
        let mut e = BlockExpr::new(&[6]);
        e.constant(0, 0, &(-d(&((base + base.transpose()) * 0.5))))?;
        affine(&mut e, c, 1.0)?;
        pb.constrain(&format!("corner {j}"), e, Sense::PositiveDefinite, 0.0)?;
    }
    // Σ_k tr(S̃_k N(θ_k)) = tr((Σ S̃_k) N₀) + Σᵢ tr((Σ θ_ki S̃_k) Nᵢ), maximized.
    for i in 0..=m {
        let mut c = Matrix6::<f64>::zeros();
        for (th, s) in theta.iter().zip(intensity) {
            let w = if i == 0 { 1.0 } else { th[i - 1] };
            c += s * w;
        }
        pb.minimize_inner(n[i], &(-d(&((c + c.transpose()) * 0.5))))?;
    }
    let sol = pb.solve(settings)?;
    if !(sol.solved || sol.status == "AlmostSolved" || sol.stalled) {
        return Err(CoreError::Synthesis(format!(
            "the information fit finished with status {} after {} iterations",
            sol.status, sol.iterations
        )));
    }
    let out = n
        .iter()
        .map(|v| Matrix6::from_iterator(v.value(&sol.x).iter().copied()))
        .collect();
    Ok((out, sol.status))
}

/// A scheduled H2 design (module notes).
#[derive(Debug, Clone)]
pub struct ScheduledDesign {
    /// L(θ).
    pub gain: ScheduledGain,
    /// P (P₀ with rate bounds; original units): P(θ)⁻¹ bounds the error covariance.
    pub p: Matrix6<f64>,
    /// P₁, …, Pₘ of P(θ) (original units; empty for one constant P).
    pub p_theta: Vec<Matrix6<f64>>,
    /// The rate box and mean θ of the orbit, when P depends on θ.
    pub orbit: Option<OrbitRates>,
    /// Z (Z₀ of Z(θ) with P(θ)) ≽ C_z P(θ)⁻¹ C_zᵀ on the box (DU²).
    pub z: Matrix3<f64>,
    /// Z₁, …, Zₘ of Z(θ) (DU²; empty for one constant P).
    pub z_theta: Vec<Matrix3<f64>>,
    /// tr Z(θ̄) (DU²): the bound on the mean square position error along the orbit.
    pub bound: f64,
    /// max over the box of tr Z(θ) (DU²): the instantaneous bound (`bound` for one P).
    pub worst_bound: f64,
    /// The H2 scale h.
    pub h2_scale: f64,
    /// The range vertices.
    pub vertices: Vec<Theta>,
    /// Clarabel's status (final solve).
    pub status: String,
    /// Interior-point iterations (final solve).
    pub iterations: u32,
    /// Setup plus solve time of both solves, seconds.
    pub solve_time: f64,
    /// Iterations and time of the first, loose solve that sets the H2 scale.
    pub scale_solve: (u32, f64),
    /// The balanced units.
    pub scaling: Scaling,
}

/// What a parameter-dependent P(θ) is certified on and its cost weighted by: the box of θ̇
/// (θ̇ᵢ ∈ [lo, hi], 1/TU) and the mean θ̄ along the orbit (module notes).
#[derive(Debug, Clone, PartialEq)]
pub struct OrbitRates {
    /// (lo, hi) per parameter.
    pub rates: Vec<(f64, f64)>,
    /// θ̄ (inside the box).
    pub theta_mean: Vec<f64>,
}

/// Checks N₀ … Nₘ (finite, symmetric, N(θ) ≻ 0 at every corner) and the rate bounds.
fn check_parameters(
    schedule: &Schedule,
    info: &[Matrix6<f64>],
    orbit: Option<&OrbitRates>,
) -> Result<()> {
    check_terms(schedule, info, "info")?;
    ensure(
        info.iter()
            .all(|m| (m - m.transpose()).amax() <= 1e-12 * m.amax()),
        || "info matrices must be symmetric".to_string(),
    )?;
    for (j, w) in schedule.corners().iter().enumerate() {
        let nj = info
            .iter()
            .zip(w)
            .fold(Matrix6::zeros(), |acc, (ni, wi)| acc + ni * *wi);
        let lo = nj.symmetric_eigenvalues().min();
        ensure(lo > 0.0, || {
            format!(
                "info N(θ) must be positive definite on the box: corner {j} has eigenvalue {lo:e}"
            )
        })?;
    }
    if let Some(o) = orbit {
        let r = &o.rates;
        ensure(r.len() == schedule.len(), || {
            format!(
                "rates needs {} (lo, hi) pairs for {} parameters, got {}",
                schedule.len(),
                schedule.len(),
                r.len()
            )
        })?;
        for (i, &(lo, hi)) in r.iter().enumerate() {
            ensure(lo.is_finite() && hi.is_finite() && lo <= hi, || {
                format!("rates[{i}] must be finite with lo <= hi, got ({lo}, {hi})")
            })?;
        }
        ensure(o.theta_mean.len() == schedule.len(), || {
            format!(
                "theta_mean needs {} entries, got {}",
                schedule.len(),
                o.theta_mean.len()
            )
        })?;
        ensure(o.theta_mean.iter().all(|t| t.abs() <= 1.0), || {
            format!(
                "theta_mean must lie in the box [-1, 1], got {:?}",
                o.theta_mean
            )
        })?;
    }
    Ok(())
}

/// Minimizes the certified bound tr Z over the range polytope of `opts` × the θ box, with the
/// innovation-noise information N(θ) = `info`[0] + Σ θᵢ `info`[i] (original units: the
/// inverse of the noise intensity, 1/(rad² TU)). `model` gives μ and the scaling (its noise
/// weights set η; the measurement noise of the LMIs is `info`). `orbit`: the rate box and
/// mean θ for a parameter-dependent P(θ) (module notes); None for one constant P.
pub fn synthesize_scheduled(
    model: &LpvModel,
    bx: &RangeBox,
    opts: &SynthesisOptions,
    schedule: &Schedule,
    info: &[Matrix6<f64>],
    orbit: Option<&OrbitRates>,
) -> Result<ScheduledDesign> {
    check_parameters(schedule, info, orbit)?;
    ensure(
        opts.gain_bound.is_none() && opts.decay_rate.is_none() && opts.disk_radius.is_none(),
        || {
            "gain_bound, decay_rate and disk_radius are not available for the scheduled design"
                .to_string()
        },
    )?;
    let prm = Parameters {
        corners: schedule.corners(),
        info,
        orbit: orbit.map(|o| (rate_box_corners(&o.rates), &o.theta_mean[..])),
    };
    let sp = ScaledProblem::new(model, bx, opts)?;
    // H2_SCALE as in `guaranteed_cost`: a loose first solve sets h so that tr Z̃ = 3.
    let mut h = prior_h2_scale(&sp);
    let loose = SolveSettings {
        tol: 1e-5_f64.max(opts.settings.tol),
        ..opts.settings
    };
    let mut time = 0.0;
    let mut scale_solve = (0, 0.0);
    if let Ok(first) = solve(&sp, &prm, h, (&loose, false)) {
        time += first.sol.solve_time;
        scale_solve = (first.sol.iterations, first.sol.solve_time);
        let tr = first.cost(&prm);
        if first.sol.solved && tr.is_finite() && tr > 0.0 {
            h *= (tr / 3.0).sqrt();
        }
    }
    // A scale that leaves Clarabel in numerical trouble is replaced (3h, then h/3).
    let (s, h) = over_scales(h, |h| solve(&sp, &prm, h, (&opts.settings, true)))?;
    time += s.sol.solve_time;
    let sc = sp.scaling;
    let t = DMatrix::from_diagonal(&DVector::from_row_slice(&sc.t));
    let t_inv = DMatrix::from_diagonal(&DVector::from_iterator(6, sc.t.iter().map(|v| 1.0 / v)));
    let to6 = |m: &DMatrix<f64>| Matrix6::from_iterator(m.iter().copied());
    let unscale_p = |p: &DMatrix<f64>| to6(&(&t_inv * p * &t_inv / (h * h)));
    let p = unscale_p(&s.p);
    let p_theta: Vec<Matrix6<f64>> = s.ps.iter().map(unscale_p).collect();
    let gain = if p_theta.is_empty() {
        let lu = s.p.clone().lu();
        let mut l = Vec::with_capacity(s.y.len());
        for yi in &s.y {
            let li = lu
                .solve(yi)
                .ok_or_else(|| CoreError::Synthesis("P is singular at the solution".to_string()))?;
            l.push(to6(&(&t * li * (sc.omega / sc.eta))));
        }
        ScheduledGain::new(schedule.clone(), l)?
    } else {
        let y =
            s.y.iter()
                .map(|yi| to6(&(&t_inv * yi * (sc.omega / (sc.eta * h * h)))))
                .collect();
        let ps = std::iter::once(p).chain(p_theta.iter().copied()).collect();
        ScheduledGain::rational(schedule.clone(), y, ps)?
    };
    let unscale_z =
        |z: &DMatrix<f64>| Matrix3::from_iterator((z * (sc.p * sc.p * h * h)).iter().copied());
    let z = unscale_z(&s.z);
    let z_theta: Vec<Matrix3<f64>> = s.zs.iter().map(unscale_z).collect();
    let tr_at = |w: &[f64]| {
        z.trace()
            + z_theta
                .iter()
                .zip(w)
                .map(|(zi, wi)| zi.trace() * wi)
                .sum::<f64>()
    };
    let worst_bound = prm
        .corners
        .iter()
        .map(|w| tr_at(&w[1..]))
        .fold(f64::NEG_INFINITY, f64::max);
    Ok(ScheduledDesign {
        gain,
        p,
        p_theta,
        orbit: orbit.cloned(),
        bound: tr_at(orbit.map_or(&[][..], |o| &o.theta_mean[..])),
        worst_bound,
        z,
        z_theta,
        h2_scale: h,
        vertices: sp.vertices,
        status: s.sol.status,
        iterations: s.sol.iterations,
        solve_time: time,
        scale_solve,
        scaling: sc,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::guaranteed_cost::synthesize_h2;
    use crate::scheduled_gain::FEATURES;
    use crate::sensing::noise::{NoiseModel, ARCSEC};
    use crate::synthesis::Polytope;

    const K: f64 = 2.665e-5;
    const SIGMA: (f64, f64) = (300.0 * ARCSEC, 2500.0 * ARCSEC);

    /// The loop-noise model of the tests, the box polytope, and the constant information
    /// N₀ = (D_w D_wᵀ)⁻¹ of its measurement block.
    fn setup() -> (LpvModel, SynthesisOptions, Matrix6<f64>) {
        let (s1, s2) = SIGMA;
        let m = LpvModel::new(
            crate::dynamics::MU_EARTH_MOON,
            0.01 / 3f64.sqrt() * K.sqrt(),
            NoiseModel::constant(s1 * K.sqrt(), s2 * K.sqrt()).unwrap(),
        )
        .unwrap();
        let opts = SynthesisOptions {
            polytope: Polytope::Box,
            ..Default::default()
        };
        let mut n0 = Matrix6::zeros();
        for i in 0..3 {
            n0[(i, i)] = 1.0 / (s1 * s1 * K);
            n0[(i + 3, i + 3)] = 1.0 / (s2 * s2 * K);
        }
        (m, opts, n0)
    }

    /// A one-parameter schedule θ = u₁ₓ² (its geometry does not matter to the LMIs).
    fn one_parameter() -> Schedule {
        let mut b = vec![vec![0.0; FEATURES]];
        b[0][0] = 1.0;
        Schedule::new(&[0.0; FEATURES], &b).unwrap()
    }

    /// With an information that does not depend on θ the scheduled LMIs are the H2 LMIs of
    /// `guaranteed_cost` (N = (D_w D_wᵀ)⁻¹ on the measurement block): the same optimum.
    #[test]
    fn constant_information_is_the_h2_design() {
        let (m, opts, n0) = setup();
        let h2 = synthesize_h2(&m, &RangeBox::PAPER, &opts, None).unwrap();
        let s = one_parameter();
        let d = synthesize_scheduled(
            &m,
            &RangeBox::PAPER,
            &opts,
            &s,
            &[n0, Matrix6::zeros()],
            None,
        )
        .unwrap();
        assert!(
            (d.bound / h2.bound - 1.0).abs() < 1e-4,
            "{} {}",
            d.bound,
            h2.bound
        );
        // A non-definite information is refused.
        assert!(
            synthesize_scheduled(&m, &RangeBox::PAPER, &opts, &s, &[n0, n0 * 2.0], None).is_err()
        );
    }

    /// P(θ) with rate bounds: the constant P is one of its candidates (Pᵢ = Zᵢ = 0), so the
    /// orbit bound tr Z(θ̄) is at most the constant-P one, and it grows with the rate bound
    /// (each rate box holds the smaller one); tr Z(θ̄) is at most the worst corner's; the gain
    /// is P(θ)⁻¹Y(θ). Information moves between the channels along θ (Earth ×1.5, Moon ×0.5
    /// at θ = 1, the reverse at θ = −1).
    #[test]
    fn parameter_dependent_p_is_between_frozen_and_constant() {
        let (m, opts, n0) = setup();
        let mut n1 = Matrix6::zeros();
        for i in 0..6 {
            n1[(i, i)] = if i < 3 { 0.5 } else { -0.5 } * n0[(i, i)];
        }
        let s = one_parameter();
        let info = [n0, n1];
        let orbit = |r: f64| OrbitRates {
            rates: vec![(-r, r)],
            theta_mean: vec![0.0],
        };
        let run = |o: Option<&OrbitRates>| {
            synthesize_scheduled(&m, &RangeBox::PAPER, &opts, &s, &info, o).unwrap()
        };
        let constant = run(None);
        let slow = run(Some(&orbit(0.1)));
        let fast = run(Some(&orbit(10.0)));
        let tol = 1e-6 * constant.bound;
        assert!(
            slow.bound <= fast.bound + tol && fast.bound <= constant.bound + tol,
            "{} {} {}",
            slow.bound,
            fast.bound,
            constant.bound
        );
        assert!(slow.bound <= slow.worst_bound + tol && constant.worst_bound == constant.bound);
        assert!(constant.p_theta.is_empty() && slow.p_theta.len() == 1 && slow.z_theta.len() == 1);
        assert_eq!(slow.orbit, Some(orbit(0.1)));
        // L(θ) = P(θ)⁻¹ Y(θ) at θ = 0.5 from the parts, by an LU solve.
        let g = &slow.gain;
        let pt = g.p[0] + g.p[1] * 0.5;
        let yt = g.l[0] + g.l[1] * 0.5;
        let want = pt.lu().solve(&yt).unwrap();
        assert!((g.at_theta(&[0.5]) - want).amax() <= 1e-10 * want.amax());
        let bad = |rates: Vec<(f64, f64)>, theta_mean: Vec<f64>| {
            let o = OrbitRates { rates, theta_mean };
            synthesize_scheduled(&m, &RangeBox::PAPER, &opts, &s, &info, Some(&o)).is_err()
        };
        assert!(bad(vec![], vec![0.0]) && bad(vec![(1.0, -1.0)], vec![0.0]));
        assert!(bad(vec![(-1.0, 1.0)], vec![1.5]));
    }
}
