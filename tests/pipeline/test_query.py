"""``mc query``'s function: DuckDB SQL over a study's runs and settings, checked with pandas.

A small sweep (σ_e of 0.8 and 5 on one plant, 3 seeds, three architectures) is run once
through the CLI; at σ_e = 0.8 the fully-connected net and the robust controller alone
diverge in every run, so the divergence shares are not all zero. Every SQL answer is
recomputed from the stored rows with pandas.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import duckdb
import pandas as pd
import pyarrow.parquet as pq
import pytest

from resnet_mc.pipeline import storage
from resnet_mc.pipeline.query import QueryError, query, save
from resnet_mc.pipeline.storage import SCHEMA, ResultsDir, compaction
from resnet_mc.pipeline.study import Study, load_study

from .conftest import run_mc

SWEEP = """\
name = "query-sweep"
description = "mc query tests"

[plant]
seed = 23
n = 4

[simulation]
t_final = 1.0
dt = 1e-3

[controller]
sigma_s = 0.0
gamma = 1.0

[monte_carlo]
seeds = 3
weight_init = 0.3

[sweep]
sigma_e = [0.8, 5.0]

[[architecture]]
name = "resnet"
kind = "resnet"
blocks = 3
width = 4

[[architecture]]
name = "fully-connected"
kind = "fully-connected"
blocks = 3
width = 4

[[architecture]]
name = "none"
kind = "none"
"""

BEST_J = """
SELECT DISTINCT ON (sigma_e, architecture) sigma_e, architecture, seed, cost
FROM runs WHERE status = 'ok' ORDER BY sigma_e, architecture, cost, seed
"""

DIVERGED = """
SELECT study_hash, sigma_e, count(*) AS runs,
       avg(CASE WHEN status = 'diverged' THEN 1 ELSE 0 END) AS diverged_share
FROM runs GROUP BY ALL ORDER BY sigma_e
"""


@pytest.fixture(scope="module")
def swept(tmp_path_factory) -> tuple[ResultsDir, Study]:
    """The sweep, run once in batches of 2 seeds: (results folder, study), as query takes them."""
    folder = tmp_path_factory.mktemp("query")
    path = folder / "sweep.toml"
    path.write_text(SWEEP)
    done = run_mc("run", path, "--results", folder / "results", "--quiet", "--batch-size", "2",
                  "--no-compact")
    assert done.returncode == 0, done.stderr
    study = load_study(path)
    return ResultsDir.of(folder / "results", study.name), study


@pytest.fixture(scope="module")
def rows(swept) -> pd.DataFrame:
    """The stored rows as pandas reads the folder."""
    frame = pd.read_parquet(swept[0].runs)
    frame["architecture"] = frame["architecture"].astype(str)
    return frame


def test_best_j_per_architecture_and_gain_is_pandas_recompute(swept, rows):
    ok = rows[rows["status"] == "ok"].sort_values(["sigma_e", "architecture", "cost", "seed"])
    expected = ok.groupby(["sigma_e", "architecture"]).head(1)[
        ["sigma_e", "architecture", "seed", "cost"]].reset_index(drop=True)
    found = query(*swept, BEST_J).to_pandas()
    pd.testing.assert_frame_equal(found, expected, check_exact=True)
    # At sigma_e = 0.8 only the ResNet finished a run.
    assert list(zip(found["sigma_e"], found["architecture"], strict=True)) == [
        (0.8, "resnet"), (5.0, "fully-connected"), (5.0, "none"), (5.0, "resnet")]


def test_divergence_share_per_grid_point_is_pandas_recompute(swept, rows):
    _, study = swept
    cells = rows.groupby(["study_hash", "sigma_e"], as_index=False).agg(
        runs=("seed", "size"), diverged_share=("status", lambda s: (s == "diverged").mean()))
    expected = cells.sort_values("sigma_e").reset_index(drop=True)
    found = query(*swept, DIVERGED).to_pandas()
    pd.testing.assert_frame_equal(found, expected, check_exact=True, check_dtype=False)
    assert list(found["study_hash"]) == [p.hash for p in study.grid_points()]
    assert list(found["diverged_share"]) == [2 / 3, 0.0]


def test_runs_has_the_schema_columns_in_order(swept):
    table = query(*swept, "SELECT * FROM runs")
    assert table.column_names == SCHEMA.names and table.num_rows == 18
    assert str(table.schema.field("created_at").type) == "timestamp[us, tz=UTC]"


def test_study_holds_the_settings(swept):
    results, study = swept
    [row] = query(results, study, "SELECT name, hash, grid_columns, points, toml, "
                                  "simulation.dt AS dt, sweep.sigma_e AS gains, "
                                  "len(architectures) AS architectures FROM study").to_pylist()
    assert row == {"name": "query-sweep", "hash": study.hash, "grid_columns": ["sigma_e"],
                   "points": 2, "toml": SWEEP, "dt": 1e-3, "gains": [0.8, 5.0],
                   "architectures": 3}


@pytest.mark.parametrize(("sql", "message"), [
    ("SELEC * FROM runs", "Parser Error: syntax error at or near \"SELEC\""),
    ("SELECT * FROM nothing", "Catalog Error: Table with name nothing does not exist"),
    ("SELECT nothing FROM runs", "Binder Error: Referenced column \"nothing\" not found"),
])
def test_a_bad_query_is_one_line(swept, sql, message):
    with pytest.raises(QueryError) as raised:
        query(*swept, sql)
    assert message in str(raised.value) and "\n" not in str(raised.value)


def test_only_the_files_the_integrity_pass_accepts(swept, tmp_path, monkeypatch):
    results, study = swept
    copy = ResultsDir(tmp_path / study.name)
    shutil.copytree(results.root, copy.root)
    count = "SELECT count(*) AS n FROM runs"
    # Killed mid-compaction: a compacted file and the files it covers, all on disk.
    monkeypatch.setattr(compaction, "FILE_ROWS", 4)
    steps = compaction.plan_compaction(copy, study).steps()
    for step in steps[:3]:
        step.run()
    assert storage.inspect_batches(copy, storage.recorded_points(copy)).superseded
    assert query(copy, study, count).to_pylist() == [{"n": 18}]
    [first, *_] = storage.batch_files(copy, "resnet")  # not yet compacted
    first.write_bytes(b"")
    with pytest.raises(storage.DamagedBatches, match="empty"):
        query(copy, study, count)


def test_a_folder_without_runs_is_refused(swept, tmp_path):
    _, study = swept
    folder = ResultsDir.of(tmp_path, study.name)
    with pytest.raises(QueryError, match=r"^no runs of query-sweep are stored in .*; run "
                                         r"them first: mc run .*sweep\.toml$"):
        query(folder, study, "SELECT * FROM study")
    assert not tmp_path.joinpath(study.name).exists()


def test_the_rows_are_those_read_whatever_a_compaction_does_meanwhile(swept, tmp_path,
                                                                      monkeypatch):
    """A compaction between the integrity pass and the SQL (here: as DuckDB opens) deletes
    every file the pass read; the SQL still sees exactly the rows it accepted (before, DuckDB
    opened the deleted paths again: IO Error, no files found)."""
    results, study = swept
    copy = ResultsDir(tmp_path / study.name)
    shutil.copytree(results.root, copy.root)
    expected = storage.read_runs(copy).to_pandas()
    before = set(storage.batch_files(copy))
    connect = duckdb.connect

    def compacted_meanwhile(*args, **kwargs):
        with storage.lock(copy):
            storage.compact(copy, study)
        return connect(*args, **kwargs)

    monkeypatch.setattr(duckdb, "connect", compacted_meanwhile)
    found = query(copy, study, "SELECT * FROM runs").to_pandas()
    assert not before & set(storage.batch_files(copy))  # every file read is gone
    expected["architecture"] = expected["architecture"].astype(str)
    pd.testing.assert_frame_equal(found, expected, check_exact=True)


def test_a_changed_study_is_refused(swept, tmp_path):
    results, study = swept
    path = tmp_path / "sweep.toml"
    path.write_text(SWEEP.replace("t_final = 1.0", "t_final = 2.0"))
    with pytest.raises(storage.StudyChanged, match="simulation.t_final: 1.0 -> 2.0"):
        query(results, load_study(path), "SELECT 1")


def test_save_writes_csv_and_parquet(swept, tmp_path):
    table = query(*swept, DIVERGED)
    save(table, tmp_path / "out.csv")
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "out.csv"), table.to_pandas(),
                                  check_exact=True)
    save(table, tmp_path / "out.parquet")
    assert pq.read_table(tmp_path / "out.parquet").equals(table)
    with pytest.raises(QueryError, match=r"\.csv or \.parquet, not \.json"):
        save(table, tmp_path / "out.json")
    assert not (tmp_path / "out.json").exists()


def test_the_examples_of_the_docs_run(swept):
    """Every ``mc query`` example of docs/query.md runs (here on the sweep's runs)."""
    text = (Path(__file__).resolve().parents[2] / "docs" / "query.md").read_text()
    examples = re.findall(r'^mc query studies/\S+ "(.*?)"', text, flags=re.MULTILINE | re.DOTALL)
    assert len(examples) == 4
    for sql in examples:
        assert query(*swept, sql).num_rows > 0, sql
