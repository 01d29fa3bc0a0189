"""``mc query`` reads and writes no file, through the real CLI: every statement that could
write a file, attach a database, load an extension, change a setting or read a path outside
the study is refused with one line and exit 2, and the results folder stays byte for byte
as it was (``mc status`` still finds it intact). The tiny study is run once; each case runs
``mc query`` on a copy of it, from inside its results folder, so that a relative path would
land there.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from .conftest import TINY_STUDY, run_mc

NOT_A_QUERY = "not a query; mc query runs one query (SELECT, WITH, FROM, DESCRIBE, SUMMARIZE"
NO_FILE = "error: mc query reads only the tables runs and study, no file: Permission Error: "

#: case -> (SQL, the start of the one line on stderr); {other} is another study's folder
CASES = {
    "copy into the folder": ("COPY (SELECT 1 AS a) TO 'runs/architecture=resnet/x.parquet'",
                             f"error: the SQL is a statement of type COPY, {NOT_A_QUERY}"),
    "copy runs out": ("COPY runs TO 'runs.csv'", "error: the SQL is a statement of type COPY"),
    "export": ("EXPORT DATABASE 'exported'", "error: the SQL is a statement of type EXPORT"),
    "attach": ("ATTACH 'other.duckdb' AS other", "error: the SQL is a statement of type ATTACH"),
    "install": ("INSTALL httpfs", "error: the SQL is a statement of type INSTALL or LOAD"),
    "load": ("LOAD parquet", "error: the SQL is a statement of type INSTALL or LOAD"),
    "create as": ("CREATE TABLE kept AS SELECT * FROM runs",
                  "error: the SQL is a statement of type CREATE"),
    "pragma": ("PRAGMA enable_profiling", "error: the SQL is a statement of type PRAGMA"),
    "pragma that writes": ("PRAGMA profiling_output = 'profile.json'",
                           "error: the SQL is a statement of type SET"),
    "set": ("SET enable_external_access = true", "error: the SQL is a statement of type SET"),
    "read_csv": ("SELECT * FROM read_csv('/etc/passwd', sep = ':')",
                 f'{NO_FILE}Cannot access file "/etc/passwd"'),
    "read_parquet of another folder": ("SELECT count(*) FROM read_parquet('{other}/*.parquet')",
                                       f'{NO_FILE}Cannot access file "{{other}}/*.parquet"'),
    "glob": ("SELECT * FROM glob('/etc/*')", f'{NO_FILE}Cannot access file "/etc/*"'),
    "read_text": ("SELECT * FROM read_text('/etc/hostname')",
                  f'{NO_FILE}Cannot access file "/etc/hostname"'),
    "a path as a table": ("SELECT * FROM '/etc/passwd'",
                          "error: Catalog Error: Table with name /etc/passwd does not exist"),
    "copy inside a pivot": ("COPY (PIVOT runs ON status USING count(*)) TO 'pivot.csv'",
                            f'{NO_FILE}Cannot access file "'),
    "two statements": ("SELECT 1; SELECT 2",
                       "error: the SQL holds 2 statements; mc query runs one query"),
    "no statement": ("/* nothing */", "error: the SQL holds no statement; mc query runs one"),
}


@pytest.fixture(scope="module")
def stored(tmp_path_factory) -> tuple[Path, Path, Path]:
    """The tiny study run once (study file, results root), and another folder of Parquet."""
    folder = tmp_path_factory.mktemp("query-readonly")
    study = folder / "tiny.toml"
    study.write_text(TINY_STUDY)
    done = run_mc("run", study, "--results", folder / "results", "--quiet", "--no-compact")
    assert done.returncode == 0, done.stderr
    other = folder / "other"
    other.mkdir()
    pq.write_table(pa.table({"secret": [42]}), other / "secret.parquet")
    return study, folder / "results", other


def _snapshot(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` (hidden ones and the lock file too) and its bytes."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file()}


@pytest.mark.parametrize("case", CASES)
def test_a_statement_that_is_no_query_is_refused_and_nothing_is_written(stored, case,
                                                                        tmp_path):
    study, stored_results, other = stored
    results = tmp_path / "results"  # a copy per case: a write of one case stays in it
    shutil.copytree(stored_results, results)
    sql, message = (text.replace("{other}", str(other)) for text in CASES[case])
    before, others = _snapshot(results), _snapshot(other)
    done = run_mc("query", study, sql, "--results", results, cwd=results / "tiny")
    assert done.returncode == 2, done.stdout + done.stderr
    assert done.stderr.startswith(message), done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and done.stdout == "", done.stderr
    assert _snapshot(results) == before and _snapshot(other) == others


def test_the_folder_is_intact_after_the_refused_writes(stored):
    """The statements that wrote into the folder before are refused; mc status then finds
    the folder intact (before, the COPY's file made it call the folder damaged)."""
    study, results, _ = stored
    for case in ("copy into the folder", "export", "create as"):
        done = run_mc("query", study, CASES[case][0], "--results", results,
                      cwd=results / "tiny")
        assert done.returncode == 2, done.stdout + done.stderr
    status = run_mc("status", study, "--results", results)
    assert status.returncode == 0, status.stderr
    for architecture in ("resnet", "shallow-4", "none"):  # done, diverged, missing, total
        assert re.search(rf"│ {architecture} +│ +6 │ +0 │ +0 │ +6 │", status.stdout), \
            status.stdout
    count = run_mc("query", study, "SELECT count(*) AS n FROM runs", "--results", results)
    assert count.returncode == 0 and count.stdout.split()[-1] == "18", count.stdout


def test_a_study_with_no_runs_is_one_line_exit_2(stored, tmp_path):
    study, _, _ = stored
    done = run_mc("query", study, "SELECT * FROM study", "--results", tmp_path / "results")
    assert done.returncode == 2, done.stdout + done.stderr
    assert done.stderr == (f"error: no runs of tiny are stored in {tmp_path}/results/tiny/runs;"
                           f" run them first: mc run {study}\n")
    assert not (tmp_path / "results").exists()
