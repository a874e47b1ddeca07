"""The arc-scheduled guaranteed-cost observer: the orbit cut into K arcs, one constant H2
gain per arc, switched from the estimate, with a certificate for the switching.

A single certified gain must hold over the whole range box, perilune to apolune, and the
noise the loop sees (`guaranteed_cost.loop_noise`) is bounded by its worst point along the
orbit. Here the orbit's phase ψ ∈ [0, 2) (``src/arc_schedule.rs``: ln r₂ scaled to [0, 1]
while r₂ grows, 2 minus it while r₂ shrinks) is cut into K arcs; for arc j the orbit's own
samples with ψ in the arc widened by `margin` on each side give the range box (their
envelope, widened by `range_margin` relative) and the loop noise (the per-channel bound of
`sensing.range_noise.effective_noise` over those samples), and `guaranteed_cost.synthesize_h2`
designs Lⱼ with its certificate: Xⱼ = Pⱼ⁻¹ bounds the error covariance, Zⱼ the position's,
for any parameter trajectory in arc j's polytope. The observer picks Lⱼ and clamps ρ to arc
j's box from the estimate's ψ at each sample (Rust).

**The switched loop.** Each Xⱼ alone says nothing across a switch. Two more facts make the
bound hold instant by instant (a dwell-time argument, Hespanha & Morse 1999, here for the
covariance): at every vertex of arc j, He(Pⱼ A_cl) ≼ −2αⱼ Pⱼ (the decay rate of Vⱼ = eᵀPⱼe,
the generalized eigenvalue of the vertex LMI: affine in A_cl, so it holds on the polytope),
and at a switch from arc a to b, Xₐ ≼ c_ab X_b with c_ab = λ_max(P_b Xₐ). If Σ ≼ (1 + ε) Xⱼ on
entering arc j then, since Xⱼ − Σ obeys the Lyapunov equation with a positive forcing,
Σ(t) ≼ (1 + ε e^{−2αⱼ τ}) Xⱼ after a time τ in the arc; on switching to b,
Σ ≼ (1 + ε') X_b with 1 + ε' = max(1, (1 + ε e^{−2αⱼ τ}) c_jb). So along any switching
sequence the mean square position error is at most (1 + ε(t)) tr Zⱼ₍ₜ₎ (`bound_along`),
starting from the initial covariance Σ₀ (ε₀ = λ_max(Pⱼ Σ₀) − 1). The sequence need not be
known in advance: the bound is evaluated along the switches the loop made (from its
estimates) and along the reference orbit's (`ArcDesign.rms_bound_km`). Chattering at an
edge multiplies the bound at each switch; the runs are checked for it.

**The decay rate.** Designed each for its own arc alone, the quiet arcs (apolune, where the
range-solver noise is smallest) reach low bounds (9.6 km) with Lyapunov functions that decay
at only 0.6 per TU, slower than their arc lasts; leaving perilune with c up to 23 per
switch, the loop's error then grew through them (16 arcs: 602 km RMS, certified 1 882 km;
one gain: 37 km). Every arc's design therefore also imposes He(Pⱼ A_cl) + 2αPⱼ ≺ 0 (the
Chilali–Gahinet LMI on the same P, `synthesize_h2`'s ``decay_rate``): a transient left by a
switch is gone within each arc.

**The loop noise.** By default (``noise="isotropic"``) each arc's bound is blkdiag(a I₃, b I₃)
over the ranges of its samples, which covers any geometry with those ranges. With
``noise="full"`` it is the least relative-trace 6 × 6 S̄ⱼ ≽ S at every orbit sample of the
widened arc (`sensing.range_noise.full_bound`): it keeps the good (cross-range) directions,
and it covers the lines of sight of those samples (and the convex hull of their S) only.
Measured (3 TU, 20 runs): the arcs' own bounds fall (8 arcs: 9.9–24 km against 22–31 km),
but the arcs' X differ so much in shape that c reaches 190 (4 arcs) to 1 390 (8 arcs) per
switch, the switched bound rises to 322 and 7 537 km, and the loop itself is no better
(23.2 and 25.5 km against 21.0 and 22.1 km): see docs/estimation.md.

What the certificate does not cover: the arc's box and noise are the envelope of the orbit's
samples widened by the margins, so a truth that leaves that tube (or an estimate whose
phase lags the truth's by more than `margin`) is outside it; the noise bound is first order
in the bearing noise; the loop is the nonlinear CR3BP observer, the certificate its LPV
error model with ρ in the box.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from . import _core
from ._core import InputError
from .filters.filter_model import default_P0
from .guaranteed_cost import DU_KM, H2Design, synthesize_h2
from .model import LpvModel
from .sensing.noise import ConstantNoise
from .sensing.range_noise import effective_noise, full_bound, orbit_covariances
from .synthesis import NoiseSpec, vertex_matrices

__all__ = [
    "ArcDesign",
    "arc_edges",
    "bound_along",
    "check_tube",
    "envelope_box",
    "orbit_phase",
    "switching_constants",
    "synthesize_arcs",
]

PHASE_PERIOD = 2.0


def orbit_phase(states: np.ndarray, mu: float, r2_range: tuple[float, float]) -> np.ndarray:
    """The phase ψ of states (N, 6) (module notes; NumPy, independent of the core's).

    Parameters
    ----------
    states : ndarray (N, 6)
    mu : float
    r2_range : (float, float)
        r₂ at q = 0 and q = 1.

    Returns
    -------
    ndarray (N,)
    """
    x = np.asarray(states, dtype=float).reshape(-1, 6)
    d = x[:, :3] - np.array([1.0 - mu, 0.0, 0.0])
    r2 = np.linalg.norm(d, axis=1)
    lo, hi = math.log(r2_range[0]), math.log(r2_range[1])
    q = np.clip((np.log(r2) - lo) / (hi - lo), 0.0, 1.0)
    grows = np.einsum("ij,ij->i", d, x[:, 3:]) >= 0
    return np.where(grows, q, PHASE_PERIOD - q)


def arc_edges(k: int, offset: float = 0.0) -> np.ndarray:
    """K + 1 equal edges of the phase circle starting at `offset`.

    Parameters
    ----------
    k : int
        Number of arcs (1 … 256).
    offset : float
        The first edge.

    Returns
    -------
    ndarray (K + 1,)
    """
    if not (isinstance(k, int | np.integer) and 1 <= int(k) <= 256):
        raise InputError(f"k must be an integer from 1 to 256, got {k!r}")
    if not math.isfinite(offset):
        raise InputError(f"offset must be finite, got {offset!r}")
    return float(offset) + np.linspace(0.0, PHASE_PERIOD, int(k) + 1)


def _in_arc(psi: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Whether ψ lies in [lo, hi] on the circle (hi − lo ≥ 2: everywhere)."""
    if hi - lo >= PHASE_PERIOD:
        return np.ones(psi.shape, dtype=bool)
    return (psi - lo) % PHASE_PERIOD <= hi - lo


def _decay_rates(decay_rate: Any, k: int) -> list[float | None]:
    """One α (or None) per arc from a scalar, a sequence of K, or None; checked."""
    if decay_rate is None:
        return [None] * k
    rates = np.atleast_1d(np.asarray(decay_rate, dtype=float))
    if rates.shape not in ((1,), (k,)) or not (np.isfinite(rates).all() and (rates > 0).all()):
        raise InputError(
            f"decay_rate must be positive and finite (one, or one per arc: {k}) or None, "
            f"got {decay_rate!r}"
        )
    return [float(v) for v in np.broadcast_to(rates, (k,))]


def check_tube(margin: float, range_margin: float, stride: Any, noise: str) -> None:
    """The tube arguments of the orbit-scheduled designs (this module's and `periodic_h2`'s)
    checked: margin ≥ 0, range_margin in [0, 0.5), stride a positive integer, noise "full" or
    "isotropic"; an `InputError` naming the field otherwise.

    Parameters
    ----------
    margin, range_margin : float
    stride : int
    noise : str

    Returns
    -------
    None
        The arguments are valid (it raises otherwise).
    """
    if not (math.isfinite(margin) and margin >= 0):
        raise InputError(f"margin must be finite and >= 0, got {margin!r}")
    if not (math.isfinite(range_margin) and 0 <= range_margin < 0.5):
        raise InputError(f"range_margin must be in [0, 0.5), got {range_margin!r}")
    if not (isinstance(stride, int | np.integer) and stride >= 1):
        raise InputError(f"stride must be a positive integer, got {stride!r}")
    if noise not in ("full", "isotropic"):
        raise InputError(f"noise must be 'full' or 'isotropic', got {noise!r}")


def envelope_box(rho: np.ndarray, range_margin: float) -> tuple[float, float, float, float]:
    """The range box of samples ρ (N, 2): their envelope widened by `range_margin` relative.

    Parameters
    ----------
    rho : ndarray (N, 2)
    range_margin : float

    Returns
    -------
    (r1_min, r1_max, r2_min, r2_max)
    """
    lo, hi = rho.min(axis=0), rho.max(axis=0)
    g = (1 - range_margin, 1 + range_margin)
    return (float(lo[0] * g[0]), float(hi[0] * g[1]), float(lo[1] * g[0]), float(hi[1] * g[1]))


def switching_constants(designs: list[H2Design]) -> tuple[np.ndarray, np.ndarray]:
    """The decay rates αⱼ and the switch factors c_ab of arc designs (module notes).

    αⱼ = ½ min over arc j's vertices of λ_min(Pⱼ⁻¹ (−He(Pⱼ A_cl))), the generalized
    eigenvalue of the decay LMI He(Pⱼ A_cl) + 2αⱼ Pⱼ ≼ 0 (scipy's eigh); c_ab = λ_max(P_b Xₐ),
    the least c with Xₐ ≼ c X_b.

    Parameters
    ----------
    designs : list of H2Design
        One per arc, plain model (6 states).

    Returns
    -------
    (ndarray (K,), ndarray (K, K))
        α (per TU) and c (row: from, column: to; 1 on the diagonal).
    """
    from scipy.linalg import eigh

    k = len(designs)
    alpha = np.empty(k)
    for j, d in enumerate(designs):
        rates = []
        for th in d.vertices:
            A, C, _ = vertex_matrices(th)
            Acl = A + d.L @ C
            M = -(d.P @ Acl + Acl.T @ d.P)
            rates.append(eigh(0.5 * (M + M.T), d.P, eigvals_only=True)[0] / 2)
        alpha[j] = min(rates)
    c = np.ones((k, k))
    for a in range(k):
        Xa = np.linalg.inv(designs[a].P)
        for b in range(k):
            if a != b:
                Xb = np.linalg.inv(designs[b].P)
                c[a, b] = eigh(0.5 * (Xa + Xa.T), Xb, eigvals_only=True)[-1]
    return alpha, c


def bound_along(
    t: np.ndarray,
    arcs: np.ndarray,
    traces: np.ndarray,
    alpha: np.ndarray,
    c: np.ndarray,
    excess0: float,
) -> np.ndarray:
    """The certified bound on the mean square position error at each sample of a switching
    sequence: (1 + ε(t)) tr Zⱼ₍ₜ₎ with ε decaying at 2αⱼ in arc j and ε ← max(0,
    (1 + ε) c_ab − 1) at a switch from a to b (module notes).

    Parameters
    ----------
    t : ndarray (N,)
        Sample times (TU).
    arcs : ndarray (N,) of int
        The arc used over [t_k, t_k+1).
    traces : ndarray (K,)
        tr Zⱼ (DU²).
    alpha, c : ndarray (K,), (K, K)
        From `switching_constants`.
    excess0 : float
        ε at t₀: max(0, λ_max(P_{j₀} Σ₀) − 1) for an initial covariance Σ₀.

    Returns
    -------
    ndarray (N,)
        DU².
    """
    t = np.asarray(t, dtype=float)
    arcs = np.asarray(arcs, dtype=int)
    if t.shape != arcs.shape or t.ndim != 1 or t.size == 0:
        raise InputError(f"t and arcs must be 1-D of one length, got {t.shape} and {arcs.shape}")
    if not (np.isfinite(excess0) and excess0 >= 0):
        raise InputError(f"excess0 must be finite and >= 0, got {excess0!r}")
    out = np.empty(t.size)
    eps = float(excess0)
    for k in range(t.size):
        j = arcs[k]
        if k > 0:
            eps *= math.exp(-2.0 * alpha[arcs[k - 1]] * (t[k] - t[k - 1]))
            if j != arcs[k - 1]:
                eps = max(0.0, (1.0 + eps) * c[arcs[k - 1], j] - 1.0)
        out[k] = (1.0 + eps) * traces[j]
    return out


@dataclass(frozen=True)
class ArcDesign:
    """K constant H2 gains on K arcs of the orbit's phase, switched from the estimate.

    Run it with `filters.HinfObserver(design)`: the core picks the arc's gain and clamps ρ
    to the arc's box at each sample.

    Attributes
    ----------
    arcs : tuple of H2Design
        One design per arc (its box, noise, L, P, Z, verify()).
    edges : ndarray (K + 1,)
        The arcs' edges in ψ.
    r2_range : (float, float)
        r₂ at q = 0 and q = 1 of the phase.
    margin, range_margin : float
        How far each arc's samples reach beyond its edges (in ψ) and how far its box reaches
        beyond their envelope (relative).
    alpha : ndarray (K,)
        Decay rates of the arcs' Lyapunov functions (per TU).
    c : ndarray (K, K)
        Switch factors c_ab = λ_max(P_b Xₐ).
    reference : dict
        The reference orbit the arcs were cut on: ``t``, ``psi``, ``arcs`` (one per sample),
        and ``sigma0``, the initial error covariance the bound starts from.
    model : LpvModel
        μ (the observer reads it).
    box : tuple
        The hull of the arcs' boxes.
    """

    arcs: tuple[H2Design, ...]
    edges: np.ndarray
    r2_range: tuple[float, float]
    margin: float
    range_margin: float
    alpha: np.ndarray
    c: np.ndarray
    reference: dict[str, Any]
    model: LpvModel
    box: tuple[float, float, float, float]

    @property
    def L(self) -> np.ndarray:
        """The first arc's gain (what an observer that ignores the arcs would run)."""
        return self.arcs[0].L

    @property
    def traces(self) -> np.ndarray:
        """tr Zⱼ per arc (DU²)."""
        return np.array([d.bound for d in self.arcs])

    def _spec(self) -> dict[str, Any]:
        return {
            "mu": float(self.model.mu),
            "r2_range": (float(self.r2_range[0]), float(self.r2_range[1])),
            "edges": np.ascontiguousarray(self.edges, dtype=float),
            "gains": np.ascontiguousarray(np.stack([d.L for d in self.arcs]), dtype=float),
            "boxes": np.ascontiguousarray(np.array([d.box for d in self.arcs]), dtype=float),
        }

    def wrap_core(self, core: Any) -> Any:
        """The core observer with the arcs' gains and boxes (`filters.HinfObserver` calls it).

        Parameters
        ----------
        core : _core.HinfObserverCore
            The observer built from the settings.

        Returns
        -------
        _core.HinfObserverCore
        """
        return _core._arc_observer(core, self._spec())

    def arc_of(self, states: np.ndarray) -> np.ndarray:
        """The arc the core picks at each state.

        Parameters
        ----------
        states : ndarray (N, 6)
            Estimates (or true states).

        Returns
        -------
        ndarray (N,) of int
        """
        _, idx = _core._arc_index(self._spec(), np.ascontiguousarray(states, dtype=float))
        return np.asarray(idx, dtype=int)

    def excess0(self, sigma0: np.ndarray, arc: int) -> float:
        """ε₀ = max(0, λ_max(Pⱼ Σ₀) − 1) for an initial covariance Σ₀ in arc j.

        Parameters
        ----------
        sigma0 : ndarray (6, 6)
            Initial second moment of the error (positive semidefinite).
        arc : int
            The arc at t₀.

        Returns
        -------
        float
        """
        from scipy.linalg import eigh

        top = eigh(np.asarray(sigma0, float), np.linalg.inv(self.arcs[arc].P), eigvals_only=True)
        return max(0.0, float(top[-1]) - 1.0)

    def bound_along(self, t: np.ndarray, arcs: np.ndarray, sigma0: np.ndarray | None) -> np.ndarray:
        """The certified mean square position bound at each sample of a switching sequence
        (module notes; the function `bound_along` with this design's constants).

        Parameters
        ----------
        t : ndarray (N,)
            Sample times (TU).
        arcs : ndarray (N,) of int
            The arc used at each sample (e.g. `arc_of` of a run's estimates).
        sigma0 : ndarray (6, 6) or None
            Initial second moment of the error; None: Σ₀ ≼ X of the first arc.

        Returns
        -------
        ndarray (N,)
            DU².
        """
        arcs = np.asarray(arcs, dtype=int)
        e0 = 0.0 if sigma0 is None else self.excess0(sigma0, int(arcs[0]))
        return bound_along(t, arcs, self.traces, self.alpha, self.c, e0)

    @property
    def rms_bound_km(self) -> float:
        """The certified RMS position bound along the reference orbit's switches, from the
        scenario's initial covariance: √(time mean of `bound_along`), km."""
        r = self.reference
        b = self.bound_along(r["t"], r["arcs"], r["sigma0"])
        return math.sqrt(float(np.mean(b))) * DU_KM

    @property
    def steady_bound_km(self) -> float:
        """The same without the initial transient (Σ₀ ≼ X of the first arc)."""
        r = self.reference
        return math.sqrt(float(np.mean(self.bound_along(r["t"], r["arcs"], None)))) * DU_KM

    def switches(self, arcs: np.ndarray) -> pd.DataFrame:
        """The switches of a sequence of arcs. A switch back within minutes is chattering.

        Parameters
        ----------
        arcs : ndarray (N,) of int
            One arc per sample of the reference orbit's times.

        Returns
        -------
        DataFrame
            k (sample index), from, to, dwell (TU spent in the arc left).
        """
        arcs = np.asarray(arcs, dtype=int)
        t = self.reference["t"][: arcs.size]
        k = np.flatnonzero(np.diff(arcs)) + 1
        start = np.concatenate([[0], k[:-1]])
        return pd.DataFrame({"k": k, "from": arcs[k - 1], "to": arcs[k], "dwell": t[k] - t[start]})

    def verify(self, *, scenario: Any = None, runs: int = 20) -> pd.DataFrame:
        """Every arc's LMIs re-checked (`H2Design.verify`), and the switching facts: each
        αⱼ > 0 and each arc's box holding the reference orbit's samples of its widened arc;
        with `scenario`, the switched loop's RMS over `runs` simulated runs against the
        switched bound (`guaranteed_cost.simulation_check`; arc "all").

        Parameters
        ----------
        scenario : simulation.Scenario, optional
            The scenario to simulate (none by default).
        runs : int
            Monte Carlo runs with `scenario`.

        Returns
        -------
        DataFrame
            arc, check, value, ok.
        """
        rows = []
        r = self.reference
        for j, d in enumerate(self.arcs):
            v = d.verify()
            rows.append({"arc": j, "check": "max LMI eigenvalue", "value": v["max_eig"].max()})
            rows[-1]["ok"] = rows[-1]["value"] < 0
            rows.append({"arc": j, "check": "decay rate", "value": self.alpha[j]})
            rows[-1]["ok"] = self.alpha[j] > 0
            inside = _in_arc(r["psi"], self.edges[j] - self.margin, self.edges[j + 1] + self.margin)
            rho = r["rho"][inside]
            b = d.box
            out = np.sum(
                (rho[:, 0] < b[0]) | (rho[:, 0] > b[1]) | (rho[:, 1] < b[2]) | (rho[:, 1] > b[3])
            )
            rows.append({"arc": j, "check": "orbit samples outside box", "value": float(out)})
            rows[-1]["ok"] = out == 0
        if scenario is not None:
            from .guaranteed_cost import simulation_check

            rows.append({"arc": "all", **simulation_check(self, scenario, runs)})
        return pd.DataFrame(rows)


def synthesize_arcs(
    scenario: Any,
    k: int,
    *,
    margin: float = 0.02,
    range_margin: float = 0.01,
    offset: float = 0.0,
    stride: int = 10,
    decay_rate: float | list[float] | None = 10.0,
    noise: str = "isotropic",
    samples: int = 200,
    **options: Any,
) -> ArcDesign:
    """Cut the scenario's orbit into `k` arcs of its phase and design one H2 gain per arc
    (module notes).

    Parameters
    ----------
    scenario : simulation.Scenario
        Its truth (`simulation.simulate`) is the orbit the arcs are cut on.
    k : int
        Number of arcs, 1 … 256.
    margin : float
        Each arc's samples reach `margin` beyond its edges in ψ (estimation error, the
        truth's departure), ≥ 0.
    range_margin : float
        Each arc's box reaches beyond its samples' envelope by this fraction, in [0, 0.5).
    offset : float
        The first edge of the arcs in ψ.
    stride : int
        With ``noise="isotropic"``, every `stride`-th sample of an arc bounds its loop noise.
    decay_rate : float, sequence of K floats, or None
        α imposed on every arc's design (He(Pⱼ A_cl) + 2α Pⱼ ≺ 0, per TU; one per arc, or
        None: none). The per-arc optimum alone lets the quiet arcs' Lyapunov functions decay
        at 0.6 per TU, slower than an arc lasts, and the errors left by perilune then grow
        through them (module notes).
    noise : {"full", "isotropic"}
        The arc's loop-noise bound: "full", the 6 × 6 least relative-trace S̄ ≽ S at every
        orbit sample of the widened arc (`sensing.range_noise.full_bound` of
        `orbit_covariances`); "isotropic", blkdiag(a I₃, b I₃) over the samples' ranges
        (`effective_noise`), which covers any geometry with those ranges.
    samples : int
        With ``noise="full"``, the most samples of an arc its SDP is posed on (the bound is
        then scaled to cover all of them).
    **options
        `guaranteed_cost.synthesize_h2`'s options (polytope, segments, epsilon, ...).

    Returns
    -------
    ArcDesign
    """
    from .simulation import simulate

    edges = arc_edges(k, offset)
    check_tube(margin, range_margin, stride, noise)
    rates = _decay_rates(decay_rate, int(k))
    truth = simulate(scenario)
    mu = float(scenario.mu)
    rho = np.asarray(truth.true_ranges, dtype=float)
    r2_range = (float(rho[:, 1].min()), float(rho[:, 1].max()))
    psi = orbit_phase(truth.states, mu, r2_range)
    lpv = LpvModel(mu=mu)
    designs = []
    cov = orbit_covariances(truth.states, scenario.noise_model, mu) if noise == "full" else None
    for j in range(int(k)):
        inside = _in_arc(psi, edges[j] - margin, edges[j + 1] + margin)
        sel = rho[inside]
        if sel.shape[0] < 2:
            raise InputError(f"arc {j} holds {sel.shape[0]} orbit samples; use fewer arcs")
        box = envelope_box(sel, range_margin)
        if noise == "full":
            s_bar = full_bound(cov[inside], samples=int(samples))
            # σ per channel from S̄'s blocks: only the measurement scale η of the solve.
            sig = [math.sqrt(np.linalg.eigvalsh(s_bar[i : i + 3, i : i + 3]).max()) for i in (0, 3)]
            spec = NoiseSpec(scenario.process_sigma, ConstantNoise(*sig), scenario.dt)
            root = np.linalg.cholesky(s_bar) * math.sqrt(scenario.dt)
        else:
            eff = effective_noise(scenario.noise_model, box, mu=mu, rho=sel[:: int(stride)])
            spec = NoiseSpec(scenario.process_sigma, eff.noise_model(), scenario.dt)
            root = None
        designs.append(
            synthesize_h2(lpv, box, noise=spec, decay_rate=rates[j], noise_root=root, **options)
        )
    alpha, c = switching_constants(designs)
    boxes = np.array([d.box for d in designs])
    hull = (boxes[:, 0].min(), boxes[:, 1].max(), boxes[:, 2].min(), boxes[:, 3].max())
    sigma0 = default_P0(scenario)
    design = ArcDesign(
        arcs=tuple(designs),
        edges=edges,
        r2_range=r2_range,
        margin=float(margin),
        range_margin=float(range_margin),
        alpha=alpha,
        c=c,
        reference={"t": truth.t, "psi": psi, "rho": rho, "sigma0": sigma0},
        model=lpv,
        box=tuple(float(v) for v in hull),
    )
    design.reference["arcs"] = design.arc_of(truth.states)
    return design
