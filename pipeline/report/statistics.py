"""The statistics of a report: distributions over seeds, the ResNet's decrease from each
other network, and their spread over plant draws.

:func:`distribution_summary`: min / 10th / 50th / 90th percentile over *all* runs, a diverged
run counting as +inf (worse than any finished run), so that a median is the median run,
diverged or not; percentiles are observed values (inverted CDF). :func:`improvements`: the
ResNet vs each other network (:func:`versus`, the fully-connected DNN first), the decrease of
each norm in percent, at the best-J runs and at the median runs. :func:`robustness`: for a
study over many plant draws, the same per plant and its spread over plants, each median over
plants with its interval over the plant draws (:mod:`~.uncertainty`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from resnet_mc.pipeline.report.metrics import IMPROVEMENT_METRICS, PERCENTILES, SUMMARY_METRICS
from resnet_mc.pipeline.report.reference import NO_REFERENCE, Reference
from resnet_mc.pipeline.report.selection import (
    BestRun,
    labels,
    plant_keys,
    plant_value,
    study_plants,
)
from resnet_mc.pipeline.report.uncertainty import plant_median_ci
from resnet_mc.pipeline.study import Study

#: Two values are a tie (``equal``) where they differ by at most this, relative to the larger
#: magnitude: a network is "below the baseline" only beyond it. The kernels are exact to the
#: last bits, not beyond: the smoke study's fully-connected J differs from ``none``'s by
#: 2e-10 to 4e-9 (relative 1e-11 to 1e-9), which is rounding, not control.
REL_TOL = 1e-9


def direction(subject_value: float, other_value: float, rel_tol: float = REL_TOL) -> str:
    """``"lower"``, ``"higher"`` or ``"equal"``: ``subject_value`` against ``other_value``.

    ``equal`` where ``|s - o| <= rel_tol * max(|s|, |o|)`` (``math.isclose`` with no
    absolute tolerance; two +inf, two diverged runs, are equal). ValueError for a NaN (no
    value to compare: say why instead).
    """
    if math.isnan(subject_value) or math.isnan(other_value):
        raise ValueError(f"no direction between {subject_value!r} and {other_value!r}")
    if math.isclose(subject_value, other_value, rel_tol=rel_tol, abs_tol=0.0):
        return "equal"
    return "lower" if subject_value < other_value else "higher"


def below(values: np.ndarray | Sequence[float], bound: float, rel_tol: float = REL_TOL
          ) -> np.ndarray:
    """Elementwise: ``values`` lower than ``bound`` beyond the tie tolerance
    (:func:`direction` is ``lower``); False for NaN."""
    values = np.asarray(values, dtype=float)
    if math.isinf(bound):
        return np.isfinite(values) if bound > 0 else np.zeros(values.shape, dtype=bool)
    with np.errstate(invalid="ignore"):
        scale = np.maximum(np.abs(values), abs(bound))
        return (values < bound) & ((bound - values) > rel_tol * scale)


def _percentile(values: np.ndarray, q: float) -> float:
    if len(values) == 0:
        return math.nan
    return float(np.percentile(values, q, method="inverted_cdf"))


def distribution_summary(study: Study, frame: pd.DataFrame) -> pd.DataFrame:
    """Per plant and architecture: runs, diverged, and min / p10 / p50 / p90 of each metric.

    Percentiles run over all runs, a diverged run counting as +inf; they are observed
    values (``numpy.percentile(..., method="inverted_cdf")``).
    """
    names = labels(study)
    frame = frame.assign(_plant=plant_keys(frame))
    groups = dict(tuple(frame.groupby(["_plant", "architecture"], sort=False)))
    records = []
    for plant in study_plants(study):
        for arch in study.architectures:
            runs = groups.get((plant, arch.name), frame.iloc[:0])
            diverged = runs["status"] != "ok"
            record: dict[str, Any] = {
                "plant_seed": plant_value(plant), "architecture": arch.name,
                "label": names[arch.name], "runs": len(runs),
                "diverged": int(diverged.sum()),
            }
            for metric in SUMMARY_METRICS:
                values = np.where(diverged, np.inf, runs[metric].to_numpy(dtype=float))
                record[f"{metric}_min"] = float(values.min()) if len(values) else math.nan
                for q in PERCENTILES:
                    record[f"{metric}_p{q}"] = _percentile(values, q)
            records.append(record)
    return pd.DataFrame.from_records(records)


def improvement_pct(resnet: float, other: float) -> float:
    """Decrease from the other network's value to the ResNet's, in percent (NaN if undefined).

    ``100 (other - resnet) / other``: positive when the ResNet's norm is smaller. Undefined
    (NaN) when either is not finite (no finished run, a diverged median) or other is 0.
    """
    if not (math.isfinite(resnet) and math.isfinite(other)) or other == 0:
        return math.nan
    return 100.0 * (other - resnet) / other


def comparison_pair(study: Study) -> tuple[str, str] | None:
    """The study's subject and comparator (``study.roles``: the adaptive ResNet and the
    adaptive fully-connected DNN unless declared); None where either is missing."""
    roles = study.roles
    if roles.subject is None or roles.comparator is None:
        return None
    return roles.subject, roles.comparator


def versus(study: Study) -> tuple[str, list[str]] | None:
    """The subject and the networks it is compared with: the comparator first (the paper's
    comparison), then every other network in study order (shallow, further ResNets, frozen
    ones), not the baseline or ``none`` (the baseline has its own lines). The roles are the
    study's (``study.roles``), so the order of its architecture tables changes nothing."""
    roles = study.roles
    if roles.subject is None:
        return None
    others = [a.name for a in study.architectures
              if a.name not in (roles.subject, roles.baseline) and a.kind != "none"]
    others.sort(key=lambda name: name != roles.comparator)
    return (roles.subject, others) if others else None


def paper_decrease(study: Study, other: str, metric: str, reference: Reference) -> float:
    """The paper's decrease of ``metric`` in percent, for the subject vs ``other``: only the
    pair the paper compared (the subject vs the comparator) of a study that declares a
    reference gets it; NaN for every other pair (a frozen DNN included)."""
    if other != study.roles.comparator or study.roles.reference is None:
        return math.nan
    return reference.improvement.get(metric, math.nan)


def improvements(study: Study, rows: Sequence[BestRun], summary: pd.DataFrame,
                 reference: Reference = NO_REFERENCE) -> pd.DataFrame:
    """The subject vs each other network per plant (:func:`versus`): the decrease of each
    norm, best-J and median.

    Columns: plant_seed, versus (the other network), statistic (``best`` | ``median``),
    metric, resnet (the subject's value), other, improvement_pct (:func:`improvement_pct`),
    paper_pct: the paper's decrease for the comparator (:func:`paper_decrease`) or, for
    another network, the one its Table I values imply (NaN where the paper has no value of
    it). Empty when the study has no subject or nothing to compare it with.
    """
    columns = ["plant_seed", "versus", "statistic", "metric", "resnet", "other",
               "improvement_pct", "paper_pct"]
    pair = versus(study)
    if pair is None:
        return pd.DataFrame(columns=columns)
    resnet, others = pair
    records = []
    best = {(r.plant_seed, r.architecture): r for r in rows if r.selection == "best J"}
    medians = {(p if pd.notna(p) else None, a): rec for p, a, rec in
               zip(summary["plant_seed"], summary["architecture"],
                   summary.to_dict("records"), strict=True)}
    for plant in study.plant.plant_seeds():
        for other in others:
            res, oth = best[(plant, resnet)], best[(plant, other)]
            for metric in IMPROVEMENT_METRICS:
                paper = paper_decrease(study, other, metric, reference)
                if math.isnan(paper):
                    paper = improvement_pct(res.paper.get(metric, math.nan),
                                            oth.paper.get(metric, math.nan))
                records.append([plant, other, "best", metric, res.value(metric),
                                oth.value(metric),
                                improvement_pct(res.value(metric), oth.value(metric)), paper])
            for metric in IMPROVEMENT_METRICS:
                if f"{metric}_p50" not in summary:
                    continue
                r = medians[(plant, resnet)][f"{metric}_p50"]
                o = medians[(plant, other)][f"{metric}_p50"]
                records.append([plant, other, "median", metric, r, o, improvement_pct(r, o),
                                math.nan])
    return pd.DataFrame(records, columns=columns)


def robustness(study: Study, rows: Sequence[BestRun], summary: pd.DataFrame,
               improvement: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Across the plant draws: per architecture, and the spread of the improvement.

    Returns
    -------
    architectures : DataFrame
        Per architecture: plants, plants_all_diverged (and share), plants_beating_none
        (best J below the baseline's beyond :data:`REL_TOL`, :func:`direction`; or a
        finished run where the baseline diverged in every
        run), median over plants of the best J / ‖e_rms‖ (plants with a finished run) and of
        the median ‖e_rms‖, each with its interval over the plant draws (``_lo``, ``_hi``,
        ``_method``, ``_level``, ``_n``; :func:`~.uncertainty.plant_median_ci`: 95 % from
        the order statistics from 6 plant draws, the range below), and the share of all
        runs that diverged.
    spread : DataFrame
        Per other network (versus), statistic (best / median) and metric: plants,
        plants_defined, plants where the ResNet's norm is smaller, and the median (with its
        interval over the plant draws compared, ``median_lo``, ``median_hi``,
        ``median_method``, ``median_level``, ``median_n``), 25th /
        75th percentile, min and max of the improvement over plants (linear interpolation),
        and the paper's value (of its one plant).
    """
    best = [r for r in rows if r.selection == "best J"]
    baseline = study.roles.baseline
    none_by_plant = {r.plant_seed: r for r in best if r.architecture == baseline}
    records = []
    for arch in study.architectures:
        mine = [r for r in best if r.architecture == arch.name]
        stats = summary[summary["architecture"] == arch.name]
        runs, diverged = sum(r.runs for r in mine), sum(r.diverged for r in mine)
        finished = [r for r in mine if r.seed is not None]
        beating = math.nan
        if baseline is not None and arch.name != baseline:
            beating = sum(1 for r in finished if (none_by_plant[r.plant_seed].seed is None
                                                  or direction(r.cost, none_by_plant[
                                                      r.plant_seed].cost) == "lower"))
        all_div = sum(1 for r in mine if r.all_diverged)
        record = {
            "architecture": arch.name, "label": mine[0].label if mine else arch.name,
            "plants": len(mine), "plants_all_diverged": all_div,
            "share_all_diverged": all_div / len(mine) if mine else math.nan,
            "plants_beating_none": beating,
        }
        for column, values in (("best_cost_median", [r.cost for r in finished]),
                               ("best_e_rms_median", [r.e_rms for r in finished]),
                               ("median_e_rms_median", stats["e_rms_p50"].to_numpy(dtype=float))):
            record[column] = _median(values)
            record.update(plant_median_ci(values).columns(column))
        records.append({**record, "runs": runs,
                        "diverged_share": diverged / runs if runs else math.nan})
    spread = []
    for (other, statistic, metric), group in improvement.groupby(
            ["versus", "statistic", "metric"], sort=False):
        values = group["improvement_pct"].to_numpy(dtype=float)
        defined = values[np.isfinite(values)]
        q = (np.percentile(defined, [50, 25, 75]) if len(defined)
             else [math.nan] * 3)
        spread.append({
            "versus": other, "statistic": statistic, "metric": metric, "plants": len(values),
            "plants_defined": len(defined), "plants_resnet_better": int((defined > 0).sum()),
            "median": q[0], **plant_median_ci(defined).columns("median"),
            "q25": q[1], "q75": q[2],
            "min": defined.min() if len(defined) else math.nan,
            "max": defined.max() if len(defined) else math.nan,
            "paper_pct": group["paper_pct"].iloc[0],
        })
    return pd.DataFrame.from_records(records), pd.DataFrame.from_records(spread)


def _median(values: Sequence[float] | np.ndarray) -> float:
    values = np.asarray(values, dtype=float)
    return float(np.median(values)) if len(values) else math.nan
