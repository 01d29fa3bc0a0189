"""Progress of a study: the live display while ``mc run`` runs, and ``mc status``'s counts.

:class:`Reporter` is what :func:`resnet_mc.pipeline.runner.run_study` tells its caller as
batches are written; :class:`RichReporter` shows it as a rich progress bar (a plain line now
and then where the console is not a terminal). :func:`study_status` counts the stored,
diverged and missing runs per grid point and architecture from the results folder.
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass
from typing import Any, Protocol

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
from resnet_mc.pipeline.study import Study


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
    table = storage.read_runs(results, columns)
    cells = list(zip(*(table.column(c).to_pylist() for c in columns[:-1]), strict=True))
    done = Counter(cells)
    diverged = Counter(cell for cell, status in zip(cells, table.column("status").to_pylist(),
                                                    strict=True) if status == "diverged")
    total = len(study.plant.plant_seeds()) * len(study.monte_carlo.seed_range())
    rows = []
    for point in study.grid_points():
        for arch in study.architectures:
            cell = (*dict(point.values).values(), arch.name)
            rows.append(ArchitectureStatus(arch.name, done[cell], diverged[cell],
                                           total - done[cell], total, point.values))
    return rows
