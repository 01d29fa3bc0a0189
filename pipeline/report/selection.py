"""The run each architecture is represented by: stored rows, best-J selection, Table I rows.

:func:`read_frame` reads a results folder's rows; :func:`select_best` picks each (plant,
architecture)'s finished run of least J, diverged runs excluded. **Ties in J are broken by the
lowest seed**, so the choice never depends on the order in which rows were stored.
:func:`table1` makes one :class:`BestRun` per architecture and plant, the paper's values
beside ours where the paper has them; an architecture that diverged in every run gets a row
that says so (runs, median time of divergence) instead of numbers.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd

from resnet_mc.pipeline import storage
from resnet_mc.pipeline.report.metrics import TABLE_METRICS
from resnet_mc.pipeline.report.reference import NO_REFERENCE, Reference
from resnet_mc.pipeline.storage import ResultsDir
from resnet_mc.pipeline.study import Architecture, Study


def read_frame(results: ResultsDir) -> pd.DataFrame:
    """Every stored row of a results folder; ``architecture`` as str, ``plant_seed`` Int64."""
    table = storage.read_runs(results)
    frame = table.to_pandas()
    frame["architecture"] = frame["architecture"].astype(str)
    frame["plant_seed"] = pd.array(table.column("plant_seed").to_pylist(), dtype="Int64")
    return frame


def plant_keys(frame: pd.DataFrame) -> pd.Series:
    """``plant_seed`` with a plant from a file (null) as -1, for grouping and sorting."""
    return frame["plant_seed"].fillna(-1).astype(np.int64)


def plant_value(key: int) -> int | None:
    return None if key < 0 else int(key)


def select_best(frame: pd.DataFrame) -> pd.DataFrame:
    """The best-J finished run of each (plant, architecture) of ``frame``.

    A run counts if its status is ``ok`` and its J is finite. Among those, the least J wins;
    ties are broken by the lowest seed. Returns the winning rows (all columns), sorted by
    plant and architecture; a (plant, architecture) with no finished run has no row.
    """
    finished = frame[(frame["status"] == "ok") & np.isfinite(frame["cost"])].copy()
    finished["_plant"] = plant_keys(finished)
    ordered = finished.sort_values(["_plant", "architecture", "cost", "seed"], kind="mergesort")
    best = ordered.drop_duplicates(["_plant", "architecture"], keep="first")
    return best.drop(columns="_plant").reset_index(drop=True)


def arch_label(arch: Architecture) -> str:
    """The paper's name of an architecture (ResNet, Fully-connected, Shallow NN, ...).

    A network with γ = 0 never adapts: its label says so, ``ResNet (γ = 0)``.
    """
    if arch.kind == "identity":
        return "Identity, Φ(x) = x"
    if arch.kind == "none":
        return "None (no network)"
    label = {"resnet": "ResNet", "fully-connected": "Fully-connected"}.get(
        arch.kind, f"Shallow NN, {arch.width} neurons")
    return f"{label} (γ = 0)" if arch.controller.gamma == 0.0 else label


def labels(study: Study) -> dict[str, str]:
    """Architecture name → label, the name appended where two labels would be equal."""
    plain = {a.name: arch_label(a) for a in study.architectures}
    counts = pd.Series(list(plain.values())).value_counts()
    return {name: (label if counts[label] == 1 else f"{label} ({name})")
            for name, label in plain.items()}



def resnet_of(study: Study) -> Architecture | None:
    """The study's subject (``study.roles.subject``: its adaptive ResNet unless declared);
    without one, its ResNet if it has exactly one (a frozen one); else None."""
    if study.roles.subject is not None:
        return study.architecture(study.roles.subject)
    resnets = [a for a in study.architectures if a.kind == "resnet"]
    return resnets[0] if len(resnets) == 1 else None


@dataclass(frozen=True)
class BestRun:
    """One row of Table I: an architecture's best-J run on one plant, or why there is none.

    ``seed`` is None when no run finished (all diverged, or none stored); the metrics are
    then NaN. ``selection`` says how the run was chosen: ``"best J"``, or for the
    e-modification study ``"<study>'s best initial weights"`` (another study's best initial
    weights re-run under this study's settings). ``source`` is ``"stored"`` (the metrics
    are a stored row's) or ``"re-simulated"``.
    """

    architecture: str
    label: str
    kind: str
    plant_seed: int | None
    runs: int
    diverged: int
    seed: int | None = None
    #: Runs stopped by a Python plant's non-finite f(x) (status plant_nonfinite).
    plant_nonfinite: int = 0
    #: Runs stopped at a singular or non-finite input gain g(x, t) (status gain_singular).
    gain_singular: int = 0
    cost: float = math.nan
    e_rms: float = math.nan
    f_tilde_rms: float = math.nan
    u_rms: float = math.nan
    e_tail_max: float = math.nan
    t_diverged_median: float = math.nan
    #: The median t at which a run stopped at a non-finite plant f(x) (NaN: none did).
    t_plant_nonfinite_median: float = math.nan
    #: The median t at which a run stopped at a singular input gain (NaN: none did).
    t_gain_singular_median: float = math.nan
    selection: str = "best J"
    source: str = "stored"
    paper: Mapping[str, float] = field(default_factory=dict)

    @property
    def finished(self) -> int:
        return self.runs - self.diverged - self.plant_nonfinite - self.gain_singular

    @property
    def all_diverged(self) -> bool:
        """No run finished: every run diverged or stopped at a plant fault (a non-finite
        f(x), a singular input gain)."""
        return self.runs > 0 and self.seed is None and self.finished == 0

    @property
    def every_run_diverged(self) -> bool:
        """Every run diverged (none stopped at a plant fault)."""
        return self.all_diverged and self.diverged == self.runs

    def value(self, metric: str) -> float:
        return float(getattr(self, metric))

    def status(self) -> str:
        """``best``, ``all diverged``, ``none finished`` (some runs stopped at a plant fault,
        the others diverged) or ``no runs``."""
        if self.seed is not None:
            return "best"
        if self.all_diverged:
            return "all diverged" if self.every_run_diverged else "none finished"
        return "no runs"

    def verdict(self) -> str:
        """The text a row without numbers shows instead."""
        if self.every_run_diverged:
            return (f"diverged in all {self.runs} runs (median time of divergence "
                    f"{self.t_diverged_median:.3g} s)")
        if self.all_diverged:
            parts = []
            if self.plant_nonfinite:
                parts.append(f"{self.plant_nonfinite} stopped at a non-finite plant f(x) "
                             f"(median t {self.t_plant_nonfinite_median:.3g} s)")
            if self.gain_singular:
                parts.append(f"{self.gain_singular} stopped at a singular input gain g(x, t) "
                             f"(median t {self.t_gain_singular_median:.3g} s)")
            if self.diverged:
                parts.append(f"{self.diverged} diverged (median t "
                             f"{self.t_diverged_median:.3g} s)")
            return f"no run of {self.runs} finished: " + ", ".join(parts)
        return "no runs stored"


def table1(study: Study, frame: pd.DataFrame, reference: Reference = NO_REFERENCE
           ) -> list[BestRun]:
    """Table I: each architecture's best-J run on each plant of the study, in study order."""
    names = labels(study)
    best = select_best(frame)
    best_by = {(int(k), a): row for k, a, row in
               zip(plant_keys(best), best["architecture"], best.itertuples(index=False),
                   strict=True)}
    frame = frame.assign(_plant=plant_keys(frame))
    groups = dict(tuple(frame.groupby(["_plant", "architecture"], sort=False)))
    rows = []
    for plant in study_plants(study):
        for arch in study.architectures:
            runs = groups.get((plant, arch.name))
            n_runs = 0 if runs is None else len(runs)
            diverged = 0 if runs is None else int((runs["status"] == "diverged").sum())
            t_div = (float(runs.loc[runs["status"] == "diverged", "t_end"].median())
                     if diverged else math.nan)
            faults, t_fault = _stopped(runs, "plant_nonfinite")
            singular, t_singular = _stopped(runs, "gain_singular")
            row = BestRun(arch.name, names[arch.name], arch.kind, plant_value(plant), n_runs,
                          diverged, t_diverged_median=t_div, plant_nonfinite=faults,
                          t_plant_nonfinite_median=t_fault, gain_singular=singular,
                          t_gain_singular_median=t_singular,
                          paper=dict(reference.values.get(arch.name, {})))
            hit = best_by.get((plant, arch.name))
            if hit is not None:
                row = replace(row, seed=int(hit.seed),
                              **{m: float(getattr(hit, m)) for m in TABLE_METRICS})
            rows.append(row)
    return rows


def _stopped(runs: pd.DataFrame | None, status: str) -> tuple[int, float]:
    """How many of ``runs`` have ``status``, and their median t_end (NaN: none)."""
    if runs is None:
        return 0, math.nan
    hit = runs["status"] == status
    count = int(hit.sum())
    return count, (float(runs.loc[hit, "t_end"].median()) if count else math.nan)


def study_plants(study: Study) -> list[int]:
    return [-1 if p is None else p for p in study.plant.plant_seeds()]
