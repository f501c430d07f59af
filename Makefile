# The set-up commands: `make demo` (the paper comparison), `make robustness`, `make montecarlo` and `make arms` (the robustness,
# Monte Carlo and real-arm comparisons)
# and `make test` (the test suite, with the optional Dask executor installed so that it is tested too; `make check`:
# the same without the slow tests).
# Each creates or reuses .venv.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo robustness montecarlo arms test check lint bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e ".[dev,dask]"
	touch $(STAMP)

demo: $(STAMP)
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(BIN)/redqp run comparisons/paper/comparison.yaml --out comparisons/paper --jobs 2

# the robustness study is about runs that degrade: 173 of its 310 runs lose tracking (> 1 mm), on purpose
robustness: $(STAMP)
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(BIN)/redqp run comparisons/robustness/comparison.yaml --out comparisons/robustness --jobs 2 --allow-failures

# 1008 runs (4 methods x 2 alpha x 2 model-error levels x 63 seeds), about 2 min on two cores; most lose tracking (> 1 mm) on purpose
montecarlo: $(STAMP)
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(BIN)/redqp run comparisons/montecarlo/comparison.yaml --out comparisons/montecarlo --jobs 2 --allow-failures

arms: $(STAMP)
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(BIN)/redqp run comparisons/arms/comparison.yaml --out comparisons/arms --jobs 2

# the full suite (what CI runs)
test: $(STAMP)
	$(BIN)/python -m pytest

# the edit loop: the suite without the tests marked slow (closed loops of seconds, subprocesses, signals)
check: $(STAMP)
	$(BIN)/python -m pytest -m "not slow"

lint: $(STAMP)
	$(BIN)/ruff check src tests
	$(BIN)/ruff format --check src tests
	$(BIN)/mypy

bench: $(STAMP)
	$(BIN)/redqp bench --json comparisons/performance/bench.json --report comparisons/performance

clean:
	rm -rf $(VENV) build dist src/*.egg-info
