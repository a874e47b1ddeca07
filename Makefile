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
# patchelf (from the lock) on PATH: maturin develop sets the extension's rpath with it.
MATURIN := PATH=$(abspath $(VENV))/bin:$$PATH VIRTUAL_ENV=$(abspath $(VENV)) $(VENV)/bin/maturin
SPHINX := rm -rf docs/_build docs/api/generated && $(PY) -m sphinx -W --keep-going -q -b html docs docs/_build/html
# pytest-xdist: one worker per core, each test file on one worker (its module fixtures are
# computed once). `make test PYTEST_WORKERS=` runs the suite in one process.
PYTEST_WORKERS ?= -n auto --dist loadfile
# `make test-latest`: the newest versions pyproject.toml allows, in a separate environment.
LATEST := .venv-latest

.PHONY: run test test-latest fuzz bench lint setup wheel sdist lock system-deps venv clean docs

run: setup
	$(VENV)/bin/cislunar-nav reproduce --out out

# The wheel and sdist are built before pytest: tests/test_packaging.py installs the wheel into
# a throw-away venv and checks that the sdist is complete. The site is built last: it reuses
# the notebooks tests/test_notebooks.py executed (docs/_notebooks).
test: setup wheel sdist
	$(CARGO_TEST)
	$(PY) -m pytest $(PYTEST_WORKERS)
	$(SPHINX)

# The fuzz suite's long profile (tests/test_fuzz.py): random examples, 24 times as many as the
# derandomized run inside `make test`, with shrinking of what fails.
fuzz: setup
	CISLUNAR_NAV_FUZZ_PROFILE=fuzz $(PY) -m pytest tests/test_fuzz.py -p no:cacheprovider

bench: setup
	$(PY) -m benchmarks

lint: setup
	cargo fmt --check
	cargo clippy --release --locked --all-targets -- -D warnings
	cargo clippy --release --locked --features python -- -D warnings
	$(VENV)/bin/ruff check python tests benchmarks
	$(VENV)/bin/ruff format --check python tests benchmarks
	$(PY) -m mypy.stubtest cislunar_nav._core --allowlist stubtest_allowlist.txt

setup: system-deps $(VENV)/.lock-installed
	$(MATURIN) develop --release --locked --uv -q

# Exactly the locked set: `uv pip sync` installs every pinned version (hashes checked) and
# removes anything else, so the environment is the lock whatever was there before.
$(VENV)/.lock-installed: $(LOCK) requirements/bootstrap.txt | $(PY)
	$(PY) -m pip install -q --require-hashes --no-deps -r requirements/bootstrap.txt
	$(UV) pip sync -q --python $(PY) --require-hashes $(LOCK)
	touch $@

# A manylinux wheel with OpenBLAS and the Fortran runtime inside. maturin builds it (the
# release build `setup` made, relinked only) and auditwheel repairs the wheel file with
# patchelf; maturin's own repair would patch cargo's artifact in place (requirements/build.in).
wheel: setup
	rm -rf dist/*.whl dist/unrepaired
	$(MATURIN) build --release --locked --auditwheel skip --out dist/unrepaired -q
	PATH=$(abspath $(VENV))/bin:$$PATH $(VENV)/bin/auditwheel repair -w dist dist/unrepaired/*.whl
	rm -rf dist/unrepaired

sdist: setup
	rm -rf dist/*.tar.gz
	$(MATURIN) sdist --out dist

# Regenerate the lock from pyproject.toml and requirements/build.in. uv keeps the current pins
# where they still satisfy the inputs; `make lock UPGRADE=--upgrade` moves every pin to the
# newest allowed version.
lock: $(VENV)/.lock-installed
	$(UV) pip compile -q $(UPGRADE) --universal --python-version 3.10 --generate-hashes \
	  --extra test --extra dev --extra bench --extra dask --extra docs \
	  pyproject.toml requirements/build.in -o $(LOCK)
	grep -E '^uv==' $(LOCK) | cut -d' ' -f1 > requirements/bootstrap.in
	$(UV) pip compile -q --universal --python-version 3.10 --generate-hashes \
	  requirements/bootstrap.in -o requirements/bootstrap.txt

# The same suite against the newest dependencies pyproject.toml allows: upstream breaks are
# seen on purpose here, never in `make test`. It installs the built wheel (not the source tree).
test-latest: wheel sdist
	rm -rf $(LATEST)
	$(UV) venv -q --python $(PY) $(LATEST)
	$(UV) pip install -q --python $(LATEST)/bin/python --upgrade \
	  "$$(ls dist/cislunar_nav-*.whl)[test,dev,bench,dask]"
	@echo "Versions that differ from requirements.lock:"
	@$(UV) pip freeze -q --python $(LATEST)/bin/python | grep -vxFf <(sed -n 's/^\([^ ]*==[^ ]*\).*/\1/p' $(LOCK)) || true
	PATH=$(abspath $(VENV))/bin:$$PATH CISLUNAR_NAV_LATEST=1 $(LATEST)/bin/python -m pytest -p no:cacheprovider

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

# The documentation site: Sphinx with warnings as errors (a fresh build each time, so that no
# warning hides in an unchanged page); notebooks not executed by the tests are executed here
# on short runs (docs/conf.py). Output in docs/_build/html.
docs: setup
	$(SPHINX)
