"""Where the ResNet's advantage comes from: its decrease of each norm from a comparator, split
into the shortcut's feedback, its random initial weights and learning.

At zero weights a ResNet outputs Φ(x) = x, so its control law has a −x feedback before any
weight moves. For a study with an adaptive ResNet (γ > 0), a frozen one (γ = 0: its weights
stay θ̂(0)), ``identity`` (Φ(x) = x) and a comparator (the adaptive fully-connected DNN, or
``none`` where the DNN's run diverged), the decrease from the comparator to the ResNet, at each
grid point, plant draw, statistic (the best-J runs, :func:`~.selection.table1`; the median runs,
:func:`~.statistics.distribution_summary`, a diverged run counting as +inf) and metric, is
the sum of three steps: comparator → identity (the shortcut's feedback), identity → frozen
ResNet (its initial weights), frozen → adaptive ResNet (learning). Where the comparator
diverged there is no decrease to split; then the table says which step first ends the
divergence, and splits the decrease from identity (not from the comparator) to the ResNet
into the initial weights and learning. :func:`decomposition_table` gives all this per draw;
:func:`decomposition_spread` the median and 10–90 % of each share over plant draws and on
how many draws each step helps or ends the divergence. Their sentences, Markdown and files
are :mod:`~.decomposition_report`'s.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np
import pandas as pd

from resnet_mc.pipeline.report.selection import BestRun, labels, table1
from resnet_mc.pipeline.report.statistics import distribution_summary
from resnet_mc.pipeline.report.sweep.grid import BAND, STATISTICS, point_rows
from resnet_mc.pipeline.study import Study

#: The metrics decomposed (‖e_rms‖ first: the sentences and the figure are of it).
METRICS: tuple[str, ...] = ("e_rms", "f_tilde_rms", "cost")
#: The steps, in order, from the comparator to the adaptive ResNet, and their names.
STEPS: tuple[str, ...] = ("feedback", "weights", "learning")
STEP_NAMES = {"feedback": "the shortcut's feedback", "weights": "the initial weights",
              "learning": "learning"}
#: The architectures at the ends of the steps (columns ``value_<role>``).
ROLES: tuple[str, ...] = ("comparator", "identity", "frozen", "resnet")
#: What a step came to (column ``outcome_<step>``).
COMPARED, FROM_DIVERGENCE, TO_DIVERGENCE, BOTH_DIVERGED, NO_RUNS = (
    "compared", "starts from divergence", "ends in divergence", "both diverged", "no runs")
#: Why a draw has no shares: the ResNet's norm is not below the comparator's.
NOT_LOWER = "ResNet not lower than the comparator"
#: Which step first ends the comparator's divergence (column ``ended_by``; empty where the
#: comparator finished): a step, NEVER (the adaptive ResNet diverged too) or NO_RUNS.
NEVER = "never"
ENDINGS: tuple[str, ...] = (*STEPS, NEVER, NO_RUNS)
#: The split of the decrease from identity to the ResNet, where the comparator diverged.
FROM_IDENTITY: tuple[str, ...] = ("from_identity", "from_identity_pct",
                                  "from_identity_share_weights", "from_identity_share_learning")


@dataclass(frozen=True)
class Roles:
    """The study's architectures at the ends of the steps (``dense`` or ``baseline`` may be
    None, not both)."""

    resnet: str
    frozen: str
    identity: str
    dense: str | None
    baseline: str | None


def roles(study: Study) -> Roles | None:
    """The decomposition's architectures, from the study's roles (``study.roles``): the
    subject (an adaptive ResNet), the frozen ResNet, identity, the comparator and the
    baseline; None when a step's end is missing (or the subject is not an adaptive ResNet)."""
    declared = study.roles
    present = {a.name for a in study.architectures}
    if not {declared.subject, declared.frozen, declared.identity} <= present:
        return None  # a step's end is missing (or a role names a network not in the study)
    if not ({declared.comparator, declared.baseline} & present):
        return None
    resnet = study.architecture(declared.subject)
    if resnet.kind != "resnet" or resnet.controller.gamma == 0:
        return None
    return Roles(resnet.name, str(declared.frozen), str(declared.identity),
                 declared.comparator if declared.comparator in present else None,
                 declared.baseline if declared.baseline in present else None)


def _best_value(row: BestRun, metric: str) -> float:
    """The best-J run's value; +inf when every run diverged, NaN when none is stored."""
    if row.seed is not None:
        return row.value(metric)
    return math.inf if row.all_diverged else math.nan


def _value(best: Mapping[tuple[int | None, str], BestRun],
           median: Mapping[tuple[int | None, str], Mapping[str, Any]], plant: int | None,
           statistic: str, name: str, metric: str) -> float:
    """An architecture's best-J or median run's value on one plant (+inf: diverged)."""
    if statistic == "best":
        return _best_value(best[(plant, name)], metric)
    return float(median[(plant, name)][f"{metric}_p50"])


def _outcome(before: float, after: float) -> str:
    if math.isnan(before) or math.isnan(after):
        return NO_RUNS
    if math.isinf(before):
        return BOTH_DIVERGED if math.isinf(after) else FROM_DIVERGENCE
    return TO_DIVERGENCE if math.isinf(after) else COMPARED


def _split(values: Sequence[float], names: Sequence[str]) -> dict[str, Any]:
    """The steps between the four values (comparator … ResNet), their shares, the reason."""
    record: dict[str, Any] = {f"value_{r}": v for r, v in zip(ROLES, values, strict=True)}
    first, last = values[0], values[-1]
    total = first - last
    finite = math.isfinite(first) and math.isfinite(last)
    record["total"] = total if finite else math.nan
    record["total_pct"] = 100 * total / first if finite and first != 0 else math.nan
    reason = ""
    if any(math.isnan(v) for v in values):
        reason = "no runs: " + ", ".join(n for n, v in zip(names, values, strict=True)
                                         if math.isnan(v))
    elif any(math.isinf(v) for v in values):
        reason = "diverged: " + ", ".join(n for n, v in zip(names, values, strict=True)
                                          if math.isinf(v))
    elif total <= 0:
        reason = NOT_LOWER
    for step, before, after in zip(STEPS, values[:-1], values[1:], strict=True):
        outcome = _outcome(before, after)
        record[f"step_{step}"] = before - after if outcome == COMPARED else math.nan
        record[f"share_{step}"] = (before - after) / total if not reason else math.nan
        record[f"outcome_{step}"] = outcome
    record["reason"] = reason
    return record | _divergence(values)


def _divergence(values: Sequence[float]) -> dict[str, Any]:
    """Where the comparator (``values[0]``) diverged: the step whose end is the first run to
    finish, and the decrease from identity to the ResNet split into the initial weights and
    learning (its shares where all three finished and the ResNet is lower)."""
    comparator, identity, frozen, resnet = values
    record: dict[str, Any] = {"ended_by": ""} | dict.fromkeys(FROM_IDENTITY, math.nan)
    if not math.isinf(comparator):
        return record
    record["ended_by"] = next((NO_RUNS if math.isnan(v) else step for step, v in
                               zip(STEPS, values[1:], strict=True) if not math.isinf(v)), NEVER)
    if math.isfinite(identity) and math.isfinite(resnet):
        total = identity - resnet
        record["from_identity"] = total
        record["from_identity_pct"] = 100 * total / identity if identity != 0 else math.nan
        if math.isfinite(frozen) and total > 0:
            record["from_identity_share_weights"] = (identity - frozen) / total
            record["from_identity_share_learning"] = (frozen - resnet) / total
    return record


def decomposition_table(study: Study, frame: pd.DataFrame, who: Roles) -> pd.DataFrame:
    """Per grid point, plant draw, statistic (``best`` | ``median``) and metric: the split.

    Columns: the grid columns, ``point``, ``plant_seed``, ``statistic``, ``metric``,
    ``comparator`` (the fully-connected DNN, or ``none`` where the DNN's run diverged:
    ``comparator_note`` says so), ``value_<role>`` (+inf: that run diverged; NaN: none
    stored), ``total`` (comparator − ResNet) and ``total_pct`` (in percent of the
    comparator's), per step ``step_<step>`` (its decrease; NaN unless both ends finished),
    ``share_<step>`` (its decrease over the total, where every value is finite and the total
    positive, so the shares sum to 1) and ``outcome_<step>``, and ``reason`` (empty where
    the shares are given, else why not). Where the comparator diverged: ``ended_by`` (the
    first step whose end finished, :data:`NEVER` or :data:`NO_RUNS`; empty elsewhere), and,
    measured from identity, ``from_identity`` (identity − ResNet, where both finished),
    ``from_identity_pct`` (in percent of identity's) and ``from_identity_share_weights`` and
    ``_learning`` (identity − frozen and frozen − ResNet over it, where the frozen ResNet
    finished too and the decrease is positive; they sum to 1); NaN elsewhere.
    """
    names = labels(study)
    records = []
    for point in study.grid_points():
        sub = point_rows(study, frame, point)
        best = {(r.plant_seed, r.architecture): r for r in table1(point.study, sub)}
        summary = distribution_summary(point.study, sub)
        median = {(None if pd.isna(p) else int(p), a): rec for p, a, rec in
                  zip(summary["plant_seed"], summary["architecture"],
                      summary.to_dict("records"), strict=True)}
        for plant in study.plant.plant_seeds():
            for statistic in STATISTICS:
                value = partial(_value, best, median, plant, statistic)
                comparator, note = _comparator(who, names, statistic, value)
                ends = (comparator, who.identity, who.frozen, who.resnet)
                said = [names[n] for n in ends]
                if note:  # the DNN diverged too, where none is the comparator
                    said[0] = f"{names[str(who.dense)]} and {said[0]}"
                for metric in METRICS:
                    records.append({
                        **point.as_dict(), "point": point.index, "plant_seed": plant,
                        "statistic": statistic, "metric": metric, "comparator": comparator,
                        "comparator_note": note,
                        **_split([value(n, metric) for n in ends], said)})
    table = pd.DataFrame.from_records(records)
    table["plant_seed"] = table["plant_seed"].astype("Int64")
    return table


def _comparator(who: Roles, names: Mapping[str, str], statistic: str,
                value: Callable[[str, str], float]) -> tuple[str, str]:
    """The fully-connected DNN, or ``none`` (and why) where the DNN's run diverged."""
    if who.dense is None:
        return str(who.baseline), ""
    if who.baseline is None or not math.isinf(value(who.dense, "e_rms")):
        return who.dense, ""
    dense = names[who.dense]
    why = f"{dense} diverged in every run" if statistic == "best" else (
        f"{dense}'s median run diverged")
    return who.baseline, why


def _band(values: np.ndarray) -> list[float]:
    return list(np.percentile(values, [50, *BAND])) if len(values) else [math.nan] * 3


def decomposition_spread(study: Study, table: pd.DataFrame, who: Roles) -> pd.DataFrame:
    """Per grid point, statistic and metric: each step over the plant draws.

    Columns: the grid columns, ``point``, ``statistic``, ``metric``, ``draws``,
    ``draws_vs_baseline`` (the comparator is ``none``), ``draws_split`` (the shares are
    given there), the median, 10th and 90th percentile (linear interpolation) over those of
    ``total_pct`` and of each ``share_<step>``, and per step: ``<step>_compared`` (both
    ends finished), ``<step>_lower`` (of those, it lowers the metric), ``<step>_from_divergence``,
    ``<step>_to_divergence``, ``<step>_helps`` (lower or from divergence), and
    ``not_split`` (each reason and its count, ``"2 × diverged: …; 1 × …"``); then
    ``draws_diverged`` (the comparator diverged), ``ended_<ending>`` (of those, the draws
    each :data:`ENDINGS` ends, a space as ``_``), ``draws_from_identity`` (the shares from
    identity are given) and the median, 10th and 90th percentile over those of
    ``from_identity_pct`` and of each ``from_identity_share_<step>``.
    """
    records = []
    low, high = (f"p{b}" for b in BAND)
    for point in study.grid_points():
        for statistic in STATISTICS:
            for metric in METRICS:
                at = table[(table["point"] == point.index) & (table["statistic"] == statistic)
                           & (table["metric"] == metric)]
                split = at[at["reason"] == ""]
                record: dict[str, Any] = {
                    **point.as_dict(), "point": point.index, "statistic": statistic,
                    "metric": metric, "draws": len(at),
                    "draws_vs_baseline": int((at["comparator"] == who.baseline).sum())
                    if who.dense is not None else len(at),
                    "draws_split": len(split)}
                for column in ("total_pct", *(f"share_{s}" for s in STEPS)):
                    q = _band(split[column].to_numpy(dtype=float))
                    record.update({f"{column}_median": q[0], f"{column}_{low}": q[1],
                                   f"{column}_{high}": q[2]})
                for step in STEPS:
                    outcome = at[f"outcome_{step}"]
                    lower = int(((outcome == COMPARED) & (at[f"step_{step}"] > 0)).sum())
                    start = int((outcome == FROM_DIVERGENCE).sum())
                    record.update({
                        f"{step}_compared": int((outcome == COMPARED).sum()),
                        f"{step}_lower": lower, f"{step}_from_divergence": start,
                        f"{step}_to_divergence": int((outcome == TO_DIVERGENCE).sum()),
                        f"{step}_helps": lower + start})
                reasons = Counter(r for r in at["reason"] if r)
                record["not_split"] = "; ".join(f"{n} × {r}" for r, n in reasons.items())
                records.append(record | _endings(at))
    return pd.DataFrame.from_records(records)


def _endings(at: pd.DataFrame) -> dict[str, Any]:
    """Over one grid point's draws: how often the comparator diverged, which step ends it,
    and the band of the split from identity."""
    ended = at["ended_by"]
    record: dict[str, Any] = {"draws_diverged": int((ended != "").sum())}
    record.update({f"ended_{e.replace(' ', '_')}": int((ended == e).sum()) for e in ENDINGS})
    split = at[at["from_identity_share_learning"].notna()]
    record["draws_from_identity"] = len(split)
    low, high = (f"p{b}" for b in BAND)
    for column in FROM_IDENTITY[1:]:
        q = _band(split[column].to_numpy(dtype=float))
        record.update({f"{column}_median": q[0], f"{column}_{low}": q[1],
                       f"{column}_{high}": q[2]})
    return record
