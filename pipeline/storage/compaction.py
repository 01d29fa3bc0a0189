"""Compaction: the many small batch files of an architecture's folder rewritten into few large.

:func:`compact` (called under :func:`.manifest.lock`) rewrites the batch files of each
``architecture=<name>`` folder into files of up to :data:`FILE_ROWS` rows in row groups of
:data:`ROW_GROUP_ROWS`, rows and their order unchanged. A compacted file holds whole files,
never part of one, and records their names (:data:`~.schema.META_COVERS`). It is made in
steps that a kill may interrupt at any moment without losing or doubling a run:

1. its rows go to a hidden temporary file, flushed to disk (readers skip it; a later
   ``mc run`` or compaction deletes it);
2. it is renamed into place: the files it covers are now *superseded*, and every reader that
   goes through :func:`.integrity.inspect_batches` skips them;
3. the files it covers are deleted.

A reader needs no lock meanwhile: because a merge publishes before it deletes, and never
changes a file in place, :func:`.integrity.inspect_batches` reads a consistent snapshot of
the folder however many merges run during one read.

A compaction first finishes what a killed one left (its temporary files, superseded files),
so running it again after a kill always ends in the same folder. Beside parts of the study
still running (``mc compact`` while ``mc run --part`` runs), it leaves their batch and
temporary files alone (:func:`.locks.tag_of`, :func:`.locks.running_parts`): it neither
moves nor deletes a running part's files; the part that completes the study compacts them. Files of
:data:`FILE_ROWS` rows or more stay as they are, so a study that grows is compacted by
rewriting its new batch files and the one compacted file not yet full.
"""

from __future__ import annotations

import json
import os
import uuid
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from resnet_mc.pipeline.storage.batches import fsync_dir, remove_temporary_files
from resnet_mc.pipeline.storage.integrity import Inspection, inspect_batches
from resnet_mc.pipeline.storage.locks import Part, running_parts, tag_of
from resnet_mc.pipeline.storage.manifest import (
    check_study,
    read_manifest,
    stored_points,
    stored_scenario,
)
from resnet_mc.pipeline.storage.schema import (
    META_ARCHITECTURE,
    META_COVERS,
    META_SCHEMA_VERSION,
    META_STUDY_HASH,
    META_STUDY_TOML,
    SCHEMA_VERSION,
    ResultsDir,
    file_schema,
)
from resnet_mc.pipeline.study import Study

#: Rows of a compacted file, at most (a file of this many is full and stays as it is).
FILE_ROWS = 1_000_000

#: Rows of a compacted file's row groups (the last one of a file may have fewer).
ROW_GROUP_ROWS = 100_000


@dataclass(frozen=True)
class Merge:
    """One compacted file to make: the files whose rows it holds, and its name."""

    folder: Path
    #: The files it covers, in file order (their rows are written in this order).
    sources: tuple[Path, ...]
    rows: int
    name: str

    @property
    def temporary(self) -> Path:
        return self.folder / f".{self.name.removesuffix('.parquet')}.tmp"

    @property
    def final(self) -> Path:
        return self.folder / self.name


@dataclass(frozen=True)
class Step:
    """One change to the folder; a kill between two steps loses and doubles nothing."""

    what: str
    #: Its return value, if any, is not used.
    run: Callable[[], object]


@dataclass(frozen=True)
class CompactionSummary:
    """What one :func:`compact` did."""

    #: Batch files rewritten, and the compacted files they became.
    files_before: int
    files_after: int
    #: Rows rewritten (all of them still stored, once).
    rows: int
    #: Superseded files a killed compaction had left and this one removed.
    superseded: int
    #: Batch files of parts still running, left as they are, and those parts.
    running_files: int = 0
    running: tuple[str, ...] = ()

    def __str__(self) -> str:
        if self.files_before == 0:
            done = "nothing to compact"
        else:
            done = (f"compacted {self.files_before} batch files ({self.rows} rows) into "
                    f"{self.files_after}")
        if self.superseded:
            done += (f"; removed {self.superseded} file(s) an interrupted compaction had "
                     "already compacted")
        if self.running:
            done += (f"; left the {self.running_files} batch file(s) of the parts still "
                     f"running ({', '.join(self.running)}) as they are")
        return done


@dataclass(frozen=True)
class Compaction:
    """A planned compaction: what it will rewrite, as steps (see :func:`plan_compaction`)."""

    results: ResultsDir
    #: Files of a killed compaction's to finish: superseded files to delete.
    leftovers: tuple[Path, ...]
    merges: tuple[Merge, ...]
    #: The file metadata of every compacted file, but for its covers.
    metadata: dict[bytes, bytes]
    #: The columns of the folder's files (with the study's swept scenario columns).
    schema: pa.Schema
    #: The parts running when it was planned, and their files it leaves as they are.
    running: tuple[Part, ...] = ()
    running_files: int = 0

    @property
    def summary(self) -> CompactionSummary:
        return CompactionSummary(files_before=sum(len(m.sources) for m in self.merges),
                                 files_after=len(self.merges),
                                 rows=sum(m.rows for m in self.merges),
                                 superseded=len(self.leftovers),
                                 running_files=self.running_files,
                                 running=tuple(map(str, self.running)))

    def steps(self) -> list[Step]:
        """Every change, in the order that keeps each run stored exactly once."""
        spare = {part.tag for part in self.running}
        steps = [Step("remove temporary files",
                      lambda: remove_temporary_files(self.results, spare=spare))]
        steps += [Step(f"remove superseded {path}", lambda p=path: p.unlink(missing_ok=True))
                  for path in self.leftovers]
        steps += [Step(f"sync {folder}", lambda f=folder: fsync_dir(f))
                  for folder in sorted({path.parent for path in self.leftovers})]
        for merge in self.merges:
            steps.append(Step(f"write {merge.temporary}",
                              lambda m=merge: _write(m, self.schema, self.metadata)))
            steps.append(Step(f"publish {merge.final}", lambda m=merge: _publish(m)))
            steps += [Step(f"remove {path}", lambda p=path: p.unlink(missing_ok=True))
                      for path in merge.sources]
            steps.append(Step(f"sync {merge.folder}", lambda m=merge: fsync_dir(m.folder)))
        return steps


def compact(results: ResultsDir, study: Study, architectures: Iterable[str] | None = None,
            starting: Callable[[CompactionSummary], None] | None = None) -> CompactionSummary:
    """Rewrite the small batch files of every architecture's folder into few large ones.

    Call under the study lock: exclusive (``mc run``), or shared with the step lock
    (``mc compact``, the part that completes a study; :mod:`.locks`). Compacting a
    compacted folder changes nothing; the files of parts running meanwhile stay as they
    are. ``architectures`` (names) limits it to their folders; what a killed compaction left
    is finished in every folder. ``starting`` is told what it
    will do before it rewrites any file (a compaction of 10⁶ rows takes seconds).

    Raises
    ------
    StudyChanged
        The folder holds runs of another version of ``study`` (as :func:`.check_study`).
    SchemaChanged, DamagedBatches
        A batch file is damaged (see :mod:`.integrity`); nothing was changed.
    """
    compaction = plan_compaction(results, study, architectures)
    if starting is not None and compaction.merges:
        starting(compaction.summary)
    for step in compaction.steps():
        step.run()
    return compaction.summary


def plan_compaction(results: ResultsDir, study: Study,
                    architectures: Iterable[str] | None = None) -> Compaction:
    """What :func:`compact` would do now; reads the folder, changes nothing.

    Raises as :func:`compact` does.
    """
    check_study(results, study, batches=False)
    # Listed before the files are: a part that starts later writes only files not listed.
    running = tuple(sorted(running_parts(results)))
    manifest = read_manifest(results)
    metadata = {} if manifest is None else {
        META_STUDY_TOML: manifest["toml"].encode(), META_STUDY_HASH: manifest["hash"].encode(),
        META_SCHEMA_VERSION: str(SCHEMA_VERSION).encode()}
    points = None if manifest is None else stored_points(manifest)
    scenario = stored_scenario(manifest)
    inspection = inspect_batches(results, points, ["seed"], scenario)
    inspection.intact()
    folders = None if architectures is None else {results.partition(a) for a in architectures}
    busy = [path for path in inspection.paths if tag_of(path) in running]
    leftovers = tuple(path for path in inspection.superseded if tag_of(path) not in running)
    return Compaction(results, leftovers, _merges(inspection, folders, set(busy)),
                      metadata, file_schema(scenario), running, len(busy))


def _merges(inspection: Inspection, only: set[Path] | None,
            busy: set[Path]) -> tuple[Merge, ...]:
    """Each architecture folder's (of ``only``, if given) files below :data:`FILE_ROWS`
    rows, but the ``busy`` ones, packed in file order into merges of at most
    :data:`FILE_ROWS` rows; a merge of one file would change nothing."""
    folders: dict[Path, list[tuple[Path, pa.Table]]] = {}
    for path, table in zip(inspection.paths, inspection.tables, strict=True):
        if (table.num_rows < FILE_ROWS and (only is None or path.parent in only)
                and path not in busy):
            folders.setdefault(path.parent, []).append((path, table))
    merges = []
    for folder, files in folders.items():
        bins: list[list[tuple[Path, pa.Table]]] = [[]]
        for file in files:
            if bins[-1] and sum(t.num_rows for _, t in bins[-1]) + file[1].num_rows > FILE_ROWS:
                bins.append([])
            bins[-1].append(file)
        merges += [_merge(folder, chosen) for chosen in bins if len(chosen) > 1]
    return tuple(merges)


def _merge(folder: Path, files: list[tuple[Path, pa.Table]]) -> Merge:
    """The merge of ``files``, named like a batch file after its first and last seed."""
    import pyarrow.compute as pc  # here: mc run of a new study loads none of it (storage)

    seeds = pc.min_max(pa.chunked_array([t.column("seed") for _, t in files])).as_py()
    name = f"part-{seeds['min']:06d}-{seeds['max']:06d}-{uuid.uuid4().hex[:8]}.parquet"
    return Merge(folder, tuple(p for p, _ in files), sum(t.num_rows for _, t in files), name)


def _write(merge: Merge, columns: pa.Schema, metadata: dict[bytes, bytes]) -> None:
    """Write the rows of ``merge.sources`` to its temporary file, flushed to disk."""
    architecture = merge.folder.name.removeprefix("architecture=")
    schema = columns.with_metadata({
        **metadata, META_ARCHITECTURE: architecture.encode(),
        META_COVERS: json.dumps([p.name for p in merge.sources]).encode()})
    try:
        with open(merge.temporary, "wb") as sink:
            with pq.ParquetWriter(sink, schema, compression="zstd") as writer:
                pending: list[pa.Table] = []
                for source in merge.sources:
                    with pq.ParquetFile(source) as file:
                        pending.append(file.read().replace_schema_metadata(None))
                    # Whole row groups as soon as there are enough rows: memory stays small.
                    if sum(t.num_rows for t in pending) >= ROW_GROUP_ROWS:
                        rows = pa.concat_tables(pending)
                        whole = rows.num_rows - rows.num_rows % ROW_GROUP_ROWS
                        writer.write_table(rows.slice(0, whole), row_group_size=ROW_GROUP_ROWS)
                        pending = [rows.slice(whole)]
                rows = pa.concat_tables(pending)
                if rows.num_rows:
                    writer.write_table(rows, row_group_size=ROW_GROUP_ROWS)
            sink.flush()
            os.fsync(sink.fileno())
    except BaseException:
        merge.temporary.unlink(missing_ok=True)
        raise


def _publish(merge: Merge) -> None:
    """Rename the written file into place; from now on its sources are superseded."""
    os.replace(merge.temporary, merge.final)
    fsync_dir(merge.folder)
