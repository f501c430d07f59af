# The set-up commands: `make demo` (the paper comparison, written to results/paper/, which git does not track)
# and `make test` (the test suite, with the optional Dask executor installed so that it is tested too; `make check`:
# the same without the slow tests).
# `make comparisons` regenerates every committed comparison in comparisons/ on purpose: `make paper`, `make robustness`,
# `make montecarlo`, `make arms` and `make obstacles` (their figures and plot data carry the floating-point round-off of
# the CPU they ran on). Each creates or reuses .venv.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo comparisons paper robustness montecarlo arms obstacles test check lint bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e ".[dev,dask]"
	touch $(STAMP)

demo: $(STAMP)
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(BIN)/redqp run comparisons/paper/comparison.yaml --out results/paper --jobs 2

comparisons: paper robustness montecarlo arms obstacles

paper: $(STAMP)
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(BIN)/redqp run comparisons/paper/comparison.yaml --out comparisons/paper --jobs 2

# the robustness study is about runs that degrade: judged by its 1 cm tolerance (a tenth of the circle's radius), the
# 10 runs of the tightest torque limits lose the path, so --allow-failures; every other scenario still tracks
robustness: $(STAMP)
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(BIN)/redqp run comparisons/robustness/comparison.yaml --out comparisons/robustness --jobs 2 --allow-failures

# 1008 runs (4 methods x 2 alpha x 2 model-error levels x 63 seeds), about 2 min on two cores; judged by 1 cm, 3 runs
# leave the path for a moment and 67 QP runs overshoot a joint limit, so --allow-failures
montecarlo: $(STAMP)
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(BIN)/redqp run comparisons/montecarlo/comparison.yaml --out comparisons/montecarlo --jobs 2 --allow-failures

arms: $(STAMP)
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(BIN)/redqp run comparisons/arms/comparison.yaml --out comparisons/arms --jobs 2

# the obstacle comparison's negative controls collide and its target behind a post loses tracking, on purpose
obstacles: $(STAMP)
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(BIN)/redqp run comparisons/obstacles/comparison.yaml --out comparisons/obstacles --jobs 2 --allow-failures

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
