"""Type stubs of the Rust extension `cislunar_nav._core` (checked by mypy's stubtest)."""

from typing import Any, final, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

__version__: str

# --- errors ---

class InputError(ValueError):
    """An argument is outside its domain: a shape, a sign, a non-finite value, a range."""

class IntegrationError(RuntimeError):
    """The integrator could not follow the trajectory within tolerance."""

class SolverError(RuntimeError):
    """A conic solve ended without a solution."""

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

def _propagate(
    system: Cr3bp,
    y0: ArrayLike,
    t0: float,
    tf: float,
    *,
    t_eval: ArrayLike | None,
    rtol: float,
    atol: float,
    method: str,
    stm: bool,
    events: list[Event],
    max_step: float,
    step: float | None,
) -> dict[str, Any]: ...
def _propagate_batch(
    system: Cr3bp,
    y0s: ArrayLike,
    t0: float,
    tf: float,
    *,
    rtol: float,
    atol: float,
    max_step: float,
    n_threads: int | None,
) -> NDArray[np.float64]: ...

# --- orbits ---
# Periodic orbits (src/python/orbits.rs); the public API is cislunar_nav.orbits.

class ConvergenceError(RuntimeError):
    """An iterative method (differential correction, continuation, a family search) stopped
    without meeting its tolerance. Attributes: `iterations` (updates applied) and `residual`
    (the last one)."""

    iterations: int
    residual: float

def _correct_periodic(
    system: Cr3bp, y0: ArrayLike, *, fix: str, tol: float, max_iter: int
) -> dict[str, Any]:
    """Differential correction of a symmetric periodic orbit: an orbit dict."""

def _range_extremes(
    system: Cr3bp, y0: ArrayLike, duration: float, *, rtol: float, atol: float
) -> tuple[float, float, float, float]:
    """(r1_min, r1_max, r2_min, r2_max) along the trajectory from y0 over duration."""

@final
class _HaloFamily:
    """The L2 halo family computed by pseudo-arclength continuation."""

    def __new__(
        cls,
        system: Cr3bp,
        seed: ArrayLike,
        *,
        ds0: float,
        ds_max: float,
        ds_min: float,
        max_members: int,
        perilune_min: float,
        z_planar: float,
        tol: float,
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
