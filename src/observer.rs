//! The H∞ observer of paper eq. `obs`, run at the sample interval.
//!
//! x̂' = (A(ρ) + L C_y(ρ)) x̂ − L (y_m − d(ρ)) + b(ρ). Between samples the measurement and ρ
//! are held (zero-order hold), so the observer is a linear ODE x̂' = F x̂ + g with constant
//! F = A + L C_y and g = −L (y_m − d) + b, whose exact solution over Δt is
//! [x̂_{k+1}; 1] = exp([F g; 0 0] Δt) [x̂_k; 1]. That stays exact and stable for any pole speed
//! (the paper-weighted designs have poles of 1e4 … 1e9 per TU, far beyond what an explicit step
//! at the sensor rate could follow). When the gain has the in-plane/out-of-plane structure of
//! the decoupled synthesis, the exponential splits into a 5×5 and a 3×3 one.
//!
//! ρ each sample comes from the closed-form range solver on the noisy bearings; when a sample
//! is flagged (ill-conditioned, non-positive, inconsistent or a body hidden) the ranges come
//! from the current estimate (the paper's fallback). A hidden body's channel is not used, and by
//! default ([`OneBody::Predict`]) neither is the other: the gain was designed and certified
//! for both bearings, and the loop with one body's columns alone has no certificate and is
//! unstable near perilune (in the 14 h Earth-occultation stress case it takes the error from
//! ~130 km to ~8 700 km and every run diverges; predicting open-loop through the gap, 20 runs
//! of 3 TU give an RMS of 217 km and at worst 1 900 km). [`OneBody::Partial`] keeps the
//! visible body's columns. ρ can be clamped to the design's box, where the
//! certificate holds.

use nalgebra::{Matrix6, SMatrix, SVector, Vector3, Vector6};

use crate::arc_schedule::{ArcGain, ClockGain};
use crate::bounded_injection::Robustness;
use crate::dynamics::{Body, Cr3bp};
use crate::error::{ensure, CoreError, Result};
use crate::expm::{expm_affine, expm_affine_phi, phi1_taylor};
use crate::model::{LpvModel, RangeBox};
use crate::ode::OdeSystem;
use crate::scheduled_gain::ScheduledGain;
use crate::sensing::check_samples;
use crate::sensing::range::{solve_sample, RangeSample, RangeSettings, RangeStatus};
use crate::sensing::{check_measurements, measured_bodies};

pub mod compensated;
mod injection;
pub(crate) use injection::{drop_columns, Injection};

const XY: [usize; 4] = [0, 1, 3, 4];
const Z: [usize; 2] = [2, 5];

/// What the observer did with one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInfo {
    /// The ρ = (r₁, r₂) used.
    pub rho: (f64, f64),
    /// The range solver's status (`Fallback`: ρ from the estimate).
    pub status: RangeStatus,
    /// ρ was moved onto the box.
    pub clamped: bool,
    /// The closed-form ρ was rejected for the estimate's ([`Robustness::rejects`]).
    pub rejected: bool,
}

/// How the observer is advanced over a sample interval.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Discretization {
    /// Eq. `obs` with y_m and ρ held: the exact solution of the frozen linear dynamics. With no
    /// noise its error is the hold itself, first order in Δt.
    Zoh,
    /// The model predicts, the held innovation corrects: x̂_{k+1} = x̄(Δt) + δ(Δt) with
    /// x̄ the CR3BP flow from x̂_k and δ' = (A + L C) δ − L ν_k, δ(0) = 0, solved exactly
    /// (ν_k = y_k − C x̂_k − d, all at ρ_k). This is eq. `obs` with the measurement advanced
    /// along the model between samples instead of held; with no noise and no initial error it
    /// tracks the truth to integration accuracy, and it is as stable as the ZOH step for any
    /// pole speed (δ is the same exact exponential).
    Predictor,
    /// The sampled observer of a discrete-time design (`discrete_synthesis`): the model
    /// predicts, the gain corrects once per sample, x̂_{k+1} = x̄(Δt) − L ν_k with x̄ the CR3BP
    /// flow from x̂_k and ν_k as for `Predictor`; L is then the per-sample gain L_d.
    Sampled,
}

/// What the observer does with a sample where exactly one body is visible (module notes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OneBody {
    /// No correction: the model alone predicts, as when both bodies are hidden.
    #[default]
    Predict,
    /// Correct with the visible body's three columns of L.
    Partial,
}

impl crate::options::Choice for OneBody {
    const CHOICES: &'static [(&'static str, Self)] =
        &[("predict", OneBody::Predict), ("partial", OneBody::Partial)];
}

impl crate::options::Choice for Discretization {
    const CHOICES: &'static [(&'static str, Self)] = &[
        ("predictor", Discretization::Predictor),
        ("zoh", Discretization::Zoh),
        ("sampled", Discretization::Sampled),
    ];
}

/// A constant-gain observer for the paper's LPV model.
#[derive(Debug, Clone)]
pub struct HinfObserver {
    pub(crate) model: LpvModel,
    pub(crate) sys: Cr3bp,
    l: Matrix6<f64>,
    range: RangeSettings,
    clamp: Option<RangeBox>,
    pub(crate) structured: bool,
    /// The discretization (default [`Discretization::Predictor`]).
    pub discretization: Discretization,
    /// Samples with one body visible (default [`OneBody::Predict`]).
    pub one_body: OneBody,
    /// Saturated injection and range policy (`bounded_injection`; default: neither).
    pub robust: Robustness,
    /// A gain scheduled on the lines of sight (`scheduled_gain`), replacing `l`.
    pub(crate) schedule: Option<ScheduledGain>,
    /// Constant gains on arcs of the orbit picked from the estimate (`arc_schedule`),
    /// replacing `l` and the clamp box.
    pub(crate) arcs: Option<ArcGain>,
    /// A gain and box scheduled on the orbit's clock (`arc_schedule::ClockGain`): each
    /// sample of a run uses L(t) and the box of the sample's time.
    pub(crate) clock: Option<std::sync::Arc<ClockGain>>,
    /// Acceleration states and their gain ([`compensated`]; default none).
    pub(crate) dmc: Option<compensated::DmcGain>,
}

/// Largest RK4 substep of the predictor (TU): 1e-4 TU ≈ 37.5 s keeps the local error below
/// 1e-11 relative even at perilune (natural frequency √(2 s_max) ≈ 133 per TU).
const PREDICTOR_MAX_STEP: f64 = 1e-4;
use crate::limits::MAX_OBSERVER_SUBSTEPS;

pub(crate) fn is_axis_structured(l: &Matrix6<f64>) -> bool {
    XY.iter()
        .all(|&i| Z.iter().all(|&j| l[(i, j)] == 0.0 && l[(j, i)] == 0.0))
}

impl HinfObserver {
    /// An observer with gain `l` for `model` (its μ; the weights are not used here).
    pub fn new(
        model: LpvModel,
        l: Matrix6<f64>,
        range: RangeSettings,
        clamp: Option<RangeBox>,
    ) -> Result<Self> {
        ensure(l.iter().all(|v| v.is_finite()), || {
            "observer gain L must be finite".to_string()
        })?;
        Ok(Self {
            sys: Cr3bp::new(model.mu)?,
            model,
            l,
            range,
            clamp,
            structured: is_axis_structured(&l),
            discretization: Discretization::Predictor,
            one_body: OneBody::Predict,
            robust: Robustness::default(),
            schedule: None,
            arcs: None,
            clock: None,
            dmc: None,
        })
    }

    /// The observer with the gain L(θ) evaluated at each sample (θ from the measured lines of
    /// sight, the estimate's for a hidden body, or the ones given to [`Self::run_los`]).
    pub fn with_schedule(mut self, gain: ScheduledGain) -> Self {
        self.l = gain.at_theta(&vec![0.0; gain.schedule.len()]);
        // P(θ)⁻¹Y(θ) keeps the axis structure when every Pᵢ and Yᵢ has it.
        self.structured = gain.terms().all(is_axis_structured);
        self.schedule = Some(gain);
        self
    }

    /// The observer with the gain and range box of the estimate's arc at each sample.
    pub fn with_arcs(mut self, gain: ArcGain) -> Self {
        self.l = gain.gains()[0];
        self.structured = gain.gains().iter().all(is_axis_structured);
        self.arcs = Some(gain);
        self
    }

    /// The observer whose runs use the clock gain L(t) and its segment's box at each sample.
    pub fn with_clock(mut self, gain: ClockGain) -> Self {
        self.l = gain.gain(0.0);
        self.structured = gain.terms().all(is_axis_structured);
        self.clock = Some(std::sync::Arc::new(gain));
        (self.arcs, self.schedule) = (None, None);
        self
    }

    /// Sets this frozen copy to the clock gain's time t (L(t), the box of t's segment when
    /// clamping), for one sample of a run: the copy is made once per run, not per sample.
    fn freeze_at(&mut self, c: &ClockGain, t: f64) {
        self.l = c.gain(t);
        if self.clamp.is_some() {
            self.clamp = Some(c.range_box(t));
        }
    }

    /// The gain for one sample: L, or L(θ) at the lines of sight `los` (Earth, Moon) when
    /// given, else at the measured bearings of the visible bodies and the estimate's lines of
    /// sight for a hidden one.
    fn gain_at(
        &self,
        x_hat: &Vector6<f64>,
        y: &Vector6<f64>,
        visible: (bool, bool),
        los: Option<&Vector6<f64>>,
    ) -> Matrix6<f64> {
        if let Some(a) = &self.arcs {
            return a.gain(x_hat);
        }
        let Some(g) = &self.schedule else {
            return self.l;
        };
        let pick = |k: usize, seen: bool, body: Body| -> Vector3<f64> {
            match los {
                Some(u) => u.fixed_rows::<3>(3 * k).into_owned(),
                None if seen => y.fixed_rows::<3>(3 * k).into_owned(),
                None => self.sys.primary(body) - x_hat.fixed_rows::<3>(0),
            }
        };
        g.at(
            &pick(0, visible.0, Body::Earth),
            &pick(1, visible.1, Body::Moon),
        )
    }

    /// Refuses an estimate given by the caller outside the CR3BP's domain (not finite, beyond
    /// 1e50, at a primary's centre); the estimates of a run are not checked (a diverging run
    /// is reported as such).
    pub fn check_estimate(&self, x: &Vector6<f64>) -> Result<()> {
        self.sys.check_state(x)
    }

    /// Whether the split exponential is used.
    pub fn is_structured(&self) -> bool {
        self.structured
    }

    /// ρ for one sample: the closed form on the bearings, or the estimate's ranges when the
    /// sample is flagged (a non-finite measurement counts as a hidden body); `given` overrides
    /// both (for runs with ρ from the truth).
    pub fn select_rho(
        &self,
        x_hat: &Vector6<f64>,
        y: &Vector6<f64>,
        visible: (bool, bool),
        given: Option<(f64, f64)>,
    ) -> StepInfo {
        match given {
            Some(r) => self.clamp_rho(x_hat, r, RangeStatus::Ok, false),
            None => {
                let visible = measured_bodies(y, visible);
                self.select_solved(x_hat, &solve_sample(y, &self.range, visible, None))
            }
        }
    }

    /// ρ from the range solver's result `s` on a sample's bearings, solved with this
    /// observer's settings and no fallback ([`Self::select_rho`] without the solve): the
    /// closed form when `s` is well posed and not rejected, else the estimate's ranges. The
    /// same numbers as the solver given the estimate's ranges as its fallback.
    fn select_solved(&self, x_hat: &Vector6<f64>, s: &RangeSample) -> StepInfo {
        let mu = self.model.mu;
        let yz = x_hat[1] * x_hat[1] + x_hat[2] * x_hat[2];
        let est = (
            ((x_hat[0] + mu).powi(2) + yz).sqrt(),
            ((x_hat[0] - 1.0 + mu).powi(2) + yz).sqrt(),
        );
        let closed = (s.r1, s.r2);
        if s.status != RangeStatus::Ok {
            self.clamp_rho(x_hat, est, RangeStatus::Fallback, false)
        } else if self.robust.rejects(closed, est, self.clamp.as_ref()) {
            self.clamp_rho(x_hat, est, RangeStatus::Fallback, true)
        } else {
            self.clamp_rho(x_hat, closed, RangeStatus::Ok, false)
        }
    }

    /// The sample's [`StepInfo`]: ρ moved onto the clamp box if there is one (an arc gain's
    /// box is the arc of the estimate `x_hat`).
    fn clamp_rho(
        &self,
        x_hat: &Vector6<f64>,
        mut rho: (f64, f64),
        status: RangeStatus,
        rejected: bool,
    ) -> StepInfo {
        let mut clamped = false;
        // An arc gain clamps to its arc's box (unless clamping is off).
        let clamp = match (&self.arcs, self.clamp) {
            (Some(a), Some(_)) => Some(a.range_box(x_hat)),
            (_, c) => c,
        };
        if let Some(b) = clamp {
            let c = (
                rho.0.clamp(b.r1_min, b.r1_max),
                rho.1.clamp(b.r2_min, b.r2_max),
            );
            clamped = c != rho;
            rho = c;
        }
        StepInfo {
            rho,
            status,
            clamped,
            rejected,
        }
    }

    /// The range solver's settings.
    pub fn range_settings(&self) -> &RangeSettings {
        &self.range
    }

    /// One sample interval Δt from x̂ with measurement y and ρ. Hidden components may be NaN;
    /// a body flagged visible whose measurement is not finite is treated as hidden.
    pub fn step(
        &self,
        x_hat: &Vector6<f64>,
        y: &Vector6<f64>,
        visible: (bool, bool),
        rho: (f64, f64),
        dt: f64,
    ) -> Result<Vector6<f64>> {
        self.step_los(x_hat, y, visible, (rho, None), dt)
    }

    /// [`Self::step`] with the lines of sight a scheduled gain is evaluated at (None: the
    /// measured ones).
    pub fn step_los(
        &self,
        x_hat: &Vector6<f64>,
        y: &Vector6<f64>,
        visible: (bool, bool),
        (rho, los): ((f64, f64), Option<&Vector6<f64>>),
        dt: f64,
    ) -> Result<Vector6<f64>> {
        let (r1, r2) = rho;
        let Injection { th, l, y0, nu, .. } = self.injection(x_hat, y, visible, (rho, los), dt)?;
        let f = self.model.a(&th) + self.model.times_c_y(&l, &th);
        let fail = || CoreError::IntegrationFailed {
            t: 0.0,
            reason: "observer step: non-finite exponential".into(),
        };
        // The exact ZOH part: from x̂ with forcing g (Zoh), or from 0 with the held innovation
        // as forcing (Predictor).
        let (start, g) = match self.discretization {
            Discretization::Zoh => (
                Some(x_hat),
                -(l * (y0 - self.model.d(r1, r2))) + self.model.b(r1, r2),
            ),
            Discretization::Predictor => (None, -(l * nu)),
            Discretization::Sampled => {
                return self.finite_estimate(self.predict(x_hat, dt)? - l * nu, dt);
            }
        };
        let mut out = Vector6::zeros();
        if self.structured {
            zoh_block(&f, &g, start, &XY, dt, &mut out).ok_or_else(fail)?;
            zoh_block(&f, &g, start, &Z, dt, &mut out).ok_or_else(fail)?;
        } else {
            let all = [0, 1, 2, 3, 4, 5];
            zoh_block(&f, &g, start, &all, dt, &mut out).ok_or_else(fail)?;
        }
        if self.discretization == Discretization::Predictor {
            out += self.predict(x_hat, dt)?;
        }
        self.finite_estimate(out, dt)
    }

    /// An estimate far outside the design's box (1e16 DU) can overflow the exponential's
    /// forcing: an error, not a NaN estimate.
    pub(crate) fn finite_estimate<const D: usize>(
        &self,
        out: SVector<f64, D>,
        dt: f64,
    ) -> Result<SVector<f64, D>> {
        if !out.iter().all(|v| v.is_finite()) {
            return Err(CoreError::IntegrationFailed {
                t: dt,
                reason: "the observer step's estimate is not finite".into(),
            });
        }
        Ok(out)
    }

    /// The CR3BP flow of the estimate over Δt (RK4 in equal substeps of at most
    /// [`PREDICTOR_MAX_STEP`]).
    fn predict(&self, x: &Vector6<f64>, dt: f64) -> Result<Vector6<f64>> {
        self.predict_with(&self.sys, x, dt)
    }

    /// [`Self::predict`] with the vector field `sys` (t from the interval's start).
    pub(crate) fn predict_with<S: OdeSystem<6>>(
        &self,
        sys: &S,
        x: &Vector6<f64>,
        dt: f64,
    ) -> Result<Vector6<f64>> {
        let n = (dt / PREDICTOR_MAX_STEP).ceil().max(1.0) as usize;
        let h = dt / n as f64;
        let mut y = *x;
        for i in 0..n {
            if i % 4096 == 4095 {
                crate::cancel::check()?;
            }
            let t = i as f64 * h;
            let k1 = sys.rhs(t, &y);
            let k2 = sys.rhs(t + 0.5 * h, &(y + k1 * (0.5 * h)));
            let k3 = sys.rhs(t + 0.5 * h, &(y + k2 * (0.5 * h)));
            let k4 = sys.rhs(t + h, &(y + k3 * h));
            y += (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0);
        }
        Ok(y)
    }

    /// Refuses a predictor span (one step's Δt, or a whole run's) that needs more RK4
    /// substeps than [`MAX_OBSERVER_SUBSTEPS`]; `what` names the argument.
    fn check_substeps(&self, span: f64, what: &str) -> Result<()> {
        if self.discretization == Discretization::Zoh {
            return Ok(());
        }
        let n = (span / PREDICTOR_MAX_STEP).ceil();
        ensure(n <= MAX_OBSERVER_SUBSTEPS as f64, || {
            format!(
                "{what} = {span:e} TU needs {n:.3e} predictor substeps of {PREDICTOR_MAX_STEP} TU, \
                 above the limit of {MAX_OBSERVER_SUBSTEPS:.0e} (at most {:e} TU); use a \
                 shorter {what}",
                MAX_OBSERVER_SUBSTEPS as f64 * PREDICTOR_MAX_STEP
            )
        })
    }

    /// Runs over whole arrays. `rho_given` (one per sample) replaces the range solver.
    /// Returns the estimate at each sample time (before that sample's measurement is used)
    /// and what each sample did.
    pub fn run(
        &self,
        x0_hat: &Vector6<f64>,
        t: &[f64],
        ys: &[Vector6<f64>],
        visible: &[(bool, bool)],
        rho_given: Option<&[(f64, f64)]>,
    ) -> Result<(Vec<Vector6<f64>>, Vec<StepInfo>)> {
        self.run_los(x0_hat, t, ys, visible, rho_given, None)
    }

    /// [`Self::run`] with the lines of sight (Earth, Moon; one per sample) a scheduled gain is
    /// evaluated at, e.g. the truth's.
    pub fn run_los(
        &self,
        x0_hat: &Vector6<f64>,
        t: &[f64],
        ys: &[Vector6<f64>],
        visible: &[(bool, bool)],
        rho_given: Option<&[(f64, f64)]>,
        los_given: Option<&[Vector6<f64>]>,
    ) -> Result<(Vec<Vector6<f64>>, Vec<StepInfo>)> {
        let (xs, _, info) = self.run_full(x0_hat, t, ys, visible, (rho_given, los_given))?;
        Ok((xs, info))
    }

    /// [`Self::run_los`] that also returns the acceleration estimates of a compensated
    /// observer ([`compensated`]; zero without), one per sample. They start at zero, the mean
    /// of the Gauss–Markov process.
    pub fn run_full(
        &self,
        x0_hat: &Vector6<f64>,
        t: &[f64],
        ys: &[Vector6<f64>],
        visible: &[(bool, bool)],
        given: GivenInputs<'_>,
    ) -> Result<RunOutput> {
        let n = t.len();
        let mut xs = Vec::with_capacity(n);
        let mut accels = Vec::with_capacity(n);
        let mut info = Vec::with_capacity(n);
        self.run_each(x0_hat, t, ys, visible, given, None, |x, a, s| {
            xs.push(*x);
            accels.push(*a);
            info.push(*s);
        })?;
        Ok((xs, accels, info))
    }

    /// [`Self::run_full`] handing each sample's estimate, acceleration estimate and
    /// [`StepInfo`] to `sink` as it is made, without storing them (a study's metrics are
    /// accumulated from them). `solved`, when given, is the range solver's result on each
    /// sample of `ys` with this observer's [`RangeSettings`], the bodies of `visible` and no
    /// fallback (what the truth records, [`crate::simulation::Truth::ranges`]): the
    /// observer then does not solve the same bearings again (the same numbers).
    #[allow(clippy::too_many_arguments)]
    pub fn run_each(
        &self,
        x0_hat: &Vector6<f64>,
        t: &[f64],
        ys: &[Vector6<f64>],
        visible: &[(bool, bool)],
        (rho_given, los_given): GivenInputs<'_>,
        solved: Option<&[RangeSample]>,
        mut sink: impl FnMut(&Vector6<f64>, &Vector3<f64>, &StepInfo),
    ) -> Result<()> {
        check_samples(t, ys, visible)?;
        let n = t.len();
        if let Some(r) = rho_given {
            ensure(r.len() == n, || {
                format!("need one rho per time, got {n} and {}", r.len())
            })?;
        }
        if let Some(r) = solved {
            ensure(r.len() == n, || {
                format!("need one range sample per time, got {n} and {}", r.len())
            })?;
        }
        if let Some(u) = los_given {
            ensure(u.len() == n, || {
                format!(
                    "need one line-of-sight row per time, got {n} and {}",
                    u.len()
                )
            })?;
            ensure(u.iter().flatten().all(|v| v.is_finite()), || {
                "lines of sight must be finite".to_string()
            })?;
        }
        self.check_estimate(x0_hat)?;
        check_measurements(ys, visible)?;
        if n > 1 {
            self.check_substeps(t[n - 1] - t[0], "the span of t (t[-1] - t[0])")?;
        }
        let mut x = *x0_hat;
        let mut a = Vector3::zeros();
        // The clock gain's observer: one copy without the clock, its L and box set per sample.
        let mut frozen = self.clock.as_ref().map(|c| {
            let mut o = self.clone();
            o.clock = None;
            (c.clone(), o)
        });
        for k in 0..n {
            crate::cancel::check()?;
            let obs = match &mut frozen {
                Some((c, o)) => {
                    o.freeze_at(c, t[k]);
                    &*o
                }
                None => self,
            };
            let s = match (rho_given, solved) {
                (None, Some(r)) => obs.select_solved(&x, &r[k]),
                _ => obs.select_rho(&x, &ys[k], visible[k], rho_given.map(|r| r[k])),
            };
            sink(&x, &a, &s);
            if k + 1 < n {
                let los = los_given.map(|u| &u[k]);
                let dt = t[k + 1] - t[k];
                if obs.dmc.is_some() {
                    (x, a) = obs.step_dmc(&x, &a, &ys[k], visible[k], (s.rho, los), dt)?;
                } else {
                    x = obs.step_los(&x, &ys[k], visible[k], (s.rho, los), dt)?;
                }
                if !x.iter().all(|v| v.is_finite()) {
                    return Err(CoreError::IntegrationFailed {
                        t: t[k + 1],
                        reason: "the estimate diverged".into(),
                    });
                }
            }
        }
        Ok(())
    }
}

/// Ranges and lines of sight given to a run instead of measured (one per sample each).
pub type GivenInputs<'a> = (Option<&'a [(f64, f64)]>, Option<&'a [Vector6<f64>]>);

/// The estimates, the acceleration estimates and what each sample did.
pub type RunOutput = (Vec<Vector6<f64>>, Vec<Vector3<f64>>, Vec<StepInfo>);

/// The exact ZOH step of the sub-system on `idx` (N of the D states): [x̂⁺; 1] =
/// exp([F g; 0 0]Δt) [x; 1], by [`expm_affine`] (the numbers of the assembled (N+1)-square
/// exponential); `None` for x = 0.
#[inline]
pub(crate) fn zoh_block<const D: usize, const N: usize>(
    f: &SMatrix<f64, D, D>,
    g: &SVector<f64, D>,
    x: Option<&SVector<f64, D>>,
    idx: &[usize; N],
    dt: f64,
    out: &mut SVector<f64, D>,
) -> Option<()> {
    let mut a = SMatrix::<f64, N, N>::zeros();
    let mut b = SVector::<f64, N>::zeros();
    for (i, &si) in idx.iter().enumerate() {
        for (j, &sj) in idx.iter().enumerate() {
            a[(i, j)] = f[(si, sj)] * dt;
        }
        b[i] = g[si] * dt;
    }
    let Some(x) = x else {
        // From x = 0 (the predictor's correction) only φ is needed: its Taylor series on the
        // vector where it converges without cancellation, else the Padé method.
        let phi = phi1_taylor(&a, &b).or_else(|| expm_affine_phi(&a, &b))?;
        for (i, &si) in idx.iter().enumerate() {
            out[si] = phi[i];
        }
        return Some(());
    };
    let (e, phi) = expm_affine(&a, &b)?;
    for (i, &si) in idx.iter().enumerate() {
        let mut acc = phi[i];
        for (j, &sj) in idx.iter().enumerate() {
            acc += e[(i, j)] * x[sj];
        }
        out[si] = acc;
    }
    Some(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::Cr3bp;
    use crate::integration::{solve_dop853, OdeSystem, Tolerances};

    /// The observer ODE with everything held, integrated directly.
    struct Held<'a> {
        obs: &'a HinfObserver,
        y: Vector6<f64>,
        rho: (f64, f64),
    }
    impl OdeSystem<6> for Held<'_> {
        fn rhs(&self, _t: f64, x: &Vector6<f64>) -> Vector6<f64> {
            let m = &self.obs.model;
            let th = m.theta(self.rho.0, self.rho.1);
            (m.a(&th) + self.obs.l * m.c_y(&th)) * x
                - self.obs.l * (self.y - m.d(self.rho.0, self.rho.1))
                + m.b(self.rho.0, self.rho.1)
        }
    }

    fn slow_gain(structured: bool) -> Matrix6<f64> {
        // A slow, stabilizing gain with the decoupled structure (and a coupled variant).
        let mut l = Matrix6::zeros();
        for i in 0..3 {
            l[(i, i)] = 2.0;
            l[(i + 3, i)] = 3.0;
            l[(i, i + 3)] = 1.0;
        }
        if !structured {
            l[(2, 0)] = 0.1;
        }
        l
    }

    #[test]
    fn exact_step_matches_direct_integration() {
        let sys = Cr3bp::new(0.01215).unwrap();
        let x = Vector6::new(1.0295, 0.001, -0.1868, 0.001, -0.119, 0.0);
        let y = crate::sensing::measurement_unchecked(
            &sys,
            &Vector6::new(1.0296, 0.0, -0.1867, 0.0, -0.12, 0.0),
        );
        let rho = sys.ranges(&x);
        for structured in [true, false] {
            let mut obs = HinfObserver::new(
                LpvModel::paper(),
                slow_gain(structured),
                RangeSettings::default(),
                None,
            )
            .unwrap();
            obs.discretization = Discretization::Zoh;
            assert_eq!(obs.is_structured(), structured);
            let dt = 0.05;
            let step = obs.step(&x, &y, (true, true), rho, dt).unwrap();
            let tol = Tolerances {
                rtol: 1e-13,
                atol: 1e-14,
                ..Default::default()
            };
            let held = Held { obs: &obs, y, rho };
            let direct = solve_dop853(&held, 0.0, x, dt, &tol, Some(&[dt]), &[], &sys).unwrap();
            assert!(
                (step - direct.y[0]).amax() < 1e-12,
                "{structured}: {}",
                (step - direct.y[0]).amax()
            );
        }
    }

    #[test]
    fn hidden_channel_is_not_used_nan_is_missing_and_bad_input_is_an_error() {
        let obs = HinfObserver::new(
            LpvModel::paper(),
            slow_gain(true),
            RangeSettings::default(),
            None,
        )
        .unwrap();
        let x = Vector6::new(1.0295, 0.0, -0.1868, 0.0, -0.119, 0.0);
        let mut y = Vector6::repeat(0.5);
        let a = obs.step(&x, &y, (true, false), (1.0, 0.1), 0.01).unwrap();
        y[4] = f64::NAN;
        let b = obs.step(&x, &y, (true, false), (1.0, 0.1), 0.01).unwrap();
        assert_eq!(a, b);
        // A NaN on a body flagged visible is a missing measurement: as if it were hidden.
        let c = obs.step(&x, &y, (true, true), (1.0, 0.1), 0.01).unwrap();
        assert_eq!(a, c);
        assert!(obs.step(&x, &y, (true, false), (-1.0, 0.1), 0.01).is_err());
        assert!(obs.step(&x, &y, (true, false), (1.0, 0.1), 0.0).is_err());
    }

    /// With one body hidden, `Predict` is the step with both hidden (no correction) and
    /// `Partial` corrects with the visible body's columns only.
    #[test]
    fn one_body_policies() {
        let mut obs = HinfObserver::new(
            LpvModel::paper(),
            slow_gain(true),
            RangeSettings::default(),
            None,
        )
        .unwrap();
        let x = Vector6::new(1.0295, 0.0, -0.1868, 0.0, -0.119, 0.0);
        let y = Vector6::new(0.9, 0.0, -0.2, 0.02, 0.0, -0.99);
        let rho = (1.05, 0.19);
        let none = obs.step(&x, &y, (false, false), rho, 0.01).unwrap();
        assert_eq!(obs.one_body, OneBody::Predict);
        for vis in [(true, false), (false, true)] {
            assert_eq!(obs.step(&x, &y, vis, rho, 0.01).unwrap(), none);
        }
        obs.one_body = OneBody::Partial;
        let earth = obs.step(&x, &y, (true, false), rho, 0.01).unwrap();
        let moon = obs.step(&x, &y, (false, true), rho, 0.01).unwrap();
        assert!((earth - none).amax() > 1e-6 && (moon - none).amax() > 1e-6);
        // Partial with the Moon hidden is the full step with the Moon's columns zeroed.
        let mut l = slow_gain(true);
        l.columns_mut(3, 3).fill(0.0);
        let zeroed = HinfObserver::new(LpvModel::paper(), l, RangeSettings::default(), None)
            .unwrap()
            .step(&x, &y, (true, true), rho, 0.01)
            .unwrap();
        assert!((earth - zeroed).amax() < 1e-15);
        assert!(<OneBody as crate::options::Choice>::parse("one_body", "both").is_err());
    }
}
