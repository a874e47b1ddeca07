//! H2 (guaranteed-cost) observer synthesis at the sensor rate: the design of the sampled
//! observer as it runs, x̂_{k+1} = Φ_Δt(x̂_k) − L_d (y_k − C_y x̂_k − d), with no disk standing in
//! for the sample rate.
//!
//! Over one sample the error of the LPV model with θ frozen is e_{k+1} = A_cl e_k + B_cl w_k,
//! A_cl = A_d + L_d C_y, A_d = exp(A Δt), and B_cl = [Γ σ_a, L_d D_d]: the process acceleration
//! held over the interval (as the truth simulation draws it) enters through
//! Γ = ∫₀^Δt exp(A τ) dτ B_a, the per-sample bearing noise through D_d = D_w / √Δt (the model's
//! weights are intensities σ√Δt). A steady error covariance Σ ≼ X = P⁻¹ for every θ sequence in
//! the polytope follows from (Y = P L_d), at each vertex,
//!
//! ```text
//! ⎡ P   P A_d + Y C_y   P B_d + Y D_d ⎤
//! ⎢ *        P               0        ⎥ ≻ 0   ⇔   A_cl X A_clᵀ − X + B_cl B_clᵀ ≺ 0,
//! ⎣ *        *               I        ⎦
//! ```
//!
//! since then X − Σ_{k+1} ≽ A_cl (X − Σ_k) A_clᵀ (de Souza & Xie's discrete guaranteed cost),
//! and [Z, C_z; C_zᵀ, P] ≻ 0 bounds the position covariance by Z; tr Z is minimized.
//!
//! DELTA FORM. At 10 s samples A_d = I + O(Δt) and the shift form above loses the gain in
//! rounding (its blocks differ from each other by Δt). With A_d = I + Δt A_δ,
//! A_δ = A ∫₀^Δt e^{Aτ}dτ / Δt, L_d = Δt L_δ and Y_δ = P L_δ, subtracting the second block row
//! from the first and dividing by Δt gives the equivalent (Middleton & Goodwin's δ operator)
//!
//! ```text
//! ⎡ He(M)   √Δt M   P B_d/√Δt + Y_δ D_d √Δt ⎤
//! ⎢   *      −P              0              ⎥ ≺ 0,    M = P A_δ + Y_δ C_y,
//! ⎣   *       *             −I              ⎦
//! ```
//!
//! which is the continuous H2 LMI of [`crate::guaranteed_cost`] with A → A_δ, B_w → Γ/Δt and
//! one more block: as Δt → 0 it becomes that LMI, so the sampled design tends to the
//! continuous one (L_d/Δt → L, same bound). It is posed in the same balanced units (time
//! τ = ω t, so Δτ = ω Δt, and the H2 scale h).
//!
//! MIXED H2/H∞ AT THE SENSOR RATE. The ℓ2 gain from the held inputs w_k to the position error
//! z_k = C_z e_k (norms weighted by Δt, so that they tend to the continuous L2 norms) is that of
//! (A_cl, B_cl/√Δt, √Δt C_z) with B_cl = [Γ, L_d D_w] (a held signal, not the H2 design's
//! per-sample noise). Its dual bounded real lemma with X = P⁻¹ on the δ variables is the H2
//! LMI above bordered by the output,
//!
//! ```text
//! ⎡ He(M)   √Δt M   P B_δ + Y_δ D_w    C_zᵀ    ⎤
//! ⎢   *      −P            0          √Δt C_zᵀ ⎥
//! ⎢   *       *           −I             0     ⎥ ≺ 0,
//! ⎣   *       *            *          −γ² I    ⎦
//! ```
//!
//! ([A_cl X A_clᵀ − X + B_cl B_clᵀ/Δt, √Δt A_cl X C_zᵀ; ·, Δt C_z X C_zᵀ − γ² I] ≺ 0 with
//! X = P⁻¹, congruent to P, and the first block row divided by √Δt), whose
//! leading block is the H2 LMI: one LMI certifies both (as the continuous mixed design does
//! with its C_zᵀC_z/γ² term, which this tends to as Δt → 0). In the balanced units with the
//! H2 scale h, γ² becomes ω γ̄²/h² (γ̄ = γ/p).
//!
//! H∞ AT THE SENSOR RATE (the paper's design without the disk). The same lemma in its γ form,
//! minimizing γ (blocks e, w, z, P; the continuous bounded real lemma of [`crate::synthesis`]
//! plus the border of order Δt):
//!
//! ```text
//! ⎡ He(M)   P B_δ + Y_δ D_w   C_zᵀ     √Δt M   ⎤
//! ⎢   *         −γ I           0         0     ⎥
//! ⎢   *          *            −γ I    √Δt C_z  ⎥ ≺ 0.
//! ⎣   *          *             *        −P     ⎦
//! ```
//!
//! The sample rate itself bounds what the gain can do (at most a reset to the measurement per
//! sample), so no disk stands in for it: as Δt → 0 this tends to the unbounded-bandwidth
//! continuous design.
//!
//! The vertices carry the exact A_δ(s), Γ(s): these are not affine in s (the deviation is
//! O(s² Δt²) relative, about 1e-6 at perilune and 10 s), so `verify()` on the Python side
//! evaluates the LMI at the exact frozen matrices on a grid of the box as well.

use nalgebra::{DMatrix, SMatrix};

use crate::error::{ensure, CoreError, Result};
use crate::expm::expm;
use crate::guaranteed_cost::{
    add_blocks, add_cost_lmis, into_design, over_scales, prior_h2_scale, rescaled, H2Design,
    H2Solve,
};
use crate::lmi::{BlockExpr, LmiProblem, Sense, SolveSettings, Var};
use crate::model::{LpvModel, RangeBox};
use crate::synthesis::{
    decoupled, lyapunov_positive, problem_blocks, recheck, solve_min_gamma, sub, BlockIndex,
    ObserverDesign, ScaledProblem, SynthesisOptions,
};

/// A sampled-data H2 observer design: an [`H2Design`] whose gain is the per-sample L_d of
/// x̂⁺ = Φ_Δt(x̂) − L_d ν and whose P⁻¹ bounds the steady error covariance at the samples.
#[derive(Debug, Clone)]
pub struct SampledH2Design {
    /// The design (its `l` is L_d, its `gamma_bound` None).
    pub design: H2Design,
    /// The sample interval (TU).
    pub dt: f64,
}

/// A sampled-data H∞ observer design: an [`ObserverDesign`] whose gain is the per-sample L_d
/// and whose γ bounds the ℓ2 gain (Δt-weighted norms) from the held inputs to the position
/// error at the samples, for any parameter sequence in the polytope.
#[derive(Debug, Clone)]
pub struct SampledHinfDesign {
    /// The design (its `l` is L_d).
    pub design: ObserverDesign,
    /// The sample interval (TU).
    pub dt: f64,
}

/// The balanced continuous data plus the per-vertex sampled matrices of the delta form.
#[derive(Debug, Clone)]
pub struct SampledProblem {
    /// The continuous problem (its A, B_w are replaced by the sampled ones below).
    pub sp: ScaledProblem,
    /// Ā_δ = (Ā_d − I)/Δτ per vertex.
    pub a_delta: Vec<DMatrix<f64>>,
    /// B̄_δ = Γ̄/Δτ per vertex (6×9, the process columns of B̄_w).
    pub b_delta: Vec<DMatrix<f64>>,
    /// Δτ = ω Δt.
    pub dtau: f64,
}

impl SampledProblem {
    /// The scaled problem at sample interval `dt` (TU).
    pub fn new(model: &LpvModel, bx: &RangeBox, opts: &SynthesisOptions, dt: f64) -> Result<Self> {
        ensure(dt.is_finite() && dt > 0.0, || {
            format!("dt must be positive and finite, got {dt}")
        })?;
        ensure(
            opts.decay_rate.is_none() && opts.disk_radius.is_none(),
            || "the sampled design takes no pole region (decay_rate, disk_radius)".to_string(),
        )?;
        ensure(opts.gain_bound.is_none(), || {
            "gain_bound is not available for the sampled design".to_string()
        })?;
        let sp = ScaledProblem::new(model, bx, opts)?;
        let dtau = sp.scaling.omega * dt;
        let mut a_delta = Vec::with_capacity(sp.a.len());
        let mut b_delta = Vec::with_capacity(sp.a.len());
        for a in &sp.a {
            // exp([Ā I; 0 0] Δτ) = [e^{ĀΔτ}, Ψ; 0, I] with Ψ = ∫₀^Δτ e^{Āσ} dσ, so that
            // Ā_δ = Ā Ψ / Δτ and Γ̄ = Ψ B̄_w with no cancellation in e^{ĀΔτ} − I.
            let mut aug = SMatrix::<f64, 12, 12>::zeros();
            for i in 0..6 {
                for j in 0..6 {
                    aug[(i, j)] = a[(i, j)] * dtau;
                }
                aug[(i, 6 + i)] = dtau;
            }
            let e = expm(&aug).ok_or_else(|| {
                CoreError::Synthesis("non-finite exponential of a vertex's A".to_string())
            })?;
            let psi = DMatrix::from_fn(6, 6, |i, j| e[(i, 6 + j)] / dtau);
            a_delta.push(a * &psi);
            b_delta.push(&psi * &sp.b_w);
        }
        Ok(Self {
            sp,
            a_delta,
            b_delta,
            dtau,
        })
    }
}

/// The LMIs of one block (module notes, delta form) at H2 scale h, bordered by the output for
/// a mixed design (`gamma_bar`, γ̄ = γ/p): returns (P, Y_δ, Z).
fn add_sampled_block(
    pb: &mut LmiProblem,
    dp: &SampledProblem,
    idx: BlockIndex,
    (h, gamma_bar): (f64, Option<f64>),
    tag: &str,
) -> Result<(Var, Var, Var)> {
    let sp = &dp.sp;
    let (st, me, wi, zo) = idx;
    let (n, nw, nz) = (st.len(), wi.len(), zo.len());
    let (p, y, z) = add_cost_lmis(pb, sp, idx, tag)?;
    pb.minimize_trace(z, 1.0)?;
    let eye = DMatrix::<f64>::identity(n, n);
    let root_omega = sp.scaling.omega.sqrt() / h;
    let root_dtau = eye.clone() * dp.dtau.sqrt();
    let czt = sub(&sp.c_z, zo, st).transpose();
    for k in 0..sp.vertices.len() {
        let a = sub(&dp.a_delta[k], st, st);
        let c = sub(&sp.c[k], me, st);
        let bw = sub(&dp.b_delta[k], st, wi);
        let dw = sub(&sp.d_w[k], me, wi);
        let sizes = if gamma_bar.is_some() {
            vec![n, n, nw, nz]
        } else {
            vec![n, n, nw]
        };
        let mut e = BlockExpr::new(&sizes);
        e.product(0, 0, &eye, p, &a)?; // He(P Ā_δ)
        e.product(0, 0, &eye, y, &c)?; // He(Y C̄)
        e.product(0, 1, &root_dtau, p, &a)?; // √Δτ M
        e.product(0, 1, &root_dtau, y, &c)?;
        e.symmetric_var(1, p, -1.0)?;
        e.product(0, 2, &eye, p, &(&bw * root_omega))?;
        e.product(0, 2, &eye, y, &(&dw * root_omega))?;
        e.constant(2, 2, &(-DMatrix::<f64>::identity(nw, nw)))?;
        if let Some(g) = gamma_bar {
            // MIXED: the output border, γ² → ω γ̄²/h² in these units (module notes), its row
            // and column divided by that γ so that the corner is −I (the same sign; Clarabel
            // ends in numerical trouble with a corner of 1e3 against O(1) blocks).
            let inv_g = h / (sp.scaling.omega.sqrt() * g);
            e.constant(0, 3, &(&czt * inv_g))?;
            e.constant(1, 3, &(&czt * (dp.dtau.sqrt() * inv_g)))?;
            e.constant(3, 3, &(-DMatrix::<f64>::identity(nz, nz)))?;
        }
        pb.constrain(
            &format!("sampled H2{tag} vertex {k}"),
            e,
            Sense::NegativeDefinite,
            sp.epsilon,
        )?;
    }
    Ok((p, y, z))
}

/// One solve at scale h (`certify`: refuse a solution that fails the re-check).
fn solve_sampled(
    dp: &SampledProblem,
    blocks: &[BlockIndex],
    (h, gamma_bar): (f64, Option<f64>),
    settings: &SolveSettings,
    certify: bool,
) -> Result<H2Solve> {
    let mut pb = LmiProblem::new();
    let (vars, zs) = add_blocks(&mut pb, blocks, |pb, idx, tag| {
        add_sampled_block(pb, dp, idx, (h, gamma_bar), tag)
    })?;
    let sol = pb.solve(settings)?;
    if !certify {
        return H2Solve::collect(blocks, &vars, &zs, sol);
    }
    let sol = match sampled_certified(&pb, &sol) {
        // One retry with the PSD cones whole: the mixed design's border left the decomposed
        // problem in NumericalError on the 0.01-TU loop noise, where the whole one solves (as
        // `synthesis::solve_certified` does). A first solve that passes is never re-solved.
        Err(first) => {
            let whole = pb.solve_with(settings, false)?;
            sampled_certified(&pb, &whole).map_err(|_| first)?;
            whole
        }
        Ok(()) => sol,
    };
    H2Solve::collect(blocks, &vars, &zs, sol)
}

/// The re-check of a sampled solve. The δ-form's extra block leaves Clarabel "AlmostSolved" at
/// 1e-9 where the same optimum is "Solved" at 1e-8 (to 1e-10 in tr Z); the certificate is the
/// re-check, not the status.
fn sampled_certified(pb: &LmiProblem, sol: &crate::lmi::LmiSolution) -> Result<()> {
    if !(sol.solved || sol.status == "AlmostSolved") {
        return Err(CoreError::Synthesis(format!(
            "Clarabel finished with status {} after {} iterations",
            sol.status, sol.iterations
        )));
    }
    recheck(pb, sol)
}

/// Minimizes the certified bound tr Z on the steady mean square position error of the sampled
/// observer at interval `dt` (module notes); with `gamma_bound` the ℓ2 gain from the held
/// inputs to the position error is also certified to be at most that γ (mixed H2/H∞ at the
/// sensor rate). The options' pole regions and gain bound must be unset.
pub fn synthesize_sampled_h2(
    model: &LpvModel,
    bx: &RangeBox,
    opts: &SynthesisOptions,
    dt: f64,
    gamma_bound: Option<f64>,
) -> Result<SampledH2Design> {
    if let Some(g) = gamma_bound {
        ensure(g.is_finite() && g > 0.0, || {
            format!("gamma_bound must be positive and finite, got {g}")
        })?;
    }
    let dp = SampledProblem::new(model, bx, opts, dt)?;
    let gamma_bar = gamma_bound.map(|g| g / dp.sp.scaling.p);
    let blocks = problem_blocks(decoupled(&dp.sp, opts.decouple));
    // The scale from a first, loose solve, as for the continuous design.
    let loose = SolveSettings {
        tol: 1e-5_f64.max(opts.settings.tol),
        ..opts.settings
    };
    let h0 = prior_h2_scale(&dp.sp);
    // The pure H2 problem sets the scale also for a mixed design, as for the continuous one.
    let h = rescaled(h0, solve_sampled(&dp, &blocks, (h0, None), &loose, false));
    let (solved, h) = over_scales(h, |h| {
        solve_sampled(&dp, &blocks, (h, gamma_bar), &opts.settings, true)
    })?;
    // L_δ maps back as the continuous gain does; L_d = Δt L_δ.
    let mut design = into_design(dp.sp, solved, h, gamma_bound);
    design.l *= dt;
    Ok(SampledH2Design { design, dt })
}

/// The sampled bounded real lemma of one block (module notes, H∞ at the sensor rate): (P, Y_δ).
fn add_sampled_hinf_block(
    pb: &mut LmiProblem,
    dp: &SampledProblem,
    idx: BlockIndex,
    gamma: Var,
    tag: &str,
) -> Result<(Var, Var)> {
    let sp = &dp.sp;
    let (st, me, wi, zo) = idx;
    let (n, nw, nz) = (st.len(), wi.len(), zo.len());
    let p = pb.symmetric(n);
    let y = pb.full(n, me.len());
    lyapunov_positive(pb, p, n, tag, sp.epsilon)?;
    let eye = DMatrix::<f64>::identity(n, n);
    let root_dtau = eye.clone() * dp.dtau.sqrt();
    let cz = sub(&sp.c_z, zo, st);
    for k in 0..sp.vertices.len() {
        let a = sub(&dp.a_delta[k], st, st);
        let c = sub(&sp.c[k], me, st);
        let bw = sub(&dp.b_delta[k], st, wi);
        let dw = sub(&sp.d_w[k], me, wi);
        // Blocks (e, w, z, P).
        let mut e = BlockExpr::new(&[n, nw, nz, n]);
        e.product(0, 0, &eye, p, &a)?; // He(M), M = P Ā_δ + Y C̄
        e.product(0, 0, &eye, y, &c)?;
        e.product(0, 1, &eye, p, &bw)?; // P B̄_δ + Y D̄_w
        e.product(0, 1, &eye, y, &dw)?;
        e.constant(0, 2, &cz.transpose())?;
        e.product(0, 3, &root_dtau, p, &a)?; // √Δτ M
        e.product(0, 3, &root_dtau, y, &c)?;
        e.constant(2, 3, &(&cz * dp.dtau.sqrt()))?;
        e.scaled(1, gamma, &(-DMatrix::<f64>::identity(nw, nw)))?;
        e.scaled(2, gamma, &(-DMatrix::<f64>::identity(nz, nz)))?;
        e.symmetric_var(3, p, -1.0)?;
        pb.constrain(
            &format!("sampled BRL{tag} vertex {k}"),
            e,
            Sense::NegativeDefinite,
            sp.epsilon,
        )?;
    }
    Ok((p, y))
}

/// Minimizes the certified ℓ2 gain γ of the sampled observer at interval `dt` (module notes,
/// H∞ at the sensor rate). The options' pole regions and gain bound must be unset: the sample
/// rate bounds the gain.
pub fn synthesize_sampled_hinf(
    model: &LpvModel,
    bx: &RangeBox,
    opts: &SynthesisOptions,
    dt: f64,
) -> Result<SampledHinfDesign> {
    let dp = SampledProblem::new(model, bx, opts, dt)?;
    let blocks = problem_blocks(decoupled(&dp.sp, opts.decouple));
    let s = solve_min_gamma(&blocks, &opts.settings, |pb, idx, gamma, tag| {
        add_sampled_hinf_block(pb, &dp, idx, gamma, tag)
    })?;
    let (sol, p_bar, l_bar, gamma_bar) = (s.sol, s.p_bar, s.l_bar, s.gamma_bar);
    let sp = dp.sp;
    let (l, p, gamma) = sp.unscale(&p_bar, &l_bar, gamma_bar);
    Ok(SampledHinfDesign {
        design: ObserverDesign {
            l: l * dt,
            p,
            gamma,
            vertices: sp.vertices,
            status: sol.status,
            iterations: sol.iterations,
            solve_time: sol.solve_time,
            scaling: sp.scaling,
            accel: None,
        },
        dt,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::guaranteed_cost::synthesize_h2;
    use crate::synthesis::Polytope;

    fn noise_model() -> LpvModel {
        crate::guaranteed_cost::test_model(300.0, 2500.0)
    }

    /// As Δt → 0 the sampled bound tends to the continuous one and L_d/Δt to its gain, at
    /// first order (the δ-form LMI differs from the continuous one by O(Δt)).
    #[test]
    fn sampled_design_tends_to_the_continuous_one() {
        let m = noise_model();
        let opts = SynthesisOptions {
            polytope: Polytope::Surface { r1: 2, r2: 3 },
            ..Default::default()
        };
        let c = synthesize_h2(&m, &RangeBox::PAPER, &opts, None).unwrap();
        let mut gaps = Vec::new();
        for dt in [1e-4, 1e-5, 1e-6] {
            let d = synthesize_sampled_h2(&m, &RangeBox::PAPER, &opts, dt, None)
                .unwrap()
                .design;
            let dl = (d.l / dt - c.l).amax() / c.l.amax();
            gaps.push(((d.bound / c.bound - 1.0).abs(), dl));
        }
        // Measured: bound gaps 2.0e-4, 1.3e-5, 1.2e-6 and gain gaps 8.7e-3, 8.5e-4, 5.7e-5:
        // first order in Δt (the solver's 1e-9 is far below); asserted with a factor 5.
        assert!(gaps[2].0 < 6e-6 && gaps[2].1 < 3e-4, "{gaps:?}");
        assert!(
            gaps[2].0 < gaps[0].0 * 0.05 && gaps[2].1 < gaps[0].1 * 0.05,
            "{gaps:?}"
        );
    }

    /// The sampled H∞ optimum tends to the continuous one (no pole region) as Δt → 0, and a
    /// mixed design at the sensor rate tends to the continuous mixed design with the same γ.
    #[test]
    fn sampled_hinf_and_mixed_tend_to_the_continuous_designs() {
        let m = noise_model();
        let opts = SynthesisOptions {
            polytope: Polytope::Surface { r1: 2, r2: 3 },
            ..Default::default()
        };
        let c = crate::synthesis::synthesize(&m, &RangeBox::PAPER, &opts).unwrap();
        let g = 2.0 * c.gamma;
        let cm = synthesize_h2(&m, &RangeBox::PAPER, &opts, Some(g)).unwrap();
        let mut gaps = Vec::new();
        for dt in [1e-4, 1e-5, 1e-6] {
            let d = synthesize_sampled_hinf(&m, &RangeBox::PAPER, &opts, dt).unwrap();
            let dm = synthesize_sampled_h2(&m, &RangeBox::PAPER, &opts, dt, Some(g))
                .unwrap()
                .design;
            assert_eq!(dm.gamma_bound, Some(g));
            gaps.push((
                d.design.gamma / c.gamma - 1.0,
                (dm.bound / cm.bound - 1.0).abs(),
                (dm.l / dt - cm.l).amax() / cm.l.amax(),
            ));
        }
        // Measured: γ gaps 3.3e-3, 1.5e-4, 5.7e-6 (the sampled γ above the continuous one);
        // the mixed bound's 1.8e-4, 9.6e-6, 1.0e-6 and its gain's 8.3e-3, 8.7e-4, 9.3e-5:
        // first order in Δt or faster. Asserted with a factor 5.
        assert!(gaps.iter().all(|g| g.0 > 0.0), "{gaps:?}");
        assert!(
            gaps[2].0 < 3e-5 && gaps[2].1 < 5e-6 && gaps[2].2 < 5e-4,
            "{gaps:?}"
        );
        assert!(
            gaps[2].0 < gaps[0].0 * 0.05 && gaps[2].1 < gaps[0].1 * 0.05,
            "{gaps:?}"
        );
    }

    #[test]
    fn pole_regions_are_refused() {
        let opts = SynthesisOptions {
            disk_radius: Some(10.0),
            ..Default::default()
        };
        let e =
            synthesize_sampled_h2(&noise_model(), &RangeBox::PAPER, &opts, 1e-4, None).unwrap_err();
        assert!(e.to_string().contains("pole region"), "{e}");
        let e = synthesize_sampled_hinf(&noise_model(), &RangeBox::PAPER, &opts, 1e-4).unwrap_err();
        assert!(e.to_string().contains("pole region"), "{e}");
        let opts = SynthesisOptions::default();
        assert!(synthesize_sampled_h2(&noise_model(), &RangeBox::PAPER, &opts, 0.0, None).is_err());
        assert!(synthesize_sampled_hinf(&noise_model(), &RangeBox::PAPER, &opts, 0.0).is_err());
        for g in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let e = synthesize_sampled_h2(&noise_model(), &RangeBox::PAPER, &opts, 1e-4, Some(g))
                .unwrap_err();
            assert!(e.to_string().contains("gamma_bound"), "{e}");
        }
    }
}
