"""``mc run`` without ``--jobs``: how many worker processes it starts (none for a small study).

The choice is :func:`planning.default_jobs` of the study's estimated work
(:func:`planning.estimated_work_s`); these tests check the rule and its inputs, not timings
(``make bench``'s jobs table times it), and that the smoke study, chosen to run in ``mc
run``'s own process, gives the rows of two worker processes, bit for bit.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import joblib
import pandas as pd
import pytest

from resnet_mc.pipeline import local_pool, planning
from resnet_mc.pipeline.study import load_study

from .conftest import loaded_by_mc, rows, run_mc

ROOT = Path(__file__).resolve().parents[2]
SMOKE = ROOT / "studies" / "smoke.toml"
TABLE1 = ROOT / "studies" / "paper-table1.toml"


def _work(study, seeds=None, architectures=None):
    seeds = study.monte_carlo.seed_range() if seeds is None else seeds
    names = architectures or [a.name for a in study.architectures]
    return planning.estimated_work_s(study, seeds=seeds, architectures=names)


def test_the_rule_runs_small_work_in_process_and_large_work_on_every_core():
    below = planning.SERIAL_WORK_S * 0.99
    assert planning.default_jobs(0.0, 2) == 1
    assert planning.default_jobs(below, 2) == 1
    assert planning.default_jobs(planning.SERIAL_WORK_S, 2) == 2
    assert planning.default_jobs(1e4, 16) == 16
    assert planning.default_jobs(1e4, 1) == 1


def test_the_estimate_is_the_documented_step_cost():
    """One ResNet of the paper (P = 2,000, n = 10): 10,000 steps of 0.1 µs plus
    6·2,000 + 12·100 + 300 = 13,500 flop at 0.1 ns, i.e. 14.5 ms per 10 s run; ``none`` has
    no weights."""
    study = load_study(TABLE1)
    one = range(0, 1)
    steps = study.simulation.n_steps
    resnet = _work(study, one, ["resnet"])
    assert resnet == pytest.approx(steps * (1e-7 + 13_500 * 1e-10))
    assert _work(study, one, ["none"]) == pytest.approx(steps * (1e-7 + 1_500 * 1e-10))
    # Linear in the seeds and in the architectures.
    assert _work(study, range(0, 10), ["resnet"]) == pytest.approx(10 * resnet)
    both = _work(study, one, ["resnet", "none"])
    assert both == pytest.approx(resnet + _work(study, one, ["none"]))
    # Twice the horizon, twice the work.
    longer = replace(study, simulation=replace(study.simulation,
                                               t_final=2 * study.simulation.t_final))
    assert _work(longer, one, ["resnet"]) == pytest.approx(2 * resnet)


def test_smoke_is_run_in_process_and_table1_on_every_core():
    assert _work(load_study(SMOKE)) < planning.SERIAL_WORK_S
    assert local_pool.worker_count(None, _work(load_study(SMOKE))) == 1
    table1 = _work(load_study(TABLE1))
    assert table1 > planning.SERIAL_WORK_S
    assert local_pool.worker_count(None, table1) == joblib.cpu_count()
    # An explicit --jobs is what it says, whatever the work; no estimate: every core.
    assert local_pool.worker_count(2, 0.0) == 2
    assert local_pool.worker_count(None, None) == joblib.cpu_count()


def test_a_small_study_without_jobs_runs_in_mc_and_gives_the_rows_of_two_workers(tmp_path):
    alone = run_mc("run", SMOKE, "--results", tmp_path / "default")
    assert alone.returncode == 0, alone.stderr
    first = alone.stderr.splitlines()[0]
    assert first.startswith("smoke: this process (about 0.0"), alone.stderr
    assert first.endswith(" s of work on one core: too little for worker processes to pay off; "
                          "--jobs N starts N)"), first
    assert "worker processes (loky)" not in alone.stderr
    two = run_mc("run", SMOKE, "--jobs", "2", "--results", tmp_path / "two", "--quiet")
    assert two.returncode == 0, two.stderr
    pd.testing.assert_frame_equal(rows(tmp_path / "default", "smoke"),
                                  rows(tmp_path / "two", "smoke"), check_exact=True)


def test_batches_run_in_process_load_no_joblib(tmp_path):
    """In its own process ``mc run`` runs the batches as joblib would with one job, without
    loading joblib and loky (≈ 50 ms of the first batch); with workers it loads them."""
    assert loaded_by_mc(["joblib"], "run", SMOKE, "--results", tmp_path / "alone",
                        "--quiet") == (0, [])
    assert loaded_by_mc(["joblib"], "run", SMOKE, "--results", tmp_path / "two", "--jobs", "2",
                        "--quiet") == (0, ["joblib"])
