# Every target that runs code first creates or refreshes .venv (idempotent: the stamp
# is rebuilt only when pyproject.toml changes).
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
QUICK ?=

.PHONY: venv test fuzz demo lint bench bench-env proofs mutation clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet "torch==2.13.0"
	$(BIN)/python -m pip install --quiet -e ".[rl,proofs,dev,sb3,highway,dask]"
	touch $(STAMP)

venv: $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy shield

test: $(STAMP) lint
	$(BIN)/python -m pytest -n 2 tests
	$(BIN)/python -m proofs

# Random exploration (not the gate): every property test with fresh random examples, ten
# times as many, then a closed-loop falsification campaign. Finds go to runs/fuzz/; a real
# counterexample becomes a file in tests/regressions/ (replayed by the gate).
FUZZ_SEED ?= $(shell date +%s)
FUZZ_BUDGET ?= 600
fuzz: $(STAMP)
	mkdir -p runs/fuzz
	SHIELD_HYPOTHESIS_PROFILE=fuzz $(BIN)/python -m pytest -n 2 tests
	$(BIN)/python -m shield fuzz --budget $(FUZZ_BUDGET) --seed $(FUZZ_SEED) --jobs 2 \
		--out runs/fuzz/finds-$(FUZZ_SEED).json

demo: $(STAMP)
	$(BIN)/python -m examples.demo $(if $(QUICK),--quick,)

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_shield.py

bench-env: $(STAMP)
	$(BIN)/python benchmarks/bench_env.py

proofs: $(STAMP)
	$(BIN)/python -m proofs

# Mutation testing of the trusted base (shield/ less shield/testing/, batch and tracker included)
# against the property, drift, batch and tracker tests (slow; not part of test). SAMPLE= bounds it.
mutation: $(STAMP)
	bash proofs/mutation/run.sh

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis .mypy_cache .ruff_cache
