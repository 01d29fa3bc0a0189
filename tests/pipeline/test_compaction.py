"""Compaction: the same rows in fewer files, and a kill at any step loses and doubles nothing.

The tiny study is run once through the CLI in batches of 2 seeds (3 files per architecture);
each test compacts a copy. With :data:`FILE_ROWS` = 4 a folder's three files of 2 rows become
one compacted file of 4 rows (two row groups of 2) plus the third batch file, so packing,
row groups and a file left as it is are all exercised.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest

from resnet_mc.pipeline import storage
from resnet_mc.pipeline.storage import ResultsDir, compaction
from resnet_mc.pipeline.study import load_study

from .conftest import TINY_STUDY, rows, run_mc

ARCHITECTURES = ("none", "resnet", "shallow-4")


@pytest.fixture(scope="module")
def stored(tmp_path_factory) -> tuple[Path, Path]:
    """The tiny study run once: (study file, results root)."""
    folder = tmp_path_factory.mktemp("compaction")
    study = folder / "tiny.toml"
    study.write_text(TINY_STUDY)
    done = run_mc("run", study, "--results", folder / "results", "--quiet", "--batch-size", "2",
                  "--no-compact")
    assert done.returncode == 0, done.stderr
    return study, folder / "results"


@pytest.fixture
def copy(stored, tmp_path, monkeypatch) -> tuple[Path, ResultsDir, pd.DataFrame]:
    """A copy of the stored folder for one test, with small compaction sizes; and its rows as
    :func:`storage.read_runs` gives them, in its order."""
    monkeypatch.setattr(compaction, "FILE_ROWS", 4)
    monkeypatch.setattr(compaction, "ROW_GROUP_ROWS", 2)
    study, results = stored
    shutil.copytree(results, tmp_path / "results")
    folder = ResultsDir.of(tmp_path / "results", "tiny")
    return study, folder, _read(folder)


def _read(folder: ResultsDir) -> pd.DataFrame:
    return storage.read_runs(folder).to_pandas()


def _files(folder: ResultsDir) -> list[Path]:
    """Every file under ``runs/``, hidden ones too."""
    return sorted(p for p in folder.runs.rglob("*") if p.is_file())


def _compact(study: Path, folder: ResultsDir) -> storage.CompactionSummary:
    with storage.lock(folder):
        return storage.compact(folder, load_study(study))


def _assert_compacted(folder: ResultsDir, expected: pd.DataFrame) -> None:
    """Two files per architecture (4 rows compacted, 2 as they were), no other file."""
    pd.testing.assert_frame_equal(_read(folder), expected, check_exact=True)
    files = _files(folder)
    assert [f.parent.name for f in files] == [f"architecture={a}" for a in ARCHITECTURES
                                              for _ in range(2)]
    sizes = sorted(pq.ParquetFile(f).metadata.num_rows for f in files)
    assert sizes == [2, 2, 2, 4, 4, 4]
    inspection = storage.inspect_batches(folder, storage.recorded_points(folder))
    assert inspection.damage == [] and inspection.superseded == []


def test_compaction_keeps_every_row_and_their_order(copy):
    study, folder, expected = copy
    before = _files(folder)
    summary = _compact(study, folder)
    assert (summary.files_before, summary.files_after, summary.rows) == (6, 3, 12)
    assert str(summary) == "compacted 6 batch files (12 rows) into 3"
    _assert_compacted(folder, expected)
    merged = [f for f in _files(folder) if f not in before]
    assert len(merged) == 3
    for path in merged:
        file = pq.ParquetFile(path)
        assert file.metadata.num_row_groups == 2 and file.metadata.row_group(0).num_rows == 2
        assert file.schema_arrow.remove_metadata().equals(storage.FILE_SCHEMA)
        assert set(storage.integrity.covers(file.schema_arrow)) <= {p.name for p in before}
    assert str(_compact(study, folder)) == "nothing to compact"
    _assert_compacted(folder, expected)


def test_a_kill_at_any_step_loses_and_doubles_nothing(copy, tmp_path):
    study, folder, expected = copy
    steps = compaction.plan_compaction(folder, load_study(study)).steps()
    assert len(steps) == 1 + 3 * 5  # temporary files; per merge: write, publish, 2 x remove, sync
    for done in range(len(steps)):
        trial = ResultsDir(tmp_path / f"kill-{done}" / "tiny")
        shutil.copytree(folder.root, trial.root)
        plan = compaction.plan_compaction(trial, load_study(study))
        for step in plan.steps()[:done]:
            step.run()
        killed_in = plan.steps()[done].what
        if killed_in.startswith("write "):  # killed while writing: a partial temporary file
            Path(killed_in.removeprefix("write ")).write_bytes(b"PAR1 half a compacted file")
        pd.testing.assert_frame_equal(_read(trial), expected, check_exact=True, obj=killed_in)
        storage.check_study(trial, load_study(study))  # the guard accepts the folder as it is
        _compact(study, trial)
        _assert_compacted(trial, expected)


def test_status_counts_each_run_once_in_a_folder_left_mid_compaction(copy):
    study, folder, _ = copy
    steps = compaction.plan_compaction(folder, load_study(study)).steps()
    for step in steps[:3]:  # removed temporary files, wrote and published the first merge
        step.run()
    assert storage.inspect_batches(folder, storage.recorded_points(folder)).superseded
    status = run_mc("status", study, "--results", folder.root.parent)
    assert status.returncode == 0, status.stderr
    for arch in ARCHITECTURES:
        assert re.search(rf"│ {arch} +│ +6 │ +0 │ +0 │ +6 │", status.stdout), status.stdout


def test_a_damaged_folder_is_not_compacted_and_nothing_changes(copy):
    study, folder, _ = copy
    path = _files(folder)[0]
    path.write_bytes(path.read_bytes()[:100])
    before = {p: p.read_bytes() for p in _files(folder)}
    with pytest.raises(storage.DamagedBatches, match="not readable as Parquet"):
        _compact(study, folder)
    assert {p: p.read_bytes() for p in _files(folder)} == before


def test_a_changed_study_is_refused(copy, tmp_path):
    study, folder, _ = copy
    changed = tmp_path / "tiny.toml"
    changed.write_text(study.read_text().replace("t_final = 0.3", "t_final = 0.6"))
    with pytest.raises(storage.StudyChanged, match=r"simulation.t_final: 0.3 -> 0.6"):
        _compact(changed, folder)


def test_resume_after_compaction_runs_only_the_missing_seeds(stored, tmp_path):
    study, results = stored
    resumed = tmp_path / "results"
    shutil.copytree(results, resumed)
    folder = ResultsDir.of(resumed, "tiny")
    for path in folder.runs.glob("*/part-000004-000005-*.parquet"):  # seeds 4 and 5 to run
        path.unlink()
    assert _compact(study, folder).files_after == 3
    rest = run_mc("run", study, "--results", resumed, "--quiet")
    assert rest.returncode == 0, rest.stderr
    assert "6 runs (" in rest.stdout and "12 of 18 were already stored" in rest.stdout
    # Not the version column: it names the commit, and the tree may get one in between.
    pd.testing.assert_frame_equal(rows(resumed, "tiny").drop(columns="version"),
                                  rows(results, "tiny").drop(columns="version"),
                                  check_exact=True)


def test_repair_of_a_damaged_compacted_file_runs_exactly_its_seeds(copy):
    study, folder, _ = copy
    _compact(study, folder)
    reference = rows(folder.root.parent, "tiny")
    [compacted, _] = sorted(folder.partition("resnet").iterdir(),
                            key=lambda p: -pq.ParquetFile(p).metadata.num_rows)
    compacted.write_bytes(compacted.read_bytes()[:200])
    done = run_mc("run", study, "--results", folder.root.parent, "--quiet", "--repair")
    assert done.returncode == 0, done.stdout + done.stderr
    assert "moved 1 damaged batch file(s)" in done.stdout and "4 runs (0 diverged)" in done.stdout
    pd.testing.assert_frame_equal(rows(folder.root.parent, "tiny").drop(columns="version"),
                                  reference.drop(columns="version"), check_exact=True)


def test_a_reader_during_a_compaction_sees_every_run_once(copy, monkeypatch):
    """A compaction (mc run's, at its end) deletes files between a reader's listing and its
    reading of them: the reader lists the folder again, the gone files are no damage, and it
    reads every run once (before, it refused the folder as damaged)."""
    from resnet_mc.pipeline.storage import integrity

    study, folder, expected = copy
    listing = integrity.batch_files
    listings: list[int] = []

    def compacted_meanwhile(results, *args):
        files = listing(results, *args)
        listings.append(len(files))
        if len(listings) == 1:  # the reader's first listing; then the compaction runs
            _compact(study, folder)
        return files

    monkeypatch.setattr(integrity, "batch_files", compacted_meanwhile)
    pd.testing.assert_frame_equal(_read(folder), expected, check_exact=True)
    assert listings[0] == 9 and 6 in listings[1:]  # listed again: 6 files once compacted
