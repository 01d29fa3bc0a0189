"""The shape of a results folder: the Parquet schema and its version, run keys, errors, paths.

Everything the batch files and the manifest agree on lives here: :data:`SCHEMA` (one row per
run, as readers see it) with its :data:`SCHEMA_VERSION` and what each version changed, the
columns that identify a run, :data:`FILE_SCHEMA` and the file-metadata keys of a batch file
(:func:`file_table` and :func:`row_table` turn a table of one into a table of the other), the
errors a results folder can raise, and :class:`ResultsDir`, the paths of one study's folder.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from resnet_mc.pipeline.study import Study

#: One row per run, as :func:`~.reading.read_runs` returns it. ``architecture`` is the hive
#: partition column: it is the folder name ``architecture=<name>``, not a column of the files
#: (:data:`FILE_SCHEMA`), so that every reader opens a results folder with its default options
#: (a column in both the files and the path has two types to merge in some of them); here it
#: is dictionary-encoded, as pandas reads it. ``plant_seed`` is null for a plant from a file.
#: Every setting a sweep may vary (:data:`resnet_mc.pipeline.study.PARAMETER_COLUMNS`) has a
#: column, swept or not, so rows group by any of them; ``study_hash`` is the hash of the
#: row's grid point (the study's hash for a study without a sweep).
SCHEMA = pa.schema(
    [
        pa.field("study", pa.string(), nullable=False),
        pa.field("architecture", pa.dictionary(pa.int32(), pa.string()), nullable=False),
        pa.field("plant_seed", pa.int64(), nullable=True),
        pa.field("seed", pa.int64(), nullable=False),
        pa.field("dt", pa.float64(), nullable=False),
        pa.field("t_final", pa.float64(), nullable=False),
        pa.field("adaptation", pa.string(), nullable=False),
        pa.field("sigma_e", pa.float64(), nullable=False),
        pa.field("sigma_s", pa.float64(), nullable=False),
        pa.field("gamma", pa.float64(), nullable=False),
        pa.field("sigma_theta", pa.float64(), nullable=False),
        pa.field("gradient_layout", pa.string(), nullable=False),
        pa.field("weight_init", pa.float64(), nullable=False),
        pa.field("q", pa.float64(), nullable=False),
        pa.field("r", pa.float64(), nullable=False),
        pa.field("cost", pa.float64(), nullable=False),
        pa.field("e_rms", pa.float64(), nullable=False),
        pa.field("f_tilde_rms", pa.float64(), nullable=False),
        pa.field("u_rms", pa.float64(), nullable=False),
        pa.field("e_final", pa.float64(), nullable=False),
        pa.field("e_tail_max", pa.float64(), nullable=False),
        pa.field("t_end", pa.float64(), nullable=False),
        pa.field("status", pa.string(), nullable=False),
        pa.field("steps", pa.int64(), nullable=False),
        pa.field("wall_s", pa.float64(), nullable=False),
        pa.field("study_hash", pa.string(), nullable=False),
        pa.field("version", pa.string(), nullable=False),
        pa.field("created_at", pa.timestamp("us", tz="UTC"), nullable=False),
    ]
)

#: Version of :data:`SCHEMA`, recorded in every batch file and manifest. A results folder of
#: another version is refused (:class:`SchemaChanged`), never mixed or half read.
SCHEMA_VERSION = 4

#: What each version changed, named when an older folder is refused.
SCHEMA_CHANGES: dict[int, str] = {
    2: "rows also hold the settings sigma_e, sigma_s, gamma, sigma_theta, gradient_layout, "
       "weight_init, q and r, and study_hash is per grid point.",
    3: "the plant draw and the initial weights come from independent random streams "
       "(SeedSequence spawn keys 0 and 1; see resnet_mc.pipeline.randomness), so every run "
       "differs from the runs of version 2.",
    4: "the architecture is the partition folder architecture=<name> only, no longer a "
       "column of the batch files (it is in their metadata), so that pyarrow.dataset, "
       "pandas, polars and DuckDB all open a results folder with their default options.",
}

#: How to proceed, the end of every :class:`SchemaChanged` message.
SCHEMA_ADVICE = ("Rows of two schema versions are never mixed: run the study again with "
                 "--force-new (moves the old runs to <results>/<study>/superseded/), use "
                 "another --results folder, or read the old folder with the resnet-mc "
                 "version that wrote it.")

#: Columns that identify a run within a grid point; with the study's grid columns in front
#: (:func:`key_columns`), no two rows of a results folder share them.
KEY_COLUMNS: tuple[str, ...] = ("architecture", "plant_seed", "seed")

#: Columns of :data:`SCHEMA` that are folder names (hive partitioning), not file columns.
PARTITION_COLUMNS: tuple[str, ...] = ("architecture",)

#: The columns a batch file stores: :data:`SCHEMA` without :data:`PARTITION_COLUMNS`.
FILE_SCHEMA = pa.schema([f for f in SCHEMA if f.name not in PARTITION_COLUMNS])

#: Where a study's swept scenario settings go in its rows: after the setting columns.
_SCENARIO_AFTER = "r"


def row_schema(scenario: Sequence[str] = ()) -> pa.Schema:
    """:data:`SCHEMA` of a study with the extra columns ``scenario``
    (:attr:`resnet_mc.pipeline.study.Study.extra_columns`: the scenario settings it sweeps
    and the values its Python plant draws per plant seed, ``param_<name>`` and ``x0_<i>``):
    one float64 column each, in that order, after the other settings. ``SCHEMA`` itself for
    every other study, so that no schema version changes for them."""
    if not scenario:
        return SCHEMA
    at = SCHEMA.get_field_index(_SCENARIO_AFTER) + 1
    fields = list(SCHEMA)
    swept = [pa.field(name, pa.float64(), nullable=False) for name in scenario]
    return pa.schema(fields[:at] + swept + fields[at:])


def file_schema(scenario: Sequence[str] = ()) -> pa.Schema:
    """What a batch file of such a study stores: :func:`row_schema` without the partition
    columns (:data:`FILE_SCHEMA` for every other study)."""
    return pa.schema([f for f in row_schema(scenario) if f.name not in PARTITION_COLUMNS])


#: File-metadata keys of every batch file; the architecture is its folder's, recorded so that
#: a file moved to another architecture's folder is found out.
META_STUDY_TOML = b"resnet_mc.study_toml"
META_STUDY_HASH = b"resnet_mc.study_hash"
META_SCHEMA_VERSION = b"resnet_mc.schema_version"
META_ARCHITECTURE = b"resnet_mc.architecture"
#: The one more key of a compacted file (:mod:`.compaction`): the JSON list of the names of
#: the files of its folder whose rows it holds, all of them, so that one of those files still
#: there after a crash is known to be superseded, never read twice.
META_COVERS = b"resnet_mc.covers"

#: The values of :func:`key_columns` of one run: (*grid values, architecture, plant_seed, seed).
RunKey = tuple[Any, ...]


def key_columns(study: Study) -> tuple[str, ...]:
    """The columns that identify a run of ``study``: its grid columns, then :data:`KEY_COLUMNS`."""
    return (*study.grid_columns, *KEY_COLUMNS)


def file_table(table: pa.Table, architecture: str) -> pa.Table:
    """What a batch file of ``architecture`` stores of ``table`` (rows in :data:`SCHEMA`).

    The architecture column goes (the folder holds it) and its name goes into the file
    metadata (:data:`META_ARCHITECTURE`).

    Raises
    ------
    ValueError
        A row is of another architecture (a programming error, not a user's).
    """
    names = set(table.column("architecture").unique().cast(pa.string()).to_pylist())
    if names - {architecture}:
        raise ValueError(f"rows of architecture {sorted(names)} for the folder of {architecture}")
    metadata = {**(table.schema.metadata or {}), META_ARCHITECTURE: architecture.encode()}
    return table.drop_columns(list(PARTITION_COLUMNS)).replace_schema_metadata(metadata)


def row_table(table: pa.Table, architecture: str) -> pa.Table:
    """Columns read from a batch file of ``architecture``, with its ``architecture`` column
    (as in :data:`SCHEMA`) added last: the inverse of :func:`file_table`."""
    field = SCHEMA.field("architecture")
    name = architecture.encode()
    indices = pa.Array.from_buffers(pa.int32(), table.num_rows,
                                    [None, pa.py_buffer(np.zeros(table.num_rows, np.int32))])
    names = pa.Array.from_buffers(pa.string(), 1, [None, pa.py_buffer(
        np.array([0, len(name)], np.int32)), pa.py_buffer(name)])
    column = pa.DictionaryArray.from_arrays(indices, names)
    return table.append_column(field, column)


class StorageError(RuntimeError):
    """A results folder that cannot be used as asked; ``str()`` is the user's message."""


class StudyChanged(StorageError):
    """The results folder holds runs of different settings of the same study name."""


class SchemaChanged(StudyChanged):
    """The results folder was written with another :data:`SCHEMA_VERSION`."""


class DamagedManifest(StudyChanged):
    """The folder's ``study.json`` cannot be read (truncated, not JSON, not mc run's)."""


class DamagedBatches(StudyChanged):
    """Batch files that cannot be used as they are (unreadable, of a foreign schema, rows of
    another study, a run stored twice); a :class:`StudyChanged`, so that every caller of
    :func:`~.manifest.check_study` refuses them as it refuses a changed study."""


@dataclass(frozen=True)
class ResultsDir:
    """Paths of one study's results folder."""

    root: Path

    @classmethod
    def of(cls, results: str | Path, study_name: str) -> ResultsDir:
        """The folder of ``study_name`` under the results root ``results``."""
        return cls(Path(results) / study_name)

    @property
    def runs(self) -> Path:
        return self.root / "runs"

    @property
    def manifest(self) -> Path:
        return self.root / "study.json"

    @property
    def lock_file(self) -> Path:
        """Locked by the ``mc run`` writing here; holds its process id while it runs."""
        return self.root / ".lock"

    @property
    def quarantine(self) -> Path:
        """Where ``mc run --repair`` moves damaged batch files (one folder per repair)."""
        return self.root / "quarantine"

    def partition(self, architecture: str) -> Path:
        """Folder of one architecture's batch files."""
        return self.runs / f"architecture={architecture}"
