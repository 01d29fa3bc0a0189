"""``mc compact`` and ``mc query`` through the real CLI (the storage and query modules have
their own tests: test_compaction.py, test_query.py)."""

from __future__ import annotations

import csv
import shutil

import pandas as pd
import pytest

from resnet_mc.pipeline import storage
from resnet_mc.pipeline.storage import ResultsDir

from .conftest import TINY_STUDY, rows, run_mc

BEST_J = ("SELECT DISTINCT ON (architecture) architecture, seed, cost AS best_J FROM runs "
          "WHERE status = 'ok' ORDER BY architecture, cost, seed")


@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    """The tiny study run in batches of 2 seeds (9 files), and its rows."""
    folder = tmp_path_factory.mktemp("compact-query")
    study = folder / "tiny.toml"
    study.write_text(TINY_STUDY)
    done = run_mc("run", study, "--results", folder / "results", "--quiet", "--batch-size", "2",
                  "--jobs", "1", "--no-compact")
    assert done.returncode == 0, done.stderr
    return study, folder / "results", rows(folder / "results", "tiny")


def test_compact_rewrites_the_files_and_keeps_the_rows(stored, tmp_path):
    study, source, before = stored
    results = tmp_path / "results"
    shutil.copytree(source, results)
    done = run_mc("compact", study, "--results", results)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == (f"tiny: compacted 9 batch files (18 rows) into 3; results "
                                   f"in {results / 'tiny' / 'runs'}")
    assert len(list(results.rglob("*.parquet"))) == 3
    pd.testing.assert_frame_equal(rows(results, "tiny"), before, check_exact=True)
    again = run_mc("compact", study, "--results", results)
    assert again.returncode == 0 and "tiny: nothing to compact" in again.stdout


def _files(results) -> dict[str, int]:
    """Parquet files per architecture folder."""
    runs = results / "tiny" / "runs"
    return {d.name.removeprefix("architecture="): len(list(d.glob("*.parquet")))
            for d in sorted(runs.iterdir())}


def test_a_run_that_completes_the_study_compacts_it(stored, tmp_path):
    """mc run's last act, once every run is stored: the batch files become few, the rows
    stay exactly the rows of the batch files (the fixture's, run with --no-compact)."""
    study, _, before = stored
    results = tmp_path / "results"
    done = run_mc("run", study, "--results", results, "--quiet", "--batch-size", "2",
                  "--jobs", "1")
    assert done.returncode == 0, done.stderr
    lines = done.stdout.strip().splitlines()
    assert lines[0] == "tiny: compacted 9 batch files (18 rows) into 3"
    assert lines[-1].startswith("tiny: 18 runs")
    assert _files(results) == {"none": 1, "resnet": 1, "shallow-4": 1}
    pd.testing.assert_frame_equal(rows(results, "tiny"), before, check_exact=True)
    again = run_mc("run", study, "--results", results, "--quiet")
    assert again.returncode == 0 and "tiny: compacted" not in again.stdout
    assert "18 of 18 were already stored" in again.stdout


def test_parts_are_compacted_once_an_architecture_is_complete(stored, tmp_path):
    """--seeds and --arch parts: nothing is compacted until an architecture has all its
    runs; then its folder, and only its, is compacted; the last part compacts the rest."""
    study, _, before = stored
    results = tmp_path / "results"
    run = ("run", study, "--results", results, "--quiet", "--batch-size", "2", "--jobs", "1")
    first = run_mc(*run, "--seeds", "0:4")
    assert first.returncode == 0 and "tiny: compacted" not in first.stdout, first.stderr
    assert _files(results) == {"none": 2, "resnet": 2, "shallow-4": 2}
    resnet = run_mc(*run, "--seeds", "4:6", "--arch", "resnet")
    assert resnet.returncode == 0, resnet.stderr
    assert "tiny: compacted 3 batch files (6 rows) into 1" in resnet.stdout
    assert _files(results) == {"none": 2, "resnet": 1, "shallow-4": 2}
    rest = run_mc(*run)
    assert rest.returncode == 0, rest.stderr
    assert "tiny: compacted 6 batch files (12 rows) into 2" in rest.stdout
    assert _files(results) == {"none": 1, "resnet": 1, "shallow-4": 1}
    pd.testing.assert_frame_equal(rows(results, "tiny"), before, check_exact=True)


def test_no_compact_keeps_the_batch_files(stored, tmp_path):
    study, _, before = stored
    results = tmp_path / "results"
    done = run_mc("run", study, "--results", results, "--quiet", "--batch-size", "2",
                  "--no-compact")
    assert done.returncode == 0 and "tiny: compacted" not in done.stdout, done.stderr
    assert sum(_files(results).values()) == 9
    pd.testing.assert_frame_equal(rows(results, "tiny"), before, check_exact=True)


def test_compact_of_a_study_never_run_writes_nothing(stored, tmp_path):
    study, _, _ = stored
    done = run_mc("compact", study, "--results", tmp_path / "results")
    assert done.returncode == 0, done.stderr
    assert "nothing to compact" in done.stdout
    assert not (tmp_path / "results").exists()


def test_compact_waits_for_no_writer(stored, tmp_path):
    study, source, _ = stored
    results = tmp_path / "results"
    shutil.copytree(source, results)
    with storage.lock(ResultsDir.of(results, "tiny")):
        refused = run_mc("compact", study, "--results", results)
    assert refused.returncode == 2
    assert refused.stderr.startswith("error: another mc run (pid ")
    assert len(list(results.rglob("*.parquet"))) == 9


def test_query_prints_a_table_and_writes_csv(stored, tmp_path):
    study, results, before = stored
    printed = run_mc("query", study, BEST_J, "--results", results)
    assert printed.returncode == 0, printed.stderr
    ok = before[before["status"] == "ok"].sort_values(["cost", "seed"])
    best = ok.groupby("architecture").head(1)
    for _, row in best.iterrows():
        assert any(line.split()[0] == row["architecture"] and str(row["cost"]) in line
                   for line in printed.stdout.splitlines()), printed.stdout
    output = tmp_path / "best.csv"
    written = run_mc("query", study, BEST_J, "--results", results, "-o", output)
    assert written.returncode == 0, written.stderr
    assert written.stdout.strip() == f"{len(best)} rows x 3 columns -> {output}"
    with open(output) as handle:
        got = {r["architecture"]: float(r["best_J"]) for r in csv.DictReader(handle)}
    assert got == dict(zip(best["architecture"], best["cost"], strict=True))


@pytest.mark.parametrize(("sql", "message"), [
    ("SELEC 1", "error: Parser Error: syntax error at or near"),
    ("SELECT nope FROM runs", "error: Binder Error: Referenced column"),
])
def test_a_bad_query_is_one_line_exit_2(stored, sql, message):
    study, results, _ = stored
    done = run_mc("query", study, sql, "--results", results)
    assert done.returncode == 2
    assert done.stderr.startswith(message) and len(done.stderr.strip().splitlines()) == 1, \
        done.stderr
