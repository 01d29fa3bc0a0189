"""``sensitivity.md``: a swept study's claim, spread over plant draws, divergence and every
cell of its sensitivity table, as Markdown.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import pandas as pd

from resnet_mc.pipeline.report.metrics import METRIC_NAMES
from resnet_mc.pipeline.report.page.cells import fmt, md_table, num, num_ci, pct
from resnet_mc.pipeline.report.selection import labels
from resnet_mc.pipeline.report.statistics import versus
from resnet_mc.pipeline.report.sweep.grid import (
    BAND,
    BEST_OF_N,
    BOTH_DIVERGED,
    COMPARED,
    METRICS,
    NO_RUNS,
    OTHER_DIVERGED,
    RESNET_DIVERGED,
    STATISTICS,
    counted,
    show,
    symbol,
)
from resnet_mc.pipeline.report.uncertainty import RANGE, UNCERTAINTY_NOTE
from resnet_mc.pipeline.study import Study


def short_name(study: Study, name: str) -> str:
    """How a cell names an architecture: ``FC`` for the comparator when it is an adaptive
    fully-connected DNN, ``ResNet`` for the subject when it is a ResNet, otherwise its label
    (``ResNet (γ = 0)``, ``Fully-connected (γ = 0)``, ``Shallow NN, 100 neurons``): a cell
    never names the subject for another network of its kind."""
    arch = study.architecture(name)
    if name == study.roles.comparator and arch.kind == "fully-connected":
        return "FC"
    if name == study.roles.subject and arch.kind == "resnet":
        return "ResNet"
    return labels(study)[name]


def claim_heading(study: Study) -> str:
    """The heading of a sweep's sentences: about the paper's claim only where the study
    declares the paper as its reference."""
    if study.roles.reference is not None:
        return "What the sweep shows about the paper's claim"
    return "What the sweep shows"


def _decrease_cell(study: Study, rec: Mapping[str, Any], statistic: str, metric: str) -> str:
    outcome = rec[f"comparison_{statistic}"]
    if not outcome:
        return ""
    if outcome == COMPARED:
        column = f"decrease_{statistic}_{metric}_pct"
        if statistic == "median" and not math.isnan(rec[f"{column}_lo"]):
            return f"{_pct(rec[column])} % [{_pct(rec[f'{column}_lo'])}, " \
                   f"{_pct(rec[f'{column}_hi'])}]"
        return f"{_pct(rec[column])} %"
    other = short_name(study, rec["architecture"])
    subject = short_name(study, study.roles.subject) if study.roles.subject else "ResNet"
    return {OTHER_DIVERGED: f"{other} diverged", RESNET_DIVERGED: f"{subject} diverged",
            BOTH_DIVERGED: "both diverged", NO_RUNS: "no runs"}[outcome]


def _pct(value: float) -> str:
    """A decrease to one decimal (at most four significant digits); ±∞ where its run
    diverged."""
    return fmt(value, 1) if math.isinf(value) else pct(value, 1)


def interval_cell(value: float, rec: Mapping[str, Any], prefix: str, digits: int = 1) -> str:
    """A median over plant draws with its interval as its method allows: ``12.3 [10.1,
    14.0]`` (95 %, order statistics), ``12.3 (range 10.1 to 14.0 over 4 plant draws)``
    (fewer than 6 draws: no level), the value alone where there is none."""
    def show(v: float) -> str:
        return fmt(v, digits) if not math.isfinite(v) else pct(v, digits)

    method = rec.get(f"{prefix}_method")
    if not isinstance(method, str):
        return show(value)
    low, high = rec[f"{prefix}_lo"], rec[f"{prefix}_hi"]
    if method == RANGE:
        n = int(rec[f"{prefix}_n"])
        if n == 1:
            return show(value)
        return f"{show(value)} (range {show(low)} to {show(high)}, {n} draws)"
    if any(math.isnan(v) for v in (low, high)) or math.isinf(low) and low == value:
        return show(value)
    return f"{show(value)} [{show(low)}, {show(high)}]"


def spread_markdown(study: Study, spread: pd.DataFrame, versus_name: str) -> str:
    """The spread over plant draws of the decrease vs one network, a row per grid point;
    the column of draws with at least the paper's decrease only where the study declares
    the paper as its reference."""
    keys = list(study.grid_columns)
    rows = spread[spread["versus"] == versus_name]
    paper = study.roles.reference is not None
    metrics = len(set(rows["metric"])) > 1  # a column only where it changes
    subject = short_name(study, study.roles.subject) if study.roles.subject else "ResNet"
    header = [symbol(k) for k in keys] + ["run", *(["metric"] if metrics else []),
                                          "advantage", "compared", f"{subject} lower",
                                          "other diverged", "median % [95 % CI]",
                                          f"p{BAND[0]}", f"p{BAND[1]}",
                                          *(["≥ paper"] if paper else []), "P(lower)"]
    body = []
    for rec in rows.to_dict("records"):
        at_least = (str(rec["plants_at_least_paper"]) if math.isfinite(rec["paper_pct"])
                    else "—")
        body.append([show(rec[k]) for k in keys] + [
            rec["statistic"], *([METRIC_NAMES[rec["metric"]]] if metrics else []),
            f"{rec['plants_advantage']} of {rec['plants']}",
            str(rec["plants_compared"]), str(rec["plants_resnet_lower"]),
            str(rec["plants_other_diverged"]),
            interval_cell(rec["median_pct"], rec, "median_pct"),
            *[_pct(rec[c]) for c in (f"p{BAND[0]}_pct", f"p{BAND[1]}_pct")],
            *([at_least] if paper else []),
            num(rec["p_resnet_lower_median"])])
    return md_table(header, body, [True] * len(keys) + [False] * (2 if metrics else 1)
                    + [True] * (9 if paper else 8))


def _values_markdown(study: Study, table: pd.DataFrame) -> str:
    """Per grid point, plant draw and architecture: runs, diverged, best-J and median norms."""
    keys = list(study.grid_columns)
    header = [symbol(k) for k in keys] + [
        "plant", "Architecture", "runs", "diverged", "best ‖e_rms‖", "median ‖e_rms‖",
        "best ‖f̃_rms‖", "median ‖f̃_rms‖"]
    body = []
    for rec in table.to_dict("records"):
        best = [num(rec[f"best_{m}"]) if not pd.isna(rec["best_seed"]) else
                ("diverged" if rec["runs"] else "—") for m in METRICS]
        median = [num_ci(rec[f"median_{m}"], rec[f"median_{m}_lo"], rec[f"median_{m}_hi"])
                  for m in METRICS]
        body.append([show(rec[k]) for k in keys] + [
            "—" if pd.isna(rec["plant_seed"]) else str(rec["plant_seed"]), rec["label"],
            str(rec["runs"]), f"{rec['diverged']} ({100 * rec['diverged_share']:.0f} %)"
            if rec["runs"] else "0", best[0], median[0], best[1], median[1]])
    return md_table(header, body, [True] * (len(keys) + 1) + [False] + [True] * 6)


def _decrease_markdown(study: Study, table: pd.DataFrame) -> str:
    """Per grid point, plant draw and other network: the subject's decrease of each norm."""
    keys = list(study.grid_columns)
    header = [symbol(k) for k in keys] + [
        "plant", "vs", "best ‖e_rms‖", "median ‖e_rms‖", "best ‖f̃_rms‖", "median ‖f̃_rms‖",
        "P(lower ‖e_rms‖)"]
    body = []
    for rec in table.to_dict("records"):
        if not rec["comparison_best"] and not rec["comparison_median"]:
            continue  # the subject's own row
        body.append([show(rec[k]) for k in keys] + [
            "—" if pd.isna(rec["plant_seed"]) else str(rec["plant_seed"]), rec["label"],
            *[_decrease_cell(study, rec, s, m) for m in METRICS for s in STATISTICS],
            "" if math.isnan(rec["p_resnet_lower_e_rms"]) else num(rec["p_resnet_lower_e_rms"])])
    return md_table(header, body, [True] * (len(keys) + 1) + [False] + [True] * 5)


def sensitivity_markdown(study: Study, table: pd.DataFrame, spread: pd.DataFrame,
                         divergence: pd.DataFrame, lines: Sequence[str]) -> str:
    """sensitivity.md: the claim, the spread over plant draws, divergence, every cell."""
    keys = list(study.grid_columns)
    names = labels(study)
    pair = versus(study)
    subject = short_name(study, study.roles.subject) if study.roles.subject else "ResNet"
    text = [f"# Sensitivity: {study.name}", "",
            f"Swept: {', '.join(symbol(k) for k in keys)}; "
            f"{counted(study.plant.n_draws, 'plant draw')} × "
            f"{counted(len(study.monte_carlo.seed_range()), 'seed')} × "
            f"{counted(len(study.architectures), 'architecture')} at every grid point. "
            "Best: the best-J run (least J among the finished runs, ties to the lowest "
            "seed). Median: the median run, a diverged run counting as +inf (“diverged” "
            "when the median run diverged). Decrease: from the "
            f"other network's norm to the {subject}'s, in percent (negative: the {subject}'s "
            "is larger); “FC diverged” (or another network's label, “ResNet (γ = 0) "
            f"diverged”): that network's run compared diverged while the {subject}'s "
            "finished.", ""]
    text += [f"## {claim_heading(study)}", ""]
    text += [f"- {line}" for line in lines] + ["", f"_{BEST_OF_N}_", "",
                                                f"_{UNCERTAINTY_NOTE}_", ""]
    if pair is not None:
        for other in pair[1]:
            text += [f"## {names[pair[0]]} vs {names[other]}, over plant draws", "",
                     f"Per grid point: plant draws where the {subject}'s advantage holds (its "
                     "norm lower, or it finished where the other diverged), where both "
                     "finished, and the decrease over those (median with its 95 % interval "
                     "over those plant draws from the order statistics, or with fewer than 6 "
                     "of them the range, which reaches no 95 %; "
                     f"{BAND[0]}th and {BAND[1]}th percentile, %); "
                     + ("≥ paper: plant draws with a decrease at least the paper's; "
                        if study.roles.reference is not None else "")
                     + "P(lower): the median over the plant draws of the probability that a "
                     f"run of the {subject} has the lower norm.", "",
                     spread_markdown(study, spread, other), ""]
    header = [symbol(k) for k in keys] + ["Architecture", "runs", "diverged", "share",
                                          "all diverged on"]
    body = [[show(rec[k]) for k in keys] + [
        rec["label"], str(rec["runs"]), str(rec["diverged"]),
        f"{100 * rec['diverged_share']:.1f} %" if math.isfinite(rec["diverged_share"])
        else "—", f"{rec['plants_all_diverged']} of {counted(rec['plants'], 'plant draw')}"]
        for rec in divergence.to_dict("records")]
    text += ["## Divergence", "", md_table(header, body, [True] * len(keys) + [False]
                                           + [True] * 4), ""]
    text += ["## Every grid point, plant draw and architecture", "",
             "Best-J and median runs' norms, the medians with their 95 % interval over the "
             "seeds.", "", _values_markdown(study, table), "",
             f"The {subject}'s decrease from each other network's norm, in percent (the "
             "medians' with their 95 % interval over the seeds); P(lower ‖e_rms‖): the "
             f"probability that a run of the {subject} has a lower ‖e_rms‖ than a run of that "
             "network.", "", _decrease_markdown(study, table), ""]
    return "\n".join(text)
