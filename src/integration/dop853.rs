//! One step of DOP853 (Hairer's explicit Runge–Kutta 8(5,3) pair), its error norm, and the
//! 7th-order dense output on the step. Error norm, step-size control and initial-step selection
//! follow Hairer, Nørsett & Wanner, Sec. II.4 and II.10, as scipy's `DOP853` does, so an
//! analyst's rtol/atol mean the same thing here; only the safety factor differs (see SAFETY).

// Stage loops index the coefficient table and the stage array with the same j: index loops
// say that more plainly than zipped iterators.
#![allow(clippy::needless_range_loop)]

use nalgebra::SVector;

use super::dop853_coefficients::{A, C, D, E3, E5, N_STAGES, N_STAGES_EXTENDED};
use super::OdeSystem;

/// Safety factor on the optimal step. Hairer's code and scipy use 0.9; on the NRHO (a perilune
/// pass every revolution) 0.9 rejects about one step in four at rtol = 1e-12, and the
/// accepted steps sit so close to the tolerance that the Jacobi constant drifts by 1.8e-11 over
/// ten revolutions. 0.8 takes fewer evaluations in all (fewer rejections) and drifts 4e-12:
/// measured in `make bench` and `tests/test_integration.py`.
pub(super) const SAFETY: f64 = 0.8;
/// Smallest and largest factor by which one step may change the step size: Hairer's DOP853
/// defaults (FAC1 = 0.333, FAC2 = 6).
pub(super) const MIN_FACTOR: f64 = 1.0 / 3.0;
pub(super) const MAX_FACTOR: f64 = 6.0;
/// The error estimator is of order 7: the local error scales as h⁸.
pub(super) const ERROR_EXPONENT: f64 = -1.0 / 8.0;

/// Stage derivatives of one step, kept for the error estimate and dense output.
pub(super) struct Stages<const N: usize> {
    pub k: [SVector<f64, N>; N_STAGES_EXTENDED],
}

impl<const N: usize> Stages<N> {
    pub fn new() -> Self {
        Self {
            k: [SVector::<f64, N>::zeros(); N_STAGES_EXTENDED],
        }
    }

    /// Takes the step of size `h` from (t, y) with f = f(t, y). Fills stages 0..=12 (stage 12 is
    /// f at the new point) and returns the new state.
    #[inline]
    pub fn step<S: OdeSystem<N>>(
        &mut self,
        sys: &S,
        t: f64,
        y: &SVector<f64, N>,
        f: &SVector<f64, N>,
        h: f64,
    ) -> SVector<f64, N> {
        self.k[0] = *f;
        // Stage s combines stages 0..s with row s of A. Written as fixed-bound loops over the
        // constant table, they unroll and the zero coefficients fold away at compile time.
        macro_rules! stage {
            ($s:expr) => {{
                let mut acc = SVector::<f64, N>::zeros();
                let mut j = 0;
                while j < $s {
                    let a = A[$s][j];
                    if a != 0.0 {
                        acc.axpy(a * h, &self.k[j], 1.0);
                    }
                    j += 1;
                }
                self.k[$s] = sys.rhs(t + C[$s] * h, &(y + acc));
            }};
        }
        stage!(1);
        stage!(2);
        stage!(3);
        stage!(4);
        stage!(5);
        stage!(6);
        stage!(7);
        stage!(8);
        stage!(9);
        stage!(10);
        stage!(11);
        let mut incr = SVector::<f64, N>::zeros();
        for j in 0..N_STAGES {
            let b = A[N_STAGES][j];
            if b != 0.0 {
                incr.axpy(b * h, &self.k[j], 1.0);
            }
        }
        let y_new = y + incr;
        self.k[N_STAGES] = sys.rhs(t + h, &y_new);
        y_new
    }

    /// Scaled RMS error norm of the step just taken (the blend of the 5th- and 3rd-order
    /// estimates that Hairer's code uses). `scale` is atol + rtol·max(|y|, |y_new|).
    #[inline]
    pub fn error_norm(&self, h: f64, scale: &SVector<f64, N>) -> f64 {
        let mut err5 = SVector::<f64, N>::zeros();
        let mut err3 = SVector::<f64, N>::zeros();
        for j in 0..=N_STAGES {
            if E5[j] != 0.0 {
                err5.axpy(E5[j], &self.k[j], 1.0);
            }
            if E3[j] != 0.0 {
                err3.axpy(E3[j], &self.k[j], 1.0);
            }
        }
        let e5 = err5.component_div(scale).norm_squared();
        let e3 = err3.component_div(scale).norm_squared();
        if e5 == 0.0 && e3 == 0.0 {
            return 0.0;
        }
        let denom = e5 + 0.01 * e3;
        h.abs() * e5 / (denom * N as f64).sqrt()
    }

    /// Builds the dense output of the accepted step from (t_old, y_old) to t_old + h, at the
    /// cost of three more evaluations of the vector field.
    pub fn dense<S: OdeSystem<N>>(
        &mut self,
        sys: &S,
        t_old: f64,
        y_old: &SVector<f64, N>,
        y_new: &SVector<f64, N>,
        h: f64,
    ) -> DenseStep<N> {
        for s in (N_STAGES + 1)..N_STAGES_EXTENDED {
            let mut dy = SVector::<f64, N>::zeros();
            for j in 0..s {
                let a = A[s][j];
                if a != 0.0 {
                    dy.axpy(a, &self.k[j], 1.0);
                }
            }
            self.k[s] = sys.rhs(t_old + C[s] * h, &(y_old + dy * h));
        }
        let f_old = self.k[0];
        let f_new = self.k[N_STAGES];
        let delta = y_new - y_old;
        let mut f = [SVector::<f64, N>::zeros(); 7];
        f[0] = delta;
        f[1] = f_old * h - delta;
        f[2] = delta * 2.0 - (f_new + f_old) * h;
        for (i, row) in D.iter().enumerate() {
            let mut acc = SVector::<f64, N>::zeros();
            for (j, &d) in row.iter().enumerate() {
                if d != 0.0 {
                    acc.axpy(d, &self.k[j], 1.0);
                }
            }
            f[3 + i] = acc * h;
        }
        DenseStep {
            t_old,
            h,
            y_old: *y_old,
            f,
        }
    }
}

/// The 7th-order interpolant of one accepted step.
#[derive(Clone, Copy)]
pub(super) struct DenseStep<const N: usize> {
    t_old: f64,
    h: f64,
    y_old: SVector<f64, N>,
    f: [SVector<f64, N>; 7],
}

impl<const N: usize> DenseStep<N> {
    /// The interpolated state at time t (inside the step).
    pub fn eval(&self, t: f64) -> SVector<f64, N> {
        let x = (t - self.t_old) / self.h;
        let mut y = SVector::<f64, N>::zeros();
        // Horner-like nesting in x and (1 − x), as in Hairer's CONTD8.
        for (i, fi) in self.f.iter().rev().enumerate() {
            y += fi;
            if i % 2 == 0 {
                y *= x;
            } else {
                y *= 1.0 - x;
            }
        }
        y + self.y_old
    }
}

/// RMS norm used by the initial step selection.
fn rms<const N: usize>(v: &SVector<f64, N>) -> f64 {
    v.norm() / (N as f64).sqrt()
}

/// Initial step from Hairer, Nørsett & Wanner, Sec. II.4 (one extra evaluation of f).
#[allow(clippy::too_many_arguments)]
pub(super) fn initial_step<S: OdeSystem<N>, const N: usize>(
    sys: &S,
    t0: f64,
    y0: &SVector<f64, N>,
    f0: &SVector<f64, N>,
    interval: f64,
    direction: f64,
    max_step: f64,
    rtol: f64,
    atol: f64,
) -> f64 {
    if interval == 0.0 {
        return 0.0;
    }
    let scale = y0.map(|v| atol + v.abs() * rtol);
    let d0 = rms(&y0.component_div(&scale));
    let d1 = rms(&f0.component_div(&scale));
    let mut h0 = if d0 < 1e-5 || d1 < 1e-5 {
        1e-6
    } else {
        0.01 * d0 / d1
    };
    h0 = h0.min(interval);
    let y1 = y0 + f0 * (h0 * direction);
    let f1 = sys.rhs(t0 + h0 * direction, &y1);
    let d2 = rms(&(f1 - f0).component_div(&scale)) / h0;
    let h1 = if d1 <= 1e-15 && d2 <= 1e-15 {
        (h0 * 1e-3).max(1e-6)
    } else {
        (0.01 / d1.max(d2)).powf(1.0 / 8.0)
    };
    (100.0 * h0).min(h1).min(interval).min(max_step)
}
