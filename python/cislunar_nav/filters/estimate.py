"""A filter's output on a truth run."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Estimate:
    """A filter's output on a truth run.

    Attributes
    ----------
    name : str
    t : (n,) times
    x : (n, 6) estimates at t
    P : (n, 6, 6) covariances, or None (the H∞ observer has none)
    info : dict
        Filter-specific diagnostics (for the observer: the ρ used, the range status, clamping).
    """

    name: str
    t: np.ndarray
    x: np.ndarray
    P: np.ndarray | None = None
    info: dict[str, Any] = field(default_factory=dict)
