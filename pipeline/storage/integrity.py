"""Integrity of a study's batch files: each readable, of this schema and study, no run twice.

:func:`inspect_batches` reads every batch file once (its footer, the run columns and the
columns a caller asks for; all columns of the rare files that share a run) and returns an
:class:`Inspection`: the tables it read and one :class:`Damage` per file that cannot be
used as it is. A file is damaged when it is not readable Parquet (empty, truncated); when
its schema is not exactly :data:`FILE_SCHEMA` (with the study's swept scenario columns:
:func:`.schema.file_schema`) with the four ``resnet_mc`` metadata keys (and
:data:`META_COVERS` in a compacted file), or of another :data:`SCHEMA_VERSION`; when its
rows belong to a grid point the manifest does not record or to another architecture than
its folder's; or when it holds a run (:data:`RUN_COLUMNS`) that another file holds too. Of
such files, one whose rows are all found, identical, in another is a *copy* (of two
identical files, the later by name); the others are in *conflict*.
:meth:`Inspection.intact` raises one error that lists them and the way out,
``mc run --repair`` (:mod:`.quarantine`). A file that a compacted file of its folder covers
(:data:`META_COVERS`; left by a compaction that was killed) is *superseded*: its rows are in
the compacted file, so it is neither read nor damage, and the next compaction removes it.
A compaction may run while a reader reads: the pass reads a consistent snapshot of the
folder however many merges it makes meanwhile (see :func:`inspect_batches`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import pyarrow as pa
import pyarrow.parquet as pq

from resnet_mc.pipeline.storage.batches import batch_files
from resnet_mc.pipeline.storage.provenance import package_version
from resnet_mc.pipeline.storage.run_owners import shared_runs
from resnet_mc.pipeline.storage.schema import (
    KEY_COLUMNS,
    META_ARCHITECTURE,
    META_COVERS,
    META_SCHEMA_VERSION,
    META_STUDY_HASH,
    META_STUDY_TOML,
    PARTITION_COLUMNS,
    SCHEMA_VERSION,
    DamagedBatches,
    ResultsDir,
    RunKey,
    SchemaChanged,
    file_schema,
    row_table,
)

#: The columns that identify a run in a results folder: its grid point's hash, then
#: :data:`KEY_COLUMNS`. They tell the same runs apart as :func:`.schema.key_columns` of the
#: study does, and are known without the study.
RUN_COLUMNS: tuple[str, ...] = ("study_hash", *KEY_COLUMNS)

#: The file-metadata keys of a batch file, exactly.
BATCH_METADATA = frozenset({META_STUDY_TOML, META_STUDY_HASH, META_SCHEMA_VERSION,
                            META_ARCHITECTURE})

#: A message lists at most this many damaged files, then how many more.
LISTED = 10

DamageKind = Literal["unreadable", "schema", "version", "foreign", "copy", "conflict"]


@dataclass(frozen=True)
class Damage:
    """A batch file that cannot be used as it is: ``what`` says why, for the user.

    ``kind``: ``unreadable`` (empty, truncated, not Parquet), ``schema`` (not this schema),
    ``version`` (another :data:`SCHEMA_VERSION`), ``foreign`` (rows of a grid point the
    manifest does not record, or of another architecture's folder), ``copy`` (every row also
    stored, identical, in an earlier file) or ``conflict`` (runs stored twice, differing).
    """

    path: Path
    kind: DamageKind
    what: str
    #: The file was listed but is no longer there (not damage if a relisting misses it).
    gone: bool = False


@dataclass(frozen=True)
class Inspection:
    """What :func:`inspect_batches` found in one results folder."""

    results: ResultsDir
    #: The files without damage of their own, not superseded, in file order.
    paths: list[Path]
    #: The asked-for columns of each of :attr:`paths`.
    tables: list[pa.Table]
    #: One entry per damaged file, in file order.
    damage: list[Damage]
    #: Files whose rows a compacted file holds (neither read nor damage), in file order.
    superseded: list[Path]

    def intact(self) -> list[pa.Table]:
        """The tables read, if no file is damaged.

        Raises
        ------
        SchemaChanged
            A file was written with another :data:`SCHEMA_VERSION` (with all other damage
            in the message).
        DamagedBatches
            Any other damage; the message names each file, what is wrong and the way out.
        """
        if not self.damage:
            return self.tables
        error = SchemaChanged if any(d.kind == "version" for d in self.damage) else DamagedBatches
        raise error(describe(self.results, self.damage))


def inspect_batches(results: ResultsDir, points: Collection[str] | None,
                    columns: Sequence[str] = (), scenario: Sequence[str] = ()) -> Inspection:
    """Read and check every batch file of ``results`` once.

    Parameters
    ----------
    results : ResultsDir
    points : collection of str, optional
        The grid-point hashes the manifest records; rows of any other are foreign. ``None``
        (no manifest) skips that check.
    columns : sequence of str
        Columns of :data:`SCHEMA` to return for each file (none: check only); the
        ``architecture`` column is the file's folder's.
    scenario : sequence of str
        The scenario settings the study sweeps, columns of every file
        (:func:`.manifest.recorded_scenario`).

    The pass is a consistent snapshot of a folder that a compaction changes meanwhile,
    however many merges it makes during one pass: it lists the folder, reads each listed
    file it has not read yet (a file, once renamed into place, never changes), and lists
    again, until a listing finds every listed file there, keeps every file of the listing
    before it and adds no compacted file (new batch files of a running ``mc run`` are read
    and kept). A file that went between listing and reading is no damage: its rows are in
    the compacted file that covers it, published before it was deleted, which the next
    listing finds. So no reader calls a healthy folder damaged, and none sees a run twice
    or misses one.
    """
    expected = file_schema(scenario)
    read = list(dict.fromkeys([*RUN_COLUMNS, *columns]))
    found: dict[Path, tuple[pa.Table | None, Damage | None]] = {}  # path -> what it holds
    before: set[Path] | None = None
    while True:
        listed = batch_files(results)
        for path in listed:
            if path not in found:
                found[path] = _inspect_file(results, path, read, points, expected)
        for path in found.keys() - set(listed):
            del found[path]
        gone = {path for path in listed if _gone(found[path][1])}
        settled = before is not None and not gone and before <= set(listed) and not any(
            covers(found[path][0].schema) for path in set(listed) - before
            if found[path][0] is not None)
        if settled:
            inspection = _inspection(results, listed, found, columns)
            if inspection is not None:
                return inspection
        for path in gone:
            del found[path]
        before = set(listed) - gone


def _inspection(results: ResultsDir, listed: list[Path],
                found: dict[Path, tuple[pa.Table | None, Damage | None]],
                columns: Sequence[str]) -> Inspection | None:
    """The inspection of the settled listing ``listed``, or ``None`` if a file shared a run
    and went before its rows could be compared (then the folder is listed again)."""
    paths = [path for path in listed if found[path][1] is None]
    tables = [found[path][0] for path in paths]
    damage = [found[path][1] for path in listed if found[path][1] is not None]
    covered = {path.parent / name for path, table in zip(paths, tables, strict=True)
               for name in covers(table.schema)}
    superseded = [path for path in listed if path in covered]
    kept = [(path, table) for path, table in zip(paths, tables, strict=True)
            if path not in covered]
    paths, tables = [path for path, _ in kept], [table for _, table in kept]
    twice = _stored_twice(paths, tables)
    if any(_gone(d) for d in twice):
        for d in twice:
            if _gone(d):
                del found[d.path]
        return None
    damage = [d for d in damage if d.path not in covered] + twice
    damage.sort(key=lambda d: d.path)
    return Inspection(results, paths, [t.select(list(columns)) for t in tables], damage,
                      superseded)


def _gone(damage: Damage | None) -> bool:
    return damage is not None and damage.gone


def covers(schema: pa.Schema) -> list[str]:
    """The names of the files a compacted file's rows come from (none for a batch file)."""
    text = (schema.metadata or {}).get(META_COVERS)
    return [] if text is None else json.loads(text)


def describe(results: ResultsDir, damage: Sequence[Damage]) -> str:
    """One message: each damaged file and what is wrong with it, then the way out."""
    lines = [f"  {d.path}: {d.what}" for d in damage[:LISTED]]
    if len(damage) > LISTED:
        lines.append(f"  ... and {len(damage) - LISTED} more")
    return (f"{len(damage)} batch file(s) in {results.runs} cannot be used, so no row of the "
            "folder is read and nothing was changed:\n" + "\n".join(lines) + "\n"
            "mc run --repair (same study and --results) moves them to "
            f"{results.quarantine}/<time>/ with a README.txt saying why, then runs exactly "
            "the seeds they leave missing; every other row stays, and of a run stored twice "
            "with identical rows one copy stays.")


def _inspect_file(results: ResultsDir, path: Path, columns: list[str],
                  points: Collection[str] | None,
                  expected: pa.Schema) -> tuple[pa.Table | None, Damage | None]:
    """``columns`` of one batch file, or why it is damaged (its own damage, not duplicates)."""
    size = 0
    try:
        size = path.stat().st_size
        if size == 0:
            return None, Damage(path, "unreadable", "empty (0 bytes)")
        with pq.ParquetFile(path) as file:
            schema = file.schema_arrow
            problem = _schema_problem(schema, expected)
            if problem is not None:
                return None, Damage(path, *problem)
            stored = [c for c in columns if c not in PARTITION_COLUMNS]
            # A batch is small: reading its columns in threads costs more than it saves;
            # a compacted file has several row groups.
            table = file.read(columns=stored, use_threads=file.metadata.num_row_groups > 1)
    except (pa.ArrowException, OSError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        return None, Damage(path, "unreadable", f"not readable as Parquet ({size} bytes; "
                                                f"truncated or overwritten?): {reason}",
                            gone=not os.path.lexists(path))
    architecture = schema.metadata[META_ARCHITECTURE].decode(errors="replace")
    problem = _rows_problem(results, path, table, architecture, points)
    return (None, problem) if problem else (row_table(table, architecture), None)


def _schema_problem(schema: pa.Schema,
                    expected: pa.Schema) -> tuple[DamageKind, str] | None:
    """Why a file's Arrow schema is not a batch file's (``expected``, without metadata) of
    this version, if it is not."""
    metadata = schema.metadata or {}
    if not BATCH_METADATA & metadata.keys():
        return "schema", "not a batch file of mc run (no resnet_mc metadata)"
    # Version 1 wrote no version key.
    version = metadata.get(META_SCHEMA_VERSION, b"1").decode(errors="replace")
    if version != str(SCHEMA_VERSION):
        return "version", (f"written with results schema version {version}; this resnet-mc "
                           f"({package_version()}) reads version {SCHEMA_VERSION}")
    if metadata.keys() - {META_COVERS} != BATCH_METADATA:
        keys = sorted(k.decode(errors="replace")
                      for k in (metadata.keys() - {META_COVERS}) ^ BATCH_METADATA)
        return "schema", f"its file metadata keys differ from a batch file's ({', '.join(keys)})"
    if META_COVERS in metadata and not _names(metadata[META_COVERS]):
        return "schema", f"its {META_COVERS.decode()} is not a JSON list of file names"
    fields = schema.remove_metadata()
    if fields.equals(expected):
        return None
    names = set(expected.names)
    missing, extra = names - set(fields.names), set(fields.names) - names
    if missing or extra:
        return "schema", (f"not the results schema: columns missing {sorted(missing)}, "
                          f"extra {sorted(extra)}")
    if fields.names != expected.names:
        return "schema", "not the results schema: its columns are in another order"
    got, want = next((g, w) for g, w in zip(fields, expected, strict=True)
                     if not g.equals(w))
    return "schema", (f"not the results schema: column {got.name} is {_field_type(got)}, "
                      f"expected {_field_type(want)}")


def _names(text: bytes) -> bool:
    """Whether ``text`` is a JSON list of file names (what :data:`META_COVERS` holds)."""
    try:
        names = json.loads(text)
    except ValueError:
        return False
    return isinstance(names, list) and all(isinstance(n, str) and n.endswith(".parquet")
                                           and "/" not in n for n in names)


def _field_type(field: pa.Field) -> str:
    return f"{field.type}{'' if field.nullable else ' not null'}"


def _rows_problem(results: ResultsDir, path: Path, table: pa.Table, architecture: str,
                  points: Collection[str] | None) -> Damage | None:
    """Rows of a grid point the manifest does not record, or in another architecture's folder
    (``architecture``: the one the file's metadata records)."""
    import pyarrow.compute as pc  # here: mc run of a new study loads none of it (storage)

    hashes = set(pc.unique(table.column("study_hash")).to_pylist())
    if points is not None and not hashes <= set(points):
        foreign = ", ".join(sorted(hashes - set(points)))
        return Damage(path, "foreign", f"its rows belong to study hash {foreign}, not a grid "
                                       "point of the study in study.json")
    folder = path.parent.name.removeprefix("architecture=")
    if path.parent.parent != results.runs or folder == path.parent.name:
        return Damage(path, "foreign", f"not in a folder {results.runs}/architecture=<name>/")
    if architecture != folder:
        return Damage(path, "foreign", f"rows of architecture {architecture} in the folder "
                                       f"of architecture {folder}")
    return None


def _stored_twice(paths: list[Path], tables: list[pa.Table]) -> list[Damage]:
    """Damage of the files that hold a run another file (or the same one) holds too."""
    shared, twice = shared_runs(tables)
    rows: dict[int, dict[RunKey, tuple[str, ...]]] = {}
    damage = []
    for i in sorted(set(shared) | twice):
        try:
            rows[i] = _full_rows(paths[i])
        except (pa.ArrowException, OSError) as exc:
            damage.append(Damage(paths[i], "unreadable", f"its rows cannot be read: {exc}",
                                 gone=not os.path.lexists(paths[i])))
    left = set(rows)
    # Smaller files first, of equal ones the later by name: a copy goes, its original stays.
    for i in sorted(left - twice, key=lambda i: (len(rows[i]), -i)):
        original = next((j for j in sorted(shared.get(i, set()) & (left - twice))
                         if _within(rows[i], rows[j])), None)
        if original is not None:
            left.discard(i)
            damage.append(Damage(paths[i], "copy", f"a copy: its {len(rows[i])} run(s) are "
                                                   f"stored, identical, in {paths[original]}"))
    for i in sorted(left):
        others = sorted(shared.get(i, set()) & left)
        if i in twice or others:
            where = ", ".join(str(paths[j]) for j in others) or "this file"
            damage.append(Damage(paths[i], "conflict", "holds runs that are also stored, with "
                                                       f"other values, in {where}"))
    return damage


def _full_rows(path: Path) -> dict[RunKey, tuple[str, ...]]:
    """Every row of a file, all columns, by run; values as ``repr`` so that NaN equals NaN."""
    with pq.ParquetFile(path) as file:
        table = file.read()
    architecture = table.schema.metadata[META_ARCHITECTURE].decode(errors="replace")
    records = row_table(table, architecture).to_pylist()
    return {tuple(r[c] for c in RUN_COLUMNS): tuple(map(repr, r.values())) for r in records}


def _within(rows: dict[RunKey, tuple[str, ...]], other: dict[RunKey, tuple[str, ...]]) -> bool:
    """Every row of ``rows`` is in ``other``, identical."""
    return all(other.get(key) == values for key, values in rows.items())
