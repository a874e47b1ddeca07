//! The cancel flag (src/cancel.rs): in its own test binary, since the flag is process-wide.

use _core::cancel::{self, Session, Watch};
use _core::integration::{solve_dop853, Tolerances};
use _core::{CoreError, Cr3bp};
use nalgebra::Vector6;

#[test]
fn a_request_stops_work_until_the_last_session_ends() {
    let sys = Cr3bp::new(0.01215).unwrap();
    let x0 = Vector6::new(1.02950089, 0.0, -0.18680810, 0.0, -0.11898000, 0.0);
    let tol = Tolerances::default();
    let run = || solve_dop853(&sys, 0.0, x0, 1.0, &tol, Some(&[1.0]), &[], &sys);
    let before = run().unwrap();
    {
        let _a = Session::open();
        let _b = Session::open();
        cancel::request();
        assert_eq!(run().unwrap_err(), CoreError::Interrupted);
        drop(_b);
        // One session is still open: the request holds.
        assert_eq!(run().unwrap_err(), CoreError::Interrupted);
    }
    // Cleared with the last session; the numbers are those of an unwatched run.
    assert_eq!(run().unwrap().y, before.y);
    // A watch whose hook reports a signal cancels sequential work from inside it.
    let _s = Session::open();
    let _w = Watch::install(|| true);
    let tol_slow = Tolerances {
        max_step: 1e-6,
        ..Tolerances::default()
    };
    let e = solve_dop853(&sys, 0.0, x0, 1.0, &tol_slow, Some(&[1.0]), &[], &sys).unwrap_err();
    assert_eq!(e, CoreError::Interrupted);
}
