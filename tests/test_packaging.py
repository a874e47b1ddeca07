"""The set-up a user gets: `make setup` installs exactly requirements.lock, and the wheel of
`make wheel` carries its libraries and works in a clean virtual environment, away from the
source tree (`make test` builds the wheel before running pytest)."""

import json
import os
import re
import shutil
import subprocess
import sys
import zipfile
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
LOCK = ROOT / "requirements.lock"
MAKE_VENV = ROOT / ".venv"
# `make test-latest` runs this suite on the newest allowed versions: the lock is then not the
# environment by design, and the wheel is installed without it.
LATEST = os.environ.get("CISLUNAR_NAV_LATEST") == "1"
# Outside the lock on purpose: the package itself (maturin installs it) and the pip that
# `python -m venv` seeds.
NOT_LOCKED = {"cislunar-nav", "pip"}


def _canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def locked_versions() -> dict[str, str]:
    """Name → version of every lock entry whose environment marker holds here."""
    from packaging.markers import Marker

    pins = {}
    entry = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;\\]+)\s*(?:;\s*([^\\]*?))?\s*\\?$")
    for line in LOCK.read_text().splitlines():
        m = entry.match(line)
        if m is None:
            continue
        name, version, marker = m.groups()
        if marker and not Marker(marker).evaluate():
            continue
        pins[_canonical(name)] = version
    return pins


def test_lock_parses_to_the_declared_dependencies():
    pins = locked_versions()
    # Every direct dependency and extra of pyproject.toml and every build tool is pinned.
    for name in ["numpy", "scipy", "cvxpy", "scs", "clarabel", "control", "slycot", "filterpy"]:
        assert name in pins, name
    for name in ["pytest", "hypothesis", "nbclient", "distributed", "ruff", "mypy", "heyoka"]:
        assert name in pins, name
    for name in ["maturin", "patchelf", "uv"]:
        assert name in pins, name
    # Hashes on every entry: pip and uv refuse an unhashed line in --require-hashes mode.
    text = LOCK.read_text()
    blocks = re.split(r"\n(?=[A-Za-z0-9])", text)
    entries = [b for b in blocks if re.match(r"^[A-Za-z0-9][A-Za-z0-9._-]*==", b)]
    assert len(entries) >= len(pins)
    unhashed = [b.split()[0] for b in entries if "--hash=sha256:" not in b]
    assert not unhashed, unhashed


@pytest.mark.skipif(LATEST, reason="make test-latest: newest versions, not the lock")
def test_environment_is_exactly_the_lock():
    if Path(sys.prefix).resolve() != MAKE_VENV.resolve():
        pytest.skip(f"not the environment `make setup` manages ({sys.prefix})")
    pins = locked_versions()
    installed = {_canonical(d.metadata["Name"]): d.version for d in metadata.distributions()}
    wrong = {n: (installed.get(n), v) for n, v in pins.items() if installed.get(n) != v}
    assert not wrong, f"installed vs locked: {wrong}"
    extra = sorted(set(installed) - set(pins) - NOT_LOCKED)
    assert not extra, f"installed but not in the lock: {extra}"


def _wheel() -> Path:
    wheels = sorted((ROOT / "dist").glob("cislunar_nav-*.whl"))
    if len(wheels) != 1:
        pytest.fail(f"expected one wheel in dist/ (`make wheel` builds it), found {wheels}")
    return wheels[0]


def test_wheel_bundles_openblas_and_the_fortran_runtime():
    names = zipfile.ZipFile(_wheel()).namelist()
    libs = [n for n in names if n.startswith("cislunar_nav.libs/")]
    for lib in ("libopenblas", "libgfortran", "libquadmath"):
        assert any(Path(n).name.startswith(lib) for n in libs), (lib, libs)
    # A manylinux tag, not the bare linux_x86_64 of an unrepaired build.
    assert "manylinux" in _wheel().name


# Run inside the throw-away environment, from a directory without the source tree. It prints
# the numbers the parent compares with the development build, and the shared libraries the
# process actually mapped.
CHILD = r"""
import json, sys
import numpy as np
import cislunar_nav as cn
from cislunar_nav import events, filters, model, orbits, simulation, synthesis

x0 = np.array([1.02950089, 0, -0.18680810, 0, -0.11898000, 0])
sol = cn.propagate(cn.Cr3bp(), x0, (0, 1.7), rtol=1e-12, atol=1e-12,
                   events=events.plane_crossing("y", 0.0))
d = synthesis.synthesize(model.LpvModel.paper(), orbits.PAPER_TABLE_I, max_speed=3.75e4)
truth = simulation.simulate(simulation.Scenario.paper(duration=0.05))
est = filters.HinfObserver(d).run(truth)
maps = {line.split()[-1] for line in open("/proc/self/maps") if "/" in line}
print(json.dumps({
    "package": cn.__file__,
    "crossings": list(map(float, sol.t_events[0])),
    "gamma": d.gamma,
    "L": d.L.tolist(),
    "final_error": (est.x[-1] - truth.states[-1]).tolist(),
    "libs": sorted(p for p in maps if "openblas" in p or "gfortran" in p),
}))
"""


def _uv() -> str:
    here = Path(sys.executable).parent / "uv"
    found = str(here) if here.exists() else shutil.which("uv")
    if found is None:
        pytest.fail("uv not found: it is in requirements.lock (`make setup` installs it)")
    return found


def _run_child(py: Path | str, cwd: Path) -> dict:
    """Run CHILD with `py` from `cwd`, OpenBLAS on one thread.

    With several threads OpenBLAS splits the LAPACK work inside the SDP solves by thread and
    the split's rounding shows in the designs at ~1e-9 (it moved the gain 3.6e-9 between two
    runs of the same build on a loaded machine); on one thread the arithmetic is fixed, so the
    wheel and the development build can be compared bit for bit."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["OPENBLAS_NUM_THREADS"] = "1"
    run = subprocess.run([str(py), "-c", CHILD], cwd=cwd, env=env, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout.splitlines()[-1])


def test_wheel_installs_and_runs_without_the_source_tree(tmp_path):
    uv, venv = _uv(), tmp_path / "venv"
    subprocess.run([uv, "venv", "-q", "--python", sys.executable, str(venv)], check=True)
    py = venv / "bin" / "python"
    # Not editable, and only what the wheel asks for: its runtime dependencies, at the locked
    # versions (the lock as constraints), or the newest ones under `make test-latest`.
    cmd = [uv, "pip", "install", "-q", "--python", str(py), str(_wheel())]
    if not LATEST:
        cmd += ["--constraint", str(LOCK)]
    subprocess.run(cmd, check=True)
    out = _run_child(py, tmp_path)

    site = venv.resolve()
    assert Path(out["package"]).resolve().is_relative_to(site), out["package"]
    # OpenBLAS and libgfortran come from the wheel's cislunar_nav.libs, none from /usr/lib.
    ours = [p for p in out["libs"] if "cislunar_nav.libs" in p]
    assert any("libopenblas" in Path(p).name for p in ours), out["libs"]
    assert any("libgfortran" in Path(p).name for p in ours), out["libs"]
    system_libs = [p for p in out["libs"] if p.startswith(("/usr/", "/lib"))]
    assert not system_libs, system_libs

    # The README's crossing times and γ, and a working observer: the error after 0.05 TU is of
    # the order of the paper design's RMS (3.4e-4 DU), not the initial error.
    np.testing.assert_allclose(out["crossings"], [0.80497897, 1.60997402], atol=5e-9)
    assert out["gamma"] == pytest.approx(4.93e-4, rel=2e-3)
    assert np.linalg.norm(out["final_error"][:3]) < 5e-3

    # The same numbers as the development build of the same sources (both maturin release
    # builds with the same flags; the bundled OpenBLAS is the system one, repaired), the same
    # script under the same thread count: equal to the bit.
    dev = _run_child(sys.executable, tmp_path)
    assert Path(dev["package"]).resolve().is_relative_to(ROOT), dev["package"]
    for key in ("crossings", "gamma", "L", "final_error"):
        np.testing.assert_array_equal(np.asarray(out[key]), np.asarray(dev[key]), err_msg=key)


def test_sdist_holds_every_tracked_source_file():
    """`maturin sdist` (built by `make test`) is complete: every file git tracks under src/,
    python/, tests/ and requirements/, the manifests and both locks are in it."""
    import tarfile

    sdists = sorted((ROOT / "dist").glob("cislunar_nav-*.tar.gz"))
    if len(sdists) != 1:
        pytest.fail(f"expected one sdist in dist/ (`make sdist` builds it), found {sdists}")
    with tarfile.open(sdists[0]) as tar:
        names = {n.split("/", 1)[1] for n in tar.getnames() if "/" in n}
    tracked = subprocess.run(
        ["git", "ls-files", "src", "python", "tests", "requirements"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    required = set(tracked) | {"Cargo.toml", "Cargo.lock", "pyproject.toml", "requirements.lock"}
    missing = sorted(required - names)
    assert not missing, missing
    assert len(tracked) > 50  # the listing worked (a git error would leave it empty)


def _cargo(*args: str) -> str:
    run = subprocess.run(["cargo", *args, "--locked"], cwd=ROOT, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    return run.stdout


def _resolved_features(*features: str) -> dict[str, set[str]]:
    """Package (name and version) → the feature sets cargo resolves for it, one per build of
    it (a dependency of host code, such as a proc macro's, is resolved apart)."""
    out = _cargo("tree", *features, "--prefix", "none", "--no-dedupe", "-f", "{p}|{f}")
    resolved: dict[str, set[str]] = {}
    for line in out.splitlines():
        package, _, enabled = line.partition("|")
        # The package itself differs by `python` on purpose.
        if package and not package.startswith("cislunar_nav "):
            resolved.setdefault(package.removesuffix(" (proc-macro)"), set()).add(enabled)
    return resolved


@pytest.mark.skipif(shutil.which("cargo") is None, reason="needs cargo (the Rust toolchain)")
def test_cargo_test_reuses_the_dependencies_of_the_extension_build():
    """`make test` builds the Rust tests (`cargo test`, no `python` feature) after the
    extension (maturin, `python` on): cargo compiles each dependency once per feature set and
    LTO mode, so the tests reuse the extension's dependencies only if every dependency the two
    share resolves to the same features (Cargo.toml declares the ones the `python` build adds)
    and the library is an rlib alone, whose dependencies maturin's cdylib build compiles alike
    (bitcode only under LTO; with a cdylib listed, cargo test would want object code too)."""
    tests, extension = _resolved_features(), _resolved_features("--features", "python")
    assert "nalgebra v0.35.0" in tests, sorted(tests)  # the listing worked
    # Every build of a shared dependency that the tests need is one the extension made (the
    # extension may build more: host copies for pyo3's build scripts).
    differ = {
        p: (tests[p], extension[p])
        for p in tests.keys() & extension
        if not tests[p] <= extension[p]
    }
    assert not differ, f"features without / with `python`: {differ}"

    manifest = json.loads(_cargo("metadata", "--format-version", "1", "--no-deps"))
    (lib,) = [
        t
        for p in manifest["packages"]
        for t in p["targets"]
        if "lib" in t["kind"] or "rlib" in t["kind"]
    ]
    assert lib["crate_types"] == ["rlib"], lib["crate_types"]
