"""Running one part of a study (``mc run STUDY --part K/N``) beside the other parts.

Parts of one study run at once on one results folder, each a separate process (a Slurm
array's tasks), with no driver between them: each writes its own batch files, tagged with
its part (:func:`.storage.locks.tag_of`). :func:`run_part`:

1. holds the study lock shared (refused while a plain ``mc run`` runs the whole study);
2. under the step lock: the study guard (:func:`storage.check_study`), the running parts
   (same split, same study: :func:`storage.check_parts`), the folder writable, its own part
   lock (a second process of the part is refused, naming the first), the manifest, and the
   removal of its own unfinished temporary files (a killed earlier process of the part);
3. reads what is stored (the integrity pass), plans the missing runs of its part
   (:class:`.parts.PartRuns`) and runs them as ``mc run`` does (:func:`.runner._run_tasks`);
4. under the step lock again: lets its part lock go and, if no other part is running and
   every run of the study is stored, compacts the study: the part that completes the study
   compacts it, once.

It reads other parts' files (as every reader does, through the integrity pass) but never
moves or deletes one.
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass, field
from typing import cast

import numpy as np

from resnet_mc.pipeline import storage
from resnet_mc.pipeline.parts import PartProgress, PartRuns, part_of_rows, part_progress, split
from resnet_mc.pipeline.planning import BatchTask, plan
from resnet_mc.pipeline.progress import DIVERGED, PLANT_NONFINITE, Reporter, encoded
from resnet_mc.pipeline.runner import RunSummary, _run_tasks
from resnet_mc.pipeline.storage import Part, ResultsDir
from resnet_mc.pipeline.storage.batches import check_writable, not_writable
from resnet_mc.pipeline.study import Study


@dataclass
class PartSummary(RunSummary):
    """What one ``mc run --part`` did; ``selected`` and the counts are the part's."""

    part: Part = Part(0, 1)
    #: The other parts running when it ended (it then compacted nothing).
    running: dict[Part, storage.Holder | None] = field(default_factory=dict)
    #: Each part's progress when it ended, where no other part was running.
    progress: list[PartProgress] | None = None


def run_part(study: Study, results: ResultsDir, part: Part, *, jobs: int,
             batch_size: int | None = None, compact: bool = True,
             reporter: Reporter | None = None, note: Callable[[str], None] | None = None,
             compacting: Callable[[storage.CompactionSummary], None] | None = None
             ) -> PartSummary:
    """Run the missing runs of ``part`` of ``study`` (see the module's text).

    Raises
    ------
    storage.StorageError
        A plain ``mc run`` holds the folder, the part is running already, parts of another
        split or study run, the study changed (:class:`storage.StudyChanged`), or a batch
        file is damaged; nothing of the part was run.
    storage.batches.NotWritable
        The folder cannot be written; nothing was run.
    """
    summary = PartSummary(part=part)
    names = [a.name for a in study.architectures]
    with ExitStack() as held:
        try:
            held.enter_context(storage.shared_lock(results))
            with storage.step_lock(results):
                summary.new_grid_points = storage.check_study(results, study, batches=False)
                storage.check_parts(results, part, study.hash)
                check_writable(results, names)
                mine = held.enter_context(storage.part_lock(results, part, study.hash))
                storage.write_manifest(results, study)
                leftovers = storage.remove_temporary_files(results, only=part.tag)
            tasks = _prepare(study, results, part, summary, batch_size=batch_size, jobs=jobs)
        except OSError as exc:
            raise not_writable(exc, results.root) from exc
        if note and (mine.previous is not None or leftovers):
            note(_stale_note(part, mine.previous, leftovers))
        _run_tasks(study, results, tasks, summary, jobs=jobs, reporter=reporter, tag=part.tag)
        if not summary.interrupted and summary.write_error is None:
            _end(study, results, summary, mine, compact=compact, compacting=compacting)
    return summary


def _prepare(study: Study, results: ResultsDir, part: Part, summary: PartSummary, *,
             batch_size: int | None, jobs: int) -> list[BatchTask]:
    """The tasks of the part's missing runs (read under its part lock, so that no process
    of the part writes meanwhile), and its counts in ``summary``."""
    keys = storage.key_columns(study)
    stored = storage.read_runs(results, [*keys, "status"])
    done = set(zip(*(stored.column(c).to_pylist() for c in keys), strict=True))
    parts = split(study, part.n)
    # plan() asks only `key in done`: the stored runs and every other part's are done.
    tasks = plan(study, seeds=study.monte_carlo.seed_range(),
                 architectures=[a.name for a in study.architectures],
                 done=cast(set, PartRuns(parts, part.k, done)), batch_size=batch_size,
                 jobs=jobs)
    summary.selected = int(parts.sizes()[part.k])
    summary.stored_before = summary.selected - sum(len(task.seeds) for task in tasks)
    mine = part_of_rows(parts, stored, study.grid_columns) == part.k
    codes, values = encoded(stored.column("status"))
    summary.stored_diverged, summary.stored_nonfinite = (
        int(np.count_nonzero(codes[mine] == values.index(name))) if name in values else 0
        for name in (DIVERGED, PLANT_NONFINITE))
    return tasks


def _end(study: Study, results: ResultsDir, summary: PartSummary, mine: storage.PartLock, *,
         compact: bool,
         compacting: Callable[[storage.CompactionSummary], None] | None) -> None:
    """Let the part lock go; the last part to end, finding every run stored, compacts."""
    with storage.step_lock(results):
        mine.release()
        summary.running = storage.running_parts(results)
        if summary.running:
            return
        summary.progress = stored_progress(study, results, summary.part.n)
        if not compact or any(p.missing for p in summary.progress):
            return
        try:
            summary.compacted = storage.compact(results, study, None, compacting)
        except OSError as exc:  # crash-safe: the batch files stay as they were
            summary.compact_error = exc
        except KeyboardInterrupt:  # as safe: each step leaves every run stored once
            summary.interrupted = summary.compact_interrupted = True


def stored_progress(study: Study, results: ResultsDir, n: int) -> list[PartProgress]:
    """Each of the ``n`` parts' stored and total runs, from the folder (the integrity pass)."""
    columns = [*study.grid_columns, "architecture", "plant_seed", "seed"]
    return part_progress(study, storage.read_runs(results, columns), n)


def part_stored(study: Study, results: ResultsDir, part: Part) -> bool:
    """Whether every run of ``part`` is stored (False where the folder cannot be read:
    :func:`run_part` then says why), so that ``mc run --part`` of a done part starts no
    worker."""
    if not results.manifest.exists():
        return False
    try:
        return stored_progress(study, results, part.n)[part.k].missing == 0
    except storage.StorageError:
        return False


def missing_parts(study: Study, results: ResultsDir) -> list[PartProgress]:
    """The parts with runs missing, of every split whose parts ran on the folder (a part
    lock file of each); none where no part ever ran."""
    splits = sorted({state.part.n for state in storage.part_states(results)})
    return [p for n in splits for p in stored_progress(study, results, n) if p.missing]


def missing_parts_note(study: Study, results: ResultsDir) -> str | None:
    """The sentence ``mc report`` prints of a study whose parts have runs missing; ``None``
    where none has (or no part ran, or the folder cannot be read: the report says why)."""
    try:
        missing = missing_parts(study, results)
    except storage.StorageError:
        return None
    if not missing:
        return None
    listed = ", ".join(f"{p.part} ({p.missing} of {p.total} runs)" for p in missing)
    return (f"{study.name} is incomplete: parts {listed} have runs missing; this report is of "
            f"the runs stored so far. Run them with mc run {study.path} --part K/N")


def _stale_note(part: Part, previous: storage.Holder | None, leftovers: int) -> str:
    who = f"an earlier process of part {part}" if previous is None else \
        f"the last process of part {part} ({previous})"
    files = f"; its {leftovers} unfinished temporary file(s) were removed" if leftovers else ""
    return (f"{who} ended without finishing (it was killed){files}; every batch it wrote is "
            "kept, and this run runs the rest")
