"""``mc run STUDY --part K/N``: run part K of N of a study beside the other parts.

Checks ``K/N`` and the options a part cannot take (``--seeds``, ``--arch``: it is its share
of the whole study; ``--force-new``, ``--repair``: they change every part's files), then
calls :func:`~resnet_mc.pipeline.part_runner.run_part` in the backend and says how it ended
as ``mc run`` does (the same exit statuses), with a line on the study: the parts still
running, or that every run is stored (and compacted by this part), or which parts have runs
missing. A part whose runs are all stored starts no worker.
"""

from __future__ import annotations

from pathlib import Path

from resnet_mc.pipeline import backends, part_runner, progress, storage
from resnet_mc.pipeline.commands.common import (
    err,
    fail,
    load,
    results_folder,
    say,
)
from resnet_mc.pipeline.commands.run import (
    _interrupt_on_sigterm,
    _summarise,
    _worker_lost,
    ending_in_one_line,
)
from resnet_mc.pipeline.study import Study


def run_part(study_file: Path, *, part: str, jobs: int | None, seeds: str | None,
             arch: list[str] | None, results: Path, batch_size: int | None, quiet: bool,
             force_new: bool, repair: bool, compact: bool, backend: str,
             scheduler: str | None, ray_address: str | None) -> None:
    """The body of ``mc run --part``; the options are :func:`resnet_mc.pipeline.cli.run`'s."""
    study = load(study_file)
    try:
        which = storage.Part.parse(part)
    except ValueError as exc:
        fail(str(exc))
    for flag, given in (("--seeds", seeds is not None), ("--arch", bool(arch))):
        if given:
            fail(f"--part {which} runs its share of every run of the study; it cannot be "
                 f"combined with {flag}: use one or the other")
    for flag, given in (("--force-new", force_new), ("--repair", repair)):
        if given:
            fail(f"{flag} changes the files of every part, so it cannot be combined with "
                 f"--part: run mc run {study_file} {flag} (no --part) while no part runs, "
                 "then start the parts")
    folder = results_folder(results, study)
    _interrupt_on_sigterm()
    reporter = None if quiet else progress.RichReporter(f"{study.name} part {which}", err)

    def note(line: str) -> None:
        say(f"note: {line}", error=True)

    def compacting(plan: storage.CompactionSummary) -> None:
        if not quiet:
            say(f"{study.name}: every run is stored; compacting {plan.files_before} batch "
                f"files ({plan.rows} rows) into {plan.files_after}…", error=True)

    options = {"batch_size": batch_size, "compact": compact, "reporter": reporter,
               "note": note, "compacting": compacting}
    with ending_in_one_line():
        if part_runner.part_stored(study, folder, which):
            summary = part_runner.run_part(study, folder, which, jobs=1, **options)
        else:
            with backends.use_backend(backend, jobs=jobs, scheduler=scheduler,
                                      ray_address=ray_address, note=note) as workers:
                if not quiet:
                    say(f"{study.name} part {which}: {workers.description}", error=True)
                try:
                    summary = part_runner.run_part(study, folder, which, jobs=workers.count,
                                                   **options)
                except workers.lost as exc:
                    _worker_lost(exc)
    _summarise(study, folder, summary, label=f"{study.name} part {which}")
    _study_line(study, summary)


def _study_line(study: Study, summary: part_runner.PartSummary) -> None:
    """Where the study stands once this part ended."""
    if summary.running:
        listed = ", ".join(f"{part} ({holder or 'starting'})"
                           for part, holder in sorted(summary.running.items()))
        say(f"{study.name}: parts still running: {listed}; the last to end compacts the study")
    elif summary.progress is not None:
        missing = [p for p in summary.progress if p.missing]
        if not missing:
            say(f"{study.name}: every run of the study is stored")
        else:
            listed = ", ".join(f"{p.part} ({p.missing} of {p.total})" for p in missing)
            say(f"{study.name}: runs missing in parts {listed}; run them with "
                f"mc run {study.path} --part K/{summary.part.n} (mc status lists them)")
