"""The re-simulation checks of a report: a stored run, re-simulated with recording on, must
reproduce its stored J (a diverged run: its time of divergence).

:func:`figure_run` re-simulates the run a Table I figure shows (:class:`FigureRun`) and
checks it; :func:`sweep_checks` re-simulates the ResNet's best-J run of each grid point of a
sweep; :func:`check_lines` writes the checks for ``index.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

from resnet_mc.kernels import Trace
from resnet_mc.pipeline import trace
from resnet_mc.pipeline.report.selection import BestRun, plant_keys, resnet_of
from resnet_mc.pipeline.study import Study


@dataclass(frozen=True)
class Check:
    """A re-simulated run's J (or, for a diverged run, its time of divergence) against the
    stored value."""

    what: str
    stored: float
    resimulated: float
    quantity: str = "J"

    @property
    def relative_difference(self) -> float:
        return trace.relative_difference(self.stored, self.resimulated)

    @property
    def passed(self) -> bool:
        return trace.same_cost(self.stored, self.resimulated)


@dataclass(frozen=True)
class FigureRun:
    """A run re-simulated for the figures: an architecture's best-J run or, when every run
    diverged, its longest-lasting run (ties: lowest seed), with ``diverged_at`` set."""

    architecture: str
    seed: int
    trace: Trace
    diverged_at: float | None = None


def figure_run(study: Study, frame: pd.DataFrame, row: BestRun) -> tuple[FigureRun, Check] | None:
    """Re-simulate the run that represents ``row`` in the figures, and check it.

    None when the architecture has no stored run on that plant.
    """
    plant = row.plant_seed
    if row.seed is not None:
        tr = trace.resimulate(study, row.architecture, row.seed, plant)
        return (FigureRun(row.architecture, row.seed, tr),
                Check(run_name(row.architecture, row.seed, plant), row.cost,
                      float(tr.metrics.cost[0])))
    runs = frame[(frame["architecture"] == row.architecture)
                 & (plant_keys(frame) == (-1 if plant is None else plant))]
    if not len(runs):
        return None
    longest = runs.sort_values(["t_end", "seed"], ascending=[False, True],
                               kind="mergesort").iloc[0]
    seed = int(longest["seed"])
    tr = trace.resimulate(study, row.architecture, seed, plant)
    t_end = float(tr.metrics.t_end[0])
    return (FigureRun(row.architecture, seed, tr, diverged_at=t_end if tr.metrics.diverged[0]
                      else None),
            Check(run_name(row.architecture, seed, plant) + " (its longest-lasting run)",
                  float(longest["t_end"]), t_end, quantity="time of divergence"))


def run_name(architecture: str, seed: int, plant: int | None) -> str:
    """How a check names a run: ``resnet, seed 3`` (``, plant seed 22`` over many plants)."""
    return f"{architecture}, seed {seed}" + ("" if plant is None else f", plant seed {plant}")


def sweep_checks(study: Study, table: pd.DataFrame) -> list[Check]:
    """Re-simulate the ResNet's best-J run of each grid point (on its first plant draw with a
    finished run) and check its J; none for a study without a ResNet.

    ``table`` is the study's sensitivity table (:func:`~.sweep.sensitivity_table`).
    """
    checks: list[Check] = []
    resnet = resnet_of(study)
    if resnet is None:
        return checks
    for point in study.grid_points():
        mine = table[(table["architecture"] == resnet.name)
                     & table["best_seed"].notna().to_numpy()]
        for key, value in point.values:
            mine = mine[mine[key] == value]
        if not len(mine):
            continue
        rec = mine.iloc[0]  # its first plant draw with a finished run
        plant = None if pd.isna(rec["plant_seed"]) else int(rec["plant_seed"])
        seed = int(rec["best_seed"])
        tr = trace.resimulate(point.study, resnet.name, seed, plant, weights=0)
        checks.append(Check(f"{point.label}: {run_name(resnet.name, seed, plant)}",
                            float(rec["best_cost"]), float(tr.metrics.cost[0])))
    return checks


def _shown(check: Check, value: float) -> str:
    """A J as stored, every digit (the check is bit for bit); a time of divergence, a whole
    number of steps, as the time it is (``0.414 s``, not ``0.41400000000000003``), every
    digit where the two times differ."""
    if check.quantity == "J":
        return repr(value)
    return f"{value!r} s" if check.stored != check.resimulated else f"{value:.10g} s"


def check_lines(checks: list[Check]) -> list[str]:
    """One markdown bullet per re-simulation check (stored vs re-simulated), then a blank."""
    return [f"- {c.what}: stored {c.quantity} {_shown(c, c.stored)}, re-simulated "
            f"{_shown(c, c.resimulated)}: "
            + ("same" if c.relative_difference == 0 else
               f"relative difference {c.relative_difference:.2e}")
            + ("" if c.passed else " **MISMATCH**") for c in checks] + [""]
