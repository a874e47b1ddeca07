//! Proves the Clarabel build (semidefinite cones on the system OpenBLAS) on two SDPs whose
//! optima are known by hand, in the two shapes the synthesis will use: a matrix variable, and a
//! scalar bound inside a linear matrix inequality. Clarabel's PSD triangle cone holds the upper
//! triangle column by column, off-diagonal entries scaled by √2, in the form A x + s = b.

use clarabel::algebra::*;
use clarabel::solver::*;

fn quiet() -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-10)
        .tol_gap_rel(1e-10)
        .tol_feas(1e-10)
        .build()
        .unwrap()
}

/// min tr(C X) s.t. tr(X) = 1, X ⪰ 0 equals λ_min(C). For C = [[2, 1], [1, 2]]: 1, attained
/// at X = v vᵀ with v = (1, −1)/√2.
#[test]
fn min_eigenvalue_by_matrix_variable() {
    let s2 = 2f64.sqrt();
    // x = svec(X) = (X11, √2 X12, X22); tr(C X) = 2 X11 + 2 X12 + 2 X22.
    let p = CscMatrix::<f64>::zeros((3, 3));
    let q = [2.0, 2.0 / s2, 2.0];
    let a = CscMatrix::from(&[
        [1.0, 0.0, 1.0],  // tr X = 1 (zero cone)
        [-1.0, 0.0, 0.0], // s = x in the PSD triangle cone
        [0.0, -1.0, 0.0],
        [0.0, 0.0, -1.0],
    ]);
    let b = [1.0, 0.0, 0.0, 0.0];
    let cones = [ZeroConeT(1), PSDTriangleConeT(2)];
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, quiet()).unwrap();
    solver.solve();
    assert_eq!(solver.solution.status, SolverStatus::Solved);
    assert!(
        (solver.solution.obj_val - 1.0).abs() < 1e-8,
        "{}",
        solver.solution.obj_val
    );
    let x = &solver.solution.x;
    assert!(
        (x[0] - 0.5).abs() < 1e-6 && (x[1] / s2 + 0.5).abs() < 1e-6 && (x[2] - 0.5).abs() < 1e-6
    );
}

/// min t s.t. t I − M ⪰ 0 equals λ_max(M). For M = [[2, 1, 0], [1, 2, 0], [0, 0, −1]]: 3.
#[allow(clippy::needless_range_loop)] // (i, j) are the matrix indices of the triangle order
#[test]
fn max_eigenvalue_by_lmi() {
    let s2 = 2f64.sqrt();
    let m = [[2.0, 1.0, 0.0], [1.0, 2.0, 0.0], [0.0, 0.0, -1.0]];
    // s = svec(t I − M) = b − A t with b = −svec(M), A = −svec(I).
    let mut rows = Vec::new();
    let mut b = Vec::new();
    for j in 0..3 {
        for i in 0..=j {
            let scale = if i == j { 1.0 } else { s2 };
            rows.push([if i == j { -1.0 } else { 0.0 }]);
            b.push(-scale * m[i][j]);
        }
    }
    let a = CscMatrix::from(&rows);
    let p = CscMatrix::<f64>::zeros((1, 1));
    let q = [1.0];
    let cones = [PSDTriangleConeT(3)];
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, quiet()).unwrap();
    solver.solve();
    assert_eq!(solver.solution.status, SolverStatus::Solved);
    assert!(
        (solver.solution.x[0] - 3.0).abs() < 1e-8,
        "{}",
        solver.solution.x[0]
    );
}
