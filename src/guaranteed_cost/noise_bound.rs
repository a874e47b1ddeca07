//! A full (anisotropic) bound S̄ ≽ Sₖ on a set of innovation covariances, for the H2 design's
//! measurement noise (`sensing.range_noise.full_bound`).
//!
//! The per-channel isotropic bound blkdiag(a I₃, b I₃) ≽ Sₖ must cover each Sₖ's largest
//! direction (the along-range error of the triangulated ranges) in every direction, so the
//! gain cannot use the good ones. Here S̄ is any symmetric matrix above every sample. Its size
//! is measured in the samples' own units: with M = mean Sₖ and Tₖ = M^{-1/2} Sₖ M^{-1/2},
//! minimize tr S̃ subject to S̃ ≽ Tₖ + ε I for every k, and S̄ = M^{1/2} S̃ M^{1/2}, so
//! tr(M⁻¹ S̄) is the least: the relative inflation of every direction counts alike (a plain
//! trace would be dominated by the along-range directions and would inflate the small ones
//! freely). The congruence by M^{1/2} keeps S̄ ≽ Sₖ. The SDP may be posed on every `every`-th
//! sample only (a long arc has 10⁵ samples, and neighbours differ little); S̄ is then
//! multiplied by c = max(1, maxₖ λ_max(S̄⁻¹ Sₖ)) over *all* samples, computed from the
//! matrices themselves, so the bound holds for every sample whatever the solver's accuracy.

use nalgebra::{DMatrix, Matrix6, SymmetricEigen};

use crate::error::{ensure, CoreError, Result};
use crate::lmi::{BlockExpr, LmiProblem, Sense, SolveSettings};

/// The bound of the module notes.
#[derive(Debug, Clone)]
pub struct NoiseBound {
    /// S̄ ≽ Sₖ for every sample.
    pub s: Matrix6<f64>,
    /// tr(M⁻¹ S̄), M the samples' mean (6 for a constant sample).
    pub relative_trace: f64,
    /// The factor c ≥ 1 the solve's S̄ was multiplied by (to cover every sample).
    pub scale: f64,
    /// Clarabel's status and iterations.
    pub status: String,
    /// Interior-point iterations.
    pub iterations: u32,
}

/// M^{±1/2} of a symmetric positive definite M.
fn sqrt_pair(m: &Matrix6<f64>) -> Result<(Matrix6<f64>, Matrix6<f64>)> {
    let e = SymmetricEigen::new(0.5 * (m + m.transpose()));
    let top = e.eigenvalues.max();
    ensure(e.eigenvalues.min() > 1e-14 * top && top.is_finite(), || {
        format!(
            "samples must have a positive definite mean, got eigenvalues {:?}",
            e.eigenvalues.as_slice()
        )
    })?;
    let root = e.eigenvalues.map(f64::sqrt);
    let v = e.eigenvectors;
    let up = v * Matrix6::from_diagonal(&root) * v.transpose();
    let down = v * Matrix6::from_diagonal(&root.map(|x| 1.0 / x)) * v.transpose();
    Ok((up, down))
}

/// The least relative-trace bound S̄ ≽ Sₖ over the samples (module notes), the SDP posed on
/// every `every`-th sample (≥ 1); `margin` is ε.
pub fn noise_bound(
    samples: &[Matrix6<f64>],
    every: usize,
    margin: f64,
    settings: &SolveSettings,
) -> Result<NoiseBound> {
    ensure(!samples.is_empty(), || {
        "samples must not be empty".to_string()
    })?;
    ensure(samples.iter().flatten().all(|v| v.is_finite()), || {
        "samples must be finite".to_string()
    })?;
    ensure(
        samples
            .iter()
            .all(|s| (s - s.transpose()).amax() <= 1e-12 * s.amax()),
        || "samples must be symmetric".to_string(),
    )?;
    ensure(every >= 1, || "every must be at least 1".to_string())?;
    ensure(margin.is_finite() && margin >= 0.0, || {
        format!("margin must be finite and >= 0, got {margin}")
    })?;
    let mean = samples.iter().sum::<Matrix6<f64>>() / samples.len() as f64;
    let (up, down) = sqrt_pair(&mean)?;
    let mut pb = LmiProblem::new();
    let s = pb.symmetric(6);
    pb.minimize_trace(s, 1.0)?;
    for (k, sk) in samples.iter().enumerate().step_by(every) {
        let t = down * sk * down;
        let t = 0.5 * (t + t.transpose());
        let mut e = BlockExpr::new(&[6]);
        e.symmetric_var(0, s, 1.0)?;
        e.constant(0, 0, &DMatrix::from_iterator(6, 6, t.iter().map(|v| -v)))?;
        pb.constrain(&format!("sample {k}"), e, Sense::PositiveDefinite, margin)?;
    }
    let sol = pb.solve(settings)?;
    if !sol.solved && !sol.stalled {
        return Err(CoreError::Synthesis(format!(
            "noise bound: Clarabel finished with status {} after {} iterations",
            sol.status, sol.iterations
        )));
    }
    let st = s.value(&sol.x);
    let st = Matrix6::from_iterator(st.iter().copied());
    let mut bar = up * 0.5 * (st + st.transpose()) * up;
    // The exact cover: c = max λ_max(S̄^{-1/2} Sₖ S̄^{-1/2}).
    let (_, inv_root) = sqrt_pair(&bar)?;
    let c = samples
        .iter()
        .map(|sk| {
            let w = inv_root * sk * inv_root;
            SymmetricEigen::new(0.5 * (w + w.transpose()))
                .eigenvalues
                .max()
        })
        .fold(1.0, f64::max);
    bar *= c;
    let minv = down * down;
    Ok(NoiseBound {
        s: bar,
        relative_trace: (minv * bar).trace(),
        scale: c,
        status: sol.status,
        iterations: sol.iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two rank-one-plus-floor samples in orthogonal directions: the bound is their
    /// elementwise cover, and one sample gives itself (times 1 + ε).
    #[test]
    fn covers_its_samples_and_is_tight_on_one() {
        let mut a = Matrix6::identity() * 0.01;
        a[(0, 0)] = 1.0;
        let mut b = Matrix6::identity() * 0.01;
        b[(3, 3)] = 4.0;
        let nb = noise_bound(&[a, b], 1, 1e-9, &SolveSettings::default()).unwrap();
        for s in [a, b] {
            assert!((nb.s - s).symmetric_eigenvalues().min() >= -1e-12);
        }
        // Diagonal samples: the least cover is their elementwise maximum.
        let want =
            Matrix6::from_diagonal(&nalgebra::Vector6::new(1.0, 0.01, 0.01, 4.0, 0.01, 0.01));
        assert!((nb.s - want).amax() < 1e-6 * 4.0, "{}", nb.s);
        let one = noise_bound(&[a], 1, 1e-9, &SolveSettings::default()).unwrap();
        assert!((one.s - a).amax() < 1e-6, "{}", one.s);
        assert!((one.relative_trace - 6.0).abs() < 1e-5);
        assert!(noise_bound(&[], 1, 0.0, &SolveSettings::default()).is_err());
        // Posed on a alone, the cover factor lifts it over b: c = 4/0.01 on axis 3.
        let half = noise_bound(&[a, b], 2, 1e-9, &SolveSettings::default()).unwrap();
        assert!((half.scale - 400.0).abs() < 1e-3, "{}", half.scale);
        assert!((half.s - b).symmetric_eigenvalues().min() >= -1e-12);
        assert!(noise_bound(&[Matrix6::zeros()], 1, 0.0, &SolveSettings::default()).is_err());
    }
}
