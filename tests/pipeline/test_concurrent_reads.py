"""Readers beside a compaction: every read sees every run once, however many merges run
during it.

The tiny study, with 24 seeds, is run once through the CLI in batches of one run (72 batch
files, 24 per architecture). A compaction in a process of its own then merges them in five
passes (69 merges, compacted files merged again, :data:`COMPACTING`) while the test reads
the folder with :func:`storage.read_runs` (what ``mc status``, ``report``, ``trace`` and
``query`` read through) until the compaction is done and it has read at least 200 times.
Every read must give exactly the stored rows, each run once, and none may call the folder
damaged (before, a reader listed the folder again at most 3 times and then called the
files a merge had deleted damaged). Timing decides how many merges one such read sees;
the tests after it put a whole merge after every listing of one read, in-process and
through ``mc status`` and ``mc query``.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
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

READS = 200
KEYS = ["architecture", "plant_seed", "seed"]
#: In the order a reader reads their folders.
ARCHITECTURES = ("none", "resnet", "shallow-4")

#: A compaction in its own process (argv: RESULTS STUDY-NAME STUDY-FILE), with
#: :func:`storage.compact` under the study's lock, in five passes: compacted files of at most
#: 2, 4, 8, 16 and 32 rows (23 merges per architecture; compacted files merged again), the
#: folders the other way round from a reader's (as ``mc run --arch`` compacts one folder),
#: so that a merge deletes files a reader has listed and not yet read. The first pass runs
#: at full speed; each later call waits for a line on stdin (the reader sends one every two
#: reads). It prints each call's merges, start and end (Unix time).
COMPACTING = """
import itertools, sys, time
from resnet_mc.pipeline import storage
from resnet_mc.pipeline.storage import ResultsDir, compaction
from resnet_mc.pipeline.study import load_study

folder, study = ResultsDir.of(sys.argv[1], sys.argv[2]), load_study(sys.argv[3])
compaction.ROW_GROUP_ROWS = 2
print("ready", flush=True)
sys.stdin.readline()
for rows, architecture in itertools.product((2, 4, 8, 16, 32), ("shallow-4", "resnet", "none")):
    if rows > 2:
        sys.stdin.readline()
    compaction.FILE_ROWS = rows
    start = time.time()
    with storage.lock(folder):
        merges = storage.compact(folder, study, [architecture]).files_after
    print(merges, start, time.time(), flush=True)
"""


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


def test_reads_beside_a_compaction_of_many_merges_see_every_run_once(stored, tmp_path):
    study_file, results = stored
    shutil.copytree(results, tmp_path / "results")
    folder = ResultsDir.of(tmp_path / "results", "many")
    expected = _canonical(storage.read_runs(folder))
    assert expected.num_rows == 72 and len(storage.batch_files(folder)) == 72
    compactor = subprocess.Popen([sys.executable, "-c", COMPACTING, tmp_path / "results",
                                  "many", study_file], stdin=subprocess.PIPE,
                                 stdout=subprocess.PIPE, text=True)
    reads: list[tuple[float, float]] = []
    try:
        assert compactor.stdout.readline() == "ready\n"
        compactor.stdin.write("go\n")
        compactor.stdin.flush()
        while len(reads) < READS or compactor.poll() is None:
            start = time.time()
            table = storage.read_runs(folder)  # DamagedBatches fails the test
            reads.append((start, time.time()))
            found = _canonical(table)
            assert found.equals(expected), f"read {len(reads)}: {found.num_rows} rows"
            if len(reads) % 2 == 0 and compactor.poll() is None:
                compactor.stdin.write("go\n")  # the next compaction call, if it waits
                compactor.stdin.flush()
    finally:
        compactor.stdin.close()
        calls = [tuple(map(float, line.split())) for line in compactor.stdout]
        compactor.wait(timeout=60)
    assert compactor.returncode == 0
    merges = sum(int(n) for n, _, _ in calls)
    during = [sum(int(n) for n, begun, ended in calls if begun < end and ended > start)
              for start, end in reads]
    took = reads[-1][1] - reads[0][0]
    print(f"\n{merges} merges in {len(calls)} compactions, {len(reads)} reads in {took:.2f} s;"
          f" {sum(n > 0 for n in during)} reads beside a compaction, up to {max(during)} "
          "merges in one")
    assert merges == 3 * 23 and len(reads) >= READS
    assert sum(n > 0 for n in during) >= len(calls)  # the reads did run beside the merges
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
