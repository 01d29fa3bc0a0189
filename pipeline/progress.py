"""Progress of a study: the live display while ``mc run`` runs, and ``mc status``'s counts.

:class:`Reporter` is what :func:`resnet_mc.pipeline.runner.run_study` tells its caller as
batches are written; :class:`RichReporter` shows it as a rich progress bar (a plain line now
and then where the console is not a terminal). :func:`study_status` counts the stored,
diverged and missing runs per grid point and architecture from the results folder.
"""

from __future__ import annotations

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
    TimeRemainingColumn,
)
from rich.text import Text

from resnet_mc.pipeline import storage
from resnet_mc.pipeline.storage import ResultsDir
from resnet_mc.pipeline.study import Study, scenario_columns


class Reporter(Protocol):
    """What :func:`.runner.run_study` tells its caller while it runs (e.g. a progress bar)."""

    def start(self, total: int, stored: int) -> None:
        """``total`` runs selected, ``stored`` of them already stored (skipped)."""

    def advance(self, runs: int, diverged: int) -> None:
        """A batch of ``runs`` runs was written, ``diverged`` of them diverged."""

    def stop(self) -> None:
        """No more batches will come."""


class RichReporter:
    """A rich progress bar: runs done / total, diverged, runs per second, time left.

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
            TextColumn("runs, {task.fields[diverged]} diverged"),
            _RateColumn(),
            TimeElapsedColumn(),
            TextColumn("left"),
            TimeRemainingColumn(),
            console=self.console,
        )
        self.task: TaskID | None = None
        self.last_log = time.monotonic()

    def start(self, total: int, stored: int) -> None:
        self.progress.start()
        self.task = self.progress.add_task(self.label, total=total, completed=stored,
                                           diverged=0)

    def advance(self, runs: int, diverged: int) -> None:
        assert self.task is not None
        task = self.progress.tasks[self.task]
        self.progress.update(self.task, advance=runs, diverged=task.fields["diverged"] + diverged)
        if not self.console.is_terminal and time.monotonic() - self.last_log >= self.log_every_s:
            self.last_log = time.monotonic()
            left = task.time_remaining
            self.console.print(
                f"{self.label}: {task.completed:.0f}/{task.total:.0f} runs, "
                f"{task.fields['diverged']} diverged, {task.speed or 0:.1f} runs/s"
                + ("" if left is None else f", {left / 60:.1f} min left"),
                highlight=False, markup=False, soft_wrap=True)

    def stop(self) -> None:
        self.progress.stop()


class _RateColumn(ProgressColumn):
    """Runs per second, over rich's recent-speed window."""

    def render(self, task: Task) -> Text:
        speed = task.speed
        return Text("" if speed is None else f"{speed:,.1f} runs/s", style="progress.data.speed")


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
    table = storage.read_runs(results, columns, scenario_columns(study.grid_columns))
    *keys, (status, statuses) = (_encoded(table.column(c)) for c in columns)
    sizes = [len(values) for _, values in keys]
    # One number per (grid point, architecture) cell, and each cell's runs.
    numbers = np.ravel_multi_index([codes for codes, _ in keys], sizes)
    cells, cell_of_run, done = np.unique(numbers, return_inverse=True, return_counts=True)
    is_diverged = status == (statuses.index("diverged") if "diverged" in statuses else -1)
    diverged = np.bincount(cell_of_run, weights=is_diverged, minlength=len(cells))
    counts: dict[tuple[Any, ...], tuple[int, int]] = {}
    for codes, n, d in zip(np.transpose(np.unravel_index(cells, sizes)), done, diverged,
                           strict=True):
        cell = tuple(values[i] for (_, values), i in zip(keys, codes, strict=True))
        counts[cell] = (int(n), int(d))
    total = len(study.plant.plant_seeds()) * len(study.monte_carlo.seed_range())
    rows = []
    for point in study.grid_points():
        for arch in study.architectures:
            n, d = counts.get((*dict(point.values).values(), arch.name), (0, 0))
            rows.append(ArchitectureStatus(arch.name, n, d, total - n, total, point.values))
    return rows


def _encoded(column: pa.ChunkedArray) -> tuple[np.ndarray, list[Any]]:
    """``column`` as codes into its distinct values, and those values.

    Runs are counted by code in numpy, not as Python objects, so that ``mc status`` of a study
    of 10⁶ runs stays quick; and through DLPack, as Arrow's ``to_numpy`` imports pandas.
    """
    if pa.types.is_dictionary(column.type):  # each batch file has its own dictionary
        column = column.cast(column.type.value_type)
    encoded = column.dictionary_encode(null_encoding="encode").combine_chunks()
    return np.from_dlpack(encoded.indices), encoded.dictionary.to_pylist()
