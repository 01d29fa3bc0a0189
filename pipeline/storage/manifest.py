"""Who owns a results folder: the study manifest and the guard against mixed settings.

``study.json`` records the study whose runs the folder holds (canonical settings, hash,
grid points, TOML text, :data:`~resnet_mc.pipeline.storage.schema.SCHEMA_VERSION`).
:func:`check_study` refuses a study that would mix its runs with another version's, and a
folder with damaged batch files (:mod:`.integrity`); :func:`move_aside` clears the folder
for ``--force-new``. Who may write meanwhile is :mod:`.locks`'.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from resnet_mc.pipeline.storage.batches import batch_files, fsync_dir
from resnet_mc.pipeline.storage.integrity import inspect_batches
from resnet_mc.pipeline.storage.provenance import now_utc, package_version
from resnet_mc.pipeline.storage.schema import (
    SCHEMA_ADVICE,
    SCHEMA_CHANGES,
    SCHEMA_VERSION,
    DamagedManifest,
    ResultsDir,
    SchemaChanged,
    StudyChanged,
)
from resnet_mc.pipeline.study import Study, describe_changes


def read_manifest(results: ResultsDir) -> dict[str, Any] | None:
    """The manifest of the results folder, or ``None`` if it has none yet.

    Raises
    ------
    DamagedManifest
        ``study.json`` is there but is not the JSON object ``mc run`` writes (a truncated
        copy, an edited file); the message names it and the ways out. Nothing is changed.
    """
    try:
        text = results.manifest.read_bytes()
    except FileNotFoundError:
        return None
    try:
        manifest = json.loads(text.decode("utf-8"))
        if not isinstance(manifest, dict) or not isinstance(manifest.get("hash"), str):
            raise ValueError("not the object mc run writes (no study hash)")
    except ValueError as exc:  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        raise DamagedManifest(
            f"{results.manifest} is damaged ({len(text)} bytes; {exc}), so the study its "
            "runs belong to is unknown. The runs are untouched: restore study.json from a "
            "copy of the folder, or use --force-new to move the runs aside and start over."
        ) from None
    return manifest


def stored_points(manifest: Mapping[str, Any]) -> set[str]:
    """The grid-point hashes a manifest records (its own hash for a study without a sweep)."""
    points = manifest.get("points")
    if isinstance(points, list):
        return {point["hash"] for point in points}
    return {manifest.get("hash")}


def recorded_points(results: ResultsDir) -> set[str] | None:
    """The grid-point hashes the folder's manifest records; ``None`` if it has none yet."""
    manifest = read_manifest(results)
    return None if manifest is None else stored_points(manifest)


def stored_scenario(manifest: Mapping[str, Any] | None) -> tuple[str, ...]:
    """The swept scenario settings whose columns a manifest's rows have (none if it records
    none: every study without them, and every manifest written before they existed)."""
    return () if manifest is None else tuple(sorted(manifest.get("scenario_columns", ())))


def recorded_scenario(results: ResultsDir) -> tuple[str, ...]:
    """:func:`stored_scenario` of the folder's manifest."""
    return stored_scenario(read_manifest(results))


def check_study(results: ResultsDir, study: Study, *, batches: bool = True) -> int:
    """Refuse a results folder that holds another version of ``study``.

    The guard works per grid point: a study whose grid points include every grid point the
    folder records (a sweep given more values; a key newly swept over values that include
    its old setting, unless it is a scenario setting, whose column the stored rows lack) may
    run into it: its new grid points are run, the recorded ones resumed. Any other change is
    refused. With ``batches``, every batch file is checked too
    (:func:`.integrity.inspect_batches`: footer and run columns).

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
    DamagedBatches
        With ``batches``: a damaged batch file (a :class:`StudyChanged`).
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
            f"{SCHEMA_ADVICE}")
    points = {point.hash for point in study.grid_points()}
    if manifest.get("hash") != study.hash and not stored_points(manifest) <= points:
        changes = describe_changes(manifest.get("canonical", {}), study.canonical())
        listed = "\n".join(f"  {line}" for line in changes) or "  (settings differ)"
        raise StudyChanged(
            f"{study.path} differs from the study whose runs are stored in {results.root} "
            f"(hash {manifest.get('hash')} there, {study.hash} now):\n{listed}\n"
            "Runs of different settings are never mixed: rename the study (name = ...), "
            "use another --results folder, or pass --force-new to move the old runs aside."
        )
    swept, stored = study.extra_columns, stored_scenario(manifest)
    if swept != stored and batch_files(results):
        raise StudyChanged(
            f"{study.path} sweeps {_settings(swept)}; the runs stored in {results.root} "
            f"were run sweeping {_settings(stored)}. The rows of a study have a column for "
            "each scenario setting it sweeps, so the two are never mixed: use another "
            "--results folder, or pass --force-new to move the old runs aside.")
    if batches:
        inspect_batches(results, stored_points(manifest), scenario=stored).intact()
    return 0 if manifest.get("hash") == study.hash else len(points - stored_points(manifest))


def _settings(names: tuple[str, ...]) -> str:
    return "no scenario setting" if not names else "the scenario setting(s) " + ", ".join(names)


def write_manifest(results: ResultsDir, study: Study) -> None:
    """Record ``study`` as the owner of the folder (atomically).

    An existing manifest of the same study is kept. One of a study that ``study`` extends
    (:func:`check_study` let it in) is replaced; its hash is kept in ``extends``. The
    manifest lists every grid point (``points``: hash and swept values) and the
    :data:`SCHEMA_VERSION` of the rows.
    """
    old = read_manifest(results)
    if (old is not None and old.get("hash") == study.hash
            and stored_scenario(old) == study.extra_columns):
        return
    results.root.mkdir(parents=True, exist_ok=True)
    manifest = {
        "study": study.name,
        "hash": study.hash,
        "schema": SCHEMA_VERSION,
        "canonical": study.canonical(),
        "points": [{"hash": point.hash, "values": point.as_dict()}
                   for point in study.grid_points()],
        "scenario_columns": list(study.extra_columns),
        "toml": study.text,
        "source": study.path,
        "version": package_version(),
        "created_at": now_utc().isoformat(),
    }
    if old is not None:
        manifest["extends"] = [*old.get("extends", []), old.get("hash")]
    temporary = results.root / ".study.json.tmp"
    try:
        with open(temporary, "w", encoding="utf-8") as sink:
            sink.write(json.dumps(manifest, indent=2) + "\n")
            sink.flush()
            os.fsync(sink.fileno())  # on disk before the rename, like a batch file
        os.replace(temporary, results.manifest)
    finally:
        temporary.unlink(missing_ok=True)
    fsync_dir(results.root)


def move_aside(results: ResultsDir) -> Path | None:
    """Move the stored runs and manifest to ``superseded/<stamp>-<hash>/`` (``--force-new``).

    Returns the new folder, or ``None`` if there was nothing to move.
    """
    if not results.runs.exists() and not results.manifest.exists():
        return None
    try:
        old_hash = (read_manifest(results) or {}).get("hash", "unknown")
    except DamagedManifest:
        old_hash = "damaged"
    stamp = now_utc().strftime("%Y%m%dT%H%M%SZ")
    target = results.root / "superseded" / f"{stamp}-{old_hash}"
    target.mkdir(parents=True)
    for path in (results.runs, results.manifest):
        if path.exists():
            shutil.move(str(path), str(target / path.name))
    return target
