"""Robustness: the stress suite (`stress_suite`: the H∞ observer, EKF and UKF under every named
departure from their model, against the floor) and the bake-off (`bakeoff`: every estimator of
the package, model compensation, the extended H∞ filter and the robust updates included, on
every case, with its cost).
"""

from __future__ import annotations

from .bakeoff import (
    ESTIMATORS,
    BakeoffResult,
    bakeoff,
    bounded_observer,
    certified_designs,
    paper_designs,
    plot_bakeoff,
    write_bakeoff,
)
from .compensation import dmc_tradeoff
from .suite import FILTERS, LABELS, StressResult, label, plot_stress, stress_suite, write_stress

__all__ = [
    "ESTIMATORS",
    "FILTERS",
    "LABELS",
    "BakeoffResult",
    "StressResult",
    "bakeoff",
    "bounded_observer",
    "certified_designs",
    "dmc_tradeoff",
    "label",
    "paper_designs",
    "plot_bakeoff",
    "plot_stress",
    "stress_suite",
    "write_bakeoff",
    "write_stress",
]
