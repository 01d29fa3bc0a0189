"""Progress of a study: the live display while ``mc run`` runs, and ``mc status``'s counts.

:class:`Reporter` is what :func:`resnet_mc.pipeline.runner.run_study` tells its caller as
batches are written; :class:`RichReporter` shows it as a rich progress bar (a plain line now
and then where the console is not a terminal): the runs stored of the selection and how
many of them diverged, the stored ones included, and the rate of the runs computed by this
command since it started (the runs it found stored are no part of it, nor of the time
left). :func:`study_status` counts the stored, diverged and missing runs per grid point and
architecture from the results folder. A run's ``status`` is one of :data:`STATUSES`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import pyarrow as pa
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    ProgressColumn,
    Task,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
)
from rich.table import Column
from rich.text import Text

from resnet_mc.pipeline import storage
from resnet_mc.pipeline.storage import ResultsDir
from resnet_mc.pipeline.study import Study

#: A run's ``status``: it reached t_final; its state or weights escaped (``diverged``);
#: a user's plant returned a non-finite f(x) while x was finite (the run stopped at t_end).
OK, DIVERGED, PLANT_NONFINITE = "ok", "diverged", "plant_nonfinite"
#: A user's plant's input gain g(x̂, t) was singular or not finite (the run stopped at t_end).
GAIN_SINGULAR = "gain_singular"
STATUSES: tuple[str, ...] = (OK, DIVERGED, PLANT_NONFINITE, GAIN_SINGULAR)


class Reporter(Protocol):
    """What :func:`.runner.run_study` tells its caller while it runs (e.g. a progress bar)."""

    def start(self, total: int, stored: int, diverged: int = 0, nonfinite: int = 0) -> None:
        """``total`` runs selected, ``stored`` of them already stored (skipped), of which
        ``diverged`` diverged and ``nonfinite`` stopped at a non-finite plant."""

    def advance(self, runs: int, diverged: int, nonfinite: int = 0) -> None:
        """A batch of ``runs`` runs was written: ``diverged`` of them diverged,
        ``nonfinite`` stopped at a non-finite plant."""

    def stop(self) -> None:
        """No more batches will come."""


class RichReporter:
    """A rich progress bar: runs stored / total, diverged (stored ones included), the runs
    this command computed per second, time left at that rate.

    Where the console is not a terminal (a log file, CI), a plain line is printed every
    :attr:`log_every_s` seconds instead.
    """

    log_every_s = 15.0

    def __init__(self, label: str, console: Console | None = None) -> None:
        self.label = label
        self.console = console or Console(stderr=True)
        self.progress = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            _CountsColumn(),
            _RateColumn(),
            TimeElapsedColumn(),
            TextColumn("left"),
            _LeftColumn(),
            console=self.console,
        )
        self.task: TaskID | None = None
        self.last_log = time.monotonic()

    def start(self, total: int, stored: int, diverged: int = 0, nonfinite: int = 0) -> None:
        self.progress.start()
        self.task = self.progress.add_task(self.label, total=total, completed=stored,
                                           diverged=diverged, nonfinite=nonfinite, computed=0,
                                           since=time.monotonic())

    def advance(self, runs: int, diverged: int, nonfinite: int = 0) -> None:
        assert self.task is not None
        task = self.progress.tasks[self.task]
        fields = task.fields
        self.progress.update(self.task, advance=runs, diverged=fields["diverged"] + diverged,
                             nonfinite=fields["nonfinite"] + nonfinite,
                             computed=fields["computed"] + runs)
        if not self.console.is_terminal and time.monotonic() - self.last_log >= self.log_every_s:
            self.last_log = time.monotonic()
            self.console.print(self.line(), highlight=False, markup=False, soft_wrap=True)

    def line(self) -> str:
        """The plain line of a console that is not a terminal."""
        assert self.task is not None
        task = self.progress.tasks[self.task]
        left = time_left(task)
        nonfinite = task.fields["nonfinite"]
        return (f"{self.label}: {task.completed:.0f}/{task.total:.0f} runs, "
                f"{task.fields['diverged']} diverged"
                + (f", {nonfinite} plant non-finite" if nonfinite else "")
                + f", {computed_rate(task):.1f} runs/s"
                + ("" if left is None else f", {left / 60:.1f} min left"))

    def stop(self) -> None:
        self.progress.stop()


def computed_rate(task: Task) -> float:
    """The runs this command computed per second since it started (not rich's speed, which
    counts the gaps between batches, a few ms where two workers end at once)."""
    elapsed = time.monotonic() - task.fields["since"]
    return task.fields["computed"] / elapsed if elapsed > 0 else 0.0


def time_left(task: Task) -> float | None:
    """Seconds until every selected run is stored, at :func:`computed_rate`."""
    rate = computed_rate(task)
    if task.total is None or not rate:
        return None
    return max(task.total - task.completed, 0) / rate


class _RateColumn(ProgressColumn):
    """Runs computed per second by this command (:func:`computed_rate`)."""

    def render(self, task: Task) -> Text:
        if not task.fields.get("computed"):
            return Text("")
        return Text(f"{computed_rate(task):,.1f} runs/s", style="progress.data.speed")


class _LeftColumn(ProgressColumn):
    """Time left at :func:`computed_rate`, h:mm:ss."""

    def render(self, task: Task) -> Text:
        left = time_left(task)
        if left is None:
            return Text("-:--:--", style="progress.remaining")
        minutes, seconds = divmod(math.ceil(left), 60)
        hours, minutes = divmod(minutes, 60)
        return Text(f"{hours:d}:{minutes:02d}:{seconds:02d}", style="progress.remaining")


class _CountsColumn(ProgressColumn):
    """``runs, 96 diverged`` (``, 3 plant non-finite`` where a user's plant returned a
    non-finite f(x)), stored runs included."""

    def __init__(self) -> None:
        super().__init__(table_column=Column(no_wrap=True))

    def render(self, task: Task) -> Text:
        nonfinite = task.fields["nonfinite"]
        return Text(f"runs, {task.fields['diverged']} diverged"
                    + (f", {nonfinite} plant non-finite" if nonfinite else ""))


@dataclass(frozen=True)
class ArchitectureStatus:
    """Stored and missing runs of one architecture at one grid point (``mc status``).

    ``grid_point`` holds the point's swept values, ``(key, value)`` in sweep order; ``()``
    for a study without a sweep.
    """

    architecture: str
    done: int
    diverged: int
    missing: int
    total: int
    grid_point: tuple[tuple[str, Any], ...] = ()
    #: Stored runs whose plant returned a non-finite f(x) (:data:`PLANT_NONFINITE`).
    plant_nonfinite: int = 0


def study_status(study: Study, results: ResultsDir) -> list[ArchitectureStatus]:
    """Runs done / diverged / missing per grid point and architecture of ``study``.

    Counts the finished batches only (a batch being written is a hidden temporary file), so
    it may be called while ``mc run`` writes.

    Raises
    ------
    storage.StorageError
        A damaged batch file (:class:`storage.DamagedBatches`) or manifest, or one of
        another schema version; the message names the file.
    """
    columns = [*study.grid_columns, "architecture", "status"]
    table = storage.read_runs(results, columns, study.extra_columns)
    *keys, (status, statuses) = (encoded(table.column(c)) for c in columns)
    sizes = [len(values) for _, values in keys]
    # One number per (grid point, architecture) cell, and each cell's runs.
    numbers = np.ravel_multi_index([codes for codes, _ in keys], sizes)
    cells, cell_of_run, done = np.unique(numbers, return_inverse=True, return_counts=True)
    diverged, nonfinite = (
        np.bincount(cell_of_run, weights=status == (statuses.index(name) if name in statuses
                                                    else -1), minlength=len(cells))
        for name in (DIVERGED, PLANT_NONFINITE))
    counts: dict[tuple[Any, ...], tuple[int, int, int]] = {}
    for codes, n, d, p in zip(np.transpose(np.unravel_index(cells, sizes)), done, diverged,
                              nonfinite, strict=True):
        cell = tuple(values[i] for (_, values), i in zip(keys, codes, strict=True))
        counts[cell] = (int(n), int(d), int(p))
    total = len(study.plant.plant_seeds()) * len(study.monte_carlo.seed_range())
    rows = []
    for point in study.grid_points():
        for arch in study.architectures:
            n, d, p = counts.get((*dict(point.values).values(), arch.name), (0, 0, 0))
            rows.append(ArchitectureStatus(arch.name, n, d, total - n, total, point.values,
                                           plant_nonfinite=p))
    return rows


def encoded(column: pa.ChunkedArray) -> tuple[np.ndarray, list[Any]]:
    """``column`` as codes into its distinct values, and those values.

    Runs are counted by code in numpy, not as Python objects, so that ``mc status`` of a study
    of 10⁶ runs stays quick; and through DLPack, as Arrow's ``to_numpy`` imports pandas.
    """
    if pa.types.is_dictionary(column.type):  # each batch file has its own dictionary
        column = column.cast(column.type.value_type)
    encoded = column.dictionary_encode(null_encoding="encode").combine_chunks()
    return np.from_dlpack(encoded.indices), encoded.dictionary.to_pylist()
