//! A small layer for linear matrix inequalities, compiled to Clarabel.
//!
//! Decision variables are scalars, symmetric matrices or full matrices; a constraint is a
//! symmetric block matrix F(x) = F₀ + Σₖ xₖ Fₖ, affine in the scalar entries xₖ of the
//! variables, required to be negative definite (F(x) ≼ −εI) or positive definite (F(x) ≽ εI)
//! with a margin ε that makes the strict inequality of the theory a closed constraint the
//! solver can meet. The objective is linear in x. The synthesis of the H∞ observer (bounded
//! real lemma, pole regions) is written on this layer, not on raw solver arrays.
//!
//! Clarabel's form is min qᵀx s.t. A x + s = b, s ∈ K. A PSD cone of order m holds the upper
//! triangle of an m×m matrix column by column, off-diagonal entries scaled by √2.

use std::sync::Once;
use std::time::Instant;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::DMatrix;

use crate::error::{ensure, CoreError, Result};

/// The shape of a decision variable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VarKind {
    /// One real number.
    Scalar,
    /// A symmetric n×n matrix (n(n+1)/2 scalars).
    Symmetric(usize),
    /// A full r×c matrix (r·c scalars).
    Full(usize, usize),
}

/// A decision variable: its shape and where its scalars sit in x.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Var {
    kind: VarKind,
    offset: usize,
}

impl Var {
    /// Rows and columns of the variable as a matrix (1×1 for a scalar).
    pub fn shape(&self) -> (usize, usize) {
        match self.kind {
            VarKind::Scalar => (1, 1),
            VarKind::Symmetric(n) => (n, n),
            VarKind::Full(r, c) => (r, c),
        }
    }

    /// Number of scalars.
    pub fn len(&self) -> usize {
        match self.kind {
            VarKind::Scalar => 1,
            VarKind::Symmetric(n) => n * (n + 1) / 2,
            VarKind::Full(r, c) => r * c,
        }
    }

    /// Whether the variable has no scalars (a 0×0 matrix).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The basis matrix of scalar `k` of this variable: X = Σₖ xₖ Eₖ. Returned as the list of
    /// (row, col) entries equal to one.
    fn basis(&self, k: usize) -> ([(usize, usize); 2], usize) {
        match self.kind {
            VarKind::Scalar => ([(0, 0), (0, 0)], 1),
            VarKind::Symmetric(n) => {
                // Scalars in upper-triangle column order: (0,0), (0,1), (1,1), (0,2), ...
                let mut j = 0;
                let mut start = 0;
                while start + j < k {
                    start += j + 1;
                    j += 1;
                }
                let i = k - start;
                debug_assert!(i <= j && j < n);
                if i == j {
                    ([(i, i), (i, i)], 1)
                } else {
                    ([(i, j), (j, i)], 2)
                }
            }
            VarKind::Full(r, _) => ([(k % r, k / r), (0, 0)], 1),
        }
    }

    /// The variable's value as a matrix, from the solver's x.
    pub fn value(&self, x: &[f64]) -> DMatrix<f64> {
        let (r, c) = self.shape();
        let mut m = DMatrix::zeros(r, c);
        for k in 0..self.len() {
            let (entries, n) = self.basis(k);
            for &(i, j) in &entries[..n] {
                m[(i, j)] = x[self.offset + k];
            }
        }
        m
    }
}

/// One contribution to a block matrix expression.
#[derive(Debug, Clone)]
enum Term {
    /// Block (bi, bj) += left · X · right, block (bj, bi) += its transpose.
    Product {
        bi: usize,
        bj: usize,
        left: DMatrix<f64>,
        var: Var,
        right: DMatrix<f64>,
    },
    /// Diagonal block bi += x · M for a scalar x and a symmetric M.
    Scaled {
        bi: usize,
        var: Var,
        m: DMatrix<f64>,
    },
    /// Block (bi, bj) += M, block (bj, bi) += Mᵀ (once when bi = bj; M must then be symmetric).
    Constant {
        bi: usize,
        bj: usize,
        m: DMatrix<f64>,
    },
}

/// A symmetric block matrix, affine in the decision variables.
#[derive(Debug, Clone)]
pub struct BlockExpr {
    sizes: Vec<usize>,
    offsets: Vec<usize>,
    terms: Vec<Term>,
}

impl BlockExpr {
    /// An expression of the given block sizes, zero to start with.
    pub fn new(sizes: &[usize]) -> Self {
        let mut offsets = Vec::with_capacity(sizes.len());
        let mut acc = 0;
        for &s in sizes {
            offsets.push(acc);
            acc += s;
        }
        Self {
            sizes: sizes.to_vec(),
            offsets,
            terms: Vec::new(),
        }
    }

    /// Order of the whole matrix.
    pub fn dim(&self) -> usize {
        self.sizes.iter().sum()
    }

    fn check_block(&self, bi: usize, bj: usize, r: usize, c: usize) -> Result<()> {
        ensure(bi < self.sizes.len() && bj < self.sizes.len(), || {
            format!(
                "block ({bi}, {bj}) outside a {}-block expression",
                self.sizes.len()
            )
        })?;
        ensure(r == self.sizes[bi] && c == self.sizes[bj], || {
            format!(
                "term of shape {r}x{c} does not fit block ({bi}, {bj}) of shape {}x{}",
                self.sizes[bi], self.sizes[bj]
            )
        })
    }

    /// Adds left·X·right to block (bi, bj) and its transpose to block (bj, bi). On a diagonal
    /// block this adds He(left·X·right) = left·X·right + (left·X·right)ᵀ.
    pub fn product(
        &mut self,
        bi: usize,
        bj: usize,
        left: &DMatrix<f64>,
        var: Var,
        right: &DMatrix<f64>,
    ) -> Result<&mut Self> {
        let (vr, vc) = var.shape();
        ensure(left.ncols() == vr && right.nrows() == vc, || {
            format!(
                "product {}x{} · {vr}x{vc} · {}x{} does not conform",
                left.nrows(),
                left.ncols(),
                right.nrows(),
                right.ncols()
            )
        })?;
        self.check_block(bi, bj, left.nrows(), right.ncols())?;
        self.terms.push(Term::Product {
            bi,
            bj,
            left: left.clone(),
            var,
            right: right.clone(),
        });
        Ok(self)
    }

    /// Adds x·M to diagonal block bi, for a scalar variable x and a symmetric M.
    pub fn scaled(&mut self, bi: usize, var: Var, m: &DMatrix<f64>) -> Result<&mut Self> {
        ensure(var.kind == VarKind::Scalar, || {
            "scaled() needs a scalar variable".to_string()
        })?;
        ensure(is_symmetric(m), || {
            "scaled() needs a symmetric matrix".to_string()
        })?;
        self.check_block(bi, bi, m.nrows(), m.ncols())?;
        self.terms.push(Term::Scaled {
            bi,
            var,
            m: m.clone(),
        });
        Ok(self)
    }

    /// Adds a symmetric matrix variable X to diagonal block bi (X itself, not He(X)).
    pub fn symmetric_var(&mut self, bi: usize, var: Var, scale: f64) -> Result<&mut Self> {
        let VarKind::Symmetric(n) = var.kind else {
            return Err(CoreError::InvalidInput(
                "symmetric_var() needs a symmetric variable".into(),
            ));
        };
        // He(½ scale · I · X · I) = scale · X.
        let half = DMatrix::identity(n, n) * (0.5 * scale);
        self.product(bi, bi, &half, var, &DMatrix::identity(n, n))
    }

    /// Adds a constant: block (bi, bj) += M and (bj, bi) += Mᵀ (M symmetric on a diagonal block,
    /// added once).
    pub fn constant(&mut self, bi: usize, bj: usize, m: &DMatrix<f64>) -> Result<&mut Self> {
        self.check_block(bi, bj, m.nrows(), m.ncols())?;
        ensure(bi != bj || is_symmetric(m), || {
            format!("constant on diagonal block {bi} must be symmetric")
        })?;
        self.terms.push(Term::Constant {
            bi,
            bj,
            m: m.clone(),
        });
        Ok(self)
    }

    /// Adds `m` at (bi, bj) and its transpose at (bj, bi) of a dense matrix (m once on the
    /// diagonal when `once_on_diagonal`).
    fn place(&self, out: &mut DMatrix<f64>, bi: usize, bj: usize, m: &DMatrix<f64>, he: bool) {
        let (r0, c0) = (self.offsets[bi], self.offsets[bj]);
        let (r, c) = m.shape();
        for i in 0..r {
            for j in 0..c {
                out[(r0 + i, c0 + j)] += m[(i, j)];
                if bi != bj || he {
                    out[(c0 + j, r0 + i)] += m[(i, j)];
                }
            }
        }
    }

    /// F₀ (the constant part) and, for every scalar of every variable used, the pair
    /// (index in x, Fₖ). Products use Eₖ's rank-one structure: left·Eₖ·right = left[:, i] ⊗
    /// right[j, :].
    fn affine_parts(&self) -> (DMatrix<f64>, Vec<(usize, DMatrix<f64>)>) {
        let n = self.dim();
        let mut f0 = DMatrix::zeros(n, n);
        let mut parts: std::collections::BTreeMap<usize, DMatrix<f64>> = Default::default();
        for term in &self.terms {
            match term {
                Term::Constant { bi, bj, m } => self.place(&mut f0, *bi, *bj, m, false),
                Term::Scaled { bi, var, m } => {
                    let fk = parts
                        .entry(var.offset)
                        .or_insert_with(|| DMatrix::zeros(n, n));
                    self.place(fk, *bi, *bi, m, false);
                }
                Term::Product {
                    bi,
                    bj,
                    left,
                    var,
                    right,
                } => {
                    for k in 0..var.len() {
                        let (entries, cnt) = var.basis(k);
                        let mut m = DMatrix::zeros(left.nrows(), right.ncols());
                        for &(i, j) in &entries[..cnt] {
                            m += left.column(i) * right.row(j);
                        }
                        let fk = parts
                            .entry(var.offset + k)
                            .or_insert_with(|| DMatrix::zeros(n, n));
                        self.place(fk, *bi, *bj, &m, true);
                    }
                }
            }
        }
        (f0, parts.into_iter().collect())
    }

    /// The value of the expression at x.
    pub fn evaluate(&self, x: &[f64]) -> DMatrix<f64> {
        let (mut f, parts) = self.affine_parts();
        for (k, fk) in parts {
            f += fk * x[k];
        }
        f
    }
}

fn is_symmetric(m: &DMatrix<f64>) -> bool {
    m.is_square() && (m - m.transpose()).amax() <= 1e-12 * m.amax().max(1.0)
}

/// The sign an LMI requires.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sense {
    /// F(x) ≼ −εI.
    NegativeDefinite,
    /// F(x) ≽ εI.
    PositiveDefinite,
}

/// An LMI with its margin ε ≥ 0.
#[derive(Debug, Clone)]
pub struct Lmi {
    /// The matrix expression.
    pub expr: BlockExpr,
    /// Required sign.
    pub sense: Sense,
    /// Margin of the strict inequality.
    pub margin: f64,
    /// Name used in messages and margins.
    pub name: String,
}

/// Solver settings exposed to callers.
#[derive(Debug, Clone, Copy)]
pub struct SolveSettings {
    /// Interior-point iteration limit.
    pub max_iter: u32,
    /// Relative gap and feasibility tolerance.
    pub tol: f64,
}

impl Default for SolveSettings {
    fn default() -> Self {
        Self {
            max_iter: 200,
            tol: 1e-9,
        }
    }
}

/// The outcome of a solve.
#[derive(Debug, Clone)]
pub struct LmiSolution {
    /// Values of all scalars.
    pub x: Vec<f64>,
    /// Clarabel's status, as text.
    pub status: String,
    /// Whether the status counts as solved (Solved or AlmostSolved).
    pub solved: bool,
    /// Whether Clarabel stopped for insufficient progress (its iterate may still satisfy
    /// the LMIs: the callers' re-check decides).
    pub stalled: bool,
    /// Objective value.
    pub objective: f64,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Wall time of setup and solve, in seconds.
    pub solve_time: f64,
}

/// A problem: variables, LMIs, a linear objective.
#[derive(Debug, Clone, Default)]
pub struct LmiProblem {
    n: usize,
    lmis: Vec<Lmi>,
    objective: Vec<(usize, f64)>,
}

impl LmiProblem {
    /// An empty problem.
    pub fn new() -> Self {
        Self::default()
    }

    fn var(&mut self, kind: VarKind) -> Var {
        let v = Var {
            kind,
            offset: self.n,
        };
        self.n += v.len();
        v
    }

    /// A new scalar variable.
    pub fn scalar(&mut self) -> Var {
        self.var(VarKind::Scalar)
    }

    /// A new symmetric n×n variable.
    pub fn symmetric(&mut self, n: usize) -> Var {
        self.var(VarKind::Symmetric(n))
    }

    /// A new full r×c variable.
    pub fn full(&mut self, r: usize, c: usize) -> Var {
        self.var(VarKind::Full(r, c))
    }

    /// Number of scalar unknowns.
    pub fn n_scalars(&self) -> usize {
        self.n
    }

    /// Adds the constraint F(x) ≼ −εI (NegativeDefinite) or F(x) ≽ εI (PositiveDefinite).
    pub fn constrain(
        &mut self,
        name: &str,
        expr: BlockExpr,
        sense: Sense,
        margin: f64,
    ) -> Result<()> {
        ensure(margin.is_finite() && margin >= 0.0, || {
            format!("LMI margin must be finite and non-negative, got {margin}")
        })?;
        ensure(expr.dim() > 0, || format!("LMI {name} is empty"))?;
        self.lmis.push(Lmi {
            expr,
            sense,
            margin,
            name: name.to_string(),
        });
        Ok(())
    }

    /// Adds c · x to the objective (for a scalar variable).
    pub fn minimize(&mut self, var: Var, c: f64) -> Result<()> {
        ensure(var.kind == VarKind::Scalar, || {
            "objective terms take scalar variables".to_string()
        })?;
        self.objective.push((var.offset, c));
        Ok(())
    }

    /// Adds c · tr(X) to the objective (for a symmetric variable X).
    pub fn minimize_trace(&mut self, var: Var, c: f64) -> Result<()> {
        let VarKind::Symmetric(n) = var.kind else {
            return Err(CoreError::InvalidInput(
                "minimize_trace() needs a symmetric variable".into(),
            ));
        };
        // Diagonal scalar j sits at j(j+1)/2 + j in the upper-triangle column order.
        for j in 0..n {
            self.objective.push((var.offset + j * (j + 1) / 2 + j, c));
        }
        Ok(())
    }

    /// Adds tr(C X) to the objective (for a symmetric variable X and a symmetric C).
    pub fn minimize_inner(&mut self, var: Var, c: &DMatrix<f64>) -> Result<()> {
        let VarKind::Symmetric(n) = var.kind else {
            return Err(CoreError::InvalidInput(
                "minimize_inner() needs a symmetric variable".into(),
            ));
        };
        ensure(c.shape() == (n, n) && is_symmetric(c), || {
            format!("minimize_inner() needs a symmetric {n}x{n} weight")
        })?;
        // Scalar (i, j), i ≤ j, at j(j+1)/2 + i; an off-diagonal one appears twice in tr(C X).
        for j in 0..n {
            for i in 0..=j {
                let w = if i == j { c[(i, j)] } else { 2.0 * c[(i, j)] };
                self.objective.push((var.offset + j * (j + 1) / 2 + i, w));
            }
        }
        Ok(())
    }

    /// The constraints, for verification by the caller.
    pub fn lmis(&self) -> &[Lmi] {
        &self.lmis
    }

    /// The largest eigenvalue of ∓F(x) − εI for each LMI at x (all ≤ 0 when x is feasible
    /// with the margins): the caller's independent check of a solution.
    pub fn margins(&self, x: &[f64]) -> Vec<f64> {
        self.lmis
            .iter()
            .map(|l| {
                let f = l.expr.evaluate(x);
                let g = match l.sense {
                    Sense::NegativeDefinite => f,
                    Sense::PositiveDefinite => -f,
                };
                let sym = (&g + g.transpose()) * 0.5;
                sym.symmetric_eigenvalues().max() + l.margin
            })
            .collect()
    }

    /// Compiles to Clarabel and solves.
    pub fn solve(&self, settings: &SolveSettings) -> Result<LmiSolution> {
        self.solve_with(settings, true)
    }

    /// [`LmiProblem::solve`] with Clarabel's chordal decomposition on or off: off, the PSD
    /// cones are solved whole (slower; the fallback where the decomposed problem stalls).
    pub fn solve_with(&self, settings: &SolveSettings, chordal: bool) -> Result<LmiSolution> {
        ensure(self.n > 0, || "LMI problem has no variables".to_string())?;
        let start = Instant::now();
        // Columns of A (one per scalar), as (row, value) lists, and b.
        let mut cols: Vec<Vec<(usize, f64)>> = vec![Vec::new(); self.n];
        let mut b: Vec<f64> = Vec::new();
        let mut cones = Vec::with_capacity(self.lmis.len());
        let s2 = std::f64::consts::SQRT_2;
        for l in &self.lmis {
            let (f0, parts) = l.expr.affine_parts();
            let m = l.expr.dim();
            // s = G(x) − εI ⪰ 0 with G = −F (negative definite) or G = F (positive definite);
            // G(x) = G₀ + Σ xₖ Gₖ and s = b − A x give b = svec(G₀ − εI), A = −[svec(Gₖ)].
            let sign = match l.sense {
                Sense::NegativeDefinite => -1.0,
                Sense::PositiveDefinite => 1.0,
            };
            let row0 = b.len();
            for j in 0..m {
                for i in 0..=j {
                    let w = if i == j { 1.0 } else { s2 };
                    let eps = if i == j { l.margin } else { 0.0 };
                    b.push(w * (sign * f0[(i, j)] - eps));
                }
            }
            for (k, gk) in &parts {
                let mut r = row0;
                for j in 0..m {
                    for i in 0..=j {
                        let v = gk[(i, j)];
                        if v != 0.0 {
                            let w = if i == j { 1.0 } else { s2 };
                            cols[*k].push((r, -sign * w * v));
                        }
                        r += 1;
                    }
                }
            }
            cones.push(SupportedConeT::PSDTriangleConeT(m));
        }
        let n_rows = b.len();
        let mut colptr = Vec::with_capacity(self.n + 1);
        let mut rowval = Vec::new();
        let mut nzval = Vec::new();
        colptr.push(0);
        for c in &cols {
            for &(r, v) in c {
                rowval.push(r);
                nzval.push(v);
            }
            colptr.push(rowval.len());
        }
        let a = CscMatrix::new(n_rows, self.n, colptr, rowval, nzval);
        let p = CscMatrix::<f64>::zeros((self.n, self.n));
        let mut q = vec![0.0; self.n];
        for &(k, c) in &self.objective {
            q[k] += c;
        }
        blas_on_one_thread();
        let st = DefaultSettingsBuilder::default()
            .verbose(false)
            // Clarabel's chordal decomposition splits each BRL block matrix along its zero
            // blocks (the −γI diagonal, the uncoupled w and z channels): 4× faster here.
            .chordal_decomposition_enable(chordal)
            .max_iter(settings.max_iter)
            .tol_gap_abs(settings.tol)
            .tol_gap_rel(settings.tol)
            .tol_feas(settings.tol)
            .build()
            .map_err(|e| CoreError::InvalidInput(format!("solver settings: {e}")))?;
        let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, st)
            .map_err(|e| CoreError::Solver(format!("setup failed: {e}")))?;
        // Clarabel panics on some numerical breakdowns (an eigenvalue routine's `expect`):
        // an error here, never a panic across the binding.
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| solver.solve())).map_err(
            |_| {
                CoreError::Solver(
                    "Clarabel stopped on a numerical failure inside the solver (a looser tol \
                     may solve it)"
                        .to_string(),
                )
            },
        )?;
        let status = solver.solution.status;
        Ok(LmiSolution {
            x: solver.solution.x.clone(),
            status: format!("{status:?}"),
            solved: matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved),
            stalled: status == SolverStatus::InsufficientProgress,
            objective: solver.solution.obj_val,
            iterations: solver.solution.iterations,
            solve_time: start.elapsed().as_secs_f64(),
        })
    }
}

extern "C" {
    // OpenBLAS's own setter (every OpenBLAS build exports it, pthread and OpenMP alike).
    fn openblas_set_num_threads(num_threads: std::ffi::c_int);
}

/// Runs OpenBLAS, under Clarabel's PSD cones, on one thread, once per process.
///
/// Two reasons. The designs' LAPACK calls sum in an order that depends on OpenBLAS's thread
/// count, which by default is the machine's core count: the same problem gave gains 1e-9 apart
/// on 1 and 2 threads, so a design would depend on the machine it was made on. And the
/// matrices are small (order ≤ 60): BLAS threads only contend, with each other and with the
/// Monte Carlo's workers (a plain H∞ design took 100 s with two spinning BLAS threads on a
/// loaded 2-core machine, 6 s on one).
fn blas_on_one_thread() {
    static PIN: Once = Once::new();
    // SAFETY: a plain setter of OpenBLAS's global thread count, called before any solve of
    // this process uses it and never concurrently (Once).
    PIN.call_once(|| unsafe { openblas_set_num_threads(1) });
}

#[cfg(test)]
mod tests {
    use super::*;

    /// min tr(C X) subject to X ≽ A is attained at X = A (C ≻ 0), value tr(C A): checks the
    /// weights of the off-diagonal scalars (counted twice) against a closed form.
    #[test]
    fn weighted_trace_objective() {
        let c = DMatrix::from_row_slice(3, 3, &[2.0, 0.5, -0.3, 0.5, 1.0, 0.2, -0.3, 0.2, 3.0]);
        let a = DMatrix::from_row_slice(3, 3, &[1.0, 0.4, 0.1, 0.4, 2.0, -0.5, 0.1, -0.5, 1.5]);
        let mut pb = LmiProblem::new();
        let x = pb.symmetric(3);
        let mut e = BlockExpr::new(&[3]);
        e.symmetric_var(0, x, 1.0).unwrap();
        e.constant(0, 0, &(-&a)).unwrap();
        pb.constrain("X >= A", e, Sense::PositiveDefinite, 0.0)
            .unwrap();
        pb.minimize_inner(x, &c).unwrap();
        let sol = pb.solve(&SolveSettings::default()).unwrap();
        let xv = x.value(&sol.x);
        assert!((&xv - &a).amax() < 1e-7, "{xv}");
        assert!(pb.minimize_inner(x, &DMatrix::zeros(2, 2)).is_err());
    }

    /// Lyapunov: for A Hurwitz, min tr-free feasibility of AᵀP + PA ≺ 0, P ≻ I has a solution
    /// whose margins the independent eigenvalue check confirms.
    #[test]
    fn lyapunov_feasibility() {
        let a = DMatrix::from_row_slice(2, 2, &[-1.0, 2.0, 0.0, -3.0]);
        let mut pb = LmiProblem::new();
        let p = pb.symmetric(2);
        let mut lyap = BlockExpr::new(&[2]);
        lyap.product(0, 0, &a.transpose(), p, &DMatrix::identity(2, 2))
            .unwrap();
        pb.constrain("lyapunov", lyap, Sense::NegativeDefinite, 1e-3)
            .unwrap();
        let mut pos = BlockExpr::new(&[2]);
        pos.symmetric_var(0, p, 1.0)
            .unwrap()
            .constant(0, 0, &(-DMatrix::identity(2, 2)))
            .unwrap();
        pb.constrain("P > I", pos, Sense::PositiveDefinite, 0.0)
            .unwrap();
        let sol = pb.solve(&SolveSettings::default()).unwrap();
        assert!(sol.solved, "{}", sol.status);
        for m in pb.margins(&sol.x) {
            assert!(m <= 1e-7, "{m}");
        }
    }

    /// min γ s.t. [[−γ, 1], [1, −γ]] ≼ 0 ⇔ γ ≥ 1: optimum 1. Checks Scaled and Constant terms
    /// and the off-diagonal √2 convention.
    #[test]
    fn scalar_bound() {
        let mut pb = LmiProblem::new();
        let g = pb.scalar();
        let mut e = BlockExpr::new(&[1, 1]);
        e.scaled(0, g, &DMatrix::from_element(1, 1, -1.0)).unwrap();
        e.scaled(1, g, &DMatrix::from_element(1, 1, -1.0)).unwrap();
        e.constant(0, 1, &DMatrix::from_element(1, 1, 1.0)).unwrap();
        pb.constrain("bound", e, Sense::NegativeDefinite, 0.0)
            .unwrap();
        pb.minimize(g, 1.0).unwrap();
        let sol = pb.solve(&SolveSettings::default()).unwrap();
        assert!(sol.solved);
        assert!((sol.x[0] - 1.0).abs() < 1e-7, "{}", sol.x[0]);
    }

    /// min tr X s.t. X ≽ M: the optimum is tr M (X = M), which checks the diagonal indices.
    #[test]
    fn trace_objective() {
        let m = DMatrix::from_row_slice(3, 3, &[2.0, 0.5, 0.1, 0.5, 1.0, 0.2, 0.1, 0.2, 3.0]);
        let mut pb = LmiProblem::new();
        let _ = pb.scalar();
        let x = pb.symmetric(3);
        let mut e = BlockExpr::new(&[3]);
        e.symmetric_var(0, x, 1.0)
            .unwrap()
            .constant(0, 0, &(-&m))
            .unwrap();
        pb.constrain("X >= M", e, Sense::PositiveDefinite, 0.0)
            .unwrap();
        pb.minimize_trace(x, 1.0).unwrap();
        let sol = pb.solve(&SolveSettings::default()).unwrap();
        assert!(sol.solved);
        assert!((sol.objective - 6.0).abs() < 1e-7, "{}", sol.objective);
        assert!((x.value(&sol.x) - m).amax() < 1e-6);
    }

    #[test]
    fn symmetric_basis_round_trip() {
        let mut pb = LmiProblem::new();
        let _ = pb.scalar();
        let p = pb.symmetric(3);
        let x: Vec<f64> = (0..pb.n_scalars()).map(|i| i as f64).collect();
        let m = p.value(&x);
        assert_eq!(m, m.transpose());
        // Upper triangle, column by column: (0,0)=1, (0,1)=2, (1,1)=3, (0,2)=4, (1,2)=5, (2,2)=6.
        assert_eq!(m[(0, 0)], 1.0);
        assert_eq!(m[(0, 1)], 2.0);
        assert_eq!(m[(1, 1)], 3.0);
        assert_eq!(m[(0, 2)], 4.0);
        assert_eq!(m[(2, 2)], 6.0);
    }

    #[test]
    fn shape_errors() {
        let mut pb = LmiProblem::new();
        let p = pb.symmetric(2);
        let mut e = BlockExpr::new(&[2, 3]);
        assert!(e
            .product(0, 1, &DMatrix::identity(2, 2), p, &DMatrix::identity(2, 2))
            .is_err());
        assert!(e
            .constant(0, 0, &DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 0.0, 1.0]))
            .is_err());
        assert!(pb
            .constrain("bad", BlockExpr::new(&[]), Sense::NegativeDefinite, 0.0)
            .is_err());
    }
}
