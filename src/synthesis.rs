//! H∞ observer synthesis by LMIs (replacing the paper's hinfstruct step).
//!
//! The error system of eq. `estim-error`, e' = (A(θ) + L C_y(θ)) e + (B_w + L D_w(θ)) w,
//! z̃ = C_z e, has ‖z̃‖₂ ≤ γ ‖w‖₂ for every parameter trajectory in a polytope Θ — however fast
//! it varies — if there is one P ≻ 0 with, at every vertex of Θ (bounded real lemma, Y = P L):
//!
//! ```text
//! ⎡ He(P A + Y C_y)   P B_w + Y D_w   C_zᵀ ⎤
//! ⎢       *              −γ I          0   ⎥ ≺ 0
//! ⎣       *               *          −γ I  ⎦
//! ```
//!
//! affine in (P, Y, γ) and in θ, so the vertices suffice (quadratic stability). Optional pole
//! regions on the same P (Chilali–Gahinet): a decay rate α, He(P A_cl) + 2αP ≺ 0, and a disk of
//! radius R about the origin, [−R P, P A_cl; A_clᵀ P, −R P] ≺ 0, both with P A_cl = P A + Y C_y;
//! and a bound κ on the gain through P ≽ βI, ‖Y‖ ≤ κβ with β > 0 free (then
//! ‖L‖ ≤ ‖P⁻¹‖‖Y‖ ≤ κ).
//!
//! Scaling: over the paper's box s spans 2.2 … 8900 and the paper's weights are 2.4e-4 …
//! 2.4e-3 rad against a unit process channel, so the optimal observer is fast (poles of order
//! 1e6 per TU) and, posed as it stands, the LMIs make Clarabel stop 20 % or more short of the
//! optimum while reporting success. They are posed instead in balanced units ([`Scaling`]):
//! time τ = ω t with ω = √s_max, states x̄ = T⁻¹x with T = p·diag(I, ω I), measurements
//! y/η, position output z/p. Time scaling leaves the H∞ norm unchanged, the rest is a
//! congruence of every LMI, so the results map back exactly: L = ω T L̄ / η, γ = p γ̄,
//! P = (p/ω) T⁻ᵀ P̄ T⁻¹, pole regions α/ω and R/ω.

use nalgebra::{DMatrix, Matrix6};

use crate::dmc::GaussMarkovAccel;
use crate::error::{ensure, CoreError, Result};
use crate::lmi::{BlockExpr, LmiProblem, Sense, SolveSettings};
use crate::model::{LpvModel, RangeBox, Theta};

/// Which polytope of θ values the LMIs are imposed on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Polytope {
    /// The box of θ's component ranges: 2⁵ = 32 vertices.
    Box,
    /// The hull of per-segment boxes along each range (see [`vertices`]): tighter, it keeps
    /// large s (near perilune) together with small r₂.
    Segments {
        /// Segments of [r1_min, r1_max].
        r1: usize,
        /// Segments of [r2_min, r2_max] (geometric spacing).
        r2: usize,
    },
    /// The polytope hugging the surface s = (1−μ)u₁³ + μu₂³ over the box (u = 1/r): per range,
    /// the chord of c u³ above and tangents at geometrically spaced points below (see
    /// [`vertices`]); (r1 + 2)(r2 + 2) vertices (times the weights' extremes).
    Surface {
        /// Tangent intervals on [1/r1_max, 1/r1_min].
        r1: usize,
        /// Tangent intervals on [1/r2_max, 1/r2_min].
        r2: usize,
    },
}

/// The polytope by name, its segment counts apart ([`Polytope::new`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PolytopeKind {
    /// [`Polytope::Box`].
    Box,
    /// [`Polytope::Segments`].
    Segments,
    /// [`Polytope::Surface`].
    Surface,
}

impl crate::options::Choice for PolytopeKind {
    const CHOICES: &'static [(&'static str, Self)] = &[
        ("box", PolytopeKind::Box),
        ("segments", PolytopeKind::Segments),
        ("surface", PolytopeKind::Surface),
    ];
}

impl Polytope {
    /// The polytope of this kind; `segments` (r1, r2) is used by [`PolytopeKind::Segments`].
    pub fn new(kind: PolytopeKind, segments: (usize, usize)) -> Self {
        match kind {
            PolytopeKind::Box => Polytope::Box,
            PolytopeKind::Segments => Polytope::Segments {
                r1: segments.0,
                r2: segments.1,
            },
            PolytopeKind::Surface => Polytope::Surface {
                r1: segments.0,
                r2: segments.1,
            },
        }
    }
}

/// Options of a synthesis.
#[derive(Debug, Clone, Copy)]
pub struct SynthesisOptions {
    /// Eigenvalues left of −α (per TU).
    pub decay_rate: Option<f64>,
    /// Eigenvalues inside the disk |λ| < R (per TU).
    pub disk_radius: Option<f64>,
    /// ‖Y‖ ≤ κβ with P ≽ βI, so ‖L‖ ≤ κ.
    pub gain_bound: Option<f64>,
    /// Margin of the strict LMIs (in the scaled problem).
    pub epsilon: f64,
    /// Polytope of θ.
    pub polytope: Polytope,
    /// Pose the LMIs in scaled states (see the module notes).
    pub scale_states: bool,
    /// Solve the in-plane (x, y) and out-of-plane (z) parts as two coupled LMI blocks that
    /// share γ (see [`AXIS_BLOCKS`]); exact, and several times faster.
    pub decouple: bool,
    /// Interior-point settings.
    pub settings: SolveSettings,
}

impl Default for SynthesisOptions {
    fn default() -> Self {
        Self {
            decay_rate: None,
            disk_radius: None,
            gain_bound: None,
            epsilon: 1e-7,
            polytope: Polytope::Box,
            scale_states: true,
            decouple: true,
            settings: SolveSettings::default(),
        }
    }
}

/// The result of a synthesis: on the plain model (`M` = `Matrix6`), or on the model with the
/// acceleration states of `dmc_design` (`M` = `DMatrix`: L is 9 × 6, P 9 × 9).
#[derive(Debug, Clone)]
pub struct ObserverDesign<M = Matrix6<f64>> {
    /// Observer gain of eq. `obs`; with acceleration states rows 6–8 are theirs.
    pub l: M,
    /// Lyapunov matrix of the bounded real lemma (original coordinates).
    pub p: M,
    /// Certified L2 gain from w to the position error.
    pub gamma: f64,
    /// The θ vertices the LMIs were imposed on.
    pub vertices: Vec<Theta>,
    /// Clarabel's status.
    pub status: String,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Setup plus solve time, seconds.
    pub solve_time: f64,
    /// The scaling the LMIs were posed in.
    pub scaling: Scaling,
    /// The acceleration states the design carries (None on the plain model).
    pub accel: Option<AccelStates>,
}

/// The three Gauss–Markov acceleration states of a compensated design (`dmc_design`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AccelStates {
    /// Their model (τ, σ_a).
    pub model: GaussMarkovAccel,
    /// Their scale t_a in the balanced units (`dmc_design::accel_scale`).
    pub scale: f64,
}

/// Units in which the LMIs are posed (see the module notes): time τ = ω t, states
/// x̄ = T⁻¹ x with T = p·diag(I₃, σ I₃), measurements ỹ = y/η, output z̄ = z/p.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scaling {
    /// Time scale ω (per TU).
    pub omega: f64,
    /// Diagonal of T.
    pub t: [f64; 6],
    /// Length scale p of the position error (DU).
    pub p: f64,
    /// Measurement scale η (rad).
    pub eta: f64,
}

impl Scaling {
    /// ω = σ = √s_max (the fastest natural frequency of the CR3BP part), η the geometric mean
    /// of the weights and p = η / ū with ū the geometric mean of 1/r (the position error a
    /// bearing error of η makes at range 1/ū). `enabled = false` gives the identity.
    fn new(verts: &[Theta], enabled: bool) -> Self {
        if !enabled {
            return Self {
                omega: 1.0,
                t: [1.0; 6],
                p: 1.0,
                eta: 1.0,
            };
        }
        let gmean = |v: &mut dyn Iterator<Item = f64>| -> Option<f64> {
            let (mut sum, mut n) = (0.0, 0usize);
            for x in v.filter(|x| *x > 0.0 && x.is_finite()) {
                sum += x.ln();
                n += 1;
            }
            (n > 0).then(|| (sum / n as f64).exp())
        };
        let s_max = verts.iter().map(|t| t.s).fold(0.0, f64::max);
        let sigma = s_max.sqrt().max(1.0);
        let eta = gmean(&mut verts.iter().flat_map(|t| [t.w1, t.w2])).unwrap_or(1.0);
        let u = gmean(&mut verts.iter().flat_map(|t| [t.u1, t.u2])).unwrap_or(1.0);
        let p = if eta == 1.0 { 1.0 } else { eta / u };
        Self {
            omega: sigma,
            t: [p, p, p, p * sigma, p * sigma, p * sigma],
            p,
            eta,
        }
    }
}

/// The extreme values of the s-terms and weights along one range: (u, s_k, W) per corner.
fn segment_corners(
    lo: f64,
    hi: f64,
    segments: usize,
    geometric: bool,
    s_coef: f64,
    w: impl Fn(f64) -> f64,
) -> Vec<[f64; 3]> {
    let mut pts = Vec::with_capacity(segments + 1);
    for i in 0..=segments {
        let f = i as f64 / segments as f64;
        pts.push(if geometric {
            lo * (hi / lo).powf(f)
        } else {
            lo + (hi - lo) * f
        });
    }
    pts[segments] = hi;
    let mut out: Vec<[f64; 3]> = Vec::new();
    for seg in pts.windows(2) {
        let (a, b) = (seg[0], seg[1]);
        // On [a, b], 1/r and s_coef/r³ are decreasing and W is monotone, so each lies between
        // its endpoint values: the curve on the segment lies in this box.
        for &u in &[1.0 / a, 1.0 / b] {
            for &s in &[s_coef / (a * a * a), s_coef / (b * b * b)] {
                for &wv in &[w(a), w(b)] {
                    let c = [u, s, wv];
                    if !out.contains(&c) {
                        out.push(c);
                    }
                }
            }
        }
    }
    out
}

/// Vertices of a polytope that contains θ(r₁, r₂) for every (r₁, r₂) in the box.
///
/// `Box`: the product of the component ranges (s is decreasing in both ranges, so its extremes
/// are s(r1_max, r2_max) and s(r1_min, r2_min); the weights are monotone). `Segments`: θ is
/// the image of (r₁-curve) × (r₂-curve) with s = s₁(r₁) + s₂(r₂); on each segment of a range
/// the curve (1/r, s_k(r), W(r)) lies in the box of its endpoint values (all three are
/// monotone), so the hull of all segment boxes' corners contains the curve, and pairing the
/// corners of both ranges gives a polytope containing every reachable θ.
pub fn vertices(model: &LpvModel, bx: &RangeBox, polytope: Polytope) -> Result<Vec<Theta>> {
    let mu = model.mu;
    let (n1, n2, geo) = match polytope {
        Polytope::Box => (1, 1, false),
        Polytope::Segments { r1, r2 } | Polytope::Surface { r1, r2 } => {
            // checked_mul: a product that overflows usize is as much "too many" as 65.
            let fits = r1.checked_mul(r2).is_some_and(|n| n <= 64);
            ensure(r1 >= 1 && r2 >= 1 && fits, || {
                format!("segments must be at least 1 each and r1·r2 ≤ 64, got ({r1}, {r2})")
            })?;
            (r1, r2, true)
        }
    };
    if let Polytope::Surface { .. } = polytope {
        return Ok(surface_vertices(model, bx, n1, n2));
    }
    let w1 = |r: f64| model.noise.weight(true, r);
    let w2 = |r: f64| model.noise.weight(false, r);
    let c1 = segment_corners(bx.r1_min, bx.r1_max, n1, false, 1.0 - mu, w1);
    let c2 = segment_corners(bx.r2_min, bx.r2_max, n2, geo, mu, w2);
    let mut out: Vec<Theta> = Vec::with_capacity(c1.len() * c2.len());
    for a in &c1 {
        for b in &c2 {
            let th = Theta {
                s: a[1] + b[1],
                u1: a[0],
                u2: b[0],
                w1: a[2],
                w2: b[2],
            };
            if !out.contains(&th) {
                out.push(th);
            }
        }
    }
    if polytope == Polytope::Box {
        // The plain box: every combination of component extremes (a superset of the pairs).
        let s_lo = model.theta(bx.r1_max, bx.r2_max).s;
        let s_hi = model.theta(bx.r1_min, bx.r2_min).s;
        let w1 = [w1(bx.r1_min), w1(bx.r1_max)];
        let w2 = [w2(bx.r2_min), w2(bx.r2_max)];
        out.clear();
        for s in [s_lo, s_hi] {
            for u1 in [1.0 / bx.r1_max, 1.0 / bx.r1_min] {
                for u2 in [1.0 / bx.r2_max, 1.0 / bx.r2_min] {
                    for a in w1 {
                        for b in w2 {
                            let th = Theta {
                                s,
                                u1,
                                u2,
                                w1: a,
                                w2: b,
                            };
                            if !out.contains(&th) {
                                out.push(th);
                            }
                        }
                    }
                }
            }
        }
    }
    Ok(out)
}

/// Vertices of a convex polygon in (u, c u³) that contains the curve over [lo, hi]: c u³ is
/// convex, so it lies below its chord and above each tangent; the polygon bounded by the chord
/// and the tangents at m + 1 geometrically spaced points is (lo, f(lo)), the m intersections of
/// consecutive tangents, (hi, f(hi)).
pub(crate) fn cubic_polygon(lo: f64, hi: f64, c: f64, m: usize) -> Vec<[f64; 2]> {
    let f = |u: f64| c * u * u * u;
    let df = |u: f64| 3.0 * c * u * u;
    let mut t: Vec<f64> = (0..=m)
        .map(|i| lo * (hi / lo).powf(i as f64 / m as f64))
        .collect();
    t[0] = lo;
    t[m] = hi;
    let mut out = vec![[lo, f(lo)]];
    for w in t.windows(2) {
        let (a, b) = (w[0], w[1]);
        // f(a) + f'(a)(u − a) = f(b) + f'(b)(u − b).
        let u = (f(b) - f(a) - b * df(b) + a * df(a)) / (df(a) - df(b));
        out.push([u, f(a) + df(a) * (u - a)]);
    }
    out.push([hi, f(hi)]);
    out
}

/// [`Polytope::Surface`]: θ = (s₁(u₁) + s₂(u₂), u₁, u₂, W₁, W₂) with s_k = c_k u_k³ is the
/// image of the product of the curves (u_k, s_k), each inside its [`cubic_polygon`], and of the
/// weights' ranges (W_k is monotone in r_k); the linear map (u₁, s₁, u₂, s₂) ↦ (s₁ + s₂, u₁, u₂)
/// takes the product of polygons into the hull of its vertex pairs.
fn surface_vertices(model: &LpvModel, bx: &RangeBox, m1: usize, m2: usize) -> Vec<Theta> {
    let mu = model.mu;
    let p1 = cubic_polygon(1.0 / bx.r1_max, 1.0 / bx.r1_min, 1.0 - mu, m1);
    let p2 = cubic_polygon(1.0 / bx.r2_max, 1.0 / bx.r2_min, mu, m2);
    let w1 = [
        model.noise.weight(true, bx.r1_min),
        model.noise.weight(true, bx.r1_max),
    ];
    let w2 = [
        model.noise.weight(false, bx.r2_min),
        model.noise.weight(false, bx.r2_max),
    ];
    let mut out = Vec::with_capacity(p1.len() * p2.len() * 4);
    for a in &p1 {
        for b in &p2 {
            for &wa in &w1 {
                for &wb in &w2 {
                    let th = Theta {
                        s: a[1] + b[1],
                        u1: a[0],
                        u2: b[0],
                        w1: wa,
                        w2: wb,
                    };
                    if !out.contains(&th) {
                        out.push(th);
                    }
                }
            }
        }
    }
    out
}

fn dm<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> DMatrix<f64> {
    DMatrix::from_iterator(R, C, m.iter().copied())
}

/// The synthesis problem in the balanced units it is solved in: for each vertex, the scaled
/// Ā = T⁻¹AT/ω, C̄ = C T/η, D̄_w = D_w/η, and the common B̄_w = T⁻¹B_w/ω, C̄_z = C_z T/p,
/// with the pole-region data in scaled time. The cross-checks pose exactly these LMIs in cvxpy.
#[derive(Debug, Clone)]
pub struct ScaledProblem {
    /// θ at the vertices.
    pub vertices: Vec<Theta>,
    /// The units.
    pub scaling: Scaling,
    /// Ā per vertex.
    pub a: Vec<DMatrix<f64>>,
    /// C̄ per vertex.
    pub c: Vec<DMatrix<f64>>,
    /// D̄_w per vertex.
    pub d_w: Vec<DMatrix<f64>>,
    /// B̄_w.
    pub b_w: DMatrix<f64>,
    /// C̄_z.
    pub c_z: DMatrix<f64>,
    /// α/ω.
    pub decay_rate: Option<f64>,
    /// R/ω.
    pub disk_radius: Option<f64>,
    /// κ̄ = κ η / (ω max T): ‖Ȳ‖ ≤ κ̄β with P̄ ≽ βI gives ‖L‖ ≤ κ.
    pub gain_bound: Option<f64>,
    /// LMI margin ε.
    pub epsilon: f64,
}

impl ScaledProblem {
    /// Checks the options and builds the scaled data.
    pub fn new(model: &LpvModel, bx: &RangeBox, opts: &SynthesisOptions) -> Result<Self> {
        for (name, v) in [
            ("decay_rate", opts.decay_rate),
            ("disk_radius", opts.disk_radius),
            ("gain_bound", opts.gain_bound),
        ] {
            if let Some(v) = v {
                ensure(v.is_finite() && v > 0.0, || {
                    format!("{name} must be positive and finite, got {v}")
                })?;
            }
        }
        ensure(opts.epsilon.is_finite() && opts.epsilon >= 0.0, || {
            format!("epsilon must be finite and >= 0, got {}", opts.epsilon)
        })?;
        let vertices = vertices(model, bx, opts.polytope)?;
        let sc = Scaling::new(&vertices, opts.scale_states);
        Ok(Self::from_vertices(model, opts, vertices, sc))
    }

    /// [`Self::new`] in the units `sc` (of another box): problems that share variables across
    /// boxes (the periodic design of `guaranteed_cost::periodic`) must share their units.
    pub(crate) fn with_scaling(
        model: &LpvModel,
        bx: &RangeBox,
        opts: &SynthesisOptions,
        sc: Scaling,
    ) -> Result<Self> {
        Ok(Self::from_vertices(
            model,
            opts,
            vertices(model, bx, opts.polytope)?,
            sc,
        ))
    }

    /// The scaled data of the polytope `vertices` in the units `sc`.
    fn from_vertices(
        model: &LpvModel,
        opts: &SynthesisOptions,
        vertices: Vec<Theta>,
        sc: Scaling,
    ) -> Self {
        let t = DMatrix::from_diagonal(&nalgebra::DVector::from_row_slice(&sc.t));
        let t_inv = DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
            6,
            sc.t.iter().map(|v| 1.0 / v),
        ));
        let a = vertices
            .iter()
            .map(|th| &t_inv * dm(&model.a(th)) * &t / sc.omega)
            .collect();
        let c = vertices
            .iter()
            .map(|th| dm(&model.c_y(th)) * &t / sc.eta)
            .collect();
        let d_w = vertices
            .iter()
            .map(|th| dm(&model.d_w(th)) / sc.eta)
            .collect();
        let t_max = sc.t.iter().copied().fold(0.0, f64::max);
        Self {
            b_w: &t_inv * dm(&model.b_w()) / sc.omega,
            c_z: dm(&model.c_z()) * &t / sc.p,
            decay_rate: opts.decay_rate.map(|v| v / sc.omega),
            disk_radius: opts.disk_radius.map(|v| v / sc.omega),
            gain_bound: opts.gain_bound.map(|k| k * sc.eta / (sc.omega * t_max)),
            epsilon: opts.epsilon,
            vertices,
            scaling: sc,
            a,
            c,
            d_w,
        }
    }

    /// Maps a scaled solution (P̄, L̄ = P̄⁻¹Ȳ, γ̄) back to the original coordinates (module
    /// notes): L = ω T L̄ / η, P = (p/ω) T⁻ᵀ P̄ T⁻¹, γ = p γ̄.
    pub fn unscale(
        &self,
        p_bar: &DMatrix<f64>,
        l_bar: &DMatrix<f64>,
        gamma_bar: f64,
    ) -> (Matrix6<f64>, Matrix6<f64>, f64) {
        let sc = &self.scaling;
        let t = DMatrix::from_diagonal(&nalgebra::DVector::from_row_slice(&sc.t));
        let t_inv = DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
            6,
            sc.t.iter().map(|v| 1.0 / v),
        ));
        let l = &t * l_bar * (sc.omega / sc.eta);
        let p = t_inv.transpose() * p_bar * &t_inv * (sc.p / sc.omega);
        (
            Matrix6::from_iterator(l.iter().copied()),
            Matrix6::from_iterator(p.iter().copied()),
            gamma_bar * sc.p,
        )
    }
}

/// Index sets of one part of the problem: (states, measurements, inputs w, outputs z).
pub type BlockIndex = (
    &'static [usize],
    &'static [usize],
    &'static [usize],
    &'static [usize],
);

/// Index sets of the two decoupled parts.
///
/// In the LPV model the out-of-plane pair (z, ż) is decoupled from the in-plane states: A has
/// no (x, y) ↔ z entries (the Coriolis terms are in-plane), C_y = −[u₁I; u₂I] and D_w, B_w, C_z
/// are per axis. With S = diag(±1) flipping the z rows, S A S = A and so on, so if (P, Y) is
/// feasible so is (S P S, S Y S), and by convexity their average — the block-diagonal part.
/// Hence the block-diagonal problem, two LMIs per vertex sharing γ, has the same optimum as
/// the full one (the cross-check in cvxpy solves the full problem and must agree). The same
/// holds for the pole regions and the gain bound (both invariant under the congruence).
pub const AXIS_BLOCKS: [BlockIndex; 2] = [
    (&[0, 1, 3, 4], &[0, 1, 3, 4], &[0, 1, 3, 4, 6, 7], &[0, 1]),
    (&[2, 5], &[2, 5], &[2, 5, 8], &[2]),
];

/// The full index sets, for the undecoupled problem.
pub(crate) const FULL_BLOCK: BlockIndex = (
    &[0, 1, 2, 3, 4, 5],
    &[0, 1, 2, 3, 4, 5],
    &[0, 1, 2, 3, 4, 5, 6, 7, 8],
    &[0, 1, 2],
);

pub(crate) fn sub(m: &DMatrix<f64>, rows: &[usize], cols: &[usize]) -> DMatrix<f64> {
    DMatrix::from_fn(rows.len(), cols.len(), |i, j| m[(rows[i], cols[j])])
}

/// Whether the entries of `m` outside the blocks (rows_k × cols_k) are all zero.
fn block_diagonal(m: &DMatrix<f64>, rows: [&[usize]; 2], cols: [&[usize]; 2]) -> bool {
    (0..m.nrows()).all(|i| {
        (0..m.ncols()).all(|j| {
            let same = (0..2).any(|k| rows[k].contains(&i) && cols[k].contains(&j));
            same || m[(i, j)] == 0.0
        })
    })
}

/// The pole-region LMIs (decay rate, disk) of one vertex on P and Y = P L, with the vertex's
/// scaled (A, C) restricted to a block; `what` names the block and vertex in messages.
pub(crate) fn add_pole_regions(
    pb: &mut LmiProblem,
    sp: &ScaledProblem,
    (a, c): (&DMatrix<f64>, &DMatrix<f64>),
    (p, y): (crate::lmi::Var, crate::lmi::Var),
    what: &str,
) -> Result<()> {
    let n = a.nrows();
    let eye = DMatrix::<f64>::identity(n, n);
    let eps = sp.epsilon;
    if let Some(alpha) = sp.decay_rate {
        let mut e = BlockExpr::new(&[n]);
        e.product(0, 0, &eye, p, a)?;
        e.product(0, 0, &eye, y, c)?;
        e.symmetric_var(0, p, 2.0 * alpha)?;
        pb.constrain(&format!("decay{what}"), e, Sense::NegativeDefinite, eps)?;
    }
    if let Some(r) = sp.disk_radius {
        let mut e = BlockExpr::new(&[n, n]);
        e.symmetric_var(0, p, -r)?;
        e.symmetric_var(1, p, -r)?;
        // Block (1, 0) = P A_cl = P A + Y C; block (0, 1) its transpose.
        e.product(1, 0, &eye, p, a)?;
        e.product(1, 0, &eye, y, c)?;
        pb.constrain(&format!("disk{what}"), e, Sense::NegativeDefinite, eps)?;
    }
    Ok(())
}

/// Adds the LMIs of one block (states, measurements, inputs, outputs) with its own P and Y.
fn add_block(
    pb: &mut LmiProblem,
    sp: &ScaledProblem,
    idx: BlockIndex,
    gamma: crate::lmi::Var,
    tag: &str,
) -> Result<(crate::lmi::Var, crate::lmi::Var)> {
    let (st, me, wi, zo) = idx;
    let (n, nm, nw, nz) = (st.len(), me.len(), wi.len(), zo.len());
    let p = pb.symmetric(n);
    let y = pb.full(n, nm);
    let eye = DMatrix::<f64>::identity(n, n);
    let eps = sp.epsilon;
    let bw = sub(&sp.b_w, st, wi);
    let czt = sub(&sp.c_z, zo, st).transpose();

    // P ≻ 0; with a gain bound P ≽ βI for a decision variable β > 0 (below).
    let beta = sp.gain_bound.map(|_| pb.scalar());
    let mut pos = BlockExpr::new(&[n]);
    pos.symmetric_var(0, p, 1.0)?;
    if let Some(b) = beta {
        pos.scaled(0, b, &(-&eye))?;
    }
    pb.constrain(&format!("P{tag} > 0"), pos, Sense::PositiveDefinite, eps)?;

    for k in 0..sp.vertices.len() {
        let a = sub(&sp.a[k], st, st);
        let c = sub(&sp.c[k], me, st);
        let dw = sub(&sp.d_w[k], me, wi);
        // Bounded real lemma, blocks (e, w, z).
        let mut brl = BlockExpr::new(&[n, nw, nz]);
        brl.product(0, 0, &eye, p, &a)?; // He(P A)
        brl.product(0, 0, &eye, y, &c)?; // He(Y C)
        brl.product(0, 1, &eye, p, &bw)?; // P B_w
        brl.product(0, 1, &eye, y, &dw)?; // Y D_w
        brl.constant(0, 2, &czt)?;
        brl.scaled(1, gamma, &(-DMatrix::<f64>::identity(nw, nw)))?;
        brl.scaled(2, gamma, &(-DMatrix::<f64>::identity(nz, nz)))?;
        pb.constrain(
            &format!("BRL{tag} vertex {k}"),
            brl,
            Sense::NegativeDefinite,
            eps,
        )?;
        add_pole_regions(pb, sp, (&a, &c), (p, y), &format!("{tag} vertex {k}"))?;
    }
    if let (Some(kappa), Some(b)) = (sp.gain_bound, beta) {
        // ‖Y‖ ≤ κ̄β and P ≽ βI give ‖L̄‖ = ‖P⁻¹Y‖ ≤ ‖Y‖/λ_min(P) ≤ κ̄. β is free, so P keeps
        // its natural scale (fixing P ≽ I instead would distort the bounded real lemma).
        let mut e = BlockExpr::new(&[nm, n]);
        e.scaled(0, b, &(DMatrix::<f64>::identity(nm, nm) * kappa))?;
        e.scaled(1, b, &(&eye * kappa))?;
        e.product(1, 0, &eye, y, &DMatrix::<f64>::identity(nm, nm))?;
        pb.constrain(&format!("gain bound{tag}"), e, Sense::PositiveDefinite, 0.0)?;
        let mut pos_b = BlockExpr::new(&[1]);
        pos_b.scaled(0, b, &DMatrix::<f64>::identity(1, 1))?;
        pb.constrain(
            &format!("beta{tag} > 0"),
            pos_b,
            Sense::PositiveDefinite,
            eps,
        )?;
    }
    Ok((p, y))
}

/// The solver's word is not the certificate: every LMI is evaluated again at the solution
/// (its largest eigenvalue, `LmiProblem::margins` without the margin ε) and must be strictly
/// negative definite, or the design is refused. A loose tolerance (or a solver stopping at its
/// starting point) otherwise returns "Solved" with a gain that is not even stable.
pub(crate) fn recheck(pb: &LmiProblem, sol: &crate::lmi::LmiSolution) -> Result<()> {
    for (lmi, m) in pb.lmis().iter().zip(pb.margins(&sol.x)) {
        let eig = m - lmi.margin;
        if eig.is_nan() || eig >= 0.0 {
            return Err(CoreError::Synthesis(format!(
                "the solution fails its own LMI re-check: {} has largest eigenvalue {eig:e} \
                 (must be < 0) although Clarabel's status was {} after {} iterations",
                lmi.name, sol.status, sol.iterations
            )));
        }
    }
    Ok(())
}

/// P ≻ εI for the Lyapunov matrix `p` (n × n) of a block, named "P<tag> > 0" in messages.
pub(crate) fn lyapunov_positive(
    pb: &mut LmiProblem,
    p: crate::lmi::Var,
    n: usize,
    tag: &str,
    eps: f64,
) -> Result<()> {
    let mut pos = BlockExpr::new(&[n]);
    pos.symmetric_var(0, p, 1.0)?;
    pb.constrain(&format!("P{tag} > 0"), pos, Sense::PositiveDefinite, eps)
}

/// Solves `pb` and refuses a solution Clarabel did not solve or that fails [`recheck`].
///
/// One retry: an iterate that Clarabel left short of its tolerance ("AlmostSolved" or
/// "insufficient progress") and that fails the re-check is solved again with the PSD cones
/// whole (no chordal decomposition). With OpenBLAS on one thread the slow H∞ test design
/// (max_speed = 1000) stops decomposed at iteration 21, AlmostSolved whatever the tolerance
/// (1e-8 … 1e-11), 4.3e-8 above its margin; whole, it passes the re-check after 28. A problem
/// that passes first time is never re-solved, so its numbers do not depend on the retry.
pub(crate) fn solve_certified(
    pb: &LmiProblem,
    settings: &SolveSettings,
) -> Result<crate::lmi::LmiSolution> {
    let sol = pb.solve(settings)?;
    match certified(pb, &sol) {
        Err(first) if sol.status == "AlmostSolved" || sol.stalled => {
            let whole = pb.solve_with(settings, false)?;
            certified(pb, &whole).map(|()| whole).map_err(|_| first)
        }
        checked => checked.map(|()| sol),
    }
}

/// The certificate is the re-check, not the status. Clarabel stalls ("insufficient
/// progress") a few iterations short of its tolerance on some problems, and whether it
/// does depends on the LAPACK kernel OpenBLAS picks for the CPU: the H2 design of the
/// surface polytope stalled on AVX2 kernels after solving on AVX-512 ones. A stalled
/// iterate that passes the re-check is a valid design (its bound slightly above optimal).
fn certified(pb: &LmiProblem, sol: &crate::lmi::LmiSolution) -> Result<()> {
    if !sol.solved && !sol.stalled {
        return Err(CoreError::Synthesis(format!(
            "Clarabel finished with status {} after {} iterations",
            sol.status, sol.iterations
        )));
    }
    recheck(pb, sol)
}

/// Solves the LMIs of the module notes and returns the design.
pub fn synthesize(
    model: &LpvModel,
    bx: &RangeBox,
    opts: &SynthesisOptions,
) -> Result<ObserverDesign> {
    let sp = ScaledProblem::new(model, bx, opts)?;
    let blocks = problem_blocks(decoupled(&sp, opts.decouple));
    let s = solve_scaled_hinf(&sp, &blocks, &opts.settings)?;
    let (l, p_orig, gamma_val) = sp.unscale(&s.p_bar, &s.l_bar, s.gamma_bar);
    Ok(ObserverDesign {
        l,
        p: p_orig,
        gamma: gamma_val,
        vertices: sp.vertices,
        status: s.sol.status,
        iterations: s.sol.iterations,
        solve_time: s.sol.solve_time,
        scaling: sp.scaling,
        accel: None,
    })
}

/// A certified solve of the min-γ LMIs in the balanced units: P̄, L̄ = P̄⁻¹Ȳ and γ̄.
pub(crate) struct HinfSolve {
    pub(crate) sol: crate::lmi::LmiSolution,
    pub(crate) p_bar: DMatrix<f64>,
    pub(crate) l_bar: DMatrix<f64>,
    pub(crate) gamma_bar: f64,
}

/// Minimizes γ̄ subject to the LMIs of the module notes on the blocks of a scaled problem (one
/// γ shared by the blocks). Shared by the plain design and the compensated one (`dmc_design`),
/// whose problem has three more states.
pub(crate) fn solve_scaled_hinf(
    sp: &ScaledProblem,
    blocks: &[BlockIndex],
    settings: &SolveSettings,
) -> Result<HinfSolve> {
    solve_min_gamma(blocks, settings, |pb, idx, gamma, tag| {
        add_block(pb, sp, idx, gamma, tag)
    })
}

/// Minimizes one γ shared by the blocks, `add` posing one block's LMIs (named by its tag) and
/// returning its (P, Y): the certified solve, P̄ and L̄ = P̄⁻¹Ȳ assembled, and γ̄. Shared by the
/// continuous design and the sampled one (`discrete_synthesis`).
pub(crate) fn solve_min_gamma<F>(
    blocks: &[BlockIndex],
    settings: &SolveSettings,
    mut add: F,
) -> Result<HinfSolve>
where
    F: FnMut(
        &mut LmiProblem,
        BlockIndex,
        crate::lmi::Var,
        &str,
    ) -> Result<(crate::lmi::Var, crate::lmi::Var)>,
{
    let mut pb = LmiProblem::new();
    let gamma = pb.scalar();
    let mut vars = Vec::new();
    for (i, idx) in blocks.iter().enumerate() {
        let tag = if blocks.len() > 1 {
            ["(xy)", "(z)"][i]
        } else {
            ""
        };
        vars.push(add(&mut pb, *idx, gamma, tag)?);
    }
    pb.minimize(gamma, 1.0)?;
    let sol = solve_certified(&pb, settings)?;
    let (p_bar, l_bar) = assemble(blocks, &vars, &sol.x)?;
    let gamma_bar = gamma.value(&sol.x)[(0, 0)];
    Ok(HinfSolve {
        sol,
        p_bar,
        l_bar,
        gamma_bar,
    })
}

/// The blocks the LMIs are posed on: the in-plane and out-of-plane parts, or all states.
pub(crate) fn problem_blocks(structured: bool) -> Vec<BlockIndex> {
    if structured {
        AXIS_BLOCKS.to_vec()
    } else {
        vec![FULL_BLOCK]
    }
}

/// Whether the scaled data have the axis structure of [`AXIS_BLOCKS`] (and decoupling is
/// asked for).
pub(crate) fn decoupled(sp: &ScaledProblem, decouple: bool) -> bool {
    decoupled_on(sp, decouple, AXIS_BLOCKS)
}

/// Whether the scaled data have the axis structure of the two blocks `[xy, z]` (and
/// decoupling is asked for); [`decoupled`] with the 6-state blocks.
pub(crate) fn decoupled_on(sp: &ScaledProblem, decouple: bool, [xy, z]: [BlockIndex; 2]) -> bool {
    decouple
        && sp
            .a
            .iter()
            .all(|m| block_diagonal(m, [xy.0, z.0], [xy.0, z.0]))
        && sp
            .c
            .iter()
            .all(|m| block_diagonal(m, [xy.1, z.1], [xy.0, z.0]))
        && sp
            .d_w
            .iter()
            .all(|m| block_diagonal(m, [xy.1, z.1], [xy.2, z.2]))
        && block_diagonal(&sp.b_w, [xy.0, z.0], [xy.2, z.2])
        && block_diagonal(&sp.c_z, [xy.3, z.3], [xy.0, z.0])
}

/// P̄ and L̄ = P̄⁻¹Ȳ assembled block by block from a solution, so that a decoupled design has
/// exact zeros off its blocks (the observer then uses the split exponential).
pub(crate) fn assemble(
    blocks: &[BlockIndex],
    vars: &[(crate::lmi::Var, crate::lmi::Var)],
    x: &[f64],
) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
    // The state and measurement dimensions are those the blocks cover (6 and 6, or 9 and 6
    // with the acceleration states of `dmc_design`).
    let dim = |k: usize| {
        blocks
            .iter()
            .flat_map(|b| if k == 0 { b.0 } else { b.1 }.iter())
            .max()
            .map_or(0, |&i| i + 1)
    };
    let mut p_bar = DMatrix::<f64>::zeros(dim(0), dim(0));
    let mut l_bar = DMatrix::<f64>::zeros(dim(0), dim(1));
    for (idx, (p, y)) in blocks.iter().zip(vars) {
        let (pv, yv) = (p.value(x), y.value(x));
        let lv = pv
            .clone()
            .lu()
            .solve(&yv)
            .ok_or_else(|| CoreError::Synthesis("P is singular at the solution".to_string()))?;
        for (i, &si) in idx.0.iter().enumerate() {
            for (j, &sj) in idx.0.iter().enumerate() {
                p_bar[(si, sj)] = pv[(i, j)];
            }
            for (j, &mj) in idx.1.iter().enumerate() {
                l_bar[(si, mj)] = lv[(i, j)];
            }
        }
    }
    Ok((p_bar, l_bar))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper_model() -> LpvModel {
        LpvModel::paper()
    }

    /// r1·r2 that overflows usize (it wrapped to 0, 2 or 1 before) is refused, not allocated.
    #[test]
    fn overflowing_segment_counts_are_errors() {
        let m = paper_model();
        for (r1, r2) in [
            (1 << 32, 1 << 32),
            (1 << 63, 2),
            (usize::MAX, usize::MAX),
            (8, 9),
        ] {
            let e = vertices(&m, &RangeBox::PAPER, Polytope::Segments { r1, r2 }).unwrap_err();
            assert!(e.to_string().contains("segments"), "{e}");
        }
        assert!(vertices(&m, &RangeBox::PAPER, Polytope::Segments { r1: 8, r2: 8 }).is_ok());
    }

    /// A point that is no solution (all variables zero: P = 0, γ = 0) fails the re-check
    /// whatever the solver's status says.
    #[test]
    fn recheck_refuses_a_non_solution() {
        let m = paper_model();
        let opts = SynthesisOptions::default();
        let sp = ScaledProblem::new(&m, &RangeBox::PAPER, &opts).unwrap();
        let mut pb = LmiProblem::new();
        let gamma = pb.scalar();
        add_block(&mut pb, &sp, FULL_BLOCK, gamma, "").unwrap();
        let sol = pb.solve(&opts.settings).unwrap();
        assert!(recheck(&pb, &sol).is_ok());
        let bad = crate::lmi::LmiSolution {
            x: vec![0.0; pb.n_scalars()],
            ..sol
        };
        let e = recheck(&pb, &bad).unwrap_err().to_string();
        assert!(e.contains("re-check") && e.contains("Solved"), "{e}");
    }

    #[test]
    fn paper_design_is_certified() {
        let m = paper_model();
        let bx = RangeBox::PAPER;
        let d = synthesize(&m, &bx, &SynthesisOptions::default()).unwrap();
        assert_eq!(d.vertices.len(), 32);
        assert!(d.gamma > 0.0 && d.gamma < 1.0, "{}", d.gamma);
        eprintln!(
            "gamma {} iters {} time {}",
            d.gamma, d.iterations, d.solve_time
        );
    }
}
