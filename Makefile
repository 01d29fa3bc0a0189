# resnet-mc: every target creates .venv and installs the project itself on a fresh machine.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
JOBS   ?= $(shell nproc 2>/dev/null || echo 2)

.PHONY: help venv test lint reproduce report bench clean

help:
	@echo "make venv       create .venv, install resnet-mc[test,dask], compile the kernels of the"
	@echo "                paper's studies and of studies/smoke.toml (mc warm)"
	@echo "make test       make venv, then run the test suite"
	@echo "make reproduce  run the paper's studies in full and write their reports"
	@echo "make report     re-write the reports of the stored runs (Table I last)"
	@echo "make bench      kernel and pipeline benchmarks (prints a table)"
	@echo "make lint       ruff"

# After the install, mc warm compiles the kernels of the paper's studies and of the README's
# first look (studies/smoke.toml) into Numba's cache (see docs/speed.md for what it costs), so
# that the first mc run, report or trace of those studies loads them.
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,dask]'
	$(BIN)/mc warm --jobs $(JOBS)
	touch $(STAMP)

venv: $(STAMP)

test: $(STAMP)
	$(BIN)/python -m pytest -q tests

# The paper's studies in full (10,000 seeds per architecture), the sigma_e sweep (sensitivity:
# 7 gains x 10 plant draws x 200 seeds), the robustness study (20 plant draws x 1,000 seeds),
# the ablation (the sensitivity grid with identity and frozen networks), the initial-weight
# scale study and the two scenario examples (Lorenz, van der Pol: user plants), then their
# reports (a sweep's: sensitivity.md), Table I last. A second call reuses every stored run
# (mc run only runs what is missing) and only re-reports.
reproduce: $(STAMP)
	$(BIN)/mc run studies/paper-table1.toml --jobs $(JOBS)
	$(BIN)/mc run studies/sensitivity.toml --jobs $(JOBS)
	$(BIN)/mc run studies/paper-emod.toml --jobs $(JOBS)
	$(BIN)/mc run studies/robustness.toml --jobs $(JOBS)
	$(BIN)/mc run studies/ablation.toml --jobs $(JOBS)
	$(BIN)/mc run studies/init-scale.toml --jobs $(JOBS)
	$(BIN)/mc run studies/lorenz.toml --jobs $(JOBS)
	$(BIN)/mc run studies/van-der-pol.toml --jobs $(JOBS)
	$(MAKE) --no-print-directory report

# The reports of the stored runs (results/<study>/report/), ending with Table I.
report: $(STAMP)
	$(BIN)/mc report studies/van-der-pol.toml
	$(BIN)/mc report studies/lorenz.toml
	$(BIN)/mc report studies/init-scale.toml
	$(BIN)/mc report studies/ablation.toml
	$(BIN)/mc report studies/robustness.toml
	$(BIN)/mc report studies/paper-emod.toml
	$(BIN)/mc report studies/sensitivity.toml
	$(BIN)/mc report studies/paper-table1.toml

# Kernel and pipeline benchmarks (a few minutes; not part of `make test`): prints the tables
# and writes benchmarks/results/latest.md and latest.json. BENCH_ARGS=--quick: a smoke pass;
# BENCH_ARGS="--baseline ../old" (a git worktree of an earlier commit): before / after.
bench: $(STAMP)
	$(BIN)/python benchmarks/bench.py $(BENCH_ARGS)

lint: $(STAMP)
	$(BIN)/ruff check kernels pipeline tests benchmarks

clean:
	rm -rf $(VENV) build dist *.egg-info .pytest_cache
