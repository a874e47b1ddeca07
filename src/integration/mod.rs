//! Integrators for the CR3BP and its variational equations.
//!
//! - [`solve_dop853`]: adaptive DOP853 with rtol/atol control, dense output at requested times
//!   and event location (the workhorse; scipy's `solve_ivp(method="DOP853")` semantics).
//! - [`solve_taylor`]: adaptive Taylor series of heyoka's order and step rule (CR3BP only), whose
//!   step polynomials are the dense output.
//! - [`solve_rk4`]: classical fixed-step RK4 (a reference of known order 4).
//! - [`propagate_batch`]: many initial states in parallel with rayon; each run is independent,
//!   so results are bit-identical whatever the number of threads.
//!
//! Any [`OdeSystem`] of fixed dimension N works: the 6-state CR3BP and the 42-state CR3BP with
//! its state transition matrix (paper eq. `normalized_dynamics` and its linearization).

mod dop853;
mod dop853_coefficients;
pub mod events;
mod interval;
pub mod taylor;

use nalgebra::SVector;
use rayon::prelude::*;

use crate::dynamics::Cr3bp;
use crate::error::{ensure, CoreError, Result};
use crate::limits::{ensure_output_fits, max_stored_items};
pub use events::{Event, EventKind};
pub use interval::{flow_dop853, flow_taylor, flow_taylor_each, LANES, MIN_BATCH};
pub use taylor::solve_taylor;

pub use crate::ode::OdeSystem;

/// An integration method by name (`cislunar_nav.propagate`'s ``method``).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// [`solve_dop853`]: adaptive 8(5,3) pair with dense output and events.
    Dop853,
    /// [`solve_rk4`]: classical Runge–Kutta with a fixed step.
    Rk4,
    /// [`solve_taylor`]: adaptive Taylor series.
    Taylor,
}

impl crate::options::Choice for Method {
    const CHOICES: &'static [(&'static str, Self)] = &[
        ("DOP853", Method::Dop853),
        ("RK4", Method::Rk4),
        ("taylor", Method::Taylor),
    ];
    const IGNORE_CASE: bool = true;
}

/// Step-control settings of the adaptive integrator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerances {
    /// Relative tolerance on each component.
    pub rtol: f64,
    /// Absolute tolerance on each component.
    pub atol: f64,
    /// Largest step allowed (may be infinite).
    pub max_step: f64,
    /// Give up after this many accepted and rejected steps.
    pub max_steps: usize,
}

impl Default for Tolerances {
    fn default() -> Self {
        Self {
            rtol: 1e-12,
            atol: 1e-12,
            max_step: f64::INFINITY,
            max_steps: 10_000_000,
        }
    }
}

impl Tolerances {
    /// Checks the settings. rtol below 100 ε cannot be met in double precision.
    pub fn validate(&self) -> Result<()> {
        let min_rtol = 100.0 * f64::EPSILON;
        ensure(self.rtol.is_finite() && self.rtol >= min_rtol, || {
            format!(
                "rtol must be finite and at least 100 machine epsilon ({min_rtol:e}), got {}",
                self.rtol
            )
        })?;
        ensure(self.atol.is_finite() && self.atol > 0.0, || {
            format!("atol must be positive and finite, got {}", self.atol)
        })?;
        ensure(!self.max_step.is_nan() && self.max_step > 0.0, || {
            format!("max_step must be positive, got {}", self.max_step)
        })?;
        ensure(self.max_steps > 0, || {
            "max_steps must be positive".to_string()
        })
    }
}

/// How an integration ended (scipy's `status`: 0, 1, −1).
#[derive(Debug, Clone, PartialEq)]
pub enum Status {
    /// Reached the end of the time span.
    Finished,
    /// Stopped by a terminal event.
    TerminalEvent,
    /// The step control failed; the message says why. Output up to the failure is kept.
    Failed(String),
}

impl Status {
    /// scipy's numeric status code.
    pub fn code(&self) -> i32 {
        match self {
            Status::Finished => 0,
            Status::TerminalEvent => 1,
            Status::Failed(_) => -1,
        }
    }

    /// scipy-like message.
    pub fn message(&self) -> String {
        match self {
            Status::Finished => {
                "The solver successfully reached the end of the integration interval.".into()
            }
            Status::TerminalEvent => "A termination event occurred.".into(),
            Status::Failed(m) => m.clone(),
        }
    }
}

/// The output of one integration.
#[derive(Debug, Clone)]
pub struct Solution<const N: usize> {
    /// Output times: every accepted step, or the requested times.
    pub t: Vec<f64>,
    /// States at the output times.
    pub y: Vec<SVector<f64, N>>,
    /// For each event, the times at which it occurred.
    pub t_events: Vec<Vec<f64>>,
    /// For each event, the states at those times.
    pub y_events: Vec<Vec<SVector<f64, N>>>,
    /// Evaluations of the vector field.
    pub nfev: usize,
    /// Accepted steps.
    pub n_steps: usize,
    /// How the integration ended.
    pub status: Status,
}

impl<const N: usize> Solution<N> {
    fn new(n_events: usize) -> Self {
        Self {
            t: Vec::new(),
            y: Vec::new(),
            t_events: vec![Vec::new(); n_events],
            y_events: vec![Vec::new(); n_events],
            nfev: 0,
            n_steps: 0,
            status: Status::Finished,
        }
    }

    /// The solution of an integration that had to reach the end of its span: a terminal
    /// event or a failed step is an `IntegrationFailed` error at the last output time (`t0`
    /// when there is none).
    pub fn finished(self, t0: f64) -> Result<Self> {
        if self.status == Status::Finished {
            return Ok(self);
        }
        Err(CoreError::IntegrationFailed {
            t: self.t.last().copied().unwrap_or(t0),
            reason: self.status.message(),
        })
    }

    /// The last state of an integration that had to reach the end of its span
    /// ([`Self::finished`]).
    pub fn final_state(self, t0: f64) -> Result<SVector<f64, N>> {
        let s = self.finished(t0)?;
        Ok(s.y[s.y.len() - 1])
    }
}

/// Checks a time span and optional output times (inside the span, monotone in the direction of
/// integration).
pub fn check_times(t0: f64, tf: f64, t_eval: Option<&[f64]>) -> Result<()> {
    ensure(t0.is_finite() && tf.is_finite(), || {
        format!("t_span must be finite, got ({t0}, {tf})")
    })?;
    ensure(t0 != tf, || {
        format!("t_span must have nonzero length, got ({t0}, {tf})")
    })?;
    if let Some(te) = t_eval {
        let dir = (tf - t0).signum();
        let (lo, hi) = if dir > 0.0 { (t0, tf) } else { (tf, t0) };
        for (i, &t) in te.iter().enumerate() {
            ensure(t.is_finite() && t >= lo && t <= hi, || {
                format!("t_eval[{i}] = {t} lies outside t_span ({t0}, {tf})")
            })?;
            if i > 0 {
                ensure((t - te[i - 1]) * dir > 0.0, || {
                    "t_eval must be strictly monotone in the direction of integration".to_string()
                })?;
            }
        }
    }
    Ok(())
}

/// Bytes one stored output step of an N-component integration takes until the caller has it:
/// its time and state in the core, and as much again in the caller's copy (the NumPy arrays
/// of the Python binding). 112 bytes for the state, 688 with the STM (N = 42).
pub const fn stored_step_bytes(n: usize) -> usize {
    2 * 8 * (1 + n)
}

/// Refuses up front an output above the cap of [`crate::limits`]: the times of `t_eval`, or,
/// when every step is stored, the steps that a step of at most `step` (the argument `name`:
/// RK4's `step`, the adaptive methods' `max_step`) needs across the span.
pub fn check_output_size<const N: usize>(
    t0: f64,
    tf: f64,
    t_eval: Option<&[f64]>,
    step: f64,
    name: &str,
) -> Result<()> {
    let bytes = stored_step_bytes(N);
    match t_eval {
        Some(te) => ensure_output_fits(
            te.len() as f64,
            bytes,
            &format!("`t_eval` of {} times ({N} components each)", te.len()),
            "pass fewer output times in `t_eval`",
        ),
        None => {
            let span = (tf - t0).abs();
            ensure_output_fits(
                span / step + 1.0,
                bytes,
                &format!(
                    "every step at `{name}` = {step:e} over a span of {span} \
                     ({N} components each)"
                ),
                &format!("increase `{name}`, or pass `t_eval` to store only those times"),
            )
        }
    }
}

/// While every step is stored (no `t_eval`): refuses the next one when it would pass the cap
/// (an adaptive method's step count is known only as it goes).
fn ensure_room<const N: usize>(stored: usize, t: f64) -> Result<()> {
    if stored < max_stored_items(stored_step_bytes(N)) {
        return Ok(());
    }
    ensure_output_fits(
        (stored + 1) as f64,
        stored_step_bytes(N),
        &format!("every step so far ({N} components each, at t = {t})"),
        "pass `t_eval` to store only those times, or increase `max_step`, `rtol` or `atol`",
    )
}

fn all_finite<const N: usize>(y: &SVector<f64, N>) -> bool {
    y.iter().all(|v| v.is_finite())
}

/// Integrates y' = f(t, y) from (t0, y0) to tf with DOP853.
///
/// `t_eval`: output times (dense output); `None` gives every accepted step. `events` are
/// evaluated on the first six components of y with the geometry of `geometry`.
#[allow(clippy::too_many_arguments)]
pub fn solve_dop853<S: OdeSystem<N>, const N: usize>(
    sys: &S,
    t0: f64,
    y0: SVector<f64, N>,
    tf: f64,
    tol: &Tolerances,
    t_eval: Option<&[f64]>,
    events: &[Event],
    geometry: &Cr3bp,
) -> Result<Solution<N>> {
    assert!(
        N >= 6 || events.is_empty(),
        "events need the 6-state in the first components"
    );
    tol.validate()?;
    check_times(t0, tf, t_eval)?;
    check_output_size::<N>(t0, tf, t_eval, tol.max_step, "max_step")?;
    ensure(all_finite(&y0), || {
        "initial state must be finite".to_string()
    })?;

    let direction = (tf - t0).signum();
    let mut sol = Solution::new(events.len());
    let mut stages = dop853::Stages::<N>::new();
    let mut t = t0;
    let mut y = y0;
    let mut f = sys.rhs(t, &y);
    sol.nfev += 1;
    ensure(all_finite(&f), || {
        "the vector field is not finite at the initial state".to_string()
    })?;
    let mut h_abs = dop853::initial_step(
        sys,
        t0,
        &y0,
        &f,
        (tf - t0).abs(),
        direction,
        tol.max_step,
        tol.rtol,
        tol.atol,
    );
    sol.nfev += 1;

    // Output bookkeeping.
    let mut next_eval = 0usize;
    match t_eval {
        None => {
            sol.t.push(t0);
            sol.y.push(y0);
        }
        Some(te) => {
            while next_eval < te.len() && te[next_eval] == t0 {
                sol.t.push(t0);
                sol.y.push(y0);
                next_eval += 1;
            }
        }
    }
    let mut g_old: Vec<f64> = events
        .iter()
        .map(|e| e.g(geometry, &y.as_slice()[..6]))
        .collect();
    let mut counts = vec![0u32; events.len()];
    let mut attempts = 0usize;

    loop {
        crate::cancel::check()?;
        // One accepted step.
        let min_step =
            10.0 * ((t + direction * f64::EPSILON * t.abs().max(f64::MIN_POSITIVE)) - t).abs();
        let min_step = min_step.max(10.0 * f64::MIN_POSITIVE);
        let mut h_abs_try = h_abs.min(tol.max_step);
        let mut rejected = false;
        let (t_new, y_new, h) = loop {
            attempts += 1;
            if attempts > tol.max_steps {
                sol.status = Status::Failed(format!(
                    "too many steps ({}) before t = {tf}",
                    tol.max_steps
                ));
                return Ok(sol);
            }
            if h_abs_try < min_step {
                sol.status = Status::Failed(format!(
                    "Required step size is less than spacing between numbers (t = {t})."
                ));
                return Ok(sol);
            }
            let mut h = h_abs_try * direction;
            let mut t_new = t + h;
            if direction * (t_new - tf) > 0.0 {
                t_new = tf;
            }
            h = t_new - t;
            let h_used = h.abs();
            let y_new = stages.step(sys, t, &y, &f, h);
            sol.nfev += 11 + 1;
            let scale = y.zip_map(&y_new, |a, b| tol.atol + a.abs().max(b.abs()) * tol.rtol);
            let err = stages.error_norm(h, &scale);
            if err.is_finite() && err < 1.0 && all_finite(&y_new) {
                let mut factor = if err == 0.0 {
                    dop853::MAX_FACTOR
                } else {
                    dop853::MAX_FACTOR.min(dop853::SAFETY * err.powf(dop853::ERROR_EXPONENT))
                };
                if rejected {
                    factor = factor.min(1.0);
                }
                h_abs = h_used * factor;
                break (t_new, y_new, h);
            }
            let factor = if err.is_finite() {
                dop853::MIN_FACTOR.max(dop853::SAFETY * err.powf(dop853::ERROR_EXPONENT))
            } else {
                dop853::MIN_FACTOR
            };
            h_abs_try = h_used * factor;
            rejected = true;
        };
        sol.n_steps += 1;
        let f_new = stages.k[dop853_coefficients::N_STAGES];

        // Events on this step.
        let mut dense: Option<dop853::DenseStep<N>> = None;
        let mut stop_at: Option<f64> = None;
        if !events.is_empty() {
            let g_new: Vec<f64> = events
                .iter()
                .map(|e| e.g(geometry, &y_new.as_slice()[..6]))
                .collect();
            let mut found: Vec<(f64, usize)> = Vec::new();
            for (i, ev) in events.iter().enumerate() {
                if ev.triggered(g_old[i], g_new[i]) {
                    let d = *dense.get_or_insert_with(|| {
                        sol.nfev += 3;
                        stages.dense(sys, t, &y, &y_new, h)
                    });
                    let root = events::brent(
                        |s| ev.g(geometry, &d.eval(s).as_slice()[..6]),
                        t,
                        t_new,
                        g_old[i],
                        g_new[i],
                    );
                    found.push((root, i));
                }
            }
            // Record in time order; a terminal event cuts off the later ones.
            found.sort_by(|a, b| {
                ((a.0 - b.0) * direction)
                    .partial_cmp(&0.0)
                    .unwrap_or(std::cmp::Ordering::Equal)
            });
            let d = dense;
            for (root, i) in found {
                let yr = if root == t_new {
                    y_new
                } else {
                    d.as_ref().map_or(y_new, |d| d.eval(root))
                };
                sol.t_events[i].push(root);
                sol.y_events[i].push(yr);
                counts[i] += 1;
                if events[i].terminal > 0 && counts[i] >= events[i].terminal {
                    stop_at = Some(root);
                    break;
                }
            }
            g_old = g_new;
        }

        // Output on this step.
        let t_end = stop_at.unwrap_or(t_new);
        match t_eval {
            None => {
                ensure_room::<N>(sol.t.len(), t_end)?;
                sol.t.push(t_end);
                sol.y.push(match stop_at {
                    Some(ts) => dense.as_ref().map_or(y_new, |d| d.eval(ts)),
                    None => y_new,
                });
            }
            Some(te) => {
                while next_eval < te.len() && (te[next_eval] - t_end) * direction <= 0.0 {
                    let ts = te[next_eval];
                    let ys = if ts == t_new {
                        y_new
                    } else {
                        let d = *dense.get_or_insert_with(|| {
                            sol.nfev += 3;
                            stages.dense(sys, t, &y, &y_new, h)
                        });
                        d.eval(ts)
                    };
                    sol.t.push(ts);
                    sol.y.push(ys);
                    next_eval += 1;
                }
            }
        }
        if stop_at.is_some() {
            sol.status = Status::TerminalEvent;
            return Ok(sol);
        }
        t = t_new;
        y = y_new;
        f = f_new;
        if (t - tf) * direction >= 0.0 {
            sol.status = Status::Finished;
            return Ok(sol);
        }
    }
}

/// Classical RK4 with steps of at most `step`: each interval between consecutive output times
/// (or the whole span when `t_eval` is `None`) is cut into equal steps, so outputs fall on step
/// ends and need no interpolation.
pub fn solve_rk4<S: OdeSystem<N>, const N: usize>(
    sys: &S,
    t0: f64,
    y0: SVector<f64, N>,
    tf: f64,
    step: f64,
    t_eval: Option<&[f64]>,
) -> Result<Solution<N>> {
    check_times(t0, tf, t_eval)?;
    ensure(step.is_finite() && step > 0.0, || {
        format!("RK4 needs a positive finite step, got {step}")
    })?;
    ensure(all_finite(&y0), || {
        "initial state must be finite".to_string()
    })?;
    let mut sol = Solution::new(0);
    let span = (tf - t0).abs();
    ensure(span / step <= 1e9, || {
        format!("RK4 step {step} is too small for a span of {span}")
    })?;
    check_output_size::<N>(t0, tf, t_eval, step, "step")?;
    let mut nodes: Vec<f64> = match t_eval {
        None => vec![t0, tf],
        Some(te) => {
            let mut v = vec![t0];
            v.extend(te.iter().copied().filter(|&t| t != t0));
            v
        }
    };
    nodes.dedup();
    let keep_all = t_eval.is_none();
    let starts_at_t0 = t_eval.is_some_and(|te| te.first() == Some(&t0));
    if keep_all || starts_at_t0 {
        sol.t.push(t0);
        sol.y.push(y0);
    }
    let mut y = y0;
    for w in nodes.windows(2) {
        let (a, b) = (w[0], w[1]);
        let n = ((b - a).abs() / step).ceil().max(1.0) as usize;
        let h = (b - a) / n as f64;
        for i in 0..n {
            crate::cancel::check()?;
            let t = a + h * i as f64;
            let k1 = sys.rhs(t, &y);
            let k2 = sys.rhs(t + 0.5 * h, &(y + k1 * (0.5 * h)));
            let k3 = sys.rhs(t + 0.5 * h, &(y + k2 * (0.5 * h)));
            let k4 = sys.rhs(t + h, &(y + k3 * h));
            y += (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0);
            sol.nfev += 4;
            sol.n_steps += 1;
            if !all_finite(&y) {
                sol.status = Status::Failed(format!("state became non-finite at t = {}", t + h));
                return Ok(sol);
            }
            if keep_all {
                sol.t.push(if i + 1 == n { b } else { t + h });
                sol.y.push(y);
            }
        }
        if !keep_all {
            sol.t.push(b);
            sol.y.push(y);
        }
    }
    Ok(sol)
}

/// Propagates many initial states to `t_final` with DOP853, in parallel. Each run is a
/// separate, deterministic integration: the result does not depend on the thread count.
/// `n_threads = None` uses rayon's global pool.
pub fn propagate_batch<S: OdeSystem<N>, const N: usize>(
    sys: &S,
    y0s: &[SVector<f64, N>],
    t0: f64,
    t_final: f64,
    tol: &Tolerances,
    n_threads: Option<usize>,
    geometry: &Cr3bp,
) -> Result<Vec<SVector<f64, N>>> {
    tol.validate()?;
    check_times(t0, t_final, None)?;
    let run = |y0: &SVector<f64, N>| -> Result<SVector<f64, N>> {
        solve_dop853(sys, t0, *y0, t_final, tol, Some(&[t_final]), &[], geometry)?.final_state(t0)
    };
    let work = || y0s.par_iter().map(run).collect::<Result<Vec<_>>>();
    crate::parallel::with_threads(n_threads, work)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector1;

    /// y' = y², y(0) = 1 blows up at t = 1: the step size must collapse into a reported failure.
    struct BlowUp;
    impl OdeSystem<1> for BlowUp {
        fn rhs(&self, _t: f64, y: &SVector<f64, 1>) -> SVector<f64, 1> {
            Vector1::new(y[0] * y[0])
        }
    }

    /// y' = −y: the exact solution is e^(−t).
    struct Decay;
    impl OdeSystem<1> for Decay {
        fn rhs(&self, _t: f64, y: &SVector<f64, 1>) -> SVector<f64, 1> {
            -y
        }
    }

    fn geometry() -> Cr3bp {
        Cr3bp::new(0.01215).unwrap()
    }

    #[test]
    fn blow_up_is_a_failure_not_a_hang() {
        let tol = Tolerances::default();
        let s = solve_dop853(
            &BlowUp,
            0.0,
            Vector1::new(1.0),
            2.0,
            &tol,
            None,
            &[],
            &geometry(),
        )
        .unwrap();
        assert!(matches!(s.status, Status::Failed(_)), "{:?}", s.status);
        let t_last = *s.t.last().unwrap();
        assert!((t_last - 1.0).abs() < 1e-9, "{t_last}");
    }

    #[test]
    fn decay_meets_tolerance_with_dense_output() {
        let tol = Tolerances {
            rtol: 1e-12,
            atol: 1e-14,
            ..Default::default()
        };
        let te: Vec<f64> = (0..=20).map(|i| i as f64 * 0.25).collect();
        let s = solve_dop853(
            &Decay,
            0.0,
            Vector1::new(1.0),
            5.0,
            &tol,
            Some(&te),
            &[],
            &geometry(),
        )
        .unwrap();
        assert_eq!(s.t, te);
        for (t, y) in s.t.iter().zip(&s.y) {
            assert!((y[0] - (-t).exp()).abs() < 1e-12, "t = {t}");
        }
    }

    /// Storing every step stops at the cap: 42-state steps of 688 bytes, 3.1 million of them.
    #[test]
    fn stored_steps_stop_at_the_cap() {
        let cap = max_stored_items(stored_step_bytes(42));
        assert_eq!(cap, (2usize << 30) / 688);
        assert!(ensure_room::<42>(cap - 1, 0.5).is_ok());
        let e = ensure_room::<42>(cap, 0.5).unwrap_err().to_string();
        assert!(e.contains("t = 0.5") && e.contains("`t_eval`"), "{e}");
        // Up front: RK4's step and the adaptive methods' max_step over the span, or t_eval.
        assert!(check_output_size::<6>(0.0, 1.0, None, 1e-7, "step").is_ok());
        assert!(check_output_size::<42>(0.0, 1.0, None, 1e-7, "step").is_err());
        assert!(check_output_size::<42>(0.0, 1.0, None, f64::INFINITY, "max_step").is_ok());
        let te = vec![0.5; cap + 1];
        assert!(check_output_size::<42>(0.0, 1.0, Some(&te), 1.0, "step").is_err());
        assert!(check_output_size::<42>(0.0, 1.0, Some(&te[..cap]), 1.0, "step").is_ok());
    }

    #[test]
    fn bad_settings_are_errors() {
        let g = geometry();
        let y0 = Vector1::new(1.0);
        for tol in [
            Tolerances {
                rtol: 0.0,
                ..Default::default()
            },
            Tolerances {
                atol: -1.0,
                ..Default::default()
            },
            Tolerances {
                rtol: f64::NAN,
                ..Default::default()
            },
            Tolerances {
                max_step: 0.0,
                ..Default::default()
            },
        ] {
            assert!(solve_dop853(&Decay, 0.0, y0, 1.0, &tol, None, &[], &g).is_err());
        }
        let tol = Tolerances::default();
        assert!(solve_dop853(&Decay, 1.0, y0, 1.0, &tol, None, &[], &g).is_err());
        assert!(solve_dop853(&Decay, 0.0, y0, 1.0, &tol, Some(&[0.5, 0.2]), &[], &g).is_err());
        assert!(solve_dop853(&Decay, 0.0, y0, 1.0, &tol, Some(&[2.0]), &[], &g).is_err());
        assert!(solve_rk4(&Decay, 0.0, y0, 1.0, 0.0, None).is_err());
    }
}
