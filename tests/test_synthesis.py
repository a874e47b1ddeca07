"""LPV model and H∞ synthesis, against the CR3BP and LOS code, cvxpy (Clarabel and SCS),
python-control frozen-parameter checks and an independent NumPy evaluation of every LMI."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import cislunar_nav as cn
from cislunar_nav import model, orbits, sensing, synthesis
from cislunar_nav.synthesis_crosscheck import cvxpy_synthesis, describe, frozen_grid

BOX = orbits.PAPER_TABLE_I
MODEL = model.LpvModel.paper()
# The scenario's noise at a 60 s sample interval: uniform ±0.01 per component (σ = 0.01/√3)
# and the paper's 50″–500″ bearing noise.
NOISE = synthesis.NoiseSpec(0.01 / np.sqrt(3), sensing.RangeLinearNoise(50, 500), 60 / 375_190.0)


@pytest.fixture(scope="module")
def designs():
    """Both presets, without a pole region (the cvxpy/SCS comparison) and with a disk of
    radius 1e5 per TU (a bandwidth a sampled observer can follow)."""
    out = {}
    for w in ("paper", "noise"):
        out[w] = synthesis.synthesize(MODEL, BOX, weights=w, noise=NOISE, max_speed=None)
        out[w + "+disk"] = synthesis.synthesize(MODEL, BOX, weights=w, noise=NOISE, max_speed=1e5)
    return out


def test_vertices_cover_the_box(designs):
    v = designs["paper"].vertices
    assert v.shape == (32, 5)
    s_lo, s_hi = BOX.s_range
    np.testing.assert_allclose([v[:, 0].min(), v[:, 0].max()], [s_lo, s_hi], rtol=1e-14)
    np.testing.assert_allclose(sorted(set(v[:, 2])), [1 / BOX.r2_max, 1 / BOX.r2_min], rtol=1e-14)
    # The weights of eq. sensor-noises reach 50″ and 500″ at the box's ends.
    arc = np.pi / 648_000
    np.testing.assert_allclose(sorted(set(v[:, 3])), [50 * arc, 500 * arc], rtol=1e-14)


@pytest.mark.parametrize("name", ["paper", "noise", "paper+disk", "noise+disk"])
def test_verify_margins_are_negative(designs, name):
    v = designs[name].verify()
    assert len(v) == len(designs[name].vertices) + 1
    # Every vertex LMI and −P negative definite: the certificate holds.
    assert (v["max_eig"] < 0).all(), v.sort_values("max_eig").tail()


@pytest.mark.parametrize("preset", ["paper", "noise"])
def test_gamma_matches_cvxpy_clarabel_and_scs(designs, preset):
    d = designs[preset]
    clar = cvxpy_synthesis(d, "CLARABEL")
    assert clar["status"] == "optimal", describe(clar)
    # Interior-point gaps of 1e-8 (cvxpy) and 1e-9 (core) on the balanced problem (γ ≈ 2.8
    # there): measured agreement 4e-8. L is not compared: without a pole region the optimum
    # is approached as the poles go to infinity and L is not unique (5 % apart at equal γ).
    assert clar["gamma"] == pytest.approx(d.gamma, rel=1e-6), describe(clar)
    scs = cvxpy_synthesis(d, "SCS")
    assert scs["status"] == "optimal", describe(scs)
    # SCS stops at 1e-7 absolute/relative residuals (first order): γ measured within 4e-7.
    assert scs["gamma"] == pytest.approx(d.gamma, rel=1e-5), describe(scs)


def test_a_failing_solver_is_named_with_its_version_and_status(designs, monkeypatch):
    import cvxpy as cp

    def fail(*args, **kwargs):
        raise cp.error.SolverError("Solver 'SCS' failed.")

    monkeypatch.setattr(cp.Problem, "solve", fail)
    r = cvxpy_synthesis(designs["noise"], "SCS")
    assert np.isnan(r["gamma"]) and r["L"] is None
    assert r["status"].startswith("solver_error")
    line = describe(r)
    assert line.startswith(f"SCS {r['version']}: status ") and "solver_error" in line
    assert r["version"] != "?"  # scs is installed: its version is reported
    assert "'normalize': False" in line


def test_disk_design_matches_cvxpy_clarabel(designs):
    d = designs["paper+disk"]
    clar = cvxpy_synthesis(d, "CLARABEL")
    # Clarabel ends this one "almost solved" (its reduced tolerances) at γ within 1e-9.
    assert clar["status"] in ("optimal", "optimal_inaccurate"), describe(clar)
    assert clar["gamma"] == pytest.approx(d.gamma, rel=1e-6), describe(clar)
    # With the disk the optimum is attained and L is determined: measured 3e-5 of max |L|.
    np.testing.assert_allclose(clar["L"], d.L, rtol=0, atol=1e-3 * np.abs(d.L).max())


def test_decoupled_problem_equals_the_full_one():
    # The in-plane/out-of-plane split is exact (src/synthesis.rs, AXIS_BLOCKS).
    full = synthesis.synthesize(MODEL, BOX, max_speed=1e5, decouple=False)
    split = synthesis.synthesize(MODEL, BOX, max_speed=1e5)
    assert split.gamma == pytest.approx(full.gamma, rel=1e-5)


@pytest.mark.parametrize("name", ["paper+disk", "noise+disk"])
def test_frozen_grid_never_exceeds_gamma(designs, name):
    d = designs[name]
    g = frozen_grid(d, n=41)
    assert len(g) == 41 * 41
    assert g["hurwitz"].all()
    # slycot's norm has relative accuracy 1e-12 here; γ is a certified upper bound.
    assert g["hinf"].max() <= d.gamma * (1 + 1e-9), (g["hinf"].max(), d.gamma)
    # The disk holds on the whole grid, not only at the vertices.
    assert g["fastest_pole"].max() < 1e5


def test_unconstrained_paper_design_is_tight_at_a_frozen_point(designs):
    d = designs["paper"]
    g = frozen_grid(d, n=5)
    # The quadratic-stability bound is within 1e-4 of the worst frozen norm: not conservative.
    assert g["hinf"].max() <= d.gamma * (1 + 1e-9)
    assert g["hinf"].max() >= d.gamma * (1 - 1e-4)


def test_pole_regions_hold_on_the_grid():
    d = synthesis.synthesize(MODEL, BOX, decay_rate=50.0, max_speed=2e4)
    g = frozen_grid(d, n=21, norms=False)
    assert g["hurwitz"].all()
    assert g["max_real_pole"].max() < -50.0
    assert g["fastest_pole"].max() < 2e4
    # Without the decay rate the slowest pole is slower than 50 per TU somewhere.
    free = frozen_grid(synthesis.synthesize(MODEL, BOX, max_speed=2e4), n=21, norms=False)
    assert free["max_real_pole"].max() > -50.0


def test_gain_bound_holds(designs):
    free = designs["paper+disk"]
    kappa = 0.5 * np.linalg.norm(free.L, 2)
    d = synthesis.synthesize(MODEL, BOX, max_speed=1e5, gain_bound=kappa)
    assert np.linalg.norm(d.L, 2) <= kappa
    assert d.gamma > free.gamma  # the bound is active and costs performance
    assert (d.verify()["max_eig"] < 0).all()
    clar = cvxpy_synthesis(d, "CLARABEL")
    assert clar["status"] in ("optimal", "optimal_inaccurate"), describe(clar)
    assert clar["gamma"] == pytest.approx(d.gamma, rel=1e-6), describe(clar)


def test_segment_polytope_is_valid_and_not_looser():
    seg = synthesis.synthesize(MODEL, BOX, max_speed=1e5, polytope="segments", segments=(1, 3))
    box = synthesis.synthesize(MODEL, BOX, max_speed=1e5)
    assert len(seg.vertices) > 32
    assert seg.gamma <= box.gamma * (1 + 1e-6)
    assert (seg.verify()["max_eig"] < 0).all()


def test_impossible_requests_raise_synthesis_error():
    with pytest.raises(cn.SynthesisError, match="status"):
        synthesis.synthesize(MODEL, BOX, decay_rate=2e5, max_speed=1e5)
    with pytest.raises(cn.SynthesisError):
        synthesis.synthesize(MODEL, BOX, decay_rate=1e4, gain_bound=1.0, max_speed=None)


def test_bad_input():
    with pytest.raises(ValueError, match="r1_min"):
        synthesis.synthesize(MODEL, (1.1, 0.9, 0.01, 0.2))
    with pytest.raises(ValueError, match="decay_rate"):
        synthesis.synthesize(MODEL, BOX, decay_rate=-1.0)
    with pytest.raises(ValueError, match="weights"):
        synthesis.synthesize(MODEL, BOX, weights="best")
    with pytest.raises(ValueError, match="NoiseSpec"):
        synthesis.synthesize(MODEL, BOX, weights="noise")
    with pytest.raises(ValueError, match="polytope"):
        synthesis.synthesize(MODEL, BOX, polytope="ellipsoid")
    with pytest.raises(ValueError, match="eta_min"):
        model.LpvModel(noise=sensing.RangeLinearNoise(500, 50))
    with pytest.raises(ValueError, match="dt"):
        synthesis.NoiseSpec(0.01, sensing.RangeLinearNoise(), -1.0)


BLAS_CHILD = """
import ctypes, json
from cislunar_nav import model, orbits, synthesis
d = synthesis.synthesize(model.LpvModel.paper(), orbits.PAPER_TABLE_I, max_speed=3.75e4)
# The OpenBLAS the core links (numpy's own is libscipy_openblas: not this one).
ours = sorted({line.split()[-1] for line in open("/proc/self/maps")
               if "libopenblas" in line and "scipy_openblas" not in line})
blas = ctypes.CDLL(ours[0])
print(json.dumps({"threads": blas.openblas_get_num_threads(), "L": d.L.tobytes().hex(),
                  "gamma": d.gamma.hex()}))
"""


def test_designs_do_not_depend_on_openblas_threads():
    """The LMI layer runs OpenBLAS on one thread (src/lmi.rs): a design is the same to the bit
    whatever OPENBLAS_NUM_THREADS (by default, the machine's core count) says; OpenBLAS's
    own thread count after a solve is 1, which fails if the pin is removed."""
    out = []
    for threads in ("1", "4"):
        env = {**os.environ, "OPENBLAS_NUM_THREADS": threads}
        run = subprocess.run(
            [sys.executable, "-c", BLAS_CHILD], env=env, capture_output=True, text=True
        )
        assert run.returncode == 0, run.stderr
        out.append(json.loads(run.stdout.splitlines()[-1]))
    assert [o["threads"] for o in out] == [1, 1]
    assert all(o == out[0] for o in out), out
