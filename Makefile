# Two entry points for a fresh Debian 12 machine (as root): `make demo` and `make test`.
# Both install what is missing (Debian packages, a venv at .venv with surfalign in it).
SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
JOBS ?= $(shell nproc)
APT_PACKAGES := g++ cmake make pkg-config python3 python3-venv python3-dev \
  libopenmesh-dev libembree-dev libmetis-dev libeigen3-dev libgtest-dev libnanoflann-dev
# Only for the tests: a headless browser opens the HTML page surfalign writes.
TEST_APT_PACKAGES := chromium
BUILD_DEPS := "scikit-build-core>=0.10" "nanobind>=2.0"

.PHONY: all demo test sysdeps sysdeps-test apt-install venv install test-cpp test-py bench clean

all: install

sysdeps:
	@$(MAKE) --no-print-directory apt-install PACKAGES="$(APT_PACKAGES)"

sysdeps-test:
	@$(MAKE) --no-print-directory apt-install PACKAGES="$(TEST_APT_PACKAGES)"

apt-install:
	@missing=""; \
	for p in $(PACKAGES); do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "install ok installed" || missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
	  echo "apt-get install:$$missing"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $$missing; \
	fi

# pip without -q: the first run downloads RDKit, matplotlib and plotly and compiles the
# engine for minutes, and should show that it does.
$(VENV)/.deps: pyproject.toml | sysdeps
	@[ -x $(PY) ] || $(PYTHON) -m venv $(VENV)
	@echo "== Python packages into $(VENV) (RDKit, NumPy, matplotlib, plotly, build tools)"
	$(PIP) install -q --upgrade pip
	$(PIP) install $(BUILD_DEPS)
	$(PIP) install $$($(PY) -c "import tomllib as t; p=t.load(open('pyproject.toml','rb'))['project']; \
	  print(' '.join(p['dependencies'] + sum(p['optional-dependencies'].values(), [])))")
	@touch $@

venv: $(VENV)/.deps

# The build's progress lines ([3/15] Building CXX ...) are shown as it goes, the whole
# log (build/install.log) only when it fails.
install: venv
	@echo "== building surfalign: the C++ engine and its Python module (minutes the first time)"
	@mkdir -p build; $(PIP) install -v --no-build-isolation --no-deps . 2>&1 \
	  | tee build/install.log | grep --line-buffered -E '^ *\[ *[0-9]+(%|/[0-9]+)\]|^Successfully'; \
	  status=$${PIPESTATUS[0]}; [ $$status = 0 ] || tail -n 60 build/install.log; exit $$status

demo: install
	$(VENV)/bin/surfalign demo --out demo_out --overwrite

test-cpp: sysdeps
	cmake -S . -B build/cpp -DSURFALIGN_TESTS=ON -DSURFALIGN_PYTHON=OFF -DCMAKE_BUILD_TYPE=Release > /dev/null
	cmake --build build/cpp -j $(JOBS)
	ctest --test-dir build/cpp --output-on-failure -j $(JOBS)

test-py: install sysdeps-test
	$(VENV)/bin/python -m pytest -q tests

test: test-cpp test-py

bench: install
	$(PY) scripts/bench_surface.py

clean:
	rm -rf build demo_out
