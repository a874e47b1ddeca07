//! Where a study's time goes, per phase, measured in the core on the calling thread (the
//! per-sample budget of `make bench`): the same work as [`study_group_in`], with a clock
//! around each phase, so the parts are measured, not inferred by subtraction from separate
//! calls.
//!
//! Per lockstep group of runs (as one worker of `monte_carlo` takes them, up to
//! [`LANES`](crate::integration::LANES) runs): the whole group once (the study as it runs, in
//! buffers reused across the groups as a worker reuses them, warmed by one untimed group),
//! then its phases again, each timed: the truths ([`simulate_group_into`]), the bookkeeping
//! (visibility flags, the initial estimates, the results), and each filter with its streamed
//! metrics. The metrics' own share is timed by replaying the accumulator on that filter's
//! errors (with P0 for a filter that has a covariance: the NEES solve's cost does not depend
//! on P's values).
//!
//! On 64-bit Linux the clock is the calling thread's CPU time (`CLOCK_THREAD_CPUTIME_ID`): on a
//! shared machine the time a thread waits for a core is not counted, so the phases of one
//! call are comparable whatever the load. Elsewhere, wall time.

use cpu_clock::Instant;

use nalgebra::Vector6;

use super::{
    check_study, group_size, initial_estimate, run_filter_group, study_group_in,
    visibility_flags_into, GroupBuffers, MetricsAccumulator, TradeFilter, TradeSettings,
};
use crate::dynamics::Cr3bp;
use crate::error::{ensure, Result};
use crate::simulation::{simulate_group_into, SimulationConfig};

#[cfg(all(target_os = "linux", target_pointer_width = "64"))]
mod cpu_clock {
    #[repr(C)]
    struct Timespec {
        tv_sec: i64,
        tv_nsec: i64,
    }

    extern "C" {
        fn clock_gettime(clock: i32, ts: *mut Timespec) -> i32;
    }

    const CLOCK_THREAD_CPUTIME_ID: i32 = 3;

    /// A reading of the calling thread's CPU clock.
    pub struct Instant(f64);

    impl Instant {
        pub fn now() -> Self {
            let mut ts = Timespec {
                tv_sec: 0,
                tv_nsec: 0,
            };
            // SAFETY: `ts` is a valid, writable timespec; the clock id is Linux's.
            let rc = unsafe { clock_gettime(CLOCK_THREAD_CPUTIME_ID, &mut ts) };
            debug_assert_eq!(rc, 0);
            Self(ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9)
        }

        pub fn elapsed(&self) -> std::time::Duration {
            std::time::Duration::from_secs_f64((Self::now().0 - self.0).max(0.0))
        }
    }
}

#[cfg(not(all(target_os = "linux", target_pointer_width = "64")))]
mod cpu_clock {
    pub use std::time::Instant;
}

/// Seconds spent per phase over the runs of [`time_study`] (module notes).
#[derive(Debug, Clone, PartialEq)]
pub struct PhaseTimes {
    /// Samples over all runs (divide by it for a per-sample cost).
    pub samples: usize,
    /// The whole study runs.
    pub study: f64,
    /// The truth runs.
    pub truth: f64,
    /// Visibility flags, initial estimates, results.
    pub bookkeeping: f64,
    /// Each filter with its metrics, in the filters' order.
    pub filters: Vec<f64>,
    /// The metrics accumulation alone, per filter (included in `filters`).
    pub metrics: Vec<f64>,
}

/// Times runs `first_run` … `first_run + n_runs − 1` of a study, phase by phase, on the
/// calling thread (module notes).
pub fn time_study(
    sys: &Cr3bp,
    cfg: &SimulationConfig,
    filters: &[TradeFilter],
    s: &TradeSettings,
    seed: u64,
    runs: std::ops::Range<u64>,
) -> Result<PhaseTimes> {
    ensure(!runs.is_empty(), || "need at least one run".to_string())?;
    check_study(sys, cfg, filters, s)?;
    let mut out = PhaseTimes {
        samples: 0,
        study: 0.0,
        truth: 0.0,
        bookkeeping: 0.0,
        filters: vec![0.0; filters.len()],
        metrics: vec![0.0; filters.len()],
    };
    let mut replay = s.clone();
    replay.errors.keep = true;
    replay.errors.every = 1;
    // The study's groups on one worker, and the buffers it reuses across them (`monte_carlo`),
    // warmed by one untimed group as a worker's are after its first: a long study's first
    // touch of its pages is a few groups among hundreds, here it would be one of one or two.
    let size = group_size(runs.end - runs.start, 1, cfg.n_samples());
    let mut buf = GroupBuffers::default();
    let warm = runs.start..(runs.start + size).min(runs.end);
    std::hint::black_box(study_group_in(&mut buf, sys, cfg, filters, s, seed, warm));
    let mut lo = runs.start;
    while lo < runs.end {
        let group = lo..(lo + size).min(runs.end);
        lo = group.end;
        let ids: Vec<u64> = group.clone().collect();

        let clock = Instant::now();
        let results = study_group_in(&mut buf, sys, cfg, filters, s, seed, group);
        std::hint::black_box(results.into_iter().collect::<Result<Vec<_>>>()?);
        out.study += clock.elapsed().as_secs_f64();

        // The phases again, in the same (warm) buffers.
        let clock = Instant::now();
        let status = simulate_group_into(sys, cfg, seed, &ids, &mut buf.truths[..ids.len()]);
        out.truth += clock.elapsed().as_secs_f64();
        status.into_iter().collect::<Result<Vec<_>>>()?;
        let truths = &buf.truths[..ids.len()];
        out.samples += truths.iter().map(|tr| tr.t.len()).sum::<usize>();

        let clock = Instant::now();
        for (tr, v) in truths.iter().zip(&mut buf.visible) {
            visibility_flags_into(tr, v);
        }
        let x0_hat = ids
            .iter()
            .map(|&run| initial_estimate(cfg, s, seed, run))
            .collect::<Result<Vec<_>>>()?;
        let live: Vec<usize> = (0..ids.len()).collect();
        let mut results = Vec::with_capacity(filters.len());
        out.bookkeeping += clock.elapsed().as_secs_f64();

        for (i, f) in filters.iter().enumerate() {
            let clock = Instant::now();
            let runs = run_filter_group(f, &buf, s, &x0_hat, &live);
            out.filters[i] += clock.elapsed().as_secs_f64();
            let clock = Instant::now();
            results.push(std::hint::black_box(
                runs.into_iter().collect::<Result<Vec<_>>>()?,
            ));
            out.bookkeeping += clock.elapsed().as_secs_f64();

            let replayed = run_filter_group(f, &buf, &replay, &x0_hat, &live);
            let p = (!matches!(f, TradeFilter::Hinf(_))).then_some(&s.p0);
            for run in replayed {
                let (_, errors) = run?;
                let clock = Instant::now();
                let mut acc =
                    MetricsAccumulator::new(p.is_some(), s.nees_bounds, s.divergence_threshold);
                for e in &errors {
                    acc.add(std::hint::black_box(e as &Vector6<f64>), p);
                }
                std::hint::black_box(acc.finish());
                out.metrics[i] += clock.elapsed().as_secs_f64();
            }
        }
        std::hint::black_box(results);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trade::tests::setup;

    /// Every phase is timed over every sample of every run (the whole runs take some CPU
    /// time), and a bad study is refused as `monte_carlo` refuses it.
    #[test]
    fn every_phase_is_timed() {
        let (sys, cfg, filters, s) = setup();
        let t = time_study(&sys, &cfg, &filters, &s, 3, 0..2).unwrap();
        assert_eq!(t.samples, 2 * cfg.n_samples());
        assert!(t.study > 0.0 && t.truth > 0.0 && t.bookkeeping >= 0.0);
        assert_eq!((t.filters.len(), t.metrics.len()), (2, 2));
        for (f, m) in t.filters.iter().zip(&t.metrics) {
            assert!(*f > 0.0 && *m >= 0.0);
        }
        assert!(time_study(&sys, &cfg, &filters, &s, 3, 0..0).is_err());
        assert!(time_study(&sys, &cfg, &[], &s, 3, 0..1).is_err());
    }
}
