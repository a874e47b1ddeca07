//! The IMM bank's run (module notes of [`crate::imm`]): one EKF per mode on the 9-state of
//! [`crate::dmc`], mixed, updated and weighed at every sample.

use nalgebra::{SMatrix, SVector, Vector3, Vector6};

use super::{head, sym, Estimator, Sample};
use crate::dmc::N_AUG;
use crate::error::Result;
use crate::filters::channels;
use crate::imm::{posterior, ImmSettings, ModeProbabilities};

type X = SVector<f64, N_AUG>;
type P = SMatrix<f64, N_AUG, N_AUG>;

/// One mode's state and its estimator (the base settings with this mode's compensation).
struct Mode {
    est: Estimator,
    plain: bool,
    x: X,
    p: P,
}

impl Mode {
    /// A plain mode's model has no accelerations: a = 0, with no variance or correlation.
    fn drop_accel_if_plain(&mut self) {
        if self.plain {
            for i in 6..N_AUG {
                self.x[i] = 0.0;
                for j in 0..N_AUG {
                    self.p[(i, j)] = 0.0;
                    self.p[(j, i)] = 0.0;
                }
            }
        }
    }
}

/// The moment-matched mixture of (x_i, P_i) with weights w (module notes, steps 1 and 4).
fn mixture(w: &[f64], modes: &[Mode]) -> (X, P) {
    let mut x = X::zeros();
    for (wi, m) in w.iter().zip(modes) {
        x += m.x * *wi;
    }
    let mut p = P::zeros();
    for (wi, m) in w.iter().zip(modes) {
        let d = m.x - x;
        p += (m.p + d * d.transpose()) * *wi;
    }
    (x, sym(&p))
}

/// The bank over a run (module notes), each sample handed to `visit`; called by
/// [`Estimator::run_each`] after its checks.
#[allow(clippy::too_many_arguments)]
pub(crate) fn run(
    est: &Estimator,
    imm: &ImmSettings,
    x0: &Vector6<f64>,
    p0: &SMatrix<f64, 6, 6>,
    t: &[f64],
    ys: &[Vector6<f64>],
    visible: &[(bool, bool)],
    mut visit: impl FnMut(&Sample<'_>),
) -> Result<()> {
    let nm = imm.modes().len();
    let mut modes: Vec<Mode> = imm
        .modes()
        .iter()
        .map(|g| {
            let mut e = *est;
            e.settings.imm = None;
            e.settings.dmc = Some(*g);
            let x = X::from_fn(|i, _| if i < 6 { x0[i] } else { 0.0 });
            let p = P::from_fn(|i, j| match (i < 6, j < 6) {
                (true, true) => p0[(i, j)],
                _ if i == j => g.sigma * g.sigma,
                _ => 0.0,
            });
            Mode {
                est: e,
                plain: g.sigma == 0.0,
                x,
                p,
            }
        })
        .collect();
    let mut mu: Vec<f64> = imm.initial().to_vec();
    let n = t.len();
    // The per-sample buffers, allocated once.
    let mut c = vec![0.0; nm];
    let mut w = vec![0.0; nm];
    let mut mixed = vec![(X::zeros(), P::zeros()); nm];
    let mut nis = vec![f64::NAN; nm];
    let mut log_l = vec![0.0; nm];
    for k in 0..n {
        crate::cancel::check()?;
        // c_j = Σ_i π_ij μ_i, the prior mode probabilities; at the first sample too (μ(0) is
        // the distribution before it, as in filterpy's IMMEstimator).
        for (j, cj) in c.iter_mut().enumerate() {
            *cj = (0..nm).map(|i| imm.transition(i, j) * mu[i]).sum();
        }
        if k > 0 {
            let dt = t[k] - t[k - 1];
            for (j, mj) in mixed.iter_mut().enumerate() {
                for (i, wi) in w.iter_mut().enumerate() {
                    *wi = if c[j] > 0.0 {
                        imm.transition(i, j) * mu[i] / c[j]
                    } else {
                        f64::from(u8::from(i == j))
                    };
                }
                *mj = mixture(&w, &modes);
            }
            for (m, (x, p)) in modes.iter_mut().zip(&mixed) {
                m.x = *x;
                m.p = *p;
                m.drop_accel_if_plain();
                m.est.predict_ekf(&mut m.x, &mut m.p, dt)?;
            }
        }
        let used = channels(&ys[k], visible[k]);
        for (j, m) in modes.iter_mut().enumerate() {
            let u = m.est.ekf_update_used(&m.x, &m.p, &ys[k], used)?;
            (nis[j], log_l[j]) = match u {
                Some(u) => {
                    m.x += u.dx;
                    m.p = u.p;
                    (u.nis, u.log_likelihood)
                }
                None => (f64::NAN, 0.0),
            };
            m.drop_accel_if_plain();
        }
        mu = match imm.probabilities {
            ModeProbabilities::Fixed => imm.initial().to_vec(),
            ModeProbabilities::Bayes => posterior(&c, &log_l, k, t[k])?,
        };
        let (x, p) = mixture(&mu, &modes);
        let best = (0..nm).fold(0, |b, j| if mu[j] > mu[b] { j } else { b });
        visit(&Sample {
            x: head(&x),
            p: SMatrix::<f64, 6, 6>::from_fn(|i, j| p[(i, j)]),
            nis: nis[best],
            used,
            gated: (false, false),
            accel: Some(Vector3::new(x[6], x[7], x[8])),
            infeasible: false,
            mode_probabilities: &mu,
        });
    }
    Ok(())
}
