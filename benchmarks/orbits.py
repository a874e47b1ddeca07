"""Speed of the periodic-orbit tools, for ``make bench`` (``benchmarks.propagation`` calls `run`).

Rows: differential correction of the paper's x(0) (this package, and the same Newton iteration
written with scipy's ``solve_ivp`` as an analyst would, at the same tolerances), a halo family
of about 200 members by continuation, the 9:2 NRHO search on a computed family, and the
parameter box of the corrected orbit. Times are the best of `repeats` runs; nothing is asserted.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from cislunar_nav._core import Cr3bp
from cislunar_nav.orbits import PAPER_X0, HaloFamily, correct_periodic, parameter_box

from .timing import best_time

MU = 0.01215


def _scipy_correct(x0: np.ndarray, tol: float = 1e-12) -> np.ndarray:
    """Single shooting with solve_ivp (DOP853, rtol = atol = 1e-13), x0 held: the reference."""
    from scipy.integrate import solve_ivp

    mu = MU

    def rhs(t: float, s: np.ndarray) -> np.ndarray:
        x, y, z, vx, vy, vz = s[:6]
        d1 = np.array([x + mu, y, z])
        d2 = np.array([x - 1 + mu, y, z])
        r1, r2 = math.sqrt(d1 @ d1), math.sqrt(d2 @ d2)
        k1, k2 = (1 - mu) / r1**3, mu / r2**3
        acc = [
            2 * vy + x - k1 * (x + mu) - k2 * (x - 1 + mu),
            -2 * vx + y - (k1 + k2) * y,
            -(k1 + k2) * z,
        ]
        h = 3 * (1 - mu) * np.outer(d1, d1) / r1**5 + 3 * mu * np.outer(d2, d2) / r2**5
        h -= (k1 + k2) * np.eye(3)
        h[0, 0] += 1
        h[1, 1] += 1
        jac = np.zeros((6, 6))
        jac[:3, 3:] = np.eye(3)
        jac[3:, :3] = h
        jac[3, 4], jac[4, 3] = 2.0, -2.0
        phi = s[6:].reshape(6, 6)
        return np.concatenate([[vx, vy, vz], acc, (jac @ phi).ravel()])

    def crossing(t: float, s: np.ndarray) -> float:
        return float(s[1])

    crossing.terminal = True  # type: ignore[attr-defined]
    # scipy reports the start (y(0) = 0, ẏ < 0) as an event: look for the upward crossing only.
    crossing.direction = 1  # type: ignore[attr-defined]
    x = np.array(x0, dtype=float)
    for _ in range(50):
        sol = solve_ivp(
            rhs,
            (0, 2 * math.pi),
            np.r_[x, np.eye(6).ravel()],
            method="DOP853",
            rtol=1e-13,
            atol=1e-13,
            events=crossing,
        )
        s = sol.y_events[0][0]
        phi = s[6:].reshape(6, 6)
        res = np.array([s[3], s[5]])
        if np.abs(res).max() < tol:
            return x
        f = rhs(0.0, s)[:6]
        cols = [2, 4]
        d = phi[np.ix_([3, 5], cols)] - np.outer(f[[3, 5]], phi[1, cols]) / s[4]
        x[cols] += np.linalg.solve(d, -res)
    raise RuntimeError("scipy reference correction did not converge")


def _arclength(fam: HaloFamily) -> float:
    u = np.column_stack([fam.state0[:, 0], fam.state0[:, 2], fam.state0[:, 4], fam.period / 2])
    return float(np.linalg.norm(np.diff(u, axis=0), axis=1).sum())


def run(repeats: int = 5, n_members: int = 200, with_scipy: bool = True) -> list[dict[str, Any]]:
    """Rows {name, seconds, ...} for the bench table.

    The family's step bound is chosen from the default family's arclength so that the
    continuation saturates at about `n_members` members; the row reports the actual count.
    """
    system = Cr3bp(MU)
    rows: list[dict[str, Any]] = []
    t = best_time(lambda: correct_periodic(system, PAPER_X0), repeats)
    rows.append({"name": "correct_periodic, paper x(0) (Rust)", "seconds": t})
    if with_scipy:
        t_sp = best_time(lambda: _scipy_correct(PAPER_X0), 1)
        rows.append({"name": "same correction with scipy solve_ivp", "seconds": t_sp})
    ds_max = _arclength(HaloFamily(system)) / max(n_members - 10, 1)
    fam = HaloFamily(system, ds_max=ds_max)
    t = best_time(lambda: HaloFamily(system, ds_max=ds_max), repeats)
    rows.append({"name": f"halo family, {len(fam)} members", "seconds": t, "members": len(fam)})
    t = best_time(lambda: fam.find(period_days=2 / 9 * 29.530589), repeats)
    rows.append({"name": "9:2 NRHO search on the family", "seconds": t})
    orbit = correct_periodic(system, PAPER_X0)
    t = best_time(lambda: parameter_box(system, orbit), repeats)
    rows.append({"name": "parameter_box, paper orbit (events)", "seconds": t})
    return rows


if __name__ == "__main__":
    for row in run():
        print(row)
