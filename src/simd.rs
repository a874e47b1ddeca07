//! The hot loops compiled a second time for AVX2 and chosen at run time (issue 17).
//!
//! The crate is built for the baseline x86-64 target: SSE2, two f64 lanes per register. A loop
//! handed to [`run`] as a [`Kernel`] is compiled twice, as it is and inside a function with
//! `#[target_feature(enable = "avx2")]`, where everything inlined into it (nalgebra's
//! fixed-size products and element-wise passes, the per-sample helpers marked
//! `#[inline(always)]` for that reason) may use four-lane registers. [`run`] takes the AVX2
//! copy when the CPU has AVX2, checked once per call (once per run of a filter), not per
//! sample; other CPUs and other architectures run the baseline copy, today's code.
//!
//! The two copies give the same bits. Without fast-math flags (Rust never sets them) LLVM
//! neither reassociates floating-point operations nor contracts a·b + c into a fused
//! multiply-add, so a wider register only computes more of the same element-wise operations
//! at once, each correctly rounded as IEEE 754 requires whatever the width: sums keep their
//! order, and reductions are not vectorized at all. FMA is deliberately not enabled (it is a
//! separate feature, not implied by AVX2): a fused operation rounds once where the baseline
//! rounds twice. Tests run each dispatched loop through both copies and compare with `==`
//! (`filters::tests::the_ekf_is_the_same_bits_on_both_code_paths`).
//!
//! `CISLUNAR_NAV_NO_AVX2` set in the environment (read once per process) keeps the baseline
//! copy on any CPU, to compare the two in one build.

use nalgebra::{Const, Matrix, RawStorage, SMatrix};

/// A loop compiled into both copies: its [`Kernel::run`] is `#[inline(always)]`, so that it
/// is inlined into the AVX2 function (a call to a function that is not inlined runs that
/// function's baseline code).
pub(crate) trait Kernel {
    /// What the loop returns.
    type Output;
    /// The loop itself.
    fn run(self) -> Self::Output;
}

/// Runs `kernel` in its AVX2 copy when the CPU has AVX2 (module notes), else as it is.
#[inline(always)]
pub(crate) fn run<K: Kernel>(kernel: K) -> K::Output {
    #[cfg(target_arch = "x86_64")]
    if avx2_chosen() {
        // SAFETY: `run_avx2` is compiled with AVX2 instructions, which are defined on this
        // CPU: `avx2_chosen` has just checked it with `is_x86_feature_detected!`.
        return unsafe { run_avx2(kernel) };
    }
    kernel.run()
}

/// The AVX2 copy of a kernel (AVX2 only, not FMA: module notes).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn run_avx2<K: Kernel>(kernel: K) -> K::Output {
    kernel.run()
}

/// Whether [`run`] takes the AVX2 copy: the CPU has AVX2, the environment does not ask for
/// the baseline, and (in tests) the thread is not inside [`baseline`].
#[cfg(target_arch = "x86_64")]
fn avx2_chosen() -> bool {
    static CHOSEN: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let chosen = *CHOSEN.get_or_init(|| {
        std::env::var_os("CISLUNAR_NAV_NO_AVX2").is_none() && is_x86_feature_detected!("avx2")
    });
    #[cfg(test)]
    let chosen = chosen && !FORCE_BASELINE.with(|f| f.get());
    chosen
}

/// Whether this machine runs the AVX2 copies (tests report which paths they compared).
#[cfg(test)]
pub(crate) fn avx2_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    return is_x86_feature_detected!("avx2");
    #[cfg(not(target_arch = "x86_64"))]
    false
}

#[cfg(test)]
thread_local! {
    static FORCE_BASELINE: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs `f` with every [`run`] on this thread taking the baseline copy (tests only).
#[cfg(test)]
pub(crate) fn baseline<R>(f: impl FnOnce() -> R) -> R {
    FORCE_BASELINE.with(|b| b.set(true));
    let out = f();
    FORCE_BASELINE.with(|b| b.set(false));
    out
}

/// The product a b as nalgebra forms it, always inlined (nalgebra's is an out-of-line call,
/// which would run its baseline code from an AVX2 copy). nalgebra's `gemm` forms column j of
/// the product as a₀ b₀ⱼ, then adds aₖ bₖⱼ + (the sum so far) for k = 1, 2, …, each entry
/// rounded after every product and every sum; this is that loop, operand for operand, so each
/// entry is the same bits (`products_are_nalgebras_to_the_bit`).
#[inline(always)]
pub(crate) fn mul<const R: usize, const K: usize, const C: usize, SA, SB>(
    a: &Matrix<f64, Const<R>, Const<K>, SA>,
    b: &Matrix<f64, Const<K>, Const<C>, SB>,
) -> SMatrix<f64, R, C>
where
    SA: RawStorage<f64, Const<R>, Const<K>>,
    SB: RawStorage<f64, Const<K>, Const<C>>,
{
    let mut out = SMatrix::<f64, R, C>::zeros();
    for j in 0..C {
        for i in 0..R {
            out[(i, j)] = a[(i, 0)] * b[(0, j)];
        }
        for k in 1..K {
            for i in 0..R {
                out[(i, j)] = a[(i, k)] * b[(k, j)] + out[(i, j)];
            }
        }
    }
    out
}

/// a + b entry by entry (nalgebra's `+`, the same bits), always inlined as [`mul`].
#[inline(always)]
pub(crate) fn add<const R: usize, const C: usize>(
    a: &SMatrix<f64, R, C>,
    b: &SMatrix<f64, R, C>,
) -> SMatrix<f64, R, C> {
    let mut out = *a;
    for (o, v) in out.iter_mut().zip(b.iter()) {
        *o += *v;
    }
    out
}

/// a s entry by entry (nalgebra's `* s`, the same bits), always inlined as [`mul`].
#[inline(always)]
pub(crate) fn scale<const R: usize, const C: usize>(
    a: &SMatrix<f64, R, C>,
    s: f64,
) -> SMatrix<f64, R, C> {
    let mut out = *a;
    for o in out.iter_mut() {
        *o *= s;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random::Rng;

    fn random<const R: usize, const C: usize>(rng: &mut Rng) -> SMatrix<f64, R, C> {
        // Mixed magnitudes and exact zeros, as in P, Φ and the gains.
        SMatrix::from_fn(|_, _| {
            let v = rng.normal() * 10f64.powi((rng.normal() * 4.0) as i32);
            if rng.normal() > 1.5 {
                0.0
            } else {
                v
            }
        })
    }

    fn same<const R: usize, const C: usize>(a: &SMatrix<f64, R, C>, b: &SMatrix<f64, R, C>) {
        assert!(
            a.iter().zip(b.iter()).all(|(x, y)| x.to_bits() == y.to_bits()),
            "{a} {b}"
        );
    }

    /// [`mul`], [`add`] and [`scale`] are nalgebra's `*`, `+` and `* s` to the bit, on the
    /// shapes the filters use (views included), in both code copies.
    #[test]
    fn products_are_nalgebras_to_the_bit() {
        struct Check(u64);
        impl Kernel for Check {
            type Output = ();
            #[inline(always)]
            fn run(self) {
                let mut rng = Rng::stream(self.0, 17);
                for _ in 0..200 {
                    let (a, b) = (random::<6, 6>(&mut rng), random::<6, 6>(&mut rng));
                    same(&mul(&a, &b), &(a * b));
                    same(&mul(&a, &b.transpose()), &(a * b.transpose()));
                    same(&add(&a, &b), &(a + b));
                    let s = rng.normal();
                    same(&scale(&a, s), &(a * s));
                    let (k, h) = (random::<6, 3>(&mut rng), random::<3, 3>(&mut rng));
                    same(&mul(&k, &h), &(k * h));
                    same(&mul(&a.fixed_columns::<3>(0), &h), &(a.fixed_columns::<3>(0) * h));
                    same(&mul(&h, &a.fixed_rows::<3>(3)), &(h * a.fixed_rows::<3>(3)));
                    let v = random::<6, 1>(&mut rng);
                    same(&mul(&a, &v), &(a * v));
                    same(&mul(&v, &v.transpose()), &(v * v.transpose()));
                    let (n, m) = (random::<9, 9>(&mut rng), random::<9, 4>(&mut rng));
                    same(&mul(&n, &m), &(n * m));
                }
            }
        }
        run(Check(1));
        baseline(|| run(Check(1)));
    }
}
