"""cislunar_nav: robust bearing-only navigation in cislunar space.

A Rust core (dynamics, integrators, sensing, LMI synthesis, observers) with a Python API in the
vocabulary of scipy, filterpy and python-control. The paper this package starts from is
"Robust Cislunar Navigation via LFT-Based H∞ Filtering with Bearing-Only Measurements".
"""

from . import (
    analysis,
    arc_scheduled,
    design_weights,
    discrete_synthesis,
    ephemeris,
    events,
    filter_names,
    filters,
    guaranteed_cost,
    integration,
    lft,
    model,
    orbits,
    paper,
    parameter_box,
    periodic_h2,
    reproduce,
    robustness,
    schedule_geometry,
    scheduled,
    sensing,
    sensing_precision,
    simulation,
    synthesis,
    synthesis_crosscheck,
    trade,
    units,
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
    "arc_scheduled",
    "design_weights",
    "discrete_synthesis",
    "ephemeris",
    "events",
    "filter_names",
    "filters",
    "guaranteed_cost",
    "integration",
    "lft",
    "model",
    "orbits",
    "paper",
    "parameter_box",
    "periodic_h2",
    "propagate",
    "propagate_batch",
    "reproduce",
    "robustness",
    "schedule_geometry",
    "scheduled",
    "sensing",
    "sensing_precision",
    "simulation",
    "synthesis",
    "synthesis_crosscheck",
    "trade",
    "units",
]
