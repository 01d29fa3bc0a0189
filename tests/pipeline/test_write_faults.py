"""Faults while ``mc run`` writes: a disk that fills up during the run, a read-only folder.

The faults are injected into the real ``mc run`` process by ``faulty_mc.py`` (a patched
writer, not a change to the product): a full disk is the ``OSError(ENOSPC)`` the k-th batch
file raises half-way through; a read-only folder refuses every file and folder created
under it (``EROFS``), or, for a user other than root, is a folder without write permission.
Each ends in one line naming what happened (exit 1 during the run, 2 when refused at start),
keeps every batch written before, leaves no partial file, and the same command completes the
study afterwards, to the rows of an uninterrupted run.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from .conftest import TINY_STUDY, rows, run_mc

FAULTY_MC = Path(__file__).with_name("faulty_mc.py")
TOTAL = 18  # the tiny study: 3 architectures x 6 seeds, 9 batches of 2
RUN = ("--jobs", "1", "--batch-size", "2", "--quiet")


def faulty_mc(fault: str, *args: str | Path, root: Path | None = None
              ) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "COLUMNS": "200", "MC_FAULT": fault}
    if root is not None:
        env["MC_FAULT_ROOT"] = str(root)
    return subprocess.run([sys.executable, str(FAULTY_MC), *map(str, args)],
                          capture_output=True, text=True, timeout=120, env=env)


def stored(results: Path) -> pd.DataFrame:
    """Stored rows without their provenance (version, time of writing)."""
    return rows(results, "tiny").drop(columns=["version"])


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The tiny study, run without a fault."""
    folder = tmp_path_factory.mktemp("write-faults")
    study = folder / "tiny.toml"
    study.write_text(TINY_STUDY)
    done = run_mc("run", study, "--results", folder / "results", *RUN)
    assert done.returncode == 0, done.stderr
    return study, stored(folder / "results")


@pytest.mark.parametrize("k", [1, 4])
def test_a_full_disk_stops_the_run_keeps_the_batches_and_the_rerun_completes(reference,
                                                                            tmp_path, k):
    study, expected = reference
    results = tmp_path / "results"
    full = faulty_mc(f"enospc@write#{k}", "run", study, "--results", results, *RUN)
    assert full.returncode == 1, full.stderr
    lines = full.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: cannot write a batch file: No space "
                                                   "left on device"), full.stderr
    assert "Every batch written before is kept" in lines[0]
    assert "run the same command again" in lines[0]
    assert len(list(results.rglob("*.parquet"))) == k - 1
    assert not list(results.rglob("*.tmp")), "a partial file was left"
    partial = stored(results) if k > 1 else expected.iloc[:0]
    assert len(partial) == 2 * (k - 1)

    again = run_mc("run", study, "--results", results, *RUN)
    assert again.returncode == 0, again.stderr
    assert f"{2 * (k - 1)} of {TOTAL} were already stored" in again.stdout
    pd.testing.assert_frame_equal(stored(results), expected, check_exact=True)


@pytest.mark.parametrize("before", [0, 2], ids=["empty", "partly-run"])
def test_a_read_only_folder_is_refused_at_start_unchanged(reference, tmp_path, before):
    study, expected = reference
    results = tmp_path / "results"
    if before:
        done = run_mc("run", study, "--results", results, "--seeds", f"0:{before}", *RUN)
        assert done.returncode == 0, done.stderr
    was = snapshot(tmp_path)
    refused = faulty_mc("erofs@start", "run", study, "--results", results, *RUN, root=results)
    assert refused.returncode == 2, refused.stderr
    lines = refused.stderr.strip().splitlines()
    assert len(lines) == 1, refused.stderr
    assert lines[0].startswith(f"error: cannot write to {results / 'tiny'} (Read-only file "
                               "system"), lines[0]
    assert lines[0].endswith("); nothing was run. Make the folder writable (or make room on "
                             "its disk), or use another --results folder"), lines[0]
    assert snapshot(tmp_path) == was

    again = run_mc("run", study, "--results", results, *RUN)
    assert again.returncode == 0, again.stderr
    pd.testing.assert_frame_equal(stored(results), expected, check_exact=True)


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes through permission bits")
def test_a_folder_without_write_permission_is_refused_at_start(reference, tmp_path):
    study, expected = reference
    results = tmp_path / "results"
    done = run_mc("run", study, "--results", results, "--seeds", "0:2", *RUN)
    assert done.returncode == 0, done.stderr
    folders = [p for p in (results / "tiny").rglob("*") if p.is_dir()] + [results / "tiny"]
    for folder in folders:
        folder.chmod(0o555)
    try:
        was = snapshot(tmp_path)
        refused = run_mc("run", study, "--results", results, *RUN)
        assert refused.returncode == 2, refused.stderr
        assert "Permission denied" in refused.stderr and "nothing was run" in refused.stderr
        assert len(refused.stderr.strip().splitlines()) == 1, refused.stderr
        assert snapshot(tmp_path) == was
    finally:
        for folder in folders:
            folder.chmod(0o755)
    again = run_mc("run", study, "--results", results, *RUN)
    assert again.returncode == 0, again.stderr
    pd.testing.assert_frame_equal(stored(results), expected, check_exact=True)


def test_a_full_disk_while_mc_run_compacts_keeps_the_batch_files(reference, tmp_path):
    """The compaction at the end of mc run cannot publish its file (the 10th rename: after
    the 9 batch files): every run stays, in its batch file, the run still succeeds with a
    note, and the next mc run compacts."""
    study, expected = reference
    results = tmp_path / "results"
    done = faulty_mc("enospc@rename#10", "run", study, "--results", results, *RUN)
    assert done.returncode == 0, done.stderr
    assert ("note: the batch files were not compacted (No space left on device); every run "
            "is kept as it was; mc compact does it later") in " ".join(done.stderr.split())
    assert done.stdout.strip().splitlines()[-1].startswith("tiny: 18 runs")
    assert len(list(results.rglob("*.parquet"))) == 9
    pd.testing.assert_frame_equal(stored(results), expected, check_exact=True)
    again = run_mc("run", study, "--results", results, "--quiet")
    assert again.returncode == 0, again.stderr
    assert "tiny: compacted 9 batch files (18 rows) into 3" in again.stdout
    assert len(list(results.rglob("*.parquet"))) == 3
    assert not [p for p in results.rglob("*") if p.name.startswith(".") and p.suffix == ".tmp"]
    pd.testing.assert_frame_equal(stored(results), expected, check_exact=True)


def test_a_ctrl_c_while_mc_run_compacts_keeps_every_run(reference, tmp_path):
    """Ctrl-C at the compaction's publish step: exit 130, a line saying every run is stored
    and how to finish, the batch files as they were; the next mc run compacts."""
    study, expected = reference
    results = tmp_path / "results"
    done = faulty_mc("interrupt@rename#10", "run", study, "--results", results,
                     *RUN[:-1])  # not --quiet: the compaction says it starts
    assert done.returncode == 130, done.stderr
    err = " ".join(done.stderr.split())
    assert "tiny: compacting 9 batch files (18 rows) into 3…" in err
    assert "interrupted while compacting" in err and "Every run is stored" in err
    assert len(list(results.rglob("*.parquet"))) == 9
    pd.testing.assert_frame_equal(stored(results), expected, check_exact=True)
    again = run_mc("run", study, "--results", results, "--quiet")
    assert again.returncode == 0 and "tiny: compacted 9 batch files" in again.stdout
    pd.testing.assert_frame_equal(stored(results), expected, check_exact=True)
