"""Every Parquet reader opens a results folder with its default options and sees the same rows.

A small real study is run through the CLI; pandas, pyarrow.dataset, polars and DuckDB each
read its ``runs/`` folder as their documentation says to read a hive-partitioned dataset,
and each must give exactly the rows :func:`storage.read_runs` gives (same columns, same
values, every row once), of the batch files as written and once compacted.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

import duckdb
import pandas as pd
import polars as pl
import pyarrow as pa
import pyarrow.dataset as ds
import pytest

from resnet_mc.pipeline import storage
from resnet_mc.pipeline.storage import FILE_SCHEMA, SCHEMA, ResultsDir, read_runs
from resnet_mc.pipeline.study import load_study

from .conftest import TINY_STUDY, run_mc

KEYS = ["architecture", "plant_seed", "seed"]


@pytest.fixture(scope="module")
def folders(tmp_path_factory) -> dict[str, Path]:
    """The ``runs/`` folder of the tiny study, run through ``mc run`` in batches of 2, as
    written (``batches``) and a compacted copy (``compacted``)."""
    folder = tmp_path_factory.mktemp("readers")
    study = folder / "tiny.toml"
    study.write_text(TINY_STUDY)
    done = run_mc("run", study, "--results", folder / "results", "--quiet", "--batch-size", "2",
                  "--no-compact")
    assert done.returncode == 0, done.stderr
    shutil.copytree(folder / "results", folder / "compacted")
    compacted = ResultsDir.of(folder / "compacted", "tiny")
    with storage.lock(compacted):
        assert storage.compact(compacted, load_study(study)).files_after == 3
    return {"batches": folder / "results" / "tiny" / "runs", "compacted": compacted.runs}


def _duckdb(runs: Path) -> pa.Table:
    query = f"SELECT * FROM read_parquet('{runs}/**/*.parquet', hive_partitioning = true)"
    # The connection is held while the result is read: duckdb < 1.5 closes an unnamed one first.
    with duckdb.connect() as con:
        return con.sql(query).to_arrow_table()


#: Each reader as its documentation reads a hive-partitioned folder, default options.
READERS: dict[str, Callable[[Path], pa.Table]] = {
    "pandas": lambda runs: pa.Table.from_pandas(pd.read_parquet(runs), preserve_index=False),
    "pyarrow.dataset": lambda runs: ds.dataset(runs, partitioning="hive").to_table(),
    "polars": lambda runs: pl.scan_parquet(runs / "**/*.parquet",
                                           hive_partitioning=True).collect().to_arrow(),
    "duckdb": _duckdb,
}


def _rows(table: pa.Table) -> pd.DataFrame:
    """A reader's rows in one form: architecture as text, times in UTC, sorted by run."""
    frame = table.to_pandas()
    frame["architecture"] = frame["architecture"].astype(str)
    frame["created_at"] = frame["created_at"].dt.tz_convert("UTC")
    return frame[SCHEMA.names].sort_values(KEYS).reset_index(drop=True)


@pytest.mark.parametrize("files", ["batches", "compacted"])
@pytest.mark.parametrize("reader", READERS)
def test_every_reader_gives_the_stored_rows(folders, reader, files):
    runs = folders[files]
    table = READERS[reader](runs)
    # The partition column comes last, as every hive reader puts it.
    assert table.column_names == [*FILE_SCHEMA.names, "architecture"]
    expected = _rows(read_runs(ResultsDir(runs.parent)))
    assert len(expected) == 18
    pd.testing.assert_frame_equal(_rows(table), expected, check_exact=True)
