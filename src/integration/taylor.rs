//! Adaptive Taylor-series integrator for the CR3BP (the method of heyoka, Jorba & Zou 2005).
//!
//! The normalised Taylor coefficients x_k = x^(k)(t)/k! of the state are computed by automatic
//! differentiation recurrences (Cauchy products) on the decomposition
//!
//! ```text
//! X1 = x + μ,  X2 = x − 1 + μ,  Q = y² + z²,  S_i = X_i² + Q,  G_i = S_i^(−3/2),
//! A = (1−μ) G1 + μ G2,  B = (1−μ) G1 X1 + μ G2 X2,
//! ẍ = 2ẏ + x − B,  ÿ = −2ẋ + y − A y,  z̈ = −A z,
//! ```
//!
//! with the power recurrence for w = s^α (α = −3/2):
//! w_0 = s_0^α, w_k = (1/(k s_0)) Σ_{j=0}^{k−1} (α(k−j) − j) s_{k−j} w_j, and
//! x_{k+1} = vx_k/(k+1), vx_{k+1} = ax_k/(k+1), etc. S2 is formed from X2 directly (the
//! shortcut S2 = S1 − 2 X1 + 1 loses four digits at the NRHO's perilune).
//!
//! Order and step follow heyoka's `taylor_adaptive` (Jorba & Zou 2005, with heyoka's mixed
//! absolute/relative mode) for one tolerance ε:
//! - order p = ceil(−ln ε / 2 + 1);
//! - with m = ‖x_0‖∞ (the state) and n_k = ‖x_k‖∞ over all six components,
//!   ρ_k = (max(1, m) / n_k)^(1/k) (absolute mode when m ≤ 1, relative otherwise);
//! - step h = min(ρ_{p−1}, ρ_p) · e^(−2) · exp(−0.7/(p − 1)).
//!
//! There is no step rejection: the step is chosen from the jet so that the truncation error of
//! the series is below ε. The new state is the series summed by Horner at h (clipped to the end
//! of the span and to `max_step`); the same polynomial is the dense output inside the step.
//! Everything in the step loop lives in fixed-size stack arrays.

use nalgebra::{Vector3, Vector6};

use super::{check_output_size, check_times, ensure_room, Solution, Status, Tolerances};
use crate::dynamics::Cr3bp;
use crate::error::{ensure, Result};

/// Highest order the fixed-size jets hold.
pub const MAX_ORDER: usize = 40;
/// Highest order of [`Jet::flow_forced`]'s one step (below it, a step of relative length
/// |h| ω ≲ 0.15 reaches double precision).
pub const FLOW_MAX_ORDER: usize = 20;
const LEN: usize = MAX_ORDER + 1;

/// Taylor order for a tolerance ε (heyoka's `taylor_order_from_tol`): ceil(−ln ε / 2 + 1),
/// at least 2, at most [`MAX_ORDER`].
pub fn taylor_order(tol: f64) -> usize {
    let p = (-tol.ln() / 2.0 + 1.0).ceil();
    if p.is_finite() {
        (p as usize).clamp(2, MAX_ORDER)
    } else {
        MAX_ORDER
    }
}

/// Orders held by a batch of one-step flights ([`Jets::flow_batch`]).
pub const FLOW_LEN: usize = FLOW_MAX_ORDER + 1;

/// The normalised Taylor coefficients of the six state components, orders 0..L − 1, for N
/// states at once (lanes): `c[i][k][l]` = (d^k y_i/dt^k)/k! of lane l. One recurrence
/// ([`Jets::next_order`]) serves the single jet ([`Jet`], N = 1) and the batches of flights
/// ([`Jets::flow_batch`]): each lane's operations are the single jet's, in the same order, so
/// every lane has the single jet's bits; the lanes are independent chains that the compiler
/// advances side by side (vector instructions, overlapped latencies).
#[derive(Clone)]
pub struct Jets<const N: usize, const L: usize> {
    /// Coefficients per component (x, y, z, vx, vy, vz), per order, per lane.
    pub c: [[[f64; N]; L]; 6],
    /// Highest order filled.
    pub order: usize,
    w: Work<N, L>,
}

/// The jet of one state, up to [`MAX_ORDER`]: the adaptive integrator's and the flights'.
pub type Jet = Jets<1, LEN>;

impl<const N: usize, const L: usize> Default for Jets<N, L> {
    fn default() -> Self {
        Self::new()
    }
}

/// Scratch series of the decomposition (stack only).
#[derive(Clone)]
struct Work<const N: usize, const L: usize> {
    x1: [[f64; N]; L],
    x2: [[f64; N]; L],
    s1: [[f64; N]; L],
    s2: [[f64; N]; L],
    g1: [[f64; N]; L],
    g2: [[f64; N]; L],
    a: [[f64; N]; L],
    /// 1/S₁ and 1/S₂ at order 0 (the power recurrences divide by them at every order).
    inv_s1: [f64; N],
    inv_s2: [f64; N],
}

// Reference forms of the recurrences used (fused) in `Jet::fill`; the tests check them on
// series with known coefficients.

/// Σ_{j=0}^{k} a_j b_{k−j}.
#[cfg(test)]
fn cauchy(a: &[f64; LEN], b: &[f64; LEN], k: usize) -> f64 {
    a[..=k]
        .iter()
        .zip(b[..=k].iter().rev())
        .map(|(u, v)| u * v)
        .sum()
}

/// Σ_{j=0}^{k} a_j a_{k−j}, using the symmetry of the terms.
#[cfg(test)]
fn square(a: &[f64; LEN], k: usize) -> f64 {
    let half = k.div_ceil(2);
    let s: f64 = a[..half]
        .iter()
        .zip(a[k + 1 - half..=k].iter().rev())
        .map(|(u, v)| u * v)
        .sum();
    let mid = if k.is_multiple_of(2) {
        a[k / 2] * a[k / 2]
    } else {
        0.0
    };
    2.0 * s + mid
}

/// Order-k coefficient of w = s^α from w_0..w_{k−1} (k ≥ 1).
#[cfg(test)]
fn power_k(s: &[f64; LEN], w: &[f64; LEN], alpha: f64, k: usize, inv_s0: f64) -> f64 {
    let mut acc = 0.0;
    let kf = k as f64;
    for j in 0..k {
        let jf = j as f64;
        acc += (alpha * (kf - jf) - jf) * s[k - j] * w[j];
    }
    acc * inv_s0 / kf
}

impl<const N: usize, const L: usize> Jets<N, L> {
    /// An empty jet (all zeros), to be filled by [`Jet::fill`] or a flight.
    pub fn new() -> Self {
        let z = [[0.0; N]; L];
        Self {
            c: [z; 6],
            order: 0,
            w: Work {
                x1: z,
                x2: z,
                s1: z,
                s2: z,
                g1: z,
                g2: z,
                a: z,
                inv_s1: [0.0; N],
                inv_s2: [0.0; N],
            },
        }
    }

    /// From the positions and velocities of order k (orders 0..=k known), the accelerations
    /// of order k and so the state's order k + 1, in every lane. `accel` is the order-k
    /// coefficient of an acceleration added to (ẍ, ÿ, z̈), per lane (a constant one enters
    /// order 0 alone). Inlined into each caller, so that the lane loops of a batch are
    /// compiled for its N.
    #[inline(always)]
    fn next_order(&mut self, mu: f64, k: usize, accel: Option<&[[f64; 3]; N]>) {
        let m1 = 1.0 - mu;
        const ALPHA: f64 = -1.5;
        self.order = k + 1;
        let Work {
            x1,
            x2,
            s1,
            s2,
            g1,
            g2,
            a,
            inv_s1,
            inv_s2,
        } = &mut self.w;
        let [cx, cy, cz, cvx, cvy, cvz] = &mut self.c;
        // Positions and velocities at order k are known; the acceleration at order k
        // follows. Independent sums share one loop (parallel accumulation chains).
        let (o1, o2) = if k == 0 { (mu, mu - 1.0) } else { (0.0, 0.0) };
        for l in 0..N {
            x1[k][l] = cx[k][l] + o1;
            x2[k][l] = cx[k][l] + o2;
        }
        // Squares X1², X2², y², z² by symmetry. S2 from X2 itself, not S1 − 2 X1 + 1:
        // near the Moon that shortcut cancels away the digits of S2.
        let (mut q1, mut q2, mut qy, mut qz) = ([0.0; N], [0.0; N], [0.0; N], [0.0; N]);
        for j in 0..k.div_ceil(2) {
            let m = k - j;
            for l in 0..N {
                q1[l] += x1[j][l] * x1[m][l];
                q2[l] += x2[j][l] * x2[m][l];
                qy[l] += cy[j][l] * cy[m][l];
                qz[l] += cz[j][l] * cz[m][l];
            }
        }
        for l in 0..N {
            let (mut r1, mut r2, mut q) = (2.0 * q1[l], 2.0 * q2[l], 2.0 * (qy[l] + qz[l]));
            if k.is_multiple_of(2) {
                let m = k / 2;
                r1 += x1[m][l] * x1[m][l];
                r2 += x2[m][l] * x2[m][l];
                q += cy[m][l] * cy[m][l] + cz[m][l] * cz[m][l];
            }
            s1[k][l] = r1 + q;
            s2[k][l] = r2 + q;
        }
        // G_i = S_i^(−3/2) by the power recurrence.
        if k == 0 {
            for l in 0..N {
                inv_s1[l] = 1.0 / s1[0][l];
                inv_s2[l] = 1.0 / s2[0][l];
                g1[0][l] = inv_s1[l] * inv_s1[l].sqrt();
                g2[0][l] = inv_s2[l] * inv_s2[l].sqrt();
            }
        } else {
            let kf = k as f64;
            let (mut p1, mut p2) = ([0.0; N], [0.0; N]);
            for j in 0..k {
                let wgt = ALPHA * kf - (ALPHA + 1.0) * j as f64;
                for l in 0..N {
                    p1[l] += wgt * s1[k - j][l] * g1[j][l];
                    p2[l] += wgt * s2[k - j][l] * g2[j][l];
                }
            }
            for l in 0..N {
                g1[k][l] = p1[l] * inv_s1[l] / kf;
                g2[k][l] = p2[l] * inv_s2[l] / kf;
            }
        }
        for l in 0..N {
            a[k][l] = m1 * g1[k][l] + mu * g2[k][l];
        }
        // B = (1−μ) G1 X1 + μ G2 X2, A y, A z.
        let (mut b1, mut b2, mut py, mut pz) = ([0.0; N], [0.0; N], [0.0; N], [0.0; N]);
        for j in 0..=k {
            let m = k - j;
            for l in 0..N {
                b1[l] += g1[j][l] * x1[m][l];
                b2[l] += g2[j][l] * x2[m][l];
                py[l] += a[j][l] * cy[m][l];
                pz[l] += a[j][l] * cz[m][l];
            }
        }
        let inv = 1.0 / (k as f64 + 1.0);
        for l in 0..N {
            let mut ax = 2.0 * cvy[k][l] + cx[k][l] - (m1 * b1[l] + mu * b2[l]);
            let mut ay = -2.0 * cvx[k][l] + cy[k][l] - py[l];
            let mut az = -pz[l];
            if let Some(d) = accel {
                ax += d[l][0];
                ay += d[l][1];
                az += d[l][2];
            }
            cx[k + 1][l] = cvx[k][l] * inv;
            cy[k + 1][l] = cvy[k][l] * inv;
            cz[k + 1][l] = cvz[k][l] * inv;
            cvx[k + 1][l] = ax * inv;
            cvy[k + 1][l] = ay * inv;
            cvz[k + 1][l] = az * inv;
        }
    }

    /// Order 0 of lane l: the state `x0` (the jet's order is reset to 0).
    #[inline(always)]
    fn start_lane(&mut self, l: usize, x0: &Vector6<f64>) {
        self.order = 0;
        for (ci, v) in self.c.iter_mut().zip(x0.iter()) {
            ci[0][l] = *v;
        }
    }

    /// ‖coefficients of order k‖∞ of lane l over the six components.
    #[inline(always)]
    fn lane_norm_inf(&self, k: usize, l: usize) -> f64 {
        self.c.iter().fold(0.0f64, |m, ci| m.max(ci[k][l].abs()))
    }

    /// The series of lane l summed at time offset h up to order p (Horner).
    #[inline(always)]
    fn lane_eval(&self, l: usize, p: usize, h: f64) -> Vector6<f64> {
        Vector6::from_fn(|i, _| {
            let ci = &self.c[i];
            ci[..p].iter().rev().fold(ci[p][l], |acc, v| acc * h + v[l])
        })
    }

    /// [`Jet::flow_decaying`] for N states at once, each with its own a₀ and the same c and h:
    /// `out[l]` is the single jet's result for lane l, to the bit (the same order rule per
    /// lane; the batch computes orders until every lane has stopped, and a lane's result uses
    /// only the orders up to its own). `None` where the single jet gives `None`.
    #[inline(always)]
    pub fn flow_batch(
        &mut self,
        sys: &Cr3bp,
        x0: &[Vector6<f64>; N],
        a0: &[Vector3<f64>; N],
        c: f64,
        h: f64,
        out: &mut [Option<Vector6<f64>>; N],
    ) {
        const {
            assert!(
                L > FLOW_MAX_ORDER,
                "a flight needs FLOW_MAX_ORDER + 1 orders"
            )
        };
        let mut floor = [0.0; N];
        for l in 0..N {
            self.start_lane(l, &x0[l]);
            floor[l] = 0.5 * f64::EPSILON * self.lane_norm_inf(0, l).max(1.0);
        }
        let mut ak: [[f64; 3]; N] = std::array::from_fn(|l| [a0[l][0], a0[l][1], a0[l][2]]);
        let mut below = [0u8; N];
        let mut open = [true; N];
        let mut hk = 1.0;
        for k in 0..FLOW_MAX_ORDER {
            // A constant acceleration has no term above order 0 (nothing added there, so the
            // held-disturbance step keeps its bits).
            self.next_order(sys.mu(), k, (k == 0 || c != 0.0).then_some(&ak));
            // ak *= −c/(k+1) as the single jet's Vector3 does it: one factor, three products.
            let f = -c / (k as f64 + 1.0);
            for a in ak.iter_mut() {
                for v in a.iter_mut() {
                    *v *= f;
                }
            }
            hk *= h.abs();
            for l in 0..N {
                if !open[l] {
                    continue;
                }
                let term = self.lane_norm_inf(k + 1, l) * hk;
                let done = if !term.is_finite() {
                    Some(None)
                } else {
                    below[l] = if term <= floor[l] { below[l] + 1 } else { 0 };
                    (below[l] == 2).then(|| {
                        let y = self.lane_eval(l, k + 1, h);
                        y.iter().all(|v| v.is_finite()).then_some(y)
                    })
                };
                if let Some(y) = done {
                    out[l] = y;
                    open[l] = false;
                }
            }
            if !open.contains(&true) {
                return;
            }
        }
        for l in 0..N {
            if open[l] {
                out[l] = None;
            }
        }
    }
}

impl<const L: usize> Jets<1, L> {
    /// The jet of the CR3BP flow through `x0` up to `order` (≤ [`MAX_ORDER`]).
    pub fn compute(sys: &Cr3bp, x0: &Vector6<f64>, order: usize) -> Self {
        let mut jet = Self::new();
        jet.fill(sys, x0, order);
        jet
    }

    /// Recomputes the jet in place for the state `x0` up to `order` (< L; ≤ [`MAX_ORDER`] for
    /// [`Jet`]). Only orders 0..=order are written and read, so nothing needs clearing
    /// between steps.
    pub fn fill(&mut self, sys: &Cr3bp, x0: &Vector6<f64>, order: usize) {
        assert!((1..L).contains(&order), "order out of range");
        self.start_lane(0, x0);
        for k in 0..order {
            self.next_order_one(sys.mu(), k, None);
        }
    }

    /// The single jet's order k + 1 ([`Jets::next_order`] in its one lane).
    #[inline]
    fn next_order_one(&mut self, mu: f64, k: usize, accel: Option<&Vector3<f64>>) {
        let d = accel.map(|a| [[a[0], a[1], a[2]]]);
        self.next_order(mu, k, d.as_ref());
    }

    /// The state at offset h from a state carried as hi + lo (a double-double: `lo` holds the
    /// rounding error of earlier steps), with hi the jet's order-0 coefficients. The increment
    /// Σ_{k≥1} c_k h^k is summed by Horner and added to hi with an error-free sum, and lo is
    /// carried to first order in h (positions move by h·lo_v, velocities by h·J lo with the
    /// CR3BP's Jacobian at hi). Rounding the state to double once per step is what set the
    /// method's accuracy floor (about 1e-11 DU over ten NRHO revolutions, heyoka's too over an
    /// ensemble of starts); carried this way the floor falls to the truncation error.
    /// Returns the new (hi, lo).
    #[inline]
    pub fn eval_compensated(
        &self,
        lo: &Vector6<f64>,
        dlo: &Vector6<f64>,
        h: f64,
    ) -> (Vector6<f64>, Vector6<f64>) {
        let p = self.order;
        let mut hi_new = Vector6::zeros();
        let mut lo_new = Vector6::zeros();
        for i in 0..6 {
            let ci = &self.c[i];
            // Σ_{k=1}^{p} c_k h^k = h (c_1 + h (c_2 + …)).
            let inc = ci[1..p]
                .iter()
                .rev()
                .fold(ci[p][0], |acc, v| acc * h + v[0])
                * h;
            let (s, e) = two_sum(ci[0][0], inc);
            let (a, b) = fast_two_sum(s, e + (lo[i] + h * dlo[i]));
            hi_new[i] = a;
            lo_new[i] = b;
        }
        (hi_new, lo_new)
    }

    /// ‖coefficients of order k‖∞ over the six components.
    pub fn norm_inf(&self, k: usize) -> f64 {
        self.lane_norm_inf(k, 0)
    }

    /// The state at offset `h` from `x0` of the CR3BP with the constant acceleration `accel`
    /// added to (ẍ, ÿ, z̈) (a held disturbance), by one Taylor step of `h` whose order is
    /// chosen here: orders are added until two consecutive terms ‖x_k‖∞ |h|^k fall below
    /// ε/2 · max(1, ‖x0‖∞) (ε the machine epsilon). Over a sample interval the terms fall
    /// geometrically by about |h| ω (ω ≤ 133 per TU at the NRHO's perilune: 3.5e-3 per order
    /// at Δt = 10 s), so the neglected tail is below the rounding of the state itself: the
    /// step is exact to double precision at order 4 … 7, whatever tolerance is asked for.
    /// `None` when the terms have not fallen so far by order [`FLOW_MAX_ORDER`] (a span long
    /// against the convergence radius) or are not finite: the caller takes an adaptive solve.
    pub fn flow_forced(
        &mut self,
        sys: &Cr3bp,
        x0: &Vector6<f64>,
        accel: &Vector3<f64>,
        h: f64,
    ) -> Option<Vector6<f64>> {
        self.flow_decaying(sys, x0, accel, 0.0, h)
    }

    /// [`Jet::flow_forced`] with the added acceleration a₀ e^(−c t) (the filters' DMC
    /// compensation, `dmc::Compensated`; c = 0 is the held disturbance): its order-k
    /// coefficient a₀ (−c)^k / k! enters order k of the accelerations. The same order rule;
    /// `None` likewise.
    pub fn flow_decaying(
        &mut self,
        sys: &Cr3bp,
        x0: &Vector6<f64>,
        a0: &Vector3<f64>,
        c: f64,
        h: f64,
    ) -> Option<Vector6<f64>> {
        let mut out = [None];
        self.flow_batch(sys, &[*x0], &[*a0], c, h, &mut out);
        out[0]
    }

    /// The series summed at time offset h (Horner).
    #[inline]
    pub fn eval(&self, h: f64) -> Vector6<f64> {
        self.lane_eval(0, self.order, h)
    }

    /// Step size of heyoka / Jorba & Zou for tolerance ε (positive; may be infinite when the
    /// top coefficients vanish).
    pub fn step_size(&self, rhofac: f64) -> f64 {
        let p = self.order;
        let num = self.norm_inf(0).max(1.0);
        let rho_pm1 = (num / self.norm_inf(p - 1)).powf(1.0 / (p - 1) as f64);
        let rho_p = (num / self.norm_inf(p)).powf(1.0 / p as f64);
        rho_pm1.min(rho_p) * rhofac
    }
}

/// s + e = a + b exactly (Knuth's TwoSum).
#[inline]
fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let bb = s - a;
    (s, (a - (s - bb)) + (b - bb))
}

/// s + e = a + b exactly when |a| ≥ |b| or a = 0 (Dekker's Fast2Sum).
#[inline]
fn fast_two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    (s, b - (s - a))
}

/// The first-order rate of change of a small state offset δ (the carried rounding error):
/// J(x) δ, the CR3BP's linearised flow at x.
#[inline]
fn carried_rate(sys: &Cr3bp, x: &Vector6<f64>, lo: &Vector6<f64>) -> Vector6<f64> {
    if lo.iter().all(|&v| v == 0.0) {
        return Vector6::zeros();
    }
    // J = [[0, I], [H, 2Ω]]: positions move with lo_v, velocities with H lo_r plus Coriolis.
    let hr = sys.potential_hessian(x) * lo.fixed_rows::<3>(0);
    Vector6::new(
        lo[3],
        lo[4],
        lo[5],
        hr[0] + 2.0 * lo[4],
        hr[1] - 2.0 * lo[3],
        hr[2],
    )
}

/// e^(−2) · exp(−0.7/(p − 1)), the safety factor on the convergence radius.
pub fn rho_factor(order: usize) -> f64 {
    (-2.0 - 0.7 / (order as f64 - 1.0)).exp()
}

/// The single tolerance of the Taylor method: min(rtol, atol).
pub fn taylor_tolerance(tol: &Tolerances) -> f64 {
    tol.rtol.min(tol.atol)
}

/// Integrates the CR3BP from (t0, x0) to tf with the adaptive Taylor method at tolerance
/// ε = min(rtol, atol) (ε ≥ machine epsilon). `t_eval` gives the output times (served by the
/// step polynomial); `None` returns every step. `max_step` and `max_steps` act as for DOP853.
/// `nfev` counts Taylor orders computed (steps × order).
pub fn solve_taylor(
    sys: &Cr3bp,
    t0: f64,
    x0: Vector6<f64>,
    tf: f64,
    tol: &Tolerances,
    t_eval: Option<&[f64]>,
) -> Result<Solution<6>> {
    ensure(tol.rtol.is_finite() && tol.atol.is_finite(), || {
        format!(
            "rtol and atol must be finite, got {} and {}",
            tol.rtol, tol.atol
        )
    })?;
    let eps = taylor_tolerance(tol);
    ensure(
        eps.is_finite() && (f64::EPSILON..1.0).contains(&eps),
        || {
            format!(
            "the Taylor tolerance min(rtol, atol) must lie in [machine epsilon ({:e}), 1), got {eps}",
            f64::EPSILON
        )
        },
    )?;
    ensure(!tol.max_step.is_nan() && tol.max_step > 0.0, || {
        format!("max_step must be positive, got {}", tol.max_step)
    })?;
    ensure(tol.max_steps > 0, || {
        "max_steps must be positive".to_string()
    })?;
    check_times(t0, tf, t_eval)?;
    check_output_size::<6>(t0, tf, t_eval, tol.max_step, "max_step")?;
    ensure(x0.iter().all(|v| v.is_finite()), || {
        "initial state must be finite".to_string()
    })?;

    let order = taylor_order(eps);
    let rhofac = rho_factor(order);
    let direction = (tf - t0).signum();
    let mut sol = Solution::new(0);
    let mut next_eval = 0usize;
    match t_eval {
        None => {
            sol.t.push(t0);
            sol.y.push(x0);
        }
        Some(te) => {
            while next_eval < te.len() && te[next_eval] == t0 {
                sol.t.push(t0);
                sol.y.push(x0);
                next_eval += 1;
            }
        }
    }
    let mut t = t0;
    let mut x = x0;
    // The rounding error of the state carried between steps (see `Jet::eval_compensated`).
    let mut lo = Vector6::<f64>::zeros();
    let mut jet = Jet::new();
    loop {
        crate::cancel::check()?;
        if sol.n_steps >= tol.max_steps {
            sol.status = Status::Failed(format!(
                "too many steps ({}) before t = {tf}",
                tol.max_steps
            ));
            return Ok(sol);
        }
        jet.fill(sys, &x, order);
        sol.nfev += order;
        let h_free = jet.step_size(rhofac);
        if h_free.is_nan() || h_free <= 0.0 {
            sol.status =
                Status::Failed(format!("the Taylor coefficients are not finite at t = {t}"));
            return Ok(sol);
        }
        let remaining = (tf - t).abs();
        let h_abs = h_free.min(tol.max_step);
        let last = h_abs >= remaining;
        let t_new = if last { tf } else { t + direction * h_abs };
        let h = t_new - t;
        if h == 0.0 {
            sol.status = Status::Failed(format!(
                "Required step size is less than spacing between numbers (t = {t})."
            ));
            return Ok(sol);
        }
        let dlo = carried_rate(sys, &x, &lo);
        let (x_new, lo_new) = jet.eval_compensated(&lo, &dlo, h);
        if !x_new.iter().all(|v| v.is_finite()) {
            sol.status = Status::Failed(format!("state became non-finite at t = {t_new}"));
            return Ok(sol);
        }
        sol.n_steps += 1;
        match t_eval {
            None => {
                ensure_room::<6>(sol.t.len(), t_new)?;
                sol.t.push(t_new);
                sol.y.push(x_new);
            }
            Some(te) => {
                while next_eval < te.len() && (te[next_eval] - t_new) * direction <= 0.0 {
                    let ts = te[next_eval];
                    sol.t.push(ts);
                    sol.y.push(if ts == t_new {
                        x_new
                    } else {
                        jet.eval_compensated(&lo, &dlo, ts - t).0
                    });
                    next_eval += 1;
                }
            }
        }
        t = t_new;
        x = x_new;
        lo = lo_new;
        if last {
            sol.status = Status::Finished;
            return Ok(sol);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integration::solve_dop853;

    fn paper() -> (Cr3bp, Vector6<f64>) {
        (
            Cr3bp::new(0.01215).unwrap(),
            Vector6::new(1.02950089, 0.0, -0.18680810, 0.0, -0.11898000, 0.0),
        )
    }

    #[test]
    fn order_rule_matches_heyoka() {
        // heyoka: order 20 at machine epsilon, 16 at 1e-13, 13 at 1e-10.
        assert_eq!(taylor_order(f64::EPSILON), 20);
        assert_eq!(taylor_order(1e-13), 16);
        assert_eq!(taylor_order(1e-10), 13);
        assert_eq!(taylor_order(0.9), 2);
    }

    #[test]
    fn power_and_products_on_known_series() {
        // s(t) = 1 + t: s^(−3/2) has coefficients binom(−3/2, k).
        let mut s = [0.0; LEN];
        s[0] = 1.0;
        s[1] = 1.0;
        let mut w = [0.0; LEN];
        w[0] = 1.0;
        let mut expect = 1.0;
        for k in 1..10 {
            w[k] = power_k(&s, &w, -1.5, k, 1.0);
            expect *= (-1.5 - (k as f64 - 1.0)) / k as f64;
            assert!(
                (w[k] - expect).abs() < 1e-14 * expect.abs().max(1.0),
                "k = {k}"
            );
        }
        // (1 + t)² = 1 + 2t + t².
        assert_eq!(square(&s, 0), 1.0);
        assert_eq!(square(&s, 1), 2.0);
        assert_eq!(square(&s, 2), 1.0);
        assert_eq!(square(&s, 3), 0.0);
        assert_eq!(cauchy(&s, &s, 2), 1.0);
    }

    #[test]
    fn low_orders_are_the_vector_field_and_its_derivative() {
        let (sys, x) = paper();
        let jet = Jet::compute(&sys, &x, 4);
        let f = sys.eom(&x);
        for i in 0..6 {
            assert!(
                (jet.c[i][1][0] - f[i]).abs() < 1e-14,
                "order 1, component {i}"
            );
        }
        // Order 2: f'(x) f / 2 from the analytic Jacobian.
        let j = sys.jacobian(&x);
        let f2 = j * f / 2.0;
        for i in 0..6 {
            assert!(
                (jet.c[i][2][0] - f2[i]).abs() < 1e-13,
                "order 2, component {i}"
            );
        }
        // Order 3 against finite differences of the order-2 coefficient along the flow:
        // 3 c_3 = d/dt c_2 = J2(x) f with J2 the derivative of c_2 in x.
        let d = 1e-6;
        let mut dc2 = Vector6::<f64>::zeros();
        for (i, fi) in f.iter().enumerate() {
            let mut xp = x;
            let mut xm = x;
            xp[i] += d;
            xm[i] -= d;
            let jp = Jet::compute(&sys, &xp, 2);
            let jm = Jet::compute(&sys, &xm, 2);
            for r in 0..6 {
                dc2[r] += (jp.c[r][2][0] - jm.c[r][2][0]) / (2.0 * d) * fi;
            }
        }
        for r in 0..6 {
            assert!(
                (3.0 * jet.c[r][3][0] - dc2[r]).abs() < 1e-7,
                "order 3, component {r}: {} vs {}",
                3.0 * jet.c[r][3][0],
                dc2[r]
            );
        }
    }

    #[test]
    fn series_reproduces_a_tight_dop853_step() {
        let (sys, x) = paper();
        let jet = Jet::compute(&sys, &x, 30);
        let h = 0.02;
        let tol = Tolerances {
            rtol: 3e-14,
            atol: 1e-14,
            ..Default::default()
        };
        let r = solve_dop853(&sys, 0.0, x, h, &tol, Some(&[h]), &[], &sys).unwrap();
        let diff = (jet.eval(h) - r.y[0]).amax();
        assert!(diff < 1e-12, "{diff}");
    }

    /// The CR3BP with a constant acceleration, for DOP853 (the simulation's `Forced`).
    struct Held<'a>(&'a Cr3bp, Vector3<f64>);
    impl crate::ode::OdeSystem<6> for Held<'_> {
        fn rhs(&self, _t: f64, y: &Vector6<f64>) -> Vector6<f64> {
            let mut f = self.0.eom(y);
            for i in 0..3 {
                f[i + 3] += self.1[i];
            }
            f
        }
    }

    /// The CR3BP with a₀ e^(−c t) added, for DOP853 (the DMC filters' `dmc::Compensated`).
    struct Decaying<'a>(&'a Cr3bp, Vector3<f64>, f64);
    impl crate::ode::OdeSystem<6> for Decaying<'_> {
        fn rhs(&self, t: f64, y: &Vector6<f64>) -> Vector6<f64> {
            let mut f = self.0.eom(y);
            let a = self.1 * (-self.2 * t).exp();
            for i in 0..3 {
                f[i + 3] += a[i];
            }
            f
        }
    }

    /// The decaying acceleration of the DMC filters over one 10-s interval, every 0.02 TU of a
    /// revolution, against DOP853 at rtol = 3e-14: within 4 ε as the held one, for the DMC
    /// default τ = 2 TU and a decay so fast (c = 1e4 per TU, c Δt = 0.27) that the order-k
    /// terms matter; the difference from a held a₀ (c = 0) is far above that bound, so the
    /// terms above order 0 are seen. c = 0 is `flow_forced` to the bit.
    #[test]
    fn one_interval_with_a_decaying_acceleration_is_exact_to_rounding() {
        let (sys, x0) = paper();
        let dt = 10.0 / 375_699.0;
        let tight = Tolerances {
            rtol: 3e-14,
            atol: 1e-16,
            ..Default::default()
        };
        let mut jet = Jet::new();
        let mut x = x0;
        let a = Vector3::new(0.3, -0.2, 0.25);
        for _ in 0..80 {
            for c in [0.5, 1e4] {
                let y = jet.flow_decaying(&sys, &x, &a, c, dt).unwrap();
                let ode = Decaying(&sys, a, c);
                let r = solve_dop853(&ode, 0.0, x, dt, &tight, Some(&[dt]), &[], &sys).unwrap();
                let diff = (y - r.y[0]).amax();
                assert!(diff <= 4.0 * f64::EPSILON, "{diff:e} at {x:?}, c = {c}");
                let held = jet.flow_forced(&sys, &x, &a, dt).unwrap();
                assert!((held - y).amax() > 1e3 * f64::EPSILON * c.min(1.0));
            }
            let held = jet.flow_forced(&sys, &x, &a, dt).unwrap();
            let zero_rate = jet.flow_decaying(&sys, &x, &a, 0.0, dt).unwrap();
            assert_eq!(held, zero_rate);
            x = solve_dop853(&sys, 0.0, x, 0.02, &tight, Some(&[0.02]), &[], &sys)
                .unwrap()
                .y[0];
        }
    }

    /// One sample interval (10 s) with a held disturbance, every 0.02 TU along a revolution
    /// (perilune included), against DOP853 at rtol = 3e-14 (whose one-interval error is below
    /// 1e-16): the same state to a few roundings, at order 4 … 8. A disturbance of 1 DU/TU²
    /// (a hundred times the paper's) is followed as closely; a span of 0.5 TU is refused.
    #[test]
    fn one_interval_with_a_held_disturbance_is_exact_to_rounding() {
        let (sys, x0) = paper();
        let dt = 10.0 / 375_699.0;
        let tight = Tolerances {
            rtol: 3e-14,
            atol: 1e-16,
            ..Default::default()
        };
        let mut jet = Jet::new();
        let mut x = x0;
        let (mut lo, mut hi) = (usize::MAX, 0);
        for _ in 0..80 {
            for a in [
                Vector3::new(0.01, -0.004, 0.007),
                Vector3::new(1.0, 0.0, -1.0),
            ] {
                let y = jet.flow_forced(&sys, &x, &a, dt).unwrap();
                (lo, hi) = (lo.min(jet.order), hi.max(jet.order));
                let held = Held(&sys, a);
                let r = solve_dop853(&held, 0.0, x, dt, &tight, Some(&[dt]), &[], &sys).unwrap();
                let diff = (y - r.y[0]).amax();
                assert!(diff <= 4.0 * f64::EPSILON, "{diff:e} at {x:?}");
            }
            x = solve_dop853(&sys, 0.0, x, 0.02, &tight, Some(&[0.02]), &[], &sys)
                .unwrap()
                .y[0];
        }
        assert!(lo >= 3 && hi <= 8, "orders {lo} … {hi}");
        assert!(jet.flow_forced(&sys, &x0, &Vector3::zeros(), 0.5).is_none());
        let bad = Vector6::repeat(f64::NAN);
        assert!(jet.flow_forced(&sys, &bad, &Vector3::zeros(), dt).is_none());
    }

    #[test]
    fn one_period_agrees_with_dop853_and_conserves_jacobi() {
        let (sys, x) = paper();
        let tf = 1.60997;
        let tol = Tolerances {
            rtol: 3e-14,
            atol: 1e-14,
            ..Default::default()
        };
        let r = solve_dop853(&sys, 0.0, x, tf, &tol, Some(&[tf]), &[], &sys).unwrap();
        let s = solve_taylor(&sys, 0.0, x, tf, &tol, None).unwrap();
        assert_eq!(s.status, Status::Finished);
        assert_eq!(*s.t.last().unwrap(), tf);
        let diff = (s.y.last().unwrap() - r.y[0]).amax();
        assert!(diff < 1e-10, "{diff}");
        let c0 = sys.jacobi(&x);
        let drift =
            s.y.iter()
                .map(|y| (sys.jacobi(y) - c0).abs())
                .fold(0.0, f64::max);
        assert!(drift < 1e-12, "{drift}");
        // Backwards returns to the start.
        let b = solve_taylor(&sys, tf, *s.y.last().unwrap(), 0.0, &tol, Some(&[0.0])).unwrap();
        assert!((b.y[0] - x).amax() < 1e-10);
    }

    #[test]
    fn step_counts_equal_heyokas() {
        // heyoka 6 (taylor_adaptive, same CR3BP) takes 650, 661 and 669 steps over ten
        // revolutions of the paper's NRHO at tol 1e-10, 1e-13 and 1e-15.
        let (sys, x) = paper();
        for (eps, steps) in [(1e-10, 650), (1e-13, 661), (1e-15, 669)] {
            let tol = Tolerances {
                rtol: eps,
                atol: eps,
                ..Default::default()
            };
            let s = solve_taylor(&sys, 0.0, x, 16.0997, &tol, Some(&[16.0997])).unwrap();
            assert_eq!(s.n_steps, steps, "tol {eps}");
            assert_eq!(s.nfev, steps * taylor_order(eps));
        }
    }

    #[test]
    fn bad_tolerance_is_an_error() {
        let (sys, x) = paper();
        for (rtol, atol) in [(1e-17, 1e-12), (1e-12, 0.0), (f64::NAN, 1e-12), (2.0, 2.0)] {
            let tol = Tolerances {
                rtol,
                atol,
                ..Default::default()
            };
            assert!(solve_taylor(&sys, 0.0, x, 1.0, &tol, None).is_err());
        }
        let tol = Tolerances::default();
        assert!(solve_taylor(&sys, 0.0, x, 0.0, &tol, None).is_err());
    }
}
