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

:mod:`.schema` holds the schema, its version, run keys, errors and :class:`ResultsDir`;
:mod:`.provenance` the version and time stamps of stored rows; :mod:`.batches` the batch
files; :mod:`.manifest` the manifest, the study guard and the lock. Callers use the names
re-exported here (``storage.read_runs``, ``storage.SCHEMA``, ...).
"""

from resnet_mc.pipeline.storage.batches import (
    batch_files,
    make_table,
    read_runs,
    remove_temporary_files,
    stored_keys,
    write_batch,
)
from resnet_mc.pipeline.storage.manifest import (
    check_study,
    lock,
    move_aside,
    read_manifest,
    stored_points,
    write_manifest,
)
from resnet_mc.pipeline.storage.provenance import now_utc, package_version
from resnet_mc.pipeline.storage.schema import (
    KEY_COLUMNS,
    META_SCHEMA_VERSION,
    META_STUDY_HASH,
    META_STUDY_TOML,
    SCHEMA,
    SCHEMA_ADVICE,
    SCHEMA_CHANGES,
    SCHEMA_VERSION,
    DamagedManifest,
    ResultsDir,
    RunKey,
    SchemaChanged,
    StorageError,
    StudyChanged,
    key_columns,
)

__all__ = [
    "KEY_COLUMNS",
    "META_SCHEMA_VERSION",
    "META_STUDY_HASH",
    "META_STUDY_TOML",
    "SCHEMA",
    "SCHEMA_ADVICE",
    "SCHEMA_CHANGES",
    "SCHEMA_VERSION",
    "ResultsDir",
    "RunKey",
    "DamagedManifest",
    "SchemaChanged",
    "StorageError",
    "StudyChanged",
    "batch_files",
    "check_study",
    "key_columns",
    "lock",
    "make_table",
    "move_aside",
    "now_utc",
    "package_version",
    "read_manifest",
    "read_runs",
    "remove_temporary_files",
    "stored_keys",
    "stored_points",
    "write_batch",
    "write_manifest",
]
