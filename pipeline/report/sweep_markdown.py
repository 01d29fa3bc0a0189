"""``sensitivity.md``: a swept study's claim, spread over plant draws, divergence and every
cell of its sensitivity table, as Markdown.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import pandas as pd

from resnet_mc.pipeline.report.metrics import METRIC_NAMES
from resnet_mc.pipeline.report.render import fmt, fmt_ci, md_table
from resnet_mc.pipeline.report.selection import labels
from resnet_mc.pipeline.report.statistics import versus
from resnet_mc.pipeline.report.sweep import (
    BAND,
    BEST_OF_N,
    BOTH_DIVERGED,
    COMPARED,
    METRICS,
    NO_RUNS,
    OTHER_DIVERGED,
    RESNET_DIVERGED,
    STATISTICS,
    show,
    symbol,
)
from resnet_mc.pipeline.report.uncertainty import UNCERTAINTY_NOTE
from resnet_mc.pipeline.study import Study


def short_name(study: Study, name: str) -> str:
    """How a cell names an architecture: ``FC`` for the fully-connected DNN, ``ResNet``."""
    kind = study.architecture(name).kind
    return {"fully-connected": "FC", "resnet": "ResNet"}.get(kind, name)


def _decrease_cell(study: Study, rec: Mapping[str, Any], statistic: str, metric: str) -> str:
    outcome = rec[f"comparison_{statistic}"]
    if not outcome:
        return ""
    if outcome == COMPARED:
        column = f"decrease_{statistic}_{metric}_pct"
        if statistic == "median" and not math.isnan(rec[f"{column}_lo"]):
            return f"{rec[column]:.1f} % [{fmt(rec[f'{column}_lo'], 1)}, " \
                   f"{fmt(rec[f'{column}_hi'], 1)}]"
        return f"{rec[column]:.1f} %"
    other = short_name(study, rec["architecture"])
    return {OTHER_DIVERGED: f"{other} diverged", RESNET_DIVERGED: "ResNet diverged",
            BOTH_DIVERGED: "both diverged", NO_RUNS: "no runs"}[outcome]


def spread_markdown(study: Study, spread: pd.DataFrame, versus_name: str) -> str:
    """The spread over plant draws of the decrease vs one network, a row per grid point."""
    keys = list(study.grid_columns)
    rows = spread[spread["versus"] == versus_name]
    header = [symbol(k) for k in keys] + ["statistic", "metric", "advantage", "compared",
                                          "ResNet lower", "other diverged",
                                          "median [95 % CI]", f"p{BAND[0]}", f"p{BAND[1]}",
                                          "≥ paper", "P(lower), median"]
    body = []
    for rec in rows.to_dict("records"):
        body.append([show(rec[k]) for k in keys] + [
            rec["statistic"], METRIC_NAMES[rec["metric"]],
            f"{rec['plants_advantage']} of {rec['plants']}",
            str(rec["plants_compared"]), str(rec["plants_resnet_lower"]),
            str(rec["plants_other_diverged"]),
            fmt_ci(rec["median_pct"], rec["median_pct_lo"], rec["median_pct_hi"], 1),
            *[fmt(rec[c], 1) for c in (f"p{BAND[0]}_pct", f"p{BAND[1]}_pct")],
            str(rec["plants_at_least_paper"]) if math.isfinite(rec["paper_pct"]) else "—",
            fmt(rec["p_resnet_lower_median"])])
    return md_table(header, body, [True] * len(keys) + [False, False] + [True] * 9)


def sensitivity_markdown(study: Study, table: pd.DataFrame, spread: pd.DataFrame,
                         divergence: pd.DataFrame, lines: Sequence[str]) -> str:
    """sensitivity.md: the claim, the spread over plant draws, divergence, every cell."""
    keys = list(study.grid_columns)
    names = labels(study)
    pair = versus(study)
    text = [f"# Sensitivity: {study.name}", "",
            f"Swept: {', '.join(symbol(k) for k in keys)}; "
            f"{len(study.plant.plant_seeds())} plant draws × "
            f"{len(study.monte_carlo.seed_range())} seeds × {len(study.architectures)} "
            "architectures at every grid point. Best: the best-J run (least J among the "
            "finished runs, ties to the lowest seed). Median: the median run, a diverged run "
            "counting as +inf (“diverged” when the median run diverged). Decrease: from the "
            "other network's norm to the ResNet's, in percent (negative: the ResNet's is "
            "larger); “FC diverged” (or another network's name): that network's run "
            "compared diverged while the ResNet's finished.", ""]
    text += ["## What the sweep shows about the paper's claim", ""]
    text += [f"- {line}" for line in lines] + ["", f"_{BEST_OF_N}_", "",
                                                f"_{UNCERTAINTY_NOTE}_", ""]
    if pair is not None:
        for other in pair[1]:
            text += [f"## ResNet vs {names[other]}, over plant draws", "",
                     "Per grid point: plant draws where the ResNet's advantage holds (its "
                     "norm lower, or it finished where the other diverged), where both "
                     "finished, and the decrease over those (median with its 95 % interval "
                     f"over those plant draws, {BAND[0]}th and {BAND[1]}th percentile, %); "
                     "≥ paper: plant draws with a decrease at least the paper's; P(lower): "
                     "the median over the plant draws of the probability that a run of the "
                     "ResNet has the lower norm.", "",
                     spread_markdown(study, spread, other), ""]
    header = [symbol(k) for k in keys] + ["Architecture", "runs", "diverged", "share",
                                          "all diverged on"]
    body = [[show(rec[k]) for k in keys] + [
        rec["label"], str(rec["runs"]), str(rec["diverged"]),
        f"{100 * rec['diverged_share']:.1f} %" if math.isfinite(rec["diverged_share"])
        else "—", f"{rec['plants_all_diverged']} of {rec['plants']} plants"]
        for rec in divergence.to_dict("records")]
    text += ["## Divergence", "", md_table(header, body, [True] * len(keys) + [False]
                                           + [True] * 4), ""]
    header = [symbol(k) for k in keys] + [
        "plant", "Architecture", "runs", "diverged", "best ‖e_rms‖", "median ‖e_rms‖",
        "best ‖f̃_rms‖", "median ‖f̃_rms‖", "decrease best ‖e_rms‖", "decrease median ‖e_rms‖",
        "decrease best ‖f̃_rms‖", "decrease median ‖f̃_rms‖", "P(lower ‖e_rms‖)"]
    body = []
    for rec in table.to_dict("records"):
        best = [fmt(rec[f"best_{m}"]) if not pd.isna(rec["best_seed"]) else
                ("diverged" if rec["runs"] else "—") for m in METRICS]
        median = [fmt_ci(rec[f"median_{m}"], rec[f"median_{m}_lo"], rec[f"median_{m}_hi"])
                  for m in METRICS]
        body.append([show(rec[k]) for k in keys] + [
            "—" if pd.isna(rec["plant_seed"]) else str(rec["plant_seed"]), rec["label"],
            str(rec["runs"]), f"{rec['diverged']} ({100 * rec['diverged_share']:.0f} %)"
            if rec["runs"] else "0",
            best[0], median[0], best[1], median[1],
            *[_decrease_cell(study, rec, s, m) for m in METRICS for s in STATISTICS],
            "" if math.isnan(rec["p_resnet_lower_e_rms"]) else fmt(rec["p_resnet_lower_e_rms"])])
    text += ["## Every grid point, plant draw and architecture", "",
             "Decrease columns: the ResNet's, from this row's architecture's norm; medians and "
             "median decreases with their 95 % interval over the seeds. P(lower ‖e_rms‖): the "
             "probability that a run of the ResNet has a lower ‖e_rms‖ than a run of this "
             "row's architecture.", "",
             md_table(header, body, [True] * (len(keys) + 1) + [False] + [True] * 11), ""]
    return "\n".join(text)
