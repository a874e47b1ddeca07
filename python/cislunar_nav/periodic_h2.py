"""The periodic H2 observer: a gain and a Lyapunov matrix that vary continuously along the
orbit, scheduled on the orbit's clock, so that the certificate has no switch to pay for.

The arc-scheduled design (`arc_scheduled`) certifies each arc alone, but its arcs' Lyapunov
matrices differ in shape and a switch a → b costs c = λ_max(P_b Xₐ) (up to 1 400 with the
full noise bound). Here P, Y and Z are linear in time between K + 1 nodes t₀ < … < t_K =
t₀ + T of one period of the reference orbit, periodic (P_K = P₀), with L(t) = P(t)⁻¹Y(t)
(``src/guaranteed_cost/periodic.rs``, Allerhand & Shaked 2011 for the piecewise-linear
Lyapunov function). With X = P⁻¹, Ẋ ≽ A_cl X + X A_clᵀ + B_cl B_clᵀ and Σ(t₀) ≼ X(t₀) give
Σ(t) ≼ X(t) for all t (X − Σ obeys a Lyapunov equation with a positive forcing); in P this is
the LMI [Ṗ + He(P A + Y C_y), P B_w + Y D_w; ·, −I] ≼ 0, affine in (Ṗ, P, Y) and in the
vertex, imposed at both ends of each segment × its polytope's vertices (bi-affine in (t, θ),
so it holds on the whole segment × polytope). [Z_k, C_z; C_zᵀ, P_k] ≻ 0 at the nodes bounds
the position's covariance on the segment; the time mean of tr Z over the period (trapezoid,
exact for a linear Z) is minimized, and its square root is the certified steady RMS.

**The segments.** Segment k's range box and loop noise come from the reference orbit's
samples whose clock time falls in [t_k − margin, t_{k+1} + margin] (the scenario's truth,
both revolutions of a 3-TU run): the box is their envelope widened by `range_margin`
relative, the noise either the isotropic per-channel bound of `effective_noise` over their
ranges, or the full 6 × 6 `full_bound` over their innovation covariances (`noise="full"`,
as in `arc_scheduled`; it covers those samples' lines of sight only). Nodes are uniform in
the orbit's phase ψ (`arc_scheduled.orbit_phase`, ln r₂ based) by default, hence dense near
perilune where the geometry and the noise change fast, or uniform in time.

**The schedule is the clock, not the estimate.** The certificate needs Ṗ known, so the
observer reads L(t) and segment k's box at the run's time τ = (t + offset) mod T (Rust,
``src/arc_schedule.rs``'s `ClockGain`, P(t)⁻¹Y(t) solved exactly at each sample and held over
the sample interval, as every gain of the observer is). A phase taken from the estimate moves
at a rate driven by the measurement noise (white in the model), which no finite rate bound
covers, so that variant is not offered. What the certificate covers: a truth whose ranges at
clock time t lie in the box of t's segment and whose innovation noise lies below the
segment's bound — the tube around the reference orbit that `verify` checks along the
reference samples — with the noise first order in the bearing errors, and the LPV error
model of the nonlinear loop.

**The transient.** The decay rate α of V = eᵀP(t)e (the largest α with Ṗ + He(P A_cl) +
2αP ≼ 0 at every end × vertex, again bi-affine so it holds everywhere; computed after the
solve) gives Σ(t) ≼ (1 + ε e^{−2α(t − t₀)}) X(t) from Σ(t₀) ≼ (1 + ε) X(t₀) (the argument of
`arc_scheduled`, with no switch): `bound_along`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from . import _core, paper
from ._core import InputError
from .arc_scheduled import PHASE_PERIOD, check_tube, envelope_box, orbit_phase
from .design_weights import weighted_model
from .filters.filter_model import default_P0
from .guaranteed_cost import DU_KM, h2_options
from .model import LpvModel
from .sensing.noise import ConstantNoise
from .sensing.range_noise import effective_noise, full_bound, orbit_covariances
from .synthesis import NoiseSpec, vertex_matrices

__all__ = ["PeriodicDesign", "assemble", "clock_nodes", "segment_data", "synthesize_periodic"]


def clock_nodes(
    k: int, period: float, spacing: str = "phase", reference: dict[str, Any] | None = None
) -> np.ndarray:
    """K + 1 nodes from 0 to the period: uniform in time, or uniform in the cumulated change
    of the orbit's phase ψ over one period of `reference` (``tau`` the samples' clock times,
    ``psi`` their phase), which puts them densest near perilune.

    Parameters
    ----------
    k : int
        Segments, 1 … 256.
    period : float
        T (TU), positive.
    spacing : {"phase", "time"}
    reference : dict, optional
        Needed for "phase": ``tau`` (N,) in [0, T) and ``psi`` (N,).

    Returns
    -------
    ndarray (K + 1,)
    """
    if not (isinstance(k, int | np.integer) and 1 <= int(k) <= 256):
        raise InputError(f"k must be an integer from 1 to 256, got {k!r}")
    if not (math.isfinite(period) and period > 0):
        raise InputError(f"period must be positive and finite, got {period!r}")
    if spacing == "time":
        return np.linspace(0.0, float(period), int(k) + 1)
    if spacing != "phase":
        raise InputError(f"spacing must be 'phase' or 'time', got {spacing!r}")
    if reference is None:
        raise InputError("spacing='phase' needs the reference orbit")
    order = np.argsort(reference["tau"], kind="stable")
    tau, psi = reference["tau"][order], reference["psi"][order]
    # |Δψ| on the phase circle (ψ wraps from 2 to 0 at perilune).
    step = np.abs((np.diff(psi) + PHASE_PERIOD / 2) % PHASE_PERIOD - PHASE_PERIOD / 2)
    arc = np.concatenate([[0.0], np.cumsum(step)])
    t = np.concatenate([[0.0], tau, [float(period)]])
    s = np.concatenate([[0.0], arc, [arc[-1]]])
    nodes = np.interp(np.linspace(0.0, arc[-1], int(k) + 1), s, t)
    nodes[0], nodes[-1] = 0.0, float(period)
    if not (np.diff(nodes) > 0).all():
        raise InputError(f"{k} segments leave an empty one; use fewer")
    return nodes


def _in_window(tau: np.ndarray, lo: float, hi: float, period: float) -> np.ndarray:
    """Whether clock times τ lie in [lo, hi] on the circle of length `period`."""
    if hi - lo >= period:
        return np.ones(tau.shape, dtype=bool)
    return (tau - lo) % period <= hi - lo


@dataclass(frozen=True)
class PeriodicDesign:
    """A periodic H2 gain L(t) = P(t)⁻¹Y(t) on the orbit's clock (module notes).

    Run it with `filters.HinfObserver(design)`: the core evaluates L(t) and clamps ρ to the
    box of t's segment at each sample.

    Attributes
    ----------
    nodes : ndarray (K + 1,)
        t₀ = 0 … t_K = T (TU, clock time).
    P, Y : ndarray (K, 6, 6)
        At the nodes (node K is node 0), original units; Y = P L.
    Z : ndarray (K, 3, 3)
        Z_k ≽ C_z P_k⁻¹ C_zᵀ (DU²).
    bound : float
        Time mean of tr Z(t) over the period (DU²).
    boxes : ndarray (K, 4)
        Each segment's range box.
    noise_roots : ndarray (K, 6, 6)
        R_k with D_w = [0, R_k] (rad √TU): R_k R_kᵀ / Δt bounds the innovation covariance.
    vertices : list of ndarray (V, 5)
        Each segment's θ vertices.
    period, offset, margin, range_margin : float
        T; the run's t = 0 on the clock; the window and box widenings.
    noise : str
        "isotropic" or "full".
    model : LpvModel
        μ and the weights (B_w, the measurement scale).
    box : tuple
        The hull of the segments' boxes.
    alpha : float
        Decay rate of eᵀP(t)e (per TU), from the solution.
    reference : dict
        ``t``, ``tau``, ``rho``, ``states``, ``sigma0`` of the reference orbit.
    report : dict
        Clarabel's ``status``, ``iterations``, ``solve_time``, the ``scaling``, and
        ``synthesis_time`` (the whole call, s).
    """

    nodes: np.ndarray
    P: np.ndarray
    Y: np.ndarray
    Z: np.ndarray
    bound: float
    boxes: np.ndarray
    noise_roots: np.ndarray
    vertices: list[np.ndarray]
    period: float
    offset: float
    margin: float
    range_margin: float
    noise: str
    model: LpvModel
    box: tuple[float, float, float, float]
    alpha: float
    reference: dict[str, Any]
    report: dict[str, Any]

    #: Whether the clock wraps (node K is node 0); `finite_horizon_h2` overrides it.
    periodic = True

    @property
    def k(self) -> int:
        """Number of segments K."""
        return int(self.nodes.size - 1)

    def _next(self, j: int) -> int:
        """The node that closes segment j."""
        return (j + 1) % self.k

    def _clock(self, t: np.ndarray) -> np.ndarray:
        """Clock times τ of run times t (on the period's circle)."""
        return (np.asarray(t, dtype=float) + self.offset) % self.period

    def _spec(self) -> dict[str, Any]:
        return {
            "nodes": np.ascontiguousarray(self.nodes, dtype=float),
            "p": np.ascontiguousarray(self.P, dtype=float),
            "y": np.ascontiguousarray(self.Y, dtype=float),
            "boxes": np.ascontiguousarray(self.boxes, dtype=float),
            "offset": float(self.offset),
            "periodic": self.periodic,
        }

    @property
    def L(self) -> np.ndarray:
        """L(0) (what an observer that ignores the clock would run)."""
        return self.gain(np.zeros(1))[0]

    def gain(self, t: np.ndarray) -> np.ndarray:
        """L(t) at run times t, as the core evaluates it.

        Parameters
        ----------
        t : ndarray (N,)

        Returns
        -------
        ndarray (N, 6, 6)
        """
        g, _ = _core._clock_gain(self._spec(), np.ascontiguousarray(t, dtype=float).ravel())
        return np.asarray(g)

    def segment_of(self, t: np.ndarray) -> np.ndarray:
        """The segment the core uses at run times t.

        Parameters
        ----------
        t : ndarray (N,)

        Returns
        -------
        ndarray (N,) of int
        """
        _, seg = _core._clock_gain(self._spec(), np.ascontiguousarray(t, dtype=float).ravel())
        return np.asarray(seg, dtype=int)

    def wrap_core(self, core: Any) -> Any:
        """The core observer with the clock gain and boxes (`filters.HinfObserver` calls it).

        Parameters
        ----------
        core : _core.HinfObserverCore

        Returns
        -------
        _core.HinfObserverCore
        """
        return _core._clock_observer(core, self._spec())

    def _interp(self, t: np.ndarray, m: np.ndarray) -> np.ndarray:
        """Node values m (one per node variable, ...) interpolated linearly at run times t
        (NumPy, on the design's clock)."""
        tau = self._clock(t)
        j = np.clip(np.searchsorted(self.nodes, tau, side="right") - 1, 0, self.k - 1)
        s = (tau - self.nodes[j]) / (self.nodes[j + 1] - self.nodes[j])
        shape = (-1,) + (1,) * (m.ndim - 1)
        return (1 - s).reshape(shape) * m[j] + s.reshape(shape) * m[(j + 1) % len(m)]

    def traces(self, t: np.ndarray) -> np.ndarray:
        """tr Z(t) at run times t (DU²).

        Parameters
        ----------
        t : ndarray (N,)

        Returns
        -------
        ndarray (N,)
        """
        return np.trace(self._interp(t, self.Z), axis1=1, axis2=2)

    def excess0(self, sigma0: np.ndarray, t0: float = 0.0) -> float:
        """ε₀ = max(0, λ_max(P(t₀) Σ₀) − 1).

        Parameters
        ----------
        sigma0 : ndarray (6, 6)
            Initial second moment of the error.
        t0 : float
            Its time.

        Returns
        -------
        float
        """
        from scipy.linalg import eigh

        X0 = np.linalg.inv(self._interp(np.array([t0]), self.P)[0])
        top = eigh(np.asarray(sigma0, float), 0.5 * (X0 + X0.T), eigvals_only=True)[-1]
        return max(0.0, float(top) - 1.0)

    def bound_along(self, t: np.ndarray, sigma0: np.ndarray | None) -> np.ndarray:
        """The certified mean square position bound (1 + ε₀ e^{−2α(t − t₀)}) tr Z(t) at run
        times t from Σ(t₀) = Σ₀ (None: Σ₀ ≼ X(t₀)), module notes.

        Parameters
        ----------
        t : ndarray (N,)
        sigma0 : ndarray (6, 6) or None

        Returns
        -------
        ndarray (N,)
            DU².
        """
        t = np.asarray(t, dtype=float)
        e0 = 0.0 if sigma0 is None else self.excess0(sigma0, float(t[0]))
        return (1.0 + e0 * np.exp(-2.0 * self.alpha * (t - t[0]))) * self.traces(t)

    @property
    def steady_bound_km(self) -> float:
        """√(time mean of tr Z) over the period (Σ(t₀) ≼ X(t₀)), km."""
        return math.sqrt(self.bound) * DU_KM

    @property
    def rms_bound_km(self) -> float:
        """√(time mean of `bound_along`) along the reference times from the scenario's initial
        covariance, km."""
        r = self.reference
        return math.sqrt(float(np.mean(self.bound_along(r["t"], r["sigma0"])))) * DU_KM

    def lmi_eigenvalues(self) -> pd.DataFrame:
        """Every LMI re-checked in NumPy from the model's formulas (`synthesis.vertex_matrices`)
        in original units: for each segment, end and vertex the largest eigenvalue of
        X^{½}(Ṗ + He(P A_cl) + P B_cl B_clᵀ P)X^{½} (X = P⁻¹ at that end; a congruence, so its
        sign is the LMI's) relative to ‖X^{½} P B_cl B_clᵀ P X^{½}‖ = ‖B_clᵀ P X B_cl‖, and the
        decay rate there: ½ λ_min of the pencil (−Ṗ − He(P A_cl), P).

        Returns
        -------
        DataFrame
            segment, end, vertex, max_eig (relative, < 0 required), alpha (per TU).
        """
        from scipy.linalg import eigh, sqrtm

        Bw = np.zeros((6, 9))
        Bw[3:, :3] = self.model.process_weight * np.eye(3)
        rows = []
        for j in range(self.k):
            dt = self.nodes[j + 1] - self.nodes[j]
            nxt = self._next(j)
            Pdot = (self.P[nxt] - self.P[j]) / dt
            for end, n in enumerate((j, nxt)):
                P, Y = self.P[n], self.Y[n]
                Xh = np.real(sqrtm(np.linalg.inv(P)))
                for v, th in enumerate(self.vertices[j]):
                    A, C, _ = vertex_matrices(th)
                    D = np.zeros((6, 9))
                    D[:, 3:] = self.noise_roots[j]
                    He = P @ A + Y @ C
                    He = He + He.T
                    G = P @ Bw + Y @ D
                    M = Xh @ (Pdot + He + G @ G.T) @ Xh
                    scale = np.linalg.norm(Xh @ G, 2) ** 2
                    lin = -(Pdot + He)
                    a = 0.5 * eigh(0.5 * (lin + lin.T), P, eigvals_only=True)[0]
                    rows.append(
                        {
                            "segment": j,
                            "end": end,
                            "vertex": v,
                            "max_eig": float(np.linalg.eigvalsh(0.5 * (M + M.T)).max()) / scale,
                            "alpha": float(a),
                        }
                    )
        return pd.DataFrame(rows)

    def verify(self, *, scenario: Any = None, runs: int = 20) -> pd.DataFrame:
        """The certificate re-checked: every H2 LMI (`lmi_eigenvalues`), P_k ≻ 0, the cost
        LMIs (C_z P_k⁻¹ C_zᵀ ≼ Z_k), α > 0, the reference samples of each segment's window
        inside its box, and (full noise) R_k R_kᵀ/Δt above their innovation covariances; with
        `scenario`, the RMS of `runs` simulated runs against the bound
        (`guaranteed_cost.simulation_check`).

        Parameters
        ----------
        scenario : simulation.Scenario, optional
            The scenario to simulate (none by default).
        runs : int
            Monte Carlo runs with `scenario`.

        Returns
        -------
        DataFrame
            check, value, ok.
        """
        lmi = self.lmi_eigenvalues()
        rows = [
            {"check": "max H2 LMI eigenvalue (relative)", "value": lmi["max_eig"].max()},
            {"check": "decay rate alpha", "value": self.alpha},
            {"check": "min eigenvalue of P_k", "value": float(np.linalg.eigvalsh(self.P).min())},
        ]
        rows[0]["ok"] = rows[0]["value"] < 0
        rows[1]["ok"] = self.alpha > 0
        rows[2]["ok"] = rows[2]["value"] > 0
        cost = max(
            float(np.linalg.eigvalsh(np.linalg.inv(P)[:3, :3] - Z).max() / np.trace(Z))
            for P, Z in zip(self.P, self.Z, strict=True)
        )
        rows.append({"check": "max eig of C_z P^-1 C_z' - Z (relative)", "value": cost})
        rows[-1]["ok"] = cost < 0
        r = self.reference
        out, cover = 0, -np.inf
        cov = None
        if self.noise == "full":
            cov = orbit_covariances(r["states"], r["noise_model"], self.model.mu)
        for j in range(self.k):
            inside = self._window(j)
            rho = r["rho"][inside]
            b = self.boxes[j]
            out += int(
                np.sum(
                    (rho[:, 0] < b[0])
                    | (rho[:, 0] > b[1])
                    | (rho[:, 1] < b[2])
                    | (rho[:, 1] > b[3])
                )
            )
            if cov is not None:
                bar = self.noise_roots[j] @ self.noise_roots[j].T / r["dt"]
                st = cov[inside]
                worst = np.linalg.eigvalsh(bar - st)[:, 0] / np.linalg.norm(st, 2, axis=(1, 2))
                cover = max(cover, float(-worst.min()))
        rows.append({"check": "reference samples outside their box", "value": float(out)})
        rows[-1]["ok"] = out == 0
        if cov is not None:
            rows.append({"check": "noise cover deficit (relative)", "value": cover})
            rows[-1]["ok"] = cover <= 1e-12
        if scenario is not None:
            from .guaranteed_cost import simulation_check

            rows.append(simulation_check(self, scenario, runs))
        return pd.DataFrame(rows)

    def _window(self, j: int) -> np.ndarray:
        """The reference samples of segment j's widened window."""
        lo, hi = self.nodes[j] - self.margin, self.nodes[j + 1] + self.margin
        return _in_window(self.reference["tau"], lo, hi, self.period)


def segment_data(
    scenario: Any,
    truth: Any,
    masks: list[np.ndarray],
    noise: str,
    stride: int,
    samples: int,
    range_margin: float,
) -> tuple[np.ndarray, np.ndarray, LpvModel, tuple[float, float, float, float]]:
    """Each segment's range box and loop-noise root from the reference samples of its window
    (module notes, "The segments"), and the weighted model of the hull of the boxes; shared
    with `finite_horizon_h2`.

    Parameters
    ----------
    scenario : simulation.Scenario
    truth : simulation.Truth
        The reference orbit.
    masks : list of ndarray (N,) of bool
        The samples of each segment's widened window.
    noise, stride, samples, range_margin
        As `synthesize_periodic`.

    Returns
    -------
    boxes : ndarray (K, 4)
    roots : ndarray (K, 6, 6)
        R_k (rad √TU), D_w = [0, R_k].
    model : LpvModel
        With the weights: B_w and the measurement scale η.
    hull : tuple
        The hull of the boxes.

    Raises
    ------
    InputError
        A window with fewer than 2 reference samples.
    """
    mu = float(scenario.mu)
    rho = np.asarray(truth.true_ranges, dtype=float)
    cov = orbit_covariances(truth.states, scenario.noise_model, mu) if noise == "full" else None
    boxes, roots = [], []
    sq = math.sqrt(scenario.dt)
    for j, inside in enumerate(masks):
        sel = rho[inside]
        if sel.shape[0] < 2:
            raise InputError(f"segment {j} holds {sel.shape[0]} reference samples; use fewer")
        boxes.append(envelope_box(sel, range_margin))
        if cov is not None:
            roots.append(np.linalg.cholesky(full_bound(cov[inside], samples=int(samples))) * sq)
        else:
            eff = effective_noise(scenario.noise_model, boxes[-1], mu=mu, rho=sel[:: int(stride)])
            roots.append(np.diag([eff.sigma1] * 3 + [eff.sigma2] * 3) * sq)
    bx = np.array(boxes)
    hull = (
        float(bx[:, 0].min()),
        float(bx[:, 1].max()),
        float(bx[:, 2].min()),
        float(bx[:, 3].max()),
    )
    # The weights set only B_w and the measurement scale η (the noise is R_k): the largest σ
    # per channel over the segments.
    sig = [max(math.sqrt(np.max(np.diag(r @ r.T)[i : i + 3])) / sq for r in roots) for i in (0, 3)]
    spec = NoiseSpec(scenario.process_sigma, ConstantNoise(*sig), scenario.dt)
    m = weighted_model(LpvModel(mu=mu), hull, "noise", spec)
    return bx, np.ascontiguousarray(np.array(roots)), m, hull


def assemble(
    cls: type,
    out: dict[str, Any],
    start: float,
    scenario: Any,
    truth: Any,
    times: tuple[np.ndarray, np.ndarray],
    **fields: Any,
) -> Any:
    """The design of class `cls` from the core's solution and the other fields, with its
    reference orbit, its decay rate α computed from the solution
    (`PeriodicDesign.lmi_eigenvalues`) and the whole call's wall time (shared with
    `finite_horizon_h2`).

    Parameters
    ----------
    cls : type
        `PeriodicDesign` or a subclass.
    out : dict
        What ``_core._synthesize_periodic`` returned.
    start : float
        `time.perf_counter` at the call's start.
    scenario : simulation.Scenario
    truth : simulation.Truth
        The reference orbit.
    times : (ndarray, ndarray)
        The reference times the bound is averaged over (``reference["t"]``) and every
        sample's clock time (``reference["tau"]``).
    **fields
        The design's other attributes.

    Returns
    -------
    PeriodicDesign
        Of class `cls`, ``report["synthesis_time"]`` set.
    """
    import time

    fields["reference"] = {
        "t": times[0],
        "tau": times[1],
        "rho": np.asarray(truth.true_ranges, dtype=float),
        "states": np.asarray(truth.states),
        "sigma0": default_P0(scenario),
        "noise_model": scenario.noise_model,
        "dt": scenario.dt,
    }
    fields.update(
        P=np.asarray(out["P"]),
        Y=np.asarray(out["Y"]),
        Z=np.array([np.asarray(z) for z in out["Z"]]),
        bound=float(out["bound"]),
        vertices=[np.asarray(v) for v in out["vertices"]],
        alpha=0.0,
        report={k_: out[k_] for k_ in ("status", "iterations", "solve_time", "scaling")},
    )
    alpha = float(cls(**fields).lmi_eigenvalues()["alpha"].min())
    design = cls(**{**fields, "alpha": alpha})
    design.report["synthesis_time"] = time.perf_counter() - start
    return design


def synthesize_periodic(
    scenario: Any,
    k: int,
    *,
    period: float = paper.PERIOD,
    offset: float = 0.0,
    spacing: str = "phase",
    margin: float = 0.005,
    range_margin: float = 0.01,
    noise: str = "isotropic",
    stride: int = 10,
    samples: int = 200,
    **options: Any,
) -> PeriodicDesign:
    """Design the periodic H2 gain on `k` segments of one period of the scenario's orbit
    (module notes).

    Parameters
    ----------
    scenario : simulation.Scenario
        Its truth (`simulation.simulate`) is the reference orbit; t = 0 of its runs is clock
        time `offset`.
    k : int
        Segments, 1 … 256.
    period : float
        T (TU); the paper's orbit: `paper.PERIOD`.
    offset : float
        Clock time of the runs' t = 0 (TU).
    spacing : {"phase", "time"}
        Nodes uniform in the orbit's phase (dense near perilune) or in time (`clock_nodes`).
    margin : float
        Each segment's window reaches this far (TU) beyond its nodes, ≥ 0.
    range_margin : float
        Each box reaches beyond its samples' envelope by this fraction, in [0, 0.5).
    noise : {"isotropic", "full"}
        The segments' loop-noise bound (as `arc_scheduled.synthesize_arcs`).
    stride : int
        With "isotropic", every `stride`-th sample of a window bounds its noise.
    samples : int
        With "full", the most samples of a window its noise SDP is posed on.
    **options
        polytope, segments, epsilon, decouple, max_iter, tol (`guaranteed_cost.h2_options`).

    Returns
    -------
    PeriodicDesign

    Raises
    ------
    InputError
        A bad k, period, offset, spacing, margin, range_margin, noise or stride (named), or a
        segment window with fewer than 2 reference samples.
    SynthesisError
        Infeasible or failed solve, or a solution failing its own re-check.
    """
    import time

    from .simulation import simulate

    start = time.perf_counter()
    if not (isinstance(k, int | np.integer) and 1 <= int(k) <= 256):
        raise InputError(f"k must be an integer from 1 to 256, got {k!r}")
    if not math.isfinite(offset):
        raise InputError(f"offset must be finite, got {offset!r}")
    check_tube(margin, range_margin, stride, noise)
    if not (math.isfinite(period) and period > 0):
        raise InputError(f"period must be positive and finite, got {period!r}")
    opts = h2_options(options)
    truth = simulate(scenario)
    mu = float(scenario.mu)
    t = np.asarray(truth.t, dtype=float)
    rho = np.asarray(truth.true_ranges, dtype=float)
    tau = (t + float(offset)) % float(period)
    psi = orbit_phase(truth.states, mu, (float(rho[:, 1].min()), float(rho[:, 1].max())))
    one = t - t[0] < period
    nodes = clock_nodes(k, period, spacing, {"tau": tau[one], "psi": psi[one]})
    masks = [
        _in_window(tau, nodes[j] - margin, nodes[j + 1] + margin, period) for j in range(int(k))
    ]
    bx, roots, m, hull = segment_data(scenario, truth, masks, noise, stride, samples, range_margin)
    out = _core._synthesize_periodic(
        m._spec(), np.ascontiguousarray(bx), np.ascontiguousarray(roots), nodes, opts
    )
    design: PeriodicDesign = assemble(
        PeriodicDesign,
        out,
        start,
        scenario,
        truth,
        (t, tau),
        nodes=nodes,
        boxes=bx,
        noise_roots=roots,
        period=float(period),
        offset=float(offset),
        margin=float(margin),
        range_margin=float(range_margin),
        noise=noise,
        model=m,
        box=hull,
    )
    return design
