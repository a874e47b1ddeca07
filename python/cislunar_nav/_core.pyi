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
