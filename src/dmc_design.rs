//! The observer designs with dynamic model compensation: the LMIs of `guaranteed_cost` (H2 and
//! mixed H2/H∞) and of `synthesis` (the paper's min-γ H∞ design) on the LPV model augmented
//! with the three first-order Gauss–Markov acceleration states of `dmc`.
//!
//! Augmented model (state [x; a], nine states; w = (d, n, w_a), twelve inputs):
//!
//! ```text
//! ẋ = A(θ) x + B_a a + B_w w_d + b(ρ),    B_a = [0; I₃] (a enters the velocity rows),
//! ȧ = −a/τ + √q w_a,                      q = 2σ_a²/τ (the PSD of `dmc`, stationary σ_a),
//! y = [C_y(θ) 0] [x; a] + D_w(θ) w + d(ρ),   z = [C_z 0] [x; a].
//! ```
//!
//! A, C_y, D_w stay affine in θ and the new blocks are constant, so the polytope's vertices
//! (the plain design's) still suffice, and the certificate of `guaranteed_cost` reads the same:
//! one P ≻ 0 (9 × 9) bounds the steady error covariance of [x; a] by P⁻¹ for every parameter
//! trajectory in the polytope, and tr Z the mean square position error, *for a truth whose
//! unmodelled acceleration is this Gauss–Markov process*; likewise the bounded real lemma of
//! `synthesis` on these matrices bounds the L2 gain from w (w_a included) to the position
//! error. The gain L (9 × 6) has a position–velocity part (first six rows) and an
//! acceleration part.
//!
//! Balanced units: those of the plain problem ([`crate::synthesis::Scaling`]) with the
//! accelerations scaled by t_a = T_v ω (ā = a / t_a, T_v = p ω the velocity scale), so that the
//! coupling block T_v⁻¹ B_a t_a / ω of Ā is the identity; the decay is −1/(τω) and the scaled
//! noise column √q / (t_a ω). The in-plane and out-of-plane parts stay decoupled (a_x, a_y
//! enter the in-plane velocities, a_z the out-of-plane one), so the two-block solve of
//! `synthesis::AXIS_BLOCKS` applies with the acceleration states and inputs added to each.

use nalgebra::{DMatrix, DVector};

use crate::dmc::{GaussMarkovAccel, N_AUG};
use crate::error::{ensure, Result};
use crate::guaranteed_cost::{solve_scaled_h2, H2Design, H2Solve};
use crate::model::{LpvModel, RangeBox};
use crate::synthesis::{
    decoupled_on, solve_scaled_hinf, AccelStates, BlockIndex, ObserverDesign, ScaledProblem,
    Scaling, SynthesisOptions,
};

/// Inputs of the augmented model: the nine of the plain one and w_a.
const N_INPUTS: usize = 12;

/// [`crate::synthesis::AXIS_BLOCKS`] with the acceleration states (6, 7 | 8) and their noise
/// inputs (9, 10 | 11) added to the in-plane and out-of-plane parts.
pub const AXIS_BLOCKS: [BlockIndex; 2] = [
    (
        &[0, 1, 3, 4, 6, 7],
        &[0, 1, 3, 4],
        &[0, 1, 3, 4, 6, 7, 9, 10],
        &[0, 1],
    ),
    (&[2, 5, 8], &[2, 5], &[2, 5, 8, 11], &[2]),
];

/// All nine states, six measurements, twelve inputs, three outputs.
const FULL_BLOCK: BlockIndex = (
    &[0, 1, 2, 3, 4, 5, 6, 7, 8],
    &[0, 1, 2, 3, 4, 5],
    &[0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11],
    &[0, 1, 2],
);

/// An H2 observer design on the compensated model (module notes): L 9 × 6, P 9 × 9, P⁻¹
/// bounding the steady error covariance of [x; a].
pub type DmcDesign = H2Design<DMatrix<f64>>;

/// The paper's H∞ design (min γ, `synthesis`) on the compensated model (module notes).
pub type DmcHinfDesign = ObserverDesign<DMatrix<f64>>;

/// t_a = T_v ω (module notes).
pub fn accel_scale(sc: &Scaling) -> f64 {
    sc.t[3] * sc.omega
}

/// The diagonal of the augmented T: the plain one and t_a three times.
pub fn augmented_t(sc: &Scaling) -> [f64; N_AUG] {
    let ta = accel_scale(sc);
    let mut t = [ta; N_AUG];
    t[..6].copy_from_slice(&sc.t);
    t
}

/// The scaled problem of the plain model with the acceleration states appended (module
/// notes); the vertices, scaling and options are the plain problem's.
pub fn augment(sp: &ScaledProblem, gm: &GaussMarkovAccel) -> ScaledProblem {
    let sc = sp.scaling;
    let ta = accel_scale(&sc);
    let q = 2.0 * gm.sigma * gm.sigma / gm.tau;
    let pad = |m: &DMatrix<f64>, r: usize, c: usize| {
        let mut out = DMatrix::zeros(r, c);
        out.view_mut((0, 0), m.shape()).copy_from(m);
        out
    };
    let a =
        sp.a.iter()
            .map(|m| {
                let mut out = pad(m, N_AUG, N_AUG);
                for i in 0..3 {
                    // T_v⁻¹ B_a t_a / ω = 1, and −1/τ in scaled time.
                    out[(3 + i, 6 + i)] = ta / (sc.t[3 + i] * sc.omega);
                    out[(6 + i, 6 + i)] = -1.0 / (gm.tau * sc.omega);
                }
                out
            })
            .collect();
    let mut b_w = pad(&sp.b_w, N_AUG, N_INPUTS);
    for i in 0..3 {
        b_w[(6 + i, 9 + i)] = q.sqrt() / (ta * sc.omega);
    }
    ScaledProblem {
        vertices: sp.vertices.clone(),
        scaling: sc,
        a,
        c: sp.c.iter().map(|m| pad(m, 6, N_AUG)).collect(),
        d_w: sp.d_w.iter().map(|m| pad(m, 6, N_INPUTS)).collect(),
        b_w,
        c_z: pad(&sp.c_z, 3, N_AUG),
        decay_rate: sp.decay_rate,
        disk_radius: sp.disk_radius,
        gain_bound: sp.gain_bound,
        epsilon: sp.epsilon,
    }
}

/// The augmented scaled problem of a model, box and options (the cvxpy cross-check poses it).
pub fn augmented_problem(
    model: &LpvModel,
    bx: &RangeBox,
    opts: &SynthesisOptions,
    gm: &GaussMarkovAccel,
) -> Result<ScaledProblem> {
    Ok(augment(&ScaledProblem::new(model, bx, opts)?, gm))
}

/// Minimizes the certified bound tr Z on the compensated model (module notes); with
/// `gamma_bound` the mixed H2/H∞ design of `guaranteed_cost` on the same model.
pub fn synthesize_h2_dmc(
    model: &LpvModel,
    bx: &RangeBox,
    opts: &SynthesisOptions,
    gm: &GaussMarkovAccel,
    gamma_bound: Option<f64>,
) -> Result<DmcDesign> {
    // The one check of τ and σ_a (`dmc`), for settings built without it.
    let gm = GaussMarkovAccel::new(gm.tau, gm.sigma)?;
    if let Some(g) = gamma_bound {
        ensure(g.is_finite() && g > 0.0, || {
            format!("gamma_bound must be positive and finite, got {g}")
        })?;
    }
    ensure(opts.gain_bound.is_none(), || {
        "gain_bound is not available for the H2 design".to_string()
    })?;
    let sp = augmented_problem(model, bx, opts, &gm)?;
    let blocks = blocks_of(&sp, opts.decouple);
    let (s, h) = solve_scaled_h2(&sp, &blocks, &opts.settings, gamma_bound)?;
    Ok(into_design(sp, s, h, gm, gamma_bound))
}

/// L = ω T L̄ / η and T⁻ᵀ P̄ T⁻¹ · `p_factor` with the augmented T: a compensated solve in
/// original units (`p_factor` is p/ω for the H∞ design, 1/h² for the H2 one).
fn original_units(
    sc: &Scaling,
    l_bar: &DMatrix<f64>,
    p_bar: &DMatrix<f64>,
    p_factor: f64,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let t = augmented_t(sc);
    let tm = DMatrix::from_diagonal(&DVector::from_row_slice(&t));
    let ti = DMatrix::from_diagonal(&DVector::from_iterator(N_AUG, t.iter().map(|v| 1.0 / v)));
    (
        &tm * l_bar * (sc.omega / sc.eta),
        &ti * p_bar * &ti * p_factor,
    )
}

/// The H2 design in original units, as `guaranteed_cost::into_design` with the augmented T:
/// L = ω T L̄ / η, P = T⁻ᵀ P̃ T⁻¹ / h², Z = p² h² Z̃.
fn into_design(
    sp: ScaledProblem,
    s: H2Solve,
    h: f64,
    gm: GaussMarkovAccel,
    gamma_bound: Option<f64>,
) -> DmcDesign {
    let sc = sp.scaling;
    let (l, p) = original_units(&sc, &s.l_bar, &s.p_bar, 1.0 / (h * h));
    let z = s.z * (sc.p * sc.p * h * h);
    H2Design {
        l,
        p,
        bound: z.trace(),
        z,
        gamma_bound,
        h2_scale: h,
        vertices: sp.vertices,
        status: s.sol.status,
        iterations: s.sol.iterations,
        solve_time: s.sol.solve_time,
        scaling: sc,
        accel: Some(AccelStates {
            model: gm,
            scale: accel_scale(&sc),
        }),
    }
}

/// Minimizes the certified L2 gain γ from w = (d, n, w_a) to the position error on the
/// compensated model: the bounded real lemma of `synthesis` (same polytope, weights and pole
/// regions, the disk included) with P 9 × 9 and Y = P L 9 × 6 (module notes). The gain bound
/// is not offered (its scale κ̄ is the plain problem's).
///
/// What γ certifies: ‖z̃‖₂ ≤ γ ‖w‖₂ for every parameter trajectory in the polytope, where w
/// now includes the Gauss–Markov driving noise w_a (scaled by √q); a truth acceleration a(t)
/// of finite energy that obeys ȧ = −a/τ + √q w_a is covered with ‖w_a‖₂ its driving
/// signal's norm. As σ_a → 0 the acceleration states are undriven and stable, and γ tends to
/// the plain design's (a block-diagonal P with P_aa large enough satisfies the 9-state LMIs).
pub fn synthesize_hinf_dmc(
    model: &LpvModel,
    bx: &RangeBox,
    opts: &SynthesisOptions,
    gm: &GaussMarkovAccel,
) -> Result<DmcHinfDesign> {
    let gm = GaussMarkovAccel::new(gm.tau, gm.sigma)?;
    ensure(opts.gain_bound.is_none(), || {
        "gain_bound is not available for the design with acceleration states".to_string()
    })?;
    let sp = augmented_problem(model, bx, opts, &gm)?;
    let blocks = blocks_of(&sp, opts.decouple);
    let s = solve_scaled_hinf(&sp, &blocks, &opts.settings)?;
    let sc = sp.scaling;
    let (l, p) = original_units(&sc, &s.l_bar, &s.p_bar, sc.p / sc.omega);
    Ok(ObserverDesign {
        l,
        p,
        gamma: s.gamma_bar * sc.p,
        vertices: sp.vertices,
        status: s.sol.status,
        iterations: s.sol.iterations,
        solve_time: s.sol.solve_time,
        scaling: sc,
        accel: Some(AccelStates {
            model: gm,
            scale: accel_scale(&sc),
        }),
    })
}

/// The two decoupled blocks of [`AXIS_BLOCKS`] when the data have that structure (and it is
/// asked for), else all nine states.
fn blocks_of(sp: &ScaledProblem, decouple: bool) -> Vec<BlockIndex> {
    if decoupled_on(sp, decouple, AXIS_BLOCKS) {
        AXIS_BLOCKS.to_vec()
    } else {
        vec![FULL_BLOCK]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::guaranteed_cost::{synthesize_h2, test_model};
    use crate::synthesis::Polytope;

    fn opts(decouple: bool) -> SynthesisOptions {
        SynthesisOptions {
            // Nine vertices (constant noise weights): the full 9-state solve stays short.
            polytope: Polytope::Surface { r1: 1, r2: 1 },
            decouple,
            ..Default::default()
        }
    }

    /// The two-block solve equals the full one (the symmetry argument holds with a_z flipped
    /// with z), the bound is at least the plain design's (more noise in the truth can only
    /// raise the optimum: the LMIs of the plain problem are those of σ_a = 0, and the feasible
    /// set shrinks as B_w grows), and Z bounds the position block of P⁻¹.
    #[test]
    fn decoupled_equals_full_and_bound_exceeds_plain() {
        let m = test_model(300.0, 2500.0);
        let gm = GaussMarkovAccel::new(2.0, 4e-3).unwrap();
        let a = synthesize_h2_dmc(&m, &RangeBox::PAPER, &opts(true), &gm, None).unwrap();
        let b = synthesize_h2_dmc(&m, &RangeBox::PAPER, &opts(false), &gm, None).unwrap();
        assert!(
            (a.bound / b.bound - 1.0).abs() < 1e-5,
            "{} {}",
            a.bound,
            b.bound
        );
        let plain = synthesize_h2(&m, &RangeBox::PAPER, &opts(true), None).unwrap();
        assert!(
            a.bound > plain.bound * (1.0 + 1e-3),
            "{} {}",
            a.bound,
            plain.bound
        );
        let x = a.p.clone().try_inverse().unwrap();
        let pos = x.view((0, 0), (3, 3)).into_owned();
        assert!((a.z - pos).symmetric_eigenvalues().min() > -1e-9 * a.bound);
        assert_eq!((a.l.nrows(), a.l.ncols()), (9, 6));
    }

    /// The H∞ design on the compensated model: the two-block solve equals the full one, γ is
    /// at least the plain design's (w_a is one more input), and at σ_a = 0 (undriven, stable
    /// accelerations) it is the plain γ to the solver's tolerance.
    #[test]
    fn hinf_design_decouples_and_tends_to_plain() {
        let m = test_model(300.0, 2500.0);
        let gm = GaussMarkovAccel::new(2.0, 4e-3).unwrap();
        let a = synthesize_hinf_dmc(&m, &RangeBox::PAPER, &opts(true), &gm).unwrap();
        let b = synthesize_hinf_dmc(&m, &RangeBox::PAPER, &opts(false), &gm).unwrap();
        assert!(
            (a.gamma / b.gamma - 1.0).abs() < 1e-5,
            "{} {}",
            a.gamma,
            b.gamma
        );
        let plain = crate::synthesis::synthesize(&m, &RangeBox::PAPER, &opts(true)).unwrap();
        assert!(
            a.gamma >= plain.gamma * (1.0 - 1e-6),
            "{} {}",
            a.gamma,
            plain.gamma
        );
        let zero = GaussMarkovAccel::new(2.0, 0.0).unwrap();
        let z = synthesize_hinf_dmc(&m, &RangeBox::PAPER, &opts(true), &zero).unwrap();
        assert!(
            (z.gamma / plain.gamma - 1.0).abs() < 1e-5,
            "{} {}",
            z.gamma,
            plain.gamma
        );
        assert_eq!((a.l.nrows(), a.l.ncols()), (9, 6));
        assert_eq!(a.accel.unwrap().model, gm);
        let bounded = SynthesisOptions {
            gain_bound: Some(1.0),
            ..opts(true)
        };
        let e = synthesize_hinf_dmc(&m, &RangeBox::PAPER, &bounded, &gm).unwrap_err();
        assert!(e.to_string().contains("gain_bound"), "{e}");
    }

    #[test]
    fn bad_settings_are_errors() {
        let m = test_model(300.0, 2500.0);
        for (tau, sigma, field) in [(0.0, 1e-3, "tau"), (1.0, -1.0, "sigma")] {
            let gm = GaussMarkovAccel { tau, sigma };
            let e = synthesize_h2_dmc(&m, &RangeBox::PAPER, &opts(true), &gm, None)
                .unwrap_err()
                .to_string();
            assert!(e.contains(field), "{e}");
            let e = synthesize_hinf_dmc(&m, &RangeBox::PAPER, &opts(true), &gm)
                .unwrap_err()
                .to_string();
            assert!(e.contains(&format!("dmc {field}")), "{e}");
        }
    }
}
