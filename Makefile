# Two commands on a fresh machine: `make demo` and `make test`.
# Both create .venv when missing and (re)install the package only when pyproject.toml changes.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
# One BLAS/XLA thread pool per process: tests and demos on a 2-core machine.
export OMP_NUM_THREADS ?= 1
export OPENBLAS_NUM_THREADS ?= 1
export MKL_NUM_THREADS ?= 1
export MPLBACKEND ?= Agg

.PHONY: demo test lint bench install clean

install: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev,ipopt,sweeps,tracking,ray,slurm]'
	touch $(STAMP)

demo: $(STAMP)
	$(PY) experiments/navigate.py scenario=paper_corridor  # -> outputs/navigate/<run id>/ (a new one each time)

lint: $(STAMP)
	$(VENV)/bin/ruff check jaxwheel hydra_plugins experiments tests

# Two pytest workers (one per core); a test file stays on one worker, so its module-scoped
# fixtures (compiled controllers, exported artifacts) are built once. PYTEST_WORKERS=0 runs serially.
PYTEST_WORKERS ?= 2
test: $(STAMP) lint
	$(PY) -m pytest -n $(PYTEST_WORKERS) --dist loadfile --durations=25

bench: $(STAMP)
	$(PY) experiments/bench.py

clean:
	rm -rf outputs multirun .pytest_cache
