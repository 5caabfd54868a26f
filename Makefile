# Two commands on a fresh machine:  `make demo`  and  `make test`.
# Each creates the virtual environment it needs from requirements.lock.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
OUT    ?= out
NPROC  ?= $(shell nproc 2>/dev/null || echo 2)

.PHONY: demo reproduce test test-long bench venv clean browser console fuzz

$(STAMP): requirements.lock pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.lock
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/helideck simulate --out $(OUT)/simulate

console: $(STAMP)
	$(VENV)/bin/helideck console --simulate default

reproduce: $(STAMP)
	$(VENV)/bin/helideck reproduce --out $(OUT)/reproduce

# the console's browser tests drive Debian's chromium (issue 10): installed here when missing, with apt as
# root or through sudo (no other manual step); CHROMIUM=/path/to/chromium uses another build
CHROMIUM ?= $(shell command -v chromium 2>/dev/null || command -v chromium-browser 2>/dev/null)
browser:
	@if [ -z "$(CHROMIUM)" ]; then \
	  if [ "$$(id -u)" = 0 ]; then SUDO=; elif command -v sudo >/dev/null; then SUDO=sudo; else \
	    echo "error: chromium is missing and this user cannot install it (apt-get install chromium)"; exit 2; fi; \
	  echo "installing Debian's chromium for the browser tests ..."; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq --no-install-recommends chromium >/dev/null; \
	fi

# numba's cache filled first (tools/warm_numba.py, CPU-bound, while apt fetches the browser if it is
# missing), then the tests on every core, then the real-time ones alone (their clocks must not share the
# CPU with the rest)
test: $(STAMP)
	@$(PY) tools/warm_numba.py & warm=$$!; $(MAKE) --no-print-directory browser; b=$$?; wait $$warm; w=$$?; \
	  [ $$b = 0 ] && [ $$w = 0 ]
	$(PY) -m pytest -q -n $(NPROC) -m "not realtime and not long" --durations=15
	$(PY) -m pytest -q -m "realtime and not long" --durations=15

# the end-to-end jobs and the benchmarks' smoke runs at full size (the whole `helideck reproduce`, the
# benchmarks' quick modes, the 1e5-run atheris campaigns): not in `make test`, which must stay short
test-long: $(STAMP)
	$(PY) -m pytest -q -n $(NPROC) -m long --durations=15

bench: $(STAMP)
	$(PY) benchmarks/bench_kinematics.py
	$(PY) benchmarks/bench_closed_loop.py
	$(PY) benchmarks/bench_mujoco.py
	$(PY) benchmarks/bench_waves.py
	$(PY) benchmarks/bench_operability.py
	$(PY) benchmarks/bench_campaign.py
	$(PY) benchmarks/bench_optimise.py
	$(PY) benchmarks/bench_runtime_timing.py

# every atheris target (tests/fuzz_targets.py) for 1e6 runs or 10 minutes on its corpus in tests/fuzz_corpus/,
# the corpus kept (minimised), executions/s reported (docs/fuzzing.md); FUZZ_ARGS="--max-time 20" for a short run
fuzz: $(STAMP)
	$(PY) tools/fuzz_all.py --runs 1000000 --max-time 600 $(FUZZ_ARGS)

clean:
	rm -rf $(VENV) $(OUT) build src/*.egg-info
