# mssearch: `make test` installs everything into .venv and runs the tests; `make eval` runs the main job.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install test test-all eval bench lint clean

$(STAMP): pyproject.toml
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "make: $(PYTHON) not found; mssearch needs Python 3.11 (make PYTHON=/path/to/python3.11)"; exit 2; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	# torch first and pinned: the CPU build of 2.13.0; an unpinned torch would pull a multi-GB CUDA build.
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e ".[dev]"
	touch $(STAMP)

install: $(STAMP)

test: $(STAMP)
	$(BIN)/pytest -q

# Fast tests plus the slow end-to-end runs (what CI runs).
test-all: $(STAMP)
	$(BIN)/pytest -q -m "slow or not slow"

eval: $(STAMP)
	$(BIN)/mssearch eval --setup 4 --heap 20

bench: $(STAMP)
	$(BIN)/mssearch bench sim
	$(BIN)/mssearch bench policies
	$(BIN)/mssearch bench push
	$(BIN)/mssearch bench asp
	$(BIN)/mssearch bench selection heap=20
	$(BIN)/mssearch bench sweep
	$(BIN)/mssearch bench profile

lint: $(STAMP)
	$(BIN)/pip install --quiet ruff
	$(BIN)/ruff check mssearch tests
	$(BIN)/ruff format --check mssearch tests

clean:
	rm -rf $(VENV) build *.egg-info
