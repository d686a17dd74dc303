# symctl: `make demo` (install + main job), `make test` (default suite).
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test test-all install lint bench bench-quick bench-distributed bench-decompose proto-blocks batch clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev,plot,distributed]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/symctl compare problems/paper_case1.yaml

# pytest caches each test module with its asserts rewritten as a .pyc; where the environment
# sets PYTHONDONTWRITEBYTECODE it rewrites all of them again in every worker on every run
# (measured: collection 23 s instead of 4 s at load 5), so the test targets unset it
PYTEST := env -u PYTHONDONTWRITEBYTECODE $(BIN)/python -m pytest

# the default suite on every core (pytest-xdist; `pytest -q` alone runs it in one process)
test: $(STAMP)
	$(PYTEST) -q -n auto --dist worksteal

# everything, the large cases behind the `slow` marker included
test-all: $(STAMP)
	SYMCTL_THOROUGH=1 $(PYTEST) -q -n auto --dist worksteal -m ''

# the fast bundled problems against their `expect:` blocks (also run by `make test`)
FAST_PROBLEMS := problems/paper_case1.yaml problems/paper_case1_matrix_order.yaml problems/paper_case2.yaml \
                 problems/chain3.yaml problems/toy_reach_avoid.yaml problems/paper_case1_reach.yaml
batch: $(STAMP)
	$(BIN)/symctl batch $(FAST_PROBLEMS) --junit batch.xml

lint: $(STAMP)
	$(BIN)/ruff check symctl tests scripts
	$(BIN)/mypy symctl
	$(BIN)/lint-imports

# the SCOTS comparison (SCOTS beside it where SCOTS_DIR names SCOTS's example binaries),
# then the paper's Table 3 rows
bench: $(STAMP)
	$(BIN)/python scripts/bench.py --paper

bench-quick: $(STAMP)
	$(BIN)/python scripts/bench.py --quick

# in-process vs a dask LocalCluster of 2 workers on 127.0.0.1 (docs/distributed.md)
bench-distributed: $(STAMP)
	$(BIN)/python scripts/bench_distributed.py

# PROTOTYPE: the centralized fixed point as rounds of block tasks (docs/distributed.md)
proto-blocks: $(STAMP)
	$(BIN)/python scripts/proto_block_sweep.py --halo-at 40,80

# `symctl decompose`: the candidate table of a 1000-state family, --run on case 1
bench-decompose: $(STAMP)
	$(BIN)/python scripts/bench_decompose.py

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache bench batch.xml
