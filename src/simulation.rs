//! Truth simulation of the paper's scenario: the CR3BP driven by a process disturbance d(t)
//! held over each sample interval, line-of-sight measurements with noise and visibility gaps,
//! and the closed-form ranges from the noisy bearings.
//!
//! Per sample k (times t_k = k Δt) and in this order, from one generator per run (`Rng`
//! stream (seed, run)): six normals drive the bearing noise of sample k (also for a hidden
//! body, so that visibility never shifts the stream), then three draws give the disturbance
//! held on [t_k, t_{k+1}). The trajectory between samples is integrated with the
//! disturbance as a constant acceleration (paper eq. `lft_system`, x' = f(x) + B_w d): for the
//! CR3BP truth by one Taylor step per interval exact to double precision (`fly_cr3bp`), for
//! the other truths by DOP853 at the configured tolerances.
//!
//! Beyond the filters' model (all off by default; the nominal run is bit-identical to one
//! without them):
//! - the truth's vector field f may be the bicircular four-body problem and carry an unmodeled
//!   acceleration ([`crate::truth`]): x' = f_truth(t, x) + B_w d;
//! - measurement faults ([`crate::sensing::faults`]): a LOS bias applied to the true
//!   directions before the noise, Student-t noise, dropped samples, drawn from the faults' own
//!   generator so the main stream's layout above never changes;
//! - Earth-outage windows (visibility bit `EARTH_OUTAGE`).

use nalgebra::{Vector3, Vector6};

use crate::dynamics::Cr3bp;
use crate::ephemeris::truth::{EphemerisTruth, ForcedEphemeris, TruthSample};
use crate::error::{ensure, Result};
use crate::integration::taylor::Jet;
use crate::integration::{self, OdeSystem, Tolerances};
use crate::random::Rng;
use crate::sensing::faults::{FaultDraw, MeasurementFaults, FAULT_STREAM};
use crate::sensing::measurement_unchecked;
use crate::sensing::noise::{next_driving, noisy_row, GaussMarkov, NoiseMode, NoiseModel};
use crate::sensing::range::{solve_sample, RangeSample, RangeSettings};
use crate::sensing::visibility::{
    visibility_code, visibility_code_in, VisibilitySettings, DROPPED, EARTH_HIDDEN, MOON_HIDDEN,
};
use crate::truth::{TruthDynamics, TruthModel};

/// The distribution of the process disturbance, per component, held over each interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ProcessNoise {
    /// No disturbance.
    None,
    /// Uniform on [−a, a] (the paper: a = 0.01); standard deviation a/√3.
    Uniform {
        /// Half-width a.
        half_width: f64,
    },
    /// Gaussian with standard deviation σ.
    Gaussian {
        /// σ.
        sigma: f64,
    },
}

/// The disturbance's distribution by name, its level apart ([`ProcessNoise::new`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProcessKind {
    /// Uniform on [−a, a].
    Uniform,
    /// Gaussian.
    Gaussian,
    /// No disturbance.
    None,
}

impl crate::options::Choice for ProcessKind {
    const CHOICES: &'static [(&'static str, Self)] = &[
        ("uniform", ProcessKind::Uniform),
        ("gaussian", ProcessKind::Gaussian),
        ("none", ProcessKind::None),
    ];
}

impl ProcessNoise {
    /// The disturbance of this kind: `level` is the half-width a (uniform) or σ (Gaussian),
    /// and is not used for [`ProcessKind::None`].
    pub fn new(kind: ProcessKind, level: f64) -> Self {
        match kind {
            ProcessKind::Uniform => ProcessNoise::Uniform { half_width: level },
            ProcessKind::Gaussian => ProcessNoise::Gaussian { sigma: level },
            ProcessKind::None => ProcessNoise::None,
        }
    }

    /// Per-component standard deviation.
    pub fn sigma(&self) -> f64 {
        match *self {
            ProcessNoise::None => 0.0,
            ProcessNoise::Uniform { half_width } => half_width / 3f64.sqrt(),
            ProcessNoise::Gaussian { sigma } => sigma,
        }
    }

    fn validate(&self) -> Result<()> {
        let v = match *self {
            ProcessNoise::None => 0.0,
            ProcessNoise::Uniform { half_width } => half_width,
            ProcessNoise::Gaussian { sigma } => sigma,
        };
        ensure(v.is_finite() && v >= 0.0, || {
            format!("process noise level must be finite and >= 0, got {v}")
        })
    }

    #[inline]
    fn draw(&self, rng: &mut Rng) -> Vector3<f64> {
        match *self {
            ProcessNoise::None => {
                // Keep the stream's layout the same whatever the distribution.
                rng.uniform();
                rng.uniform();
                rng.uniform();
                Vector3::zeros()
            }
            ProcessNoise::Uniform { half_width } => Vector3::new(
                half_width * (2.0 * rng.uniform() - 1.0),
                half_width * (2.0 * rng.uniform() - 1.0),
                half_width * (2.0 * rng.uniform() - 1.0),
            ),
            ProcessNoise::Gaussian { sigma } => Vector3::new(
                sigma * rng.normal(),
                sigma * rng.normal(),
                sigma * rng.normal(),
            ),
        }
    }
}

/// The CR3BP with a constant extra acceleration (the held disturbance): the filters' model of
/// the truth, and the truth itself when [`SimulationConfig::truth`] is the CR3BP.
#[derive(Debug, Clone, Copy)]
pub struct Forced<'a> {
    /// The dynamics.
    pub sys: &'a Cr3bp,
    /// The acceleration added to (ẍ, ÿ, z̈).
    pub accel: Vector3<f64>,
}

impl OdeSystem<6> for Forced<'_> {
    #[inline]
    fn rhs(&self, _t: f64, y: &Vector6<f64>) -> Vector6<f64> {
        let mut f = self.sys.eom(y);
        f[3] += self.accel[0];
        f[4] += self.accel[1];
        f[5] += self.accel[2];
        f
    }
}

/// Everything a truth run needs.
#[derive(Debug, Clone)]
pub struct SimulationConfig {
    /// Initial true state.
    pub x0: Vector6<f64>,
    /// Length of the run (TU).
    pub duration: f64,
    /// Sample interval Δt (TU).
    pub dt: f64,
    /// The process disturbance.
    pub process: ProcessNoise,
    /// Bearing-noise weights.
    pub noise: NoiseModel,
    /// How the noise is applied.
    pub mode: NoiseMode,
    /// Gauss–Markov correlation of the noise at Δt, if any.
    pub correlation: Option<GaussMarkov>,
    /// What hides what.
    pub visibility: VisibilitySettings,
    /// Range-solver settings (no fallback: the truth records what the bearings give).
    pub range: RangeSettings,
    /// Integrator tolerances between samples (the CR3BP truth's one Taylor step is exact to
    /// double precision, below any of them; they apply to its fallback and the other truths).
    pub tol: Tolerances,
    /// The truth's dynamics beyond the CR3BP (default: none).
    pub truth: TruthModel,
    /// Measurement faults (default: none).
    pub faults: MeasurementFaults,
    /// Fly the ephemeris instead of the CR3BP (default: `None`; module notes of
    /// [`crate::ephemeris::truth`]). Excludes a bicircular Sun and unmodeled accelerations.
    pub ephemeris: Option<EphemerisTruth>,
}

impl SimulationConfig {
    /// Number of samples: t_k = k Δt for k = 0 … ⌊duration/Δt⌋ (a final partial interval is
    /// dropped).
    pub fn n_samples(&self) -> usize {
        // The small slack keeps duration = n·Δt from losing its last sample to roundoff.
        (self.duration / self.dt * (1.0 + 1e-12)).floor() as usize + 1
    }

    /// The truth's state at t = 0, what [`simulate`] reports first: x₀ itself for the CR3BP
    /// and bicircular truths; for the ephemeris truth x₀ read in the pulsating frame at the
    /// epoch and reported on the samples' clock (its velocity is n times x₀'s, n the mean
    /// motion at the real distance; [`crate::ephemeris::truth`]). The filters' initial
    /// estimates are made from it ([`crate::trade::initial_estimate`]).
    pub fn first_state(&self) -> Result<Vector6<f64>> {
        match &self.ephemeris {
            None => Ok(self.x0),
            Some(e) => {
                let xi = e.to_inertial(0.0, &self.x0)?;
                Ok(e.sample(&e.geometry()?, &self.visibility, 0.0, &xi)?.state)
            }
        }
    }

    /// Checks the configuration against the dynamics.
    pub fn validate(&self, sys: &Cr3bp) -> Result<()> {
        sys.check_state(&self.x0)?;
        ensure(self.duration.is_finite() && self.duration > 0.0, || {
            format!(
                "duration must be positive and finite, got {}",
                self.duration
            )
        })?;
        ensure(
            self.dt.is_finite() && self.dt > 0.0 && self.dt <= self.duration,
            || {
                format!(
                    "dt must be positive, finite and at most the duration, got {}",
                    self.dt
                )
            },
        )?;
        ensure(self.duration / self.dt <= 5e7, || {
            format!(
                "{} samples is too many (duration / dt)",
                self.duration / self.dt
            )
        })?;
        crate::limits::ensure_output_fits(
            self.duration / self.dt + 1.0,
            TRUTH_SAMPLE_BYTES,
            &format!(
                "a truth run of duration / dt = {} / {} samples",
                self.duration, self.dt
            ),
            "use a shorter duration or a longer dt",
        )?;
        self.process.validate()?;
        self.visibility.validate()?;
        self.truth.validate()?;
        if let Some(e) = &self.ephemeris {
            ensure(self.truth.is_cr3bp(), || {
                "the ephemeris truth carries its own Sun: no bicircular Sun or unmodeled \
                 acceleration on top of it"
                    .to_string()
            })?;
            e.validate(self.duration)?;
        }
        self.faults.validate()?;
        self.tol.validate()
    }
}

/// Bytes a [`Truth`] holds per sample (the output cap counts them).
pub(crate) const TRUTH_SAMPLE_BYTES: usize = std::mem::size_of::<f64>()
    + 2 * std::mem::size_of::<Vector6<f64>>()
    + std::mem::size_of::<Vector3<f64>>()
    + std::mem::size_of::<u8>()
    + std::mem::size_of::<(f64, f64)>()
    + std::mem::size_of::<RangeSample>();

/// A truth run, one entry per sample.
#[derive(Debug, Clone, Default)]
pub struct Truth {
    /// Sample times.
    pub t: Vec<f64>,
    /// True states at the samples.
    pub states: Vec<Vector6<f64>>,
    /// Disturbance held on [t_k, t_{k+1}) (one fewer than samples).
    pub process: Vec<Vector3<f64>>,
    /// Noisy measurements y_m (with any faults); a hidden body's three components are NaN.
    pub measurements: Vec<Vector6<f64>>,
    /// Visibility codes (bits of `sensing::visibility`).
    pub visibility: Vec<u8>,
    /// Nominal noise weights (W₁, W₂) at the true ranges (before any Student-t scale).
    pub sigmas: Vec<(f64, f64)>,
    /// The range solver on the noisy bearings (no fallback).
    pub ranges: Vec<RangeSample>,
    /// The solver's settings of `ranges`.
    pub range_settings: RangeSettings,
}

impl Truth {
    /// Empties every vector, keeping its memory, with room for `n` samples.
    fn clear(&mut self, n: usize, range_settings: RangeSettings) {
        fn reset<T>(v: &mut Vec<T>, n: usize) {
            v.clear();
            v.reserve(n);
        }
        reset(&mut self.t, n);
        reset(&mut self.states, n);
        reset(&mut self.process, n.saturating_sub(1));
        reset(&mut self.measurements, n);
        reset(&mut self.visibility, n);
        reset(&mut self.sigmas, n);
        reset(&mut self.ranges, n);
        self.range_settings = range_settings;
    }
}

/// The CR3BP truth's flight from (t, x) to t1 with the disturbance `d` held: one Taylor step
/// exact to double precision ([`Jet::flow_forced`]; cheaper than a DOP853 step, whose 8th
/// order needs 12 evaluations of the vector field where 4 … 7 Taylor orders reach the
/// state's rounding), or DOP853 at `tol` when the interval is longer than `tol.max_step` or
/// too long for one such step.
fn fly_cr3bp(
    sys: &Cr3bp,
    jet: &mut Jet,
    t: f64,
    x: &Vector6<f64>,
    d: &Vector3<f64>,
    t1: f64,
    tol: &Tolerances,
) -> Result<Vector6<f64>> {
    let h = t1 - t;
    let taylor = if h.abs() <= tol.max_step {
        jet.flow_forced(sys, x, d, h)
    } else {
        None
    };
    taylor_or_dop853(sys, t, x, d, t1, tol, taylor)
}

/// The Taylor step's result, or DOP853 at `tol` from (t, x) to t1 with `d` held where it
/// declined ([`fly_cr3bp`]'s fallback, and the lockstep group's).
fn taylor_or_dop853(
    sys: &Cr3bp,
    t: f64,
    x: &Vector6<f64>,
    d: &Vector3<f64>,
    t1: f64,
    tol: &Tolerances,
    taylor: Option<Vector6<f64>>,
) -> Result<Vector6<f64>> {
    match taylor {
        Some(y) => Ok(y),
        None => integration::flow_dop853(&Forced { sys, accel: *d }, t, x, t1, tol, sys),
    }
}

/// Simulates one run with generator stream (seed, run).
pub fn simulate(sys: &Cr3bp, cfg: &SimulationConfig, seed: u64, run: u64) -> Result<Truth> {
    let mut out = Truth::default();
    simulate_into(sys, cfg, seed, run, &mut out)?;
    Ok(out)
}

/// [`simulate`] into `out`, whose vectors are cleared and reused (a study's worker keeps one
/// truth across its runs: no allocation once they have grown to a run's length).
pub fn simulate_into(
    sys: &Cr3bp,
    cfg: &SimulationConfig,
    seed: u64,
    run: u64,
    out: &mut Truth,
) -> Result<()> {
    cfg.validate(sys)?;
    let n = cfg.n_samples();
    let mut draws = Draws::new(seed, run);
    out.clear(n, cfg.range);
    let mut jet = Jet::new();
    let mut x = cfg.x0;
    // The ephemeris truth flies the inertial state `xi` and is seen in its rotating frame,
    // whose geometry is a CR3BP with the ephemeris's μ.
    let eph_geometry = cfg.ephemeris.as_ref().map(|e| e.geometry()).transpose()?;
    let geometry = eph_geometry.as_ref().unwrap_or(sys);
    let mut xi = match &cfg.ephemeris {
        Some(e) => e.to_inertial(0.0, &x)?,
        None => Vector6::zeros(),
    };
    for k in 0..n {
        crate::cancel::check()?;
        let t = k as f64 * cfg.dt;
        let sample = match &cfg.ephemeris {
            Some(e) => {
                let s = e.sample(geometry, &cfg.visibility, t, &xi)?;
                x = s.state;
                Some(s)
            }
            None => None,
        };
        observe(sys, geometry, cfg, sample.as_ref(), k, &x, &mut draws, out)?;
        // Disturbance and flight to the next sample.
        if k + 1 < n {
            let d = cfg.process.draw(&mut draws.rng);
            let t1 = (k + 1) as f64 * cfg.dt;
            if let (Some(e), Some(s)) = (&cfg.ephemeris, &sample) {
                let forced = ForcedEphemeris {
                    model: e.model(),
                    // d is an acceleration of the rotating frame, whose unit of length is l.
                    accel: s.frame.c * d * s.frame.l,
                };
                xi = integration::flow_dop853(&forced, t, &xi, t1, &cfg.tol, sys)?;
                out.process.push(d);
                continue;
            }
            x = if cfg.truth.is_cr3bp() {
                fly_cr3bp(sys, &mut jet, t, &x, &d, t1, &cfg.tol)?
            } else {
                let field = TruthDynamics {
                    sys,
                    model: &cfg.truth,
                    clock: &cfg.visibility,
                    held: d,
                };
                integration::flow_dop853(&field, t, &x, t1, &cfg.tol, sys)?
            };
            out.process.push(d);
        }
    }
    Ok(())
}

/// Runs `runs` (streams (seed, run)) into `outs`, one truth per run, advanced in lockstep:
/// each sample interval's flights are one batch of Taylor steps
/// ([`integration::flow_taylor_each`], [`integration::LANES`] at a time) instead of one step
/// per run. Each run's truth, and its error if it fails, is [`simulate_into`]'s to the bit
/// (the batch is the one-by-one step to the bit, and every run draws from its own streams in
/// the same order); a run that fails stops there and the others go on. Truths other than the
/// CR3BP's (bicircular, unmodeled, ephemeris: DOP853 between samples), and groups too small
/// for a batch to pay ([`integration::MIN_BATCH`]), are simulated one by one.
///
/// # Panics
/// If `runs` and `outs` differ in length (the caller's own arrays).
pub fn simulate_group_into(
    sys: &Cr3bp,
    cfg: &SimulationConfig,
    seed: u64,
    runs: &[u64],
    outs: &mut [Truth],
) -> Vec<Result<()>> {
    assert_eq!(runs.len(), outs.len());
    if !cfg.truth.is_cr3bp() || cfg.ephemeris.is_some() || runs.len() < integration::MIN_BATCH {
        let each = runs.iter().zip(outs.iter_mut());
        return each
            .map(|(&run, out)| simulate_into(sys, cfg, seed, run, out))
            .collect();
    }
    if let Err(e) = cfg.validate(sys) {
        return vec![Err(e); runs.len()];
    }
    let n = cfg.n_samples();
    let mut status: Vec<Result<()>> = vec![Ok(()); runs.len()];
    let mut draws: Vec<Draws> = runs.iter().map(|&run| Draws::new(seed, run)).collect();
    let mut xs = vec![cfg.x0; runs.len()];
    for out in outs.iter_mut() {
        out.clear(n, cfg.range);
    }
    // The live runs' states and disturbances of one interval, gathered for the batch.
    let (mut x0, mut a0, mut flown) = (Vec::new(), Vec::new(), Vec::new());
    let mut live = Vec::with_capacity(runs.len());
    for k in 0..n {
        if let Err(e) = crate::cancel::check() {
            for s in status.iter_mut().filter(|s| s.is_ok()) {
                *s = Err(e.clone());
            }
            break;
        }
        let t = k as f64 * cfg.dt;
        live.clear();
        for (i, out) in outs.iter_mut().enumerate() {
            if status[i].is_ok() {
                status[i] = observe(sys, sys, cfg, None, k, &xs[i], &mut draws[i], out);
                if status[i].is_ok() {
                    live.push(i);
                }
            }
        }
        if live.is_empty() {
            break;
        }
        if k + 1 == n {
            continue;
        }
        let t1 = (k + 1) as f64 * cfg.dt;
        x0.clear();
        a0.clear();
        for &i in &live {
            x0.push(xs[i]);
            a0.push(cfg.process.draw(&mut draws[i].rng));
        }
        // `fly_cr3bp`'s step, batched: the same h, the same test of `max_step`.
        flown.clear();
        flown.resize(live.len(), None);
        integration::flow_taylor_each(sys, &x0, &a0, 0.0, t1 - t, cfg.tol.max_step, &mut flown);
        for (j, &i) in live.iter().enumerate() {
            // As `simulate_into`, the disturbance is recorded once its flight has succeeded.
            match taylor_or_dop853(sys, t, &x0[j], &a0[j], t1, &cfg.tol, flown[j]) {
                Ok(y) => {
                    xs[i] = y;
                    outs[i].process.push(a0[j]);
                }
                Err(e) => status[i] = Err(e),
            }
        }
    }
    status
}

/// A run's generators (module notes): the main stream (bearing noise, then the disturbance,
/// per sample), the faults' own stream, and the noise's driving vector.
struct Draws {
    rng: Rng,
    fault_rng: Rng,
    g: Vector6<f64>,
}

impl Draws {
    fn new(seed: u64, run: u64) -> Self {
        Self {
            rng: Rng::stream(seed, run),
            fault_rng: Rng::derived(seed, run, FAULT_STREAM),
            g: Vector6::zeros(),
        }
    }
}

/// Sample k of a run at the true state `x`: its measurement with noise and faults, its
/// visibility code, σ pair and range solve, pushed onto `out` (with t and x). `geometry` is
/// the CR3BP the bearings are taken in (the ephemeris's rotating frame for `sample`, else
/// `sys`). Fails when the trajectory is inside a primary.
#[allow(clippy::too_many_arguments)]
fn observe(
    sys: &Cr3bp,
    geometry: &Cr3bp,
    cfg: &SimulationConfig,
    sample: Option<&TruthSample>,
    k: usize,
    x: &Vector6<f64>,
    draws: &mut Draws,
    out: &mut Truth,
) -> Result<()> {
    const NOMINAL_DRAW: FaultDraw = FaultDraw {
        dropped: false,
        scale: (1.0, 1.0),
    };
    let t = k as f64 * cfg.dt;
    let (r1, r2) = match sample {
        // Physical ranges in DU: the rotating frame's unit is the real distance l.
        Some(s) => {
            let (a, b) = geometry.ranges(x);
            (a * s.frame.l, b * s.frame.l)
        }
        None => sys.ranges(x),
    };
    ensure(
        r1 > cfg.visibility.earth_radius && r2 > cfg.visibility.moon_radius,
        || format!("the trajectory hits a primary before t = {t} (r1 = {r1}, r2 = {r2})"),
    )?;
    let (s1, s2) = cfg.noise.sigmas(r1, r2)?;
    next_driving(&mut draws.g, k, cfg.correlation, &mut draws.rng);
    let fault = if cfg.faults.is_random() {
        cfg.faults.draw(&mut draws.fault_rng)
    } else {
        NOMINAL_DRAW
    };
    let mut y = measurement_unchecked(geometry, x);
    cfg.faults.apply_bias(&mut y);
    noisy_row(
        y.as_mut_slice(),
        s1 * fault.scale.0,
        s2 * fault.scale.1,
        &draws.g,
        cfg.mode,
    );
    let mut code = match sample {
        Some(s) => visibility_code_in(&s.geometry, &cfg.visibility, t, x),
        None => visibility_code(sys, &cfg.visibility, t, x),
    };
    if fault.dropped {
        code |= DROPPED;
    }
    let visible = (code & EARTH_HIDDEN == 0, code & MOON_HIDDEN == 0);
    if !visible.0 {
        y.fixed_rows_mut::<3>(0).fill(f64::NAN);
    }
    if !visible.1 {
        y.fixed_rows_mut::<3>(3).fill(f64::NAN);
    }
    out.ranges.push(solve_sample(&y, &cfg.range, visible, None));
    out.t.push(t);
    out.states.push(*x);
    out.measurements.push(y);
    out.visibility.push(code);
    out.sigmas.push((s1, s2));
    Ok(())
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::model::RangeBox;
    use crate::sensing::noise::ARCSEC;

    fn config() -> SimulationConfig {
        SimulationConfig {
            x0: Vector6::new(1.02950089, 0.0, -0.18680810, 0.0, -0.11898000, 0.0),
            duration: 0.1,
            dt: 0.001,
            process: ProcessNoise::Uniform { half_width: 0.01 },
            noise: NoiseModel::range_linear(50.0 * ARCSEC, 500.0 * ARCSEC, RangeBox::PAPER, true)
                .unwrap(),
            mode: NoiseMode::Additive,
            correlation: None,
            visibility: VisibilitySettings::default(),
            range: RangeSettings::default(),
            tol: Tolerances::default(),
            truth: TruthModel::default(),
            faults: MeasurementFaults::default(),
            ephemeris: None,
        }
    }

    /// The lockstep group is each run simulated alone, to the bit: with dropped samples (the
    /// faults' stream), with the batch's DOP853 fallback (`max_step` below Δt) and that
    /// fallback failing, and with runs that fail (a Moon radius between the runs' closest
    /// approaches), whose error and records are the one run's and which do not stop the
    /// others.
    #[test]
    fn a_group_is_its_runs_one_by_one() {
        let sys = Cr3bp::new(0.01215).unwrap();
        let runs = [3, 0, 7, 11, 5, 2, 9, 4, 8, 1];
        let check = |cfg: &SimulationConfig, runs: &[u64]| {
            let mut outs = vec![Truth::default(); runs.len()];
            // Reused buffers hold an earlier, longer group's samples.
            let mut long = cfg.clone();
            long.duration *= 1.5;
            simulate_group_into(&sys, &long, 1, runs, &mut outs);
            let status = simulate_group_into(&sys, cfg, 1, runs, &mut outs);
            let mut failed = 0;
            for ((&run, st), out) in runs.iter().zip(&status).zip(&outs) {
                let mut alone = Truth::default();
                let expected = simulate_into(&sys, cfg, 1, run, &mut alone);
                assert_eq!(st, &expected, "run {run}");
                failed += st.is_err() as usize;
                assert_eq!(out.states, alone.states, "run {run}");
                assert_eq!(out.process, alone.process, "run {run}");
                assert_eq!(out.visibility, alone.visibility, "run {run}");
                assert_eq!(out.t, alone.t, "run {run}");
                assert_eq!(out.sigmas, alone.sigmas, "run {run}");
                let same_ranges = out.ranges.len() == alone.ranges.len()
                    && out.ranges.iter().zip(&alone.ranges).all(|(a, b)| {
                        a.r1.to_bits() == b.r1.to_bits() && a.r2.to_bits() == b.r2.to_bits()
                    });
                assert!(same_ranges, "run {run}");
                // Hidden components are NaN: compare bits.
                let bits = |v: &[Vector6<f64>]| -> Vec<u64> {
                    v.iter()
                        .flat_map(|y| y.iter().map(|c| c.to_bits()))
                        .collect()
                };
                assert_eq!(
                    bits(&out.measurements),
                    bits(&alone.measurements),
                    "run {run}"
                );
            }
            failed
        };
        let mut cfg = config();
        cfg.faults.dropout_probability = 0.3;
        assert_eq!(check(&cfg, &runs), 0);
        assert_eq!(check(&cfg, &runs[..5]), 0);
        let mut slow = config();
        slow.tol.max_step = 0.5 * slow.dt;
        assert_eq!(check(&slow, &runs[..4]), 0);
        // The fallback failing (too few steps allowed) fails every run at its first flight,
        // with the single run's error and records.
        slow.tol.max_steps = 1;
        assert_eq!(check(&slow, &runs[..4]), 4);
        // The runs' closest approaches to the Moon differ by their disturbances.
        let mut hits = config();
        hits.visibility.moon_radius = moon_radius_failing_half(&sys, &hits, 1, &runs);
        assert_eq!(check(&hits, &runs), 5);
    }

    /// A Moon radius between the runs' closest approaches to the Moon (which their
    /// disturbances make differ): with it, the half of `runs` (an even number) that comes
    /// closest fails, the other half does not.
    pub(crate) fn moon_radius_failing_half(
        sys: &Cr3bp,
        cfg: &SimulationConfig,
        seed: u64,
        runs: &[u64],
    ) -> f64 {
        let mut closest: Vec<f64> = runs
            .iter()
            .map(|&run| {
                let tr = simulate(sys, cfg, seed, run).unwrap();
                let r2 = tr.states.iter().map(|x| sys.ranges(x).1);
                r2.fold(f64::INFINITY, f64::min)
            })
            .collect();
        closest.sort_by(f64::total_cmp);
        let h = runs.len() / 2;
        assert!(runs.len().is_multiple_of(2) && closest[h - 1] < closest[h]);
        0.5 * (closest[h - 1] + closest[h])
    }

    #[test]
    fn same_seed_same_run_and_streams_differ() {
        let sys = Cr3bp::new(0.01215).unwrap();
        let a = simulate(&sys, &config(), 7, 0).unwrap();
        let b = simulate(&sys, &config(), 7, 0).unwrap();
        let c = simulate(&sys, &config(), 7, 1).unwrap();
        assert_eq!(a.t.len(), 101);
        assert_eq!(a.states, b.states);
        assert_eq!(a.measurements, b.measurements);
        assert_ne!(a.measurements, c.measurements);
        for d in &a.process {
            assert!(d.amax() <= 0.01);
        }
    }

    #[test]
    fn without_noise_the_truth_is_the_cr3bp() {
        let sys = Cr3bp::new(0.01215).unwrap();
        let mut cfg = config();
        cfg.process = ProcessNoise::None;
        cfg.noise = NoiseModel::constant(0.0, 0.0).unwrap();
        let tr = simulate(&sys, &cfg, 1, 0).unwrap();
        let tol = Tolerances::default();
        let direct =
            integration::solve_dop853(&sys, 0.0, cfg.x0, 0.1, &tol, Some(&[0.1]), &[], &sys)
                .unwrap();
        assert!((tr.states[100] - direct.y[0]).amax() < 1e-11);
        let y = measurement_unchecked(&sys, &tr.states[50]);
        assert_eq!(tr.measurements[50], y);
        let (r1, r2) = sys.ranges(&tr.states[50]);
        assert!((tr.ranges[50].r1 - r1).abs() < 1e-12 && (tr.ranges[50].r2 - r2).abs() < 1e-12);
    }

    #[test]
    fn faults_leave_the_main_stream_alone() {
        let sys = Cr3bp::new(0.01215).unwrap();
        let nominal = simulate(&sys, &config(), 5, 2).unwrap();
        let mut cfg = config();
        cfg.faults.dropout_probability = 0.3;
        let dropped = simulate(&sys, &cfg, 5, 2).unwrap();
        // Same trajectory and disturbance; the kept samples are the nominal ones bit for bit.
        assert_eq!(nominal.states, dropped.states);
        assert_eq!(nominal.process, dropped.process);
        let mut n_dropped = 0;
        for k in 0..nominal.t.len() {
            if dropped.visibility[k] & DROPPED != 0 {
                n_dropped += 1;
                assert!(dropped.measurements[k].iter().all(|v| v.is_nan()));
            } else {
                assert_eq!(dropped.measurements[k], nominal.measurements[k]);
            }
        }
        // Binomial(101, 0.3): mean 30.3, standard deviation 4.6.
        assert!((10..=51).contains(&n_dropped), "{n_dropped}");
        // Student-t noise changes the noise, not the trajectory; the bias shows in every
        // sample as a turn of the true direction.
        cfg.faults = MeasurementFaults {
            student_t_dof: Some(4.0),
            bias: Some((crate::dynamics::Body::Earth, 100.0 * ARCSEC)),
            dropout_probability: 0.0,
        };
        let t = simulate(&sys, &cfg, 5, 2).unwrap();
        assert_eq!(nominal.states, t.states);
        assert_ne!(nominal.measurements[1], t.measurements[1]);
        // Without noise the bias is all that is left.
        cfg.noise = NoiseModel::constant(0.0, 0.0).unwrap();
        let b = simulate(&sys, &cfg, 5, 2).unwrap();
        for k in [0, 50, 100] {
            let y = measurement_unchecked(&sys, &b.states[k]);
            let e_true = y.fixed_rows::<3>(0).into_owned();
            let e_meas = b.measurements[k].fixed_rows::<3>(0).into_owned();
            assert!((e_true.dot(&e_meas).acos() - 100.0 * ARCSEC).abs() < 1e-12);
            assert_eq!(b.measurements[k].fixed_rows::<3>(3), y.fixed_rows::<3>(3));
        }
    }

    #[test]
    fn bicircular_truth_without_sun_mass_is_the_cr3bp_truth() {
        use crate::truth::{Bicircular, Unmodeled};
        let sys = Cr3bp::new(0.01215).unwrap();
        let nominal = simulate(&sys, &config(), 9, 0).unwrap();
        let mut cfg = config();
        cfg.truth = TruthModel {
            sun: Some(Bicircular {
                sun_mass: 0.0,
                ..Default::default()
            }),
            unmodeled: Unmodeled::None,
        };
        let massless = simulate(&sys, &cfg, 9, 0).unwrap();
        for (a, b) in nominal.states.iter().zip(&massless.states) {
            assert!((a - b).amax() <= 1e-14);
        }
        // The nominal truth flies one Taylor step per interval, the bicircular one DOP853
        // (each exact to ~1e-15 per interval): the same measurement to a few roundings.
        assert!((nominal.measurements[7] - massless.measurements[7]).amax() < 1e-14);
        // With the Sun the trajectory moves, by about ½ a t² for its tidal acceleration a.
        cfg.truth.sun = Some(Bicircular::default());
        let sun = simulate(&sys, &cfg, 9, 0).unwrap();
        let d = (sun.states[100] - nominal.states[100])
            .fixed_rows::<3>(0)
            .norm();
        assert!(d > 1e-6 && d < 1e-4, "{d}");
        cfg.truth.unmodeled = Unmodeled::Srp(f64::NAN);
        assert!(simulate(&sys, &cfg, 9, 0).is_err());
    }

    #[test]
    fn bad_configs_are_errors() {
        let sys = Cr3bp::new(0.01215).unwrap();
        let mut cfg = config();
        cfg.dt = -1.0;
        assert!(simulate(&sys, &cfg, 0, 0).is_err());
        let mut cfg = config();
        cfg.duration = 0.0;
        assert!(simulate(&sys, &cfg, 0, 0).is_err());
        let mut cfg = config();
        cfg.process = ProcessNoise::Gaussian { sigma: -1.0 };
        assert!(simulate(&sys, &cfg, 0, 0).is_err());
    }
}
