# resnet-mc: every target creates .venv and installs the project itself on a fresh machine.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
JOBS   ?= $(shell nproc 2>/dev/null || echo 2)

.PHONY: help venv test test-lowest lint reproduce report bench clean

help:
	@echo "make venv       create .venv, install resnet-mc[test,dask], compile the kernels of the"
	@echo "                paper's studies and of studies/smoke.toml (mc warm)"
	@echo "make test       make venv, then run the test suite"
	@echo "make test-lowest  a fast part of the suite on the lowest versions pyproject.toml allows"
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

# One pytest process per core (pytest-xdist), each test file whole on one of them (its
# module fixtures run once; the kernels its studies share compile once, in that process),
# and the report tests that share a built study together on one (tests/conftest.py).
test: $(STAMP)
	$(BIN)/python -m pytest -q -n $(JOBS) --dist loadgroup tests

# pyproject.toml's lower bounds, held to: .venv-lowest gets exactly the lowest version of each
# direct dependency (.ci/lowest_constraints.py writes them as pins), on Python 3.11, and runs
# a fast part of the suite: mc run + mc report of smoke through the CLI, its Parquet read by
# pandas, pyarrow, polars, DuckDB and mc query, the kernels' bits, hypothesis' plant tests,
# the wheel, the dask backend, and a check that the pins are what is installed. Its own
# Numba cache: another Numba version's entries would replace .venv's.
LOWEST        := .venv-lowest
PYTHON_LOWEST ?= python3.11
LOWEST_TESTS  := tests/test_lower_bounds.py \
	tests/pipeline/report/test_report_cli.py::test_smoke_report_writes_every_file \
	tests/pipeline/report/test_report_cli.py::test_resimulated_best_run_has_the_stored_cost \
	tests/pipeline/test_query.py tests/kernels/test_paper_bits.py tests/kernels/test_plant.py \
	tests/test_packaging.py \
	tests/pipeline/test_backends.py::test_dask_gives_the_rows_of_local_processes

test-lowest:
	test -x $(LOWEST)/bin/python || $(PYTHON_LOWEST) -m venv $(LOWEST)
	$(LOWEST)/bin/python .ci/lowest_constraints.py > $(LOWEST)/constraints.txt
	$(LOWEST)/bin/python -m pip install --quiet -c $(LOWEST)/constraints.txt -e '.[test,dask]'
	NUMBA_CACHE_DIR=$(CURDIR)/$(LOWEST)/numba-cache RESNET_MC_LOWEST=$(LOWEST)/constraints.txt \
		$(LOWEST)/bin/python -m pytest -q -p no:cacheprovider $(LOWEST_TESTS)

# The paper's studies in full (10,000 seeds per architecture), the sigma_e sweep (sensitivity:
# 7 gains x 10 plant draws x 200 seeds), the robustness study (20 plant draws x 1,000 seeds),
# the ablation (the sensitivity grid with identity and frozen networks), the initial-weight
# scale study, the scenario examples (Lorenz, van der Pol: user plants) and issue 28's (the
# forced Duffing oscillator with its parameters drawn per plant; a harvested predator-prey
# model with a state-dependent input gain), then their reports (a sweep's: sensitivity.md),
# the comparison of paper-table1 with paper-emod (mc compare), Table I last. A second call reuses every stored run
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
	$(BIN)/mc run studies/duffing.toml --jobs $(JOBS)
	$(BIN)/mc run studies/harvested-predator-prey.toml --jobs $(JOBS)
	$(MAKE) --no-print-directory report

# The reports of the stored runs (results/<study>/report/) and the shipped comparison
# (results/compare/), ending with Table I.
report: $(STAMP)
	$(BIN)/mc report studies/harvested-predator-prey.toml
	$(BIN)/mc report studies/duffing.toml
	$(BIN)/mc report studies/van-der-pol.toml
	$(BIN)/mc report studies/lorenz.toml
	$(BIN)/mc report studies/init-scale.toml
	$(BIN)/mc report studies/ablation.toml
	$(BIN)/mc report studies/robustness.toml
	$(BIN)/mc report studies/paper-emod.toml
	$(BIN)/mc report studies/sensitivity.toml
	$(BIN)/mc compare studies/paper-table1.toml studies/paper-emod.toml
	$(BIN)/mc report studies/paper-table1.toml

# Kernel and pipeline benchmarks (a few minutes; not part of `make test`): prints the tables
# and writes benchmarks/results/latest.md and latest.json. BENCH_ARGS=--quick: a smoke pass;
# BENCH_ARGS="--baseline ../old" (a git worktree of an earlier commit): before / after.
# After bench.py: issue 28's controller variants (the paper's kernels before and after: give
# BASELINE=../old, the same worktree as --baseline) and issue 30's parts (1, 2 and 4 parts of
# one study beside one mc run --jobs 2, and the driver's time per batch), each also written
# to benchmarks/results/. BENCH_ARGS=--quick makes both a smoke pass too.
QUICK := $(findstring --quick,$(BENCH_ARGS))
bench: $(STAMP)
	$(BIN)/python benchmarks/bench.py $(BENCH_ARGS) $(if $(BASELINE),--baseline $(BASELINE))
	$(BIN)/python benchmarks/variants.py $(if $(BASELINE),--baseline $(BASELINE)) \
		$(if $(QUICK),--repeats 1) > benchmarks/results/variants.md
	cat benchmarks/results/variants.md
	$(BIN)/python benchmarks/parts.py $(if $(QUICK),--quick,--t-final 20 --batch-size 8) \
		> benchmarks/results/parts.md
	cat benchmarks/results/parts.md

lint: $(STAMP)
	$(BIN)/ruff check kernels pipeline tests benchmarks

clean:
	rm -rf $(VENV) $(LOWEST) build dist *.egg-info .pytest_cache
