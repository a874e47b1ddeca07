//! H2 (guaranteed-cost) and mixed H2/H∞ observer synthesis over the parameter polytope.
//!
//! The error system e' = A_cl(θ) e + B_cl(θ) w, A_cl = A + L C_y, B_cl = B_w + L D_w, driven by
//! white w of unit intensity (B_w and D_w carry the noise intensities), has a steady-state
//! covariance bounded by X = P⁻¹ for every parameter trajectory in the polytope Θ if one
//! P ≻ 0 satisfies, at every vertex (with Y = P L),
//!
//! ```text
//! ⎡ He(P A + Y C_y)   P B_w + Y D_w ⎤
//! ⎣       *               −I        ⎦ ≺ 0     ⇔   A_cl X + X A_clᵀ + B_cl B_clᵀ ≺ 0,
//! ```
//!
//! because then Σ(t) − X, Σ the covariance of e(t), obeys d(Σ − X)/dt ≼ A_cl(Σ − X) +
//! (Σ − X)A_clᵀ and decays (quadratic stability), however fast θ(t) varies. With
//! [Z, C_z; C_zᵀ, P] ≻ 0 the position covariance C_z Σ C_zᵀ is bounded by Z in the limit, and
//! tr Z is minimized: a certified bound on the mean square position error (the guaranteed
//! cost; Petersen & McFarlane 1994, and Scherer, Gahinet & Chilali 1997 for the LMI form).
//! The LMI is affine in θ (the noise enters through D_w, i.e. D_w D_wᵀ enters the Riccati form
//! linearly), so the vertices suffice.
//!
//! MIXED H2/H∞ (Scherer, Gahinet & Chilali 1997, one Lyapunov matrix): the bounded real lemma
//! He(Q A_cl) + Q B_cl B_clᵀ Q/γ + C_zᵀC_z/γ ≺ 0 with Q = γ P reads He(P A_cl) +
//! P B_cl B_clᵀ P + C_zᵀC_z/γ² ≺ 0, which is the H2 inequality with C_zᵀC_z/γ² added to its
//! (1, 1) block. Imposing that one instead of the H2 LMI certifies both: the L2 gain from w
//! to the position error is at most γ, and tr Z still bounds the mean square position error.
//!
//! Posed in the balanced units of [`crate::synthesis::ScaledProblem`]. Time scaling τ = ω t
//! leaves the steady covariance unchanged when the white input is rescaled: white noise of
//! unit intensity in t has intensity ω in τ, so the scaled input matrix is √ω (B̄_w + L̄ D̄_w)
//! and X̄ = T⁻¹ X T⁻ᵀ; the position covariance is p² C̄_z X̄ C̄_zᵀ.
//!
//! H2_SCALE. The balanced units of the H∞ problem leave X̄ far from O(1) (about 100 on the
//! paper scenario's position against P̄ ≈ 0.01), and Clarabel then stops with a cost LMI
//! violated by 1e-6. The noise inputs are therefore divided by a further scale h (X̃ = X̄/h²,
//! P̃ = h² P̄, Z̃ = Z̄/h²), chosen from a first, loose solve so that tr Z̃ = 3. In these units
//! (congruence by T, times h²/ω) the mixed term is C̄_zᵀC̄_z h²/(ω γ̄²), γ̄ = γ/p.

use nalgebra::{DMatrix, Matrix3, Matrix6};

mod noise_bound;
pub mod periodic;
pub use noise_bound::{noise_bound, NoiseBound};

use crate::error::{ensure, Result};
use crate::lmi::{BlockExpr, LmiProblem, LmiSolution, Sense, SolveSettings, Var};
use crate::model::{LpvModel, RangeBox, Theta};
use crate::synthesis::{
    add_pole_regions, assemble, decoupled, problem_blocks, solve_certified, sub, AccelStates,
    BlockIndex, ScaledProblem, Scaling, SynthesisOptions,
};

/// An H2 (guaranteed-cost) observer design: on the plain model (`M` = `Matrix6`), or on the
/// model with the acceleration states of `dmc_design` (`M` = `DMatrix`: L 9 × 6, P 9 × 9).
#[derive(Debug, Clone)]
pub struct H2Design<M = Matrix6<f64>> {
    /// Observer gain of eq. `obs`; with acceleration states rows 6–8 are theirs.
    pub l: M,
    /// Lyapunov matrix: P⁻¹ bounds the steady-state error covariance (original units).
    pub p: M,
    /// Z ≽ C_z P⁻¹ C_zᵀ: bound on the position error covariance (DU²).
    pub z: Matrix3<f64>,
    /// tr Z, the certified bound on the mean square position error (DU²).
    pub bound: f64,
    /// The γ imposed by the mixed design (None for pure H2).
    pub gamma_bound: Option<f64>,
    /// The H2 scale h of the solve (module notes): noise inputs divided by h.
    pub h2_scale: f64,
    /// The θ vertices.
    pub vertices: Vec<Theta>,
    /// Clarabel's status.
    pub status: String,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Setup plus solve time, seconds.
    pub solve_time: f64,
    /// The balanced units.
    pub scaling: Scaling,
    /// The acceleration states the design carries (None on the plain model).
    pub accel: Option<AccelStates>,
}

/// The variables (P, Y, Z) of one block with P ≻ 0 and the cost LMI [Z, C_z; C_zᵀ, P] ≻ 0
/// (⇔ Z ≻ C_z P⁻¹ C_zᵀ), shared by every H2-type design.
pub(crate) fn add_cost_lmis(
    pb: &mut LmiProblem,
    sp: &ScaledProblem,
    idx: BlockIndex,
    tag: &str,
) -> Result<(Var, Var, Var)> {
    let (st, me, _, zo) = idx;
    let (n, nz) = (st.len(), zo.len());
    let p = pb.symmetric(n);
    let y = pb.full(n, me.len());
    let z = pb.symmetric(nz);
    crate::synthesis::lyapunov_positive(pb, p, n, tag, sp.epsilon)?;
    let mut cost = BlockExpr::new(&[nz, n]);
    cost.symmetric_var(0, z, 1.0)?;
    cost.constant(0, 1, &sub(&sp.c_z, zo, st))?;
    cost.symmetric_var(1, p, 1.0)?;
    pb.constrain(
        &format!("cost{tag}"),
        cost,
        Sense::PositiveDefinite,
        sp.epsilon,
    )?;
    Ok((p, y, z))
}

/// Adds the H2 LMIs of one block (and the fixed-γ bounded real lemma when `gamma_bar`):
/// returns (P, Y, Z).
fn add_h2_block(
    pb: &mut LmiProblem,
    sp: &ScaledProblem,
    idx: BlockIndex,
    (h, gamma_bar): (f64, Option<f64>),
    tag: &str,
) -> Result<(Var, Var, Var)> {
    let (st, me, wi, zo) = idx;
    let (n, nw) = (st.len(), wi.len());
    let (p, y, z) = add_cost_lmis(pb, sp, idx, tag)?;
    pb.minimize_trace(z, 1.0)?;
    let eye = DMatrix::<f64>::identity(n, n);
    let eps = sp.epsilon;
    let root_omega = sp.scaling.omega.sqrt() / h;
    let h2_sq = h * h;
    let bw = sub(&sp.b_w, st, wi);
    let cz = sub(&sp.c_z, zo, st);

    for k in 0..sp.vertices.len() {
        let a = sub(&sp.a[k], st, st);
        let c = sub(&sp.c[k], me, st);
        let dw = sub(&sp.d_w[k], me, wi);
        let mut h2 = BlockExpr::new(&[n, nw]);
        h2.product(0, 0, &eye, p, &a)?;
        h2.product(0, 0, &eye, y, &c)?;
        h2.product(0, 1, &eye, p, &(&bw * root_omega))?;
        h2.product(0, 1, &eye, y, &(&dw * root_omega))?;
        h2.constant(1, 1, &(-DMatrix::<f64>::identity(nw, nw)))?;
        if let Some(g) = gamma_bar {
            // MIXED: + C̄_zᵀC̄_z h²/(ω γ̄²) (module notes).
            let w = h2_sq / (sp.scaling.omega * g * g);
            h2.constant(0, 0, &(cz.transpose() * &cz * w))?;
        }
        pb.constrain(
            &format!("H2{tag} vertex {k}"),
            h2,
            Sense::NegativeDefinite,
            eps,
        )?;
        add_pole_regions(pb, sp, (&a, &c), (p, y), &format!("{tag} vertex {k}"))?;
    }
    Ok((p, y, z))
}

/// Minimizes the certified bound tr Z on the steady-state position error covariance (module
/// notes); with `gamma_bound` the L2 gain from w to the position error is also certified to be
/// at most that γ (mixed H2/H∞ on one Lyapunov matrix). `opts.gain_bound` is not used.
pub fn synthesize_h2(
    model: &LpvModel,
    bx: &RangeBox,
    opts: &SynthesisOptions,
    gamma_bound: Option<f64>,
) -> Result<H2Design> {
    if let Some(g) = gamma_bound {
        ensure(g.is_finite() && g > 0.0, || {
            format!("gamma_bound must be positive and finite, got {g}")
        })?;
    }
    ensure(opts.gain_bound.is_none(), || {
        "gain_bound is not available for the H2 design".to_string()
    })?;
    synthesize_h2_noise(model, bx, opts, gamma_bound, None)
}

/// [`synthesize_h2`] with the measurement noise given as a full matrix: D_w = [0, R] at every
/// vertex, R R ᵀ the (6 × 6) intensity of the innovation noise (rad² TU; `noise_bound` gives
/// a cover of sampled covariances), in place of blkdiag(W₁ I₃, W₂ I₃). The model's weights
/// then only set the measurement scale η. A full R couples the axes: the problem is solved
/// undecoupled (`decoupled` sees the structure).
pub fn synthesize_h2_noise(
    model: &LpvModel,
    bx: &RangeBox,
    opts: &SynthesisOptions,
    gamma_bound: Option<f64>,
    noise_root: Option<&Matrix6<f64>>,
) -> Result<H2Design> {
    synthesize_h2_weighted(model, bx, opts, gamma_bound, noise_root, None)
}

/// [`synthesize_h2_noise`] minimizing a weighted trace tr(W Z) of the position bound (W ≻ 0,
/// 3 × 3): the cost output becomes W^½ C_z, so tr Z̃ ≥ tr(W C_z X C_zᵀ). The design's Z is then
/// mapped back, Z = W^-½ Z̃ W^-½ ≽ C_z X C_zᵀ, so `z` and `bound` keep their meaning (a bound
/// on the position covariance and its trace) and tr(W Z) is the objective. A W that couples
/// the axes leaves the problem undecoupled (`decoupled` sees the structure). Not with
/// `gamma_bound` (the mixed term would weight the L2 gain's output too).
pub fn synthesize_h2_weighted(
    model: &LpvModel,
    bx: &RangeBox,
    opts: &SynthesisOptions,
    gamma_bound: Option<f64>,
    noise_root: Option<&Matrix6<f64>>,
    position_weight: Option<&Matrix3<f64>>,
) -> Result<H2Design> {
    let mut sp = ScaledProblem::new(model, bx, opts)?;
    let roots = position_weight.map(weight_roots).transpose()?;
    if let Some((root, _)) = &roots {
        ensure(gamma_bound.is_none(), || {
            "position_weight is not available with gamma_bound".to_string()
        })?;
        let r = DMatrix::from_iterator(3, 3, root.iter().copied());
        sp.c_z = &r * &sp.c_z;
    }
    if let Some(r) = noise_root {
        ensure(r.iter().all(|v| v.is_finite()), || {
            "noise_root must be finite".to_string()
        })?;
        let mut d = DMatrix::<f64>::zeros(6, 9);
        for i in 0..6 {
            for j in 0..6 {
                d[(i, 3 + j)] = r[(i, j)] / sp.scaling.eta;
            }
        }
        for dk in &mut sp.d_w {
            dk.copy_from(&d);
        }
    }
    let structured = decoupled(&sp, opts.decouple);
    let blocks = problem_blocks(structured);
    let (solved, h) = solve_scaled_h2(&sp, &blocks, &opts.settings, gamma_bound)?;
    let mut design = into_design(sp, solved, h, gamma_bound);
    if let Some((_, inv_root)) = roots {
        let z = inv_root * design.z * inv_root;
        design.z = (z + z.transpose()) * 0.5;
        design.bound = design.z.trace();
    }
    Ok(design)
}

/// (W^½, W^-½) of a position weight, refused unless finite, symmetric and positive definite.
fn weight_roots(w: &Matrix3<f64>) -> Result<(Matrix3<f64>, Matrix3<f64>)> {
    ensure(w.iter().all(|v| v.is_finite()), || {
        format!("position_weight must be finite, got {:?}", w.as_slice())
    })?;
    ensure((w - w.transpose()).amax() <= 1e-12 * w.amax(), || {
        format!("position_weight must be symmetric, got {:?}", w.as_slice())
    })?;
    let e = nalgebra::SymmetricEigen::new(*w);
    let (lo, hi) = (e.eigenvalues.min(), e.eigenvalues.max());
    ensure(lo > 1e-12 * hi && hi > 0.0, || {
        format!("position_weight must be positive definite, got eigenvalues {lo:e} … {hi:e}")
    })?;
    let q = e.eigenvectors;
    let root = q * Matrix3::from_diagonal(&e.eigenvalues.map(f64::sqrt)) * q.transpose();
    let inv = q * Matrix3::from_diagonal(&e.eigenvalues.map(|v| 1.0 / v.sqrt())) * q.transpose();
    Ok((root, inv))
}

/// The certified H2 solve of a scaled problem on its blocks (H2_SCALE of the module notes):
/// the solve and its scale h. Shared by the plain design and the compensated one
/// (`dmc_design`), whose problem has three more states.
pub(crate) fn solve_scaled_h2(
    sp: &ScaledProblem,
    blocks: &[BlockIndex],
    settings: &SolveSettings,
    gamma_bound: Option<f64>,
) -> Result<(H2Solve, f64)> {
    let gamma_bar = gamma_bound.map(|g| g / sp.scaling.p);
    // H2_SCALE: a first solve at a loose tolerance with the a-priori h, then h² = tr Z̃ / 3 so
    // that Z̃ and P̃ are O(1) in the solve that counts.
    let mut h = prior_h2_scale(sp);
    let loose = SolveSettings {
        tol: 1e-5_f64.max(settings.tol),
        ..*settings
    };
    // The pure H2 problem sets the scale also for a mixed design (whose first, loose solve
    // at the a-priori h stalls on the paper scenario).
    h = rescaled(h, solve_h2(sp, blocks, (h, None), &loose, false));
    over_scales(h, |h| solve_h2(sp, blocks, (h, gamma_bar), settings, true))
}

/// The certified solve at scale h, else at 3h, else at h/3: the optimum does not depend on h,
/// only the conditioning does, and a scale that leaves Clarabel stalled or in numerical
/// trouble (which depends on the CPU's LAPACK kernels) is replaced. Returns the solve and
/// the scale that gave it; the first failure if none does.
pub(crate) fn over_scales<T>(h: f64, solve: impl Fn(f64) -> Result<T>) -> Result<(T, f64)> {
    let mut first = None;
    for f in [1.0, 3.0, 1.0 / 3.0] {
        match solve(h * f) {
            Ok(s) => return Ok((s, h * f)),
            Err(e) => {
                first.get_or_insert(e);
            }
        }
    }
    Err(first.expect("three scales were tried"))
}

/// H2_SCALE from a first, loose solve at scale h: h √(tr Z̃ / 3) (h when it failed).
pub(crate) fn rescaled(h: f64, first: Result<H2Solve>) -> f64 {
    if let Ok(H2Solve { sol, z, .. }) = first {
        let tr = z.trace();
        if sol.solved && tr.is_finite() && tr > 0.0 {
            return h * (tr / 3.0).sqrt();
        }
    }
    h
}

/// The design in original units from a solve at H2 scale h: L as for the H∞ design,
/// P = T⁻ᵀ P̃ T⁻¹ / h² (X = P⁻¹ = h² T X̃ Tᵀ), Z = p² h² Z̃.
pub(crate) fn into_design(
    sp: ScaledProblem,
    s: H2Solve,
    h: f64,
    gamma_bound: Option<f64>,
) -> H2Design {
    let sc = sp.scaling;
    let z = s.z * (sc.p * sc.p * h * h);
    let (l, _, _) = sp.unscale(&s.p_bar, &s.l_bar, 1.0);
    let t_inv = DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
        6,
        sc.t.iter().map(|v| 1.0 / v),
    ));
    let p = &t_inv * &s.p_bar * &t_inv / (h * h);
    H2Design {
        l,
        p: Matrix6::from_iterator(p.iter().copied()),
        bound: z.trace(),
        z,
        gamma_bound,
        h2_scale: h,
        vertices: sp.vertices,
        status: s.sol.status,
        iterations: s.sol.iterations,
        solve_time: s.sol.solve_time,
        scaling: sc,
        accel: None,
    }
}

/// An a-priori H2 scale: √ of the steady position variance of a Kalman filter on a double
/// integrator x'' = w (intensity q̄), y = x + v (intensity r̄) in the balanced units,
/// √2 q̄^¼ r̄^¾, with q̄ = ω max|B̄_w|² and r̄ = ω (max|D̄_w| / mean|C̄|)².
pub(crate) fn prior_h2_scale(sp: &ScaledProblem) -> f64 {
    let omega = sp.scaling.omega;
    let bmax = sp.b_w.amax();
    let dmax = sp.d_w.iter().map(|m| m.amax()).fold(0.0, f64::max);
    let cmean = sp.c.iter().map(|m| m.amax()).sum::<f64>() / sp.c.len().max(1) as f64;
    let q = omega * bmax * bmax;
    let r = omega * (dmax / cmean).powi(2);
    let var = std::f64::consts::SQRT_2 * q.powf(0.25) * r.powf(0.75);
    if var.is_finite() && var > 0.0 {
        var.sqrt()
    } else {
        1.0
    }
}

/// One solve of the H2 LMIs: the solution, P̃, L̄ and Z̃ assembled as 3×3.
pub(crate) struct H2Solve {
    pub(crate) sol: LmiSolution,
    pub(crate) p_bar: DMatrix<f64>,
    pub(crate) l_bar: DMatrix<f64>,
    pub(crate) z: Matrix3<f64>,
}

impl H2Solve {
    /// P̃, L̄ and Z̃ assembled block by block from a solution.
    pub(crate) fn collect(
        blocks: &[BlockIndex],
        vars: &[(Var, Var)],
        zs: &[Var],
        sol: LmiSolution,
    ) -> Result<Self> {
        let (p_bar, l_bar) = assemble(blocks, vars, &sol.x)?;
        let mut z = Matrix3::zeros();
        for (idx, zv) in blocks.iter().zip(zs) {
            let zval = zv.value(&sol.x);
            for (i, &oi) in idx.3.iter().enumerate() {
                for (j, &oj) in idx.3.iter().enumerate() {
                    z[(oi, oj)] = zval[(i, j)];
                }
            }
        }
        Ok(Self {
            sol,
            p_bar,
            l_bar,
            z,
        })
    }
}

/// The (P, Y) and the Z of every block.
pub(crate) type BlockVars = (Vec<(Var, Var)>, Vec<Var>);

/// The LMIs of every block (`add` for one block, named by its tag): the (P, Y) and Z of each.
pub(crate) fn add_blocks<F>(
    pb: &mut LmiProblem,
    blocks: &[BlockIndex],
    mut add: F,
) -> Result<BlockVars>
where
    F: FnMut(&mut LmiProblem, BlockIndex, &str) -> Result<(Var, Var, Var)>,
{
    let mut vars = Vec::new();
    let mut zs = Vec::new();
    for (i, idx) in blocks.iter().enumerate() {
        let tag = if blocks.len() > 1 {
            ["(xy)", "(z)"][i]
        } else {
            ""
        };
        let (p, y, z) = add(pb, *idx, tag)?;
        vars.push((p, y));
        zs.push(z);
    }
    Ok((vars, zs))
}

/// One solve of the H2 LMIs at scale h.
/// `certify`: refuse a solution that is not solved or fails the re-check (else any solution
/// Clarabel returns, for the scale only).
fn solve_h2(
    sp: &ScaledProblem,
    blocks: &[BlockIndex],
    (h, gamma_bar): (f64, Option<f64>),
    settings: &SolveSettings,
    certify: bool,
) -> Result<H2Solve> {
    let mut pb = LmiProblem::new();
    let (vars, zs) = add_blocks(&mut pb, blocks, |pb, idx, tag| {
        add_h2_block(pb, sp, idx, (h, gamma_bar), tag)
    })?;
    let sol = if certify {
        solve_certified(&pb, settings)?
    } else {
        pb.solve(settings)?
    };
    H2Solve::collect(blocks, &vars, &zs, sol)
}

/// A model with the paper scenario's noise intensities (σ√Δt, Δt = 10 s ≈ 2.665e-5 TU):
/// process 0.01/√3, bearings (σ_E, σ_M) in arcsec.
#[cfg(test)]
pub(crate) fn test_model(sigma_e: f64, sigma_m: f64) -> LpvModel {
    use crate::sensing::noise::{NoiseModel, ARCSEC};
    let k = 2.665e-5_f64.sqrt();
    LpvModel::new(
        crate::dynamics::MU_EARTH_MOON,
        0.01 / 3f64.sqrt() * k,
        NoiseModel::constant(sigma_e * ARCSEC * k, sigma_m * ARCSEC * k).unwrap(),
    )
    .unwrap()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthesis::{synthesize, Polytope};

    fn noise_model() -> LpvModel {
        test_model(300.0, 2500.0)
    }

    /// The decoupled problem and the full one have the same optimum (the symmetry argument of
    /// `synthesis::AXIS_BLOCKS`), and the bound is the trace of Z.
    #[test]
    fn decoupled_equals_full() {
        let m = noise_model();
        let mut opts = SynthesisOptions {
            polytope: Polytope::Surface { r1: 2, r2: 4 },
            ..Default::default()
        };
        let a = synthesize_h2(&m, &RangeBox::PAPER, &opts, None).unwrap();
        opts.decouple = false;
        let b = synthesize_h2(&m, &RangeBox::PAPER, &opts, None).unwrap();
        assert!(
            (a.bound / b.bound - 1.0).abs() < 1e-5,
            "{} {}",
            a.bound,
            b.bound
        );
        assert!((a.z.trace() - a.bound).abs() <= 1e-15 * a.bound);
        // Z bounds C_z P⁻¹ C_zᵀ.
        let x = a.p.try_inverse().unwrap();
        let pos = x.fixed_view::<3, 3>(0, 0).into_owned();
        assert!((a.z - pos).symmetric_eigenvalues().min() > -1e-9 * a.bound);
    }

    /// The weighted trace: W = I is the plain design to the bit; W = diag(1, 10, 1) trades x
    /// for y (its tr(W Z) is the least of the two designs', its unweighted trace the larger),
    /// and a bad W is refused. The trade is small (measured 5.6e-5 of tr(W Z)): the optimal
    /// X is nearly the least in the matrix order, as a Kalman filter's covariance is, so every
    /// weight nearly agrees on it. (A weight on z alone changes nothing: the out-of-plane block
    /// is a problem of its own.)
    #[test]
    fn weighted_trace_is_minimized() {
        let m = noise_model();
        let opts = SynthesisOptions {
            polytope: Polytope::Surface { r1: 2, r2: 3 },
            ..Default::default()
        };
        let plain = synthesize_h2(&m, &RangeBox::PAPER, &opts, None).unwrap();
        let eye = Matrix3::identity();
        let same =
            synthesize_h2_weighted(&m, &RangeBox::PAPER, &opts, None, None, Some(&eye)).unwrap();
        assert_eq!(same.l, plain.l);
        assert_eq!(same.bound, plain.bound);
        let w = Matrix3::from_diagonal(&nalgebra::Vector3::new(1.0, 10.0, 1.0));
        let d = synthesize_h2_weighted(&m, &RangeBox::PAPER, &opts, None, None, Some(&w)).unwrap();
        let wtr = |z: &Matrix3<f64>| (w * z).trace();
        assert!(
            wtr(&d.z) < wtr(&plain.z) * (1.0 - 1e-5),
            "{} {}",
            wtr(&d.z),
            wtr(&plain.z)
        );
        assert!(d.z[(1, 1)] < plain.z[(1, 1)] && d.bound > plain.bound);
        for bad in [
            -w,
            w * f64::NAN,
            Matrix3::new(1.0, 2.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        ] {
            let e = synthesize_h2_weighted(&m, &RangeBox::PAPER, &opts, None, None, Some(&bad))
                .unwrap_err();
            assert!(e.to_string().contains("position_weight"), "{e}");
        }
        let e = synthesize_h2_weighted(&m, &RangeBox::PAPER, &opts, Some(1.0), None, Some(&w))
            .unwrap_err();
        assert!(e.to_string().contains("gamma_bound"), "{e}");
    }

    /// The mixed design at 10 γ* is close to the H2 design (its extra term is 1 % of the
    /// H∞-optimal one's); at 1.2 γ* it is certified with a larger H2 bound, and the bound
    /// grows as γ is pressed.
    #[test]
    fn mixed_design_trades_bound_for_gamma() {
        let m = noise_model();
        let opts = SynthesisOptions {
            polytope: Polytope::Surface { r1: 2, r2: 4 },
            ..Default::default()
        };
        let h2 = synthesize_h2(&m, &RangeBox::PAPER, &opts, None).unwrap();
        let hinf = synthesize(&m, &RangeBox::PAPER, &opts).unwrap();
        let loose = synthesize_h2(&m, &RangeBox::PAPER, &opts, Some(10.0 * hinf.gamma)).unwrap();
        let tight = synthesize_h2(&m, &RangeBox::PAPER, &opts, Some(1.2 * hinf.gamma)).unwrap();
        assert!(
            loose.bound >= h2.bound * (1.0 - 1e-6),
            "{} {}",
            loose.bound,
            h2.bound
        );
        assert!(
            loose.bound < h2.bound * 1.05,
            "{} {}",
            loose.bound,
            h2.bound
        );
        assert!(tight.bound > loose.bound * (1.0 + 1e-4));
    }

    /// Every point of a dense grid of the box lies in the surface polytope: in each range's
    /// polygon (u, c u³), checked against the polygon's edges.
    #[test]
    fn surface_polygon_contains_curve() {
        for (lo, hi, c, m) in [(0.9, 1.05, 0.98785, 4), (4.97, 90.1, 0.01215, 6)] {
            let poly = crate::synthesis::cubic_polygon(lo, hi, c, m);
            assert_eq!(poly.len(), m + 2);
            for i in 0..=2000 {
                let u = lo + (hi - lo) * i as f64 / 2000.0;
                let s = c * u * u * u;
                // Counter-clockwise polygon (lower chain left to right, chord back): every edge
                // has the point on its left.
                let n = poly.len();
                for e in 0..n {
                    let (a, b) = (poly[e], poly[(e + 1) % n]);
                    let cross = (b[0] - a[0]) * (s - a[1]) - (b[1] - a[1]) * (u - a[0]);
                    assert!(cross >= -1e-9 * s.max(1.0), "u {u} edge {e}: {cross}");
                }
            }
        }
    }
}
