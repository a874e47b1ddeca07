//! Event functions located during integration: plane crossings, distance thresholds to a
//! primary, and range extrema (dr/dt = 0). Each is a scalar g(x) on the 6-state; an event is a
//! sign change of g across an accepted step, refined on the dense output by Brent's method.

use nalgebra::Vector3;

use crate::dynamics::{Body, Cr3bp};
use crate::error::{ensure, Result};

/// What an event watches.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EventKind {
    /// State component `index` (0..6: x, y, z, ẋ, ẏ, ż) crossing `value`.
    Component { index: usize, value: f64 },
    /// The distance to a primary crossing `radius` (direction −1: falling below it).
    Distance { body: Body, radius: f64 },
    /// The range to a primary reaching an extremum: g = (r − r_body)·v = r dr/dt.
    RangeRate { body: Body },
}

/// An event with its direction filter and terminal count.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Event {
    /// What is watched.
    pub kind: EventKind,
    /// +1: only g rising through zero; −1: only falling; 0: both.
    pub direction: i8,
    /// 0: record only; k > 0: stop the integration at the k-th occurrence.
    pub terminal: u32,
}

impl Event {
    /// A checked event.
    pub fn new(kind: EventKind, direction: i8, terminal: u32) -> Result<Self> {
        ensure((-1..=1).contains(&direction), || {
            format!("event direction must be -1, 0 or +1, got {direction}")
        })?;
        match kind {
            EventKind::Component { index, value } => {
                ensure(index < 6, || {
                    format!("state component index must be 0..5, got {index}")
                })?;
                ensure(value.is_finite(), || {
                    format!("event value must be finite, got {value}")
                })?;
            }
            EventKind::Distance { radius, .. } => {
                ensure(radius.is_finite() && radius > 0.0, || {
                    format!("event radius must be positive and finite, got {radius}")
                })?;
            }
            EventKind::RangeRate { .. } => {}
        }
        Ok(Self {
            kind,
            direction,
            terminal,
        })
    }

    /// The event function at a state (first six components of `y`).
    #[inline]
    pub fn g(&self, sys: &Cr3bp, y: &[f64]) -> f64 {
        match self.kind {
            EventKind::Component { index, value } => y[index] - value,
            EventKind::Distance { body, radius } => {
                let c = sys.primary(body);
                (Vector3::new(y[0], y[1], y[2]) - c).norm() - radius
            }
            EventKind::RangeRate { body } => {
                let c = sys.primary(body);
                (y[0] - c[0]) * y[3] + (y[1] - c[1]) * y[4] + (y[2] - c[2]) * y[5]
            }
        }
    }

    /// Whether the change from `g_old` to `g_new` over a step is an event of this one's
    /// direction. A zero at the start of a step is not a new crossing (it was counted at the end
    /// of the previous step, or it is the initial state).
    #[inline]
    pub fn triggered(&self, g_old: f64, g_new: f64) -> bool {
        if g_old == 0.0 {
            return false;
        }
        let up = g_old < 0.0 && g_new >= 0.0;
        let down = g_old > 0.0 && g_new <= 0.0;
        match self.direction {
            1 => up,
            -1 => down,
            _ => up || down,
        }
    }
}

/// Brent's root finder on [a, b] with f(a)·f(b) ≤ 0, to a tolerance of a few ulp of t (the
/// resolution of the time axis), as in R. P. Brent, Algorithms for Minimization
/// without Derivatives, ch. 4.
pub fn brent<F: FnMut(f64) -> f64>(mut f: F, a0: f64, b0: f64, fa0: f64, fb0: f64) -> f64 {
    let (mut a, mut b, mut fa, mut fb) = (a0, b0, fa0, fb0);
    if fa == 0.0 {
        return a;
    }
    if fb == 0.0 {
        return b;
    }
    let mut c = a;
    let mut fc = fa;
    let mut d = b - a;
    let mut e = d;
    for _ in 0..200 {
        if (fb > 0.0) == (fc > 0.0) {
            c = a;
            fc = fa;
            d = b - a;
            e = d;
        }
        if fc.abs() < fb.abs() {
            a = b;
            b = c;
            c = a;
            fa = fb;
            fb = fc;
            fc = fa;
        }
        let tol = 2.0 * f64::EPSILON * b.abs() + 2.0 * f64::EPSILON;
        let m = 0.5 * (c - b);
        if m.abs() <= tol || fb == 0.0 {
            return b;
        }
        if e.abs() < tol || fa.abs() <= fb.abs() {
            d = m;
            e = m;
        } else {
            let s = fb / fa;
            let (mut p, mut q);
            if a == c {
                p = 2.0 * m * s;
                q = 1.0 - s;
            } else {
                let qq = fa / fc;
                let r = fb / fc;
                p = s * (2.0 * m * qq * (qq - r) - (b - a) * (r - 1.0));
                q = (qq - 1.0) * (r - 1.0) * (s - 1.0);
            }
            if p > 0.0 {
                q = -q;
            } else {
                p = -p;
            }
            if 2.0 * p < (3.0 * m * q - (tol * q).abs()).min((e * q).abs()) {
                e = d;
                d = p / q;
            } else {
                d = m;
                e = m;
            }
        }
        a = b;
        fa = fb;
        b += if d.abs() > tol { d } else { tol.copysign(m) };
        fb = f(b);
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn brent_finds_cubic_root() {
        let f = |x: f64| x * x * x - 2.0;
        let r = brent(f, 0.0, 2.0, f(0.0), f(2.0));
        assert!((r - 2f64.cbrt()).abs() < 1e-15);
    }

    #[test]
    fn direction_filter() {
        let e = Event::new(
            EventKind::Component {
                index: 1,
                value: 0.0,
            },
            1,
            0,
        )
        .unwrap();
        assert!(e.triggered(-1.0, 1.0));
        assert!(!e.triggered(1.0, -1.0));
        assert!(!e.triggered(0.0, 1.0));
        assert!(Event::new(
            EventKind::Component {
                index: 6,
                value: 0.0
            },
            0,
            0
        )
        .is_err());
        assert!(Event::new(
            EventKind::Component {
                index: 0,
                value: 0.0
            },
            2,
            0
        )
        .is_err());
    }
}
