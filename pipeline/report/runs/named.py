"""The runs a report names, each to get a page of its own (:func:`named_runs`).

One selection, so that the links the tables and claims write and the pages written for
them are the same set (:class:`NamedRuns`, looked up by run or by role). Per (grid point,
plant draw, architecture) the runs are ranked by J, a run that did not finish counting as
+inf and, among those, the longest-lasting first; ties go to the lowest seed. So rank 1 is
Table I's best-J run (:func:`~resnet_mc.pipeline.report.selection.select_best`) or, where
every run diverged, the longest-lasting run its figures show; the median run is rank
⌈n/2⌉, the run of ``summary.csv``'s ``cost_p50`` (the median J). No table names a worst run,
so none has a page.

What a report names (at most :data:`MAX_PAGES`):

- a plain study: on its first plant draw (the one its figures show), each architecture's
  best-J and median run; on every other plant draw, the subject's best-J run; the
  run of another study's best weights (``--weights-from``) where this study stores it;
- a swept study: at every grid point, on its first plant draw, each architecture's best-J
  run (``best_seed`` of ``sensitivity.csv``).

Beyond :data:`MAX_PAGES` the best-J runs are kept first (in a sweep the subject's, then the
comparator's, then the others' in report order), the median runs last.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pandas as pd

from resnet_mc.pipeline.report.runs.names import run_page
from resnet_mc.pipeline.report.selection import BestRun, plant_keys, resnet_of
from resnet_mc.pipeline.study import Study

#: At most this many run pages a report (the issue's "about 50").
MAX_PAGES = 50

#: The roles a named run can have, in the order a page lists them.
BEST, LONGEST, MEDIAN = "best J", "longest-lasting", "median J"
ROLES = (BEST, LONGEST, MEDIAN)

Point = tuple[tuple[str, Any], ...]


@dataclass(frozen=True)
class NamedRun:
    """One run a report names: what identifies it, why it is named, where its page is.

    ``roles`` are :data:`ROLES` (``longest-lasting``: rank 1 where every run diverged) or
    the selection of a Table I row of another study's weights (``"paper-table1's best
    initial weights"``); ``rank`` of ``runs`` by J as the module docstring says.
    """

    architecture: str
    seed: int
    plant_seed: int | None
    point: Point = ()
    roles: tuple[str, ...] = ()
    ranks: tuple[int, ...] = ()
    runs: int = 0
    page: str = ""
    row: Mapping[str, Any] = field(default_factory=dict, compare=False, repr=False)

    @property
    def key(self) -> tuple:
        return (self.architecture, int(self.seed), _plant(self.plant_seed), self.point)


@dataclass(frozen=True)
class NamedRuns:
    """The runs a report names, in report order, and their pages.

    :meth:`page` answers for a run (``architecture, seed, plant_seed, point``) and
    :meth:`role_page` for a role (``"median J"`` of an architecture): the page's path
    relative to the report folder, or None where the report names no such run (write no
    link then).
    """

    runs: tuple[NamedRun, ...]
    #: The plant seed of a study with one plant draw (a lookup may leave it out).
    only_plant: int | None = None

    def __iter__(self):
        return iter(self.runs)

    def __len__(self) -> int:
        return len(self.runs)

    def _plant_of(self, plant_seed: int | None) -> int:
        return _plant(self.only_plant if plant_seed is None else plant_seed)

    def page(self, architecture: str, seed: int, plant_seed: int | None = None,
             point: Mapping[str, Any] | Point | None = None) -> str | None:
        key = (architecture, int(seed), self._plant_of(plant_seed), _point(point))
        return next((r.page for r in self.runs if r.key == key), None)

    def role_page(self, architecture: str, role: str, plant_seed: int | None = None,
                  point: Mapping[str, Any] | Point | None = None) -> str | None:
        plant, where = self._plant_of(plant_seed), _point(point)
        return next((r.page for r in self.runs if r.architecture == architecture
                     and _plant(r.plant_seed) == plant and r.point == where
                     and role in r.roles), None)


def named_runs(study: Study, frame: pd.DataFrame, rows: Sequence[BestRun] = ()) -> NamedRuns:
    """The runs the report of ``study`` names, from its stored rows ``frame`` (and, for a
    plain study, its Table I ``rows``, for the run of another study's weights)."""
    plants = study.plant.plant_seeds()
    several = len(plants) > 1
    subject = resnet_of(study)
    frame = frame.assign(_plant=plant_keys(frame))
    wanted: list[tuple[int, NamedRun]] = []  # (priority, run)
    if study.grid_columns:
        for point in study.grid_points():
            mask = np.ones(len(frame), dtype=bool)
            for key, value in point.values:
                mask &= (frame[key] == value).to_numpy()
            for arch in study.architectures:
                ranked = _ranked(frame[mask], arch.name, plants[0])
                if len(ranked):
                    priority = (0 if arch is subject else
                                1 if arch.name == study.roles.comparator else 2)
                    wanted.append((priority, _named(study, ranked, 0, point.values, several)))
    else:
        for plant in plants:
            for arch in study.architectures:
                if plant != plants[0] and arch is not subject:
                    continue
                ranked = _ranked(frame, arch.name, plant)
                if not len(ranked):
                    continue
                for priority, rank in ((0, 0), (2, math.ceil(len(ranked) / 2) - 1)):
                    if plant != plants[0] and rank:
                        continue
                    wanted.append((priority if plant == plants[0] else 1,
                                   _named(study, ranked, rank, (), several)))
        for row in rows:
            if row.selection == "best J" or row.seed is None:
                continue
            ranked = _ranked(frame, row.architecture, _plant(row.plant_seed))
            hit = np.flatnonzero(ranked["seed"].to_numpy() == row.seed)
            # the same run only where this study stores it with the J the row re-ran
            if len(hit) and float(ranked["cost"].iloc[hit[0]]) == row.cost:
                wanted.append((1, replace(_named(study, ranked, int(hit[0]), (), several),
                                          roles=(row.selection,))))
    return NamedRuns(_merge(study, wanted), only_plant=None if several else plants[0])


def _ranked(frame: pd.DataFrame, architecture: str, plant: int | None) -> pd.DataFrame:
    """The runs of one architecture on one plant draw, best first (module docstring)."""
    runs = frame[(frame["architecture"] == architecture)
                 & (frame["_plant"] == _plant(plant)).to_numpy()]
    finished = (runs["status"] == "ok").to_numpy() & np.isfinite(runs["cost"].to_numpy())
    order = np.lexsort((runs["seed"].to_numpy(),
                        np.where(finished, 0.0, -runs["t_end"].to_numpy(dtype=float)),
                        np.where(finished, runs["cost"].to_numpy(dtype=float), np.inf)))
    return runs.iloc[order].reset_index(drop=True)


def _named(study: Study, ranked: pd.DataFrame, rank: int, point: Point,
           several: bool) -> NamedRun:
    row = ranked.iloc[rank]
    finished = row["status"] == "ok" and math.isfinite(float(row["cost"]))
    roles = tuple(role for role, at in ((BEST if finished else LONGEST, 0),
                                        (MEDIAN, math.ceil(len(ranked) / 2) - 1)) if at == rank)
    plant = None if pd.isna(row["plant_seed"]) else int(row["plant_seed"])
    seed = int(row["seed"])
    return NamedRun(str(row["architecture"]), seed, plant, point, roles,
                    ranks=(rank + 1,), runs=len(ranked),
                    page=run_page(str(row["architecture"]), seed,
                                  plant if several else None, dict(point)),
                    row={k: v for k, v in row.items() if not k.startswith("_")})


def _merge(study: Study, wanted: list[tuple[int, NamedRun]]) -> tuple[NamedRun, ...]:
    """One run per page (its roles joined), the first :data:`MAX_PAGES` by priority, in
    report order (grid point, plant draw, architecture, as the study lists them)."""
    merged: dict[tuple, NamedRun] = {}
    for _, run in sorted(wanted, key=lambda pr: pr[0]):  # stable: report order within
        if run.key in merged:
            old = merged[run.key]
            merged[run.key] = replace(old, roles=tuple(dict.fromkeys(old.roles + run.roles)),
                                      ranks=tuple(dict.fromkeys(old.ranks + run.ranks)))
        elif len(merged) < MAX_PAGES:
            merged[run.key] = run
    order = {a.name: i for i, a in enumerate(study.architectures)}
    points = {p.values: p.index for p in study.grid_points()}
    plants = {_plant(p): i for i, p in enumerate(study.plant.plant_seeds())}
    return tuple(sorted(merged.values(), key=lambda r: (
        points.get(r.point, 0), plants.get(_plant(r.plant_seed), 0),
        order.get(r.architecture, 0), r.ranks)))


def _plant(plant: Any) -> int:
    return -1 if plant is None or pd.isna(plant) else int(plant)


def _point(point: Mapping[str, Any] | Point | None) -> Point:
    if not point:
        return ()
    return tuple(point.items()) if isinstance(point, Mapping) else tuple(point)


__all__ = ["BEST", "LONGEST", "MAX_PAGES", "MEDIAN", "ROLES", "NamedRun",
           "NamedRuns", "named_runs"]
