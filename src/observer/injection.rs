//! What one sample injects into the observer: the checks of a step, the gain at the sample
//! with the columns of the unused bodies zeroed and the saturation applied, and the
//! innovation; shared by the plain step and the compensated one (`compensated`).

use nalgebra::{Matrix6, SMatrix, Vector6};

use super::{HinfObserver, OneBody};
use crate::bounded_injection::scale_columns;
use crate::error::{ensure, Result};
use crate::model::Theta;
use crate::sensing::measured_bodies;

/// What one sample injects ([`HinfObserver::injection`]).
pub(crate) struct Injection {
    /// θ at the sample's ρ.
    pub(crate) th: Theta,
    /// The gain with the unused channels' columns zeroed and the saturation applied.
    pub(crate) l: Matrix6<f64>,
    /// The measurement with the unused channels zeroed.
    pub(crate) y0: Vector6<f64>,
    /// The innovation y0 − C_y x̂ − d at ρ.
    pub(crate) nu: Vector6<f64>,
    /// Whether each body's columns are used.
    pub(crate) keep: [bool; 2],
    /// The saturation factors of the bodies' columns.
    pub(crate) factors: (f64, f64),
}

/// Zeroes the columns of the bodies not used (`keep`: Earth, Moon).
pub(crate) fn drop_columns<const R: usize>(l: &mut SMatrix<f64, R, 6>, keep: [bool; 2]) {
    for (k, cols) in [(keep[0], 0..3), (keep[1], 3..6)] {
        if !k {
            for j in cols {
                l.column_mut(j).fill(0.0);
            }
        }
    }
}

impl HinfObserver {
    /// The checks of a step and what its sample injects: the gain at the sample with the
    /// columns of the unused bodies zeroed (hidden, non-finite, or both with one hidden and
    /// [`OneBody::Predict`]), the innovation at ρ, and each body's columns scaled by its
    /// saturation factor, frozen over the interval like ρ (`bounded_injection`).
    pub(crate) fn injection(
        &self,
        x_hat: &Vector6<f64>,
        y: &Vector6<f64>,
        visible: (bool, bool),
        (rho, los): ((f64, f64), Option<&Vector6<f64>>),
        dt: f64,
    ) -> Result<Injection> {
        let (r1, r2) = rho;
        ensure(
            r1.is_finite() && r2.is_finite() && r1 > 0.0 && r2 > 0.0,
            || format!("rho must be positive and finite, got ({r1}, {r2})"),
        )?;
        ensure(dt.is_finite() && dt > 0.0, || {
            format!("dt must be positive and finite, got {dt}")
        })?;
        self.check_substeps(dt, "dt")?;
        // A visible body with a non-finite measurement is a missing one (`measured_bodies`).
        let visible = measured_bodies(y, visible);
        let th = self.model.theta(r1, r2);
        let mut l = self.gain_at(x_hat, y, visible, los);
        // With one body hidden and `Predict`, both channels are dropped.
        let drop_all = !(visible.0 && visible.1) && self.one_body == OneBody::Predict;
        let keep = [visible.0 && !drop_all, visible.1 && !drop_all];
        drop_columns(&mut l, keep);
        let mut y0 = *y;
        for j in 0..6 {
            if !keep[j / 3] {
                y0[j] = 0.0;
            }
        }
        let nu = y0 - self.model.c_y_times(&th, x_hat) - self.model.d(r1, r2);
        let factors = self.robust.factors(&nu, &th);
        scale_columns(&mut l, factors);
        Ok(Injection {
            th,
            l,
            y0,
            nu,
            keep,
            factors,
        })
    }
}
