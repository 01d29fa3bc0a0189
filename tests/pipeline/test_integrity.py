"""Damaged batch files are refused by every command, ``mc run --repair`` mends them, and two
writers never write one study at once; through the real CLI and the real Parquet."""

from __future__ import annotations

import os
import re
import shutil
import signal
import time
from collections.abc import Callable
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest

from resnet_mc.pipeline import storage
from resnet_mc.pipeline.storage import ResultsDir

from .conftest import SLOW_STUDY, TINY_STUDY, rows, run_mc, start_mc

RUNS = 18  # the tiny study: 3 architectures x 6 seeds, written in batches of 2 seeds


@pytest.fixture(scope="module")
def stored(tmp_path_factory) -> tuple[Path, Path, pd.DataFrame]:
    """The tiny study run once, undamaged: (study file, results root, its rows)."""
    folder = tmp_path_factory.mktemp("integrity")
    study = folder / "tiny.toml"
    study.write_text(TINY_STUDY)
    results = folder / "results"
    done = run_mc("run", study, "--results", results, "--quiet", "--batch-size", "2",
                  "--no-compact")
    assert done.returncode == 0, done.stderr
    return study, results, rows(results, "tiny")


@pytest.fixture
def copy(stored, tmp_path) -> tuple[Path, Path, pd.DataFrame]:
    """A copy of the stored folder, for one test to damage."""
    study, results, reference = stored
    shutil.copytree(results, tmp_path / "results")
    return study, tmp_path / "results", reference


def _first(results: Path, architecture: str = "resnet") -> Path:
    return sorted((results / "tiny" / "runs" / f"architecture={architecture}").iterdir())[0]


def _rewrite(path: Path, change: Callable[[pa.Table], pa.Table]) -> None:
    with pq.ParquetFile(path) as file:
        table = file.read()
    pq.write_table(change(table), path, compression="zstd")


def _truncated(results: Path) -> list[Path]:
    path = _first(results)
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    return [path]


def _zero_bytes(results: Path) -> list[Path]:
    path = _first(results)
    path.write_bytes(b"")
    return [path]


def _foreign_schema(results: Path) -> list[Path]:
    path = _first(results)
    seed = pa.field("seed", pa.int32(), nullable=False)
    _rewrite(path, lambda t: t.set_column(t.schema.get_field_index("seed"), seed,
                                          t.column("seed").cast(pa.int32())))
    return [path]


def _other_study(results: Path) -> list[Path]:
    path = _first(results)
    column = pa.field("study_hash", pa.string(), nullable=False)
    _rewrite(path, lambda t: t.set_column(t.schema.get_field_index("study_hash"), column,
                                          pa.array(["0123456789abcdef"] * t.num_rows)))
    return [path]


def _copied(results: Path) -> list[Path]:
    """The same batch under a second name (later by name: the copy that goes)."""
    path = _first(results)
    twin = path.with_name("part-copy.parquet")
    shutil.copy(path, twin)
    return [twin]


def _differing_copy(results: Path) -> list[Path]:
    """A second file holding the same runs with another J: which one is right is unknown."""
    path = _first(results)
    twin = path.with_name("part-copy.parquet")
    shutil.copy(path, twin)
    cost = pa.field("cost", pa.float64(), nullable=False)
    _rewrite(twin, lambda t: t.set_column(t.schema.get_field_index("cost"), cost,
                                          pc.add(t.column("cost"), 1.0)))
    return [path, twin]


#: damage -> (how, what the message says, runs left missing once the files are moved)
DAMAGE = {
    "truncated": (_truncated, "not readable as Parquet", 2),
    "zero bytes": (_zero_bytes, "empty (0 bytes)", 2),
    "foreign schema": (_foreign_schema, "not the results schema: column seed is int32 not "
                                        "null, expected int64 not null", 2),
    "other study": (_other_study, "its rows belong to study hash 0123456789abcdef", 2),
    "copied": (_copied, "a copy: its 2 run(s) are stored, identical, in", 0),
}
REPAIRED = {**DAMAGE, "differing copy": (_differing_copy, "holds runs that are also stored, "
                                                         "with other values, in", 2)}


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file() and p.name != ".lock"}


@pytest.mark.parametrize("damage", DAMAGE)
@pytest.mark.parametrize("command", ["run", "status", "report"])
def test_a_damaged_batch_file_is_refused_and_nothing_changes(copy, damage, command):
    study, results, _ = copy
    how, what, _ = DAMAGE[damage]
    [path] = how(results)
    before = _snapshot(results)
    done = run_mc(command, study, "--results", results)
    message = " ".join(done.stderr.split())
    assert done.returncode == 2, done.stdout + done.stderr
    assert f"{path}: {what}" in message and "Traceback" not in done.stderr
    assert "mc run --repair" in message
    assert _snapshot(results) == before


@pytest.mark.parametrize("damage", ["truncated", "copied"])
def test_trace_of_a_damaged_folder_is_refused(copy, damage, tmp_path):
    study, results, _ = copy
    how, what, _ = DAMAGE[damage]
    [path] = how(results)
    done = run_mc("trace", study, "--arch", "resnet", "--seed", "0", "--results", results,
                  "-o", tmp_path / "t.parquet")
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    assert f"{path}: {what}" in " ".join(done.stderr.split())
    assert not (tmp_path / "t.parquet").exists()


@pytest.mark.parametrize("damage", REPAIRED)
def test_repair_quarantines_the_damaged_files_and_runs_exactly_their_seeds(copy, damage):
    study, results, reference = copy
    how, what, missing = REPAIRED[damage]
    damaged = how(results)
    done = run_mc("run", study, "--results", results, "--quiet", "--repair")
    assert done.returncode == 0, done.stdout + done.stderr
    assert f"moved {len(damaged)} damaged batch file(s)" in done.stdout
    assert f"{missing} runs (0 diverged)" in done.stdout
    assert f"{RUNS - missing} of {RUNS} were already stored" in done.stdout
    [folder] = (results / "tiny" / "quarantine").iterdir()
    readme = (folder / "README.txt").read_text()
    for path in damaged:
        inside = path.relative_to(results / "tiny")
        assert not path.exists() and (folder / inside).is_file()
        assert f"{inside}: " in readme and f"{inside}: " in done.stdout
    assert what in readme
    # Not the version column: it names the commit, and the tree may get one in between.
    pd.testing.assert_frame_equal(rows(results, "tiny").drop(columns="version"),
                                  reference.drop(columns="version"), check_exact=True)
    assert _inspect(results) == {}  # a second --repair would move nothing


def test_a_run_copied_twice_is_never_counted_twice(copy):
    study, results, _ = copy
    _copied(results)
    assert run_mc("run", study, "--results", results, "--quiet", "--repair").returncode == 0
    status = run_mc("status", study, "--results", results)
    assert status.returncode == 0, status.stderr
    for arch in ("resnet", "shallow-4", "none"):
        assert re.search(rf"│ {arch} +│ +6 │ +0 │ +0 │ +6 │", status.stdout), status.stdout
    report = run_mc("report", study, "--results", results)
    assert report.returncode == 0, report.stderr
    table = pd.read_csv(results / "tiny" / "report" / "table1.csv")
    assert list(table["runs"]) == [6, 6, 6]


def _inspect(results: Path) -> dict[str, tuple[str, str]]:
    """File name -> (kind, what) of each damaged file."""
    folder = ResultsDir.of(results, "tiny")
    found = storage.inspect_batches(folder, storage.recorded_points(folder)).damage
    return {d.path.name: (d.kind, d.what) for d in found}


def test_the_copy_that_goes_is_the_later_by_name_or_the_smaller(copy):
    _, results, _ = copy
    path = _first(results)
    shutil.copy(path, path.with_name("part-000000-000000-aaaaaaaa.parquet"))
    _rewrite(path.with_name("part-000000-000000-aaaaaaaa.parquet"), lambda t: t.slice(0, 1))
    shutil.copy(path, path.with_name("part-zz.parquet"))
    assert _inspect(results) == {
        "part-000000-000000-aaaaaaaa.parquet": ("copy", f"a copy: its 1 run(s) are stored, "
                                                        f"identical, in {path}"),
        "part-zz.parquet": ("copy", f"a copy: its 2 run(s) are stored, identical, in {path}"),
    }


def test_a_run_twice_in_one_file_or_in_another_folder_is_damage(copy):
    _, results, _ = copy
    _rewrite(_first(results), lambda t: pa.concat_tables([t, t.slice(0, 1)]))
    moved = _first(results, "none")
    shutil.move(moved, _first(results, "shallow-4").with_name(moved.name))
    found = _inspect(results)
    assert found[_first(results).name] == (
        "conflict", "holds runs that are also stored, with other values, in this file")
    assert found[moved.name] == (
        "foreign", "rows of architecture none in the folder of architecture shallow-4")


def test_schema_must_match_exactly(copy):
    _, results, _ = copy
    path = _first(results)

    def nullable_status(table: pa.Table) -> pa.Table:
        index = table.schema.get_field_index("status")
        return table.set_column(index, pa.field("status", pa.string()), table.column(index))

    _rewrite(path, nullable_status)
    assert _inspect(results)[path.name] == (
        "schema", "not the results schema: column status is string, expected string not null")
    _rewrite(path, lambda t: t.replace_schema_metadata({**t.schema.metadata, b"extra": b"1"}))
    assert _inspect(results)[path.name] == (
        "schema", "its file metadata keys differ from a batch file's (extra)")
    _rewrite(path, lambda t: t.replace_schema_metadata(None))
    assert _inspect(results)[path.name] == (
        "schema", "not a batch file of mc run (no resnet_mc metadata)")


def test_the_lock_names_its_holder_and_a_reader_sees_it(tmp_path):
    folder = ResultsDir.of(tmp_path, "tiny")
    assert storage.running_writer(folder) is None and not folder.root.exists()
    with storage.lock(folder):
        assert storage.running_writer(folder) == storage.Writer(os.getpid())
        with pytest.raises(storage.StorageError, match=rf"another mc run \(pid {os.getpid()}\)"):
            with storage.lock(folder):
                pass
    assert storage.running_writer(folder) is None


def test_a_second_writer_is_refused_and_status_says_it_runs(tmp_path):
    study = tmp_path / "slow.toml"
    study.write_text(SLOW_STUDY.replace("seeds = 24", "seeds = 400"))  # outlasts the checks
    results = tmp_path / "results"
    first = start_mc("run", study, "--results", results, "--jobs", "1", "--batch-size", "2",
                     "--quiet")
    try:
        deadline = time.monotonic() + 120
        while not list(results.rglob("part-*.parquet")):
            assert first.poll() is None, first.communicate()
            assert time.monotonic() < deadline, "no batch written within 120 s"
            time.sleep(0.05)
        half_written = results / "slow" / "runs" / "architecture=resnet" / ".part-x.tmp"
        half_written.write_bytes(b"PAR1 a batch being written")
        second = run_mc("run", study, "--results", results, "--quiet")
        assert second.returncode == 2, second.stdout + second.stderr
        assert f"another mc run (pid {first.pid}) is writing to {results / 'slow'}" in \
            " ".join(second.stderr.split())
        status = run_mc("status", study, "--results", results)
        assert status.returncode == 0, status.stderr
        assert f"slow is still running: mc run (pid {first.pid})" in status.stdout
        report = run_mc("report", study, "--results", results)
        assert report.returncode == 0, report.stderr
        assert f"slow is still running (mc run, pid {first.pid}); this report is of the " \
            "batches finished so far" in " ".join(report.stderr.split())
        assert first.poll() is None, "the run ended before the checks; give it more seeds"
    finally:
        first.send_signal(signal.SIGINT)
        _, stderr = first.communicate(timeout=60)
    assert first.returncode == 130, stderr
    after = run_mc("status", study, "--results", results)
    assert after.returncode == 0 and "still running" not in after.stdout, after.stderr
