"""cislunar_nav: robust bearing-only navigation in cislunar space.

A Rust core (dynamics, integrators, sensing, LMI synthesis, observers) with a Python API in the
vocabulary of scipy, filterpy and python-control. The paper this package starts from is
"Robust Cislunar Navigation via LFT-Based H∞ Filtering with Bearing-Only Measurements".
"""

from . import (
    analysis,
    ephemeris,
    events,
    filters,
    lft,
    model,
    orbits,
    paper,
    robustness,
    sensing,
    simulation,
    synthesis,
    trade,
)
from ._core import (
    ConvergenceError,
    Cr3bp,
    HinfInfeasibleError,
    InputError,
    IntegrationError,
    SolverError,
    SynthesisError,
)
from ._core import __version__ as __version__
from .integration import PropagationResult, propagate, propagate_batch
from .units import Units

__all__ = [
    "ConvergenceError",
    "Cr3bp",
    "HinfInfeasibleError",
    "InputError",
    "IntegrationError",
    "PropagationResult",
    "SolverError",
    "SynthesisError",
    "Units",
    "analysis",
    "ephemeris",
    "events",
    "filters",
    "lft",
    "model",
    "orbits",
    "paper",
    "propagate",
    "propagate_batch",
    "robustness",
    "sensing",
    "simulation",
    "synthesis",
    "trade",
]
