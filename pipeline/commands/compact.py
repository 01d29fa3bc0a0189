"""``mc compact STUDY``: rewrite a study's many small batch files into few large ones.

Holds the study's lock shared (refused while a plain ``mc run`` writes, so that the two never
write at once; beside parts of the study, ``mc run --part``, it runs) and the step lock, and
calls :func:`resnet_mc.pipeline.storage.compact`, which leaves the files of running parts as
they are and which a kill may interrupt anywhere without losing or doubling a run; the same
command then finishes what it left.
"""

from __future__ import annotations

from pathlib import Path

from resnet_mc.pipeline import storage
from resnet_mc.pipeline.commands.common import (
    EXIT_WRITE_FAILED,
    error,
    fail,
    load,
    results_folder,
    say,
)


def compact(study_file: Path, *, results: Path) -> None:
    """The body of ``mc compact``; its options are :func:`resnet_mc.pipeline.cli.compact`'s."""
    study = load(study_file)
    folder = results_folder(results, study)
    if not folder.root.exists():  # taking the lock would make the folder
        say(f"{study.name}: nothing to compact ({folder.root} holds no runs)")
        return
    try:
        with storage.shared_lock(folder), storage.step_lock(folder):
            summary = storage.compact(folder, study)
    except storage.StorageError as exc:
        fail(str(exc))
    except OSError as exc:
        where = f" ({exc.filename})" if exc.filename else ""
        error(f"cannot write a compacted file: {exc.strerror or exc}{where}. Every run is still "
              "stored, once: make room on the disk (or make the folder writable) and run the "
              "same command again to finish", EXIT_WRITE_FAILED)
    say(f"{study.name}: {summary}; results in {folder.runs}")
