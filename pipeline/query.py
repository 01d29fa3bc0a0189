"""``mc query``: SQL over one study's stored runs, with DuckDB, that reads and writes no file.

:func:`query` reads the study's runs once, through the integrity pass
(:func:`~resnet_mc.pipeline.storage.read_runs`), and runs the user's SQL in an in-memory
DuckDB database that holds them and the study's settings as two tables:

- ``runs``, one row per run in the columns of :data:`~resnet_mc.pipeline.storage.SCHEMA` (and
  the study's swept scenario settings, :func:`~resnet_mc.pipeline.storage.row_schema`): the
  Arrow table of exactly the rows the integrity pass accepted, so that a damaged folder is
  refused as every reader refuses it, a file a compacted one covers is left out, and a
  compaction that runs meanwhile changes nothing the SQL sees;
- ``study``, one row: the study's ``name``, ``hash``, ``description``, ``grid_columns`` and
  number of grid ``points``, its settings as its canonical form has them (``plant``,
  ``simulation``, ``cost``, ``monte_carlo`` and ``sweep``, null without one, as structs,
  ``architectures`` as a list of structs: ``SELECT study.simulation.dt FROM study``) and
  its ``toml`` text.

The SQL is one query: a statement that is no query (``COPY``, ``EXPORT``, ``ATTACH``,
``INSTALL``, ``LOAD``, ``CREATE``, ``PRAGMA``, ``SET``, ...), or more than one statement, is
refused before anything runs. The database is opened with external access off (no file,
directory or network is read or written: ``read_csv('/etc/passwd')``, ``glob``,
``read_parquet`` of another folder and ``COPY ... TO`` inside a ``PIVOT`` fail), no
temporary directory, no Python replacement scans, and its configuration locked once the two
tables are registered, so the SQL cannot turn any of it back on.

The result is an Arrow table (times in UTC); :func:`save` writes it as CSV or Parquet. An
error the user's SQL causes is a :class:`QueryError` with one line.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import duckdb
import pyarrow as pa
import pyarrow.csv as pcsv
import pyarrow.parquet as pq

from resnet_mc.pipeline.storage import ResultsDir, check_study, read_runs
from resnet_mc.pipeline.study import Study

#: The suffixes :func:`save` writes.
FORMATS = (".csv", ".parquet")

#: The statement types DuckDB gives a query: ``SELECT`` (also ``WITH``, ``FROM``,
#: ``VALUES``, ``DESCRIBE``, ``SUMMARIZE``, ``SHOW``, ``UNPIVOT``) and ``MULTI``, which is
#: how DuckDB parses a ``PIVOT``; what else a ``MULTI`` could hold is stopped by the
#: connection's settings (:func:`_connect`) or returns no rows.
QUERY_STATEMENTS = frozenset({"SELECT", "MULTI"})

#: The settings of every connection :func:`query` opens (then locked).
SETTINGS: dict[str, Any] = {
    "enable_external_access": False,  # no file, directory, database or network
    "autoinstall_known_extensions": False,
    "autoload_known_extensions": False,
    "temp_directory": "",  # never spills to disk (default: .tmp in the working folder)
    "python_enable_replacements": False,  # no Python variable is a table
}

#: What a query may be, for messages.
WHAT_RUNS = "mc query runs one query (SELECT, WITH, FROM, DESCRIBE, SUMMARIZE, PIVOT, ...)"


class QueryError(RuntimeError):
    """SQL that cannot run on a study's runs, or a result that cannot be saved as asked;
    ``str()`` is the user's one-line message."""


def query(results: ResultsDir, study: Study, sql: str) -> pa.Table:
    """Run ``sql`` on the tables ``runs`` and ``study`` of ``study``'s results folder.

    Parameters
    ----------
    results : ResultsDir
        The study's results folder; it must hold at least one run.
    study : Study
        The study whose runs the folder holds; another version of it is refused.
    sql : str
        One DuckDB query (``SELECT``, ``WITH``, ``FROM``, ...).

    Raises
    ------
    QueryError
        The folder holds no run; the SQL does not parse, is more than one statement or is
        no query, names an unknown table or column, reaches for a file, or fails while it
        runs. Nothing was written.
    StudyChanged, SchemaChanged, DamagedBatches
        The folder holds another version of ``study``, or damaged batch files
        (:mod:`resnet_mc.pipeline.storage`); nothing was read.
    """
    check_study(results, study, batches=False)
    # check_study: the folder's scenario columns are the study's, if it has runs.
    runs = read_runs(results, scenario=study.extra_columns)
    if runs.num_rows == 0:
        raise QueryError(f"no runs of {study.name} are stored in {results.runs}; run them "
                         f"first: mc run {study.path or study.name}")
    with _connect(_text_architecture(runs), _study_table(study)) as con:
        try:
            _check_statement(con, sql)
            relation = con.sql(sql)
            if relation is None:
                raise QueryError(f"the SQL returns no rows: {WHAT_RUNS} on runs and study")
            return relation.to_arrow_table()
        except duckdb.PermissionException as exc:
            raise QueryError("mc query reads only the tables runs and study, no file: "
                             f"{_one_line(exc)}") from None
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


def _connect(runs: pa.Table, study: pa.Table) -> duckdb.DuckDBPyConnection:
    """An in-memory database with the tables ``runs`` and ``study``, external access off
    times in UTC and its configuration locked (:data:`SETTINGS`)."""
    con = duckdb.connect(config=SETTINGS)
    con.execute("SET TimeZone = 'UTC'")
    con.register("runs", runs)
    con.register("study", study)
    con.execute("SET lock_configuration = true")
    return con


def _check_statement(con: duckdb.DuckDBPyConnection, sql: str) -> None:
    """Refuse SQL that is not exactly one query, before any of it runs."""
    statements = con.extract_statements(sql)
    if len(statements) != 1:
        found = "no statement" if not statements else f"{len(statements)} statements"
        raise QueryError(f"the SQL holds {found}; {WHAT_RUNS}: run each on its own")
    kind = statements[0].type.name
    if kind not in QUERY_STATEMENTS:
        shown = "INSTALL or LOAD" if kind == "LOAD" else kind
        raise QueryError(f"the SQL is a statement of type {shown}, not a query; {WHAT_RUNS}, and "
                         "never writes a file, attaches a database or changes a setting")


def _text_architecture(runs: pa.Table) -> pa.Table:
    """``runs`` with its architecture as plain text: a folder called "100" stays "100"."""
    index = runs.schema.get_field_index("architecture")
    field = runs.schema.field(index)
    return runs.set_column(index, field.with_type(pa.string()),
                           runs.column(index).cast(pa.string()))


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


def _one_line(exc: BaseException) -> str:
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    return " ".join(lines) if lines else type(exc).__name__
