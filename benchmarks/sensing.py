"""Speed of the sensing pipeline, for ``make bench`` (the main bench calls `run`).

Times the measurement y_m of 1 000 000 states, the closed-form range solve on it, both
together, the two ways of adding noise (white additive, Gauss–Markov tangent) and the
visibility masks with a Sun-exclusion cone, plus the same measurement and range solve written
in plain NumPy as a point of comparison. Each row is the best of `repeat` runs (wall clock,
`time.perf_counter`); nothing is asserted.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from cislunar_nav import sensing
from cislunar_nav._core import Cr3bp

from .timing import best_time

__all__ = ["run"]


def _states(n: int, seed: int) -> np.ndarray:
    """States spread over the NRHO region around the Moon (positions only matter), at least
    0.01 DU (3844 km, above the surface) from the Moon's centre."""
    rng = np.random.default_rng(seed)
    x = np.empty((n, 6))
    x[:, 3:] = rng.normal(0.0, 0.1, (n, 3))
    todo = np.arange(n)
    moon = np.array([1.0 - Cr3bp().mu, 0.0, 0.0])
    while todo.size:
        k = todo.size
        x[todo, 0] = rng.uniform(0.95, 1.10, k)
        x[todo, 1] = rng.uniform(-0.10, 0.10, k)
        x[todo, 2] = rng.uniform(-0.20, 0.05, k)
        todo = todo[np.linalg.norm(x[todo, :3] - moon, axis=1) < 0.01]
    return x


def _numpy_measurement_and_ranges(mu: float, x: np.ndarray) -> np.ndarray:
    d1 = x[:, :3] + np.array([mu, 0.0, 0.0])
    d2 = x[:, :3] - np.array([1.0 - mu, 0.0, 0.0])
    e1 = -d1 / np.linalg.norm(d1, axis=1, keepdims=True)
    e2 = -d2 / np.linalg.norm(d2, axis=1, keepdims=True)
    c = np.einsum("ij,ij->i", e1, e2)
    s = 1.0 - c * c
    return np.column_stack([(c * e2[:, 0] - e1[:, 0]) / s, (e2[:, 0] - c * e1[:, 0]) / s])


def run(n: int = 1_000_000, repeat: int = 3) -> list[dict]:
    """Time the sensing functions on `n` samples.

    Parameters
    ----------
    n : int
        Samples per call.
    repeat : int
        Runs per row; the fastest is kept.

    Returns
    -------
    list of dict
        One row per case: ``name``, ``seconds``, ``ns_per_sample``, ``n``.
    """
    system = Cr3bp()
    x = _states(n, 0)
    y = sensing.measurement(system, x)
    t = np.arange(n) * 1e-4
    model = sensing.RangeLinearNoise()
    tau = 5e-4
    cases: list[tuple[str, Callable[[], object]]] = [
        ("sensing.measurement", lambda: sensing.measurement(system, x)),
        ("sensing.solve_ranges", lambda: sensing.solve_ranges(y)),
        (
            "sensing.measurement + solve_ranges",
            lambda: sensing.solve_ranges(sensing.measurement(system, x)),
        ),
        (
            "numpy measurement + range formula (reference)",
            lambda: _numpy_measurement_and_ranges(system.mu, x),
        ),
        (
            "sensing.add_noise additive white",
            lambda: sensing.add_noise(system, x, model, seed=1),
        ),
        (
            "sensing.add_noise tangent Gauss-Markov",
            lambda: sensing.add_noise(
                system, x, model, seed=1, mode="tangent", correlation_time=tau, dt=1e-4
            ),
        ),
        (
            "sensing.visibility (occultation + Sun cone)",
            lambda: sensing.visibility(system, t, x, sun_exclusion_deg=30.0),
        ),
    ]
    rows = []
    for name, f in cases:
        sec = best_time(f, repeat)
        rows.append({"name": name, "seconds": sec, "ns_per_sample": 1e9 * sec / n, "n": n})
    return rows


if __name__ == "__main__":  # pragma: no cover
    for row in run():
        print(f"{row['name']:<48} {row['seconds']:8.4f} s {row['ns_per_sample']:8.1f} ns/sample")
