"""The envelope of the ranges along an orbit: the parameter box of the design (Table I)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from .. import events
from .._arrays import as_real
from .._core import Cr3bp, InputError
from .._core import _range_extremes as _core_range_extremes
from ..integration import PropagationResult, propagate

if TYPE_CHECKING:
    pass

from ..parameter_box import ParameterBox
from ._common import _TABLE_I, _check_system
from .periodic import PeriodicOrbit

# ---------------------------------------------------------------------------------------------
# The parameter box


#: The paper's Table I as printed.
PAPER_TABLE_I = ParameterBox(*_TABLE_I)


def _range_extremes(system: Cr3bp, x0: np.ndarray, duration: float) -> ParameterBox:
    r = _core_range_extremes(system, x0, float(duration), rtol=1e-12, atol=1e-12)
    return ParameterBox(*r, mu=system.mu)


def _revolution(system: Cr3bp, x0: np.ndarray) -> float:
    """Time of the second y = 0 crossing of a state on y = 0 (one revolution of a near-periodic
    symmetric orbit)."""
    sol = propagate(
        system,
        x0,
        (0.0, 2 * math.pi),
        t_eval=[],
        events=events.plane_crossing("y", 0.0, terminal=2),
    )
    if sol.status != 1:
        raise InputError("the state does not cross y = 0 twice within 2π TU; pass duration=")
    return float(sol.t_events[0][1])


def parameter_box(
    system: Cr3bp,
    orbit_or_trajectory: PeriodicOrbit | PropagationResult | ArrayLike,
    *,
    n_periods: float = 1,
    margin: float = 0.05,
    duration: float | None = None,
) -> ParameterBox:
    """The (r1, r2) box of an orbit or trajectory, widened by a relative margin.

    The extremes are the zeros of dr/dt (the `events.range_extremum` event, r·v = 0) located by
    the integrator on its 7th-order dense output, plus the end points of the span; no sampling.
    Each extreme is then widened: min·(1 − margin), max·(1 + margin).

    Parameters
    ----------
    system : Cr3bp
    orbit_or_trajectory : PeriodicOrbit, PropagationResult or array_like (6,)
        - a `PeriodicOrbit`: its state over `n_periods` periods;
        - a `PropagationResult`: the same trajectory re-integrated from its first state (last
          state if it ran backwards) over its span, with range events;
        - a state (6,): over `duration`, or if not given and the state is on y = 0, over
          `n_periods` revolutions, a revolution ending at its second y = 0 crossing (e.g.
          t ≈ 1.60997 for the paper's x(0)).
    n_periods : float
        Number of periods (orbit or state).
    margin : float
        Relative widening, in [0, 1). The paper's Table I is the corrected paper orbit with 5 %.
    duration : float, optional
        Span for a state (normalized time).

    Returns
    -------
    ParameterBox
    """
    sys_ = _check_system(system)
    if not (math.isfinite(n_periods) and n_periods > 0):
        raise InputError(f"n_periods must be positive and finite, got {n_periods!r}")
    if not (math.isfinite(margin) and 0 <= margin < 1):
        raise InputError(f"margin must lie in [0, 1), got {margin!r}")
    if isinstance(orbit_or_trajectory, PeriodicOrbit):
        if orbit_or_trajectory.system != sys_:
            raise InputError("the orbit was computed for another system")
        x0 = np.asarray(orbit_or_trajectory.state0)
        span = n_periods * orbit_or_trajectory.period
    elif isinstance(orbit_or_trajectory, PropagationResult):
        tr = orbit_or_trajectory
        if tr.t.size < 2:
            raise InputError("the trajectory needs at least two output times")
        span = float(tr.t[-1] - tr.t[0])
        x0 = np.ascontiguousarray(tr.y[:, 0] if span > 0 else tr.y[:, -1])
        span = abs(span)
    else:
        x0 = as_real(orbit_or_trajectory, "orbit_or_trajectory")
        if x0.shape != (6,):
            raise InputError(f"a state must have shape (6,), got {x0.shape}")
        if duration is not None:
            span = float(duration)
        elif abs(x0[1]) <= 1e-12:
            span = n_periods * _revolution(sys_, x0)
        else:
            raise InputError("a state off y = 0 needs duration=")
    return _range_extremes(sys_, x0, span).widened(margin)
