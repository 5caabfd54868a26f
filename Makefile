# Two commands on a fresh machine:  `make demo`  and  `make test`.
# Each creates the virtual environment it needs from requirements.lock.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
OUT    ?= out
NPROC  ?= $(shell nproc 2>/dev/null || echo 2)

.PHONY: demo reproduce test bench venv clean

$(STAMP): requirements.lock pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.lock
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/helideck simulate --out $(OUT)/simulate

reproduce: $(STAMP)
	$(VENV)/bin/helideck reproduce --out $(OUT)/reproduce

# the tests on every core, then the real-time ones alone (their clocks must not share the CPU with the rest)
test: $(STAMP)
	$(PY) -m pytest -q -n $(NPROC) -m "not realtime"
	$(PY) -m pytest -q -m realtime

bench: $(STAMP)
	$(PY) benchmarks/bench_kinematics.py
	$(PY) benchmarks/bench_closed_loop.py
	$(PY) benchmarks/bench_mujoco.py
	$(PY) benchmarks/bench_waves.py
	$(PY) benchmarks/bench_operability.py
	$(PY) benchmarks/bench_campaign.py
	$(PY) benchmarks/bench_optimise.py
	$(PY) benchmarks/bench_runtime_timing.py

clean:
	rm -rf $(VENV) $(OUT) build src/*.egg-info
