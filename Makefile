# cislunar_nav: `make run` and `make test` are the two commands of the README. Both set up
# everything they need from a fresh Debian machine with Rust, Python 3 and make, at the
# versions locked in requirements.lock and Cargo.lock.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
UV := $(VENV)/bin/uv
LOCK := requirements.lock
# Clarabel's semidefinite cones use LAPACK through the system OpenBLAS.
DEB_PACKAGES := libopenblas-dev libgfortran-12-dev pkg-config
# One release build shared by `cargo test` and the extension module; Cargo.lock is binding.
CARGO_TEST := cargo test --release --locked
# maturin finds patchelf (from the lock) on PATH to bundle the shared libraries into the wheel.
MATURIN := PATH=$(abspath $(VENV))/bin:$$PATH VIRTUAL_ENV=$(abspath $(VENV)) $(VENV)/bin/maturin
# `make test-latest`: the newest versions pyproject.toml allows, in a separate environment.
LATEST := .venv-latest

.PHONY: run test test-latest bench lint setup wheel sdist lock system-deps venv clean

run: setup
	$(VENV)/bin/cislunar-nav reproduce --out out

# The wheel is built before pytest: tests/test_wheel.py installs it into a throw-away venv.
test: setup wheel
	$(CARGO_TEST)
	$(PY) -m pytest

bench: setup
	$(PY) -m cislunar_nav.bench

lint: setup
	cargo fmt --check
	cargo clippy --release --locked --all-targets -- -D warnings
	cargo clippy --release --locked --features python -- -D warnings
	$(VENV)/bin/ruff check python tests
	$(VENV)/bin/ruff format --check python tests
	$(PY) -m mypy.stubtest cislunar_nav._core --allowlist stubtest_allowlist.txt

setup: system-deps $(VENV)/.lock-installed
	$(MATURIN) develop --release --locked --uv -q

# Exactly the locked set: `uv pip sync` installs every pinned version (hashes checked) and
# removes anything else, so the environment is the lock whatever was there before.
$(VENV)/.lock-installed: $(LOCK) requirements/bootstrap.txt | $(PY)
	$(PY) -m pip install -q --require-hashes --no-deps -r requirements/bootstrap.txt
	$(UV) pip sync -q --python $(PY) --require-hashes $(LOCK)
	touch $@

# A manylinux wheel with OpenBLAS and the Fortran runtime inside (auditwheel repair).
wheel: setup
	rm -rf dist/*.whl
	$(MATURIN) build --release --locked --auditwheel repair --out dist -q

sdist: setup
	$(MATURIN) sdist --out dist

# Regenerate the lock from pyproject.toml and requirements/build.in (newest allowed versions).
lock: $(PY)
	$(PY) -m pip install -q uv
	$(UV) pip compile -q --universal --python-version 3.10 --generate-hashes \
	  --extra test --extra dev --extra bench --extra dask \
	  pyproject.toml requirements/build.in -o $(LOCK)
	grep -E '^uv==' $(LOCK) | cut -d' ' -f1 > requirements/bootstrap.in
	$(UV) pip compile -q --universal --python-version 3.10 --generate-hashes \
	  requirements/bootstrap.in -o requirements/bootstrap.txt

# The same suite against the newest dependencies pyproject.toml allows: upstream breaks are
# seen on purpose here, never in `make test`. It installs the built wheel (not the source tree).
test-latest: wheel
	rm -rf $(LATEST)
	$(UV) venv -q --python $(PY) $(LATEST)
	$(UV) pip install -q --python $(LATEST)/bin/python --upgrade --no-sources \
	  "$$(ls dist/cislunar_nav-*.whl)[test,dev,bench,dask]"
	$(UV) pip list --python $(LATEST)/bin/python --outdated 2>/dev/null | head -1 >/dev/null
	cd tests && ../$(LATEST)/bin/python -m pytest -p no:cacheprovider --rootdir=.. -c ../pyproject.toml ..

system-deps:
	@missing=""; \
	for p in $(DEB_PACKAGES); do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "install ok installed" || missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    echo "Installing Debian packages:$$missing"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing; \
	  else \
	    echo "Missing Debian packages:$$missing" >&2; \
	    echo "Install them first: sudo apt-get install$$missing" >&2; \
	    exit 1; \
	  fi; \
	fi

venv: $(PY)

$(PY):
	$(PYTHON) -m venv $(VENV)

clean:
	rm -rf $(VENV) $(LATEST) target dist
