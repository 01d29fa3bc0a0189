"""``mc query STUDY "SQL"``: DuckDB SQL over a study's runs, printed or written to a file.

:func:`resnet_mc.pipeline.query.query` runs the SQL, one read-only query, on the tables
``runs`` and ``study``; the result is printed as a table (its first :data:`PRINTED_ROWS`
rows) or, with ``-o FILE.csv|FILE.parquet``, written whole. A bad query, a statement that
is no query (or more than one) and a study with no stored run are one line and exit 2.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pyarrow as pa
from rich.console import Console
from rich.table import Table
from rich.text import Text

from resnet_mc.pipeline import query as querying
from resnet_mc.pipeline import storage
from resnet_mc.pipeline.commands.common import fail, load, out, results_folder, say

#: Rows printed to the terminal at most; ``-o`` writes them all.
PRINTED_ROWS = 200


def query(study_file: Path, sql: str, *, output: Path | None, results: Path) -> None:
    """The body of ``mc query``; the options are those of :func:`resnet_mc.pipeline.cli.query`."""
    study = load(study_file)
    folder = results_folder(results, study)
    try:
        table = querying.query(folder, study, sql)
        if output is not None:
            querying.save(table, output)
    except (querying.QueryError, storage.StorageError) as exc:
        fail(str(exc))
    if output is not None:
        say(f"{table.num_rows} rows x {table.num_columns} columns -> {output}")
        return
    # A pipe or a log gets the whole width of the table, not 80 columns.
    console = out if out.is_terminal else Console(width=max(out.width, 1000))
    console.print(_rich_table(table.slice(0, PRINTED_ROWS)))
    if table.num_rows > PRINTED_ROWS:
        say(f"({PRINTED_ROWS} of {table.num_rows} rows; -o FILE.csv or FILE.parquet writes "
            "them all)")


def _rich_table(table: pa.Table) -> Table:
    shown = Table(show_edge=False)
    for name in table.column_names:
        numeric = pa.types.is_integer(table.schema.field(name).type) or \
            pa.types.is_floating(table.schema.field(name).type)
        shown.add_column(name, justify="right" if numeric else "left")
    columns = [column.to_pylist() for column in table.columns]
    for row in zip(*columns, strict=True):
        shown.add_row(*(_cell(value) for value in row))
    return shown


def _cell(value: Any) -> Text:
    """A value as plain text (never markup): ``null`` for none, a float as the shortest text
    that reads back as it."""
    return Text("null" if value is None else str(value))
