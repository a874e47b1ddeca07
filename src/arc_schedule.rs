//! The arc-scheduled gain: the orbit cut into K arcs by a phase computed from the estimate,
//! one constant gain Lⱼ and one range box per arc (designed in `cislunar_nav.arc_scheduled`).
//!
//! The phase ψ ∈ [0, 2) comes from the Moon range r₂ and the sign of its rate ṙ₂:
//! q = (ln r₂ − ln r₂,min)/(ln r₂,max − ln r₂,min) clamped to [0, 1], ψ = q while r₂ grows
//! (perilune to apolune) and 2 − q while it shrinks. ψ is continuous along the orbit: where
//! the sign of ṙ₂ is ill-determined (apolune, perilune) both branches meet (q = 1 or q = 0,
//! ψ = 0 ≡ 2). The log spreads the arcs where the geometry changes fast (perilune).
//! Arc j is [eⱼ, eⱼ₊₁) on the circle of length 2 (edges increasing, spanning less than 2).
//!
//! The gain is memoryless: the arc follows the estimate at each sample, and the certificate of
//! the switched loop (`arc_scheduled.ArcDesign.switching`) needs a dwell time between switches,
//! which the tests check on the runs (no chattering).

use nalgebra::{Matrix6, Vector6};

use crate::error::{ensure, Result};
use crate::range_box::RangeBox;

/// Length of the phase circle.
pub const PHASE_PERIOD: f64 = 2.0;
/// Most arcs.
pub const MAX_ARCS: usize = 256;

/// The phase ψ of a state (module notes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Phase {
    /// μ of the CR3BP (the Moon at (1 − μ, 0, 0)).
    pub mu: f64,
    /// ln r₂ where q = 0.
    pub log_r2_min: f64,
    /// ln r₂ where q = 1.
    pub log_r2_max: f64,
}

impl Phase {
    /// A checked phase: μ in (0, 0.5], 0 < r₂,min < r₂,max finite.
    pub fn new(mu: f64, r2_min: f64, r2_max: f64) -> Result<Self> {
        ensure(mu.is_finite() && mu > 0.0 && mu <= 0.5, || {
            format!("mu must be in (0, 0.5], got {mu}")
        })?;
        ensure(r2_min.is_finite() && r2_min > 0.0, || {
            format!("r2_min must be positive and finite, got {r2_min}")
        })?;
        ensure(r2_max.is_finite() && r2_max > r2_min, || {
            format!("r2_max must be finite and above r2_min = {r2_min}, got {r2_max}")
        })?;
        Ok(Self {
            mu,
            log_r2_min: r2_min.ln(),
            log_r2_max: r2_max.ln(),
        })
    }

    /// ψ of the state x (position, velocity).
    pub fn at(&self, x: &Vector6<f64>) -> f64 {
        let d = Vector6::new(x[0] - 1.0 + self.mu, x[1], x[2], x[3], x[4], x[5]);
        let r2 = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let q = ((r2.ln() - self.log_r2_min) / (self.log_r2_max - self.log_r2_min)).clamp(0.0, 1.0);
        // The sign of r⃗₂·v is the sign of ṙ₂; a non-finite estimate gives q = NaN → arc 0.
        if d[0] * d[3] + d[1] * d[4] + d[2] * d[5] >= 0.0 {
            q
        } else {
            PHASE_PERIOD - q
        }
    }
}

/// K constant gains on K arcs of the phase, each with the range box its certificate covers.
#[derive(Debug, Clone, PartialEq)]
pub struct ArcGain {
    /// The phase the arcs are cut in.
    pub phase: Phase,
    /// K + 1 increasing edges, e_K − e₀ ≤ 2 (arc j is [eⱼ, eⱼ₊₁) modulo 2).
    edges: Vec<f64>,
    /// L₀ … L_{K−1}.
    gains: Vec<Matrix6<f64>>,
    /// The range box of each arc (ρ is clamped to it).
    boxes: Vec<RangeBox>,
}

impl ArcGain {
    /// Checked arcs: K = `gains.len()` in 1 … [`MAX_ARCS`], K + 1 finite increasing edges
    /// spanning exactly the circle (e_K = e₀ + 2), finite gains, one box per arc.
    pub fn new(
        phase: Phase,
        edges: Vec<f64>,
        gains: Vec<Matrix6<f64>>,
        boxes: Vec<RangeBox>,
    ) -> Result<Self> {
        let k = gains.len();
        ensure((1..=MAX_ARCS).contains(&k), || {
            format!("gains must hold 1 to {MAX_ARCS} arcs, got {k}")
        })?;
        ensure(edges.len() == k + 1, || {
            format!(
                "edges must have {} entries for {k} arcs, got {}",
                k + 1,
                edges.len()
            )
        })?;
        ensure(boxes.len() == k, || {
            format!(
                "boxes must have {k} entries for {k} arcs, got {}",
                boxes.len()
            )
        })?;
        ensure(
            edges.iter().all(|e| e.is_finite()) && edges.windows(2).all(|w| w[1] > w[0]),
            || format!("edges must be finite and strictly increasing, got {edges:?}"),
        )?;
        let span = edges[k] - edges[0];
        ensure((span - PHASE_PERIOD).abs() <= 1e-12, || {
            format!("edges must span the phase circle (last - first = {PHASE_PERIOD}), got {span}")
        })?;
        ensure(gains.iter().flatten().all(|v| v.is_finite()), || {
            "arc gains must be finite".to_string()
        })?;
        Ok(Self {
            phase,
            edges,
            gains,
            boxes,
        })
    }

    /// Number of arcs K.
    pub fn len(&self) -> usize {
        self.gains.len()
    }

    /// Whether there are none (never, for checked arcs).
    pub fn is_empty(&self) -> bool {
        self.gains.is_empty()
    }

    /// The arc of phase ψ (any real; NaN gives arc 0).
    pub fn arc_of_phase(&self, psi: f64) -> usize {
        let e0 = self.edges[0];
        let p = e0 + (psi - e0).rem_euclid(PHASE_PERIOD);
        // The last edge with eⱼ ≤ p (p < e_K by the reduction).
        let j = self.edges[1..self.len()].partition_point(|&e| e <= p);
        j.min(self.len() - 1)
    }

    /// The arc of the state x.
    pub fn arc(&self, x: &Vector6<f64>) -> usize {
        self.arc_of_phase(self.phase.at(x))
    }

    /// The gain of the estimate's arc.
    pub fn gain(&self, x: &Vector6<f64>) -> Matrix6<f64> {
        self.gains[self.arc(x)]
    }

    /// The range box of the estimate's arc.
    pub fn range_box(&self, x: &Vector6<f64>) -> RangeBox {
        self.boxes[self.arc(x)]
    }

    /// Every gain.
    pub fn gains(&self) -> &[Matrix6<f64>] {
        &self.gains
    }
}

/// Checks K + 1 finite, strictly increasing nodes of a period cut into K segments (shared with
/// the periodic design, `guaranteed_cost::periodic`).
pub fn check_nodes(nodes: &[f64], k: usize) -> Result<()> {
    ensure(nodes.len() == k + 1, || {
        format!(
            "nodes must have {} entries for {k} segments, got {}",
            k + 1,
            nodes.len()
        )
    })?;
    ensure(
        nodes.iter().all(|t| t.is_finite()) && nodes.windows(2).all(|w| w[1] > w[0]),
        || format!("nodes must be finite and strictly increasing, got {nodes:?}"),
    )
}

/// The gain L(t) = P(t)⁻¹ Y(t) of `guaranteed_cost::periodic`, scheduled on the orbit's clock,
/// P and Y interpolated linearly between the nodes of the segment of τ = t + `offset`.
/// Periodic (K node values, node K is node 0): τ is read as t₀ + (t + offset − t₀) mod T on
/// the reference orbit (T = t_K − t₀). Finite horizon (K + 1 node values): the clock does not
/// wrap; before t₀ and after t_K it holds the end nodes' gain and box (P_0⁻¹Y_0, P_K⁻¹Y_K),
/// which the horizon's certificate does not cover. Evaluated exactly at each sample (a 6 × 6
/// Cholesky solve), not from a table: the certificate is about P(t)⁻¹Y(t) itself.
#[derive(Debug, Clone, PartialEq)]
pub struct ClockGain {
    /// t₀ … t_K, increasing (TU).
    nodes: Vec<f64>,
    /// P_k at the K (periodic) or K + 1 (finite horizon) nodes, each positive definite.
    p: Vec<Matrix6<f64>>,
    /// Y_k at the same nodes.
    y: Vec<Matrix6<f64>>,
    /// The range box of each segment (ρ is clamped to it).
    boxes: Vec<RangeBox>,
    /// The run's t = 0 on the reference clock (TU).
    offset: f64,
    /// Whether the clock wraps (node K is node 0).
    periodic: bool,
}

impl ClockGain {
    /// Checked: K = `boxes.len()` segments in 1 … [`MAX_ARCS`] with K + 1 finite increasing
    /// nodes, K (`periodic`) or K + 1 symmetric positive definite P_k (then every P(t)
    /// between them is) and as many finite Y_k, a finite offset.
    pub fn new(
        nodes: Vec<f64>,
        p: Vec<Matrix6<f64>>,
        y: Vec<Matrix6<f64>>,
        boxes: Vec<RangeBox>,
        (offset, periodic): (f64, bool),
    ) -> Result<Self> {
        let k = boxes.len();
        ensure((1..=MAX_ARCS).contains(&k), || {
            format!("boxes must hold 1 to {MAX_ARCS} segments, got {k}")
        })?;
        check_nodes(&nodes, k)?;
        let values = if periodic { k } else { k + 1 };
        ensure(p.len() == values && y.len() == values, || {
            format!(
                "P and Y must have {values} entries for {k} segments, got {} and {}",
                p.len(),
                y.len()
            )
        })?;
        ensure(offset.is_finite(), || {
            format!("offset must be finite, got {offset}")
        })?;
        ensure(y.iter().flatten().all(|v| v.is_finite()), || {
            "Y must be finite".to_string()
        })?;
        for (j, pk) in p.iter().enumerate() {
            let sym = (pk - pk.transpose()).amax() <= 1e-12 * pk.amax();
            ensure(sym && pk.cholesky().is_some(), || {
                format!("P[{j}] must be symmetric positive definite")
            })?;
        }
        Ok(Self {
            nodes,
            p,
            y,
            boxes,
            offset,
            periodic,
        })
    }

    /// The segment of run time t and the position s ∈ [0, 1] in it (NaN: segment 0, s = 0).
    pub fn segment(&self, t: f64) -> (usize, f64) {
        let k = self.boxes.len();
        let (t0, tk) = (self.nodes[0], self.nodes[k]);
        let tau = if self.periodic {
            t0 + (t + self.offset - t0).rem_euclid(tk - t0)
        } else {
            (t + self.offset).clamp(t0, tk)
        };
        if !tau.is_finite() {
            return (0, 0.0);
        }
        let j = self.nodes[1..k].partition_point(|&e| e <= tau).min(k - 1);
        let s = (tau - self.nodes[j]) / (self.nodes[j + 1] - self.nodes[j]);
        (j, s.clamp(0.0, 1.0))
    }

    /// L(t) = P(t)⁻¹ Y(t).
    pub fn gain(&self, t: f64) -> Matrix6<f64> {
        let (j, s) = self.segment(t);
        // Periodic: node K is node 0; finite: j + 1 ≤ K < K + 1 values.
        let n = (j + 1) % self.p.len();
        let p = self.p[j] * (1.0 - s) + self.p[n] * s;
        let y = self.y[j] * (1.0 - s) + self.y[n] * s;
        // P(t) is a convex combination of checked positive definite matrices.
        match p.cholesky() {
            Some(c) => c.solve(&y),
            None => p.lu().solve(&y).unwrap_or_else(Matrix6::zeros),
        }
    }

    /// The range box of t's segment.
    pub fn range_box(&self, t: f64) -> RangeBox {
        self.boxes[self.segment(t).0]
    }

    /// P_k and Y_k (whether every gain keeps the axis structure).
    pub fn terms(&self) -> impl Iterator<Item = &Matrix6<f64>> {
        self.p.iter().chain(&self.y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arcs(edges: Vec<f64>) -> ArcGain {
        let k = edges.len() - 1;
        let b = RangeBox::PAPER;
        let g = (0..k).map(|j| Matrix6::identity() * j as f64).collect();
        ArcGain::new(Phase::new(0.01, 0.01, 0.2).unwrap(), edges, g, vec![b; k]).unwrap()
    }

    /// ψ rises from 0 to 1 while r₂ grows and falls back to 2 while it shrinks.
    #[test]
    fn phase_branches() {
        let ph = Phase::new(0.01, 0.01, 0.2).unwrap();
        let moon = 0.99;
        let r = (0.01f64 * 0.2).sqrt(); // q = 1/2
        let out = Vector6::new(moon + r, 0.0, 0.0, 1.0, 0.0, 0.0);
        let back = Vector6::new(moon + r, 0.0, 0.0, -1.0, 0.0, 0.0);
        assert!((ph.at(&out) - 0.5).abs() < 1e-12);
        assert!((ph.at(&back) - 1.5).abs() < 1e-12);
        let far = Vector6::new(moon + 0.3, 0.0, 0.0, -1.0, 0.0, 0.0);
        assert_eq!(ph.at(&far), 1.0);
        assert!(Phase::new(0.01, 0.2, 0.1).is_err() && Phase::new(0.0, 0.1, 0.2).is_err());
    }

    /// The clock gain interpolates P and Y on the period's circle: at a node it is P_k⁻¹Y_k,
    /// midway the solve of the means, one period later the same; bad nodes are refused.
    #[test]
    fn clock_gain_interpolates_on_the_period() {
        let b = RangeBox::PAPER;
        let p = vec![Matrix6::identity(), Matrix6::identity() * 3.0];
        let y = vec![Matrix6::identity() * 2.0, Matrix6::identity() * 4.0];
        let nodes = vec![0.0, 1.0, 1.5];
        let g = ClockGain::new(
            nodes.clone(),
            p.clone(),
            y.clone(),
            vec![b; 2],
            (0.25, true),
        )
        .unwrap();
        assert!((g.gain(-0.25) - Matrix6::identity() * 2.0).amax() < 1e-14);
        // t = 0.25 + 0.5 ≡ τ = 1.25: midway in segment 1 (P 3 → 1, Y 4 → 2): 3/2.
        assert!((g.gain(1.0) - Matrix6::identity() * 1.5).amax() < 1e-14);
        assert!((g.gain(1.0 + 1.5) - g.gain(1.0)).amax() < 1e-13);
        assert_eq!(g.segment(f64::NAN), (0, 0.0));
        let bad = vec![Matrix6::identity(), -Matrix6::identity()];
        let c = (0.0, true);
        assert!(ClockGain::new(nodes.clone(), bad, y.clone(), vec![b; 2], c).is_err());
        assert!(ClockGain::new(vec![0.0, 1.0, 1.0], p.clone(), y.clone(), vec![b; 2], c).is_err());
        // Finite horizon: three node values, no wrap, the end gains held outside [t₀, t_K].
        let mut p3 = p.clone();
        p3.push(Matrix6::identity() * 2.0);
        let mut y3 = y.clone();
        y3.push(Matrix6::identity() * 8.0);
        assert!(ClockGain::new(
            nodes.clone(),
            p.clone(),
            y.clone(),
            vec![b; 2],
            (0.0, false)
        )
        .is_err());
        let f = ClockGain::new(nodes, p3, y3, vec![b; 2], (0.0, false)).unwrap();
        // Midway in segment 1: P 3 → 2, Y 4 → 8, (5/2)⁻¹ 6 = 12/5.
        assert!((f.gain(1.25) - Matrix6::identity() * 2.4).amax() < 1e-14);
        assert!((f.gain(1.5) - Matrix6::identity() * 4.0).amax() < 1e-14);
        assert_eq!(f.gain(7.0), f.gain(1.5));
        assert_eq!(f.gain(-1.0), f.gain(0.0));
        assert_eq!(f.segment(9.0), (1, 1.0));
    }

    /// Arcs wrap around the circle from an offset first edge.
    #[test]
    fn arc_lookup_wraps() {
        let a = arcs(vec![-0.1, 0.4, 1.0, 1.9]);
        assert_eq!(a.arc_of_phase(-0.1), 0);
        assert_eq!(a.arc_of_phase(0.39), 0);
        assert_eq!(a.arc_of_phase(0.4), 1);
        assert_eq!(a.arc_of_phase(1.5), 2);
        assert_eq!(a.arc_of_phase(1.95), 0); // ≡ −0.05
        assert_eq!(a.arc_of_phase(f64::NAN), 0);
        let one = arcs(vec![0.0, 2.0]);
        assert_eq!(one.arc_of_phase(1.7), 0);
        let b = RangeBox::PAPER;
        let ph = Phase::new(0.01, 0.01, 0.2).unwrap();
        let g = vec![Matrix6::identity(); 2];
        assert!(ArcGain::new(ph, vec![0.0, 1.0, 1.5], g.clone(), vec![b; 2]).is_err());
        assert!(ArcGain::new(ph, vec![0.0, 1.0, 1.0], g.clone(), vec![b; 2]).is_err());
        assert!(ArcGain::new(ph, vec![0.0, 1.0, 2.0], g, vec![b; 1]).is_err());
    }
}
