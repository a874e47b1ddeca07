//! Monte Carlo trade studies: many truth runs ([`simulate`], one generator stream per
//! (seed, run)), each filtered by several filters (the H∞ observer of paper eq. `obs`, the
//! native EKF and UKF of [`crate::filters`]), reduced to per-run error metrics.
//!
//! Runs are independent and are computed in parallel with rayon, then collected in run order,
//! so a study gives the same numbers whatever the thread count.
//!
//! Metrics of one run and filter, with e = x − x̂ (truth minus estimate) at each sample (the
//! same definitions as `cislunar_nav.analysis.evaluate`):
//! - RMS √(mean e_i²) and max |e_i| per state component (normalized units);
//! - for filters with a covariance, the NEES eᵀ P⁻¹ e per sample, its mean and the fraction
//!   of samples inside the given χ²₆ bounds (a singular P gives NaN, counted outside);
//! - `diverged`: the position error norm exceeds `divergence_threshold` at some sample, an
//!   error is not finite, or the filter itself failed (an integration failure, e.g. the
//!   observer's "estimate diverged"); a failed filter's metrics are NaN.
//!
//! Initial estimate ([`InitialError`]): x̂(0) = x(0) − x̃(0) for every run (the paper's fixed
//! x̃(0)), or drawn per run, x̂(0) = x(0) − L z with L Lᵀ = P0 and z ~ N(0, I) from the run's
//! derived generator `Rng::derived(seed, run, INITIAL_ERROR_STREAM)`: the setting of the
//! posterior Cramér–Rao bound (its prior is P0), and the truth's own draws are unchanged.
//! x(0) is the truth's first state ([`SimulationConfig::first_state`]), `cfg.x0` except on
//! the ephemeris truth.

use nalgebra::{Matrix6, Vector6};
use std::sync::atomic::{AtomicU64, Ordering};

use rayon::prelude::*;

use crate::dynamics::Cr3bp;
use crate::error::{ensure, CoreError, Result};
use crate::estimator::Estimator;
use crate::filters::{Ekf, EkfRunInputs, Ukf};
use crate::observer::HinfObserver;
use crate::random::Rng;
use crate::sensing::visibility::{EARTH_HIDDEN, MOON_HIDDEN};
#[cfg(test)]
use crate::simulation::simulate;
use crate::simulation::{simulate_group_into, SimulationConfig, Truth, TRUTH_SAMPLE_BYTES};

mod budget;
mod run_metrics;
pub use budget::{time_study, PhaseTimes};
use run_metrics::failed;
pub use run_metrics::{metrics, MetricsAccumulator, RunMetrics};

/// One filter of a study.
// A study holds a handful of these once; boxing would buy nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum TradeFilter {
    /// The H∞ observer with ρ from the noisy bearings.
    Hinf(HinfObserver),
    /// The native EKF.
    Ekf(Ekf),
    /// The native UKF.
    Ukf(Ukf),
    /// A configurable estimator (compensation, robust updates, extended H∞).
    Estimator(Estimator),
}

/// A study's filter by name ([`TradeFilter`] without its settings).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FilterKind {
    /// [`TradeFilter::Hinf`].
    Hinf,
    /// [`TradeFilter::Ekf`].
    Ekf,
    /// [`TradeFilter::Ukf`].
    Ukf,
    /// [`TradeFilter::Estimator`].
    Estimator,
}

impl crate::options::Choice for FilterKind {
    const CHOICES: &'static [(&'static str, Self)] = &[
        ("hinf", FilterKind::Hinf),
        ("ekf", FilterKind::Ekf),
        ("ukf", FilterKind::Ukf),
        ("estimator", FilterKind::Estimator),
    ];
}

/// Purpose of the derived generator of drawn initial errors (see `Rng::derived`).
pub const INITIAL_ERROR_STREAM: u64 = 0x1E57_0000_0000_0002;

/// How each run's initial estimate is made (module notes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum InitialError {
    /// x(0) − x̃(0) for every run ([`TradeSettings::x0_error`]).
    #[default]
    Fixed,
    /// x(0) − L z per run, L the Cholesky factor of P0.
    Drawn,
}

impl crate::options::Choice for InitialError {
    const CHOICES: &'static [(&'static str, Self)] = &[
        ("fixed", InitialError::Fixed),
        ("drawn", InitialError::Drawn),
    ];
}

/// What a study needs besides the truth configuration.
#[derive(Debug, Clone)]
pub struct TradeSettings {
    /// Initial error x̃(0) of every filter (with [`InitialError::Fixed`]): x̂(0) = x(0) − x̃(0).
    pub x0_error: Vector6<f64>,
    /// Fixed or drawn initial estimates.
    pub initial_error: InitialError,
    /// Initial covariance of the EKF and UKF.
    pub p0: Matrix6<f64>,
    /// Per-sample NEES bounds (lo, hi), e.g. the χ²₆ quantiles 0.025 and 0.975.
    pub nees_bounds: (f64, f64),
    /// Position-error norm (DU) above which a run counts as diverged.
    pub divergence_threshold: f64,
    /// Which error histories to keep (none by default).
    pub errors: ErrorHistory,
}

/// Which error histories a study keeps: every `every`-th sample (k = 0, every, 2·every, …),
/// in float64 or float32. A kept history costs n_runs × n_filters × ⌈n_samples / every⌉ × 6
/// values; the metrics are computed over every sample whatever is kept.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ErrorHistory {
    /// Keep any history at all.
    pub keep: bool,
    /// Keep every `every`-th sample (≥ 1).
    pub every: usize,
    /// float64, or float32 (half the memory; about 7 significant digits).
    pub precision: ErrorPrecision,
}

/// The floating-point type of kept error histories.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ErrorPrecision {
    /// float64, the errors as computed.
    #[default]
    F64,
    /// float32.
    F32,
}

impl crate::options::Choice for ErrorPrecision {
    const CHOICES: &'static [(&'static str, Self)] = &[
        ("float64", ErrorPrecision::F64),
        ("float32", ErrorPrecision::F32),
    ];
}

impl ErrorHistory {
    /// Samples kept out of `n`.
    pub fn kept(&self, n: usize) -> usize {
        if self.keep {
            n.div_ceil(self.every.max(1))
        } else {
            0
        }
    }

    /// Bytes of one kept history of `n` samples.
    pub fn bytes(&self, n: usize) -> usize {
        self.kept(n)
            * 6
            * match self.precision {
                ErrorPrecision::F64 => 8,
                ErrorPrecision::F32 => 4,
            }
    }

    /// The history of errors `e`, as kept.
    fn keep_of(&self, e: Vec<Vector6<f64>>) -> Errors {
        let every = self.every.max(1);
        if self.precision == ErrorPrecision::F32 {
            Errors::F32(
                e.iter()
                    .step_by(every)
                    .map(|v| v.map(|x| x as f32).into())
                    .collect(),
            )
        } else if every == 1 {
            Errors::F64(e)
        } else {
            Errors::F64(e.into_iter().step_by(every).collect())
        }
    }
}

/// One kept error history (see [`ErrorHistory`]).
#[derive(Debug, Clone, PartialEq)]
pub enum Errors {
    /// float64 errors per kept sample.
    F64(Vec<Vector6<f64>>),
    /// float32 errors per kept sample.
    F32(Vec<[f32; 6]>),
}

impl Errors {
    /// Kept samples.
    pub fn len(&self) -> usize {
        match self {
            Errors::F64(v) => v.len(),
            Errors::F32(v) => v.len(),
        }
    }

    /// Whether nothing was kept.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// One run of a study: the metrics per filter and, if kept, the errors per filter and sample.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// Metrics, one per filter, in the filters' order.
    pub metrics: Vec<RunMetrics>,
    /// Errors x − x̂ per filter, as [`TradeSettings::errors`] keeps them (empty unless kept;
    /// NaN for a failed filter).
    pub errors: Vec<Errors>,
}

/// A filter's failure that a study records as divergence rather than an error (an
/// integration failure, or an H∞ estimator stopped by its existence condition).
fn is_divergence(e: &CoreError) -> bool {
    matches!(
        e,
        CoreError::IntegrationFailed { .. } | CoreError::HinfInfeasible { .. }
    )
}

/// The initial estimate of run `run` (module notes): x(0) − x̃(0) or x(0) − L z, x(0) the
/// truth's first state ([`SimulationConfig::first_state`]; not `cfg.x0` for the ephemeris
/// truth, whose first state has the real mean motion in its velocity), so that the filters
/// start with the initial error asked for and nothing else.
pub fn initial_estimate(
    cfg: &SimulationConfig,
    s: &TradeSettings,
    seed: u64,
    run: u64,
) -> Result<Vector6<f64>> {
    match s.initial_error {
        InitialError::Fixed => fixed_estimate(cfg, &s.x0_error),
        InitialError::Drawn => {
            let l = nalgebra::Cholesky::new(s.p0)
                .ok_or_else(|| CoreError::InvalidInput("P0 must be positive definite".to_string()))?
                .l();
            let mut rng = Rng::derived(seed, run, INITIAL_ERROR_STREAM);
            let z = Vector6::from_fn(|_, _| rng.normal());
            Ok(cfg.first_state()? - l * z)
        }
    }
}

/// The fixed initial estimate x(0) − x̃(0), x(0) the truth's first state
/// ([`SimulationConfig::first_state`]); `Scenario.x0_hat` in Python is this.
pub fn fixed_estimate(cfg: &SimulationConfig, x0_error: &Vector6<f64>) -> Result<Vector6<f64>> {
    Ok(cfg.first_state()? - x0_error)
}

/// A filter's metrics on one truth, accumulated as its estimates arrive, and its errors when
/// the study keeps them (else none: no history is stored).
struct Recorder {
    acc: MetricsAccumulator,
    keep: bool,
    kept: Vec<Vector6<f64>>,
    k: usize,
    n: usize,
}

impl Recorder {
    fn new(f: &TradeFilter, s: &TradeSettings, n: usize) -> Self {
        let covariance = !matches!(f, TradeFilter::Hinf(_));
        let keep = s.errors.keep;
        Self {
            acc: MetricsAccumulator::new(covariance, s.nees_bounds, s.divergence_threshold),
            keep,
            kept: Vec::with_capacity(if keep { n } else { 0 }),
            k: 0,
            n,
        }
    }

    /// The estimate of the next sample of the truth `states`.
    #[inline]
    fn add(&mut self, states: &[Vector6<f64>], x: &Vector6<f64>, p: Option<&Matrix6<f64>>) {
        let e = states[self.k] - x;
        self.acc.add(&e, p);
        if self.keep {
            self.kept.push(e);
        }
        self.k += 1;
    }

    /// The metrics once the filter has ended with `out`: a divergence (an integration failure,
    /// an H∞ existence condition) gives the failed metrics and NaN errors, any other error is
    /// the run's.
    fn finish(self, out: Result<()>) -> Result<(RunMetrics, Vec<Vector6<f64>>)> {
        match out {
            Ok(()) => Ok((self.acc.finish(), self.kept)),
            Err(err) if is_divergence(&err) => {
                let nan = if self.keep { self.n } else { 0 };
                Ok((failed(), vec![Vector6::repeat(f64::NAN); nan]))
            }
            Err(err) => Err(err),
        }
    }
}

/// Filter `f` on truth `tr`: its metrics, and its errors when the study keeps them (else an
/// empty vector: the metrics are accumulated sample by sample, no history is stored).
fn run_filter(
    f: &TradeFilter,
    tr: &Truth,
    visible: &[(bool, bool)],
    s: &TradeSettings,
    x0_hat: &Vector6<f64>,
) -> Result<(RunMetrics, Vec<Vector6<f64>>)> {
    let mut rec = Recorder::new(f, s, tr.t.len());
    let st = &tr.states;
    let (t, ys) = (&tr.t, &tr.measurements);
    let out = match f {
        TradeFilter::Hinf(obs) => {
            // The truth's range solve is the observer's when their settings agree.
            let solved = (obs.range_settings() == &tr.range_settings).then_some(&tr.ranges[..]);
            obs.run_each(x0_hat, t, ys, visible, (None, None), solved, |x, _, _| {
                rec.add(st, x, None)
            })
        }
        TradeFilter::Ekf(kf) => kf.run_each(x0_hat, &s.p0, t, ys, visible, |x, p, _, _| {
            rec.add(st, x, Some(p))
        }),
        TradeFilter::Ukf(kf) => kf
            .run_each(x0_hat, &s.p0, t, ys, visible, |x, p, _, _| {
                rec.add(st, x, Some(p))
            })
            .map(|_| ()),
        TradeFilter::Estimator(kf) => kf
            .run_each(x0_hat, &s.p0, t, ys, visible, |r| {
                rec.add(st, &r.x, Some(&r.p))
            })
            .map(|_| ()),
    };
    rec.finish(out)
}

/// [`run_filter`] on the runs `live` of a group (their truths, flags and initial estimates),
/// in that order: the native EKF advances them in lockstep ([`Ekf::run_group_each`]), the
/// other filters take them one by one. The same numbers as [`run_filter`] run by run.
fn run_filter_group(
    f: &TradeFilter,
    group: &GroupBuffers,
    s: &TradeSettings,
    x0_hat: &[Vector6<f64>],
    live: &[usize],
) -> Vec<Result<(RunMetrics, Vec<Vector6<f64>>)>> {
    let TradeFilter::Ekf(kf) = f else {
        let each = live.iter().map(|&i| {
            let (tr, vis) = (&group.truths[i], &group.visible[i]);
            run_filter(f, tr, vis, s, &x0_hat[i])
        });
        return each.collect();
    };
    let Some(&first) = live.first() else {
        return Vec::new();
    };
    let inputs: Vec<EkfRunInputs> = live
        .iter()
        .map(|&i| EkfRunInputs {
            x0: &x0_hat[i],
            ys: &group.truths[i].measurements,
            visible: &group.visible[i],
        })
        .collect();
    // The runs of a study share the truth's times.
    let t = &group.truths[first].t;
    let mut recs: Vec<Recorder> = live.iter().map(|_| Recorder::new(f, s, t.len())).collect();
    let status = kf.run_group_each(&s.p0, t, &inputs, |j, x, p, _, _| {
        recs[j].add(&group.truths[live[j]].states, x, Some(p))
    });
    recs.into_iter()
        .zip(status)
        .map(|(rec, out)| rec.finish(out))
        .collect()
}

/// Each sample's (Earth, Moon) visible flags, into `out`.
fn visibility_flags_into(tr: &Truth, out: &mut Vec<(bool, bool)>) {
    out.clear();
    out.extend(
        tr.visibility
            .iter()
            .map(|c| (c & EARTH_HIDDEN == 0, c & MOON_HIDDEN == 0)),
    );
}

/// Each sample's (Earth, Moon) visible flags.
#[cfg(test)]
fn visibility_flags(tr: &Truth) -> Vec<(bool, bool)> {
    let mut out = Vec::new();
    visibility_flags_into(tr, &mut out);
    out
}

/// What a group of runs holds per sample, kept by a worker across its groups
/// ([`study_group_in`]): each run's truth and visible flags. Reused, they are allocated a few
/// times per worker instead of once per run (about 20 MB per 3-TU run of fresh pages, 7 % of
/// a run's time in page faults).
#[derive(Debug, Default)]
pub struct GroupBuffers {
    truths: Vec<Truth>,
    visible: Vec<Vec<(bool, bool)>>,
}

/// Run `run` of a study: the truth with stream (seed, run), then every filter on it.
pub fn study_run(
    sys: &Cr3bp,
    cfg: &SimulationConfig,
    filters: &[TradeFilter],
    s: &TradeSettings,
    seed: u64,
    run: u64,
) -> Result<RunResult> {
    let mut buf = GroupBuffers::default();
    let mut out = study_group_in(&mut buf, sys, cfg, filters, s, seed, run..run + 1);
    out.pop().expect("one run, one result")
}

/// Runs `runs` of a study (each [`study_run`], to the bit) in a worker's buffers, advanced in
/// lockstep: their truths ([`simulate_group_into`]) and their native EKFs
/// ([`Ekf::run_group_each`]) fly each sample interval as one batch of Taylor steps, the other
/// filters go run by run. One result per run, in order; a run's error is the first of its
/// truth, its initial estimate and its filters in order, as [`study_run`] would give it.
pub fn study_group_in(
    buf: &mut GroupBuffers,
    sys: &Cr3bp,
    cfg: &SimulationConfig,
    filters: &[TradeFilter],
    s: &TradeSettings,
    seed: u64,
    runs: std::ops::Range<u64>,
) -> Vec<Result<RunResult>> {
    let ids: Vec<u64> = runs.collect();
    if let Err(e) = crate::cancel::check() {
        return vec![Err(e); ids.len()];
    }
    buf.truths.resize_with(ids.len(), Truth::default);
    buf.visible.resize_with(ids.len(), Vec::new);
    let mut status = simulate_group_into(sys, cfg, seed, &ids, &mut buf.truths[..ids.len()]);
    let mut x0_hat = vec![Vector6::zeros(); ids.len()];
    let mut out: Vec<RunResult> = (0..ids.len())
        .map(|_| RunResult {
            metrics: Vec::with_capacity(filters.len()),
            errors: Vec::new(),
        })
        .collect();
    for (i, &run) in ids.iter().enumerate() {
        if status[i].is_ok() {
            visibility_flags_into(&buf.truths[i], &mut buf.visible[i]);
            match initial_estimate(cfg, s, seed, run) {
                Ok(x) => x0_hat[i] = x,
                Err(e) => status[i] = Err(e),
            }
        }
    }
    let mut live: Vec<usize> = Vec::with_capacity(ids.len());
    for f in filters {
        live.clear();
        live.extend((0..ids.len()).filter(|&i| status[i].is_ok()));
        for (&i, res) in live.iter().zip(run_filter_group(f, buf, s, &x0_hat, &live)) {
            match res {
                Ok((m, e)) => {
                    out[i].metrics.push(m);
                    if s.errors.keep {
                        out[i].errors.push(s.errors.keep_of(e));
                    }
                }
                Err(e) => status[i] = Err(e),
            }
        }
    }
    status
        .into_iter()
        .zip(out)
        .map(|(st, r)| st.map(|()| r))
        .collect()
}

/// Runs per lockstep group of a study of `n_runs` on `threads` workers: up to
/// [`LANES`](crate::integration::LANES) (the batch's width), with a number of groups that is a
/// multiple of `threads` where the runs allow it, so that the workers finish together (40 runs
/// on 2 threads: 6 groups of 7 or fewer, not 5 of 8), and truths of at most
/// [`GROUP_TRUTH_BYTES`] per group and [`STUDY_TRUTH_BYTES`] over all workers (a long run's
/// truths are large, and many workers hold many groups; one run per group at least). The
/// results do not depend on it: a group's runs are single runs to the bit.
pub fn group_size(n_runs: u64, threads: usize, n_samples: usize) -> u64 {
    let lanes = crate::integration::LANES as u64;
    let threads = threads.max(1);
    let t = threads as u64;
    let groups = t
        .saturating_mul(n_runs.div_ceil(t.saturating_mul(lanes)))
        .max(1);
    let truth = n_samples.max(1).saturating_mul(TRUTH_SAMPLE_BYTES);
    let budget = GROUP_TRUTH_BYTES.min(STUDY_TRUTH_BYTES / threads);
    let by_memory = (budget / truth).max(1) as u64;
    n_runs.div_ceil(groups).clamp(1, lanes.min(by_memory))
}

/// The most truth memory a lockstep group holds (8 runs of 3 TU at 10 s hold 170 MB).
const GROUP_TRUTH_BYTES: usize = 256 << 20;

/// The most truth memory the groups of all workers hold together, unless each holds one run:
/// on 2 threads it allows groups of 8 three-TU runs, on 64 threads one run each, as before
/// groups.
const STUDY_TRUTH_BYTES: usize = 2 << 30;

/// Checks a study's filters, settings and truth configuration.
pub(crate) fn check_study(
    sys: &Cr3bp,
    cfg: &SimulationConfig,
    filters: &[TradeFilter],
    s: &TradeSettings,
) -> Result<()> {
    ensure(!filters.is_empty(), || {
        "need at least one filter".to_string()
    })?;
    let (lo, hi) = s.nees_bounds;
    ensure(lo.is_finite() && hi.is_finite() && lo < hi, || {
        format!("NEES bounds must be finite with lo < hi, got ({lo}, {hi})")
    })?;
    ensure(
        s.divergence_threshold.is_finite() && s.divergence_threshold > 0.0,
        || {
            format!(
                "divergence_threshold must be positive and finite, got {}",
                s.divergence_threshold
            )
        },
    )?;
    ensure(s.errors.every >= 1, || {
        "errors_every must be at least 1, got 0".to_string()
    })?;
    cfg.validate(sys)
}

/// A whole study: runs `first_run` … `first_run + n_runs − 1` (streams (seed, k)), in
/// parallel, returned in run order. A study split into contiguous run ranges gives the same
/// runs as the whole, so the ranges can be computed anywhere (a cluster's workers) and joined.
/// `n_threads = None` uses rayon's global pool. The first failing run (in run order) gives the
/// error.
#[allow(clippy::too_many_arguments)]
pub fn monte_carlo(
    sys: &Cr3bp,
    cfg: &SimulationConfig,
    filters: &[TradeFilter],
    s: &TradeSettings,
    seed: u64,
    first_run: u64,
    n_runs: u64,
    n_threads: Option<usize>,
) -> Result<Vec<RunResult>> {
    ensure(n_runs > 0, || "n_runs must be positive, got 0".to_string())?;
    let end = first_run.checked_add(n_runs).ok_or_else(|| {
        CoreError::InvalidInput(format!(
            "first_run + n_runs overflows: {first_run} + {n_runs}"
        ))
    })?;
    check_study(sys, cfg, filters, s)?;
    let samples = cfg.n_samples() as f64;
    let steps = n_runs as f64 * samples * filters.len() as f64;
    ensure(steps <= crate::limits::MAX_STUDY_STEPS, || {
        format!(
            "n_runs = {n_runs} runs × {samples} samples × {} filters = {steps:.3e} filter \
             steps, above the limit of {:.0e} per call; use fewer n_runs (split the study \
             with first_run) or a shorter duration",
            filters.len(),
            crate::limits::MAX_STUDY_STEPS
        )
    })?;
    let run_bytes =
        filters.len() * (std::mem::size_of::<RunMetrics>() + s.errors.bytes(cfg.n_samples()));
    crate::limits::ensure_output_fits(
        n_runs as f64,
        run_bytes,
        &format!("a study of n_runs = {n_runs}"),
        "use fewer n_runs (split the study with first_run) or do not keep the errors",
    )?;
    // Groups of runs in lockstep (`study_group_in`); each worker reuses its buffers across
    // the groups it takes (rayon calls the init once per split of the range, a few times per
    // thread); they are freed with the study.
    let work = || {
        let size = group_size(n_runs, rayon::current_num_threads(), cfg.n_samples());
        let groups = n_runs.div_ceil(size);
        // The study's error is its first failing run's, in run order, on any thread count:
        // every group below the lowest failed one so far is computed, the others skipped.
        let failed = AtomicU64::new(u64::MAX);
        let per_group: Vec<Result<Vec<RunResult>>> = (0..groups)
            .into_par_iter()
            .map_init(GroupBuffers::default, |buf, j| {
                if j > failed.load(Ordering::Relaxed) {
                    return Err(CoreError::InvalidInput("skipped".into()));
                }
                let lo = first_run + j * size;
                let runs = lo..(lo + size).min(end);
                let out = study_group_in(buf, sys, cfg, filters, s, seed, runs)
                    .into_iter()
                    .collect::<Result<Vec<_>>>();
                if out.is_err() {
                    failed.fetch_min(j, Ordering::Relaxed);
                }
                out
            })
            .collect();
        let per_group = per_group.into_iter().collect::<Result<Vec<_>>>()?;
        Ok(per_group.into_iter().flatten().collect())
    };
    crate::parallel::with_threads(n_threads, work)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::filters::{FilterModel, MerwePoints};
    use crate::integration::Tolerances;
    use crate::model::RangeBox;
    use crate::sensing::noise::{NoiseMode, NoiseModel, ARCSEC};
    use crate::sensing::range::{RangeSettings, RangeStatus};
    use crate::sensing::visibility::VisibilitySettings;
    use crate::simulation::tests::moon_radius_failing_half;
    use crate::simulation::ProcessNoise;

    pub(crate) fn setup() -> (Cr3bp, SimulationConfig, Vec<TradeFilter>, TradeSettings) {
        let sys = Cr3bp::new(0.01215).unwrap();
        let noise =
            NoiseModel::range_linear(50.0 * ARCSEC, 500.0 * ARCSEC, RangeBox::PAPER, true).unwrap();
        let x0 = Vector6::new(1.02950089, 0.0, -0.18680810, 0.0, -0.11898000, 0.0);
        let cfg = SimulationConfig {
            x0,
            duration: 0.003,
            dt: 0.0005,
            process: ProcessNoise::Uniform { half_width: 0.01 },
            noise,
            mode: NoiseMode::Additive,
            correlation: None,
            visibility: VisibilitySettings::default(),
            range: RangeSettings::default(),
            tol: Tolerances::default(),
            truth: Default::default(),
            faults: Default::default(),
            ephemeris: None,
        };
        let model = FilterModel {
            sys,
            noise,
            process_sigma: 0.01 / 3f64.sqrt(),
            q: None,
            r: None,
            tol: Tolerances::default(),
        };
        let filters = vec![
            TradeFilter::Ekf(Ekf {
                model,
                stm: crate::filters::StmMethod::Magnus,
            }),
            TradeFilter::Ukf(Ukf {
                model,
                points: MerwePoints::new(1.0, 2.0, 0.0).unwrap(),
            }),
        ];
        let e0 = Vector6::new(1e-5, 1e-5, 1e-5, 1e-4, 1e-4, 1e-4);
        let s = TradeSettings {
            x0_error: e0,
            initial_error: InitialError::Fixed,
            p0: Matrix6::from_diagonal(&e0.component_mul(&e0)),
            nees_bounds: (1.237, 14.449),
            divergence_threshold: 1e-2,
            errors: ErrorHistory {
                keep: true,
                every: 1,
                precision: ErrorPrecision::F64,
            },
        };
        (sys, cfg, filters, s)
    }

    /// A study's lockstep groups are its runs one by one (`study_run`), to the bit, whatever
    /// the threads' count cuts them into (1 thread: 8 + 3 runs, 2: 6 + 5, 3: 4 + 4 + 3).
    /// Runs that fail (their truths inside a Moon radius set between the runs' closest
    /// approaches) fail as alone and leave the others of their group as alone, and the
    /// study's error is its first failing run's on any thread count.
    #[test]
    fn groups_are_single_runs() {
        let (sys, mut cfg, filters, mut s) = setup();
        s.errors.every = 3;
        let alone = |cfg: &SimulationConfig, runs: std::ops::Range<u64>| -> Vec<_> {
            runs.map(|run| study_run(&sys, cfg, &filters, &s, 3, run))
                .collect()
        };
        let same = |a: &Result<RunResult>, b: &Result<RunResult>| match (a, b) {
            (Ok(a), Ok(b)) => assert_eq!((&a.metrics, &a.errors), (&b.metrics, &b.errors)),
            (a, b) => assert_eq!(a.as_ref().err(), b.as_ref().err()),
        };
        let expected = alone(&cfg, 5..16);
        for threads in [1, 2, 3] {
            let study = monte_carlo(&sys, &cfg, &filters, &s, 3, 5, 11, Some(threads)).unwrap();
            for (a, b) in study.into_iter().zip(&expected) {
                same(&Ok(a), b);
            }
        }
        let runs: Vec<u64> = (0..10).collect();
        cfg.visibility.moon_radius = moon_radius_failing_half(&sys, &cfg, 3, &runs);
        let expected = alone(&cfg, 0..10);
        assert_eq!(expected.iter().filter(|r| r.is_err()).count(), 5);
        let mut buf = GroupBuffers::default();
        let group = study_group_in(&mut buf, &sys, &cfg, &filters, &s, 3, 0..10);
        assert_eq!(group.len(), 10);
        for (a, b) in group.iter().zip(&expected) {
            same(a, b);
        }
        let first = expected.iter().find_map(|r| r.as_ref().err()).unwrap();
        for threads in [1, 2, 3] {
            let study = monte_carlo(&sys, &cfg, &filters, &s, 3, 0, 10, Some(threads));
            assert_eq!(study.unwrap_err(), *first, "{threads} threads");
        }
    }

    /// Groups fill the batch's lanes, come in multiples of the threads' count, and hold at
    /// most `GROUP_TRUTH_BYTES` of truths, `STUDY_TRUTH_BYTES` over all workers.
    #[test]
    fn group_sizes() {
        let n = 112_559;
        assert_eq!(group_size(1000, 2, n), 8);
        assert_eq!(group_size(1000, 1, n), 8);
        // 40 runs on 2 threads: 6 groups (of 7 and one of 5), not 5 of 8.
        assert_eq!(group_size(40, 2, n), 7);
        assert_eq!(group_size(40, 1, n), 8);
        assert_eq!(group_size(20, 2, n), 5);
        // 3 runs on 2 threads: one group per thread.
        assert_eq!(group_size(3, 2, n), 2);
        assert_eq!(group_size(1, 4, n), 1);
        // 64 threads: 2 GiB of truths over all, one 3-TU run each.
        assert_eq!(group_size(1000, 64, n), 1);
        assert_eq!(group_size(0, 2, n), 1);
        assert_eq!(group_size(u64::MAX, usize::MAX, usize::MAX), 1);
        // 30 TU at 10 s: 1.1 million samples, 208 MB a truth; 6 and 15 TU.
        assert_eq!(group_size(1000, 2, 10 * n), 1);
        assert_eq!(group_size(1000, 2, 2 * n), 6);
        assert_eq!(group_size(1000, 2, 5 * n), 2);
    }

    #[test]
    fn thread_count_does_not_change_a_study_and_runs_are_single_runs() {
        let (sys, cfg, filters, s) = setup();
        let a = monte_carlo(&sys, &cfg, &filters, &s, 3, 0, 4, Some(1)).unwrap();
        let b = monte_carlo(&sys, &cfg, &filters, &s, 3, 0, 4, Some(3)).unwrap();
        assert_eq!(a.len(), 4);
        for (ra, rb) in a.iter().zip(&b) {
            assert_eq!(ra.metrics, rb.metrics);
            assert_eq!(ra.errors, rb.errors);
        }
        // Run 2 is the truth of stream (3, 2) filtered directly.
        let tr = simulate(&sys, &cfg, 3, 2).unwrap();
        let vis = visibility_flags(&tr);
        let TradeFilter::Ekf(ekf) = &filters[0] else {
            unreachable!()
        };
        let r = ekf
            .run(&(cfg.x0 - s.x0_error), &s.p0, &tr.t, &tr.measurements, &vis)
            .unwrap();
        let e: Vec<Vector6<f64>> = tr.states.iter().zip(&r.x).map(|(a, b)| a - b).collect();
        assert_eq!(a[2].errors[0], Errors::F64(e.clone()));
        // The streamed metrics are those of the whole stored history, to the bit.
        let stored = metrics(&e, Some(&r.p), s.nees_bounds, s.divergence_threshold);
        assert_eq!(a[2].metrics[0], stored);
        // Decimated and single-precision histories are the same errors, kept less finely.
        let mut s2 = s.clone();
        s2.errors = ErrorHistory {
            keep: true,
            every: 7,
            precision: ErrorPrecision::F32,
        };
        let c = monte_carlo(&sys, &cfg, &filters, &s2, 3, 2, 1, Some(1)).unwrap();
        let kept: Vec<[f32; 6]> = e
            .iter()
            .step_by(7)
            .map(|v| v.map(|x| x as f32).into())
            .collect();
        assert_eq!(kept.len(), s2.errors.kept(e.len()));
        assert_eq!(c[0].errors[0], Errors::F32(kept));
        assert_eq!(c[0].metrics, a[2].metrics);
        let rms0 = (e.iter().map(|v| v[0] * v[0]).sum::<f64>() / e.len() as f64).sqrt();
        assert_eq!(a[2].metrics[0].rms[0], rms0);
        assert!(!a[2].metrics[0].diverged);
        assert!(a[2].metrics[0].nees_inside >= 0.0 && a[2].metrics[0].nees_inside <= 1.0);
    }

    /// The observer in a study takes the truth's range solve instead of solving the bearings
    /// again: its errors are those of the observer run on the truth to the bit, with dropped
    /// samples (the estimate's ranges) and with an observer whose solver settings differ from
    /// the truth's (then it solves them itself).
    #[test]
    fn the_observer_in_a_study_is_the_observer_on_the_truth() {
        use crate::model::LpvModel;
        let (sys, mut cfg, _, s) = setup();
        cfg.faults.dropout_probability = 0.3;
        cfg.duration = 0.01;
        let mut l = Matrix6::zeros();
        for i in 0..3 {
            l[(i, i)] = 2.0;
            l[(i + 3, i)] = 3.0;
        }
        for threshold in [RangeSettings::DEFAULT_THRESHOLD, 0.5] {
            let range = RangeSettings::new(threshold, None).unwrap();
            let obs = HinfObserver::new(LpvModel::paper(), l, range, None).unwrap();
            let filters = [TradeFilter::Hinf(obs.clone())];
            let study = monte_carlo(&sys, &cfg, &filters, &s, 4, 1, 1, Some(1)).unwrap();
            let tr = simulate(&sys, &cfg, 4, 1).unwrap();
            let vis = visibility_flags(&tr);
            assert!(vis.iter().any(|v| !v.0) && vis.iter().any(|v| v.0));
            let (x, info) = obs
                .run(&(cfg.x0 - s.x0_error), &tr.t, &tr.measurements, &vis, None)
                .unwrap();
            assert!(info.iter().any(|i| i.status == RangeStatus::Fallback));
            let e: Vec<Vector6<f64>> = tr.states.iter().zip(&x).map(|(a, b)| a - b).collect();
            assert_eq!(study[0].errors[0], Errors::F64(e), "threshold {threshold}");
        }
    }

    #[test]
    fn a_study_split_into_run_ranges_is_the_whole_study() {
        let (sys, cfg, filters, s) = setup();
        let whole = monte_carlo(&sys, &cfg, &filters, &s, 5, 0, 5, Some(2)).unwrap();
        let head = monte_carlo(&sys, &cfg, &filters, &s, 5, 0, 2, Some(1)).unwrap();
        let tail = monte_carlo(&sys, &cfg, &filters, &s, 5, 2, 3, Some(2)).unwrap();
        assert_eq!(tail.len(), 3);
        for (a, b) in whole.iter().zip(head.iter().chain(&tail)) {
            assert_eq!(a.metrics, b.metrics);
            assert_eq!(a.errors, b.errors);
        }
        // Different runs are different draws.
        assert_ne!(whole[0].metrics, whole[1].metrics);
    }

    /// Drawn initial errors: x̂(0) = x(0) − L z with z from the run's derived stream, the
    /// same whatever the thread count, different per run, and with the covariance P0
    /// (sample covariance of 2000 draws within 15 %: its relative standard error is
    /// √(2/2000) ≈ 3 % on the diagonal).
    #[test]
    fn drawn_initial_errors_have_covariance_p0() {
        let (sys, cfg, filters, mut s) = setup();
        s.initial_error = InitialError::Drawn;
        let n = 2000;
        let draws: Vec<Vector6<f64>> = (0..n)
            .map(|k| cfg.x0 - initial_estimate(&cfg, &s, 9, k).unwrap())
            .collect();
        let cov: Matrix6<f64> = draws
            .iter()
            .map(|e| e * e.transpose())
            .sum::<Matrix6<f64>>()
            / n as f64;
        for i in 0..6 {
            let rel = cov[(i, i)] / s.p0[(i, i)];
            assert!((rel - 1.0).abs() < 0.15, "axis {i}: {rel}");
            for j in 0..i {
                let corr = cov[(i, j)] / (cov[(i, i)] * cov[(j, j)]).sqrt();
                assert!(corr.abs() < 0.12, "({i}, {j}): {corr}");
            }
        }
        assert_ne!(draws[0], draws[1]);
        let a = monte_carlo(&sys, &cfg, &filters, &s, 9, 0, 3, Some(1)).unwrap();
        let b = monte_carlo(&sys, &cfg, &filters, &s, 9, 0, 3, Some(2)).unwrap();
        for (ra, rb) in a.iter().zip(&b) {
            assert_eq!(ra.errors, rb.errors);
        }
        s.initial_error = InitialError::Fixed;
        assert_eq!(
            initial_estimate(&cfg, &s, 9, 5).unwrap(),
            cfg.x0 - s.x0_error
        );
        assert!(
            <InitialError as crate::options::Choice>::parse("initial_error", "random").is_err()
        );
    }

    #[test]
    fn metrics_flag_divergence_and_bad_studies_are_errors() {
        let e = vec![
            Vector6::repeat(1e-6),
            Vector6::new(0.02, 0.0, 0.0, 0.0, 0.0, 0.0),
        ];
        let m = metrics(&e, None, (1.0, 2.0), 1e-2);
        assert!(m.diverged && m.nees_mean.is_nan());
        assert_eq!(m.max_abs[0], 0.02);
        let m = metrics(
            &e[..1],
            Some(&[Matrix6::identity() * 1e-12]),
            (1.0, 2.0),
            1e-2,
        );
        assert!(!m.diverged);
        assert!((m.nees_mean - 6.0).abs() < 1e-9 && m.nees_inside == 0.0);
        let (sys, cfg, filters, s) = setup();
        assert!(monte_carlo(&sys, &cfg, &filters, &s, 0, 0, 0, None).is_err());
        assert!(monte_carlo(&sys, &cfg, &[], &s, 0, 0, 1, None).is_err());
        assert!(monte_carlo(&sys, &cfg, &filters, &s, 0, 0, 1, Some(0)).is_err());
        assert!(monte_carlo(&sys, &cfg, &filters, &s, 0, u64::MAX, 1, None).is_err());
    }
}
