# symctl: `make demo` (install + main job), `make test` (default suite).
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test test-all install lint bench bench-quick batch clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev,plot]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/symctl compare problems/paper_case1.yaml

test: $(STAMP)
	$(BIN)/python -m pytest -q

# everything, the large cases behind the `slow` marker included
test-all: $(STAMP)
	$(BIN)/python -m pytest -q -m ''

# the fast bundled problems against their `expect:` blocks (also run by `make test`)
FAST_PROBLEMS := problems/paper_case1.yaml problems/paper_case1_matrix_order.yaml problems/paper_case2.yaml problems/chain3.yaml
batch: $(STAMP)
	$(BIN)/symctl batch $(FAST_PROBLEMS) --junit batch.xml

lint: $(STAMP)
	$(BIN)/ruff check symctl tests scripts
	$(BIN)/mypy symctl
	$(BIN)/lint-imports

bench: $(STAMP)
	$(BIN)/python scripts/bench.py

bench-quick: $(STAMP)
	$(BIN)/python scripts/bench.py --quick

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache bench batch.xml
