"""``mc run STUDY``: run every missing run of a study, resuming where it stopped.

Checks the options, enters the backend, calls :func:`~resnet_mc.pipeline.runner.run_study`
and says in one line how it ended: done (exit 0), interrupted (130), a worker process lost
or a batch file that could not be written (1; every batch written before is kept, the same
command runs the rest), a user's plant or reference function that raised (2: the one line
of :class:`~resnet_mc.pipeline.work.PlantFailed`, the batches written before kept), or
refused at start (2, nothing run). The architectures it leaves complete are compacted first
(``--no-compact``: not). A selection whose runs are all stored starts no worker. ``--part
K/N`` runs one part of the study (:mod:`.part`).
"""

from __future__ import annotations

import re
import signal
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import NoReturn

import typer

from resnet_mc.pipeline import backends, planning, progress, runner, storage, work
from resnet_mc.pipeline.commands.common import (
    EXIT_INTERRUPTED,
    EXIT_WORKER_LOST,
    EXIT_WRITE_FAILED,
    check_architecture,
    err,
    error,
    fail,
    load,
    results_folder,
    say,
)
from resnet_mc.pipeline.study import Study


def run(study_file: Path, *, jobs: int | None, seeds: str | None, arch: list[str] | None,
        results: Path, batch_size: int | None, quiet: bool, force_new: bool, repair: bool,
        compact: bool, backend: str, scheduler: str | None, ray_address: str | None,
        part: str | None = None) -> None:
    """The body of ``mc run``; the options are those of :func:`resnet_mc.pipeline.cli.run`."""
    if part is not None:  # one part of the study, beside the others
        from resnet_mc.pipeline.commands.part import run_part

        return run_part(study_file, part=part, jobs=jobs, seeds=seeds, arch=arch,
                        results=results, batch_size=batch_size, quiet=quiet,
                        force_new=force_new, repair=repair, compact=compact, backend=backend,
                        scheduler=scheduler, ray_address=ray_address)
    study = load(study_file)
    seed_range = study.monte_carlo.seed_range() if seeds is None else _seeds(seeds, study)
    for name in arch or []:
        check_architecture(name, study, study_file)
    selected = list(dict.fromkeys(arch)) if arch else [a.name for a in study.architectures]
    folder = results_folder(results, study)
    _interrupt_on_sigterm()
    reporter = None if quiet else progress.RichReporter(study.name, err)

    def note(line: str) -> None:
        say(f"note: {line}", error=True)

    def compacting(plan: storage.CompactionSummary) -> None:
        if not quiet:
            say(f"{study.name}: compacting {plan.files_before} batch files ({plan.rows} rows) "
                f"into {plan.files_after}…", error=True)

    options = {"seeds": seed_range, "architectures": selected, "batch_size": batch_size,
               "force_new": force_new, "repair": repair, "compact": compact,
               "reporter": reporter, "note": note, "compacting": compacting}
    with ending_in_one_line():
        if not (force_new or repair) and runner.all_stored(study, folder, seeds=seed_range,
                                                            architectures=selected):
            # Nothing to run: no backend, no worker (it would start only to be ended).
            summary = runner.run_study(study, folder, jobs=1, **options)
        else:
            work_s = planning.estimated_work_s(study, seeds=seed_range,
                                               architectures=selected)
            with backends.use_backend(backend, jobs=jobs, scheduler=scheduler,
                                      ray_address=ray_address, note=note,
                                      work_s=work_s) as workers:
                if not quiet:
                    say(f"{study.name}: {workers.description}", error=True)
                try:
                    summary = runner.run_study(study, folder, jobs=workers.count, **options)
                except workers.lost as exc:
                    _worker_lost(exc)
    _summarise(study, folder, summary)


@contextmanager
def ending_in_one_line() -> Iterator[None]:
    """How a run that stops early ends: a backend's or the results folder's refusal, or a
    plant that raised, in one line with exit 2 (:func:`fail`); an interrupt while a cluster
    starts or stops, exit 130 (nothing was lost). ``mc run`` and ``mc run --part`` both."""
    try:
        yield
    except (backends.BackendError, storage.StorageError) as exc:
        fail(str(exc))
    except work.PlantFailed as exc:
        fail(f"{exc}. The batches written before are kept; fix the function and run the same "
             "command again")
    except KeyboardInterrupt:
        say("interrupted", error=True)
        raise typer.Exit(EXIT_INTERRUPTED) from None


def _summarise(study: Study, folder: storage.ResultsDir, summary: runner.RunSummary, *,
               label: str | None = None) -> None:
    if summary.moved_aside:
        say(f"moved the old runs aside to {summary.moved_aside}")
    if summary.quarantined:
        moved = summary.quarantined
        say(f"moved {len(moved.damage)} damaged batch file(s) to {moved.folder} "
            "(README.txt there says why):")
        for item in moved.damage:
            say(f"  {item.path.relative_to(folder.root)}: {item.what}")
    if summary.new_grid_points:
        say(f"{study.path} has {summary.new_grid_points} grid point(s) more than the "
            f"runs stored in {folder.root}; running them, resuming the others")
    rate = summary.runs / summary.wall_s if summary.wall_s > 0 else 0.0
    nonfinite = (f", {summary.nonfinite} stopped at a non-finite plant f(x)"
                 if summary.nonfinite else "")
    if summary.singular:  # status gain_singular
        nonfinite += f", {summary.singular} stopped at a singular input gain g(x, t)"
    line = (f"{label or study.name}: {summary.runs} runs ({summary.diverged} diverged"
            f"{nonfinite}) in {summary.wall_s:.1f} s, {rate:.1f} runs/s; "
            f"{summary.stored_before} of {summary.selected} were already stored; results in "
            f"{folder.runs}")
    if summary.write_error is not None:
        exc = summary.write_error
        where = f" ({exc.filename})" if exc.filename else ""
        error(f"cannot write a batch file: {exc.strerror or exc}{where}; the run stopped. Every "
              f"batch written before is kept ({summary.runs} runs this time) and none is left "
              "half-written: make room on the disk (or make the folder writable) and run the "
              "same command again to run the rest", EXIT_WRITE_FAILED)
    if summary.compact_interrupted:
        say(f"interrupted while compacting — {line}. Every run is stored; run the same "
            "command again (or mc compact) to finish the compaction.", error=True)
        raise typer.Exit(EXIT_INTERRUPTED)
    if summary.interrupted:
        say(f"interrupted — {line}. Run the same command again to resume.", error=True)
        raise typer.Exit(EXIT_INTERRUPTED)
    if summary.compacted is not None and (summary.compacted.files_before
                                          or summary.compacted.superseded):
        say(f"{study.name}: {summary.compacted}")
    if summary.compact_error is not None:
        exc = summary.compact_error
        say(f"note: the batch files were not compacted ({exc.strerror or exc}); every run is "
            "kept as it was; mc compact does it later", error=True)
    say(line)


def _seeds(text: str, study: Study) -> range:
    """``--seeds A:B``: the study's seeds A to B-1, refused unless a non-empty part of them."""
    first, sep, last = text.partition(":")
    try:
        if not sep:
            raise ValueError
        lo, hi = int(first), int(last)
    except ValueError:
        fail(f"--seeds {text!r}: expected A:B (seeds A to B-1), e.g. --seeds 0:100")
    full = study.monte_carlo.seed_range()
    if not (full.start <= lo < hi <= full.stop):
        fail(f"--seeds {lo}:{hi} is not a non-empty part of the study's seeds "
             f"{full.start}:{full.stop}")
    return range(lo, hi)


def _interrupt_on_sigterm() -> None:
    def handler(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)


def _worker_lost(exc: BaseException) -> NoReturn:
    error(f"a worker process was lost under a batch ({type(exc).__name__}: {_why_lost(exc)}). "
          "Every batch written before is kept; run the same command again to run the rest.",
          EXIT_WORKER_LOST)


def _why_lost(exc: BaseException) -> str:
    """loky's exit codes of the lost workers, or the first line of the error."""
    text = str(exc).strip()
    codes = re.search(r"exit codes of the workers are (\{[^}]*\})", text)
    if codes:
        return f"exit codes {codes.group(1)}"
    return text.splitlines()[0] if text else "no detail"
