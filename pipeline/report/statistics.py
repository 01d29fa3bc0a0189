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
from resnet_mc.pipeline.report.uncertainty import plant_median_interval
from resnet_mc.pipeline.study import Study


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
    """Names of the study's ResNet and fully-connected architectures (the first of each)."""
    resnet = next((a.name for a in study.architectures if a.kind == "resnet"), None)
    dense = next((a.name for a in study.architectures if a.kind == "fully-connected"), None)
    return None if resnet is None or dense is None else (resnet, dense)


def versus(study: Study) -> tuple[str, list[str]] | None:
    """The ResNet and the networks it is compared with: the fully-connected DNN first (the
    paper's comparison), then every other network (shallow, further ResNets), not ``none``
    (the baseline has its own lines)."""
    resnet = next((a.name for a in study.architectures if a.kind == "resnet"), None)
    if resnet is None:
        return None
    others = [a for a in study.architectures if a.name != resnet and a.kind != "none"]
    others.sort(key=lambda a: a.kind != "fully-connected")
    return (resnet, [a.name for a in others]) if others else None


def improvements(study: Study, rows: Sequence[BestRun], summary: pd.DataFrame,
                 reference: Reference = NO_REFERENCE) -> pd.DataFrame:
    """ResNet vs each other network per plant: the decrease of each norm, best-J and median.

    Columns: plant_seed, versus (the other network), statistic (``best`` | ``median``),
    metric, resnet, other, improvement_pct (:func:`improvement_pct`), paper_pct. The paper's
    percentage is the one it quotes (fully-connected) or, for the other networks, the one its
    Table I values imply. Empty when the study has no ResNet or nothing to compare it with.
    """
    columns = ["plant_seed", "versus", "statistic", "metric", "resnet", "other",
               "improvement_pct", "paper_pct"]
    pair = versus(study)
    if pair is None:
        return pd.DataFrame(columns=columns)
    resnet, others = pair
    kinds = {a.name: a.kind for a in study.architectures}
    records = []
    best = {(r.plant_seed, r.architecture): r for r in rows if r.selection == "best J"}
    medians = {(p if pd.notna(p) else None, a): rec for p, a, rec in
               zip(summary["plant_seed"], summary["architecture"],
                   summary.to_dict("records"), strict=True)}
    for plant in study.plant.plant_seeds():
        for other in others:
            res, oth = best[(plant, resnet)], best[(plant, other)]
            for metric in IMPROVEMENT_METRICS:
                if kinds[other] == "fully-connected" and metric in reference.improvement:
                    paper = reference.improvement[metric]
                else:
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
        (best J below the baseline's, or a finished run where the baseline diverged in every
        run), median over plants of the best J / ‖e_rms‖ (plants with a finished run) and of
        the median ‖e_rms‖, each with its 95 % interval over the plant draws (``_lo``,
        ``_hi``; :func:`~.uncertainty.plant_median_interval`), and the share of all runs
        that diverged.
    spread : DataFrame
        Per other network (versus), statistic (best / median) and metric: plants,
        plants_defined, plants where the ResNet's norm is smaller, and the median (with its
        95 % interval over the plant draws compared, ``median_lo``, ``median_hi``), 25th /
        75th percentile, min and max of the improvement over plants (linear interpolation),
        and the paper's value (of its one plant).
    """
    best = [r for r in rows if r.selection == "best J"]
    baseline = next((a.name for a in study.architectures if a.kind == "none"), None)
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
                                                  or r.cost < none_by_plant[r.plant_seed].cost))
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
            record[f"{column}_lo"], record[f"{column}_hi"] = plant_median_interval(values)
        records.append({**record, "runs": runs,
                        "diverged_share": diverged / runs if runs else math.nan})
    spread = []
    for (other, statistic, metric), group in improvement.groupby(
            ["versus", "statistic", "metric"], sort=False):
        values = group["improvement_pct"].to_numpy(dtype=float)
        defined = values[np.isfinite(values)]
        q = (np.percentile(defined, [50, 25, 75]) if len(defined)
             else [math.nan] * 3)
        low, high = plant_median_interval(defined)
        spread.append({
            "versus": other, "statistic": statistic, "metric": metric, "plants": len(values),
            "plants_defined": len(defined), "plants_resnet_better": int((defined > 0).sum()),
            "median": q[0], "median_lo": low, "median_hi": high, "q25": q[1], "q75": q[2],
            "min": defined.min() if len(defined) else math.nan,
            "max": defined.max() if len(defined) else math.nan,
            "paper_pct": group["paper_pct"].iloc[0],
        })
    return pd.DataFrame.from_records(records), pd.DataFrame.from_records(spread)


def _median(values: Sequence[float] | np.ndarray) -> float:
    values = np.asarray(values, dtype=float)
    return float(np.median(values)) if len(values) else math.nan
