# Type stubs of the compiled extension `cislunar_nav._core`. Each part of the package keeps its
# own delimited section; the user-facing API (with full docstrings) is in the pure-Python modules.

from typing import Any

import numpy as np
import numpy.typing as npt

# The stub is partial until every section is in: names without a stub are Any (PEP 484).
def __getattr__(name: str) -> Any: ...

# --- sensing ---
# Bindings of src/sensing/ and src/random.rs, used by cislunar_nav.sensing. Arrays are float64
# and C-contiguous; (N, 6) rows are (Earth LOS, Moon LOS) or states, (N, 2) rows are (r1, r2).
# `system` is a cislunar_nav.Cr3bp (typed `object` here so that this section does not redefine
# a class stubbed elsewhere).

def _measurement(system: object, states: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Measurements y_m = (e1, e2), shape (N, 6), of states (N, 6) (paper eq. `unit_vectors`)."""

def _ranges(system: object, states: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Ranges (r1, r2), shape (N, 2), of states (N, 6)."""

def _linear_form(
    system: object, rho: npt.NDArray[np.float64]
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """C_y(rho) (N, 6, 6) and d(rho) (N, 6) of paper eq. `sensor` for rho (N, 2)."""

def _check_noise_model(kind: str, params: list[float]) -> None:
    """Validates a noise model ('range_linear', 'sqrt_alpha' or 'constant') and its parameters."""

def _noise_sigmas(
    kind: str, params: list[float], rho: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]:
    """Noise weights (W1(r1), W2(r2)) in radians, shape (N, 2), at rho (N, 2)."""

def _add_noise(
    y_m: npt.NDArray[np.float64],
    sigmas: npt.NDArray[np.float64],
    *,
    mode: str,
    seed: int,
    stream: int,
    correlation_time: float | None,
    dt: float | None,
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

def _visibility(
    system: object,
    t: npt.NDArray[np.float64],
    states: npt.NDArray[np.float64],
    *,
    earth_radius: float,
    moon_radius: float,
    sun_exclusion: float | None,
    sun_phase: float,
    sun_rate: float,
    outages: npt.NDArray[np.float64],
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
