# cislunar_nav: `make run` and `make test` are the two commands of the README. Both set up
# everything they need from a fresh Debian machine with Rust, Python 3 and make.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
# Clarabel's semidefinite cones use LAPACK through the system OpenBLAS.
DEB_PACKAGES := libopenblas-dev libgfortran-12-dev pkg-config
# One release build shared by `cargo test` and the extension module.
CARGO_TEST := cargo test --release

.PHONY: run test bench lint setup system-deps venv clean

run: setup
	$(VENV)/bin/cislunar-nav reproduce --out out

test: setup
	$(CARGO_TEST)
	$(PY) -m pytest

bench: setup
	$(PY) -m pip install -q 'heyoka>=6'
	$(PY) -m cislunar_nav.bench

lint: setup
	cargo fmt --check
	cargo clippy --release --all-targets -- -D warnings
	cargo clippy --release --features python -- -D warnings
	$(VENV)/bin/ruff check python tests
	$(VENV)/bin/ruff format --check python tests
	$(PY) -m mypy.stubtest cislunar_nav._core --allowlist stubtest_allowlist.txt

setup: system-deps venv
	$(PY) -m pip install -q 'maturin>=1.9,<2'
	VIRTUAL_ENV=$(abspath $(VENV)) $(VENV)/bin/maturin develop --release --extras test,dev -q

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
	$(PY) -m pip install -q --upgrade pip

clean:
	rm -rf $(VENV) target
