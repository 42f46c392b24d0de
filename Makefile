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

.PHONY: all demo test sysdeps sysdeps-test apt-install venv install test-cpp test-py \
  test-sanitize test-tsan bench clean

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
# engine for minutes, and should show that it does. Every optional extra is installed
# (test, bench, cluster: dask.distributed for `screen --scheduler` and its tests).
$(VENV)/.deps: pyproject.toml | sysdeps
	@[ -x $(PY) ] || $(PYTHON) -m venv $(VENV)
	@echo "== Python packages into $(VENV) (RDKit, NumPy, h5py, matplotlib, plotly, Dask, build tools)"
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

# The engine, its GoogleTest suites and surfalign-engine built with AddressSanitizer +
# UndefinedBehaviorSanitizer (or ThreadSanitizer) in a build folder of their own; ctest
# and the native CLI on the reference molecules and the hostile corpus, stopping at the
# first finding. test-tsan is not part of `make test` (see the README).
SAN_OPTIONS := halt_on_error=1:exitcode=86:print_stacktrace=1
# -O1 -g1 in these build folders: half the compile time of -O2 -g (the build is most
# of the job), line numbers in the reports, and still fast enough to run the suites.
define sanitizer_job
	cmake -S . -B build/$(1) -DSURFALIGN_TESTS=ON -DSURFALIGN_PYTHON=OFF \
	  -DCMAKE_BUILD_TYPE=RelWithDebInfo "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=-O1 -g1" \
	  -DSURFALIGN_SANITIZE=$(2) > /dev/null
	cmake --build build/$(1) -j $(JOBS)
	ASAN_OPTIONS=$(SAN_OPTIONS):detect_leaks=1 UBSAN_OPTIONS=$(SAN_OPTIONS) TSAN_OPTIONS=$(SAN_OPTIONS) \
	  ctest --test-dir build/$(1) --output-on-failure -j $(JOBS)
	$(PYTHON) scripts/sanitize_cli.py build/$(1)/engine/surfalign-engine
endef

test-sanitize: sysdeps
	$(call sanitizer_job,sanitize,address$(COMMA)undefined)

test-tsan: sysdeps
	$(call sanitizer_job,tsan,thread)

COMMA := ,

test: test-cpp test-sanitize test-py

bench: install
	$(PY) scripts/bench_surface.py

clean:
	rm -rf build demo_out
