//! The box of ranges ρ = (r₁, r₂) (the paper's Table I): the one box type of the package.
//! It sits below both the LPV model (`model`, whose design holds over it) and the sensing
//! layer (`sensing::noise`, whose range-linear weights of eq. `sensor-noises` span it).

use crate::error::{ensure, Result};

/// The box of ranges ρ = (r₁, r₂) over which a design holds (the paper's Table I). The
/// range-linear noise weights of `sensing` are defined across it too.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeBox {
    /// Smallest r₁.
    pub r1_min: f64,
    /// Largest r₁.
    pub r1_max: f64,
    /// Smallest r₂.
    pub r2_min: f64,
    /// Largest r₂.
    pub r2_max: f64,
}

impl RangeBox {
    /// The paper's Table I.
    pub const PAPER: RangeBox = RangeBox {
        r1_min: 0.9495,
        r1_max: 1.1112,
        r2_min: 0.0111,
        r2_max: 0.2010,
    };

    /// A checked box: finite, positive (the model has 1/r), min < max for each range.
    pub fn new(r1_min: f64, r1_max: f64, r2_min: f64, r2_max: f64) -> Result<Self> {
        let bounds = [
            ("r1_min", r1_min),
            ("r1_max", r1_max),
            ("r2_min", r2_min),
            ("r2_max", r2_max),
        ];
        for (name, v) in bounds {
            ensure(v.is_finite(), || {
                format!("parameter box: {name} must be finite, got {v}")
            })?;
        }
        for (name, lo, hi) in [("r1", r1_min, r1_max), ("r2", r2_min, r2_max)] {
            ensure(lo > 0.0, || {
                format!("parameter box: {name}_min must be positive, got {lo}")
            })?;
            ensure(lo < hi, || {
                format!("parameter box: {name}_min must be below {name}_max, got [{lo}, {hi}]")
            })?;
        }
        Ok(Self {
            r1_min,
            r1_max,
            r2_min,
            r2_max,
        })
    }

    /// Whether (r₁, r₂) lies in the box.
    pub fn contains(&self, r1: f64, r2: f64) -> bool {
        (self.r1_min..=self.r1_max).contains(&r1) && (self.r2_min..=self.r2_max).contains(&r2)
    }
}
