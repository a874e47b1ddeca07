//! A JPL SPK kernel (DE421 and its kind) as an [`EphemerisSource`], read by the `anise` crate
//! (nyx-space's SPICE replacement): anise parses the DAF file and evaluates its Chebyshev
//! segments (SPK types 2 and 3); this module picks the segments of the Earth (399 about the
//! Earth–Moon barycentre 3), the Moon (301 about 3) and the Sun (10 about the solar-system
//! barycentre 0, less the barycentre 3 about 0), and converts km and km/s to DU and DU/TU.
//!
//! A kernel is loaded once per path and process and kept for the life of the process
//! ([`SpkEphemeris::load`]): DE421 is 16.8 MB, and every truth run of a study shares it.

use std::collections::HashMap;
use std::sync::{Mutex, OnceLock};

use anise::naif::daf::datatypes::{Type2ChebyshevSet, Type3ChebyshevSet};
use anise::naif::daf::{DafDataType, NAIFDataSet, NAIFSummaryRecord};
use anise::naif::spk::summary::SPKSummaryRecord;
use anise::naif::SPK;
use nalgebra::{Vector3, Vector6};

use super::{seconds_per_tu, BodyPositions, BodyStates, EphemerisSource, KM_PER_DU};
use crate::error::{CoreError, Result};

/// NAIF codes.
const SSB: i32 = 0;
const EMB: i32 = 3;
const SUN: i32 = 10;
const MOON: i32 = 301;
const EARTH: i32 = 399;

/// One segment's Chebyshev data.
enum Segment {
    Type2(Type2ChebyshevSet<'static>, SPKSummaryRecord),
    Type3(Type3ChebyshevSet<'static>, SPKSummaryRecord),
}

impl std::fmt::Debug for Segment {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (a, b) = self.span();
        write!(f, "Segment [{a}, {b}]")
    }
}

impl Segment {
    /// Position (km) and velocity (km/s) at `et`.
    #[inline]
    fn evaluate(&self, et: f64) -> Result<(Vector3<f64>, Vector3<f64>)> {
        let r = match self {
            Segment::Type2(d, s) => d.evaluate(et, s),
            Segment::Type3(d, s) => d.evaluate(et, s),
        };
        r.map_err(|e| CoreError::InvalidInput(format!("ephemeris evaluation at {et} s TDB: {e}")))
    }

    fn span(&self) -> (f64, f64) {
        let s = match self {
            Segment::Type2(_, s) | Segment::Type3(_, s) => s,
        };
        (s.start_epoch_et_s, s.end_epoch_et_s)
    }
}

/// The Earth, the Moon and the Sun of an SPK kernel.
#[derive(Debug)]
pub struct SpkEphemeris {
    /// The file it came from.
    pub path: String,
    earth: Segment,
    moon: Segment,
    sun: Segment,
    emb: Segment,
    coverage: (f64, f64),
}

fn segment(spk: &'static SPK, target: i32, center: i32) -> Result<Segment> {
    let bad = |what: String| CoreError::InvalidInput(format!("SPK kernel: {what}"));
    // DE kernels hold one segment per body for their whole span: take the one of `target`.
    let (summary, blk, idx) = spk
        .summary_from_id(target)
        .map_err(|e| bad(format!("no segment for NAIF body {target}: {e}")))?;
    if summary.center_id != center {
        return Err(bad(format!(
            "body {target} is given about {}, expected {center}",
            summary.center_id
        )));
    }
    let summary = *summary;
    match summary.data_type() {
        Ok(DafDataType::Type2ChebyshevTriplet) => Ok(Segment::Type2(
            spk.nth_data::<Type2ChebyshevSet>(blk, idx)
                .map_err(|e| bad(e.to_string()))?,
            summary,
        )),
        Ok(DafDataType::Type3ChebyshevSextuplet) => Ok(Segment::Type3(
            spk.nth_data::<Type3ChebyshevSet>(blk, idx)
                .map_err(|e| bad(e.to_string()))?,
            summary,
        )),
        other => Err(bad(format!(
            "body {target}: SPK data type {other:?} is not supported (types 2 and 3 are)"
        ))),
    }
}

impl SpkEphemeris {
    /// The kernel at `path`, loaded on first use and shared afterwards.
    pub fn load(path: &str) -> Result<&'static SpkEphemeris> {
        static CACHE: OnceLock<Mutex<HashMap<String, &'static SpkEphemeris>>> = OnceLock::new();
        let cache = CACHE.get_or_init(|| Mutex::new(HashMap::new()));
        let mut map = cache.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(e) = map.get(path) {
            return Ok(e);
        }
        let spk = SPK::load(path).map_err(|e| {
            CoreError::InvalidInput(format!(
                "ephemeris_path {path:?} is not a readable SPK kernel: {e}"
            ))
        })?;
        // Kept for the process's life (module notes): the segments borrow from it.
        let spk: &'static SPK = Box::leak(Box::new(spk));
        let earth = segment(spk, EARTH, EMB)?;
        let moon = segment(spk, MOON, EMB)?;
        let sun = segment(spk, SUN, SSB)?;
        let emb = segment(spk, EMB, SSB)?;
        let coverage = [&earth, &moon, &sun, &emb]
            .iter()
            .map(|s| s.span())
            .fold((f64::MIN, f64::MAX), |(a, b), (c, d)| (a.max(c), b.min(d)));
        let e: &'static SpkEphemeris = Box::leak(Box::new(SpkEphemeris {
            path: path.to_string(),
            earth,
            moon,
            sun,
            emb,
            coverage,
        }));
        map.insert(path.to_string(), e);
        Ok(e)
    }

    /// Position (km) and velocity (km/s) of the Earth, the Moon and the Sun about the
    /// Earth–Moon barycentre.
    pub fn states_km(&self, et: f64) -> Result<[(Vector3<f64>, Vector3<f64>); 3]> {
        let e = self.earth.evaluate(et)?;
        let m = self.moon.evaluate(et)?;
        let s = self.sun.evaluate(et)?;
        let b = self.emb.evaluate(et)?;
        Ok([e, m, (s.0 - b.0, s.1 - b.1)])
    }
}

impl EphemerisSource for SpkEphemeris {
    fn states(&self, et: f64) -> Result<BodyStates> {
        let [e, m, s] = self.states_km(et)?;
        let v = KM_PER_DU / seconds_per_tu();
        let st = |(r, w): (Vector3<f64>, Vector3<f64>)| {
            Vector6::new(
                r[0] / KM_PER_DU,
                r[1] / KM_PER_DU,
                r[2] / KM_PER_DU,
                w[0] / v,
                w[1] / v,
                w[2] / v,
            )
        };
        Ok(BodyStates {
            earth: st(e),
            moon: st(m),
            sun: st(s),
        })
    }

    fn positions(&self, et: f64) -> Result<BodyPositions> {
        let s = self.states(et)?;
        Ok(s.positions())
    }

    fn coverage(&self) -> (f64, f64) {
        self.coverage
    }
}
