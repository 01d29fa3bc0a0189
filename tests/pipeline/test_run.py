"""``mc run`` and ``mc status`` end to end: the real CLI in a subprocess, the real Parquet."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import duckdb
import pandas as pd
import pytest

from .conftest import SLOW_STUDY, rows, run_mc, start_mc


def _snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    """Every file below ``folder`` with its size and mtime (to prove nothing changed)."""
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(folder.rglob("*")) if p.is_file() and p.name != ".lock"}


def test_jobs_1_and_2_give_identical_rows(tiny, tmp_path):
    one = run_mc("run", tiny, "--jobs", "1", "--results", tmp_path / "one", "--quiet")
    two = run_mc("run", tiny, "--jobs", "2", "--results", tmp_path / "two")
    assert one.returncode == 0, one.stderr
    assert two.returncode == 0, two.stderr
    assert "tiny: 18 runs" in one.stdout and "results in" in one.stdout
    a, b = rows(tmp_path / "one", "tiny"), rows(tmp_path / "two", "tiny")
    assert len(a) == 3 * 6 and not a.duplicated(["architecture", "seed"]).any()
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    assert set(a["status"]) <= {"ok", "diverged"} and (a["steps"] <= 300).all()
    assert (a["study"] == "tiny").all() and (a["plant_seed"] == 3).all()


@pytest.mark.parametrize("batch_size", ["1", "7"])
def test_batch_sizes_give_identical_rows(tiny, tmp_path, batch_size):
    """Lanes, refills and batch boundaries never change a run: bit for bit."""
    default = run_mc("run", tiny, "--results", tmp_path / "default", "--quiet")
    sized = run_mc("run", tiny, "--results", tmp_path / "sized", "--batch-size", batch_size,
                   "--quiet", "--no-compact")
    assert default.returncode == 0 and sized.returncode == 0, sized.stderr
    files = list((tmp_path / "sized").rglob("*.parquet"))
    assert len(files) == 3 * -(-6 // int(batch_size))  # the batch size was used
    pd.testing.assert_frame_equal(rows(tmp_path / "sized", "tiny"),
                                  rows(tmp_path / "default", "tiny"), check_exact=True)


def test_readers_and_resume_of_a_finished_study(tiny, tmp_path):
    results = tmp_path / "results"
    assert run_mc("run", tiny, "--results", results, "--quiet").returncode == 0
    frame = pd.read_parquet(results / "tiny" / "runs")
    assert len(frame) == 18
    glob = f"{results}/tiny/runs/**/*.parquet"
    best = duckdb.connect().execute(
        "SELECT architecture, min(cost) FROM "
        f"read_parquet('{glob}', hive_partitioning=true) GROUP BY ALL ORDER BY 1").fetchall()
    expected = frame.groupby("architecture", observed=True)["cost"].min()
    assert best == sorted((str(k), v) for k, v in expected.items())

    before = _snapshot(results)
    again = run_mc("run", tiny, "--results", results, "--quiet")
    assert again.returncode == 0 and "0 runs" in again.stdout and "18 of 18" in again.stdout
    assert _snapshot(results) == before


def test_subsets_then_the_rest(tiny, tmp_path):
    results = tmp_path / "results"
    part = run_mc("run", tiny, "--results", results, "--seeds", "2:4", "--arch", "resnet",
                  "--quiet")
    assert part.returncode == 0, part.stderr
    assert sorted(rows(results, "tiny")["seed"]) == [2, 3]
    status = run_mc("status", tiny, "--results", results)
    assert status.returncode == 0
    assert "resnet" in status.stdout and "│    2 │        " in status.stdout
    rest = run_mc("run", tiny, "--results", results, "--quiet", "--batch-size", "4")
    assert rest.returncode == 0 and "16 runs" in rest.stdout
    full = rows(results, "tiny")
    assert len(full) == 18 and not full.duplicated(["architecture", "seed"]).any()


def test_changed_study_is_refused_and_results_untouched(tiny, tmp_path):
    results = tmp_path / "results"
    assert run_mc("run", tiny, "--results", results, "--quiet").returncode == 0
    before = _snapshot(results)
    tiny.write_text(tiny.read_text().replace("sigma_e = 2.0", "sigma_e = 4.0"))
    refused = run_mc("run", tiny, "--results", results)
    assert refused.returncode == 2
    message = " ".join(refused.stderr.split())
    assert "architecture resnet.controller.sigma_e: 2.0 -> 4.0" in message
    assert "--force-new" in message and "Traceback" not in refused.stderr
    assert _snapshot(results) == before
    assert run_mc("status", tiny, "--results", results).returncode == 2

    fresh = run_mc("run", tiny, "--results", results, "--force-new", "--quiet")
    assert fresh.returncode == 0 and "moved the old runs aside" in fresh.stdout
    assert len(rows(results, "tiny")) == 18
    [old] = (results / "tiny" / "superseded").iterdir()
    assert len(list(old.rglob("*.parquet"))) == sum(k.endswith(".parquet") for k in before)


@pytest.fixture(scope="module")
def slow_reference(tmp_path_factory):
    """The slow study run without interruption."""
    folder = tmp_path_factory.mktemp("slow")
    study = folder / "slow.toml"
    study.write_text(SLOW_STUDY)
    results = folder / "results"
    done = run_mc("run", study, "--results", results, "--jobs", "2", "--quiet")
    assert done.returncode == 0, done.stderr
    return study, rows(results, "slow")


def _batch_files(results: Path) -> list[Path]:
    return [p for p in results.rglob("*.parquet")]


@pytest.mark.parametrize("how", [signal.SIGINT, signal.SIGKILL], ids=["SIGINT", "SIGKILL"])
def test_interrupted_run_resumes_to_the_same_rows(slow_reference, tmp_path, how):
    study, reference = slow_reference
    results = tmp_path / "results"
    process = start_mc("run", study, "--results", results, "--jobs", "2", "--batch-size", "2",
                       "--quiet")
    deadline = time.monotonic() + 60
    while len(_batch_files(results)) < 2:
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "no batch written within 60 s"
        time.sleep(0.005)
    process.send_signal(how)
    stdout, stderr = process.communicate(timeout=30)
    if how == signal.SIGINT:
        assert process.returncode == 130, stderr
        assert "interrupted" in stderr and "Traceback" not in stderr
    else:
        assert process.returncode == -signal.SIGKILL
    partial = rows(results, "slow")
    assert 0 < len(partial) < len(reference), "the run was not interrupted mid-way"
    assert not partial.duplicated(["architecture", "seed"]).any()

    resumed = run_mc("run", study, "--results", results, "--jobs", "2", "--quiet")
    assert resumed.returncode == 0, resumed.stderr
    assert f"{len(partial)} of {len(reference)} were already stored" in resumed.stdout
    final = rows(results, "slow")
    assert not list(results.rglob(".*.tmp"))
    pd.testing.assert_frame_equal(final, reference, check_exact=True)
