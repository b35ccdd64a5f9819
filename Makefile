# quadgen: symbolic/ -> generated/ -> c_src/ extension -> quadgen/ runtime.
# `make demo` runs the main job, `make test` everything a fresh clone needs; both set up .venv.

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
PIP    := $(PY) -m pip
STAMP  := $(VENV)/.setup-stamp
BUILT  := $(VENV)/.build-stamp
OUT    ?= runs

.PHONY: setup generate check-generated build check-wheel test bench demo clean

$(STAMP): requirements-dev.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q -r requirements-dev.txt
	touch $@

setup: $(STAMP)

generate: $(STAMP)
	$(PY) -m symbolic.generate

check-generated: $(STAMP)
	$(PY) -m symbolic.generate --check

$(BUILT): $(STAMP) setup.py pyproject.toml $(wildcard c_src/*.c c_src/*.h generated/*)
	$(PIP) install -q --no-build-isolation -e .
	touch $@

build: $(BUILT)

# Build a wheel in an isolated environment (setuptools + numpy only: no CasADi), install it
# into a throw-away venv without CasADi and evaluate a kernel there.
check-wheel: $(STAMP)
	bash tools/check_wheel.sh $(PY)

test: build check-generated check-wheel
	$(PY) -m pytest -q tests

bench: build
	$(PY) benchmarks/bench_kernels.py
	$(PY) benchmarks/bench_controller.py
	$(PY) benchmarks/bench_sim.py
	$(PY) benchmarks/bench_campaign.py

# The paper's two experiments (§6.1 static field, §6.2 shooting field) with figures and animation.
demo: build
	$(VENV)/bin/quadgen simulate static --out $(OUT)/static
	$(VENV)/bin/quadgen simulate dynamic --out $(OUT)/dynamic

clean:
	rm -rf build dist *.egg-info quadgen/*.so $(VENV)
