"""Readers beside a compaction: every read sees every run once, however many merges run
during it.

The tiny study, with 24 seeds, is run once through the CLI in batches of one run (72 batch
files, 24 per architecture). A compaction then merges them in five passes (compacted files
of at most 2, 4, 8, 16 and 32 rows: 23 merges per architecture, compacted files merged
again) in one thread, as :func:`storage.compact` does it, under the study's lock: the first
pass at full speed (many merges during one read), each merge of the others once two more
reads began (a file published at any point of a read). Beside it the test's thread reads
the folder with :func:`storage.read_runs` (what ``mc status``, ``report``, ``trace`` and
``query`` read through) until the compaction is done and it has read at least 200 times.
Every read must give exactly the stored rows, each run once, and none may call the folder
damaged (before, a reader listed the folder again at most 3 times and then called the
files a merge had deleted damaged).
"""

from __future__ import annotations

import itertools
import os
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from resnet_mc.pipeline import storage
from resnet_mc.pipeline.storage import ResultsDir, compaction
from resnet_mc.pipeline.study import load_study

from .conftest import TINY_STUDY, run_mc

#: ``mc`` as its console script runs it, in a process where a whole merge of a compaction
#: (at most 2 rows a file) runs after every listing of the folder, before the reader opens a
#: listed file: argv is RESULTS STUDY-NAME STUDY-FILE, then the mc command line.
MERGING_MC = """
import sys
from resnet_mc.pipeline.cli import app
from resnet_mc.pipeline.storage import ResultsDir, compaction, integrity
from resnet_mc.pipeline.study import load_study

results, name, study = sys.argv.pop(1), sys.argv.pop(1), sys.argv.pop(1)
compaction.FILE_ROWS = 2
steps = iter(compaction.plan_compaction(ResultsDir.of(results, name), load_study(study)).steps())
listing = integrity.batch_files
merges = []

def merged_after_listing(*args):
    files = listing(*args)
    for step in steps:  # one merge: write, publish, remove, remove, sync
        step.run()
        merges.append(step.what)
        if step.what.startswith("sync ") and any(m.startswith("publish ") for m in merges):
            break
    return files

integrity.batch_files = merged_after_listing
app(prog_name="mc")
"""

#: The compaction's passes: the rows of its compacted files, at most.
PASSES = (2, 4, 8, 16, 32)
READS = 200
KEYS = ["architecture", "plant_seed", "seed"]
#: In the order a reader reads their folders; each pass compacts them the other way round
#: (as ``mc run --arch`` compacts one folder), so that a merge deletes files a reader has
#: listed and not yet read.
ARCHITECTURES = ("none", "resnet", "shallow-4")


@pytest.fixture(scope="module")
def stored(tmp_path_factory) -> tuple[Path, Path]:
    """The study run once in batches of one run: (study file, results root)."""
    folder = tmp_path_factory.mktemp("concurrent-reads")
    study = folder / "many.toml"
    study.write_text(TINY_STUDY.replace('name = "tiny"', 'name = "many"')
                     .replace("seeds = 6", "seeds = 24"))
    done = run_mc("run", study, "--results", folder / "results", "--quiet", "--batch-size",
                  "1", "--jobs", "1", "--no-compact", timeout=600)
    assert done.returncode == 0, done.stderr
    return study, folder / "results"


def _canonical(table: pa.Table) -> pa.Table:
    """The rows in run order, the architecture as text (files come and go in any order)."""
    index = table.schema.get_field_index("architecture")
    table = table.set_column(index, "architecture", table.column(index).cast(pa.string()))
    return table.sort_by([(k, "ascending") for k in KEYS])


def _wait_for(reads: list, count: int, stop: threading.Event) -> None:
    """Until ``count`` reads are done (or the reader stopped)."""
    while len(reads) < count and not stop.is_set():
        time.sleep(0.002)


def test_reads_beside_a_compaction_of_many_merges_see_every_run_once(stored, tmp_path,
                                                                      monkeypatch):
    study_file, results = stored
    shutil.copytree(results, tmp_path / "results")
    folder = ResultsDir.of(tmp_path / "results", "many")
    study = load_study(study_file)
    monkeypatch.setattr(compaction, "ROW_GROUP_ROWS", 2)
    expected = _canonical(storage.read_runs(folder))
    assert expected.num_rows == 72 and len(storage.batch_files(folder)) == 72
    published: list[float] = []
    reads: list[tuple[float, float]] = []
    failures: list[BaseException] = []
    finished, stop = threading.Event(), threading.Event()

    def compacting() -> None:
        try:
            for rows, architecture in itertools.product(PASSES, reversed(ARCHITECTURES)):
                monkeypatch.setattr(compaction, "FILE_ROWS", rows)
                plan = compaction.plan_compaction(folder, study, [architecture])
                with storage.lock(folder):  # compact(), step by step, timing each publish
                    for step in plan.steps():
                        step.run()
                        if step.what.startswith("publish "):
                            published.append(time.perf_counter())
                        elif step.what.startswith("sync ") and rows > PASSES[0]:
                            _wait_for(reads, len(reads) + 2, stop)
        except BaseException as exc:  # noqa: BLE001 - reported by the reading thread
            failures.append(exc)
        finally:
            finished.set()

    compactor = threading.Thread(target=compacting)
    began = time.perf_counter()
    compactor.start()
    try:
        while len(reads) < READS or not finished.is_set():
            start = time.perf_counter()
            table = storage.read_runs(folder)  # DamagedBatches fails the test
            reads.append((start, time.perf_counter()))
            found = _canonical(table)
            assert found.equals(expected), f"read {len(reads)}: {found.num_rows} rows"
    finally:
        stop.set()
        compactor.join()
    took = time.perf_counter() - began
    assert not failures, failures
    during = [sum(start <= t <= end for t in published) for start, end in reads]
    print(f"\n{len(published)} merges, {len(reads)} reads in {took:.2f} s; "
          f"{sum(n > 0 for n in during)} reads saw a merge, up to {max(during)} in one read")
    assert len(published) == 3 * 23 and len(reads) >= READS
    assert max(during) > 3  # more merges in one read than the old reader could stand
    assert sum(n > 0 for n in during) >= 20  # and many reads saw one
    assert [pq.ParquetFile(p).metadata.num_rows for p in storage.batch_files(folder)] == \
        [24, 24, 24]


def test_one_read_beside_a_merge_after_every_listing(stored, tmp_path, monkeypatch):
    """The worst a compaction can do to one read: a whole merge (publish, then delete its
    files) after each listing, before the reader opens a listed file. The read lists until
    the merges are over (36 of them) and gives exactly the stored rows (before, the fourth
    listing in a row with deleted files made it call the folder damaged)."""
    from resnet_mc.pipeline.storage import integrity

    study_file, results = stored
    shutil.copytree(results, tmp_path / "results")
    folder = ResultsDir.of(tmp_path / "results", "many")
    expected = _canonical(storage.read_runs(folder))
    monkeypatch.setattr(compaction, "FILE_ROWS", 2)
    steps = iter(compaction.plan_compaction(folder, load_study(study_file)).steps())
    listing, merges, listings = integrity.batch_files, [], []

    def merged_after_listing(*args):
        files = listing(*args)
        listings.append(len(files))
        for step in steps:  # the steps of one merge: ... publish, remove, remove, sync
            step.run()
            if step.what.startswith("publish "):
                merges.append(step.what)
            if step.what.startswith("sync ") and merges:
                break
        return files

    monkeypatch.setattr(integrity, "batch_files", merged_after_listing)
    found = _canonical(storage.read_runs(folder))
    assert len(merges) == 36 and len(listings) > 36, (len(merges), listings)
    assert found.equals(expected)
    assert len(listing(folder)) == 36  # every file merged once, each run stored once


@pytest.mark.parametrize(("command", "expected"), [
    ("status", [rf"│ {a} +│ +24 │ +0 │ +0 │ +24 │" for a in ARCHITECTURES]),
    ("query", [r"\n +72 │ +72 │ +3 \n"]),
])
def test_mc_status_and_query_beside_a_merge_after_every_listing(stored, tmp_path, command,
                                                                  expected):
    """The same through the real command line: ``mc status`` and ``mc query`` read the
    folder while 36 merges run, one after each listing, and count every run once (before,
    both said the folder was damaged, exit 2)."""
    study_file, results = stored
    shutil.copytree(results, tmp_path / "results")
    sql = ("SELECT count(*) AS rows, count(DISTINCT (architecture, seed)) AS runs, "
           "count(DISTINCT architecture) AS architectures FROM runs")
    args = [command, study_file, *([sql] if command == "query" else []),
            "--results", tmp_path / "results"]
    done = subprocess.run([sys.executable, "-c", MERGING_MC, tmp_path / "results", "many",
                           study_file, *map(str, args)], capture_output=True, text=True,
                          timeout=300, env={**os.environ, "COLUMNS": "200"})
    assert done.returncode == 0, done.stdout + done.stderr
    for line in expected:
        assert re.search(line, done.stdout), done.stdout
    folder = ResultsDir.of(tmp_path / "results", "many")
    assert len(storage.batch_files(folder)) == 36  # the merges did run, all of them
