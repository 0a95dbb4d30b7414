# Set-up lives here: `make demo` and `make test` each create .venv and install rfdan
# with the exact pins of constraints.txt before they run.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install demo train test test-all check bench clean

$(STAMP): setup.cfg pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[dev,plot]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/rfdan demo --out results/demo

train: $(STAMP)
	$(BIN)/rfdan train --spec specs/A.yaml

# One test worker per core (pytest-xdist); a worker that finishes early takes queued tests.
TEST_WORKERS ?= auto
test: $(STAMP)
	$(BIN)/python -m pytest -n $(TEST_WORKERS) --dist worksteal

test-all: check $(STAMP)
	$(BIN)/python -m pytest -m '' -n $(TEST_WORKERS) --dist worksteal

# The type checker and the linter, on the package (settings in pyproject.toml).
check: $(STAMP)
	$(BIN)/python -m ruff check rfdan docs/make_results.py docs/make_leaderboard.py
	$(BIN)/python -m mypy

bench: $(STAMP)
	$(BIN)/python benchmarks/sim_throughput.py
	$(BIN)/python benchmarks/controller_throughput.py
	$(BIN)/python benchmarks/train_throughput.py
	$(BIN)/python benchmarks/gym_vector.py
	$(BIN)/python benchmarks/train_breakdown.py
	$(BIN)/python benchmarks/learning_curve.py

clean:
	rm -rf $(VENV) build *.egg-info
