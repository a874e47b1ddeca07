//! The configurable estimator: the native EKF or UKF of [`crate::filters`] (same model, same
//! prediction and update forms) with any of
//!
//! - dynamic model compensation ([`crate::dmc`]): three Gauss–Markov acceleration states, the
//!   state becoming 9-dimensional, P0 = blkdiag(P0, σ_a² I₃), â(0) = 0;
//! - a robust measurement update ([`crate::robust_update`]: Huber, Student-t) and χ² gating
//!   per body;
//! - the extended H∞ correction ([`crate::hinf_filter`], EKF only).
//!
//! With none of them it is the plain filter, operation for operation. With σ_a = 0 the
//! compensation is dropped (the accelerations would stay exactly zero). The augmented UKF keeps
//! the spread of the 6-state one: its Merwe points use κ − 3 for the three extra states, so
//! n + κ (and √(n + λ) σ) is unchanged, and with σ_a → 0 its six extra points sit on the mean and
//! it reduces to the 6-state UKF.
//!
//! Each sample: predict (k > 0); gate each visible body (if a gate is set); the rule's
//! effective R; the Kalman update with it (Joseph form for the EKF, P − K S Kᵀ for the UKF);
//! then the H∞ correction, at every sample (also when no body is used: the −γ⁻² S term is part
//! of each step of the recursion).

use nalgebra::{Matrix6, SMatrix, SVector, SymmetricEigen, Vector3, Vector6};

use crate::dmc::{Compensated, GaussMarkovAccel};
use crate::dynamics::{magnus_stm, Cr3bp};
use crate::error::{ensure, CoreError, Result};
use crate::filters::{
    channels, check_run, flow_stm, is_diagonal, joseph, p_ht, predict_with_stm, sequential_update,
    FilterModel, FilterRun, Innovation, StmMethod,
};
use crate::hinf_filter::{correct, HinfSettings, OnInfeasible};
use crate::imm::ImmSettings;
use crate::integration::{flow_dop853, flow_taylor, flow_taylor_each};
use crate::robust_update::{effective_r, gate_passes, UpdateRule};
use crate::sensing::{measurement_jacobian, measurement_unchecked};

/// Sigma points of the largest state (9: the DMC estimators), 2 · 9 + 1.
const MAX_SIGMA: usize = 19;

mod bank;

/// The filter an estimator is built on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Base {
    /// The EKF with its STM method.
    Ekf(StmMethod),
    /// The UKF with Merwe's (α, β, κ) of the 6-state.
    Ukf {
        /// α > 0.
        alpha: f64,
        /// β.
        beta: f64,
        /// κ.
        kappa: f64,
    },
}

/// Everything an estimator adds to its base filter (module notes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorSettings {
    /// The base filter.
    pub base: Base,
    /// Dynamic model compensation.
    pub dmc: Option<GaussMarkovAccel>,
    /// The measurement update rule.
    pub update: UpdateRule,
    /// χ²₃ gate per body (None: no gating).
    pub gate: Option<f64>,
    /// The extended H∞ correction (EKF only).
    pub hinf: Option<HinfSettings>,
    /// An interacting multiple-model bank of compensation levels ([`crate::imm`]; EKF with
    /// the linear update only, `dmc` unset: the modes carry it).
    pub imm: Option<ImmSettings>,
}

/// An estimator: a filter model and its settings.
#[derive(Debug, Clone, Copy)]
pub struct Estimator {
    /// The filter model.
    pub model: FilterModel,
    /// The settings.
    pub settings: EstimatorSettings,
}

/// An estimator's output over a run.
#[derive(Debug, Clone, Default)]
pub struct EstimatorRun {
    /// The position–velocity estimate and its covariance block, as the plain filters give.
    pub run: FilterRun,
    /// The estimated accelerations per sample (empty without compensation).
    pub accel: Vec<Vector3<f64>>,
    /// Per sample, which visible bodies the gate rejected.
    pub gated: Vec<(bool, bool)>,
    /// Samples where the H∞ condition failed and the Kalman update was kept.
    pub infeasible: Vec<usize>,
    /// The IMM's mode probabilities after each sample (empty without a bank).
    pub mode_probabilities: Vec<Vec<f64>>,
}

/// One sample of an estimator's run, as [`Estimator::run_each`] hands it over.
#[derive(Debug, Clone, Copy)]
pub struct Sample<'a> {
    /// The position–velocity estimate after the sample.
    pub x: Vector6<f64>,
    /// Its covariance block.
    pub p: Matrix6<f64>,
    /// The NIS (NaN when no body was used).
    pub nis: f64,
    /// Which bodies' channels the update used.
    pub used: (bool, bool),
    /// Which visible bodies the gate rejected.
    pub gated: (bool, bool),
    /// The estimated accelerations (None without compensation).
    pub accel: Option<Vector3<f64>>,
    /// The H∞ condition failed here and the Kalman update was kept.
    pub infeasible: bool,
    /// The IMM's mode probabilities (empty without a bank).
    pub mode_probabilities: &'a [f64],
}

impl EstimatorRun {
    /// An empty run with room for `n` samples.
    fn with_capacity(n: usize) -> Self {
        Self {
            run: FilterRun::with_capacity(n),
            ..Default::default()
        }
    }

    /// Stores sample `k`.
    fn push(&mut self, k: usize, s: &Sample<'_>) {
        self.run.push(&s.x, &s.p, s.nis, s.used);
        self.gated.push(s.gated);
        if let Some(a) = s.accel {
            self.accel.push(a);
        }
        if s.infeasible {
            self.infeasible.push(k);
        }
        if !s.mode_probabilities.is_empty() {
            self.mode_probabilities.push(s.mode_probabilities.to_vec());
        }
    }
}

/// One update's result: the correction, P⁺, the NIS and ln N(ν; 0, S).
pub(crate) struct Updated<const N: usize> {
    pub dx: SVector<f64, N>,
    pub p: SMatrix<f64, N, N>,
    pub nis: f64,
    pub log_likelihood: f64,
}

/// Merwe's weights for N states.
struct Points {
    scale: f64,
    wm: Vec<f64>,
    wc: Vec<f64>,
}

impl Points {
    fn new<const N: usize>(alpha: f64, beta: f64, kappa6: f64) -> Result<Self> {
        ensure(
            alpha.is_finite() && beta.is_finite() && kappa6.is_finite(),
            || "alpha, beta and kappa must be finite".to_string(),
        )?;
        let kappa = kappa6 - (N as f64 - 6.0);
        let n = N as f64;
        ensure(alpha > 0.0 && alpha * alpha * (n + kappa) > 0.0, || {
            "alpha must be > 0 and n + lambda = alpha^2 (n + kappa) must be > 0".to_string()
        })?;
        let lambda = alpha * alpha * (n + kappa) - n;
        let c = 0.5 / (n + lambda);
        let mut wm = vec![c; 2 * N + 1];
        let mut wc = vec![c; 2 * N + 1];
        wc[0] = lambda / (n + lambda) + (1.0 - alpha * alpha + beta);
        wm[0] = lambda / (n + lambda);
        Ok(Self {
            scale: lambda + n,
            wm,
            wc,
        })
    }

    /// The 2N + 1 points into `out` (as `filters::MerwePoints::sigma_points`).
    fn draw<const N: usize>(
        &self,
        x: &SVector<f64, N>,
        p: &SMatrix<f64, N, N>,
        fallbacks: &mut usize,
        out: &mut [SVector<f64, N>],
    ) {
        let scaled = p * self.scale;
        let cols: SMatrix<f64, N, N> = match crate::cholesky::Cholesky::new(&scaled) {
            Some(c) => *c.l(),
            None => {
                *fallbacks += 1;
                // The rare path: a dynamic matrix (its generic-size eigen-decomposition needs
                // bounds a const N does not carry).
                let e = SymmetricEigen::new(nalgebra::DMatrix::from_fn(N, N, |i, j| {
                    0.5 * (scaled[(i, j)] + scaled[(j, i)])
                }));
                SMatrix::<f64, N, N>::from_fn(|i, k| {
                    e.eigenvectors[(i, k)] * e.eigenvalues[k].max(0.0).sqrt()
                })
            }
        };
        out[0] = *x;
        for k in 0..N {
            let c = cols.column(k);
            out[k + 1] = x + c;
            out[k + 1 + N] = x - c;
        }
    }
}

pub(crate) fn sym<const N: usize>(p: &SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
    (p + p.transpose()) * 0.5
}

pub(crate) fn head<const N: usize>(x: &SVector<f64, N>) -> Vector6<f64> {
    Vector6::from_fn(|i, _| x[i])
}

/// The measurement predicted at the prior x⁻ on all six channels, with R at x⁻: formed once
/// per sample and shared by the gate and the update, which pick their channels from it (the
/// gated EKF linearized three times per sample before: once per gated body, once for the
/// update). Every entry is computed as the per-channel forms computed it, so the picks are
/// the same numbers.
struct Prior<const N: usize> {
    zp: Vector6<f64>,
    spread: Spread<N, 6>,
    r: Matrix6<f64>,
}

/// The linearized measurement of channels `idx`: ẑ, and P_zz, P_xz from the sigma points or
/// (EKF) H's position columns (the others are zero), from which [`Linearized::moments`] forms
/// them only when they are used: the EKF's sequential update with the linear rule needs
/// neither.
struct Linearized<const N: usize, const M: usize> {
    zp: SVector<f64, M>,
    spread: Spread<N, M>,
}

/// How the measurement's spread is known (see [`Linearized`]).
enum Spread<const N: usize, const M: usize> {
    /// The UKF's P_zz and P_xz.
    Sigma {
        pzz: SMatrix<f64, M, M>,
        pxz: SMatrix<f64, N, M>,
    },
    /// The EKF's H_p.
    Jacobian(SMatrix<f64, M, 3>),
}

impl<const N: usize, const M: usize> Linearized<N, M> {
    /// H's position columns (EKF).
    fn h(&self) -> Option<SMatrix<f64, M, 3>> {
        match self.spread {
            Spread::Jacobian(hp) => Some(hp),
            Spread::Sigma { .. } => None,
        }
    }

    /// (P_zz, P_xz): the sigma points', or H P Hᵀ and P Hᵀ at the prior P.
    fn moments(&self, p: &SMatrix<f64, N, N>) -> (SMatrix<f64, M, M>, SMatrix<f64, N, M>) {
        match self.spread {
            Spread::Sigma { pzz, pxz } => (pzz, pxz),
            Spread::Jacobian(hp) => {
                let pxz = p_ht(p, &hp);
                (hp * pxz.fixed_rows::<3>(0), pxz)
            }
        }
    }
}

impl Estimator {
    /// A checked estimator.
    pub fn new(model: FilterModel, settings: EstimatorSettings) -> Result<Self> {
        if settings.hinf.is_some() {
            ensure(matches!(settings.base, Base::Ekf(_)), || {
                "the extended H-infinity filter is built on the EKF: use base 'ekf'".to_string()
            })?;
        }
        if let Some(g) = settings.gate {
            ensure(g > 0.0 && !g.is_nan(), || {
                format!("gate must be a positive chi-square threshold, got {g}")
            })?;
        }
        if let Some(d) = settings.dmc {
            GaussMarkovAccel::new(d.tau, d.sigma)?;
        }
        if settings.imm.is_some() {
            // The bank weighs its modes by Gaussian likelihoods of EKF updates, and the modes
            // carry the compensation.
            ensure(matches!(settings.base, Base::Ekf(_)), || {
                "an imm bank is built on the EKF: use base 'ekf'".to_string()
            })?;
            ensure(settings.dmc.is_none(), || {
                "an imm bank takes its compensation from its modes: leave dmc unset".to_string()
            })?;
            ensure(
                settings.update == UpdateRule::Linear
                    && settings.gate.is_none()
                    && settings.hinf.is_none(),
                || {
                    "an imm bank weighs its modes by Gaussian likelihoods: use update 'linear', \
                     no gate and no gamma"
                        .to_string()
                },
            )?;
        }
        Ok(Self { model, settings })
    }

    /// Runs over a truth's arrays from (x0, P0) of the position–velocity state.
    pub fn run(
        &self,
        x0: &Vector6<f64>,
        p0: &Matrix6<f64>,
        t: &[f64],
        ys: &[Vector6<f64>],
        visible: &[(bool, bool)],
    ) -> Result<EstimatorRun> {
        let mut out = EstimatorRun::with_capacity(t.len());
        let mut k = 0;
        out.run.sqrt_fallbacks = self.run_each(x0, p0, t, ys, visible, |s| {
            out.push(k, s);
            k += 1;
        })?;
        Ok(out)
    }

    /// [`Self::run`] handing each sample to `visit` instead of storing it (a study's metrics
    /// need no history); returns the number of sigma-point square roots that fell back from
    /// Cholesky.
    pub fn run_each(
        &self,
        x0: &Vector6<f64>,
        p0: &Matrix6<f64>,
        t: &[f64],
        ys: &[Vector6<f64>],
        visible: &[(bool, bool)],
        visit: impl FnMut(&Sample<'_>),
    ) -> Result<usize> {
        self.model.check()?;
        check_run(&self.model.sys, x0, p0, t, ys, visible)?;
        if let Some(imm) = &self.settings.imm {
            return bank::run(self, imm, x0, p0, t, ys, visible, visit).map(|()| 0);
        }
        match self.settings.dmc {
            Some(d) if d.sigma > 0.0 => self.run_n::<9>(x0, p0, t, ys, visible, visit),
            _ => self.run_n::<6>(x0, p0, t, ys, visible, visit),
        }
    }

    fn run_n<const N: usize>(
        &self,
        x0: &Vector6<f64>,
        p0: &Matrix6<f64>,
        t: &[f64],
        ys: &[Vector6<f64>],
        visible: &[(bool, bool)],
        mut visit: impl FnMut(&Sample<'_>),
    ) -> Result<usize> {
        let n = t.len();
        let sigma_a = self.settings.dmc.map_or(0.0, |d| d.sigma);
        let mut x = SVector::<f64, N>::from_fn(|i, _| if i < 6 { x0[i] } else { 0.0 });
        let mut p = SMatrix::<f64, N, N>::from_fn(|i, j| {
            if i < 6 && j < 6 {
                p0[(i, j)]
            } else if i == j {
                sigma_a * sigma_a
            } else {
                0.0
            }
        });
        let points = match self.settings.base {
            Base::Ukf { alpha, beta, kappa } => Some(Points::new::<N>(alpha, beta, kappa)?),
            Base::Ekf(_) => None,
        };
        let mut fb = 0usize;
        let mut sigmas = vec![SVector::<f64, N>::zeros(); 2 * N + 1];
        if let Some(w) = &points {
            w.draw(&x, &p, &mut fb, &mut sigmas);
        }
        for k in 0..n {
            crate::cancel::check()?;
            if k > 0 {
                let dt = t[k] - t[k - 1];
                match &points {
                    None => self.predict_ekf(&mut x, &mut p, dt)?,
                    Some(w) => self.predict_ukf(w, &mut x, &mut p, dt, &mut sigmas, &mut fb)?,
                }
            }
            let avail = channels(&ys[k], visible[k]);
            let sig = points.as_ref().map(|w| (w, sigmas.as_slice()));
            let (used, updated) = if avail == (false, false) {
                (avail, None)
            } else {
                let prior = self.prior(&x, sig)?;
                let used = self.gate(&p, &prior, &ys[k], avail)?;
                (used, self.update_used(&p, &prior, &ys[k], used)?)
            };
            let (dx, p_kf, nis) = match updated {
                Some(u) => (u.dx, u.p, u.nis),
                None => (SVector::zeros(), p, f64::NAN),
            };
            let mut infeasible = false;
            match self.settings.hinf {
                None => {
                    x += dx;
                    p = p_kf;
                }
                Some(h) => match correct(&p_kf, &dx, &h.weight, h.gamma) {
                    Some((d, pp)) => {
                        x += d;
                        p = pp;
                    }
                    None if h.on_infeasible == OnInfeasible::Ekf => {
                        infeasible = true;
                        x += dx;
                        p = p_kf;
                    }
                    None => {
                        return Err(CoreError::HinfInfeasible {
                            step: k,
                            t: t[k],
                            gamma: h.gamma,
                        })
                    }
                },
            }
            visit(&Sample {
                x: head(&x),
                p: Matrix6::from_fn(|i, j| p[(i, j)]),
                nis,
                used,
                gated: (avail.0 && !used.0, avail.1 && !used.1),
                accel: (N > 6).then(|| Vector3::new(x[6], x[7], x[8])),
                infeasible,
                mode_probabilities: &[],
            });
        }
        Ok(fb)
    }

    /// The state flow over `dt` with the compensation acceleration `a` (zero: the CR3BP).
    fn flow(&self, x: &Vector6<f64>, a: &Vector3<f64>, dt: f64) -> Result<Vector6<f64>> {
        let c = self.compensation_rate();
        if let Some(y) = flow_taylor(&self.model.sys, x, a, c, dt, self.model.tol.max_step) {
            return Ok(y);
        }
        self.flow_dop853(x, a, dt)
    }

    /// The compensation's decay rate c = 1/τ (0 without DMC).
    fn compensation_rate(&self) -> f64 {
        self.settings.dmc.map_or(0.0, |d| 1.0 / d.tau)
    }

    /// [`Self::flow`] by DOP853 at the filter's tolerances, where the Taylor step declines.
    fn flow_dop853(&self, x: &Vector6<f64>, a: &Vector3<f64>, dt: f64) -> Result<Vector6<f64>> {
        let sys: &Cr3bp = &self.model.sys;
        let ode = Compensated {
            sys,
            a0: *a,
            c: self.compensation_rate(),
        };
        flow_dop853(&ode, 0.0, x, dt, &self.model.tol, sys)
    }

    /// Q of the N-state: the held-disturbance Q (6-state) plus the Gauss–Markov part, both
    /// from the Jacobian `a` at the interval's start.
    fn q_n<const N: usize>(
        &self,
        a: &Matrix6<f64>,
        dt: f64,
    ) -> (SMatrix<f64, N, N>, Option<crate::dmc::Discrete>) {
        let q6 = self.model.q_at(a, dt);
        let mut q =
            SMatrix::<f64, N, N>::from_fn(|i, j| if i < 6 && j < 6 { q6[(i, j)] } else { 0.0 });
        if N > 6 {
            let d = self.settings.dmc.unwrap_or_default().discretize(a, dt);
            q += SMatrix::<f64, N, N>::from_fn(|i, j| d.q[(i, j)]);
            return (q, Some(d));
        }
        (q, None)
    }

    pub(crate) fn predict_ekf<const N: usize>(
        &self,
        x: &mut SVector<f64, N>,
        p: &mut SMatrix<f64, N, N>,
        dt: f64,
    ) -> Result<()> {
        let Base::Ekf(stm) = self.settings.base else {
            unreachable!("predict_ekf on a UKF")
        };
        let m = &self.model;
        let x6 = head(x);
        // One Jacobian at x for Q, the compensation's Ψ and Q_gm, and the Magnus Φ.
        let jac = m.sys.jacobian(&x6);
        let (q, disc) = self.q_n::<N>(&jac, dt);
        let (x1, phi, disc) = match disc {
            None => {
                let (x1, phi) = predict_with_stm(&m.sys, &m.tol, &x6, &jac, dt, stm)?;
                (x1, phi, None)
            }
            Some(d) => {
                let a = Vector3::new(x[6], x[7], x[8]);
                let x1 = self.flow(&x6, &a, dt)?;
                // Φ of the CR3BP on the arc: the compensation acceleration does not change the
                // Jacobian (it moves the arc by ~a Δt², 3e-12 DU at σ_a and 10 s).
                let phi = match stm {
                    StmMethod::Magnus => magnus_stm(&m.sys, &x6, &jac, &x1, dt),
                    StmMethod::Variational => None,
                };
                let phi = match phi {
                    Some(f) => f,
                    None => flow_stm(&m.sys, &m.tol, &x6, dt)?.1,
                };
                (x1, phi, Some(d))
            }
        };
        let mut f =
            SMatrix::<f64, N, N>::from_fn(|i, j| if i < 6 && j < 6 { phi[(i, j)] } else { 0.0 });
        for i in 0..6 {
            x[i] = x1[i];
        }
        if let Some(d) = disc {
            for i in 0..6 {
                for j in 0..3 {
                    f[(i, 6 + j)] = d.psi[(i, j)];
                }
            }
            for j in 6..N {
                f[(j, j)] = d.decay;
                x[j] *= d.decay;
            }
        }
        *p = sym(&(f * *p * f.transpose() + q));
        Ok(())
    }

    fn predict_ukf<const N: usize>(
        &self,
        w: &Points,
        x: &mut SVector<f64, N>,
        p: &mut SMatrix<f64, N, N>,
        dt: f64,
        sigmas: &mut [SVector<f64, N>],
        fb: &mut usize,
    ) -> Result<()> {
        let (q, disc) = self.q_n::<N>(&self.model.sys.jacobian(&head(x)), dt);
        w.draw(x, p, fb, sigmas);
        // Every point's flight in one batch (`flow_taylor_each`, the same bits as one by one).
        const { assert!(2 * N < MAX_SIGMA, "more sigma points than MAX_SIGMA") };
        let n = sigmas.len();
        let (mut x0, mut a0, mut out) = (
            [Vector6::zeros(); MAX_SIGMA],
            [Vector3::zeros(); MAX_SIGMA],
            [None; MAX_SIGMA],
        );
        for (i, s) in sigmas.iter().enumerate() {
            x0[i] = head(s);
            if N > 6 {
                a0[i] = Vector3::new(s[6], s[7], s[8]);
            }
        }
        let sys: &Cr3bp = &self.model.sys;
        let c = self.compensation_rate();
        let max_step = self.model.tol.max_step;
        flow_taylor_each(sys, &x0[..n], &a0[..n], c, dt, max_step, &mut out[..n]);
        for (i, s) in sigmas.iter_mut().enumerate() {
            let x1 = match out[i] {
                Some(y) => y,
                None => self.flow_dop853(&x0[i], &a0[i], dt)?,
            };
            for i in 0..6 {
                s[i] = x1[i];
            }
            if let Some(d) = &disc {
                for i in 6..N {
                    s[i] *= d.decay;
                }
            }
        }
        let mut xm = SVector::<f64, N>::zeros();
        for (i, s) in sigmas.iter().enumerate() {
            xm += s * w.wm[i];
        }
        let mut pm = SMatrix::<f64, N, N>::zeros();
        for (i, s) in sigmas.iter().enumerate() {
            let d = s - xm;
            pm += d * d.transpose() * w.wc[i];
        }
        pm += q;
        *x = xm;
        // filterpy 2.0 redraws the points from the prior before it is symmetrized.
        w.draw(x, &pm, fb, sigmas);
        *p = sym(&pm);
        Ok(())
    }

    /// The measurement at the prior x (the mean, or the sigma points drawn at it) on all six
    /// channels, and R there ([`Prior`]).
    fn prior<const N: usize>(
        &self,
        x: &SVector<f64, N>,
        sig: Option<(&Points, &[SVector<f64, N>])>,
    ) -> Result<Prior<N>> {
        let sys = &self.model.sys;
        let x6 = head(x);
        let r = self.model.r_at(&x6)?;
        Ok(match sig {
            None => {
                let h6 = measurement_jacobian(sys, &x6);
                Prior {
                    zp: measurement_unchecked(sys, &x6),
                    spread: Spread::Jacobian(SMatrix::<f64, 6, 3>::from_fn(|i, j| h6[(i, j)])),
                    r,
                }
            }
            Some((w, sigmas)) => {
                // At most 2 · 9 + 1 points; no allocation in the loop.
                let mut zs = [Vector6::<f64>::zeros(); 2 * crate::dmc::N_AUG + 1];
                for (zi, s) in zs.iter_mut().zip(sigmas) {
                    *zi = measurement_unchecked(sys, &head(s));
                }
                let mut zp = Vector6::<f64>::zeros();
                for (zi, wm) in zs.iter().zip(&w.wm) {
                    zp += zi * *wm;
                }
                let mut pzz = Matrix6::<f64>::zeros();
                let mut pxz = SMatrix::<f64, N, 6>::zeros();
                for i in 0..sigmas.len() {
                    let dz = zs[i] - zp;
                    pzz += dz * dz.transpose() * w.wc[i];
                    pxz += (sigmas[i] - x) * dz.transpose() * w.wc[i];
                }
                Prior {
                    zp,
                    spread: Spread::Sigma { pzz, pxz },
                    r,
                }
            }
        })
    }

    /// Channels `idx` of the prior's measurement, and their R.
    fn linearize<const N: usize, const M: usize>(
        prior: &Prior<N>,
        idx: &[usize; M],
    ) -> (Linearized<N, M>, SMatrix<f64, M, M>) {
        let spread = match &prior.spread {
            Spread::Jacobian(h) => {
                Spread::Jacobian(SMatrix::<f64, M, 3>::from_fn(|i, j| h[(idx[i], j)]))
            }
            Spread::Sigma { pzz, pxz } => Spread::Sigma {
                pzz: SMatrix::<f64, M, M>::from_fn(|i, j| pzz[(idx[i], idx[j])]),
                pxz: SMatrix::<f64, N, M>::from_fn(|i, j| pxz[(i, idx[j])]),
            },
        };
        let lin = Linearized {
            zp: SVector::<f64, M>::from_fn(|i, _| prior.zp[idx[i]]),
            spread,
        };
        (
            lin,
            SMatrix::<f64, M, M>::from_fn(|i, j| prior.r[(idx[i], idx[j])]),
        )
    }

    /// The bodies that pass the gate among the available ones.
    fn gate<const N: usize>(
        &self,
        p: &SMatrix<f64, N, N>,
        prior: &Prior<N>,
        z: &Vector6<f64>,
        avail: (bool, bool),
    ) -> Result<(bool, bool)> {
        let Some(g) = self.settings.gate else {
            return Ok(avail);
        };
        let mut keep = [avail.0, avail.1];
        for (b, k) in keep.iter_mut().enumerate() {
            if !*k {
                continue;
            }
            let idx = [3 * b, 3 * b + 1, 3 * b + 2];
            let (lin, r) = Self::linearize::<N, 3>(prior, &idx);
            let nu = Vector3::new(z[idx[0]], z[idx[1]], z[idx[2]]) - lin.zp;
            *k = gate_passes(&nu, &(lin.moments(p).0 + r), g)?;
        }
        Ok((keep[0], keep[1]))
    }

    /// The Kalman update on the used channels (None when no body is used).
    fn update_used<const N: usize>(
        &self,
        p: &SMatrix<f64, N, N>,
        prior: &Prior<N>,
        z: &Vector6<f64>,
        used: (bool, bool),
    ) -> Result<Option<Updated<N>>> {
        match used {
            (true, true) => self.update_parts::<N, 6>(p, prior, z, &[0, 1, 2, 3, 4, 5]),
            (true, false) => self.update_parts::<N, 3>(p, prior, z, &[0, 1, 2]),
            (false, true) => self.update_parts::<N, 3>(p, prior, z, &[3, 4, 5]),
            (false, false) => return Ok(None),
        }
        .map(Some)
    }

    /// The EKF's update (no sigma points) on the used channels, with the Gaussian
    /// log-likelihood of its innovation (the IMM's mode likelihood).
    pub(crate) fn ekf_update_used<const N: usize>(
        &self,
        x: &SVector<f64, N>,
        p: &SMatrix<f64, N, N>,
        z: &Vector6<f64>,
        used: (bool, bool),
    ) -> Result<Option<Updated<N>>> {
        if used == (false, false) {
            return Ok(None);
        }
        self.update_used(p, &self.prior(x, None)?, z, used)
    }

    /// The Kalman update with the rule's effective R on channels `idx`.
    fn update_parts<const N: usize, const M: usize>(
        &self,
        p: &SMatrix<f64, N, N>,
        prior: &Prior<N>,
        z: &Vector6<f64>,
        idx: &[usize; M],
    ) -> Result<Updated<N>> {
        let (lin, r) = Self::linearize::<N, M>(prior, idx);
        let nu = SVector::<f64, M>::from_fn(|i, _| z[idx[i]]) - lin.zp;
        let blocks: &[usize] = if M == 6 { &[0, 3] } else { &[0] };
        // The robust rules weigh ν against P_zz; the linear rule's R_eff is R.
        let rule = self.settings.update;
        let moments = (rule != UpdateRule::Linear).then(|| lin.moments(p));
        let r_eff = match &moments {
            Some((pzz, _)) => effective_r(rule, &nu, pzz, &r, blocks)?,
            None => r,
        };
        // The EKF with a diagonal effective R (the range model's, and the robust rules'
        // scalings of it) makes the scalar updates in sequence, the same update to rounding
        // (`filters::sequential_update`); a full R, a step that refuses, and the UKF's sigma
        // points take the batch form.
        let scalar = lin
            .h()
            .filter(|_| is_diagonal(&r_eff))
            .and_then(|hp| sequential_update(p, &hp, &r_eff, &nu));
        let (dx, p_new, nis, log_det) = match scalar {
            Some(u) => (u.dx, u.p, u.nis, u.log_det()),
            None => {
                let moments = moments.unwrap_or_else(|| lin.moments(p));
                Self::batch_update(p, &lin, moments, &nu, &r_eff)?
            }
        };
        let log_likelihood = -0.5 * (nis + log_det + M as f64 * (2.0 * std::f64::consts::PI).ln());
        Ok(Updated {
            dx,
            p: sym(&p_new),
            nis,
            log_likelihood,
        })
    }

    /// The Kalman update with the factor of S = P_zz + R_eff: Δx, P⁺ (Joseph form for the EKF,
    /// P − K S Kᵀ for the UKF; not yet symmetrized), the NIS and ln det S.
    fn batch_update<const N: usize, const M: usize>(
        p: &SMatrix<f64, N, N>,
        lin: &Linearized<N, M>,
        (pzz, pxz): (SMatrix<f64, M, M>, SMatrix<f64, N, M>),
        nu: &SVector<f64, M>,
        r_eff: &SMatrix<f64, M, M>,
    ) -> Result<(SVector<f64, N>, SMatrix<f64, N, N>, f64, f64)> {
        let s = pzz + r_eff;
        // One Cholesky factor gives K, the NIS and ln det S (S is symmetric positive definite
        // here: the rule's R is); an S that is not so numerically falls back to its inverse,
        // with a NaN likelihood.
        let (k, nis, log_det) = match Innovation::factor(&s) {
            Some(f) => (f.gain(&pxz), f.nis(nu), f.log_det()),
            None => {
                let si = s.try_inverse().ok_or_else(|| {
                    CoreError::InvalidInput(
                        "the innovation covariance S is singular; check R".into(),
                    )
                })?;
                (pxz * si, (nu.transpose() * si * nu)[(0, 0)], f64::NAN)
            }
        };
        let p_new = match lin.h() {
            Some(hp) => joseph(p, &k, &hp, r_eff),
            None => p - k * s * k.transpose(),
        };
        Ok((k * nu, p_new, nis, log_det))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integration::Tolerances;
    use crate::sensing::noise::NoiseModel;

    /// The channels the gate and the update pick from the one [`Prior`] of a sample are, to
    /// the bit, what each formed on its own channels before: h(x⁻), H's rows and R (EKF); ẑ,
    /// P_zz and P_xz of the sigma points (UKF, 6 and 9 states); per body and for both.
    #[test]
    fn picked_channels_are_the_per_channel_linearization() {
        let model = FilterModel {
            sys: Cr3bp::new(0.01215).unwrap(),
            noise: NoiseModel::constant(1e-5, 2e-5).unwrap(),
            process_sigma: 1e-6,
            q: None,
            r: None,
            tol: Tolerances::default(),
        };
        let settings = EstimatorSettings {
            base: Base::Ekf(StmMethod::Magnus),
            dmc: None,
            update: UpdateRule::Linear,
            gate: None,
            hinf: None,
            imm: None,
        };
        let est = Estimator { model, settings };
        let x6 = Vector6::new(1.0295, 0.001, -0.1868, 0.001, -0.119, 0.0);

        fn check<const N: usize, const M: usize>(
            est: &Estimator,
            x: &SVector<f64, N>,
            sig: Option<(&Points, &[SVector<f64, N>])>,
            idx: &[usize; M],
        ) {
            let sys = &est.model.sys;
            let prior = est.prior(x, sig).unwrap();
            let (lin, r) = Estimator::linearize::<N, M>(&prior, idx);
            let pick = |v: &Vector6<f64>| SVector::<f64, M>::from_fn(|i, _| v[idx[i]]);
            let r6 = est.model.r_at(&head(x)).unwrap();
            assert_eq!(
                r,
                SMatrix::<f64, M, M>::from_fn(|i, j| r6[(idx[i], idx[j])])
            );
            match (sig, &lin.spread) {
                (None, Spread::Jacobian(hp)) => {
                    let h6 = measurement_jacobian(sys, &head(x));
                    assert_eq!(*hp, SMatrix::<f64, M, 3>::from_fn(|i, j| h6[(idx[i], j)]));
                    assert_eq!(lin.zp, pick(&measurement_unchecked(sys, &head(x))));
                }
                (Some((w, sigmas)), Spread::Sigma { pzz, pxz }) => {
                    // The per-channel sums of the sigma points, as the update formed them.
                    let zs: Vec<SVector<f64, M>> = sigmas
                        .iter()
                        .map(|s| pick(&measurement_unchecked(sys, &head(s))))
                        .collect();
                    let mut zp = SVector::<f64, M>::zeros();
                    for (zi, wm) in zs.iter().zip(&w.wm) {
                        zp += zi * *wm;
                    }
                    let mut want_zz = SMatrix::<f64, M, M>::zeros();
                    let mut want_xz = SMatrix::<f64, N, M>::zeros();
                    for i in 0..sigmas.len() {
                        let dz = zs[i] - zp;
                        want_zz += dz * dz.transpose() * w.wc[i];
                        want_xz += (sigmas[i] - x) * dz.transpose() * w.wc[i];
                    }
                    assert_eq!(lin.zp, zp);
                    assert_eq!(*pzz, want_zz);
                    assert_eq!(*pxz, want_xz);
                }
                _ => panic!("the prior's spread does not match the filter"),
            }
        }

        for idx in [[0usize, 1, 2], [3, 4, 5]] {
            check::<6, 3>(&est, &x6, None, &idx);
        }
        check::<6, 6>(&est, &x6, None, &[0, 1, 2, 3, 4, 5]);

        let p6 = Matrix6::from_fn(|i, j| {
            if i == j {
                1e-6 * (1.0 + i as f64)
            } else {
                1e-8
            }
        });
        let w6 = Points::new::<6>(1e-3, 2.0, 0.0).unwrap();
        let mut s6 = vec![SVector::<f64, 6>::zeros(); 13];
        w6.draw(&x6, &p6, &mut 0, &mut s6);
        for idx in [[0usize, 1, 2], [3, 4, 5]] {
            check::<6, 3>(&est, &x6, Some((&w6, &s6)), &idx);
        }
        check::<6, 6>(&est, &x6, Some((&w6, &s6)), &[0, 1, 2, 3, 4, 5]);

        let x9 = SVector::<f64, 9>::from_fn(|i, _| if i < 6 { x6[i] } else { 1e-7 });
        let p9 = SMatrix::<f64, 9, 9>::from_fn(|i, j| if i == j { 1e-6 } else { 1e-9 });
        let w9 = Points::new::<9>(1e-3, 2.0, 0.0).unwrap();
        let mut s9 = vec![SVector::<f64, 9>::zeros(); 19];
        w9.draw(&x9, &p9, &mut 0, &mut s9);
        check::<9, 3>(&est, &x9, Some((&w9, &s9)), &[3, 4, 5]);
        check::<9, 6>(&est, &x9, Some((&w9, &s9)), &[0, 1, 2, 3, 4, 5]);
    }
}
