//! The EKFs of several runs advanced in lockstep, as a study's group of runs
//! (`trade::study_group_in`) runs them: per sample, the runs' mean predictions are one batch of
//! Taylor steps ([`flow_taylor_each`], one run per lane), each run's estimates being
//! [`Ekf::run_each`]'s to the bit.
//!
//! The covariance step F P Fᵀ + Q in lanes was measured and not kept (docs/performance.md):
//! in AVX-512 registers its arithmetic takes 30 ns a run against nalgebra's 80, but moving
//! eight 6 × 6 matrices into lanes and back costs what it saves (66 ns a run by gathers, 88 ns
//! by lane-wise stores, which stall on store forwarding).

use nalgebra::{Matrix6, Vector3, Vector6};

use super::{check_run, flown_or_dop853, magnus_on_arc, Ekf, StmMethod};
use crate::error::Result;
use crate::integration::{flow_taylor_each, MIN_BATCH};

impl Ekf {
    /// [`Self::run_each`] for several runs over the same times `t`, advanced in lockstep: each
    /// sample's mean predictions are one batch of Taylor steps ([`flow_taylor_each`],
    /// [`LANES`](crate::integration::LANES) at a time) instead of one step per run; the rest
    /// (Φ, Q, F P Fᵀ + Q, the update) goes run by run. `visit` gets the run's index in `runs`
    /// first. Each run's estimates and error are [`Self::run_each`]'s to the bit (the batch is
    /// the one-by-one step to the bit); a run that fails stops there and the others go on.
    /// With [`StmMethod::Variational`] (no mean flight to share), or fewer runs than a batch
    /// pays for ([`MIN_BATCH`]), the runs go one by one.
    pub fn run_group_each(
        &self,
        p0: &Matrix6<f64>,
        t: &[f64],
        runs: &[EkfRunInputs],
        mut visit: impl FnMut(usize, &Vector6<f64>, &Matrix6<f64>, f64, (bool, bool)),
    ) -> Vec<Result<()>> {
        if self.stm != StmMethod::Magnus || runs.len() < MIN_BATCH {
            let each = runs.iter().enumerate();
            return each
                .map(|(i, r)| {
                    let mut v = |x: &_, p: &_, nis, used| visit(i, x, p, nis, used);
                    self.run_each(r.x0, p0, t, r.ys, r.visible, &mut v)
                })
                .collect();
        }
        let m = &self.model;
        let checked = m.check();
        let mut status: Vec<Result<()>> = runs
            .iter()
            .map(|r| {
                checked.clone()?;
                check_run(&m.sys, r.x0, p0, t, r.ys, r.visible)
            })
            .collect();
        let mut xs: Vec<Vector6<f64>> = runs.iter().map(|r| *r.x0).collect();
        let mut ps = vec![*p0; runs.len()];
        let (mut a, mut x0, mut flown) = (Vec::new(), Vec::new(), Vec::new());
        let mut live = Vec::with_capacity(runs.len());
        let zeros = vec![Vector3::zeros(); runs.len()];
        for k in 0..t.len() {
            live.clear();
            live.extend((0..runs.len()).filter(|&i| status[i].is_ok()));
            if live.is_empty() {
                break;
            }
            if let Err(e) = crate::cancel::check() {
                for &i in &live {
                    status[i] = Err(e.clone());
                }
                break;
            }
            if k > 0 {
                let dt = t[k] - t[k - 1];
                a.clear();
                x0.clear();
                for &i in &live {
                    a.push(m.sys.jacobian(&xs[i]));
                    x0.push(xs[i]);
                }
                // `flow_of`'s Taylor step, batched.
                flown.clear();
                flown.resize(live.len(), None);
                let zeros = &zeros[..live.len()];
                flow_taylor_each(&m.sys, &x0, zeros, 0.0, dt, m.tol.max_step, &mut flown);
                for (j, &i) in live.iter().enumerate() {
                    let pred = flown_or_dop853(&m.sys, &m.tol, &x0[j], dt, flown[j])
                        .and_then(|x1| magnus_on_arc(&m.sys, &m.tol, &x0[j], &a[j], x1, dt));
                    match pred {
                        Ok(pred) => (xs[i], ps[i]) = self.propagate(pred, &ps[i], &a[j], dt),
                        Err(e) => status[i] = Err(e),
                    }
                }
            }
            for &i in &live {
                if status[i].is_err() {
                    continue;
                }
                let r = &runs[i];
                match self.correct(&mut xs[i], &mut ps[i], &r.ys[k], r.visible[k]) {
                    Ok((nis, used)) => visit(i, &xs[i], &ps[i], nis, used),
                    Err(e) => status[i] = Err(e),
                }
            }
        }
        status
    }
}

/// One run's inputs to [`Ekf::run_group_each`] (the arguments of [`Ekf::run_each`] that
/// differ between runs).
#[derive(Debug, Clone, Copy)]
pub struct EkfRunInputs<'a> {
    /// Initial estimate.
    pub x0: &'a Vector6<f64>,
    /// Measurements per sample.
    pub ys: &'a [Vector6<f64>],
    /// (Earth, Moon) visible per sample.
    pub visible: &'a [(bool, bool)],
}

#[cfg(test)]
mod tests {
    use super::super::tests::model;
    use super::super::FilterRun;
    use super::*;

    /// The EKFs of a lockstep group are each run alone, to the bit: several truths with
    /// process noise and hidden samples, a run refused at its start (a non-finite x0) that
    /// does not stop the others, the batch's DOP853 fallback (`max_step` below Δt), and the
    /// variational Φ (one by one).
    #[test]
    fn a_group_of_ekfs_is_each_run_alone() {
        use crate::simulation::{simulate, ProcessNoise, SimulationConfig};
        let m = model();
        let mut cfg = SimulationConfig {
            x0: Vector6::new(1.02950089, 0.0, -0.18680810, 0.0, -0.11898000, 0.0),
            duration: 0.05,
            dt: 0.001,
            process: ProcessNoise::Uniform { half_width: 1e-3 },
            noise: m.noise,
            mode: crate::sensing::noise::NoiseMode::Additive,
            correlation: None,
            visibility: Default::default(),
            range: Default::default(),
            tol: m.tol,
            truth: Default::default(),
            faults: Default::default(),
            ephemeris: None,
        };
        cfg.faults.dropout_probability = 0.2;
        let truths: Vec<_> = (0..5)
            .map(|run| simulate(&m.sys, &cfg, 2, run).unwrap())
            .collect();
        let e0 = Vector6::new(1e-5, -1e-5, 1e-5, 1e-4, 1e-4, -1e-4);
        let p0 = Matrix6::from_diagonal(&e0.component_mul(&e0));
        let mut x0: Vec<Vector6<f64>> = truths.iter().map(|tr| tr.states[0] - e0).collect();
        x0[2][1] = f64::NAN;
        let vis: Vec<Vec<(bool, bool)>> = truths
            .iter()
            .map(|tr| {
                tr.measurements
                    .iter()
                    .map(|y| (!y[0].is_nan(), !y[3].is_nan()))
                    .collect()
            })
            .collect();
        assert!(vis.iter().flatten().any(|v| !v.0) && vis.iter().flatten().any(|v| !v.1));
        let inputs: Vec<EkfRunInputs> = (0..5)
            .map(|i| EkfRunInputs {
                x0: &x0[i],
                ys: &truths[i].measurements,
                visible: &vis[i],
            })
            .collect();
        for (stm, max_step) in [
            (StmMethod::Magnus, f64::INFINITY),
            (StmMethod::Magnus, 0.5 * cfg.dt),
            (StmMethod::Variational, f64::INFINITY),
        ] {
            let mut model = m;
            model.tol.max_step = max_step;
            let ekf = Ekf { model, stm };
            let mut runs = vec![FilterRun::default(); 5];
            let t = &truths[0].t;
            let status = ekf.run_group_each(&p0, t, &inputs, |i, x, p, nis, used| {
                runs[i].push(x, p, nis, used)
            });
            for i in 0..5 {
                let alone = ekf.run(&x0[i], &p0, t, &truths[i].measurements, &vis[i]);
                match alone {
                    Ok(alone) => {
                        assert_eq!(status[i], Ok(()), "run {i}");
                        let bits = |v: &[f64]| v.iter().map(|c| c.to_bits()).collect::<Vec<_>>();
                        let flat = |v: &[_]| -> Vec<f64> {
                            v.iter()
                                .flat_map(|m: &Matrix6<f64>| m.iter().copied())
                                .collect()
                        };
                        let flat6 = |v: &[Vector6<f64>]| -> Vec<f64> {
                            v.iter().flat_map(|m| m.iter().copied()).collect()
                        };
                        assert_eq!(bits(&flat6(&runs[i].x)), bits(&flat6(&alone.x)), "x {i}");
                        assert_eq!(bits(&flat(&runs[i].p)), bits(&flat(&alone.p)), "P {i}");
                        assert_eq!(bits(&runs[i].nis), bits(&alone.nis), "run {i}");
                        assert_eq!(runs[i].used, alone.used, "run {i}");
                    }
                    Err(e) => {
                        assert_eq!(i, 2);
                        assert_eq!(status[i], Err(e));
                        assert!(runs[i].x.is_empty());
                    }
                }
            }
        }
    }
}
