"""Results on disk: the Parquet schema, atomic batch files, their checks, the manifest, the lock.

Layout of one study's results folder::

    <results>/<study>/
        study.json                       manifest: canonical study, hash, TOML text
        runs/architecture=<name>/*.parquet   one file per finished batch (hive partitioning:
                                         the architecture is the folder's, not a column)
        superseded/<stamp>-<hash>/       old runs and manifest moved aside by --force-new
        quarantine/<stamp>/              damaged batch files moved aside by --repair
        .lock                            the study lock: held by the one plain ``mc run``
                                         writing here (its pid), shared by parts
        .parts/K-of-N.lock, steps.lock   the parts' locks (:mod:`.locks`)

Only the parent processes (one ``mc run``, or one per part) write, and only whole files: a
batch is written to a hidden temporary file in the same folder, flushed to disk and renamed
into place, so a reader (and resume) sees a batch completely or not at all. Readers skip
names starting with ``.``.

:mod:`.schema` holds the schema, its version, run keys, errors and :class:`ResultsDir`;
:mod:`.provenance` the version and time stamps of stored rows; :mod:`.batches` writes and
lists the batch files; :mod:`.integrity` checks them (readable, of this schema and study, no
run twice); :mod:`.reading` reads rows back through those checks; :mod:`.quarantine` moves
damaged files aside (``--repair``); :mod:`.manifest` holds the manifest and the study guard,
:mod:`.locks` the locks; :mod:`.compaction` rewrites a folder's many small batch files into
few large ones. Callers use the names re-exported here (``storage.read_runs``, ...).
"""

from resnet_mc.pipeline.storage.batches import (
    batch_files,
    make_table,
    remove_if_unused,
    remove_temporary_files,
    write_batch,
)
from resnet_mc.pipeline.storage.compaction import (
    CompactionSummary,
    compact,
    plan_compaction,
)
from resnet_mc.pipeline.storage.integrity import (
    RUN_COLUMNS,
    Damage,
    Inspection,
    inspect_batches,
)
from resnet_mc.pipeline.storage.locks import (
    Holder,
    Part,
    PartLock,
    PartState,
    Writer,
    check_parts,
    lock,
    part_lock,
    part_states,
    running_parts,
    running_writer,
    shared_lock,
    stale_writer,
    step_lock,
    tag_of,
)
from resnet_mc.pipeline.storage.manifest import (
    check_study,
    move_aside,
    read_manifest,
    recorded_points,
    recorded_scenario,
    stored_points,
    stored_scenario,
    write_manifest,
)
from resnet_mc.pipeline.storage.provenance import now_utc, package_version
from resnet_mc.pipeline.storage.quarantine import Quarantined, quarantine_damaged
from resnet_mc.pipeline.storage.reading import read_runs, stored_keys
from resnet_mc.pipeline.storage.schema import (
    FILE_SCHEMA,
    KEY_COLUMNS,
    META_ARCHITECTURE,
    META_COVERS,
    META_SCHEMA_VERSION,
    META_STUDY_HASH,
    META_STUDY_TOML,
    PARTITION_COLUMNS,
    SCHEMA,
    SCHEMA_ADVICE,
    SCHEMA_CHANGES,
    SCHEMA_VERSION,
    DamagedBatches,
    DamagedManifest,
    ResultsDir,
    RunKey,
    SchemaChanged,
    StorageError,
    StudyChanged,
    file_schema,
    file_table,
    key_columns,
    row_schema,
    row_table,
)

__all__ = [
    "FILE_SCHEMA",
    "KEY_COLUMNS",
    "META_ARCHITECTURE",
    "META_COVERS",
    "META_SCHEMA_VERSION",
    "META_STUDY_HASH",
    "META_STUDY_TOML",
    "PARTITION_COLUMNS",
    "RUN_COLUMNS",
    "SCHEMA",
    "SCHEMA_ADVICE",
    "SCHEMA_CHANGES",
    "SCHEMA_VERSION",
    "CompactionSummary",
    "Damage",
    "DamagedBatches",
    "Holder",
    "DamagedManifest",
    "Inspection",
    "Part",
    "PartLock",
    "PartState",
    "Quarantined",
    "ResultsDir",
    "RunKey",
    "SchemaChanged",
    "StorageError",
    "StudyChanged",
    "Writer",
    "batch_files",
    "check_parts",
    "check_study",
    "compact",
    "file_schema",
    "file_table",
    "inspect_batches",
    "key_columns",
    "lock",
    "make_table",
    "move_aside",
    "now_utc",
    "package_version",
    "part_lock",
    "part_states",
    "plan_compaction",
    "quarantine_damaged",
    "read_manifest",
    "read_runs",
    "recorded_points",
    "recorded_scenario",
    "remove_if_unused",
    "remove_temporary_files",
    "row_schema",
    "row_table",
    "running_parts",
    "running_writer",
    "shared_lock",
    "stale_writer",
    "step_lock",
    "stored_keys",
    "stored_points",
    "stored_scenario",
    "tag_of",
    "write_batch",
    "write_manifest",
]
