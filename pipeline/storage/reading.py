"""Reading stored rows: every reader sees a results folder only through its integrity pass.

:func:`read_runs` reads each batch file once, through :func:`.integrity.inspect_batches`
(the footer, the run columns and the asked-for columns), and refuses a folder with a
damaged file, so that no table counts a run twice or mixes in rows of another schema or
study; :func:`stored_keys` gives the runs a resume skips. Both read only finished batches:
a batch being written is a hidden temporary file.
"""

from __future__ import annotations

from collections.abc import Sequence

import pyarrow as pa

from resnet_mc.pipeline.storage.integrity import inspect_batches
from resnet_mc.pipeline.storage.manifest import read_manifest, stored_points, stored_scenario
from resnet_mc.pipeline.storage.schema import KEY_COLUMNS, ResultsDir, RunKey, row_schema


def read_runs(results: ResultsDir, columns: list[str] | None = None,
              scenario: Sequence[str] | None = None) -> pa.Table:
    """All stored rows (or ``columns`` of them) as one table in :data:`SCHEMA` order (with
    the study's swept scenario columns, :func:`.schema.row_schema`).

    ``scenario`` names those columns: pass the study's
    (:func:`resnet_mc.pipeline.study.scenario_columns`) where the folder may hold no run
    yet; by default they are the manifest's.

    Raises
    ------
    SchemaChanged
        A batch file was written with another :data:`SCHEMA_VERSION`.
    DamagedBatches
        A batch file is unreadable, of a foreign schema or study, or holds a run that
        another file holds too (see :mod:`.integrity`).
    DamagedManifest
        ``study.json`` cannot be read.
    """
    manifest = read_manifest(results)  # once: its grid points and scenario columns
    points = None if manifest is None else stored_points(manifest)
    scenario = stored_scenario(manifest) if scenario is None else tuple(scenario)
    full = row_schema(scenario)
    columns = list(full.names) if columns is None else columns
    schema = pa.schema([full.field(c) for c in columns])
    tables = inspect_batches(results, points, columns, scenario).intact()
    if not tables:  # not schema.empty_table(), which imports pandas (through pa.array)
        return pa.Table.from_batches([], schema=schema)
    return pa.concat_tables(tables).cast(schema)


def stored_keys(results: ResultsDir, columns: tuple[str, ...] = KEY_COLUMNS,
                scenario: Sequence[str] | None = None) -> set[RunKey]:
    """The values of ``columns`` (default: architecture, plant_seed, seed) of every stored row.

    Pass :func:`key_columns` of a swept study to tell its grid points apart (and its
    scenario columns, as to :func:`read_runs`).
    """
    table = read_runs(results, list(columns), scenario)
    values = [table.column(c).to_pylist() for c in columns]
    return set(zip(*values, strict=True))
