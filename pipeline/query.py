"""``mc query``: SQL over one study's stored runs, with DuckDB.

:func:`query` opens an in-memory DuckDB database with two relations and runs the user's SQL
on them:

- ``runs``, a view over the study's Parquet files (``read_parquet`` with hive partitioning),
  one row per run in the columns of :data:`~resnet_mc.pipeline.storage.SCHEMA` (and the
  study's swept scenario settings, :func:`~resnet_mc.pipeline.storage.row_schema`), of exactly
  the files the integrity pass accepts (:func:`~resnet_mc.pipeline.storage.inspect_batches`):
  a damaged folder is refused as every reader refuses it, and a file a compacted one covers
  is left out, so no run counts twice;
- ``study``, one row: the study's ``name``, ``hash``, ``description``, ``grid_columns`` and
  number of grid ``points``, its settings as its canonical form has them (``plant``,
  ``simulation``, ``cost``, ``monte_carlo`` and ``sweep``, null without one, as structs,
  ``architectures`` as a list of structs: ``SELECT study.simulation.dt FROM study``) and
  its ``toml`` text.

The result is an Arrow table (times in UTC); :func:`save` writes it as CSV or Parquet. An
error the user's SQL causes (a syntax error, an unknown table or column) is a
:class:`QueryError` with DuckDB's one-line message.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import duckdb
import pyarrow as pa
import pyarrow.csv as pcsv
import pyarrow.parquet as pq

from resnet_mc.pipeline.storage import (
    ResultsDir,
    check_study,
    inspect_batches,
    recorded_points,
    row_schema,
)
from resnet_mc.pipeline.study import Study, scenario_columns

#: The suffixes :func:`save` writes.
FORMATS = (".csv", ".parquet")


class QueryError(RuntimeError):
    """SQL that cannot run on a study's runs, or a result that cannot be saved as asked;
    ``str()`` is the user's one-line message."""


def query(results: ResultsDir, study: Study, sql: str) -> pa.Table:
    """Run ``sql`` on the views ``runs`` and ``study`` of ``study``'s results folder.

    Parameters
    ----------
    results : ResultsDir
        The study's results folder (it may hold no runs yet: ``runs`` is then empty).
    study : Study
        The study whose runs the folder holds; another version of it is refused.
    sql : str
        One DuckDB query (``SELECT``, ``WITH``, ``FROM``, ...).

    Raises
    ------
    QueryError
        The SQL does not parse, names an unknown table or column, fails while it runs, or
        is no query (returns no result).
    StudyChanged, SchemaChanged, DamagedBatches
        The folder holds another version of ``study``, or damaged batch files
        (:mod:`resnet_mc.pipeline.storage`); nothing was read.
    """
    check_study(results, study, batches=False)
    scenario = scenario_columns(study.grid_columns)  # check_study: the folder's, if it has runs
    inspection = inspect_batches(results, recorded_points(results), scenario=scenario)
    inspection.intact()
    with duckdb.connect() as con:
        con.execute("SET TimeZone = 'UTC'")
        _create_runs(con, inspection.paths, row_schema(scenario))
        con.register("study", _study_table(study))
        try:
            relation = con.sql(sql)
            if relation is None:
                raise QueryError("the SQL is not a query: it returns no rows (mc query runs "
                                 "SELECT, WITH or FROM statements on runs and study)")
            return relation.to_arrow_table()
        except duckdb.Error as exc:
            raise QueryError(_one_line(exc)) from None


def save(table: pa.Table, path: Path) -> None:
    """Write a query's result to ``path``: ``.csv`` (with a header) or ``.parquet``.

    Raises
    ------
    QueryError
        Another suffix, or the file cannot be written.
    """
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise QueryError(f"-o {path}: the result is written as .csv or .parquet, not "
                         f"{suffix or 'a file without a suffix'}")
    try:
        if suffix == ".csv":
            pcsv.write_csv(table, path)
        else:
            pq.write_table(table, path, compression="zstd")
    except (OSError, pa.ArrowException) as exc:
        raise QueryError(f"-o {path}: {_one_line(exc)}") from None


def _create_runs(con: duckdb.DuckDBPyConnection, paths: list[Path], schema: pa.Schema) -> None:
    """The view ``runs`` over ``paths``, in the column order of ``schema`` (the study's
    :func:`~resnet_mc.pipeline.storage.row_schema`)."""
    if not paths:
        empty = pa.schema([f.with_type(pa.string()) if f.name == "architecture" else f
                           for f in schema]).empty_table()
        con.register("runs", empty)
        return
    files = ", ".join(_literal(str(p)) for p in paths)
    columns = ", ".join(f'"{name}"' for name in schema.names)
    # The folder names are text: an architecture called "100" stays "100".
    con.execute(f"CREATE VIEW runs AS SELECT {columns} FROM read_parquet([{files}], "
                "hive_partitioning = true, hive_types = {'architecture': VARCHAR})")


def _study_table(study: Study) -> pa.Table:
    """The one row of ``study``: names, hash, grid, settings (canonical form), TOML."""
    settings = {k: v for k, v in study.canonical().items() if k != "name"}
    row: dict[str, Any] = {
        "name": study.name, "hash": study.hash, "description": study.description,
        "grid_columns": list(study.grid_columns), "points": len(study.grid_points()),
        "sweep": None,  # null for a study without a sweep, so that every study has one
        **settings, "toml": study.text,
    }
    table = pa.Table.from_pylist([row])
    index = table.schema.get_field_index("grid_columns")  # a list of text, even when empty
    return table.set_column(index, "grid_columns",
                            pa.array([row["grid_columns"]], type=pa.list_(pa.string())))


def _literal(text: str) -> str:
    """``text`` as an SQL string literal."""
    return "'" + text.replace("'", "''") + "'"


def _one_line(exc: BaseException) -> str:
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    return " ".join(lines) if lines else type(exc).__name__
