//! The LMIs of the certified bound on the Kalman filter's covariance (Riccati comparison):
//! `cislunar_nav.kalman_bound`'s LMI (1), on the LMI layer of [`crate::lmi`].
//!
//! With Y = P̄⁻¹ linear between the nodes t₀ < … < t_K, on segment j at position u ∈ [0, 1]
//! (Y_u = (1 − u) Y_j + u Y_{j+1}, Ẏ = (Y_{j+1} − Y_j) / h_j) and for one (A, M) of the
//! reference:
//!
//!   T [Ẏ + Y_u A + Aᵀ Y_u − M,  Y_u G;  Gᵀ Y_u,  −I] T ≼ −εI,   T = blkdiag(S_j, I),   (1)
//!
//! S_j the balancing square root of segment j; and [Z_k, E; Eᵀ, Y_k] ≽ ε_z I at every node;
//! Y(t₀) ≼ P0⁻¹ − εI or Y(t₀) fixed (a chained piece); minimize the trapezoid time mean of
//! tr Z_k. Everything arrives scaled by the caller (the Python module scales the state, forms
//! S_j and the km rows E, and shares that data with its cvxpy cross-check), so this module
//! only states the constraints.

use nalgebra::{DMatrix, Matrix3, Matrix6, SMatrix};

use crate::error::{ensure, Result};
use crate::lmi::{BlockExpr, LmiProblem, Sense, SolveSettings, Var};

/// One place where (1) is imposed: segment, position u in it, and the scaled (A, M).
#[derive(Debug, Clone)]
pub struct BoundPoint {
    /// Segment index j (0 ≤ j < K).
    pub segment: usize,
    /// Position in the segment, in [0, 1].
    pub u: f64,
    /// The CR3BP Jacobian, scaled.
    pub a: Matrix6<f64>,
    /// The bearings' information rate Hᵀ R⁻¹ H / Δt, scaled (symmetric).
    pub m: Matrix6<f64>,
}

/// How Y(t₀) is constrained.
#[derive(Debug, Clone)]
pub enum BoundStart {
    /// Y(t₀) ≼ this − εI (this = P0⁻¹, scaled).
    Below(Matrix6<f64>),
    /// Y(t₀) fixed: the end of the previous piece of a chained bound.
    Fixed(Matrix6<f64>),
}

/// The scaled problem of one piece.
#[derive(Debug, Clone)]
pub struct KalmanBoundLmis {
    /// Nodes t₀ < … < t_K (TU).
    pub nodes: Vec<f64>,
    /// Where (1) is imposed.
    pub points: Vec<BoundPoint>,
    /// S_j per segment (K).
    pub balance: Vec<Matrix6<f64>>,
    /// G with G Gᵀ = Q_c, scaled.
    pub g: SMatrix<f64, 6, 3>,
    /// The position rows from scaled units to km.
    pub e: SMatrix<f64, 3, 6>,
    /// Y(t₀)'s constraint.
    pub start: BoundStart,
    /// ε of (1) and of Y(t₀) ≼ P0⁻¹.
    pub margin: f64,
    /// ε_z of the objective's node LMIs.
    pub z_margin: f64,
}

/// The solution: Y_k (scaled, K + 1, the first one fixed when it was given), Z_k (km²).
#[derive(Debug, Clone)]
pub struct KalmanBoundSolution {
    /// Y at the nodes.
    pub y: Vec<Matrix6<f64>>,
    /// Z at the nodes.
    pub z: Vec<Matrix3<f64>>,
    /// Objective value (the time mean of tr Z, km²).
    pub objective: f64,
    /// Clarabel's status.
    pub status: String,
    /// Solved or AlmostSolved.
    pub solved: bool,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Set-up and solve time, seconds.
    pub solve_time: f64,
}

/// Y at a node: a decision variable, or a constant (the fixed start).
enum NodeY {
    Var(Var),
    Fixed(DMatrix<f64>),
}

fn dm<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> DMatrix<f64> {
    DMatrix::from_fn(R, C, |i, j| m[(i, j)])
}

/// Adds left·Y·right to block (bi, bj) of `e` (He of it on a diagonal block, as
/// [`BlockExpr::product`]), Y a variable or a constant.
fn add_y(
    e: &mut BlockExpr,
    (bi, bj): (usize, usize),
    left: &DMatrix<f64>,
    y: &NodeY,
    right: &DMatrix<f64>,
) -> Result<()> {
    match y {
        NodeY::Var(v) => {
            e.product(bi, bj, left, *v, right)?;
        }
        NodeY::Fixed(c) => {
            let m = left * c * right;
            if bi == bj {
                e.constant(bi, bj, &(&m + m.transpose()))?;
            } else {
                e.constant(bi, bj, &m)?;
            }
        }
    }
    Ok(())
}

impl KalmanBoundLmis {
    fn check(&self) -> Result<()> {
        let n = self.nodes.len();
        ensure(n >= 2, || {
            format!("nodes must have at least 2 entries, got {n}")
        })?;
        ensure(self.nodes.iter().all(|t| t.is_finite()), || {
            "nodes must be finite".to_string()
        })?;
        ensure(self.nodes.windows(2).all(|w| w[1] > w[0]), || {
            "nodes must increase strictly".to_string()
        })?;
        ensure(self.balance.len() == n - 1, || {
            format!(
                "balance must have one matrix per segment ({}), got {}",
                n - 1,
                self.balance.len()
            )
        })?;
        for (i, p) in self.points.iter().enumerate() {
            ensure(p.segment < n - 1, || {
                format!(
                    "points[{i}]: segment must be below {}, got {}",
                    n - 1,
                    p.segment
                )
            })?;
            ensure((0.0..=1.0).contains(&p.u), || {
                format!("points[{i}]: u must lie in [0, 1], got {}", p.u)
            })?;
            ensure(p.a.iter().chain(p.m.iter()).all(|x| x.is_finite()), || {
                format!("points[{i}]: A and M must be finite")
            })?;
        }
        let start = match &self.start {
            BoundStart::Below(m) | BoundStart::Fixed(m) => m,
        };
        let finite = self
            .balance
            .iter()
            .flat_map(|b| b.iter())
            .chain(self.g.iter())
            .chain(self.e.iter())
            .chain(start.iter())
            .all(|x| x.is_finite());
        ensure(finite, || {
            "balance, G, E and the start matrix must be finite".to_string()
        })?;
        for (name, v) in [("margin", self.margin), ("z_margin", self.z_margin)] {
            ensure(v.is_finite() && v >= 0.0, || {
                format!("{name} must be finite and non-negative, got {v}")
            })?;
        }
        Ok(())
    }
}

/// Minimizes the time mean of tr Z subject to (1) at every point, the node LMIs and the start
/// (module notes). The caller re-checks the LMIs (`KalmanBound.verify` in Python).
pub fn solve_kalman_bound(
    p: &KalmanBoundLmis,
    settings: &SolveSettings,
) -> Result<KalmanBoundSolution> {
    p.check()?;
    let n = p.nodes.len();
    let mut pb = LmiProblem::new();
    let ys: Vec<NodeY> = (0..n)
        .map(|k| match (&p.start, k) {
            (BoundStart::Fixed(y0), 0) => NodeY::Fixed(dm(y0)),
            _ => NodeY::Var(pb.symmetric(6)),
        })
        .collect();
    let zs: Vec<Var> = (0..n).map(|_| pb.symmetric(3)).collect();
    let id3 = DMatrix::<f64>::identity(3, 3);
    let e = dm(&p.e);
    let g = dm(&p.g);

    if let (BoundStart::Below(inv0), NodeY::Var(y0)) = (&p.start, &ys[0]) {
        let mut expr = BlockExpr::new(&[6]);
        expr.symmetric_var(0, *y0, 1.0)?
            .constant(0, 0, &(-dm(inv0)))?;
        pb.constrain("Y(0) <= P0^-1", expr, Sense::NegativeDefinite, p.margin)?;
    }
    for (k, (y, z)) in ys.iter().zip(&zs).enumerate() {
        let mut expr = BlockExpr::new(&[3, 6]);
        expr.symmetric_var(0, *z, 1.0)?.constant(0, 1, &e)?;
        match y {
            NodeY::Var(v) => {
                expr.symmetric_var(1, *v, 1.0)?;
            }
            NodeY::Fixed(c) => {
                expr.constant(1, 1, c)?;
            }
        }
        pb.constrain(
            &format!("[Z, E; E', Y] at node {k}"),
            expr,
            Sense::PositiveDefinite,
            p.z_margin,
        )?;
    }
    let sq: Vec<DMatrix<f64>> = p.balance.iter().map(dm).collect();
    for (i, pt) in p.points.iter().enumerate() {
        let j = pt.segment;
        let h = p.nodes[j + 1] - p.nodes[j];
        let s = &sq[j];
        let a = dm(&pt.a);
        let as_ = &a * s;
        let mut expr = BlockExpr::new(&[6, 3]);
        // Y_j with weight 1 − u, Y_{j+1} with u; Ẏ = (Y_{j+1} − Y_j)/h gives ∓S Y S/h, which is
        // He(∓½ S Y S / h) on the diagonal block.
        for (y, w, sign) in [(&ys[j], 1.0 - pt.u, -1.0), (&ys[j + 1], pt.u, 1.0)] {
            add_y(&mut expr, (0, 0), &(s * (sign * 0.5 / h)), y, s)?;
            if w != 0.0 {
                add_y(&mut expr, (0, 0), &(s * w), y, &as_)?;
                add_y(&mut expr, (0, 1), &(s * w), y, &g)?;
            }
        }
        expr.constant(0, 0, &(-(s * dm(&pt.m) * s)))?
            .constant(1, 1, &(-&id3))?;
        pb.constrain(
            &format!("(1) at point {i} (segment {j}, u = {})", pt.u),
            expr,
            Sense::NegativeDefinite,
            p.margin,
        )?;
    }
    // Trapezoid weights of the time mean.
    let span = p.nodes[n - 1] - p.nodes[0];
    for (k, z) in zs.iter().enumerate() {
        let mut w = 0.0;
        if k > 0 {
            w += 0.5 * (p.nodes[k] - p.nodes[k - 1]);
        }
        if k + 1 < n {
            w += 0.5 * (p.nodes[k + 1] - p.nodes[k]);
        }
        pb.minimize_trace(*z, w / span)?;
    }
    let sol = pb.solve(settings)?;
    let y = ys
        .iter()
        .map(|y| {
            let v = match y {
                NodeY::Var(v) => v.value(&sol.x),
                NodeY::Fixed(c) => c.clone(),
            };
            Matrix6::from_fn(|i, j| v[(i, j)])
        })
        .collect();
    let z = zs
        .iter()
        .map(|z| {
            let v = z.value(&sol.x);
            Matrix3::from_fn(|i, j| v[(i, j)])
        })
        .collect();
    Ok(KalmanBoundSolution {
        y,
        z,
        objective: sol.objective,
        status: sol.status,
        solved: sol.solved,
        iterations: sol.iterations,
        solve_time: sol.solve_time,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One segment with A = 0, G = 0, M = m I and Y(0) ≼ I: (1) reads
    /// (Y₁ − Y₀)/h − m I ≼ −εI at both ends (information grows at most at rate m), and
    /// Z ≽ E Y⁻¹ Eᵀ decreases in Y, so the optimum takes both at their largest:
    /// Y₀ = (1 − ε) I, Y₁ = Y₀ + (m − ε) h I, and the objective is
    /// ½ · 3/Y₀ + ½ · 3/Y₁ (the trapezoid over one segment; E the position rows). Only the
    /// position block is determined: the objective does not see the velocity block.
    #[test]
    fn information_growth_closed_form() {
        let (m, h, eps) = (2.0, 0.5, 1e-4);
        let pts = [0.0, 1.0]
            .iter()
            .map(|&u| BoundPoint {
                segment: 0,
                u,
                a: Matrix6::zeros(),
                m: Matrix6::identity() * m,
            })
            .collect();
        let mut lmis = KalmanBoundLmis {
            nodes: vec![1.0, 1.0 + h],
            points: pts,
            balance: vec![Matrix6::identity()],
            g: SMatrix::zeros(),
            e: SMatrix::<f64, 3, 6>::from_fn(|i, j| f64::from(u8::from(i == j))),
            start: BoundStart::Below(Matrix6::identity()),
            margin: eps,
            z_margin: 0.0,
        };
        let sol = solve_kalman_bound(&lmis, &SolveSettings::default()).unwrap();
        assert!(sol.solved, "{}", sol.status);
        let (y0, y1) = (1.0 - eps, 1.0 - eps + (m - eps) * h);
        // The solver's tolerance (1e-9 on the gap) on an objective of order one.
        let pos = |y: &Matrix6<f64>| y.fixed_view::<3, 3>(0, 0).into_owned();
        assert!(
            (pos(&sol.y[0]) - Matrix3::identity() * y0).amax() < 1e-6,
            "{}",
            sol.y[0]
        );
        assert!(
            (pos(&sol.y[1]) - Matrix3::identity() * y1).amax() < 1e-6,
            "{}",
            sol.y[1]
        );
        let expect = 1.5 / y0 + 1.5 / y1;
        assert!(
            (sol.objective - expect).abs() < 1e-6,
            "{} vs {expect}",
            sol.objective
        );

        // The chained form: Y₀ fixed at I, so Y₁ = I + (m − ε) h I and only Z is free at
        // node 0.
        lmis.start = BoundStart::Fixed(Matrix6::identity());
        let sol = solve_kalman_bound(&lmis, &SolveSettings::default()).unwrap();
        assert_eq!(sol.y[0], Matrix6::identity());
        let y1 = 1.0 + (m - eps) * h;
        assert!(
            (pos(&sol.y[1]) - Matrix3::identity() * y1).amax() < 1e-6,
            "{}",
            sol.y[1]
        );
        assert!(
            (sol.objective - (1.5 + 1.5 / y1)).abs() < 1e-6,
            "{}",
            sol.objective
        );
    }

    #[test]
    fn bad_problems_are_errors() {
        let good = KalmanBoundLmis {
            nodes: vec![0.0, 1.0],
            points: vec![],
            balance: vec![Matrix6::identity()],
            g: SMatrix::zeros(),
            e: SMatrix::zeros(),
            start: BoundStart::Below(Matrix6::identity()),
            margin: 0.0,
            z_margin: 0.0,
        };
        let s = SolveSettings::default();
        let mut b = good.clone();
        b.nodes = vec![0.0, 0.0];
        assert!(solve_kalman_bound(&b, &s).is_err());
        let mut b = good.clone();
        b.balance.clear();
        assert!(solve_kalman_bound(&b, &s).is_err());
        let mut b = good.clone();
        b.points.push(BoundPoint {
            segment: 1,
            u: 0.0,
            a: Matrix6::zeros(),
            m: Matrix6::zeros(),
        });
        assert!(solve_kalman_bound(&b, &s).is_err());
        let mut b = good.clone();
        b.margin = f64::NAN;
        assert!(solve_kalman_bound(&b, &s).is_err());
        let mut b = good;
        b.start = BoundStart::Fixed(Matrix6::from_element(f64::INFINITY));
        assert!(solve_kalman_bound(&b, &s).is_err());
    }
}
