"""Propagation of CR3BP trajectories, modelled on scipy's `solve_ivp`.

`propagate` has solve_ivp's argument names and result attributes, so an analyst who knows one
knows the other; the integration itself runs in Rust (DOP853 with Hairer's step control, an
adaptive Taylor-series method with heyoka's order and step rule, or fixed-step RK4), with
events from `cislunar_nav.events` located in the integrator (DOP853) and the state transition
matrix from the variational equations when ``stm=True`` (DOP853, RK4).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ._arrays import as_count, as_real
from ._core import Cr3bp, Event, InputError, _propagate, _propagate_batch

__all__ = ["PropagationResult", "propagate", "propagate_batch"]


@dataclass(frozen=True)
class PropagationResult:
    """The outcome of `propagate`, with the attributes of scipy's `OdeResult`.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Output times: every accepted step, or ``t_eval``.
    y : ndarray, shape (6, n)
        States at ``t``, one column per time (solve_ivp's layout).
    stm : ndarray, shape (n, 6, 6) or None
        State transition matrices Φ(t, t0) when ``stm=True``.
    t_events : list of ndarray
        For each event, the times it occurred.
    y_events : list of ndarray, each (k, 6)
        For each event, the states at those times.
    nfev : int
        Evaluations of the vector field (of the 42-state system when ``stm=True``).
    n_steps : int
        Accepted steps.
    status : int
        0: reached the end; 1: a terminal event; −1: the integrator failed.
    message : str
        Why it ended.
    """

    t: np.ndarray
    y: np.ndarray
    stm: np.ndarray | None
    t_events: list[np.ndarray]
    y_events: list[np.ndarray]
    nfev: int
    n_steps: int
    status: int
    message: str

    @property
    def success(self) -> bool:
        """True unless the integrator failed (status ≥ 0), as in solve_ivp."""
        return self.status >= 0


def _t_span(t_span: ArrayLike) -> tuple[float, float]:
    ts = as_real(t_span, "t_span")
    if ts.shape != (2,):
        raise InputError(f"t_span must be a pair (t0, tf), got shape {ts.shape}")
    t0, tf = float(ts[0]), float(ts[1])
    if not (math.isfinite(t0) and math.isfinite(tf)):
        raise InputError(f"t_span must be finite, got ({t0}, {tf})")
    if t0 == tf:
        raise InputError(f"t_span must have nonzero length, got ({t0}, {tf})")
    return t0, tf


def _check_system(system: object) -> Cr3bp:
    if not isinstance(system, Cr3bp):
        raise TypeError(f"system must be a cislunar_nav.Cr3bp, got {type(system).__name__}")
    return system


def _check_tolerances(rtol: float, atol: float) -> None:
    for name, v in (("rtol", rtol), ("atol", atol)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise InputError(f"{name} must be a positive finite number, got {v!r}")


def propagate(
    system: Cr3bp,
    y0: ArrayLike,
    t_span: ArrayLike,
    *,
    t_eval: ArrayLike | None = None,
    rtol: float = 1e-12,
    atol: float = 1e-12,
    method: str = "DOP853",
    stm: bool = False,
    events: Sequence[Event] | Event = (),
    max_step: float = math.inf,
    step: float | None = None,
) -> PropagationResult:
    """Integrate a CR3BP trajectory, like ``scipy.integrate.solve_ivp``.

    Parameters
    ----------
    system : Cr3bp
        The dynamics (paper eq. ``normalized_dynamics``).
    y0 : array_like, shape (6,)
        Initial state (x, y, z, ẋ, ẏ, ż) in normalized units.
    t_span : (t0, tf)
        Integration interval; tf < t0 integrates backwards.
    t_eval : array_like, optional
        Output times inside t_span, monotone in the direction of integration. Served by the
        7th-order dense output (DOP853), by the step's Taylor polynomial ("taylor"), or by
        ending RK4 steps on them. Default: every step.
    rtol, atol : float
        Local error tolerances (DOP853): each component's error is kept below
        ``atol + rtol * |y|``. rtol must be at least 100 machine epsilon.
        The Taylor method has one tolerance, ``tol = min(rtol, atol)`` (at least machine
        epsilon), used as heyoka's ``tol``: absolute while ``max|y| <= 1``, relative above.
    method : {"DOP853", "taylor", "RK4"}
        Hairer's adaptive 8(5,3) pair; the adaptive Taylor method (order
        ``ceil(-ln(tol)/2 + 1)``, step from the last two Taylor coefficients, as heyoka and
        Jorba & Zou 2005; no events, no STM); or classical fixed-step RK4 (needs `step`).
        Case-insensitive. For "taylor", ``nfev`` counts Taylor orders computed
        (steps × order).
    stm : bool
        Also integrate the variational equations Φ' = J(x) Φ, Φ(t0) = I, and return Φ at the
        output times in ``.stm``. Step control then covers all 42 components.
    events : Event or sequence of Event
        Built-in events from `cislunar_nav.events` (DOP853 only).
    max_step : float
        Largest step DOP853 or the Taylor method may take.
    step : float, optional
        RK4's largest step; each output interval is cut into equal steps no longer than this.

    Returns
    -------
    PropagationResult

    Raises
    ------
    ValueError
        Wrong shapes, non-finite or singular states, bad tolerances or times; or an output
        above the 2 GiB cap on stored output (``MAX_STORED_OUTPUT_BYTES`` in
        ``src/limits.rs``), estimated before it is allocated: 112 bytes per stored time, 688
        with ``stm=True``, times ``len(t_eval)``, or without `t_eval` times span / `step`
        (RK4) or span / `max_step`, and counted as the adaptive methods go. The message says
        which argument to change.
    """
    sys_ = _check_system(system)
    t0, tf = _t_span(t_span)
    _check_tolerances(rtol, atol)
    if isinstance(events, Event):
        events = [events]
    events = list(events)
    for e in events:
        if not isinstance(e, Event):
            raise TypeError(
                "events must be built-in descriptions from cislunar_nav.events, "
                f"got {type(e).__name__}"
            )
    te = None if t_eval is None else np.ascontiguousarray(as_real(t_eval, "t_eval")).reshape(-1)
    y0a = as_real(y0, "y0")
    if y0a.shape != (6,):
        raise InputError(f"y0 must have shape (6,), got {y0a.shape}")
    options = {
        "rtol": float(rtol),
        "atol": float(atol),
        "method": str(method),
        "stm": bool(stm),
        "events": list(events),
        "max_step": float(max_step),
        "step": None if step is None else float(step),
    }
    out = _propagate(sys_, y0a, (t0, tf), te, options)
    return PropagationResult(**out)


def propagate_batch(
    system: Cr3bp,
    y0s: ArrayLike,
    t_final: float,
    *,
    t0: float = 0.0,
    rtol: float = 1e-12,
    atol: float = 1e-12,
    max_step: float = math.inf,
    n_threads: int | None = None,
) -> np.ndarray:
    """Propagate many initial states to `t_final` in parallel (DOP853, all cores).

    Each run is integrated independently with the same step control as `propagate`, so row i
    equals ``propagate(system, y0s[i], (t0, t_final), t_eval=[t_final]).y[:, -1]`` bit for bit,
    whatever `n_threads` is. The interpreter lock is released during the work.

    Parameters
    ----------
    y0s : array_like, shape (N, 6)
        Initial states.
    t_final : float
        Common final time.
    n_threads : int, optional
        Size of a dedicated thread pool, 1 … 256 (``InputError`` above); default: rayon's
        global pool (all cores).

    Returns
    -------
    ndarray, shape (N, 6)
        Final states.
    """
    sys_ = _check_system(system)
    _check_tolerances(rtol, atol)
    _t_span((t0, t_final))
    arr = as_real(y0s, "y0s")
    if arr.ndim != 2 or arr.shape[1] != 6:
        raise InputError(f"y0s must have shape (N, 6), got {arr.shape}")
    as_count(n_threads, "n_threads", allow_none=True)
    options = {
        "rtol": float(rtol),
        "atol": float(atol),
        "max_step": float(max_step),
        "n_threads": n_threads,
    }
    return _propagate_batch(sys_, np.ascontiguousarray(arr), (float(t0), float(t_final)), options)
