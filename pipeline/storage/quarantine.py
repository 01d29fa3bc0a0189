"""The way out of damaged batch files: ``mc run --repair`` moves them into quarantine.

:func:`quarantine_damaged` (called under :func:`.manifest.lock`, before the runner plans)
moves every file that :func:`.integrity.inspect_batches` finds damaged to
``quarantine/<stamp>/``, each under its path in the study's folder, and writes a
``README.txt`` there saying why each was moved. The runner then runs exactly the seeds that
are missing. Nothing is deleted: of a run stored twice with identical rows one copy stays in
``runs/``, and every moved file stays readable where it went.
"""

from __future__ import annotations

import os
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from pathlib import Path

from resnet_mc.pipeline.storage.batches import fsync_dir
from resnet_mc.pipeline.storage.integrity import Damage, inspect_batches
from resnet_mc.pipeline.storage.provenance import now_utc, package_version
from resnet_mc.pipeline.storage.schema import ResultsDir


@dataclass(frozen=True)
class Quarantined:
    """What one ``--repair`` moved: the damaged files (their old paths) and where to."""

    folder: Path
    damage: tuple[Damage, ...]


def quarantine_damaged(results: ResultsDir, points: Collection[str] | None,
                       scenario: Sequence[str] = ()) -> Quarantined | None:
    """Move the damaged batch files of ``results`` to a new quarantine folder.

    Parameters
    ----------
    results : ResultsDir
    points : collection of str, optional
        The grid-point hashes the manifest records (see :func:`.integrity.inspect_batches`).
    scenario : sequence of str
        The scenario settings the study sweeps (columns of every file).

    Returns
    -------
    Quarantined or None
        ``None`` when no file is damaged (nothing is created).
    """
    damage = inspect_batches(results, points, scenario=scenario).damage
    if not damage:
        return None
    folder = _new_folder(results)
    (folder / "README.txt").write_text(_readme(results, damage), encoding="utf-8")
    for item in damage:
        target = folder / item.path.relative_to(results.root)
        target.parent.mkdir(parents=True, exist_ok=True)
        os.replace(item.path, target)
    for changed in {item.path.parent for item in damage} | {folder}:
        fsync_dir(changed)
    return Quarantined(folder, tuple(damage))


def _new_folder(results: ResultsDir) -> Path:
    """``quarantine/<UTC stamp>/``, with ``-2``, ``-3``, ... for repairs within one second."""
    stamp = now_utc().strftime("%Y%m%dT%H%M%SZ")
    n = 1
    while True:
        folder = results.quarantine / (stamp if n == 1 else f"{stamp}-{n}")
        try:
            folder.mkdir(parents=True)
            return folder
        except FileExistsError:
            n += 1


def _readme(results: ResultsDir, damage: Sequence[Damage]) -> str:
    lines = [f"{item.path.relative_to(results.root)}: {item.what}" for item in damage]
    return (f"mc run --repair (resnet-mc {package_version()}) moved these batch files here "
            f"from {results.runs} on {now_utc().isoformat()}, each under its path in the "
            "study's folder. Their rows are no longer read; mc run ran the seeds they left "
            "missing again.\n\n" + "\n".join(lines) + "\n")
