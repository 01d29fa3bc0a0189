"""The numbers of a swept study: Table I's statistics at every grid point.

A study with a ``[sweep]`` is reported per grid point (the swept settings' values), plant
draw and architecture, with the helpers of Table I applied to the rows of each grid point as
if that point were a study of its own (it is: ``point.study``):

- :func:`sensitivity_table`: per grid point, plant draw and architecture: runs, diverged
  share, the best-J run's ‖e_rms‖ and ‖f̃_rms‖ (:func:`~.selection.table1`), the median run's
  (a diverged run counting as +inf, :func:`~.statistics.distribution_summary`), and the
  ResNet's decrease from that architecture's norms (:func:`~.statistics.improvements`: the
  fully-connected DNN and every other network, not ``none``), with whether the runs
  compared diverged; each median and median decrease with its interval over the seeds, and
  the probability that a run of the ResNet has the lower norm (:mod:`~.uncertainty`).
- :func:`improvement_spread`: per grid point, over the plant draws: on how many the
  ResNet's norm is lower, on how many the other network's run diverged (and the ResNet's
  did not), and the median (with its interval over the plant draws) and 10th / 90th
  percentile of the decrease where both finished.
- :func:`divergence_spread`: per grid point and architecture, the share of runs diverged
  and of plant draws where every run diverged.

:func:`symbol`, :func:`show` and :func:`point_text` write a swept setting and a grid point,
:func:`counted` a count.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from resnet_mc.pipeline.report.metrics import BEST_OF_N_NOTE
from resnet_mc.pipeline.report.reference import NO_REFERENCE, Reference
from resnet_mc.pipeline.report.selection import labels, table1
from resnet_mc.pipeline.report.statistics import (
    distribution_summary,
    improvements,
    paper_decrease,
    versus,
)
from resnet_mc.pipeline.report.uncertainty import (
    comparison_intervals,
    median_intervals,
    plant_median_ci,
)
from resnet_mc.pipeline.study import GridPoint, Study

#: The norms of the sensitivity tables and figures.
METRICS: tuple[str, ...] = ("e_rms", "f_tilde_rms")
#: The statistics compared: the best-J runs and the median runs.
STATISTICS: tuple[str, ...] = ("best", "median")
#: The band of the spread over plant draws, in percent.
BAND: tuple[int, int] = (10, 90)

#: The caveat on best-of-N statistics, for this report's files.
BEST_OF_N = BEST_OF_N_NOTE.replace("summary.md", "sensitivity.md")

#: How a swept setting is written in text and figures.
SYMBOLS = {"sigma_e": "σ_e", "sigma_s": "σ_s", "gamma": "γ", "sigma_theta": "σ_θ",
           "dt": "dt", "weight_init": "weight_init", "q": "q", "r": "r",
           "adaptation": "adaptation", "gradient_layout": "gradient_layout"}

#: What a comparison of two runs came to (column ``comparison_<statistic>``).
COMPARED, OTHER_DIVERGED, RESNET_DIVERGED, BOTH_DIVERGED, NO_RUNS = (
    "compared", "other diverged", "resnet diverged", "both diverged", "no runs")


def symbol(key: str) -> str:
    """A swept setting's symbol (σ_e for sigma_e)."""
    return SYMBOLS.get(key, key)


def show(value: Any) -> str:
    """A swept value as text (``5`` for 5.0, ``0.0005`` for 5e-4)."""
    return f"{value:g}" if isinstance(value, float) else str(value)


def counted(n: int, noun: str) -> str:
    """``1 plant draw``, ``3 plant draws``: a count that agrees in number."""
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def point_text(point: GridPoint) -> str:
    """A grid point in words: ``σ_e = 5`` (``σ_e = 5, dt = 0.0005``)."""
    return ", ".join(f"{symbol(k)} = {show(v)}" for k, v in point.values)


def point_rows(study: Study, frame: pd.DataFrame, point: GridPoint) -> pd.DataFrame:
    """The stored rows of one grid point (those whose grid columns hold its values)."""
    mask = np.ones(len(frame), dtype=bool)
    for key, value in point.values:
        mask &= (frame[key] == value).to_numpy()
    return frame[mask]


def _comparison(resnet: float, other: float) -> str:
    """What comparing two runs' values came to (NaN: no run; +inf: diverged)."""
    if math.isnan(resnet) or math.isnan(other):
        return NO_RUNS
    if math.isinf(resnet) and math.isinf(other):
        return BOTH_DIVERGED
    if math.isinf(other):
        return OTHER_DIVERGED
    if math.isinf(resnet):
        return RESNET_DIVERGED
    return COMPARED


def sensitivity_table(study: Study, frame: pd.DataFrame,
                      reference: Reference = NO_REFERENCE) -> pd.DataFrame:
    """Per grid point, plant draw and architecture (study order): the sensitivity table.

    Columns: the grid columns, ``plant_seed``, ``architecture``, ``label``, ``runs``,
    ``diverged``, ``diverged_share``, ``best_seed``, ``best_cost``, ``best_e_rms``,
    ``best_f_tilde_rms`` (the best-J run, ties to the lowest seed; NaN when every run
    diverged), ``median_e_rms``, ``median_f_tilde_rms`` (the median run, a diverged run
    counting as +inf; each with its interval over the seeds, ``_lo``, ``_hi``, ``_method``,
    ``_level``, ``_n``: :func:`~.uncertainty.median_ci`),
    ``t_diverged_median``, and for every network the ResNet is compared with
    (:func:`~.statistics.versus`): ``decrease_<statistic>_<metric>_pct``, the ResNet's
    decrease from its norm in percent (NaN where a run compared diverged; at the median runs
    with its interval over the seeds, ``_lo``, ``_hi``, ``_method``, ``_level``, ``_n``:
    :func:`~.uncertainty.decrease_ci`), ``comparison_<statistic>``
    (``compared``, ``other diverged``, ``resnet diverged``, ``both diverged``, ``no runs``)
    and ``p_resnet_lower_<metric>``, the probability that a run of the ResNet has the lower
    norm (:func:`~.uncertainty.p_lower`). Empty strings and NaN on the other rows.
    """
    pair = versus(study)
    records: list[dict[str, Any]] = []
    for point in study.grid_points():
        sub = point_rows(study, frame, point)
        rows = table1(point.study, sub)
        summary = median_intervals(point.study, sub, distribution_summary(point.study, sub),
                                   METRICS)
        improvement = comparison_intervals(
            point.study, sub, improvements(point.study, rows, summary, reference), summary,
            METRICS)
        medians = {(_key(p), a): rec for p, a, rec in
                   zip(summary["plant_seed"], summary["architecture"],
                       summary.to_dict("records"), strict=True)}
        decrease = {(_key(rec["plant_seed"]), rec["versus"], rec["statistic"], rec["metric"]):
                    rec for rec in improvement.to_dict("records")}
        best_of = {(_key(r.plant_seed), r.architecture): r for r in rows}
        for r in rows:
            plant = _key(r.plant_seed)
            med = medians[(plant, r.architecture)]
            record: dict[str, Any] = {
                **point.as_dict(), "plant_seed": r.plant_seed,
                "architecture": r.architecture, "label": r.label, "runs": r.runs,
                "diverged": r.diverged,
                "diverged_share": r.diverged / r.runs if r.runs else math.nan,
                "best_seed": r.seed, "best_cost": r.cost,
                **{f"best_{m}": r.value(m) for m in METRICS},
                **{f"median_{m}{end}": float(med[f"{m}_p50{end}"]) for m in METRICS
                   for end in ("", "_lo", "_hi")},
                **{f"median_{m}_{end}": med[f"{m}_p50_{end}"] for m in METRICS
                   for end in ("method", "level", "n")},
                "t_diverged_median": r.t_diverged_median,
            }
            compared = pair is not None and r.architecture in pair[1]
            for statistic in STATISTICS:
                for metric in METRICS:
                    rec = decrease.get((plant, r.architecture, statistic, metric), {})
                    column = f"decrease_{statistic}_{metric}_pct"
                    record[column] = rec["improvement_pct"] if compared else math.nan
                    if statistic == "median":
                        for end in ("lo", "hi", "method", "level", "n"):
                            record[f"{column}_{end}"] = (rec[f"improvement_{end}"] if compared
                                                         else None if end == "method"
                                                         else math.nan)
                record[f"comparison_{statistic}"] = ""
                if compared:
                    res, oth = best_of[(plant, pair[0])], r
                    if statistic == "best":
                        values = [_best_value(res), _best_value(oth)]
                    else:
                        values = [float(medians[(plant, name)]["e_rms_p50"])
                                  for name in (pair[0], r.architecture)]
                    record[f"comparison_{statistic}"] = _comparison(*values)
            for metric in METRICS:
                record[f"p_resnet_lower_{metric}"] = (
                    decrease[(plant, r.architecture, "median", metric)]["p_resnet_lower"]
                    if compared else math.nan)
            records.append(record)
    table = pd.DataFrame.from_records(records)
    for column in ("plant_seed", "best_seed"):
        table[column] = table[column].astype("Int64")
    return table


def _key(plant: Any) -> int:
    return -1 if plant is None or pd.isna(plant) else int(plant)


def _best_value(row) -> float:
    """The best-J run's ‖e_rms‖, +inf when every run diverged, NaN when none is stored."""
    if row.seed is not None:
        return row.e_rms
    return math.inf if row.all_diverged else math.nan


def improvement_spread(study: Study, table: pd.DataFrame,
                       reference: Reference = NO_REFERENCE) -> pd.DataFrame:
    """Per grid point, compared network, statistic and metric: the spread over plant draws.

    Columns: the grid columns, ``point`` (its index), ``versus``, ``statistic``,
    ``metric``, ``plants``; ``plants_compared`` (both runs finished),
    ``plants_resnet_lower`` (of those, the ResNet's norm is lower),
    ``plants_other_diverged`` (the other's run diverged, the ResNet's did not),
    ``plants_resnet_diverged``, ``plants_both_diverged``, ``plants_advantage``
    (``plants_resnet_lower + plants_other_diverged``) and its share of the plants,
    ``plants_at_least_paper`` (a decrease at least the paper's), and the median (with its
    interval over the plant draws compared, ``median_pct_lo``, ``_hi``, ``_method``,
    ``_level``, ``_n``: :func:`~.uncertainty.plant_median_ci`),
    10th and 90th percentile (linear interpolation), min and max of the decrease over the
    plants compared, ``p_resnet_lower_median`` (the median over all plant draws of the
    probability that a run of the ResNet has the lower norm; the same for both statistics)
    and ``paper_pct`` (the paper's decrease, fully-connected only).
    """
    pair = versus(study)
    records = []
    if pair is None:
        return pd.DataFrame(records)
    for point in study.grid_points():
        mask = np.ones(len(table), dtype=bool)
        for key, value in point.values:
            mask &= (table[key] == value).to_numpy()
        at = table[mask]
        for other in pair[1]:
            mine = at[at["architecture"] == other]
            for statistic in STATISTICS:
                outcome = mine[f"comparison_{statistic}"]
                for metric in METRICS:
                    values = mine[f"decrease_{statistic}_{metric}_pct"].to_numpy(dtype=float)
                    defined = values[np.isfinite(values)]
                    paper = paper_decrease(study, other, metric, reference)
                    q = (np.percentile(defined, [50, *BAND]) if len(defined)
                         else [math.nan] * 3)
                    lower = int((defined > 0).sum())
                    other_div = int((outcome == OTHER_DIVERGED).sum())
                    plants = len(mine)
                    p_runs = mine[f"p_resnet_lower_{metric}"].to_numpy(dtype=float)
                    p_runs = p_runs[~np.isnan(p_runs)]
                    records.append({
                        **point.as_dict(), "point": point.index, "versus": other,
                        "statistic": statistic, "metric": metric, "plants": plants,
                        "plants_compared": len(defined), "plants_resnet_lower": lower,
                        "plants_other_diverged": other_div,
                        "plants_resnet_diverged": int((outcome == RESNET_DIVERGED).sum()),
                        "plants_both_diverged": int((outcome == BOTH_DIVERGED).sum()),
                        "plants_advantage": lower + other_div,
                        "share_advantage": (lower + other_div) / plants if plants else math.nan,
                        "plants_at_least_paper": (int((defined >= paper).sum())
                                                  if math.isfinite(paper) else 0),
                        "median_pct": q[0], **plant_median_ci(defined).columns("median_pct"),
                        f"p{BAND[0]}_pct": q[1], f"p{BAND[1]}_pct": q[2],
                        "min_pct": defined.min() if len(defined) else math.nan,
                        "max_pct": defined.max() if len(defined) else math.nan,
                        "p_resnet_lower_median": (float(np.median(p_runs)) if len(p_runs)
                                                  else math.nan),
                        "paper_pct": paper,
                    })
    return pd.DataFrame.from_records(records)


def divergence_spread(study: Study, table: pd.DataFrame) -> pd.DataFrame:
    """Per grid point and architecture: divergence over the plant draws.

    Columns: the grid columns, ``point``, ``architecture``, ``label``, ``plants``, ``runs``,
    ``diverged``, ``diverged_share`` (of all its runs at the point), the median, 10th and
    90th percentile over plants of the share diverged on each plant, and
    ``plants_all_diverged`` (every run diverged) and its share of the plants.
    """
    records = []
    names = labels(study)
    for point in study.grid_points():
        mask = np.ones(len(table), dtype=bool)
        for key, value in point.values:
            mask &= (table[key] == value).to_numpy()
        at = table[mask]
        for arch in study.architectures:
            mine = at[(at["architecture"] == arch.name) & (at["runs"] > 0)]
            shares = mine["diverged_share"].to_numpy(dtype=float)
            runs, diverged = int(mine["runs"].sum()), int(mine["diverged"].sum())
            q = np.percentile(shares, [50, *BAND]) if len(shares) else [math.nan] * 3
            all_div = int((mine["diverged"] == mine["runs"]).sum())
            records.append({
                **point.as_dict(), "point": point.index, "architecture": arch.name,
                "label": names[arch.name], "plants": len(mine), "runs": runs,
                "diverged": diverged, "diverged_share": diverged / runs if runs else math.nan,
                "plant_share_median": q[0], f"plant_share_p{BAND[0]}": q[1],
                f"plant_share_p{BAND[1]}": q[2], "plants_all_diverged": all_div,
                "share_plants_all_diverged": all_div / len(mine) if len(mine) else math.nan,
            })
    return pd.DataFrame.from_records(records)
