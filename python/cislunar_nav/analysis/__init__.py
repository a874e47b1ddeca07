"""Metrics of a filter's estimate against the truth: errors, consistency, settling.

`evaluate` compares one `filters.Estimate` with the `simulation.Truth` it ran on; `compare`
tabulates several filters, one row per filter, for comparison tables. `pcrlb` is the floor
they are judged against: the posterior Cramér–Rao lower bound of a scenario over time, with
`monte_carlo_rms` and `plot_pcrlb` to set Monte Carlo RMS beside it.

Definitions (error e = x − x̂, truth minus estimate, at each sample):

- **RMS and maximum per axis**: over all samples, per state component, in normalized units and
  in km (position) and m/s (velocity) through `cislunar_nav.Units`. ``rms_position`` is the RMS
  of the position error norm, √(mean ‖e_pos‖²).
- **NEES** (normalized estimation error squared) per sample, eᵀ P⁻¹ e, for filters with a
  covariance. For a consistent filter it is χ² with 6 degrees of freedom; the two-sided 95 %
  bounds *per sample* are χ²₆ quantiles 0.025 and 0.975 (1.237, 14.449). ``nees_inside`` is
  the fraction of samples inside; ``nees_above`` (error larger than the filter claims:
  optimistic) and ``nees_below`` (pessimistic) split the rest.
- **Time to settle**: the first sample time t_s after which the position error norm stays
  below ``settle_tol`` (default 1e-5 DU ≈ 3.84 km, the paper's figure) at every later sample;
  t[0] if it is below throughout, NaN if the last sample is above.
"""

from __future__ import annotations

from .accuracy_floor import Pcrlb, monte_carlo_rms, pcrlb, plot_pcrlb
from .metrics import AXES, Evaluation, compare, evaluate, nees_bounds

__all__ = [
    "AXES",
    "Evaluation",
    "Pcrlb",
    "compare",
    "evaluate",
    "monte_carlo_rms",
    "nees_bounds",
    "pcrlb",
    "plot_pcrlb",
]
