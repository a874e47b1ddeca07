"""Type stubs of the Rust extension `cislunar_nav._core` (checked by mypy's stubtest)."""

from typing import Any, TypedDict, final, overload

import numpy as np
import numpy.typing as npt
from numpy.typing import ArrayLike, NDArray

__version__: str

# --- errors ---

class InputError(ValueError):
    """An argument is outside its domain: a shape, a sign, a non-finite value, a range."""

class IntegrationError(RuntimeError):
    """The integrator could not follow the trajectory within tolerance."""

class SolverError(RuntimeError):
    """A conic solve ended without a solution."""

class SynthesisError(RuntimeError):
    """An observer synthesis is infeasible or its LMI solve failed."""

# --- dynamics ---

@final
class Cr3bp:
    """Circular restricted three-body problem in the normalized rotating frame."""

    def __new__(cls, mu: float = 0.01215) -> Cr3bp: ...
    @property
    def mu(self) -> float:
        """Mass ratio mu = m2 / (m1 + m2)."""
    def eom(self, state: ArrayLike) -> NDArray[np.float64]:
        """State derivative of one state (6,) or many (N, 6)."""
    def jacobian(self, state: ArrayLike) -> NDArray[np.float64]:
        """Analytic Jacobian: (6, 6) for one state, (N, 6, 6) for many."""
    @overload
    def jacobi(self, states: NDArray[np.float64]) -> Any: ...
    @overload
    def jacobi(self, states: ArrayLike) -> Any: ...
    def lagrange_points(self) -> NDArray[np.float64]:
        """L1..L5 as a (5, 3) array."""
    def primaries(self) -> NDArray[np.float64]:
        """Earth and Moon positions as a (2, 3) array."""
    def __eq__(self, value: object, /) -> bool: ...
    def __hash__(self) -> int: ...
    def __getnewargs__(self) -> tuple[float]: ...

# --- integration ---

@final
class Event:
    """A built-in event: a scalar function of the state whose zeros are located."""

    @staticmethod
    def component(index: int, value: float, direction: int = 0, terminal: int = 0) -> Event: ...
    @staticmethod
    def distance(body: str, radius: float, direction: int = -1, terminal: int = 0) -> Event: ...
    @staticmethod
    def range_extremum(body: str, direction: int = 0, terminal: int = 0) -> Event: ...
    @property
    def direction(self) -> int: ...
    @property
    def terminal(self) -> int: ...
    def __call__(self, system: Cr3bp, state: ArrayLike) -> float: ...

class _PropagateOptions(TypedDict):
    """What `cislunar_nav.propagate` passes besides the state and span (PropagateSpec)."""

    rtol: float
    atol: float
    method: str
    stm: bool
    events: list[Event]
    max_step: float
    step: float | None

def _propagate(
    system: Cr3bp,
    y0: ArrayLike,
    t_span: tuple[float, float],
    t_eval: ArrayLike | None,
    options: _PropagateOptions,
) -> dict[str, Any]:
    """One propagation: a dict of solve_ivp's attributes (t, y, t_events, ...)."""

class _BatchOptions(TypedDict):
    """What `cislunar_nav.propagate_batch` passes besides the states and span (BatchSpec)."""

    rtol: float
    atol: float
    max_step: float
    n_threads: int | None

def _propagate_batch(
    system: Cr3bp, y0s: ArrayLike, t_span: tuple[float, float], options: _BatchOptions
) -> NDArray[np.float64]:
    """Final states of many initial states propagated in parallel."""

# --- ephemeris ---
# The DE421 model (src/python/ephemeris.rs); the public API is cislunar_nav.ephemeris.

class _EphemerisSpec(TypedDict):
    """Which ephemeris ("spk" with ``path``, or "circular" with ``mu``), whether the Sun
    attracts, and the epoch of t = 0 (TDB seconds past J2000)."""

    source: str
    path: str | None
    mu: float
    sun: bool
    epoch: float

class _ConvertOptions(TypedDict):
    """Frame conversion: the rotating view's origin and the direction."""

    origin: str
    to_rotating: bool

class _EphemerisPropagateOptions(TypedDict):
    """Step control (and the STM) of an ephemeris propagation."""

    rtol: float
    atol: float
    stm: bool
    max_step: float

class _ShootOptions(TypedDict):
    """The CR3BP orbit to start from and the multiple-shooting settings (DU, DU/TU)."""

    x0: NDArray[np.float64]
    period: float
    mu: float
    revolutions: int
    per_revolution: int
    position_tol: float
    velocity_tol: float
    max_iterations: int
    rtol: float
    atol: float

def _ephemeris_states(spec: _EphemerisSpec, ets: ArrayLike) -> NDArray[np.float64]:
    """(n, 3, 6) states of the Earth, the Moon and the Sun about the barycentre."""

def _ephemeris_convert(
    spec: _EphemerisSpec, ets: ArrayLike, states: ArrayLike, options: _ConvertOptions
) -> NDArray[np.float64]:
    """(n, 6) states converted between the inertial and the rotating frame."""

def _ephemeris_directions(
    spec: _EphemerisSpec, ets: ArrayLike, dirs: ArrayLike, to_rotating: bool
) -> NDArray[np.float64]:
    """(n, 3) unit vectors converted between inertial and rotating axes."""

def _ephemeris_propagate(
    spec: _EphemerisSpec,
    y0: ArrayLike,
    t_span: tuple[float, float],
    t_eval: ArrayLike | None,
    options: _EphemerisPropagateOptions,
) -> dict[str, Any]:
    """One propagation in the ephemeris model (the dict of `_propagate`)."""

def _ephemeris_propagate_batch(
    spec: _EphemerisSpec, y0s: ArrayLike, t_span: tuple[float, float], options: _BatchOptions
) -> NDArray[np.float64]:
    """Final states of many inertial states propagated in parallel."""

def _ephemeris_shoot(spec: _EphemerisSpec, options: _ShootOptions) -> dict[str, Any]:
    """Multiple shooting: times, states, position_defects, velocity_defects, iterations."""

def _ephemeris_sample(
    spec: _EphemerisSpec,
    patch_times: ArrayLike,
    patch_states: ArrayLike,
    ts: ArrayLike,
    options: _EphemerisPropagateOptions,
) -> NDArray[np.float64]:
    """States at `ts` propagated from the patch point before each."""

# --- orbits ---
# Periodic orbits (src/python/orbits.rs); the public API is cislunar_nav.orbits.

class ConvergenceError(RuntimeError):
    """An iterative method (differential correction, continuation, a family search) stopped
    without meeting its tolerance. Attributes: `iterations` (updates applied) and `residual`
    (the last one)."""

    iterations: int
    residual: float

class HinfInfeasibleError(RuntimeError):
    """The H-infinity filter's existence condition failed. Attributes: `step` (the sample
    index), `t` (its time) and `gamma`."""

    step: int
    t: float
    gamma: float

def _correct_periodic(
    system: Cr3bp, y0: ArrayLike, *, fix: str, tol: float, max_iter: int
) -> dict[str, Any]:
    """Differential correction of a symmetric periodic orbit: an orbit dict."""

def _range_extremes(
    system: Cr3bp, y0: ArrayLike, duration: float, *, rtol: float, atol: float
) -> tuple[float, float, float, float]:
    """(r1_min, r1_max, r2_min, r2_max) along the trajectory from y0 over duration."""

@final
class _ContinuationSpec(TypedDict):
    ds0: float
    ds_max: float
    ds_min: float
    max_members: int
    perilune_min: float
    z_planar: float
    tol: float

@final
class _HaloFamily:
    """The L2 halo family computed by pseudo-arclength continuation."""

    def __new__(
        cls, system: Cr3bp, seed: ArrayLike, settings: _ContinuationSpec
    ) -> _HaloFamily: ...
    def __len__(self) -> int: ...
    @property
    def seed_index(self) -> int:
        """Index of the seed orbit among the members."""
    @property
    def stop_reasons(self) -> tuple[str, str]:
        """Why the continuation stopped at the near-planar and at the low-perilune end."""
    def orbit(self, i: int) -> dict[str, Any]:
        """Member i as an orbit dict."""
    def table(self) -> dict[str, NDArray[Any]]:
        """Columns of the member table."""
    def search(self, kind: str, value: float) -> dict[str, Any]:
        """The orbit with exactly this period (TU) or perilune (DU)."""

# --- end orbits ---

# --- sensing ---
# Bindings of src/sensing/ and src/random.rs, used by cislunar_nav.sensing. Arrays are float64
# and C-contiguous; (N, 6) rows are (Earth LOS, Moon LOS) or states, (N, 2) rows are (r1, r2).
# `system` is a cislunar_nav.Cr3bp (typed `object` here so that this section does not redefine
# a class stubbed elsewhere).

def _measurement(system: Cr3bp, states: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Measurements y_m = (e1, e2), shape (N, 6), of states (N, 6) (paper eq. `unit_vectors`)."""

def _ranges(system: Cr3bp, states: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Ranges (r1, r2), shape (N, 2), of states (N, 6)."""

def _linear_form(
    system: Cr3bp, rho: npt.NDArray[np.float64]
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """C_y(rho) (N, 6, 6) and d(rho) (N, 6) of paper eq. `sensor` for rho (N, 2)."""

@final
class NoiseModel:
    """A bearing-noise model of the core (src/sensing/noise.rs), built and checked once."""

    def __new__(cls, kind: str, params: list[float]) -> NoiseModel: ...
    def sigmas(self, rho: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """Noise weights (W1(r1), W2(r2)) in radians, shape (N, 2), at rho (N, 2)."""

class _NoiseDraw(TypedDict):
    mode: str
    seed: int
    stream: int
    correlation_time: float | None
    dt: float | None

def _add_noise(
    y_m: npt.NDArray[np.float64], sigmas: npt.NDArray[np.float64], draw: _NoiseDraw
) -> npt.NDArray[np.float64]:
    """y_m (N, 6) with noise of weights sigmas (N, 2) from stream (seed, stream)."""

def _solve_ranges(
    y_m: npt.NDArray[np.float64],
    *,
    threshold: float,
    max_residual: float | None,
    visible: npt.NDArray[np.uint8] | None,
    fallback: npt.NDArray[np.float64] | None,
) -> dict[str, Any]:
    """Closed-form ranges (paper eq. `range-formula`): r1, r2, one_minus_c2, residual, positive,
    status arrays of shape (N,)."""

class _VisibilitySpec(TypedDict):
    earth_radius: float
    moon_radius: float
    sun_exclusion: float | None
    sun_phase: float
    sun_rate: float
    outages: npt.NDArray[np.float64]

def _visibility(
    system: Cr3bp,
    t: npt.NDArray[np.float64],
    states: npt.NDArray[np.float64],
    settings: _VisibilitySpec,
) -> npt.NDArray[np.uint8]:
    """Visibility bit codes (N,): 1 Earth occulted, 2 Moon occulted, 4/8 Earth/Moon in the Sun
    cone, 16 outage."""

def _rng_u64(seed: int, stream: int, n: int) -> npt.NDArray[np.uint64]:
    """First n outputs of xoshiro256++ stream (seed, stream)."""

def _rng_normal(seed: int, stream: int, n: int) -> npt.NDArray[np.float64]:
    """First n polar-method standard normals of stream (seed, stream)."""

def _sensing_constants() -> dict[str, Any]:
    """Physical constants and defaults of the sensing core."""

# --- end sensing ---

# --- model and synthesis ---
# Bindings of src/model.rs and src/synthesis.rs, used by cislunar_nav.model and
# cislunar_nav.synthesis. Noise models cross as (kind, params) as in the sensing section.

_ModelSpec = tuple[float, float, NoiseModel]

def _lpv_matrices(
    model: _ModelSpec, rho: npt.NDArray[np.float64]
) -> dict[str, npt.NDArray[np.float64]]:
    """LPV matrices (theta, A, b, C_y, d, D_w batched over rho (N, 2); B_w, C_z). `model` is
    (mu, process_weight, (noise kind, noise parameters))."""

class _SynthesisOptions(TypedDict):
    """The options of a synthesis (src/python/synthesis.rs, SynthesisSpec)."""

    decay_rate: float | None
    disk_radius: float | None
    gain_bound: float | None
    epsilon: float
    polytope: str
    segments: tuple[int, int]
    scale: bool
    decouple: bool
    max_iter: int
    tol: float

def _synthesize(
    model: _ModelSpec,
    box_: tuple[float, float, float, float],
    options: _SynthesisOptions,
    dmc: tuple[float, float] | None = None,
) -> dict[str, Any]:
    """H-infinity observer synthesis: L, P, gamma, vertices, status, iterations, solve_time,
    scaling; with dmc = (tau, sigma_a) on the model with Gauss-Markov acceleration states
    (src/dmc_design.rs): L (9, 6), P (9, 9), scaling with accel_scale."""

def _synthesis_problem(
    model: _ModelSpec,
    box_: tuple[float, float, float, float],
    options: _SynthesisOptions,
    dmc: tuple[float, float] | None = None,
) -> dict[str, Any]:
    """The balanced LMI data the synthesis solves (for the cvxpy cross-check; always the full,
    not decoupled, problem); with dmc = (tau, sigma_a) the compensated model's (9 states)."""

def _synthesize_h2_dmc(
    model: _ModelSpec,
    box_: tuple[float, float, float, float],
    options: _SynthesisOptions,
    gamma_bound: float | None,
    dmc: tuple[float, float],
) -> dict[str, Any]:
    """The H2 design on the model with Gauss-Markov acceleration states (src/dmc_design.rs):
    L (9, 6), P (9, 9), Z, bound, gamma_bound, vertices, status, iterations, solve_time,
    scaling (with h2_scale and accel_scale)."""

def _synthesize_h2(
    model: _ModelSpec,
    box_: tuple[float, float, float, float],
    options: _SynthesisOptions,
    gamma_bound: float | None,
    noise_root: npt.NDArray[np.float64] | None = None,
    position_weight: npt.NDArray[np.float64] | None = None,
) -> dict[str, Any]:
    """H2 (guaranteed-cost) or mixed H2/H∞ synthesis: L, P, Z, bound, gamma_bound, vertices,
    status, iterations, solve_time, scaling (with h2_scale). `noise_root` (6, 6): D_w = [0, R];
    `position_weight` (3, 3): minimize tr(W Z), Z still the position covariance bound."""

def _synthesize_sampled_h2(
    model: _ModelSpec,
    box_: tuple[float, float, float, float],
    options: _SynthesisOptions,
    dt: float,
    gamma_bound: float | None = None,
) -> dict[str, Any]:
    """Sampled-data H2 synthesis at interval dt (mixed H2/H∞ with gamma_bound): L (per
    sample), P, Z, bound, gamma_bound, dt, vertices, status, iterations, solve_time, scaling
    (with h2_scale)."""

def _synthesize_sampled_hinf(
    model: _ModelSpec,
    box_: tuple[float, float, float, float],
    options: _SynthesisOptions,
    dt: float,
) -> dict[str, Any]:
    """Sampled-data H∞ synthesis at interval dt: L (per sample), P, gamma, dt, vertices,
    status, iterations, solve_time, scaling."""

def _sampled_problem(
    model: _ModelSpec,
    box_: tuple[float, float, float, float],
    options: _SynthesisOptions,
    dt: float,
) -> dict[str, Any]:
    """The balanced δ-form data of the sampled design (A_delta, B_delta, C, D_w, C_z, dtau,
    epsilon, scaling), full 6-state problem."""

class _PrecisionSpec(TypedDict):
    required: float
    weights: tuple[float, float]
    factors: tuple[tuple[float, float], tuple[float, float]]
    dt: float

def _synthesize_precision(
    model: _ModelSpec,
    box_: tuple[float, float, float, float],
    options: _SynthesisOptions,
    spec: _PrecisionSpec,
) -> dict[str, Any]:
    """Sensor-precision design: L, P, Z, bound, sigma (rad), vertices, status, iterations,
    solve_time, scaling (with h2_scale)."""

class _KalmanBoundSpec(TypedDict):
    nodes: list[float]
    segment: list[int]
    u: list[float]
    a: npt.NDArray[np.float64]
    m: npt.NDArray[np.float64]
    balance: npt.NDArray[np.float64]
    g: npt.NDArray[np.float64]
    e: npt.NDArray[np.float64]
    start: npt.NDArray[np.float64]
    start_fixed: bool
    margin: float
    z_margin: float
    max_iter: int
    tol: float

def _kalman_bound_lmis(spec: _KalmanBoundSpec) -> dict[str, Any]:
    """The Kalman bound's LMIs on one scaled piece (src/kalman_bound.rs): Y (K + 1, 6, 6),
    Z (K + 1, 3, 3), objective, status, solved, iterations, solve_time."""

# --- saturated injection's certificate (src/python/injection.rs) ---

def _sector_certificate(
    model: _ModelSpec,
    box_: tuple[float, float, float, float],
    options: _SynthesisOptions,
    L: npt.NDArray[np.float64],
    alpha: float,
) -> dict[str, Any]:
    """γ and P certified for gain L with each body's injection scaled by c in [alpha, 1]."""

def _smallest_certified_alpha(
    model: _ModelSpec,
    box_: tuple[float, float, float, float],
    options: _SynthesisOptions,
    L: npt.NDArray[np.float64],
    search: tuple[float, float],
) -> dict[str, Any] | None:
    """The smallest certified alpha in [lo, 1] with its certificate, or None."""

class _ScheduleSpec(TypedDict):
    """θ = basis (φ − center): center (12,), basis (m, 12) (`scheduled.Schedule._spec`)."""

    center: npt.NDArray[np.float64]
    basis: npt.NDArray[np.float64]

class _OrbitSpec(TypedDict):
    """The orbit's rate box (m, 2) and mean θ (m,) for a parameter-dependent P(θ)."""

    rates: npt.NDArray[np.float64]
    theta_mean: npt.NDArray[np.float64]

def _synthesize_scheduled(
    model: _ModelSpec,
    box_: tuple[float, float, float, float],
    options: _SynthesisOptions,
    schedule: _ScheduleSpec,
    info: npt.NDArray[np.float64],
    orbit: _OrbitSpec | None = None,
) -> dict[str, Any]:
    """H2 synthesis on the schedule's box (src/scheduled_synthesis.rs), one P (orbit None)
    or P(θ) on the orbit's rate box with the bound at its mean θ: L (m + 1, 6, 6; the Yᵢ of
    P(θ)⁻¹Y(θ) with an orbit), P, P_theta (m or 0, 6, 6), Z, Z_theta (m or 0 of 3 × 3),
    bound, worst_bound, vertices, status, iterations, solve_time, scale_solve, scaling."""

def _fit_information(
    theta: npt.NDArray[np.float64],
    intensity: npt.NDArray[np.float64],
    corners: npt.NDArray[np.float64],
    base: npt.NDArray[np.float64],
    max_iter: int = 500,
    tol: float = 1e-8,
) -> tuple[npt.NDArray[np.float64], str]:
    """The information fit N(θ) of the scheduled design on balanced data: (N (m + 1, 6, 6),
    Clarabel's status); SynthesisError when the solve fails."""

def _schedule_theta(
    schedule: _ScheduleSpec, los: npt.NDArray[np.float64]
) -> tuple[npt.NDArray[np.float64], list[bool]]:
    """θ (N, m) at lines of sight (N, 6), clamped onto the box, and whether each was."""

def _schedule_observer(
    observer: HinfObserverCore,
    schedule: _ScheduleSpec,
    L: npt.NDArray[np.float64],
    P: npt.NDArray[np.float64] | None = None,
) -> HinfObserverCore:
    """`observer` with the gain L[0] + Σ θᵢ L[i] (or P(θ)⁻¹ times it, P(θ) = P[0] + Σ θᵢ P[i])
    evaluated at each sample."""

class _ArcSpec(TypedDict):
    """K arcs of the orbit's phase (`arc_scheduled.ArcDesign._spec`): μ, (r2_min, r2_max) of
    the phase, edges (K + 1,), gains (K, 6, 6), boxes (K, 4)."""

    mu: float
    r2_range: tuple[float, float]
    edges: npt.NDArray[np.float64]
    gains: npt.NDArray[np.float64]
    boxes: npt.NDArray[np.float64]

def _arc_observer(observer: HinfObserverCore, spec: _ArcSpec) -> HinfObserverCore:
    """`observer` with the gain and range box of the estimate's arc at each sample."""

def _arc_index(
    spec: _ArcSpec, states: npt.NDArray[np.float64]
) -> tuple[npt.NDArray[np.float64], list[int]]:
    """The phase ψ (N,) and the arc (N,) of states (N, 6)."""

class _ClockSpec(TypedDict):
    """The clock gain (`periodic_h2.PeriodicDesign._spec`): nodes (K + 1,), P and Y
    (K, 6, 6) periodic or (K + 1, 6, 6) on a finite horizon, boxes (K, 4), the run's t = 0 on
    the reference clock, whether the clock wraps."""

    nodes: npt.NDArray[np.float64]
    p: npt.NDArray[np.float64]
    y: npt.NDArray[np.float64]
    boxes: npt.NDArray[np.float64]
    offset: float
    periodic: bool

def _clock_observer(observer: HinfObserverCore, spec: _ClockSpec) -> HinfObserverCore:
    """`observer` with the clock gain L(t) and its segment's box at each sample."""

def _clock_gain(
    spec: _ClockSpec, t: npt.NDArray[np.float64]
) -> tuple[npt.NDArray[np.float64], list[int]]:
    """The gains L(t) (N, 6, 6) and segments (N,) at run times t (N,)."""

def _synthesize_periodic(
    model: _ModelSpec,
    boxes: npt.NDArray[np.float64],
    roots: npt.NDArray[np.float64],
    nodes: npt.NDArray[np.float64],
    options: _SynthesisOptions,
    sigma0: npt.NDArray[np.float64] | None = None,
) -> dict[str, Any]:
    """The periodic H2 design on K segments (with `sigma0`, the finite-horizon design from
    that initial second moment): P, Y, Z per node, bound, vertices, status, iterations,
    solve_time, scaling."""

def _noise_bound(
    samples: npt.NDArray[np.float64], every: int, margin: float, tol: float
) -> tuple[npt.NDArray[np.float64], float, float, str, int]:
    """The least relative-trace bound S̄ ≽ S_k of samples (N, 6, 6), posed on every
    `every`-th, covering all: (S̄, tr(M⁻¹S̄), the cover factor, status, iterations)."""

# --- end model and synthesis ---

# --- simulation and observer ---
# Bindings of src/simulation.rs and src/observer.rs, used by cislunar_nav.simulation and
# cislunar_nav.filters.

class _TruthSpec(TypedDict):
    """The truth of a scenario as the core reads it (src/python/scenario.rs), built by
    `cislunar_nav.simulation._truth_spec`: DU, TU, rad, DU/TU²; options by name.

    The truth model (``truth_model``: "cr3bp", "bicircular" or "ephemeris", the last from
    ``epoch`` in TDB seconds past J2000 with the SPK kernel ``ephemeris_path``; ``unmodeled_kind``
    "constant" or "srp" with ``unmodeled_level`` in DU/TU² and, for "constant",
    ``unmodeled_direction``) and the measurement faults (``los_bias`` in rad on
    ``los_bias_body``, ``student_t_dof``, ``dropout_probability``, ``earth_outages``) act in
    the truth only.
    """

    x0: npt.NDArray[np.float64]
    duration: float
    dt: float
    truth_model: str
    unmodeled_kind: str
    unmodeled_level: float
    unmodeled_direction: tuple[float, float, float]
    los_bias: float
    los_bias_body: str
    student_t_dof: float | None
    dropout_probability: float
    earth_outages: npt.NDArray[np.float64]
    process_kind: str
    process_level: float
    noise: NoiseModel
    mode: str
    correlation_time: float | None
    earth_radius: float
    moon_radius: float
    sun_exclusion: float | None
    sun_phase: float
    sun_rate: float
    outages: npt.NDArray[np.float64]
    range_threshold: float
    rtol: float
    atol: float
    epoch: float
    ephemeris_path: str | None

def _range_box(
    box: tuple[float, float, float, float],
) -> tuple[float, float, float, float]:
    """The box checked by the core (finite, positive, min below max), or InputError."""

def _paper() -> dict[str, Any]:
    """The paper's numbers (src/paper.rs): MU, X0, X0_ERROR, TABLE_I, ETA_ARCSEC, REVOLUTION,
    PERIOD."""

def _check_truth(system: Cr3bp, truth: _TruthSpec) -> None:
    """Checks a scenario's truth as the core will run it, without running it."""

def _simulate(system: Cr3bp, truth: _TruthSpec, seed: int, run: int) -> dict[str, Any]:
    """One truth run: t, states, process, measurements, visibility, sigmas, ranges,
    one_minus_c2, range_status and the visibility masks."""

def _initial_estimate(
    system: Cr3bp, truth: _TruthSpec, x0_error: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]:
    """x(0) − x̃(0), x(0) the truth's first state (x0, or on the ephemeris truth x0 in the
    pulsating frame with velocities per TU): Scenario.x0_hat."""

def _truth_constants() -> dict[str, Any]:
    """Constants of the truth models: SUN_MASS, SUN_DISTANCE, KEPLER_SUN_RATE, FAULT_STREAM."""

@final
class HinfObserverCore:
    """The H-infinity observer of eq. obs (src/observer.rs), built once."""

    def __new__(
        cls,
        model: _ModelSpec,
        L: npt.NDArray[np.float64],
        settings: dict[str, Any],
        dmc: tuple[float, float] | None = None,
    ) -> HinfObserverCore: ...
    def run(
        self,
        t: npt.NDArray[np.float64],
        measurements: npt.NDArray[np.float64],
        visible: npt.NDArray[np.bool_],
        x0_hat: npt.NDArray[np.float64],
        *,
        rho: npt.NDArray[np.float64] | None,
    ) -> dict[str, Any]:
        """The observer over whole arrays: x, rho, status, clamped, rejected, structured."""
    def step(
        self,
        x_hat: npt.NDArray[np.float64],
        y: npt.NDArray[np.float64],
        dt: float,
        *,
        visible: tuple[bool, bool],
        rho: tuple[float, float] | None,
    ) -> dict[str, Any]:
        """One observer step: x, rho, status, clamped, rejected."""

def _run_with_los(
    observer: HinfObserverCore,
    t: npt.NDArray[np.float64],
    measurements: npt.NDArray[np.float64],
    visible: npt.NDArray[np.bool_],
    x0_hat: npt.NDArray[np.float64],
    los: npt.NDArray[np.float64],
) -> dict[str, Any]:
    """`observer.run` with a scheduled gain evaluated at the lines of sight `los` (n, 6)."""

# --- end simulation and observer ---

# --- native filters (src/python/filters.rs) ---

class _FilterData(TypedDict):
    """A filter run's arrays: t (n,), measurements (n, 6), visible (n, 2), x0 (6,), P0."""

    t: npt.NDArray[np.float64]
    measurements: npt.NDArray[np.float64]
    visible: npt.NDArray[np.bool_]
    x0: npt.NDArray[np.float64]
    P0: npt.NDArray[np.float64]

class _FilterModel(TypedDict):
    """A filter's model (src/python/scenario.rs, FilterModelSpec): the noise model for R and
    the held-disturbance sigma for Q, or constant Q and R; the integrator tolerances."""

    noise: NoiseModel
    process_sigma: float
    Q: npt.NDArray[np.float64] | None
    R: npt.NDArray[np.float64] | None
    rtol: float
    atol: float

def _ekf_run(system: Cr3bp, data: _FilterData, model: _FilterModel, stm: str) -> dict[str, Any]:
    """The native EKF over a truth's arrays: x (n, 6), P (n, 6, 6), nis, used, sqrt_fallbacks."""

def _filter_check(
    system: Cr3bp,
    data: _FilterData,
    model: _FilterModel,
    sigma_points: tuple[float, float, float] | None = None,
) -> None:
    """The checks of `_ekf_run` and `_ukf_run` without the run (InputError when refused);
    `sigma_points` (alpha, beta, kappa) are checked as the UKF's."""

def _innovation_check(s: npt.NDArray[np.float64]) -> None:
    """The native filters' check of an innovation covariance S (3x3 or 6x6)."""

def _ekf_predict(
    system: Cr3bp, x: npt.NDArray[np.float64], dt: float, *, stm: str, rtol: float, atol: float
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The EKF's prediction of one interval: (x(t + dt), Φ(t + dt, t))."""

def _ukf_run(
    system: Cr3bp,
    data: _FilterData,
    model: _FilterModel,
    sigma_points: tuple[float, float, float],
) -> dict[str, Any]:
    """The native UKF over a truth's arrays: x (n, 6), P (n, 6, 6), nis, used, sqrt_fallbacks.
    `sigma_points` are Merwe's (alpha, beta, kappa)."""

def _estimator_run(
    system: Cr3bp, data: _FilterData, model: _FilterModel, settings: dict[str, Any]
) -> dict[str, Any]:
    """The configurable estimator (src/estimator.rs): as `_ekf_run`, plus accel (n, 3),
    gated (n, 2), infeasible (the fallback steps) and mode_probabilities (n, M) of an IMM
    bank (src/imm.rs)."""

def _smallest_feasible_gamma(
    system: Cr3bp,
    data: _FilterData,
    model: _FilterModel,
    settings: dict[str, Any],
    search: tuple[float, float, float],
) -> float:
    """The smallest feasible gamma of an H-infinity estimator over a run, by bisection in
    (gamma_min, gamma_max, relative tolerance)."""

def _hinf_linear_run(
    spec: dict[str, Any],
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The linear H-infinity recursion of src/hinf_filter.rs: a posteriori x (n, 6) and P
    (n, 6, 6)."""

# --- end native filters ---

# --- trade ---
# Binding of src/trade.rs, used by cislunar_nav.trade.

class _StudySpec(TypedDict):
    """What a Monte Carlo study needs besides the truth (src/python/scenario.rs)."""

    seed: int
    first_run: int
    n_runs: int
    filters: list[str]
    observers: list[HinfObserverCore]
    x0_error: npt.NDArray[np.float64]
    initial_error: str
    P0: npt.NDArray[np.float64]
    process_sigma: float
    sigma_points: tuple[float, float, float]
    nees_bounds: tuple[float, float]
    divergence_threshold: float
    n_threads: int | None
    keep_errors: bool
    errors_every: int
    errors_dtype: str

def _monte_carlo(system: Cr3bp, truth: _TruthSpec, study: _StudySpec) -> dict[str, Any]:
    """A Monte Carlo study of runs first_run … first_run + n_runs − 1: metrics (runs, filters,
    12), nees_mean, nees_inside, diverged (runs, filters), errors (runs, filters, samples, 6)
    or None."""

_LOCKSTEP_RUNS: int

def _study_group_size(n_runs: int, n_threads: int, n_samples: int) -> int:
    """Runs per lockstep group of a study (src/trade.rs `group_size`)."""

def _time_study(system: Cr3bp, truth: _TruthSpec, study: _StudySpec) -> dict[str, Any]:
    """Seconds per phase of the study's runs on the calling thread: samples, study, truth,
    bookkeeping, filters and metrics (one per filter)."""

# --- end trade ---

# --- pcrlb (src/python/pcrlb.rs) ---

class _TruthRuns(TypedDict):
    """Truth runs sharing their times: t (n,), states (R, n, 6), process (R, n - 1, 3),
    visible (R, n, 2), and the prior P0 (6, 6)."""

    t: npt.NDArray[np.float64]
    states: npt.NDArray[np.float64]
    process: npt.NDArray[np.float64]
    visible: npt.NDArray[np.bool_]
    P0: npt.NDArray[np.float64]

class _BoundModel(TypedDict):
    """The model of the bound: noise model and mode, process sigma, tolerances."""

    noise: NoiseModel
    mode: str
    process_sigma: float
    noise_information: bool
    rtol: float
    atol: float

def _pcrlb(system: Cr3bp, runs: _TruthRuns, model: _BoundModel) -> dict[str, Any]:
    """The PCRLB along truth runs, their information averaged: P (n, 6, 6) = J⁻¹ and
    mismatch (the largest re-flight error of the truth)."""

def _pcrlb_linear(
    P0: npt.NDArray[np.float64],
    F: npt.NDArray[np.float64],
    Q: npt.NDArray[np.float64],
    H: npt.NDArray[np.float64],
    R: npt.NDArray[np.float64],
) -> npt.NDArray[np.float64]:
    """The generic covariance-form PCRLB recursion on given matrices: P0 (n, n), F and Q
    (N - 1, n, n), H (N, m, n), R (N, m, m). Returns P (N, n, n) = J_k⁻¹, P_0 after the update
    with H_0, R_0 (the Kalman filter's covariance for a linear-Gaussian model)."""

# --- end pcrlb ---
