"""Running a study: the batches :mod:`.planning` plans, run with joblib, written as they end.

Three layers, as elsewhere in the project:

- :func:`.work.run_batch` is one unit of work, done by a worker: draw the batch's initial
  weights and call :func:`resnet_mc.kernels.simulate` once with ``theta0`` of shape (B, P)
  for a :class:`~.planning.BatchTask`; the kernels are imported (and their cached machine
  code loaded) once per worker process. It lives in :mod:`.work`, which imports nothing of
  this module's (Parquet, the progress display), so that workers start sooner.
- :func:`execute` hands the tasks to ``joblib.Parallel``. The backend is whatever the
  surrounding ``joblib.parallel_config`` says (loky processes by default).
- :func:`run_study` is the orchestrator in the parent: guard the results folder, skip what
  is stored, write each finished batch as one Parquet file, report progress to a
  :class:`~resnet_mc.pipeline.progress.Reporter` (the display lives in that module), and
  compact the folders of the architectures it leaves complete.

A folder it cannot write is refused before anything runs (:class:`NotWritable`); a batch it
cannot write (a full disk) stops the run, keeping every batch written before
(``RunSummary.write_error``). A user's function that raised in a batch
(:class:`~.work.PlantFailed`) stops it too, keeping the batches written before; a folder
this run made and stored nothing in is removed again. One part of a study
(``mc run --part K/N``) runs in :mod:`.part_runner`, with this module's batch loop.
:func:`all_stored` tells, reading what ``mc status`` reads, whether a selection has anything
left to run, so that ``mc run`` of a complete study starts no worker.
"""

from __future__ import annotations

import os
import time
import warnings
from collections.abc import Callable, Generator, Iterable, Sequence
from contextlib import ExitStack
from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa

from resnet_mc.kernels.vocabulary import GAIN_SINGULAR as GAIN_SINGULAR_CODE
from resnet_mc.pipeline import storage
from resnet_mc.pipeline.planning import BatchTask, completed_by, plan
from resnet_mc.pipeline.progress import (
    DIVERGED,
    GAIN_SINGULAR,
    OK,
    PLANT_NONFINITE,
    Reporter,
    encoded,
)
from resnet_mc.pipeline.storage import ResultsDir
from resnet_mc.pipeline.storage.batches import NotWritable as NotWritable  # runner's name too
from resnet_mc.pipeline.storage.batches import check_writable, not_writable
from resnet_mc.pipeline.study import Study
from resnet_mc.pipeline.study.distributions import drawn_values
from resnet_mc.pipeline.work import BatchResult, PlantFailed, run_batch


def execute(tasks: Iterable[BatchTask], jobs: int) -> Generator[BatchResult, None, None]:
    """Run ``tasks`` on ``jobs`` workers, yielding each batch as soon as it is done.

    The joblib backend comes from the context (``joblib.parallel_config``); by default, loky
    processes, which are reused from batch to batch, so each compiles (loads) the kernels
    once. The first ``2 * jobs`` tasks are sent to the workers when this is called, not when
    the first result is asked for. With ``jobs = 1`` the batches run in this process, one
    per result asked for.
    """
    driver = os.getpid()
    if jobs == 1:  # as joblib would run them, without loading it (≈ 50 ms of a first batch)
        return (run_batch(task, driver_pid=driver) for task in tasks)
    import joblib  # here: a run with nothing left to run never loads it

    parallel = joblib.Parallel(n_jobs=jobs, return_as="generator_unordered", batch_size=1,
                               pre_dispatch="2*n_jobs")
    return parallel(joblib.delayed(run_batch)(task, driver_pid=driver) for task in tasks)


def batch_columns(study: Study, result: BatchResult) -> dict[str, Any]:
    """The result rows of one batch, column by column (see :data:`storage.SCHEMA`).

    The setting columns are the settings the batch ran with (its task's), and
    ``study_hash`` is the hash of its grid point.
    """
    task, m = result.task, result.metrics
    size = len(task.seeds)
    controller = task.architecture.controller

    def repeat(value: Any) -> list[Any]:
        return [value] * size

    return {
        "study": repeat(study.name),
        "architecture": repeat(task.architecture.name),
        "plant_seed": repeat(task.plant_seed),
        "seed": np.asarray(task.seeds, dtype=np.int64),
        "dt": np.full(size, task.simulation.dt),
        "t_final": np.full(size, task.simulation.t_final),
        "adaptation": repeat(controller.adaptation),
        **{k: np.full(size, getattr(controller, k), dtype=np.float64)
           for k in ("sigma_e", "sigma_s", "gamma", "sigma_theta")},
        "gradient_layout": repeat(controller.gradient_layout),
        "weight_init": np.full(size, task.weight_init),
        "q": np.full(size, task.cost.q),
        "r": np.full(size, task.cost.r),
        **{k: np.asarray(m[k], dtype=np.float64) for k in (
            "cost", "e_rms", "f_tilde_rms", "u_rms", "e_final", "e_tail_max", "t_end")},
        "status": run_statuses(m).tolist(),
        "steps": np.asarray(m["steps"], dtype=np.int64),
        "wall_s": np.full(size, result.wall_s / size),
        "study_hash": repeat(study.grid_points()[task.point].hash),
        "version": repeat(storage.package_version()),
        "created_at": repeat(storage.now_utc()),
        **{key: np.full(size, value, dtype=np.float64)  # a swept scenario setting
           for key, value in study.grid_points()[task.point].values
           if key in study.extra_columns},
        **{key: np.full(size, value, dtype=np.float64)  # a drawn plant parameter, x0_i
           for key, value in drawn_values(study.grid_points()[task.point].study.plant,
                                          task.plant).items()},
    }


def run_statuses(metrics: dict[str, np.ndarray]) -> np.ndarray:
    """Each run's ``status`` (:data:`~.progress.STATUSES`) from the kernels' metrics."""
    fault = np.asarray(metrics["plant_fault"])
    return np.where(np.asarray(metrics["diverged"], dtype=bool), DIVERGED,
                    np.where(fault == GAIN_SINGULAR_CODE, GAIN_SINGULAR,
                             np.where(fault != 0, PLANT_NONFINITE, OK)))


# ------------------------------------------------------------------------------------------
# orchestration
# ------------------------------------------------------------------------------------------


@dataclass
class RunSummary:
    """What one ``mc run`` did.

    ``write_error`` is the error that stopped the run when a batch file could not be
    written (a full disk): every batch written before it is kept, none is partial.
    """

    selected: int = 0
    stored_before: int = 0
    #: Of the ``stored_before`` runs: diverged, and stopped at a non-finite plant.
    stored_diverged: int = 0
    stored_nonfinite: int = 0
    runs: int = 0
    diverged: int = 0
    #: Runs of this command whose plant returned a non-finite f(x) (status plant_nonfinite).
    nonfinite: int = 0
    #: Runs of this command stopped at a singular input gain (status gain_singular).
    singular: int = 0
    wall_s: float = 0.0
    interrupted: bool = False
    moved_aside: str | None = None
    new_grid_points: int = 0
    quarantined: storage.Quarantined | None = None
    write_error: OSError | None = None
    #: The compaction of the architectures whose runs this run left all stored, or why it
    #: could not be written (the batch files then stay as they are).
    compacted: storage.CompactionSummary | None = None
    compact_error: OSError | None = None
    #: A Ctrl-C stopped the compaction (every run is stored; the next one finishes it).
    compact_interrupted: bool = False


def run_study(study: Study, results: ResultsDir, *, jobs: int, seeds: range | None = None,
              architectures: Sequence[str] | None = None, batch_size: int | None = None,
              force_new: bool = False, repair: bool = False, compact: bool = True,
              reporter: Reporter | None = None,
              note: Callable[[str], None] | None = None,
              compacting: Callable[[storage.CompactionSummary], None] | None = None
              ) -> RunSummary:
    """Run every missing run of ``study`` (or of the selected seeds and architectures).

    Parameters
    ----------
    study : Study
    results : ResultsDir
        The study's results folder.
    jobs : int
        Worker processes.
    seeds : range, optional
        A part of the study's seeds (default: all).
    architectures : sequence of str, optional
        Names of the architectures to run (default: all).
    batch_size : int, optional
        Seeds per batch (default: :func:`.planning.auto_batch_size`).
    force_new : bool
        Move stored runs of a different version of the study aside instead of refusing.
    repair : bool
        Move damaged batch files to quarantine (:func:`storage.quarantine_damaged`) instead
        of refusing them; their missing seeds are run with the others.
    compact : bool
        At the end of a run that was neither interrupted nor stopped by a write error,
        compact (:func:`storage.compact`) the folders of the architectures whose every run
        is then stored: a complete study ends as a few large files.
    reporter : Reporter, optional
    note : callable, optional
        Told, before the runs start, in a sentence for the user, what this run found of an
        earlier one that was killed (its lock, its unfinished temporary files).
    compacting : callable, optional
        Told what the compaction will do before it starts (:func:`storage.compact`).

    Returns
    -------
    RunSummary
        ``interrupted`` is set when a KeyboardInterrupt stopped the run, ``write_error``
        when a batch could not be written; every batch written before is complete, the
        batches in flight are lost.

    Raises
    ------
    storage.StudyChanged
        The folder holds runs of another version of the study (and not ``force_new``), or
        damaged batch files (:class:`storage.DamagedBatches`, and not ``repair``); nothing
        was changed.
    NotWritable
        The folder (or a partition folder of the selected architectures) cannot be written;
        nothing was run.
    storage.StorageError
        Another ``mc run`` holds the folder.
    PlantFailed
        A user's function raised in a batch: the batches written before are kept; a folder
        that did not exist before and holds no run is removed.
    """
    summary = RunSummary()
    seeds = study.monte_carlo.seed_range() if seeds is None else seeds
    names = [a.name for a in study.architectures] if architectures is None else architectures
    stale = storage.stale_writer(results)
    made = not results.root.exists()
    try:
        _run_locked(study, results, summary, seeds=seeds, names=names, batch_size=batch_size,
                    jobs=jobs, force_new=force_new, repair=repair, compact=compact,
                    reporter=reporter, note=note, compacting=compacting, stale=stale)
    except PlantFailed:
        if made and summary.runs == 0:
            storage.remove_if_unused(results)
        raise
    return summary


def _run_locked(study: Study, results: ResultsDir, summary: RunSummary, *, seeds: range,
                names: Sequence[str], batch_size: int | None, jobs: int, force_new: bool,
                repair: bool, compact: bool, reporter: Reporter | None,
                note: Callable[[str], None] | None,
                compacting: Callable[[storage.CompactionSummary], None] | None,
                stale: int | None) -> None:
    """:func:`run_study`'s work, under the folder's lock."""
    with ExitStack() as held:
        try:
            held.enter_context(storage.lock(results))
            tasks, leftovers, complete = _prepare(
                study, results, summary, seeds=seeds, names=names, batch_size=batch_size,
                jobs=jobs, force_new=force_new, repair=repair)
        except OSError as exc:
            raise not_writable(exc, results.root) from exc
        if note and (stale is not None or leftovers):
            note(_stale_note(stale, leftovers))
        _run_tasks(study, results, tasks, summary, jobs=jobs, reporter=reporter)
        if compact and complete and not summary.interrupted and summary.write_error is None:
            try:
                summary.compacted = storage.compact(results, study, complete, compacting)
            except OSError as exc:  # crash-safe: the batch files stay as they were
                summary.compact_error = exc
            except KeyboardInterrupt:  # as safe: each step leaves every run stored once
                summary.interrupted = summary.compact_interrupted = True


def all_stored(study: Study, results: ResultsDir, *, seeds: range,
               architectures: Sequence[str]) -> bool:
    """Whether every run of the selection is stored, from the stored rows' architecture and
    seed columns (counted in Arrow, as ``mc status`` counts). False where the folder cannot
    be read (a damaged file, another schema): :func:`run_study` then says why."""
    if not results.root.exists():
        return False
    try:
        table = storage.read_runs(results, ["architecture", "seed"],
                                  study.extra_columns)
    except storage.StorageError:
        return False
    wanted = (study.sweep.n_points * len(architectures) * len(study.plant.plant_seeds())
              * len(seeds))
    return int(np.count_nonzero(_selected(table, architectures, seeds))) == wanted


def _selected(table: pa.Table, names: Sequence[str], seeds: range) -> np.ndarray:
    """Which stored rows are runs of the selection (the architectures ``names``, ``seeds``),
    in numpy (Arrow's compute functions import pandas: a second of a command that has
    nothing to run)."""
    codes, values = encoded(table.column("architecture"))
    wanted = np.isin(codes, [i for i, name in enumerate(values) if name in set(names)])
    seed = encoded(table.column("seed"))
    seed_values = np.asarray(seed[1], dtype=np.int64)[seed[0]] if len(seed[1]) else \
        np.zeros(0, dtype=np.int64)
    return wanted & (seed_values >= seeds.start) & (seed_values < seeds.stop)


def _prepare(study: Study, results: ResultsDir, summary: RunSummary, *, seeds: range,
             names: Sequence[str], batch_size: int | None, jobs: int, force_new: bool,
             repair: bool) -> tuple[list[BatchTask], int, list[str]]:
    """Guard and tidy the folder (under its lock), then plan: the tasks, the number of
    unfinished temporary files of an earlier, killed run that were removed, and the
    architectures that are complete once the tasks are done."""
    if force_new:  # for a changed study, not for damaged batch files (that is --repair)
        try:
            storage.check_study(results, study, batches=False)
        except storage.StudyChanged:
            summary.moved_aside = str(storage.move_aside(results))
    # Every check before the first change to the folder, so that a refusal changes nothing.
    summary.new_grid_points = storage.check_study(results, study, batches=not repair)
    check_writable(results, names)
    if repair:
        summary.quarantined = storage.quarantine_damaged(results,
                                                         storage.recorded_points(results),
                                                         storage.recorded_scenario(results))
    storage.write_manifest(results, study)
    leftovers = storage.remove_temporary_files(results)
    keys = storage.key_columns(study)
    stored = storage.read_runs(results, [*keys, "status"], study.extra_columns)
    done = set(zip(*(stored.column(c).to_pylist() for c in keys), strict=True))
    tasks = plan(study, seeds=seeds, architectures=names, done=done,
                 batch_size=batch_size, jobs=jobs)
    summary.selected = (study.sweep.n_points * len(names) * len(study.plant.plant_seeds())
                        * len(seeds))
    summary.stored_before = summary.selected - sum(len(task.seeds) for task in tasks)
    summary.stored_diverged, summary.stored_nonfinite = _stored_statuses(stored, names, seeds)
    return tasks, leftovers, completed_by(study, tasks, done)


def _stored_statuses(stored: pa.Table, names: Sequence[str], seeds: range) -> tuple[int, int]:
    """Of the stored runs of the selection: how many diverged, how many stopped at a
    non-finite plant (each run is stored once: the integrity pass refuses a duplicate)."""
    if stored.num_rows == 0:  # a new study: nothing to count (and Arrow's compute unloaded)
        return 0, 0
    codes, values = encoded(stored.column("status"))
    codes = codes[_selected(stored, names, seeds)]
    diverged, nonfinite = (int(np.count_nonzero(codes == values.index(name)))
                           if name in values else 0 for name in (DIVERGED, PLANT_NONFINITE))
    return diverged, nonfinite


def _run_tasks(study: Study, results: ResultsDir, tasks: list[BatchTask], summary: RunSummary,
               *, jobs: int, reporter: Reporter | None, tag: str | None = None) -> None:
    """Run ``tasks`` and write each finished batch (its file name tagged ``tag``: a part's,
    :mod:`.part_runner`); stop at Ctrl-C or a batch not written."""
    if reporter:
        reporter.start(summary.selected, summary.stored_before, summary.stored_diverged,
                       summary.stored_nonfinite)
    start = time.perf_counter()
    batches: Generator[BatchResult, None, None] | None = None
    try:
        if not tasks:
            return
        batches = execute(tasks, jobs)
        for result in batches:
            point = study.grid_points()[result.task.point].study
            table = storage.make_table(batch_columns(study, result), point,
                                       study.extra_columns)
            try:
                storage.write_batch(results, result.task.architecture.name, table, tag)
            except OSError as exc:  # write_batch leaves no partial file
                summary.write_error = exc
                break
            statuses = run_statuses(result.metrics)
            diverged = int(np.count_nonzero(statuses == DIVERGED))
            nonfinite = int(np.count_nonzero(statuses == PLANT_NONFINITE))
            summary.runs += table.num_rows
            summary.diverged += diverged
            summary.nonfinite += nonfinite
            summary.singular += int(np.count_nonzero(statuses == GAIN_SINGULAR))
            if reporter:
                reporter.advance(table.num_rows, diverged, nonfinite)
    except KeyboardInterrupt:
        summary.interrupted = True
    finally:
        if batches is not None:
            with warnings.catch_warnings():  # joblib warns about the batches we abandon
                warnings.simplefilter("ignore")
                batches.close()
        summary.wall_s = time.perf_counter() - start
        if reporter:
            reporter.stop()


def _stale_note(pid: int | None, leftovers: int) -> str:
    who = "an earlier mc run of this study" if pid is None else \
        f"the last mc run of this study (pid {pid})"
    files = f"; its {leftovers} unfinished temporary file(s) were removed" if leftovers else ""
    return (f"{who} ended without finishing (it was killed){files}; every batch it wrote is "
            "kept, and this run runs the rest")
