"""Results on disk: the Parquet schema, atomic batch files, the study manifest, the lock.

Layout of one study's results folder::

    <results>/<study>/
        study.json                       manifest: canonical study, hash, TOML text
        runs/architecture=<name>/*.parquet   one file per finished batch (hive partitioning)
        superseded/<stamp>-<hash>/       old runs and manifest moved aside by --force-new
        .lock                            held by the one ``mc run`` writing here

Only the parent process writes, and only whole files: a batch is written to a hidden
temporary file in the same folder, flushed to disk and renamed into place, so a reader (and
resume) sees a batch completely or not at all. Readers skip names starting with ``.``.
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import subprocess
import uuid
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime
from functools import cache
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

import resnet_mc.pipeline
from resnet_mc.pipeline.study import Study, describe_changes

#: One row per run. ``architecture`` is dictionary-encoded, the type readers give the hive
#: partition column ``architecture=<name>``, so that the file column and the folder name
#: merge cleanly (pandas, pyarrow and DuckDB). ``plant_seed`` is null for a plant from a file.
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
SCHEMA_VERSION = 3

#: What each version changed, named when an older folder is refused.
SCHEMA_CHANGES: dict[int, str] = {
    2: "rows also hold the settings sigma_e, sigma_s, gamma, sigma_theta, gradient_layout, "
       "weight_init, q and r, and study_hash is per grid point.",
    3: "the plant draw and the initial weights come from independent random streams "
       "(SeedSequence spawn keys 0 and 1; see resnet_mc.pipeline.randomness), so every run "
       "differs from the runs of version 2.",
}

#: Columns that identify a run within a grid point; with the study's grid columns in front
#: (:func:`key_columns`), no two rows of a results folder share them.
KEY_COLUMNS: tuple[str, ...] = ("architecture", "plant_seed", "seed")

#: File-metadata keys of every batch file.
META_STUDY_TOML = b"resnet_mc.study_toml"
META_STUDY_HASH = b"resnet_mc.study_hash"
META_SCHEMA_VERSION = b"resnet_mc.schema_version"

#: The values of :func:`key_columns` of one run: (*grid values, architecture, plant_seed, seed).
RunKey = tuple[Any, ...]


def key_columns(study: Study) -> tuple[str, ...]:
    """The columns that identify a run of ``study``: its grid columns, then :data:`KEY_COLUMNS`."""
    return (*study.grid_columns, *KEY_COLUMNS)


class StorageError(RuntimeError):
    """A results folder that cannot be used as asked; ``str()`` is the user's message."""


class StudyChanged(StorageError):
    """The results folder holds runs of different settings of the same study name."""


class SchemaChanged(StudyChanged):
    """The results folder was written with another :data:`SCHEMA_VERSION`."""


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

    def partition(self, architecture: str) -> Path:
        """Folder of one architecture's batch files."""
        return self.runs / f"architecture={architecture}"


# ------------------------------------------------------------------------------------------
# provenance
# ------------------------------------------------------------------------------------------


@cache
def package_version() -> str:
    """The package version, plus ``+g<commit>`` (and ``.dirty``) when run from its checkout."""
    version = resnet_mc.pipeline.__version__
    source = Path(resnet_mc.pipeline.__file__).resolve().parent

    def git(*args: str) -> str:
        return subprocess.run(["git", "-C", str(source), *args], capture_output=True,
                              text=True, timeout=5, check=True).stdout.strip()

    try:
        if Path(git("rev-parse", "--show-toplevel")) / "pipeline" != source:
            return version
        commit = git("rev-parse", "--short=12", "HEAD")
        dirty = bool(git("status", "--porcelain", "--untracked-files=no"))
    except (OSError, subprocess.SubprocessError):
        return version
    return f"{version}+g{commit}" + (".dirty" if dirty else "")


def now_utc() -> datetime:
    """The current time, UTC, to the microsecond (the ``created_at`` of a batch)."""
    return datetime.now(UTC)


# ------------------------------------------------------------------------------------------
# batch files
# ------------------------------------------------------------------------------------------


def make_table(columns: Mapping[str, Any], study: Study) -> pa.Table:
    """A batch table in :data:`SCHEMA` with the study's TOML and hash in its metadata.

    Parameters
    ----------
    columns : mapping
        One array-like per column of :data:`SCHEMA` (all the same length).
    study : Study
        The study of the batch's grid point (``point.study``; the study itself without a
        sweep): its hash goes into the metadata, with the file's TOML and
        :data:`SCHEMA_VERSION`.

    Raises
    ------
    ValueError
        A column is missing or extra (a programming error, not a user's).
    """
    names = set(SCHEMA.names)
    if set(columns) != names:
        raise ValueError(f"batch columns differ from SCHEMA: missing {names - set(columns)}, "
                         f"extra {set(columns) - names}")
    arrays = [pa.array(columns[f.name], type=f.type) if not pa.types.is_dictionary(f.type)
              else pa.array(columns[f.name], type=pa.string()).dictionary_encode()
              for f in SCHEMA]
    metadata = {META_STUDY_TOML: study.text.encode(), META_STUDY_HASH: study.hash.encode(),
                META_SCHEMA_VERSION: str(SCHEMA_VERSION).encode()}
    return pa.Table.from_arrays(arrays, schema=SCHEMA.with_metadata(metadata))


def write_batch(results: ResultsDir, architecture: str, table: pa.Table) -> Path:
    """Write one batch as a new Parquet file of ``architecture``, atomically.

    The table goes to a hidden temporary file in the destination folder, is flushed to disk
    and renamed to ``part-<first seed>-<last seed>-<random>.parquet``. Returns the new path.
    """
    folder = results.partition(architecture)
    folder.mkdir(parents=True, exist_ok=True)
    seeds = pc.min_max(table.column("seed")).as_py()
    name = f"part-{seeds['min']:06d}-{seeds['max']:06d}-{uuid.uuid4().hex[:8]}"
    temporary = folder / f".{name}.tmp"
    final = folder / f"{name}.parquet"
    try:
        with open(temporary, "wb") as sink:
            pq.write_table(table, sink, compression="zstd")
            sink.flush()
            os.fsync(sink.fileno())
        os.replace(temporary, final)
    finally:
        temporary.unlink(missing_ok=True)
    _fsync_dir(folder)
    return final


def _fsync_dir(folder: Path) -> None:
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


def remove_temporary_files(results: ResultsDir) -> int:
    """Delete leftovers of batches whose writer was killed; call only under :func:`lock`."""
    if not results.runs.is_dir():
        return 0
    leftovers = list(results.runs.rglob(".*.tmp"))
    for path in leftovers:
        path.unlink(missing_ok=True)
    return len(leftovers)


def read_runs(results: ResultsDir, columns: list[str] | None = None) -> pa.Table:
    """All stored rows (or ``columns`` of them) as one table in :data:`SCHEMA` order.

    Raises
    ------
    SchemaChanged
        A batch file was written with another :data:`SCHEMA_VERSION`.
    """
    files = batch_files(results)
    columns = list(SCHEMA.names) if columns is None else columns
    schema = pa.schema([SCHEMA.field(c) for c in columns])
    if not files:
        return schema.empty_table()
    return pa.concat_tables(_read_batch(path, columns) for path in files).cast(schema)


def _read_batch(path: Path, columns: list[str]) -> pa.Table:
    """``columns`` of one batch file, after checking its schema version."""
    file = pq.ParquetFile(path)
    version = (file.schema_arrow.metadata or {}).get(META_SCHEMA_VERSION, b"1").decode()
    if version != str(SCHEMA_VERSION):
        raise SchemaChanged(f"{path} was written with results schema version {version}; this "
                            f"resnet-mc ({package_version()}) reads version {SCHEMA_VERSION}. "
                            f"{_SCHEMA_ADVICE}")
    return file.read(columns=columns)


def stored_keys(results: ResultsDir, columns: tuple[str, ...] = KEY_COLUMNS) -> set[RunKey]:
    """The values of ``columns`` (default: architecture, plant_seed, seed) of every stored row.

    Pass :func:`key_columns` of a swept study to tell its grid points apart.
    """
    table = read_runs(results, list(columns))
    values = [table.column(c).to_pylist() for c in columns]
    return set(zip(*values, strict=True))


# ------------------------------------------------------------------------------------------
# manifest and guard
# ------------------------------------------------------------------------------------------


def read_manifest(results: ResultsDir) -> dict[str, Any] | None:
    """The manifest of the results folder, or ``None`` if it has none yet."""
    try:
        return json.loads(results.manifest.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None


_SCHEMA_ADVICE = ("Rows of two schema versions are never mixed: run the study again with "
                  "--force-new (moves the old runs to <results>/<study>/superseded/), use "
                  "another --results folder, or read the old folder with the resnet-mc "
                  "version that wrote it.")


def stored_points(manifest: Mapping[str, Any]) -> set[str]:
    """The grid-point hashes a manifest records (its own hash for a study without a sweep)."""
    points = manifest.get("points")
    if isinstance(points, list):
        return {point["hash"] for point in points}
    return {manifest.get("hash")}


def check_study(results: ResultsDir, study: Study) -> int:
    """Refuse a results folder that holds another version of ``study``.

    The guard works per grid point: a study whose grid points include every grid point the
    folder records (a sweep given more values; a key newly swept over values that include
    its old setting) may run into it: its new grid points are run, the recorded ones
    resumed. Any other change is refused.

    Returns
    -------
    int
        The number of grid points of ``study`` the folder's manifest does not know yet (0
        for the same study or an empty folder).

    Raises
    ------
    SchemaChanged
        The folder was written with another :data:`SCHEMA_VERSION`.
    StudyChanged
        With every changed setting in the message and how to proceed.
    """
    manifest = read_manifest(results)
    if manifest is None:
        if batch_files(results):
            raise StudyChanged(f"{results.root} holds runs but no study.json; it was not "
                               "written by mc run. Use --force-new to move them aside.")
        return 0
    schema = manifest.get("schema", 1)
    if schema != SCHEMA_VERSION:
        raise SchemaChanged(
            f"{results.root} was written by resnet-mc {manifest.get('version', '(unknown)')} "
            f"with results schema version {schema}; this resnet-mc ({package_version()}) "
            f"writes version {SCHEMA_VERSION}: {SCHEMA_CHANGES[SCHEMA_VERSION]} "
            f"{_SCHEMA_ADVICE}")
    if manifest.get("hash") == study.hash:
        return 0
    points = {point.hash for point in study.grid_points()}
    if stored_points(manifest) <= points:
        return len(points - stored_points(manifest))
    changes = describe_changes(manifest.get("canonical", {}), study.canonical())
    listed = "\n".join(f"  {line}" for line in changes) or "  (settings differ)"
    raise StudyChanged(
        f"{study.path} differs from the study whose runs are stored in {results.root} "
        f"(hash {manifest.get('hash')} there, {study.hash} now):\n{listed}\n"
        "Runs of different settings are never mixed: rename the study (name = ...), "
        "use another --results folder, or pass --force-new to move the old runs aside."
    )


def write_manifest(results: ResultsDir, study: Study) -> None:
    """Record ``study`` as the owner of the folder (atomically).

    An existing manifest of the same study is kept. One of a study that ``study`` extends
    (:func:`check_study` let it in) is replaced; its hash is kept in ``extends``. The
    manifest lists every grid point (``points``: hash and swept values) and the
    :data:`SCHEMA_VERSION` of the rows.
    """
    old = read_manifest(results)
    if old is not None and old.get("hash") == study.hash:
        return
    results.root.mkdir(parents=True, exist_ok=True)
    manifest = {
        "study": study.name,
        "hash": study.hash,
        "schema": SCHEMA_VERSION,
        "canonical": study.canonical(),
        "points": [{"hash": point.hash, "values": point.as_dict()}
                   for point in study.grid_points()],
        "toml": study.text,
        "source": study.path,
        "version": package_version(),
        "created_at": now_utc().isoformat(),
    }
    if old is not None:
        manifest["extends"] = [*old.get("extends", []), old.get("hash")]
    temporary = results.root / ".study.json.tmp"
    temporary.write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
    os.replace(temporary, results.manifest)


def move_aside(results: ResultsDir) -> Path | None:
    """Move the stored runs and manifest to ``superseded/<stamp>-<hash>/`` (``--force-new``).

    Returns the new folder, or ``None`` if there was nothing to move.
    """
    if not results.runs.exists() and not results.manifest.exists():
        return None
    old_hash = (read_manifest(results) or {}).get("hash", "unknown")
    stamp = now_utc().strftime("%Y%m%dT%H%M%SZ")
    target = results.root / "superseded" / f"{stamp}-{old_hash}"
    target.mkdir(parents=True)
    for path in (results.runs, results.manifest):
        if path.exists():
            shutil.move(str(path), str(target / path.name))
    return target


@contextmanager
def lock(results: ResultsDir) -> Iterator[None]:
    """Hold the folder's write lock, so that two ``mc run`` never write the same study.

    Raises
    ------
    StorageError
        Another process holds it.
    """
    results.root.mkdir(parents=True, exist_ok=True)
    with open(results.root / ".lock", "w") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise StorageError(f"another mc run is writing to {results.root}; wait for it "
                               "to finish (or stop it) and run again") from None
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
