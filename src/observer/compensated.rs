//! The constant-gain observer with dynamic model compensation: the three Gauss–Markov
//! acceleration states of `dmc` carried alongside the estimate, with the gain L (9 × 6) of a
//! compensated design (`dmc_design`).
//!
//! The augmented observer is eq. `obs` on [x; a]: x̂' = A x̂ + B_a â + b + L_x(C_y x̂ + d − y),
//! â' = −â/τ + L_a(C_y x̂ + d − y), B_a = [0; I₃]. It is advanced like the plain observer
//! (`observer`), with everything of a sample (ρ, the channels used, the saturation) decided
//! once by [`HinfObserver::injection`] and applied to both parts of the gain:
//!
//! - "predictor": the CR3BP with the acceleration â e^(−(t − t_k)/τ) on the velocity rows
//!   (`dmc::Compensated`) predicts x̄(Δt), the accelerations decay to â e^(−Δt/τ), and the
//!   exact solution δ(Δt) of δ' = F δ − L ν, F = [A + L_x C_y, B_a; L_a C_y, −I/τ], corrects;
//! - "zoh": the exact solution of the held augmented ODE.
//!
//! The sampled discretization has no compensated design and is refused. With L_a = 0 and
//! â(0) = 0 the accelerations stay zero and the step is the plain one: the exponential of the
//! block-triangular F has the plain one as its leading block, to rounding.

use nalgebra::{SMatrix, SVector, Vector3, Vector6};

use super::{drop_columns, is_axis_structured, zoh_block, Discretization, HinfObserver};
use crate::bounded_injection::scale_columns;
use crate::dmc::{Compensated, GaussMarkovAccel, N_AUG};
use crate::error::{ensure, CoreError, Result};

/// The acceleration part of a compensated observer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DmcGain {
    /// The Gauss–Markov model (τ is used; σ_a is the design's).
    pub accel: GaussMarkovAccel,
    /// The accelerations' gain L_a (3 × 6).
    pub l_a: SMatrix<f64, 3, 6>,
    /// L_a has the axis structure (a_x, a_y from the in-plane channels, a_z from the other).
    structured: bool,
}

/// The in-plane and out-of-plane states of [x; a].
const XY9: [usize; 6] = [0, 1, 3, 4, 6, 7];
const Z9: [usize; 3] = [2, 5, 8];

impl HinfObserver {
    /// The observer with acceleration states: `l_a` their gain, `accel` their model.
    pub fn with_dmc(mut self, accel: GaussMarkovAccel, l_a: SMatrix<f64, 3, 6>) -> Result<Self> {
        let accel = GaussMarkovAccel::new(accel.tau, accel.sigma)?;
        ensure(l_a.iter().all(|v| v.is_finite()), || {
            "the accelerations' gain must be finite".to_string()
        })?;
        ensure(self.schedule.is_none(), || {
            "a scheduled gain has no compensated form".to_string()
        })?;
        // Embedded in a 6 × 6 (rows 3..6) to reuse the plain structure test.
        let mut e = nalgebra::Matrix6::zeros();
        e.fixed_view_mut::<3, 6>(3, 0).copy_from(&l_a);
        self.dmc = Some(DmcGain {
            accel,
            l_a,
            structured: is_axis_structured(&e),
        });
        Ok(self)
    }

    /// The acceleration part, if any.
    pub fn dmc(&self) -> Option<&DmcGain> {
        self.dmc.as_ref()
    }

    /// One sample interval of the compensated observer from (x̂, â) (module notes); the plain
    /// step with â unchanged when the observer has no acceleration states.
    pub fn step_dmc(
        &self,
        x_hat: &Vector6<f64>,
        a_hat: &Vector3<f64>,
        y: &Vector6<f64>,
        visible: (bool, bool),
        (rho, los): ((f64, f64), Option<&Vector6<f64>>),
        dt: f64,
    ) -> Result<(Vector6<f64>, Vector3<f64>)> {
        let Some(g) = &self.dmc else {
            return Ok((self.step_los(x_hat, y, visible, (rho, los), dt)?, *a_hat));
        };
        ensure(self.discretization != Discretization::Sampled, || {
            "discretization \"sampled\" has no compensated form; use \"predictor\" or \"zoh\""
                .to_string()
        })?;
        ensure(a_hat.iter().all(|v| v.is_finite()), || {
            "the acceleration estimate must be finite".to_string()
        })?;
        let inj = self.injection(x_hat, y, visible, (rho, los), dt)?;
        let mut la = g.l_a;
        drop_columns(&mut la, inj.keep);
        scale_columns(&mut la, inj.factors);
        let (r1, r2) = rho;
        let c = self.model.c_y(&inj.th);
        let rate = 1.0 / g.accel.tau;
        let mut f = SMatrix::<f64, N_AUG, N_AUG>::zeros();
        f.fixed_view_mut::<6, 6>(0, 0)
            .copy_from(&(self.model.a(&inj.th) + inj.l * c));
        f.fixed_view_mut::<3, 6>(6, 0).copy_from(&(la * c));
        for i in 0..3 {
            f[(3 + i, 6 + i)] = 1.0;
            f[(6 + i, 6 + i)] = -rate;
        }
        let stack = |x: Vector6<f64>, a: Vector3<f64>| {
            let mut v = SVector::<f64, N_AUG>::zeros();
            v.fixed_rows_mut::<6>(0).copy_from(&x);
            v.fixed_rows_mut::<3>(6).copy_from(&a);
            v
        };
        let d = self.model.d(r1, r2);
        let (start, forcing) = if self.discretization == Discretization::Zoh {
            let u = inj.y0 - d;
            (
                Some(stack(*x_hat, *a_hat)),
                stack(-(inj.l * u) + self.model.b(r1, r2), -(la * u)),
            )
        } else {
            (None, stack(-(inj.l * inj.nu), -(la * inj.nu)))
        };
        let fail = || CoreError::IntegrationFailed {
            t: 0.0,
            reason: "compensated observer step: non-finite exponential".into(),
        };
        let mut out = SVector::<f64, N_AUG>::zeros();
        if self.structured && g.structured {
            zoh_block(&f, &forcing, start.as_ref(), &XY9, dt, &mut out).ok_or_else(fail)?;
            zoh_block(&f, &forcing, start.as_ref(), &Z9, dt, &mut out).ok_or_else(fail)?;
        } else {
            let all: [usize; N_AUG] = std::array::from_fn(|i| i);
            zoh_block(&f, &forcing, start.as_ref(), &all, dt, &mut out).ok_or_else(fail)?;
        }
        if self.discretization == Discretization::Predictor {
            let sys = Compensated {
                sys: &self.sys,
                a0: *a_hat,
                c: rate,
            };
            let x_bar = self.predict_with(&sys, x_hat, dt)?;
            out += stack(x_bar, a_hat * (-rate * dt).exp());
        }
        let out = self.finite_estimate(out, dt)?;
        Ok((
            out.fixed_rows::<6>(0).into_owned(),
            out.fixed_rows::<3>(6).into_owned(),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integration::{solve_dop853, OdeSystem, Tolerances};
    use crate::model::LpvModel;
    use crate::sensing::range::RangeSettings;

    fn gains() -> (nalgebra::Matrix6<f64>, SMatrix<f64, 3, 6>) {
        let mut l = nalgebra::Matrix6::zeros();
        let mut la = SMatrix::<f64, 3, 6>::zeros();
        for i in 0..3 {
            l[(i, i)] = 2.0;
            l[(i + 3, i)] = 3.0;
            l[(i, i + 3)] = 1.0;
            la[(i, i)] = 0.5;
            la[(i, i + 3)] = 0.2;
        }
        (l, la)
    }

    /// A sample near apolune: the dynamics, an estimate, the bearings of a nearby truth and
    /// the estimate's ranges.
    fn sample() -> (
        crate::dynamics::Cr3bp,
        Vector6<f64>,
        Vector6<f64>,
        (f64, f64),
    ) {
        let sys = crate::dynamics::Cr3bp::new(0.01215).unwrap();
        let x = Vector6::new(1.0295, 0.001, -0.1868, 0.001, -0.119, 0.0);
        let y = crate::sensing::measurement_unchecked(
            &sys,
            &Vector6::new(1.0296, 0.0, -0.1867, 0.0, -0.12, 0.0),
        );
        let rho = sys.ranges(&x);
        (sys, x, y, rho)
    }

    /// The held augmented ODE, integrated directly.
    struct Held<'a> {
        obs: &'a HinfObserver,
        y: Vector6<f64>,
        rho: (f64, f64),
    }
    impl OdeSystem<9> for Held<'_> {
        fn rhs(&self, _t: f64, s: &SVector<f64, 9>) -> SVector<f64, 9> {
            let m = &self.obs.model;
            let g = self.obs.dmc().unwrap();
            let th = m.theta(self.rho.0, self.rho.1);
            let x = s.fixed_rows::<6>(0).into_owned();
            let a = s.fixed_rows::<3>(6).into_owned();
            let (l, _) = gains();
            let inn = m.c_y(&th) * x + m.d(self.rho.0, self.rho.1) - self.y;
            let mut dx = m.a(&th) * x + m.b(self.rho.0, self.rho.1) + l * inn;
            for i in 0..3 {
                dx[3 + i] += a[i];
            }
            let da = -a / g.accel.tau + g.l_a * inn;
            let mut out = SVector::<f64, 9>::zeros();
            out.fixed_rows_mut::<6>(0).copy_from(&dx);
            out.fixed_rows_mut::<3>(6).copy_from(&da);
            out
        }
    }

    /// The "zoh" step is the exact solution of the held augmented ODE (DOP853 at 1e-13), with
    /// the split exponential and without (a coupled L_a), to 1e-12.
    #[test]
    fn zoh_step_matches_direct_integration() {
        let (sys, x, y, rho) = sample();
        let a0 = Vector3::new(1e-3, -2e-3, 5e-4);
        let (l, la0) = gains();
        for coupled in [false, true] {
            let mut la = la0;
            if coupled {
                la[(2, 0)] = 0.1;
            }
            let mut obs = HinfObserver::new(LpvModel::paper(), l, RangeSettings::default(), None)
                .unwrap()
                .with_dmc(GaussMarkovAccel::new(0.7, 1e-3).unwrap(), la)
                .unwrap();
            obs.discretization = Discretization::Zoh;
            assert_eq!(obs.dmc().unwrap().structured, !coupled);
            let dt = 0.05;
            let (xs, a) = obs
                .step_dmc(&x, &a0, &y, (true, true), (rho, None), dt)
                .unwrap();
            let tol = Tolerances {
                rtol: 1e-13,
                atol: 1e-14,
                ..Default::default()
            };
            let mut s0 = SVector::<f64, 9>::zeros();
            s0.fixed_rows_mut::<6>(0).copy_from(&x);
            s0.fixed_rows_mut::<3>(6).copy_from(&a0);
            let held = Held { obs: &obs, y, rho };
            let direct = solve_dop853(&held, 0.0, s0, dt, &tol, Some(&[dt]), &[], &sys).unwrap();
            let d = direct.y[0];
            let err = (xs - d.fixed_rows::<6>(0))
                .amax()
                .max((a - d.fixed_rows::<3>(6)).amax());
            assert!(err < 1e-12, "coupled {coupled}: {err:e}");
        }
    }

    /// With L_a = 0 and â = 0 the compensated predictor step is the plain one, to rounding.
    #[test]
    fn zero_acceleration_gain_is_the_plain_step() {
        let (_, x, y, rho) = sample();
        let (l, _) = gains();
        let plain =
            HinfObserver::new(LpvModel::paper(), l, RangeSettings::default(), None).unwrap();
        let aug = plain
            .clone()
            .with_dmc(GaussMarkovAccel::default(), SMatrix::zeros())
            .unwrap();
        let p = plain.step(&x, &y, (true, true), rho, 0.01).unwrap();
        let (q, a) = aug
            .step_dmc(&x, &Vector3::zeros(), &y, (true, true), (rho, None), 0.01)
            .unwrap();
        assert!((p - q).amax() < 1e-15 * p.amax(), "{:e}", (p - q).amax());
        assert_eq!(a, Vector3::zeros());
        let mut sampled = aug.clone();
        sampled.discretization = Discretization::Sampled;
        let e = sampled
            .step_dmc(&x, &Vector3::zeros(), &y, (true, true), (rho, None), 0.01)
            .unwrap_err();
        assert!(e.to_string().contains("sampled"), "{e}");
        assert!(plain
            .with_dmc(
                GaussMarkovAccel {
                    tau: -1.0,
                    sigma: 0.0
                },
                SMatrix::zeros()
            )
            .unwrap_err()
            .to_string()
            .contains("tau"));
    }
}
