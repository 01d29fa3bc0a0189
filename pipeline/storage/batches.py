"""Batch files: one Parquet file per finished batch, written atomically, and their list.

A batch is written to a hidden temporary file in its architecture's partition folder,
flushed to disk and renamed into place, so a reader (and resume) sees a batch completely
or not at all; :func:`batch_files` skips names starting with ``.``. Reading them back is
:mod:`.reading`'s, through the checks of :mod:`.integrity`.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Container, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from resnet_mc.pipeline.storage.arrays import column
from resnet_mc.pipeline.storage.locks import tag_of
from resnet_mc.pipeline.storage.schema import (
    META_SCHEMA_VERSION,
    META_STUDY_HASH,
    META_STUDY_TOML,
    SCHEMA_VERSION,
    ResultsDir,
    StorageError,
    file_table,
    row_schema,
)
from resnet_mc.pipeline.study import Study


def make_table(columns: Mapping[str, Any], study: Study,
               scenario: Sequence[str] = ()) -> pa.Table:
    """A batch table in :data:`SCHEMA` with the study's TOML and hash in its metadata.

    Parameters
    ----------
    columns : mapping
        One array-like per column of :data:`SCHEMA` (all the same length), and of each
        swept scenario setting.
    study : Study
        The study of the batch's grid point (``point.study``; the study itself without a
        sweep): its hash goes into the metadata, with the file's TOML and
        :data:`SCHEMA_VERSION`.
    scenario : sequence of str
        The scenario settings the whole study sweeps (:func:`.schema.row_schema`).

    Raises
    ------
    ValueError
        A column is missing or extra (a programming error, not a user's).
    """
    schema = row_schema(scenario)
    names = set(schema.names)
    if set(columns) != names:
        raise ValueError(f"batch columns differ from the study's schema: missing "
                         f"{names - set(columns)}, "
                         f"extra {set(columns) - names}")
    arrays = [column(columns[f.name], f.type) for f in schema]  # without pandas (.arrays)
    metadata = {META_STUDY_TOML: study.text.encode(), META_STUDY_HASH: study.hash.encode(),
                META_SCHEMA_VERSION: str(SCHEMA_VERSION).encode()}
    return pa.Table.from_arrays(arrays, schema=schema.with_metadata(metadata))


def write_batch(results: ResultsDir, architecture: str, table: pa.Table,
                tag: str | None = None) -> Path:
    """Write one batch as a new Parquet file of ``architecture``, atomically.

    The table (in :data:`SCHEMA`) goes, as :func:`.schema.file_table` stores it, to a hidden
    temporary file in the destination folder, is flushed to disk and renamed to
    ``part-<first seed>-<last seed>-<random>.parquet`` (``...-<random>-<tag>.parquet`` for
    a part's batch, :func:`.locks.tag_of`). Returns the new path.
    """
    folder = results.partition(architecture)
    folder.mkdir(parents=True, exist_ok=True)
    seeds = np.concatenate([np.from_dlpack(c) for c in table.column("seed").chunks])
    name = f"part-{seeds.min():06d}-{seeds.max():06d}-{uuid.uuid4().hex[:8]}"
    if tag is not None:
        name += f"-{tag}"
    temporary = folder / f".{name}.tmp"
    final = folder / f"{name}.parquet"
    try:
        with open(temporary, "wb") as sink:
            pq.write_table(file_table(table, architecture), sink, compression="zstd")
            sink.flush()
            os.fsync(sink.fileno())
        os.replace(temporary, final)
    finally:
        temporary.unlink(missing_ok=True)
    fsync_dir(folder)
    return final


def check_writable(results: ResultsDir, architectures: Iterable[str]) -> None:
    """Raise the OSError that writing a batch file of ``architectures`` would raise now.

    Creates and deletes a hidden temporary file in each folder a batch would be written to,
    or in the nearest folder above it that exists (where the missing ones would be made):
    so that a read-only folder is refused before any run, not after the first batch.
    """
    folders = set()
    for architecture in architectures:
        folder = results.partition(architecture)
        while not folder.exists() and folder != results.root:
            folder = folder.parent
        folders.add(folder)
    for folder in sorted(folders):
        probe = folder / f".probe-{uuid.uuid4().hex[:8]}.tmp"
        try:
            probe.open("xb").close()
        except OSError as exc:  # named by its folder: the probe is ours, not the user's
            raise OSError(exc.errno, exc.strerror, str(folder)) from exc
        probe.unlink()


def fsync_dir(folder: Path) -> None:
    """Flush ``folder``'s entries to disk, so that a rename into it survives a crash."""
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def batch_files(results: ResultsDir, architecture: str | None = None) -> list[Path]:
    """The finished batch files (of one architecture, or all), temporary files excluded."""
    root = results.runs if architecture is None else results.partition(architecture)
    if not root.is_dir():
        return []
    return sorted(p for p in root.rglob("*.parquet") if not p.name.startswith("."))


def remove_temporary_files(results: ResultsDir, only: str | None = None,
                           spare: Container[str] = ()) -> int:
    """Delete leftovers of batches (and compactions) whose writer was killed.

    Call under the study lock (:mod:`.locks`). ``only``: delete only the temporary files of
    the part of that tag (a part restarted, beside running parts); ``spare``: leave those of
    the parts of these tags (running ones: their batches are being written).
    """
    if not results.runs.is_dir():
        return 0
    leftovers = [path for path in results.runs.rglob(".*.tmp")
                 if (only is None or _tag(path) == only) and _tag(path) not in spare]
    for path in leftovers:
        path.unlink(missing_ok=True)
    return len(leftovers)


def _tag(path: Path) -> str | None:
    """The part tag in a batch or temporary file's name (``k2of4``), if any."""
    part = tag_of(path)
    return None if part is None else part.tag


def remove_if_unused(results: ResultsDir) -> None:
    """Remove the folder a run made, where it holds nothing but its manifest, its lock file
    and empty folders (a plant that raised in the first batch): no trace of a run that
    stored nothing. Anything else in it, and it stays as it is."""
    root = results.root
    known = {results.lock_file, root / "study.json"}
    paths = sorted(root.rglob("*"), key=lambda q: len(q.parts), reverse=True)
    if any(not q.is_dir() and q not in known for q in paths):
        return
    try:
        for q in paths:
            if q.is_dir():
                q.rmdir()
            else:
                q.unlink()
        root.rmdir()
    except OSError:  # something appeared meanwhile: leave the rest
        pass


class NotWritable(StorageError):
    """The results folder cannot be written (read-only, no space): refused before any run."""


def not_writable(exc: OSError, folder: Path) -> NotWritable:
    """The refusal of a run that found ``folder`` not writable (``exc``: what writing raised)."""
    what = exc.strerror or str(exc)
    if exc.filename is not None and Path(exc.filename) != folder:
        what = f"{what}: {exc.filename}"
    return NotWritable(f"cannot write to {folder} ({what}); nothing was run. Make the folder "
                       "writable (or make room on its disk), or use another --results folder")
