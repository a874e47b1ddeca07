//! The flow across one short interval (a sample interval of the truth or of a filter's
//! prediction), the hot loop of every Monte Carlo run.
//!
//! [`solve_dop853`] with `t_eval = [tf]` estimates an initial step, stores its output in vectors
//! and formats its output-size message on every call. Over a 10-s sample interval of the
//! paper's orbit at rtol = atol = 1e-12, its initial step estimate already reaches tf, so it
//! takes exactly one step of tf − t0; [`flow_dop853`] takes that step directly and keeps it
//! when its error estimate accepts it (the same test, the same arithmetic), falling back to the
//! adaptive solve otherwise (a span too long for one step, a non-finite state).

use std::cell::RefCell;

use nalgebra::{SVector, Vector3, Vector6};

use super::dop853::Stages;
use super::taylor::{Jet, Jets, FLOW_LEN};
use super::{all_finite, solve_dop853, OdeSystem, Tolerances};
use crate::dynamics::Cr3bp;
use crate::error::Result;

thread_local! {
    // The filters' jet: `flow_decaying` writes every order it reads, so what an earlier
    // flight left in it never reaches a result (the same bits on any thread).
    static JET: RefCell<Jet> = RefCell::new(Jet::new());
    // The batches' jet (`flow_taylor_each`), boxed: 8 lanes × 21 orders × 13 series, 17 KB.
    static JETS: RefCell<Box<Jets<LANES, FLOW_LEN>>> = RefCell::new(Box::default());
}

/// States flown side by side by [`flow_taylor_each`]: eight lanes, one AVX-512, two AVX2 or
/// four SSE2 registers per coefficient. Measured on the flights of one sample interval of the NRHO
/// (a scratch benchmark, one thread): 62–65 ns per state in lanes of eight against 135–155 ns
/// one by one; four lanes 72–75 ns, twelve 67–70 ns.
pub const LANES: usize = 8;

/// The fewest states worth a batch of [`flow_taylor_each`]: a batch costs the same for one
/// state as for [`LANES`] (its idle lanes are padded), about 330 ns per batch in the AVX-512
/// copy and 490 ns in the baseline one against 135–155 ns per state one by one, so it pays
/// from three states (AVX-512) or four (baseline). The lockstep groups of a study
/// (`simulation::simulate_group_into`, `Ekf::run_group_each`) fly fewer one by one.
pub const MIN_BATCH: usize = 4;

/// The CR3BP state at offset `h` from `x0` with the acceleration a₀ e^(−c t) added (c = 0: a
/// held one; a₀ = 0: the CR3BP), by one Taylor step exact to double precision
/// ([`Jet::flow_decaying`], as the truth flies), on a jet kept per thread. `None` when |h|
/// exceeds `max_step` or one step does not converge (a span long against the orbit's time
/// scale, a non-finite state): the caller then integrates by [`flow_dop853`] at its
/// tolerances. (The observer keeps its RK4 step: four evaluations of the vector field cost
/// less than the jet's short, latency-bound recurrences, measured 0.8× as fast with this
/// step.)
/// Over a 10-s sample it replaces a DOP853 step whose own error is at rounding too (its
/// estimate accepts the whole interval at rtol = 1e-12 with a wide margin), so the two
/// differ by a few roundings per interval.
pub fn flow_taylor(
    sys: &Cr3bp,
    x0: &Vector6<f64>,
    a0: &Vector3<f64>,
    c: f64,
    h: f64,
    max_step: f64,
) -> Option<Vector6<f64>> {
    if h.is_nan() || h.abs() > max_step {
        return None;
    }
    JET.with(|jet| jet.borrow_mut().flow_decaying(sys, x0, a0, c, h))
}

/// [`flow_taylor`] for many states over the same `h`, each with its own a₀ (the UKF's sigma
/// points): `out[i]` is `flow_taylor(sys, &x0[i], &a0[i], c, h, max_step)` to the bit
/// ([`Jets::flow_batch`], [`LANES`] states at a time; a last, partial batch is padded with
/// copies of its last state, whose results are dropped).
///
/// # Panics
/// If `x0`, `a0` and `out` differ in length (the caller's own arrays, not user data).
pub fn flow_taylor_each(
    sys: &Cr3bp,
    x0: &[Vector6<f64>],
    a0: &[Vector3<f64>],
    c: f64,
    h: f64,
    max_step: f64,
    out: &mut [Option<Vector6<f64>>],
) {
    assert!(x0.len() == a0.len() && x0.len() == out.len());
    if h.is_nan() || h.abs() > max_step {
        out.fill(None);
        return;
    }
    let batch = Batch { sys, x0, a0, c, h };
    #[cfg(target_arch = "x86_64")]
    if wide_lanes() {
        JETS.with(|jets| {
            // SAFETY: the CPU has every feature `fly_avx512` is compiled for (`wide_lanes`).
            unsafe { fly_avx512(&mut jets.borrow_mut(), &batch, out) }
        });
        return;
    }
    JETS.with(|jets| fly(&mut jets.borrow_mut(), &batch, out));
}

/// One call's flights (the arguments of [`flow_taylor_each`]).
struct Batch<'a> {
    sys: &'a Cr3bp,
    x0: &'a [Vector6<f64>],
    a0: &'a [Vector3<f64>],
    c: f64,
    h: f64,
}

/// The batches of [`flow_taylor_each`]; inlined into the baseline caller and into
/// [`fly_avx512`], so that the lane loops of [`Jets::flow_batch`] are compiled for each.
#[inline(always)]
fn fly(jets: &mut Jets<LANES, FLOW_LEN>, b: &Batch, out: &mut [Option<Vector6<f64>>]) {
    let chunks = b.x0.chunks(LANES).zip(b.a0.chunks(LANES));
    for ((x, a), o) in chunks.zip(out.chunks_mut(LANES)) {
        let xs: [Vector6<f64>; LANES] = std::array::from_fn(|l| x[l.min(x.len() - 1)]);
        let as_: [Vector3<f64>; LANES] = std::array::from_fn(|l| a[l.min(a.len() - 1)]);
        let mut res = [None; LANES];
        jets.flow_batch(b.sys, &xs, &as_, b.c, b.h, &mut res);
        o.copy_from_slice(&res[..o.len()]);
    }
}

/// The AVX-512 features of [`fly_avx512`] (x86-64-v4's set).
#[cfg(target_arch = "x86_64")]
fn has_avx512() -> bool {
    std::is_x86_feature_detected!("avx512f")
        && std::is_x86_feature_detected!("avx512dq")
        && std::is_x86_feature_detected!("avx512vl")
        && std::is_x86_feature_detected!("avx512bw")
        && std::is_x86_feature_detected!("avx512cd")
}

/// Whether the batches take [`fly_avx512`]: the CPU has AVX-512 and
/// `CISLUNAR_NAV_NO_AVX512` is unset (the switch compares the two copies on one machine).
/// Read once per process.
#[cfg(target_arch = "x86_64")]
fn wide_lanes() -> bool {
    static WIDE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *WIDE.get_or_init(|| has_avx512() && std::env::var_os("CISLUNAR_NAV_NO_AVX512").is_none())
}

/// [`fly`] compiled for AVX-512: each of the jet's lane loops is one 8-wide instruction
/// instead of four SSE2 ones. Measured (a scratch benchmark, one thread, the UKF's 13 points
/// over one 10-s interval of the NRHO): 652 ns a call against 979 ns for the baseline copy;
/// batches of 16 lanes took 616 ns, of 24 843 ns, and for 19 points with a decaying
/// acceleration (the DMC's) eight lanes were the fastest (1 266 ns; 16 lanes 1 918, 24 lanes
/// 1 335), so the copy keeps [`LANES`]. The same bits as the baseline copy: the same operations in
/// the same order, each correctly rounded in either width (additions, products, quotients
/// and square roots are IEEE operations lane by lane, and rustc contracts no a·b + c into a
/// fused one, although the feature set includes FMA).
/// `batched_flights_are_the_same_bits_in_either_width` compares the two.
///
/// # Safety
/// The CPU must have the features enabled here ([`has_avx512`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx512bw,avx512cd")]
unsafe fn fly_avx512(
    jets: &mut Jets<LANES, FLOW_LEN>,
    b: &Batch,
    out: &mut [Option<Vector6<f64>>],
) {
    fly(jets, b, out)
}

/// The state at `tf` of y' = f(t, y) from (t0, y0) by DOP853 (module notes): one step of
/// tf − t0 when it meets the tolerances and `max_step`, else [`solve_dop853`] to `tf`.
/// `geometry` is the fallback's (it has no events).
pub fn flow_dop853<S: OdeSystem<N>, const N: usize>(
    sys: &S,
    t0: f64,
    y0: &SVector<f64, N>,
    tf: f64,
    tol: &Tolerances,
    geometry: &Cr3bp,
) -> Result<SVector<f64, N>> {
    let h = tf - t0;
    if let Some(y) = one_step(sys, t0, y0, h, tol) {
        return Ok(y);
    }
    solve_dop853(sys, t0, *y0, tf, tol, Some(&[tf]), &[], geometry)?.final_state(t0)
}

/// One DOP853 step of `h` from (t0, y0) if the adaptive solver's acceptance test passes.
#[inline]
fn one_step<S: OdeSystem<N>, const N: usize>(
    sys: &S,
    t0: f64,
    y0: &SVector<f64, N>,
    h: f64,
    tol: &Tolerances,
) -> Option<SVector<f64, N>> {
    let valid = tol.validate().is_ok() && h.is_finite() && h != 0.0;
    if !valid || h.abs() > tol.max_step || !all_finite(y0) {
        return None;
    }
    // The adaptive solver's smallest step (it refuses a span below it).
    let min_step = (10.0
        * ((t0 + h.signum() * f64::EPSILON * t0.abs().max(f64::MIN_POSITIVE)) - t0).abs())
    .max(10.0 * f64::MIN_POSITIVE);
    if h.abs() < min_step {
        return None;
    }
    let f = sys.rhs(t0, y0);
    if !all_finite(&f) {
        return None;
    }
    let mut stages = Stages::<N>::new();
    let y = stages.step(sys, t0, y0, &f, h);
    let scale = y0.zip_map(&y, |a, b| tol.atol + a.abs().max(b.abs()) * tol.rtol);
    let err = stages.error_norm(h, &scale);
    (err.is_finite() && err < 1.0 && all_finite(&y)).then_some(y)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::{augment_with_identity, Variational};

    fn paper_state() -> nalgebra::Vector6<f64> {
        nalgebra::Vector6::new(1.02950089, 0.0, -0.18680810, 0.0, -0.11898000, 0.0)
    }

    /// The batched flights are the single jet's, lane by lane, to the bit: sigma-point-like
    /// clouds along 3.7 revolutions (13 and 19 states: full and partial batches), each with
    /// its own DMC acceleration, decaying (c = 1e4 per TU) and held (c = 0); batches mixing
    /// the orbit's phases and accelerations of 1e-14 … 1e-1, whose single flights stop at
    /// three or more orders (a batch that stopped every lane at its first lane's order fails
    /// here; one that summed each lane past its own order would not, its extra terms being
    /// below half an ulp); and batches holding
    /// a non-finite state and a state 1e-9 DU from the Moon's centre (the series does not
    /// converge over the step), whose lanes are `None` as the single jet's are, and a span
    /// above a finite `max_step`.
    #[test]
    fn batched_flights_are_the_single_flights_to_the_bit() {
        let sys = Cr3bp::new(0.01215).unwrap();
        let dt = 10.0 / 375_699.0;
        let tol = Tolerances::default();
        let single = |x: &Vector6<f64>, a: &Vector3<f64>, c: f64, h: f64, max_step: f64| {
            let y = flow_taylor(&sys, x, a, c, h, max_step);
            (y, JET.with(|j| j.borrow().order))
        };
        let mut x = paper_state();
        let mut along = Vec::new();
        let mut compared = 0;
        for step in 0..60 {
            for (n, c) in [(13, 0.0), (19, 1e4), (5, 0.0)] {
                let x0: Vec<Vector6<f64>> = (0..n)
                    .map(|i| x + Vector6::from_fn(|j, _| 1e-4 * ((i * 6 + j + step) as f64).sin()))
                    .collect();
                let a0: Vec<Vector3<f64>> = (0..n)
                    .map(|i| Vector3::from_fn(|j, _| 1e-6 * ((i * 3 + j) as f64).cos()))
                    .collect();
                let mut out = vec![None; n];
                flow_taylor_each(&sys, &x0, &a0, c, dt, tol.max_step, &mut out);
                for i in 0..n {
                    let (one, _) = single(&x0[i], &a0[i], c, dt, tol.max_step);
                    assert!(one.is_some());
                    assert_eq!(out[i], one, "step {step}, n {n}, lane {i}");
                    compared += 1;
                }
            }
            along.push(x);
            x = flow_dop853(&sys, 0.0, &x, 0.1, &tol, &sys).unwrap();
        }
        assert_eq!(compared, 60 * 37);
        // Every phase of the orbit in one batch of 12 and one of 20 (a partial batch), with
        // decaying accelerations from 1e-14 to 1e-1 DU/TU²: the larger ones need more orders.
        for n in [12, 20] {
            let x0: Vec<Vector6<f64>> = (0..n).map(|i| along[i * 59 / (n - 1)]).collect();
            let a0: Vec<Vector3<f64>> = (0..n)
                .map(|i| Vector3::repeat(10f64.powf(-14.0 + 13.0 * i as f64 / (n - 1) as f64)))
                .collect();
            let mut out = vec![None; n];
            flow_taylor_each(&sys, &x0, &a0, 1e4, dt, tol.max_step, &mut out);
            let mut orders = std::collections::BTreeSet::new();
            for i in 0..n {
                let (one, order) = single(&x0[i], &a0[i], 1e4, dt, tol.max_step);
                assert!(one.is_some());
                assert_eq!(out[i], one, "mixed batch of {n}, lane {i}");
                orders.insert(order);
            }
            assert!(orders.len() >= 3, "orders in the batch: {orders:?}");
        }
        // Lanes that fail beside lanes that fly.
        let mut x0 = vec![paper_state(); 10];
        x0[2][0] = f64::NAN;
        x0[7] = Vector6::new(1.0 - 0.01215 + 1e-9, 0.0, 0.0, 0.0, 3.0, 0.0);
        let a0 = vec![Vector3::zeros(); 10];
        let mut out = vec![None; 10];
        flow_taylor_each(&sys, &x0, &a0, 0.0, 0.05, tol.max_step, &mut out);
        for i in 0..10 {
            assert_eq!(out[i], single(&x0[i], &a0[i], 0.0, 0.05, tol.max_step).0);
        }
        assert!(out[2].is_none() && out[7].is_none() && out[0].is_some());
        // A span above a finite max_step is declined before any flight, as one by one.
        flow_taylor_each(&sys, &x0, &a0, 0.0, 0.02, 0.01, &mut out);
        assert!(out.iter().all(Option::is_none));
        assert!(single(&x0[0], &a0[0], 0.0, 0.02, 0.01).0.is_none());
        assert!(single(&x0[0], &a0[0], 0.0, 0.02, 0.05).0.is_some());
    }

    /// The AVX-512 copy of the batches and the baseline one give the same bits, on states
    /// over the whole orbit with held, decaying and large accelerations (orders 3 and up),
    /// partial batches, and lanes that fail. [`flow_taylor_each`] takes the AVX-512 copy
    /// where the CPU has it, so the test above compares that copy with the single jet; this
    /// one compares the two copies. Skipped (with a note) on a CPU without AVX-512.
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn batched_flights_are_the_same_bits_in_either_width() {
        if !has_avx512() {
            eprintln!("no AVX-512 on this CPU: only the baseline copy runs here");
            return;
        }
        let sys = Cr3bp::new(0.01215).unwrap();
        let tol = Tolerances::default();
        let dt = 10.0 / 375_699.0;
        let mut jets = Box::<Jets<LANES, FLOW_LEN>>::default();
        let mut x = paper_state();
        let mut compared = 0;
        for step in 0..80 {
            for (n, c, scale) in [
                (13, 0.0, 1e-6),
                (19, 1e4, 1e-6),
                (5, 0.0, 0.0),
                (20, 1e4, 1e-1),
            ] {
                let mut x0: Vec<Vector6<f64>> = (0..n)
                    .map(|i| x + Vector6::from_fn(|j, _| 1e-4 * ((i * 6 + j + step) as f64).sin()))
                    .collect();
                if step % 10 == 3 {
                    x0[1][2] = f64::NAN;
                }
                let a0: Vec<Vector3<f64>> = (0..n)
                    .map(|i| Vector3::from_fn(|j, _| scale * ((i * 3 + j) as f64).cos()))
                    .collect();
                let batch = Batch {
                    sys: &sys,
                    x0: &x0,
                    a0: &a0,
                    c,
                    h: dt,
                };
                let (mut base, mut wide) = (vec![None; n], vec![None; n]);
                fly(&mut jets, &batch, &mut base);
                // SAFETY: the CPU has AVX-512 (checked above).
                unsafe { fly_avx512(&mut jets, &batch, &mut wide) };
                assert_eq!(base, wide, "step {step}, batch of {n}");
                compared += base.iter().filter(|y| y.is_some()).count();
            }
            x = flow_dop853(&sys, 0.0, &x, 0.08, &tol, &sys).unwrap();
        }
        assert!(compared > 80 * 55, "flights compared: {compared}");
    }

    /// Over a 10-s sample interval (2.66e-5 TU) the adaptive solver's first step reaches tf,
    /// so one step is the adaptive result to the bit, for the state and with the STM; across
    /// perilune too. A span too long for one step (0.5 TU) is the adaptive result, which
    /// differs from one step of the whole span.
    #[test]
    fn one_step_is_the_adaptive_solve_over_a_sample_interval() {
        let sys = Cr3bp::new(0.01215).unwrap();
        let tol = Tolerances::default();
        let dt = 10.0 / 375_699.0;
        let mut x = paper_state();
        for _ in 0..40 {
            let fast = flow_dop853(&sys, 0.3, &x, 0.3 + dt, &tol, &sys).unwrap();
            let slow = solve_dop853(&sys, 0.3, x, 0.3 + dt, &tol, Some(&[0.3 + dt]), &[], &sys);
            assert_eq!(fast, slow.unwrap().y[0]);
            let y0 = augment_with_identity(&x);
            let var = Variational(&sys);
            let fast = flow_dop853(&var, 0.0, &y0, dt, &tol, &sys).unwrap();
            let slow = solve_dop853(&var, 0.0, y0, dt, &tol, Some(&[dt]), &[], &sys).unwrap();
            assert_eq!(fast, slow.y[0]);
            // Every 0.04 TU, perilune (t ≈ 0.8) included.
            x = flow_dop853(&sys, 0.0, &x, 0.04, &tol, &sys).unwrap();
        }
        let long = flow_dop853(&sys, 0.0, &paper_state(), 0.5, &tol, &sys).unwrap();
        let adaptive = solve_dop853(&sys, 0.0, paper_state(), 0.5, &tol, None, &[], &sys).unwrap();
        assert!(adaptive.n_steps > 1);
        assert_eq!(long, *adaptive.y.last().unwrap());
        let mut st = Stages::<6>::new();
        let f = sys.rhs(0.0, &paper_state());
        assert_ne!(long, st.step(&sys, 0.0, &paper_state(), &f, 0.5));
        // max_step below the span and bad tolerances take the adaptive path and its errors.
        let capped = Tolerances {
            max_step: dt / 3.0,
            ..tol
        };
        let a = flow_dop853(&sys, 0.0, &paper_state(), dt, &capped, &sys).unwrap();
        let b = solve_dop853(
            &sys,
            0.0,
            paper_state(),
            dt,
            &capped,
            Some(&[dt]),
            &[],
            &sys,
        );
        assert_eq!(a, b.unwrap().y[0]);
        let bad = Tolerances { rtol: 0.0, ..tol };
        assert!(flow_dop853(&sys, 0.0, &paper_state(), dt, &bad, &sys).is_err());
    }
}
