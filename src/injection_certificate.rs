//! The certificate of the H∞ observer with a saturated output injection
//! (`bounded_injection`): the design's bounded real lemma with the gain fixed, at every vertex
//! of its θ polytope times the corners of the factors' square [α, 1]².
//!
//! With each body's injection scaled by c_b ∈ [α, 1] the error system is
//! e' = (A(θ) + L C_b C_y(θ)) e + (B_w + L C_b D_w(θ)) w, C_b = diag(c₁I₃, c₂I₃), affine in
//! (θ, c₁, c₂); one P ≻ 0 at every vertex certifies ‖z̃‖₂ ≤ γ_α ‖w‖₂ for every parameter
//! trajectory and every time-varying c_b in [α, 1]. The LMIs are posed in the synthesis's
//! balanced units (`synthesis::ScaledProblem`) and, for a gain with the axis structure, on its
//! in-plane and out-of-plane blocks (the factors scale whole columns, so the structure stays).

use nalgebra::{DMatrix, Matrix6};

use crate::bounded_injection::scale_columns;
use crate::error::{ensure, CoreError, Result};
use crate::lmi::{BlockExpr, LmiProblem, Sense};
use crate::model::{LpvModel, RangeBox};
use crate::synthesis::{decoupled, problem_blocks, solve_certified, sub, ScaledProblem};
use crate::synthesis::{BlockIndex, SynthesisOptions};

/// The certificate of a saturated gain: γ_α and the Lyapunov matrix (original coordinates).
#[derive(Debug, Clone)]
pub struct SectorCertificate {
    /// The sector's lower end α (each body's injection scaled by c_b ∈ [α, 1]).
    pub alpha: f64,
    /// Certified L2 gain from w to the position error.
    pub gamma: f64,
    /// P of the bounded real lemma.
    pub p: Matrix6<f64>,
}

/// The corners of the factors' square [α, 1]² (one when α = 1).
fn corners(alpha: f64) -> Vec<(f64, f64)> {
    if alpha == 1.0 {
        vec![(1.0, 1.0)]
    } else {
        vec![(alpha, alpha), (alpha, 1.0), (1.0, alpha), (1.0, 1.0)]
    }
}

/// The bounded real lemma of one block with L̄ fixed, at every vertex and corner.
fn add_fixed_gain_block(
    pb: &mut LmiProblem,
    sp: &ScaledProblem,
    l_bar: &Matrix6<f64>,
    alpha: f64,
    (idx, gamma, tag): (BlockIndex, crate::lmi::Var, &str),
) -> Result<crate::lmi::Var> {
    let (st, me, wi, zo) = idx;
    let (n, nw, nz) = (st.len(), wi.len(), zo.len());
    let p = pb.symmetric(n);
    let eye = DMatrix::<f64>::identity(n, n);
    crate::synthesis::lyapunov_positive(pb, p, n, tag, sp.epsilon)?;
    let bw = sub(&sp.b_w, st, wi);
    let czt = sub(&sp.c_z, zo, st).transpose();
    for (k, _) in sp.vertices.iter().enumerate() {
        for (c1, c2) in corners(alpha) {
            let mut lc = *l_bar;
            scale_columns(&mut lc, (c1, c2));
            let lb = sub(&DMatrix::from_column_slice(6, 6, lc.as_slice()), st, me);
            let a = sub(&sp.a[k], st, st) + &lb * sub(&sp.c[k], me, st);
            let b = &bw + &lb * sub(&sp.d_w[k], me, wi);
            let mut brl = BlockExpr::new(&[n, nw, nz]);
            brl.product(0, 0, &eye, p, &a)?;
            brl.product(0, 1, &eye, p, &b)?;
            brl.constant(0, 2, &czt)?;
            brl.scaled(1, gamma, &(-DMatrix::<f64>::identity(nw, nw)))?;
            brl.scaled(2, gamma, &(-DMatrix::<f64>::identity(nz, nz)))?;
            pb.constrain(
                &format!("BRL{tag} vertex {k} c = ({c1}, {c2})"),
                brl,
                Sense::NegativeDefinite,
                sp.epsilon,
            )?;
        }
    }
    Ok(p)
}

/// The smallest γ certified for gain `l` with each body's injection scaled by any
/// time-varying c_b ∈ [α, 1] (module notes), over the polytope of `opts` on `bx`. An
/// infeasible sector is a `Synthesis` error.
pub fn sector_certificate(
    model: &LpvModel,
    bx: &RangeBox,
    opts: &SynthesisOptions,
    l: &Matrix6<f64>,
    alpha: f64,
) -> Result<SectorCertificate> {
    ensure(alpha.is_finite() && alpha > 0.0 && alpha <= 1.0, || {
        format!("alpha must lie in (0, 1], got {alpha}")
    })?;
    ensure(l.iter().all(|v| v.is_finite()), || {
        "observer gain L must be finite".to_string()
    })?;
    let sp = ScaledProblem::new(model, bx, opts)?;
    let sc = &sp.scaling;
    // L̄ = T⁻¹ L η / ω, the inverse of `ScaledProblem::unscale`.
    let l_bar = Matrix6::from_fn(|i, j| l[(i, j)] * sc.eta / (sc.omega * sc.t[i]));
    let structured = decoupled(&sp, opts.decouple) && crate::observer::is_axis_structured(l);
    let blocks = problem_blocks(structured);
    let mut pb = LmiProblem::new();
    let gamma = pb.scalar();
    let mut ps = Vec::new();
    for (i, idx) in blocks.iter().enumerate() {
        let tag = if structured { ["(xy)", "(z)"][i] } else { "" };
        ps.push(add_fixed_gain_block(
            &mut pb,
            &sp,
            &l_bar,
            alpha,
            (*idx, gamma, tag),
        )?);
    }
    pb.minimize(gamma, 1.0)?;
    let sol = solve_certified(&pb, &opts.settings)?;
    let mut p_bar = DMatrix::<f64>::zeros(6, 6);
    for (idx, p) in blocks.iter().zip(&ps) {
        let v = p.value(&sol.x);
        for (i, &si) in idx.0.iter().enumerate() {
            for (j, &sj) in idx.0.iter().enumerate() {
                p_bar[(si, sj)] = v[(i, j)];
            }
        }
    }
    let l_dyn = DMatrix::from_column_slice(6, 6, l_bar.as_slice());
    let (_, p, g) = sp.unscale(&p_bar, &l_dyn, gamma.value(&sol.x)[(0, 0)]);
    Ok(SectorCertificate { alpha, gamma: g, p })
}

/// The smallest α in [`lo`, 1] whose sector is certified, by bisection on log α to a ratio of
/// 1 + `rtol`, with its certificate; `Ok(None)` when even α = 1 (the design itself) fails.
pub fn smallest_certified_alpha(
    model: &LpvModel,
    bx: &RangeBox,
    opts: &SynthesisOptions,
    l: &Matrix6<f64>,
    (lo, rtol): (f64, f64),
) -> Result<Option<SectorCertificate>> {
    ensure(lo.is_finite() && lo > 0.0 && lo < 1.0, || {
        format!("the lower end of the search must lie in (0, 1), got {lo}")
    })?;
    // Below ~1e-16 the bisection would stop at two neighbouring floats and never end.
    ensure(
        rtol.is_finite() && rtol >= crate::limits::MIN_BISECTION_RTOL,
        || {
            format!(
                "rtol must be finite and at least {:e}, got {rtol:e}",
                crate::limits::MIN_BISECTION_RTOL
            )
        },
    )?;
    let certify = |a: f64| match sector_certificate(model, bx, opts, l, a) {
        Ok(c) => Ok(Some(c)),
        Err(CoreError::Synthesis(_)) => Ok(None),
        Err(e) => Err(e),
    };
    let Some(mut best) = certify(1.0)? else {
        return Ok(None);
    };
    if let Some(c) = certify(lo)? {
        return Ok(Some(c));
    }
    let (mut bad, mut good) = (lo, 1.0_f64);
    while good / bad > 1.0 + rtol {
        crate::cancel::check()?;
        let mid = (bad * good).sqrt();
        match certify(mid)? {
            Some(c) => {
                good = mid;
                best = c;
            }
            None => bad = mid,
        }
    }
    Ok(Some(best))
}
