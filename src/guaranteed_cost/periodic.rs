//! The periodic H2 design: a Lyapunov matrix and a gain that vary continuously along one
//! period of the orbit, so that the certificate has no switch to pay for.
//!
//! Nodes t₀ < … < t_K = t₀ + T cut the period into K segments; at node k the variables are
//! P_k ≻ 0, Y_k and Z_k, and between nodes P, Y, Z are linear in t, periodic (node K is node 0).
//! With X = P⁻¹ the error covariance Σ of e' = A_cl e + B_cl w (A_cl = A + L C_y, L = P⁻¹Y,
//! B_cl = B_w + L D_w) obeys Σ ≼ X for all t once Σ(t₀) ≼ X(t₀) if Ẋ ≽ A_cl X + X A_clᵀ +
//! B_cl B_clᵀ (X − Σ then obeys a Lyapunov equation with a positive forcing). As Ẋ = −X Ṗ X, a
//! congruence by P turns this into
//!
//! ```text
//! ⎡ Ṗ + He(P A + Y C_y)   P B_w + Y D_w ⎤
//! ⎣         *                  −I       ⎦ ≼ 0,
//! ```
//!
//! affine in (Ṗ, P, Y). On segment k, Ṗ = (P_{k+1} − P_k)/(t_{k+1} − t_k) is constant, P and Y
//! are affine in t and A, C_y, D_w affine in the vertex: the left side is affine in t for each
//! θ and affine in θ for each t, so its values on the segment × polytope are convex
//! combinations of those at the two endpoints × the vertices (Allerhand & Shaked 2011), which
//! are the LMIs imposed. [Z_k, C_z; C_zᵀ, P_k] ≻ 0 at the nodes (affine in t, so on the whole
//! segment) gives Z(t) ≽ C_z Σ(t) C_zᵀ; the objective is the time mean of tr Z over the period,
//! Σ_k w_k tr Z_k with trapezoid weights w_k = (Δ_{k−1} + Δ_k)/(2T), exact for a linear Z.
//!
//! Each segment has its own range box (its vertices) and its own measurement noise R_k
//! (D_w = [0, R_k], as `synthesize_h2_noise`). The segments share the balanced units of the
//! hull of their boxes (`ScaledProblem::with_scaling`); in them the time derivative is
//! (P̃_{k+1} − P̃_k)/(ω Δ_k) (time τ = ω t) and the H2 scale h is that of `guaranteed_cost`.
//!
//! FINITE HORIZON ([`Horizon::Finite`]). The same chain of nodes over a run's horizon
//! [t₀, t_K], not closed: K + 1 node variables (P_K is its own), and instead of periodicity the
//! initial condition Σ(t₀) ≼ X(t₀), i.e. P(t₀) ≼ Σ₀⁻¹ (linear in P; P̃₀ ≼ h² T Σ₀⁻¹ T in the
//! balanced units), Σ₀ the initial second moment of the error. The argument above then gives
//! Σ(t) ≼ X(t) on the whole horizon from that Σ₀ (no decay rate needed), so the time mean of
//! tr Z over [t₀, t_K] (trapezoid with end weights Δ₀/2 and Δ_{K−1}/2) bounds the run's mean
//! square position error itself, transient included: a Kalman filter's large-then-small gain,
//! with a certificate.

use nalgebra::{DMatrix, Matrix3, Matrix6};

use super::{over_scales, prior_h2_scale};
use crate::error::{ensure, CoreError, Result};
use crate::lmi::{BlockExpr, LmiProblem, LmiSolution, Sense, SolveSettings, Var};
use crate::model::{LpvModel, RangeBox, Theta};
use crate::synthesis::{
    decoupled, problem_blocks, solve_certified, sub, BlockIndex, ScaledProblem, Scaling,
    SynthesisOptions,
};

/// Most segments of a period or a horizon.
pub const MAX_SEGMENTS: usize = 256;

/// How the chain of nodes closes (module notes).
#[derive(Debug, Clone, Copy)]
pub enum Horizon<'a> {
    /// One period: node K is node 0 (K node variables).
    Periodic,
    /// A finite horizon from the initial second moment Σ₀ of the error (K + 1 node variables,
    /// P(t₀) ≼ Σ₀⁻¹).
    Finite {
        /// Σ₀ (symmetric positive definite, original units).
        sigma0: &'a Matrix6<f64>,
    },
}

impl Horizon<'_> {
    /// The node variables of K segments.
    fn node_count(&self, k: usize) -> usize {
        match self {
            Self::Periodic => k,
            Self::Finite { .. } => k + 1,
        }
    }

    /// The node that closes segment j of K.
    fn next(&self, j: usize, k: usize) -> usize {
        match self {
            Self::Periodic => (j + 1) % k,
            Self::Finite { .. } => j + 1,
        }
    }
}

/// A periodic or finite-horizon H2 design (module notes), in original units.
#[derive(Debug, Clone)]
pub struct PeriodicDesign {
    /// t₀ … t_K (TU), t_K = t₀ + T.
    pub nodes: Vec<f64>,
    /// P_k at the nodes: K (periodic, node K is node 0) or K + 1 (finite horizon).
    pub p: Vec<Matrix6<f64>>,
    /// Y_k = P_k L_k at the nodes; L(t) = P(t)⁻¹ Y(t).
    pub y: Vec<Matrix6<f64>>,
    /// Z_k ≽ C_z P_k⁻¹ C_zᵀ (DU²).
    pub z: Vec<Matrix3<f64>>,
    /// The time mean of tr Z(t) over the period or horizon (DU²): the certified mean square
    /// bound (periodic: the steady one; finite: the run's, from Σ₀).
    pub bound: f64,
    /// The θ vertices of each segment.
    pub vertices: Vec<Vec<Theta>>,
    /// Clarabel's status.
    pub status: String,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Setup plus solve time of the certified solve, seconds.
    pub solve_time: f64,
    /// The shared balanced units.
    pub scaling: Scaling,
    /// The H2 scale h of the solve.
    pub h2_scale: f64,
}

/// The segments' data checked and scaled: one problem per segment in the hull's units.
fn segment_problems(
    model: &LpvModel,
    boxes: &[RangeBox],
    roots: &[Matrix6<f64>],
    (nodes, horizon): (&[f64], &Horizon<'_>),
    opts: &SynthesisOptions,
) -> Result<Vec<ScaledProblem>> {
    let k = boxes.len();
    ensure((1..=MAX_SEGMENTS).contains(&k), || {
        format!("boxes must hold 1 to {MAX_SEGMENTS} segments, got {k}")
    })?;
    ensure(roots.len() == k, || {
        format!("noise_roots must have {k} entries, got {}", roots.len())
    })?;
    crate::arc_schedule::check_nodes(nodes, k)?;
    if let Horizon::Finite { sigma0 } = horizon {
        let sym = (*sigma0 - sigma0.transpose()).amax() <= 1e-12 * sigma0.amax();
        ensure(
            sigma0.iter().all(|v| v.is_finite()) && sym && sigma0.cholesky().is_some(),
            || format!("sigma0 must be symmetric positive definite, got {sigma0}"),
        )?;
    }
    ensure(roots.iter().flatten().all(|v| v.is_finite()), || {
        "noise_roots must be finite".to_string()
    })?;
    ensure(
        opts.decay_rate.is_none() && opts.disk_radius.is_none() && opts.gain_bound.is_none(),
        || {
            "decay_rate, disk_radius and gain_bound are not available for the clock designs"
                .to_string()
        },
    )?;
    let hull = RangeBox::new(
        boxes.iter().map(|b| b.r1_min).fold(f64::INFINITY, f64::min),
        boxes.iter().map(|b| b.r1_max).fold(0.0, f64::max),
        boxes.iter().map(|b| b.r2_min).fold(f64::INFINITY, f64::min),
        boxes.iter().map(|b| b.r2_max).fold(0.0, f64::max),
    )?;
    let sc = ScaledProblem::new(model, &hull, opts)?.scaling;
    boxes
        .iter()
        .zip(roots)
        .map(|(bx, r)| {
            let mut sp = ScaledProblem::with_scaling(model, bx, opts, sc)?;
            let d = DMatrix::from_fn(
                6,
                9,
                |i, j| if j < 3 { 0.0 } else { r[(i, j - 3)] / sc.eta },
            );
            for dk in &mut sp.d_w {
                dk.copy_from(&d);
            }
            Ok(sp)
        })
        .collect()
}

/// The variables of one block at each node: (P_k, Y_k, Z_k).
type NodeVars = Vec<(Var, Var, Var)>;

/// Adds the LMIs (module notes) of one block at scale h: node variables, P ≻ 0 and the cost
/// LMI at each node, the H2 LMI at both ends of each segment × its vertices, and for a finite
/// horizon P̃(t₀) ≼ h² T Σ₀⁻¹ T.
fn add_block(
    pb: &mut LmiProblem,
    sps: &[ScaledProblem],
    (nodes, horizon): (&[f64], &Horizon<'_>),
    idx: BlockIndex,
    (h, tag): (f64, &str),
) -> Result<NodeVars> {
    let (st, me, wi, _) = idx;
    let (n, nw) = (st.len(), wi.len());
    let k = sps.len();
    let span = nodes[k] - nodes[0];
    let count = horizon.node_count(k);
    let mut vars = Vec::with_capacity(count);
    for j in 0..count {
        let v = super::add_cost_lmis(pb, &sps[j.min(k - 1)], idx, &format!("{tag} node {j}"))?;
        // Trapezoid weight of node j: half of each segment it ends (periodic: node 0 closes
        // segment K − 1; finite: the end nodes have one segment each).
        let before = match (j, horizon) {
            (0, Horizon::Periodic) => nodes[k] - nodes[k - 1],
            (0, Horizon::Finite { .. }) => 0.0,
            _ => nodes[j] - nodes[j - 1],
        };
        let after = if j < k { nodes[j + 1] - nodes[j] } else { 0.0 };
        pb.minimize_trace(v.2, (before + after) / (2.0 * span))?;
        vars.push(v);
    }
    if let Horizon::Finite { sigma0 } = horizon {
        // Σ(t₀) ≼ X(t₀) ⇔ P(t₀) ≼ Σ₀⁻¹; P = T⁻¹ P̃ T⁻¹ / h² gives P̃(t₀) ≼ h² T Σ₀⁻¹ T.
        let t = nalgebra::DVector::from_column_slice(&sps[0].scaling.t);
        let inv = sigma0
            .cholesky()
            .map(|c| c.inverse())
            .ok_or_else(|| CoreError::InvalidInput("sigma0 must be positive definite".into()))?;
        let m = DMatrix::from_fn(6, 6, |a, b| h * h * t[a] * inv[(a, b)] * t[b]);
        let mut e = BlockExpr::new(&[n]);
        e.constant(0, 0, &sub(&m, st, st))?;
        e.symmetric_var(0, vars[0].0, -1.0)?;
        pb.constrain(
            &format!("initial{tag}"),
            e,
            Sense::PositiveDefinite,
            sps[0].epsilon,
        )?;
    }
    let eye = DMatrix::<f64>::identity(n, n);
    for (j, sp) in sps.iter().enumerate() {
        let omega = sp.scaling.omega;
        let root_omega = omega.sqrt() / h;
        let bw = sub(&sp.b_w, st, wi) * root_omega;
        let rate = 1.0 / (omega * (nodes[j + 1] - nodes[j]));
        let next = horizon.next(j, k);
        let (p0, p1) = (vars[j].0, vars[next].0);
        for (end, &(p, y, _)) in [vars[j], vars[next]].iter().enumerate() {
            for v in 0..sp.vertices.len() {
                let a = sub(&sp.a[v], st, st);
                let c = sub(&sp.c[v], me, st);
                let dw = sub(&sp.d_w[v], me, wi) * root_omega;
                let mut e = BlockExpr::new(&[n, nw]);
                e.symmetric_var(0, p1, rate)?;
                e.symmetric_var(0, p0, -rate)?;
                e.product(0, 0, &eye, p, &a)?;
                e.product(0, 0, &eye, y, &c)?;
                e.product(0, 1, &eye, p, &bw)?;
                e.product(0, 1, &eye, y, &dw)?;
                e.constant(1, 1, &(-DMatrix::<f64>::identity(nw, nw)))?;
                pb.constrain(
                    &format!("H2{tag} segment {j} end {end} vertex {v}"),
                    e,
                    Sense::NegativeDefinite,
                    sp.epsilon,
                )?;
            }
        }
    }
    Ok(vars)
}

/// One solve at scale h: the solution and P̃_k, Ỹ_k (6 × 6), Z̃_k (3 × 3) assembled from the
/// blocks.
struct Solve {
    sol: LmiSolution,
    p: Vec<DMatrix<f64>>,
    y: Vec<DMatrix<f64>>,
    z: Vec<Matrix3<f64>>,
}

fn solve(
    sps: &[ScaledProblem],
    chain: (&[f64], &Horizon<'_>),
    blocks: &[BlockIndex],
    h: f64,
    (settings, certify): (&SolveSettings, bool),
) -> Result<Solve> {
    let mut pb = LmiProblem::new();
    let mut all = Vec::new();
    for (i, idx) in blocks.iter().enumerate() {
        let tag = if blocks.len() > 1 {
            ["(xy)", "(z)"][i]
        } else {
            ""
        };
        all.push(add_block(&mut pb, sps, chain, *idx, (h, tag))?);
    }
    let sol = if certify {
        solve_certified(&pb, settings)?
    } else {
        pb.solve(settings)?
    };
    let k = all[0].len();
    let mut out = Solve {
        p: vec![DMatrix::zeros(6, 6); k],
        y: vec![DMatrix::zeros(6, 6); k],
        z: vec![Matrix3::zeros(); k],
        sol,
    };
    for (idx, vars) in blocks.iter().zip(&all) {
        for (j, (p, y, z)) in vars.iter().enumerate() {
            let (pv, yv, zv) = (
                p.value(&out.sol.x),
                y.value(&out.sol.x),
                z.value(&out.sol.x),
            );
            for (a, &sa) in idx.0.iter().enumerate() {
                for (b, &sb) in idx.0.iter().enumerate() {
                    out.p[j][(sa, sb)] = pv[(a, b)];
                }
                for (b, &mb) in idx.1.iter().enumerate() {
                    out.y[j][(sa, mb)] = yv[(a, b)];
                }
            }
            for (a, &oa) in idx.3.iter().enumerate() {
                for (b, &ob) in idx.3.iter().enumerate() {
                    out.z[j][(oa, ob)] = zv[(a, b)];
                }
            }
        }
    }
    Ok(out)
}

/// Minimizes the time mean of tr Z over the period (module notes): K segments between
/// `nodes` (K + 1, increasing; the period is their span), segment k with range box
/// `boxes[k]` and measurement noise D_w = [0, R_k], R_k = `roots[k]` (rad √TU; the model's
/// weights set only the measurement scale η and B_w). The options' polytope applies to every
/// segment; decay rate, disk and gain bound are refused.
pub fn synthesize_periodic(
    model: &LpvModel,
    boxes: &[RangeBox],
    roots: &[Matrix6<f64>],
    nodes: &[f64],
    opts: &SynthesisOptions,
) -> Result<PeriodicDesign> {
    synthesize_clock(model, boxes, roots, (nodes, &Horizon::Periodic), opts)
}

/// Minimizes the time mean of tr Z over the horizon [t₀, t_K] from the initial second moment
/// `sigma0` of the error (module notes, FINITE HORIZON): the data as
/// [`synthesize_periodic`], K + 1 node variables, P(t₀) ≼ Σ₀⁻¹. The bound is the certified
/// mean square position error of a run over the horizon.
pub fn synthesize_finite_horizon(
    model: &LpvModel,
    boxes: &[RangeBox],
    roots: &[Matrix6<f64>],
    nodes: &[f64],
    sigma0: &Matrix6<f64>,
    opts: &SynthesisOptions,
) -> Result<PeriodicDesign> {
    let horizon = Horizon::Finite { sigma0 };
    synthesize_clock(model, boxes, roots, (nodes, &horizon), opts)
}

/// The periodic or finite-horizon design (the one builder of both).
fn synthesize_clock(
    model: &LpvModel,
    boxes: &[RangeBox],
    roots: &[Matrix6<f64>],
    chain: (&[f64], &Horizon<'_>),
    opts: &SynthesisOptions,
) -> Result<PeriodicDesign> {
    let (nodes, horizon) = chain;
    let sps = segment_problems(model, boxes, roots, chain, opts)?;
    // The decoupled blocks need Σ₀ with the axis structure too (P̃(t₀) ≼ M splits by block
    // only when M does).
    let axis_sigma0 = match horizon {
        Horizon::Periodic => true,
        Horizon::Finite { sigma0 } => crate::observer::is_axis_structured(sigma0),
    };
    let structured = axis_sigma0 && sps.iter().all(|sp| decoupled(sp, opts.decouple));
    let blocks = problem_blocks(structured);
    let settings = &opts.settings;
    // H2_SCALE of `guaranteed_cost`: a loose first solve sets h so that the mean tr Z̃ is 3.
    let mut h = prior_h2_scale(&sps[0]);
    let loose = SolveSettings {
        tol: 1e-5_f64.max(settings.tol),
        ..*settings
    };
    if let Ok(s) = solve(&sps, chain, &blocks, h, (&loose, false)) {
        let tr = s.z.iter().map(|z| z.trace()).sum::<f64>() / s.z.len() as f64;
        if s.sol.solved && tr.is_finite() && tr > 0.0 {
            h *= (tr / 3.0).sqrt();
        }
    }
    let (s, h) = over_scales(h, |h| solve(&sps, chain, &blocks, h, (settings, true)))?;
    // Original units (module notes of `guaranteed_cost`): P = T⁻¹ P̃ T⁻¹ / h², Y = P L with
    // L = ω T P̃⁻¹ Ỹ / η, i.e. Y = ω T⁻¹ Ỹ / (η h²); Z = p² h² Z̃.
    let sc = sps[0].scaling;
    let t_inv = DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
        6,
        sc.t.iter().map(|v| 1.0 / v),
    ));
    let m6 = |m: DMatrix<f64>| Matrix6::from_iterator(m.iter().copied());
    let p: Vec<_> =
        s.p.iter()
            .map(|pk| m6(&t_inv * pk * &t_inv / (h * h)))
            .collect();
    let y =
        s.y.iter()
            .map(|yk| m6(&t_inv * yk * (sc.omega / (sc.eta * h * h))))
            .collect();
    let z: Vec<Matrix3<f64>> = s.z.iter().map(|zk| zk * (sc.p * sc.p * h * h)).collect();
    let k = sps.len();
    let span = nodes[k] - nodes[0];
    let bound = (0..k)
        .map(|j| {
            let next = horizon.next(j, k);
            (nodes[j + 1] - nodes[j]) * (z[j].trace() + z[next].trace()) / 2.0
        })
        .sum::<f64>()
        / span;
    Ok(PeriodicDesign {
        nodes: nodes.to_vec(),
        p,
        y,
        z,
        bound,
        vertices: sps.into_iter().map(|sp| sp.vertices).collect(),
        status: s.sol.status,
        iterations: s.sol.iterations,
        solve_time: s.sol.solve_time,
        scaling: sc,
        h2_scale: h,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthesis::Polytope;

    /// The test model, a 16-vertex polytope of the paper's box and its first vertex's noise
    /// root (the constant design's data).
    fn constant_data() -> (LpvModel, SynthesisOptions, RangeBox, Matrix6<f64>) {
        let m = super::super::test_model(300.0, 2500.0);
        let opts = SynthesisOptions {
            polytope: Polytope::Surface { r1: 2, r2: 2 },
            ..Default::default()
        };
        let bx = RangeBox::PAPER;
        let th = crate::synthesis::vertices(&m, &bx, opts.polytope).unwrap()[0];
        let d = m.d_w(&th);
        let root = Matrix6::from_fn(|i, j| d[(i, 3 + j)]);
        (m, opts, bx, root)
    }

    /// One segment with one box and the noise of the constant design is the constant H2
    /// design (Ṗ = 0 on a period of one segment): the same bound, and refused bad input.
    #[test]
    fn one_segment_is_the_constant_design() {
        let (m, opts, bx, root) = constant_data();
        let c = super::super::synthesize_h2_noise(&m, &bx, &opts, None, Some(&root)).unwrap();
        let p = synthesize_periodic(&m, &[bx], &[root], &[0.0, 1.5], &opts).unwrap();
        assert!(
            (p.bound / c.bound - 1.0).abs() < 1e-4,
            "{} {}",
            p.bound,
            c.bound
        );
        assert!(synthesize_periodic(&m, &[bx], &[root], &[0.0, 0.0], &opts).is_err());
        assert!(synthesize_periodic(&m, &[bx], &[], &[0.0, 1.0], &opts).is_err());
    }

    /// The finite horizon from Σ₀: the periodic solution over one period is feasible for it
    /// when Σ₀ ≼ X_per(t₀) (here Σ₀ = X_per(t₀)/2), so its optimum is at most the periodic
    /// bound, and below it (the horizon's start is no longer tied to its end); a larger Σ₀
    /// costs more; P(t₀) ≼ Σ₀⁻¹ holds; a Σ₀ that is not positive definite is refused.
    #[test]
    fn finite_horizon_from_sigma0() {
        let (m, opts, bx, root) = constant_data();
        let nodes = [0.0, 0.1, 0.5, 1.5];
        let (b3, r3) = ([bx; 3], [root; 3]);
        let per = synthesize_periodic(&m, &b3, &r3, &nodes, &opts).unwrap();
        let x0 = per.p[0].try_inverse().unwrap();
        let half = (x0 + x0.transpose()) * 0.25;
        let fin = synthesize_finite_horizon(&m, &b3, &r3, &nodes, &half, &opts).unwrap();
        assert_eq!(fin.p.len(), 4);
        assert!(fin.bound < per.bound, "{} {}", fin.bound, per.bound);
        // P(t₀) ≼ Σ₀⁻¹: the eigenvalues of Σ₀^{½} P(t₀) Σ₀^{½} are at most 1.
        let c = half.cholesky().unwrap().l();
        let top = (c.transpose() * fin.p[0] * c)
            .symmetric_eigen()
            .eigenvalues
            .max();
        assert!(top <= 1.0 + 1e-9, "{top}");
        let big = synthesize_finite_horizon(&m, &b3, &r3, &nodes, &(half * 100.0), &opts).unwrap();
        assert!(big.bound > fin.bound, "{} {}", big.bound, fin.bound);
        let bad = -Matrix6::<f64>::identity();
        assert!(synthesize_finite_horizon(&m, &b3, &r3, &nodes, &bad, &opts).is_err());
    }
}
