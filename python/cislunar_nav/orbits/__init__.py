"""Periodic orbits: NRHOs, the L2 halo family, and the parameter box of the paper's Table I.

The observer's guarantees hold inside a box of ranges ρ = (r1, r2) (paper eq. ``r1r2`` and the
LFT r_k = r̄_k (1 + δ_k r̃_k), |δ_k| ≤ 1); the box comes from the orbit. This module goes from an
orbit to that box:

- `correct_periodic`: differential correction (single shooting with the state transition
  matrix) of an orbit symmetric about the x–z plane, e.g. the paper's x(0);
- `HaloFamily` / `halo_family`: the L2 halo family by pseudo-arclength continuation, from
  near-planar halos (period ≈ 14.8 days) down through the NRHOs to a perilune of 1 800 km,
  searchable by period or perilune radius; `nrho` picks one NRHO, including the 9:2
  synodic-resonant preset;
- `parameter_box`: the extremes of r1 and r2 along an orbit or trajectory, found as events
  dr/dt = 0 in the integrator (not by sampling), widened by a relative margin;
- `plot`: the orbit in the rotating frame, three views, in km.

All numerics run in Rust (``cislunar_nav._core``) with the interpreter lock released.

Which trajectory gives Table I
------------------------------
The paper computed its box "from trajectory analysis" of its x(0), which is periodic only to
about 2e-6. Both the uncorrected trajectory over its own revolution (second y = 0 crossing,
t ≈ 1.60997) and the corrected orbit give Table I to four decimals with a 5 % margin (checked in
``tests/test_orbits.py``). This package's convention is the **corrected orbit**: it is what the
paper's state approximates, and its box does not depend on how many revolutions are taken,
whereas the uncorrected trajectory drifts away from the orbit (its r1_max changes in the sixth
digit by the second revolution, and the orbit is unstable, |λ| ≈ 2.63 per revolution, so the
drift grows from there).
"""

from __future__ import annotations

from .._core import ConvergenceError
from ..parameter_box import ParameterBox
from ._common import NRHO_PRESETS, PAPER_X0, SYNODIC_MONTH_DAYS
from .family import HaloFamily, halo_family, nrho
from .periodic import PeriodicOrbit, correct_periodic
from .plotting import plot
from .range_envelope import PAPER_TABLE_I, parameter_box

__all__ = [
    "NRHO_PRESETS",
    "PAPER_TABLE_I",
    "PAPER_X0",
    "SYNODIC_MONTH_DAYS",
    "ConvergenceError",
    "HaloFamily",
    "ParameterBox",
    "PeriodicOrbit",
    "correct_periodic",
    "halo_family",
    "nrho",
    "parameter_box",
    "plot",
]
