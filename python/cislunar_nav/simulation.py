"""The paper's navigation scenario and its truth simulation.

`Scenario` holds everything a run needs (the paper's values by default, TOML load/save);
`simulate` runs the truth in Rust: the CR3BP with the process disturbance held over each sample
interval (uniform in ±0.01 per component by default), integrated with DOP853 between samples,
line-of-sight measurements with the range-linear bearing noise, visibility gaps, and the
closed-form ranges of the noisy bearings. One generator stream per (seed, run) draws, per
sample and in a fixed order, the six bearing-noise normals and the three disturbance
components, so a seed reproduces a run exactly on any machine and thread count.

The sample interval: the paper's bearings are "band-limited white noise with a cutoff frequency
of 0.1 Hz". The default samples at that rate, every 10 s (2.665e-5 TU; 112 558 samples in 3 TU).
The noise's correlation time 1/(2π · 0.1 Hz) = 1.6 s is six times shorter than the interval, so
consecutive samples correlate by e^(−10/1.6) ≈ 0.002: white at this rate, and drawn white. The
observer's disk (pole speed) defaults to 1/Δt, a bandwidth the sensor rate can support.

Truth beyond the filters' model (all off by default, and then every number is what it was
before these existed; ``src/truth.rs`` and ``src/sensing/faults.rs`` give the equations):

- ``truth_model="bicircular"``: the bicircular restricted four-body problem, the Sun
  (m_s = 328 900.54 Earth–Moon masses) on a circle of radius a_s = 388.811 14 DU about the
  barycentre, at the angle θ_s(t) = ``sun_phase`` − ω t of the scenario's one Sun (the Sun
  exclusion's, ω = `sensing.SUN_RATE`, the synodic-month rate);
- ``unmodeled_accel_mps2`` (m/s², converted with `units.Units`) of kind ``"constant"`` (along
  the synodic ``unmodeled_direction``) or ``"srp"`` (away from the Sun, constant magnitude);
- measurement faults: ``los_bias_arcsec`` on ``los_bias_body`` (a turn of that line of sight
  away from the other body, in their common plane), ``student_t_dof`` (Student-t noise with the
  nominal per-axis σ), ``dropout_probability`` (each sample lost with that probability),
  ``earth_outages`` (windows with no Earth measurement). The random faults draw from a
  generator derived from (seed, run), never from the run's main stream.

`Scenario.stress` builds the named stress cases (`STRESS_CASES`).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import _core, paper
from ._core import Cr3bp, InputError
from .parameter_box import as_box
from .sensing import ARCSEC, EARTH_RADIUS_KM, MOON_RADIUS_KM, SUN_RATE, RangeLinearNoise
from .units import Units

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["STRESS_CASES", "Scenario", "Truth", "simulate"]

# The paper's x(0), x̃(0) (x̂(0) = x(0) − x̃(0)) and Table I as the Scenario's tuples.
_X0 = tuple(float(v) for v in paper.X0)
_X0_ERROR = tuple(float(v) for v in paper.X0_ERROR)


def _is_real(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def _reals(v: Any, n: int | None = None) -> bool:
    """A sequence (not a string) of real numbers, of length n when given."""
    if isinstance(v, (str, bytes)) or not hasattr(v, "__iter__"):
        return False
    items = list(v)
    return all(_is_real(x) for x in items) and (n is None or len(items) == n)


#: What each field's annotation admits: (admitted?, what it must be) for a value.
_FIELD_TYPES: dict[str, Any] = {
    "str": lambda v: (isinstance(v, str), "a string"),
    "bool": lambda v: (isinstance(v, (bool, np.bool_)), "a boolean (true or false)"),
    "int": lambda v: (
        isinstance(v, numbers.Integral) and not isinstance(v, (bool, np.bool_)),
        "an integer",
    ),
    "float": lambda v: (_is_real(v), "a real number"),
    "float | None": lambda v: (v is None or _is_real(v), "a real number or absent"),
    "tuple[float, ...]": lambda v: (_reals(v), "a sequence of real numbers"),
    "tuple[tuple[float, float], ...]": lambda v: (
        not isinstance(v, (str, bytes)) and hasattr(v, "__iter__") and all(_reals(w, 2) for w in v),
        "a sequence of (start, end) pairs of real numbers",
    ),
}


@dataclass(frozen=True)
class Scenario:
    """A navigation scenario. Defaults are the paper's (``Scenario.paper()``).

    Parameters
    ----------
    name : str
    mu : float
        CR3BP mass ratio.
    x0 : 6 floats
        Initial true state (normalized units).
    x0_error : 6 floats
        x̃(0): the initial estimate is x̂(0) = x(0) − x̃(0).
    duration : float
        Length of the run (TU); the paper: 3.
    dt_seconds : float
        Sample interval in seconds (module notes: 10 s, the paper's 0.1 Hz).
    box : 4 floats
        (r1_min, r1_max, r2_min, r2_max): the paper's Table I.
    eta_min_arcsec, eta_max_arcsec : float
        Range-linear bearing noise, 1-σ per axis (eq. ``sensor-noises``): 50″ and 500″.
    noise_mode : {"additive", "tangent"}
        Noise on the vector components (the paper) or a rotation in the tangent plane.
    noise_cutoff_hz : float or None
        Gauss–Markov correlation with this cutoff; None: white (module notes).
    process_noise : {"uniform", "gaussian", "none"}
    process_level : float
        Half-width (uniform) or σ (gaussian) of each disturbance component; the paper: 0.01.
    range_threshold : float
        Samples with 1 − c² below this are ill-conditioned (the observer falls back).
    sun_exclusion_deg, sun_phase : float or None, float
        Optional Sun-exclusion cone and the Sun's angle at t = 0.
    outages : list of (start, end)
        Windows in TU with no measurement at all.
    truth_model : {"cr3bp", "bicircular"}
        The truth's dynamics (module notes); the filters always use the CR3BP.
    unmodeled_accel_mps2 : float
        Level (m/s², ≥ 0) of an acceleration the filters do not model; 0: none.
    unmodeled_kind : {"constant", "srp"}
        ``"constant"``: along `unmodeled_direction`, fixed in the synodic frame. ``"srp"``:
        along the Sun-to-spacecraft direction (cannonball solar-radiation pressure, no eclipses).
    unmodeled_direction : 3 floats
        Direction (any non-zero length) of the constant acceleration, synodic frame.
    los_bias_arcsec : float
        Fixed bias (|β| ≤ 3600″) added to the angle between the two lines of sight by turning
        `los_bias_body`'s line of sight away from the other body; 0: none.
    los_bias_body : {"earth", "moon"}
    student_t_dof : float or None
        Student-t bearing noise with ν > 2 degrees of freedom and the nominal per-axis σ (one
        χ² draw per body and sample); None: Gaussian.
    dropout_probability : float
        Probability in [0, 1) that a sample (both bodies) is lost.
    earth_outages : list of (start, end)
        Windows in TU with no Earth measurement (an Earth occultation).
    observer_max_speed : float or None
        Disk radius R (per TU) of the H∞ designs; None gives 1/Δt.
    clamp_to_box : bool
        Clamp the observer's ρ to the box, where its certificate holds.
    seed : int
    rtol, atol : float
        Tolerances of the truth integration between samples.
    """

    name: str = "paper"
    mu: float = paper.MU
    x0: tuple[float, ...] = _X0
    x0_error: tuple[float, ...] = _X0_ERROR
    duration: float = 3.0
    dt_seconds: float = 10.0
    box: tuple[float, ...] = paper.TABLE_I
    eta_min_arcsec: float = 50.0
    eta_max_arcsec: float = 500.0
    noise_mode: str = "additive"
    noise_cutoff_hz: float | None = None
    process_noise: str = "uniform"
    process_level: float = 0.01
    range_threshold: float = 1e-3
    sun_exclusion_deg: float | None = None
    sun_phase: float = 0.0
    outages: tuple[tuple[float, float], ...] = ()
    truth_model: str = "cr3bp"
    unmodeled_accel_mps2: float = 0.0
    unmodeled_kind: str = "constant"
    unmodeled_direction: tuple[float, ...] = (1.0, 0.0, 0.0)
    los_bias_arcsec: float = 0.0
    los_bias_body: str = "earth"
    student_t_dof: float | None = None
    dropout_probability: float = 0.0
    earth_outages: tuple[tuple[float, float], ...] = ()
    observer_max_speed: float | None = None
    clamp_to_box: bool = True
    seed: int = 0
    rtol: float = 1e-12
    atol: float = 1e-12

    def __post_init__(self) -> None:
        self._check_types()

        def positive(name: str) -> None:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"scenario field {name!r} must be positive and finite, got {v!r}")

        for name in ("mu", "duration", "dt_seconds", "rtol", "atol"):
            positive(name)
        for name, n in (("x0", 6), ("x0_error", 6), ("box", 4), ("unmodeled_direction", 3)):
            v = tuple(float(x) for x in getattr(self, name))
            if len(v) != n or not all(math.isfinite(x) for x in v):
                raise ValueError(f"scenario field {name!r} must hold {n} finite numbers, got {v!r}")
            object.__setattr__(self, name, v)
        try:
            object.__setattr__(self, "box", as_box(self.box))
        except InputError as e:
            raise InputError(f"scenario field 'box': {e}") from None
        if self.dt > self.duration:
            raise ValueError("scenario field 'dt_seconds' exceeds the duration")
        if self.noise_mode not in ("additive", "tangent"):
            raise ValueError(
                "scenario field 'noise_mode' must be 'additive' or 'tangent', "
                f"got {self.noise_mode!r}"
            )
        if self.process_noise not in ("uniform", "gaussian", "none"):
            raise ValueError(
                "scenario field 'process_noise' must be 'uniform', 'gaussian' or 'none', "
                f"got {self.process_noise!r}"
            )
        if not (math.isfinite(self.process_level) and self.process_level >= 0):
            raise ValueError(
                f"scenario field 'process_level' must be >= 0, got {self.process_level!r}"
            )
        for name in ("noise_cutoff_hz", "observer_max_speed"):
            v = getattr(self, name)
            if v is not None:
                positive(name)
        if not (0 <= self.range_threshold < 1):
            raise ValueError(
                f"scenario field 'range_threshold' must lie in [0, 1), got {self.range_threshold!r}"
            )
        for name in ("outages", "earth_outages"):
            outs = tuple((float(a), float(c)) for a, c in getattr(self, name))
            for i, (a, c) in enumerate(outs):
                if not a < c:
                    raise ValueError(
                        f"scenario field {name!r}[{i}] needs start < end, got {(a, c)!r}"
                    )
            object.__setattr__(self, name, outs)
        self._check_truth_fields()
        if not 0 <= self.seed < 2**64:
            raise InputError(
                f"scenario field 'seed' must be an integer in [0, 2**64), got {self.seed!r}"
            )
        # Noise parameters are checked by the noise model itself.
        self.noise_model  # noqa: B018

    def _check_types(self) -> None:
        """Every field has the type its annotation declares, before any value is read: a
        TOML ``clamp_to_box = "false"`` is a string (truthy), not False. Booleans are bool
        (NumPy's too), numbers real and never bool, integers integral; NumPy scalars of
        bool and int fields become Python ones."""
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            kind = _FIELD_TYPES[str(f.type)]
            ok, what = kind(v)
            if not ok:
                raise InputError(f"scenario field {f.name!r} must be {what}, got {v!r}")
            if isinstance(v, np.bool_):
                object.__setattr__(self, f.name, bool(v))
            elif isinstance(v, np.integer):
                object.__setattr__(self, f.name, int(v))

    def _check_truth_fields(self) -> None:
        def choice(name: str, options: tuple[str, ...]) -> None:
            v = getattr(self, name)
            if v not in options:
                raise ValueError(
                    f"scenario field {name!r} must be one of {', '.join(map(repr, options))}, "
                    f"got {v!r}"
                )

        def number(name: str, ok: Any, what: str) -> None:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"scenario field {name!r} must be a finite number, got {v!r}")
            if not ok(v):
                raise ValueError(f"scenario field {name!r} must be {what}, got {v!r}")

        choice("truth_model", ("cr3bp", "bicircular"))
        choice("unmodeled_kind", ("constant", "srp"))
        choice("los_bias_body", ("earth", "moon"))
        number("unmodeled_accel_mps2", lambda v: v >= 0, ">= 0")
        number("los_bias_arcsec", lambda v: abs(v) <= 3600, "at most 3600 (1 degree) in size")
        number("dropout_probability", lambda v: 0 <= v < 1, "in [0, 1)")
        if self.student_t_dof is not None:
            number("student_t_dof", lambda v: v > 2, "> 2 (a finite variance)")
        if not any(self.unmodeled_direction):
            raise ValueError("scenario field 'unmodeled_direction' must not be zero")

    # -- constructors and files ------------------------------------------------------------
    @classmethod
    def paper(cls, **changes: Any) -> Scenario:
        """The paper's scenario (with optional changes)."""
        return cls(**changes)

    @classmethod
    def stress_names(cls) -> tuple[str, ...]:
        """The names of the stress suite, in its order (`STRESS_CASES` describes each)."""
        return tuple(STRESS_CASES)

    @classmethod
    def stress(cls, name: str, /, **changes: Any) -> Scenario:
        """A named stress case: the paper's scenario with one departure from the filters' model.

        Parameters
        ----------
        name : str
            One of `stress_names` (``STRESS_CASES[name]`` says what it changes and why).
        **changes
            Further field changes, applied after the case's own (so they win). The Earth
            occultation's windows follow the final ``duration``.

        Raises
        ------
        ValueError
            An unknown name (the message lists the names), or a bad field.
        """
        if name not in STRESS_CASES:
            raise ValueError(
                f"unknown stress case {name!r}; the names are: {', '.join(STRESS_CASES)}"
            )
        unknown = set(changes) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ValueError(f"unknown scenario field(s): {sorted(unknown)}")
        duration = float(changes.get("duration", cls.duration))
        fields = {"name": name, **_stress_fields(name, duration)}
        return cls(**{**fields, **changes})

    def replace(self, **changes: Any) -> Scenario:
        """A copy with some fields changed (and checked).

        Parameters
        ----------
        **changes
            Field name → new value.

        Returns
        -------
        Scenario
            The changed copy (this one is unchanged).
        """
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ValueError(f"unknown scenario field(s): {sorted(unknown)}")
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Scenario:
        """A scenario from a mapping; unknown keys are an error that names them."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown scenario field(s): {sorted(unknown)}")
        # The fields' types are checked (and the windows made tuples) by the constructor.
        return cls(**data)

    @classmethod
    def load(cls, path: str | Path) -> Scenario:
        """Read a TOML file (the keys are the field names; missing keys take the defaults)."""
        with open(path, "rb") as f:
            data = tomllib.load(f)
        return cls.from_dict(data.get("scenario", data))

    def to_dict(self) -> dict[str, Any]:
        """The fields, None ones left out (TOML has no null).

        Returns
        -------
        dict
            Field name → value, as `from_dict` and the TOML files take them.
        """
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if v is None:
                continue
            if isinstance(v, tuple):
                v = [list(w) if isinstance(w, tuple) else w for w in v]
            out[f.name] = v
        return out

    def save(self, path: str | Path) -> None:
        """Write the scenario as TOML under a [scenario] table.

        Parameters
        ----------
        path : path
            The TOML file to write.

        Returns
        -------
        None
        """
        lines = ["[scenario]"]
        for k, v in self.to_dict().items():
            lines.append(f"{k} = {_toml_value(v)}")
        Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")

    # -- derived quantities ----------------------------------------------------------------
    @property
    def units(self) -> Units:
        return Units()

    @property
    def dt(self) -> float:
        """Sample interval in TU."""
        return float(self.units.s_to_time(self.dt_seconds))

    @property
    def n_samples(self) -> int:
        return int(math.floor(self.duration / self.dt * (1 + 1e-12))) + 1

    @property
    def x0_hat(self) -> np.ndarray:
        """x̂(0) = x(0) − x̃(0)."""
        return np.asarray(self.x0) - np.asarray(self.x0_error)

    @property
    def noise_model(self) -> RangeLinearNoise:
        """The bearing-noise weights (eq. ``sensor-noises``) across the box."""
        return RangeLinearNoise(self.eta_min_arcsec, self.eta_max_arcsec, self.box)

    @property
    def process_sigma(self) -> float:
        """Standard deviation of each disturbance component."""
        if self.process_noise == "uniform":
            return self.process_level / math.sqrt(3)
        return self.process_level if self.process_noise == "gaussian" else 0.0

    @property
    def max_speed(self) -> float:
        """Disk radius of the H∞ designs (per TU)."""
        return self.observer_max_speed if self.observer_max_speed is not None else 1 / self.dt

    @property
    def correlation_time(self) -> float | None:
        """Gauss–Markov τ in TU, or None for white noise."""
        if self.noise_cutoff_hz is None:
            return None
        return float(self.units.s_to_time(1 / (2 * math.pi * self.noise_cutoff_hz)))

    @property
    def unmodeled_accel(self) -> float:
        """The unmodeled acceleration's level in DU/TU²."""
        return float(self.units.m_s2_to_acceleration(self.unmodeled_accel_mps2))

    def noise_spec(self) -> Any:
        """The noise this scenario draws, for the ``weights="noise"`` synthesis preset.

        Returns
        -------
        synthesis.NoiseSpec
            The process σ, the bearing-noise model and the sample interval.
        """
        from .synthesis import NoiseSpec

        return NoiseSpec(self.process_sigma, self.noise_model, self.dt)


# -- the stress suite -------------------------------------------------------------------------

#: Sun phase of the bicircular case: 120° from +x at t = 0. The Sun moves the uncorrected CR3BP
#: orbit by 4e-3–9e-3 DU after 1 TU whatever its phase; at phase 0 (and π) the perilune then
#: sinks to r2 = 0.0102, 8 % below the paper's box, where the observer's certificate ends and
#: `simulate` refuses the run. At 120° the truth stays inside the box for 3 TU (r2 ≥ 0.01196
#: over 20 noisy runs) while drifting furthest from the CR3BP (up to 0.057 DU), so the case
#: measures dynamics mismatch alone.
BICIRCULAR_STRESS_SUN_PHASE = 2.0 * math.pi / 3.0
#: Solar pressure at 1 AU, N/m²: a solar flux of 1367 W/m² over c (Montenbruck & Gill,
#: Satellite Orbits, sec. 3.4).
SOLAR_PRESSURE_N_M2 = 4.56e-6
#: The stress suite's solar-radiation-pressure level: P · C_r · A/m with C_r = 1.3 and
#: A/m = 0.01 m²/kg (10 m² on 1000 kg), 5.93e-8 m/s² (2.2e-5 DU/TU²).
SRP_STRESS_MPS2 = SOLAR_PRESSURE_N_M2 * 1.3 * 0.01
#: The constant-acceleration case: 0.3 mN of unmodeled thrust on 1000 kg (a thruster leak or
#: outgassing), 3e-7 m/s² = 1.1e-4 DU/TU², five times the SRP level.
CONSTANT_STRESS_MPS2 = 3e-7
#: The bias case: 100″ on the Earth line of sight, twice the sensor's best 1-σ (η_min = 50″)
#: and below the Earth channel's own σ along the NRHO (about 190″–350″): invisible in one
#: sample, systematic over many.
BIAS_STRESS_ARCSEC = 100.0
#: Student-t degrees of freedom of the heavy-tailed case: ν = 3, the heaviest integer tails
#: with a finite variance (the kurtosis is infinite).
STUDENT_T_STRESS_DOF = 3.0
#: Probability that a sample is lost in the dropout case (one frame in five).
DROPOUT_STRESS_P = 0.2
#: The Earth occultation: 14 hours (the upper end of the paper's 8–14 hours per orbit),
#: centred on each perilune passage of the paper's orbit, t = 0.80498 + k · 1.60995 TU. The
#: paper gives the length, not the timing; perilune is where the lines of sight pass closest to
#: the lunar disc, and where the Moon's bearing changes fastest, so the Earth is missed most.
OCCULTATION_HOURS = 14.0
_PERILUNE_T0 = 0.80498
_NRHO_PERIOD = round(paper.PERIOD, 5)

#: The stress suite: name → what the case changes from the paper's scenario. Each case changes
#: one thing, in the truth only (or, for x0_*, the initial estimate).
STRESS_CASES: dict[str, str] = {
    "nominal": "the paper's scenario, the filters' own model",
    "bicircular": "truth in the bicircular four-body problem (the Sun's gravity), Sun at 120°",
    "srp": f"solar-radiation pressure {SRP_STRESS_MPS2:.3g} m/s² (C_r 1.3, A/m 0.01 m²/kg)",
    "constant_accel": f"constant unmodeled acceleration {CONSTANT_STRESS_MPS2:.3g} m/s² along +x",
    "los_bias": f"{BIAS_STRESS_ARCSEC:g}″ bias on the Earth line of sight",
    "student_t": f"Student-t bearing noise, ν = {STUDENT_T_STRESS_DOF:g}, nominal σ",
    "dropouts": f"each sample lost with probability {DROPOUT_STRESS_P:g}",
    "earth_occultation": f"{OCCULTATION_HOURS:g} h Earth outage around each perilune",
    "x0_10x": "initial estimate error 10 times the paper's x̃(0)",
    "x0_100x": "initial estimate error 100 times the paper's x̃(0)",
}


def _occultation_windows(duration: float) -> tuple[tuple[float, float], ...]:
    half = 0.5 * float(Units().s_to_time(OCCULTATION_HOURS * 3600.0))
    out = []
    k = 0
    while _PERILUNE_T0 + k * _NRHO_PERIOD - half < duration:
        c = _PERILUNE_T0 + k * _NRHO_PERIOD
        out.append((c - half, c + half))
        k += 1
    return tuple(out)


def _stress_fields(name: str, duration: float) -> dict[str, Any]:
    """The fields of stress case `name` (the levels above)."""
    e0 = np.asarray(paper.X0_ERROR)
    return {
        "nominal": {},
        "bicircular": {"truth_model": "bicircular", "sun_phase": BICIRCULAR_STRESS_SUN_PHASE},
        "srp": {"unmodeled_accel_mps2": SRP_STRESS_MPS2, "unmodeled_kind": "srp"},
        "constant_accel": {
            "unmodeled_accel_mps2": CONSTANT_STRESS_MPS2,
            "unmodeled_kind": "constant",
            "unmodeled_direction": (1.0, 0.0, 0.0),
        },
        "los_bias": {"los_bias_arcsec": BIAS_STRESS_ARCSEC, "los_bias_body": "earth"},
        "student_t": {"student_t_dof": STUDENT_T_STRESS_DOF},
        "dropouts": {"dropout_probability": DROPOUT_STRESS_P},
        "earth_occultation": {"earth_outages": _occultation_windows(duration)},
        "x0_10x": {"x0_error": tuple(10.0 * e0)},
        "x0_100x": {"x0_error": tuple(100.0 * e0)},
    }[name]


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v) if isinstance(v, int) or math.isfinite(v) else "nan"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


@dataclass(frozen=True)
class Truth:
    """A truth run: one row per sample.

    Attributes
    ----------
    t : (n,) sample times (TU)
    states : (n, 6) true states
    measurements : (n, 6) noisy LOS vectors (Earth, Moon); a hidden body's part is NaN
    visible : (n, 2) bool, Earth and Moon measured
    ranges : (n, 2) closed-form ranges of the noisy bearings (no fallback)
    range_status : (n,) `sensing.RangeStatus` codes
    one_minus_c2 : (n,) conditioning 1 − c² of each sample
    process : (n − 1, 3) disturbance held on [t_k, t_{k+1})
    sigmas : (n, 2) bearing-noise weights (W1, W2) at the true ranges (rad)
    visibility : (n,) visibility codes (`sensing.Visibility` decodes them; bit 64: dropped)
    scenario : the Scenario
    seed, run : the generator stream
    """

    t: np.ndarray
    states: np.ndarray
    measurements: np.ndarray
    visible: np.ndarray
    ranges: np.ndarray
    range_status: np.ndarray
    one_minus_c2: np.ndarray
    process: np.ndarray
    sigmas: np.ndarray
    visibility: np.ndarray
    scenario: Scenario
    seed: int
    run: int

    @property
    def true_ranges(self) -> np.ndarray:
        """(n, 2) ranges of the true states."""
        from .sensing import ranges

        return ranges(Cr3bp(self.scenario.mu), self.states)

    @property
    def dropped(self) -> np.ndarray:
        """(n,) bool: the sample was lost to the dropout fault."""
        from .sensing import _BITS

        return (self.visibility & _BITS["dropped"]) != 0

    def __len__(self) -> int:
        return int(self.t.size)


def _truth_spec(scenario: Scenario) -> dict[str, Any]:
    """The truth of `scenario` as the core reads it (`_core._simulate`, `_core._monte_carlo`;
    ``src/python/scenario.rs``, TruthSpec): the core's units, options by name."""
    outages = np.asarray(scenario.outages, dtype=float).reshape(-1, 2)
    earth_outages = np.asarray(scenario.earth_outages, dtype=float).reshape(-1, 2)
    direction = tuple(float(v) for v in scenario.unmodeled_direction)
    return {
        "x0": np.asarray(scenario.x0, dtype=float),
        "truth_model": scenario.truth_model,
        "unmodeled_kind": scenario.unmodeled_kind,
        "unmodeled_level": scenario.unmodeled_accel,
        "unmodeled_direction": direction,
        "los_bias": scenario.los_bias_arcsec * ARCSEC,
        "los_bias_body": scenario.los_bias_body,
        "student_t_dof": None if scenario.student_t_dof is None else float(scenario.student_t_dof),
        "dropout_probability": float(scenario.dropout_probability),
        "earth_outages": np.ascontiguousarray(earth_outages),
        "duration": scenario.duration,
        "dt": scenario.dt,
        "process_kind": scenario.process_noise,
        "process_level": scenario.process_level,
        "noise": scenario.noise_model._spec(),
        "mode": scenario.noise_mode,
        "correlation_time": scenario.correlation_time,
        "earth_radius": EARTH_RADIUS_KM / scenario.units.length_km,
        "moon_radius": MOON_RADIUS_KM / scenario.units.length_km,
        "sun_exclusion": None
        if scenario.sun_exclusion_deg is None
        else math.radians(scenario.sun_exclusion_deg),
        "sun_phase": scenario.sun_phase,
        "sun_rate": SUN_RATE,
        "outages": np.ascontiguousarray(outages),
        "range_threshold": scenario.range_threshold,
        "rtol": scenario.rtol,
        "atol": scenario.atol,
    }


def simulate(scenario: Scenario, *, seed: int | None = None, run: int = 0) -> Truth:
    """Simulate the truth of a scenario (Rust, interpreter lock released).

    Parameters
    ----------
    scenario : Scenario
    seed : int, optional
        Overrides ``scenario.seed``.
    run : int
        Generator stream (Monte Carlo run index).

    Raises
    ------
    ValueError
        A bad scenario, or a trajectory that leaves the scenario's box (the field 'box').

    Returns
    -------
    Truth
        The run's samples (states, measurements, visibility, ranges, disturbance).
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    seed = scenario.seed if seed is None else int(seed)
    if seed < 0 or run < 0:
        raise ValueError("seed and run must be non-negative")
    out = _core._simulate(Cr3bp(scenario.mu), _truth_spec(scenario), seed, run)
    code = out["visibility"]
    visible = np.column_stack(
        [(code & out["earth_hidden_mask"]) == 0, (code & out["moon_hidden_mask"]) == 0]
    )
    truth = Truth(
        t=out["t"],
        states=out["states"],
        measurements=out["measurements"],
        visible=visible,
        ranges=out["ranges"],
        range_status=out["range_status"],
        one_minus_c2=out["one_minus_c2"],
        process=out["process"],
        sigmas=out["sigmas"],
        visibility=code,
        scenario=scenario,
        seed=seed,
        run=run,
    )
    rho = truth.true_ranges
    b = scenario.box
    for k, (lo, hi, name) in enumerate(((b[0], b[1], "r1"), (b[2], b[3], "r2"))):
        bad = np.flatnonzero((rho[:, k] < lo) | (rho[:, k] > hi))
        if bad.size:
            i = bad[0]
            raise ValueError(
                f"scenario field 'box': the trajectory leaves it, {name} = {rho[i, k]:.6g} "
                f"outside [{lo}, {hi}] at t = {truth.t[i]:.6g} TU"
            )
    return truth
