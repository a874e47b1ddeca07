"""The scenario: everything a truth run and its filters need, as one checked value that
round-trips through TOML."""

from __future__ import annotations

import dataclasses
import math
import numbers
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import paper
from .._core import InputError
from ..parameter_box import as_box
from ..sensing import RangeLinearNoise
from ..units import Units

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from .stress import STRESS_CASES, _stress_fields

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
    truth_model : {"cr3bp", "bicircular", "ephemeris"}
        The truth's dynamics (module notes); the filters always use the CR3BP.
        ``"ephemeris"``: point-mass Earth, Moon and Sun from JPL's DE421 (`cislunar_nav.ephemeris`)
        from `epoch`; x0 is read in the pulsating Earth–Moon rotating frame there, and the
        true states are reported in that frame (the real Earth–Moon distance as length unit).
    epoch : str
        Epoch of t = 0 for the ephemeris truth, ISO 8601 read as TDB.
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
    epoch: str = "2027-01-01T00:00:00"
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
                raise InputError(f"scenario field {name!r} must be positive and finite, got {v!r}")

        for name in ("mu", "duration", "dt_seconds", "rtol", "atol"):
            positive(name)
        for name, n in (("x0", 6), ("x0_error", 6), ("box", 4), ("unmodeled_direction", 3)):
            v = tuple(float(x) for x in getattr(self, name))
            if len(v) != n or not all(math.isfinite(x) for x in v):
                raise InputError(f"scenario field {name!r} must hold {n} finite numbers, got {v!r}")
            object.__setattr__(self, name, v)
        try:
            object.__setattr__(self, "box", as_box(self.box))
        except InputError as e:
            raise InputError(f"scenario field 'box': {e}") from None
        if self.dt > self.duration:
            raise InputError("scenario field 'dt_seconds' exceeds the duration")
        if not (math.isfinite(self.process_level) and self.process_level >= 0):
            raise InputError(
                f"scenario field 'process_level' must be >= 0, got {self.process_level!r}"
            )
        for name in ("noise_cutoff_hz", "observer_max_speed"):
            v = getattr(self, name)
            if v is not None:
                positive(name)
        if not (0 <= self.range_threshold < 1):
            raise InputError(
                f"scenario field 'range_threshold' must lie in [0, 1), got {self.range_threshold!r}"
            )
        for name in ("outages", "earth_outages"):
            outs = tuple((float(a), float(c)) for a, c in getattr(self, name))
            for i, (a, c) in enumerate(outs):
                if not a < c:
                    raise InputError(
                        f"scenario field {name!r}[{i}] needs start < end, got {(a, c)!r}"
                    )
            object.__setattr__(self, name, outs)
        self._check_truth_fields()
        if not 0 <= self.seed < 2**64:
            raise InputError(
                f"scenario field 'seed' must be an integer in [0, 2**64), got {self.seed!r}"
            )
        # The options (noise_mode, process_noise, truth_model, unmodeled_kind, los_bias_body)
        # and the noise parameters are the core's to check, on the spec it will run.
        from .._core import Cr3bp, _check_truth
        from .truth import _truth_spec

        spec = _truth_spec(self)  # the noise model checks its own parameters here
        try:
            _check_truth(Cr3bp(self.mu), spec)
        except InputError as e:
            raise InputError(f"scenario field {e}") from None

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
        def number(name: str, ok: Any, what: str) -> None:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InputError(f"scenario field {name!r} must be a finite number, got {v!r}")
            if not ok(v):
                raise InputError(f"scenario field {name!r} must be {what}, got {v!r}")

        from ..ephemeris import tdb_seconds

        tdb_seconds(self.epoch)
        if self.truth_model == "ephemeris" and self.unmodeled_accel_mps2 != 0:
            raise InputError(
                "scenario field 'unmodeled_accel_mps2' must be 0 with truth_model='ephemeris' "
                "(the ephemeris carries its own Sun)"
            )
        number("unmodeled_accel_mps2", lambda v: v >= 0, ">= 0")
        number("los_bias_arcsec", lambda v: abs(v) <= 3600, "at most 3600 (1 degree) in size")
        number("dropout_probability", lambda v: 0 <= v < 1, "in [0, 1)")
        if self.student_t_dof is not None:
            number("student_t_dof", lambda v: v > 2, "> 2 (a finite variance)")
        if not any(self.unmodeled_direction):
            raise InputError("scenario field 'unmodeled_direction' must not be zero")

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
            raise InputError(
                f"unknown stress case {name!r}; the names are: {', '.join(STRESS_CASES)}"
            )
        unknown = set(changes) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise InputError(f"unknown scenario field(s): {sorted(unknown)}")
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
            raise InputError(f"unknown scenario field(s): {sorted(unknown)}")
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Scenario:
        """A scenario from a mapping; unknown keys are an error that names them."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise InputError(f"unknown scenario field(s): {sorted(unknown)}")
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
        Path(path).write_text(self.to_toml(), encoding="utf-8")

    def to_toml(self) -> str:
        """The scenario as TOML text under a [scenario] table (what `save` writes and `load`
        reads; the tables of `trade` carry it in ``DataFrame.attrs["scenario"]``).

        Returns
        -------
        str
            The TOML text.
        """
        lines = ["[scenario]"]
        for k, v in self.to_dict().items():
            lines.append(f"{k} = {_toml_value(v)}")
        return "\n".join(lines) + "\n"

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
        """x̂(0) = x(0) − x̃(0), x(0) the truth's first state: `x0` itself, except on the
        ephemeris truth, whose first state is `x0` read in the pulsating frame at the epoch
        with velocities per TU (n times `x0`'s, n the real mean motion;
        `cislunar_nav.ephemeris`), so that every filter starts with the error x̃(0) alone.
        Computed by the core (``src/trade.rs``, ``fixed_estimate``), as the Monte Carlo
        studies' fixed estimates are."""
        from .._core import Cr3bp, _initial_estimate
        from .truth import _truth_spec

        e = np.asarray(self.x0_error, dtype=float)
        return _initial_estimate(Cr3bp(self.mu), _truth_spec(self), e)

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
        from ..synthesis import NoiseSpec

        return NoiseSpec(self.process_sigma, self.noise_model, self.dt)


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
