"""A study cut into N parts: which runs part K of N runs (``mc run STUDY --part K/N``).

:func:`split` gives every (grid point, architecture, plant draw) of the study, its *cell*,
a contiguous range of Monte Carlo seeds per part, so that every run is in exactly one part.
Each part gets ⌊S/N⌋ or ⌈S/N⌉ of each cell's S seeds; the cells' remainders go, cell by cell
from the dearest, to the parts with the least expected cost so far (ties: the lower K). The
expected cost of a run (:func:`~resnet_mc.pipeline.planning.run_flops`, the model ``mc run``
picks its workers by) is an integer, its Euler steps times the flops of one step, so the
split is a function of the study alone: every process of an array computes the same one, on
any machine. Parts are balanced to within about one run's cost.

:class:`PartRuns` tells the planner (:func:`.planning.plan`) which runs are not the part's
(they count as done), and :func:`part_of_rows` which part each stored row belongs to, for
``mc status`` and ``mc report`` (:func:`part_progress`).
"""

from __future__ import annotations

from collections.abc import Container
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
import pyarrow as pa

from resnet_mc.pipeline.planning import run_flops
from resnet_mc.pipeline.storage import Part, RunKey
from resnet_mc.pipeline.study import Study

#: A cell: the grid point's swept values, the architecture's name, the plant seed.
CellKey = tuple[Any, ...]


@dataclass(frozen=True)
class Split:
    """The study's runs cut into :attr:`n` parts (:func:`split`)."""

    n: int
    #: The cells in the planner's order (grid point, plant seed, architecture).
    cells: tuple[CellKey, ...]
    #: Expected cost of one run of each cell.
    costs: np.ndarray
    #: ``bounds[c, k]`` to ``bounds[c, k + 1]``: the seeds of cell ``c`` in part ``k``.
    bounds: np.ndarray

    def runs(self, k: int) -> dict[CellKey, range]:
        """The seeds of part ``k``, cell by cell."""
        return {cell: range(int(self.bounds[c, k]), int(self.bounds[c, k + 1]))
                for c, cell in enumerate(self.cells)}

    def sizes(self) -> np.ndarray:
        """Runs per part."""
        return np.diff(self.bounds, axis=1).sum(axis=0)

    def loads(self) -> np.ndarray:
        """Expected cost per part."""
        return (np.diff(self.bounds, axis=1) * self.costs[:, None]).sum(axis=0)

    @cached_property
    def index(self) -> dict[CellKey, int]:
        return {cell: c for c, cell in enumerate(self.cells)}


def split(study: Study, n: int) -> Split:
    """The study's runs in ``n`` parts, balanced by expected cost (see the module's text)."""
    seeds = study.monte_carlo.seed_range()
    names = [a.name for a in study.architectures]
    cells, costs = [], []
    for point in study.grid_points():
        values = tuple(dict(point.values).values())
        for plant_seed in study.plant.plant_seeds():
            for name in names:
                cells.append((*values, name, plant_seed))
                costs.append(run_flops(point.study, name))
    cost = np.asarray(costs, dtype=np.int64)
    base, extra = divmod(len(seeds), n)
    sizes = np.full((len(cells), n), base, dtype=np.int64)
    loads = np.zeros(n, dtype=np.int64)
    ranks = np.arange(n)
    for c in sorted(range(len(cells)), key=lambda c: (-cost[c], c)):
        if extra:
            sizes[c, np.lexsort((ranks, loads))[:extra]] += 1
        loads += sizes[c] * cost[c]
    bounds = seeds.start + np.concatenate(
        [np.zeros((len(cells), 1), dtype=np.int64), np.cumsum(sizes, axis=1)], axis=1)
    return Split(n, tuple(cells), cost, bounds)


class PartRuns(Container[RunKey]):
    """The runs the planner must not run in part ``k``: stored ones (``stored``, of
    :func:`storage.key_columns`) and every other part's. :func:`.planning.plan` asks only
    ``key in done`` of its ``done``."""

    def __init__(self, parts: Split, k: int, stored: set[RunKey]) -> None:
        self.ranges = parts.runs(k)
        self.stored = stored

    def __contains__(self, key: object) -> bool:
        assert isinstance(key, tuple)
        return key in self.stored or key[-1] not in self.ranges[key[:-1]]


def part_of_rows(parts: Split, table: pa.Table, grid_columns: tuple[str, ...]) -> np.ndarray:
    """The part of each row of ``table`` (its grid columns, ``architecture``, ``plant_seed``,
    ``seed``); -1 for a row of no cell of the study."""
    columns = [table.column(c).to_pylist()
               for c in (*grid_columns, "architecture", "plant_seed")]
    cell = np.fromiter((parts.index.get(key, -1) for key in zip(*columns, strict=True)),
                       dtype=np.int64, count=table.num_rows)
    seed = np.asarray(table.column("seed").to_pylist(), dtype=np.int64)
    part = np.full(table.num_rows, -1, dtype=np.int64)
    for c in np.unique(cell[cell >= 0]):
        rows = cell == c
        found = np.searchsorted(parts.bounds[c], seed[rows], side="right") - 1
        inside = (found >= 0) & (found < parts.n)
        part[np.flatnonzero(rows)[inside]] = found[inside]
    return part


@dataclass(frozen=True)
class PartProgress:
    """Stored and total runs of one part."""

    part: Part
    stored: int
    total: int

    @property
    def missing(self) -> int:
        return self.total - self.stored


def part_progress(study: Study, stored: pa.Table, n: int) -> list[PartProgress]:
    """Each part's stored and total runs, ``stored`` holding the study's stored rows (its grid
    columns, ``architecture``, ``plant_seed``, ``seed``)."""
    parts = split(study, n)
    counts = np.bincount(part_of_rows(parts, stored, study.grid_columns) + 1,
                         minlength=n + 1)[1:]
    return [PartProgress(Part(k, n), int(counts[k]), int(total))
            for k, total in enumerate(parts.sizes())]
