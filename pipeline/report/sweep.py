"""The sensitivity report of a swept study: Table I's statistics at every grid point.

A study with a ``[sweep]`` is reported per grid point (the swept settings' values), plant
draw and architecture, with the helpers of :mod:`~resnet_mc.pipeline.tables` applied to
the rows of each grid point as if that point were a study of its own (it is:
``point.study``):

- :func:`sensitivity_table`: per grid point, plant draw and architecture: runs, diverged
  share, the best-J run's ‖e_rms‖ and ‖f̃_rms‖ (:func:`~tables.table1`), the median run's
  (a diverged run counting as +inf, :func:`~tables.distribution_summary`), and the
  ResNet's decrease from that architecture's norms (:func:`~tables.improvements`: the
  fully-connected DNN and every other network, not ``none``), with whether the runs
  compared diverged.
- :func:`improvement_spread`: per grid point, over the plant draws: on how many the
  ResNet's norm is lower, on how many the other network's run diverged (and the ResNet's
  did not), and the median and 10th / 90th percentile of the decrease where both finished.
- :func:`divergence_spread`: per grid point and architecture, the share of runs diverged
  and of plant draws where every run diverged.
- :func:`claim_lines`: what the sweep shows about the paper's claim (the ResNet's
  ‖e_rms‖ 63.93 % below the fully-connected DNN's), in sentences, every number computed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from resnet_mc.pipeline.report.metrics import BEST_OF_N_NOTE, METRIC_NAMES
from resnet_mc.pipeline.report.reference import NO_REFERENCE, Reference
from resnet_mc.pipeline.report.render import fmt, md_table
from resnet_mc.pipeline.report.selection import labels, table1
from resnet_mc.pipeline.report.statistics import distribution_summary, improvements, versus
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


def point_text(point: GridPoint) -> str:
    """A grid point in words: ``σ_e = 5`` (``σ_e = 5, dt = 0.0005``)."""
    return ", ".join(f"{symbol(k)} = {show(v)}" for k, v in point.values)


def short_name(study: Study, name: str) -> str:
    """How a cell names an architecture: ``FC`` for the fully-connected DNN, ``ResNet``."""
    kind = study.architecture(name).kind
    return {"fully-connected": "FC", "resnet": "ResNet"}.get(kind, name)


def point_rows(study: Study, frame: pd.DataFrame, point: GridPoint) -> pd.DataFrame:
    """The stored rows of one grid point (those whose grid columns hold its values)."""
    mask = np.ones(len(frame), dtype=bool)
    for key, value in point.values:
        mask &= (frame[key] == value).to_numpy()
    return frame[mask]


# ------------------------------------------------------------------------------------------
# per grid point, plant draw and architecture
# ------------------------------------------------------------------------------------------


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
    counting as +inf), ``t_diverged_median``, and for every network the ResNet is compared
    with (:func:`~tables.versus`): ``decrease_<statistic>_<metric>_pct``, the ResNet's
    decrease from its norm in percent (NaN where a run compared diverged), and
    ``comparison_<statistic>`` (``compared``, ``other diverged``, ``resnet diverged``,
    ``both diverged``, ``no runs``). Empty strings and NaN on the other rows.
    """
    pair = versus(study)
    records: list[dict[str, Any]] = []
    for point in study.grid_points():
        sub = point_rows(study, frame, point)
        rows = table1(point.study, sub)
        summary = distribution_summary(point.study, sub)
        improvement = improvements(point.study, rows, summary, reference)
        medians = {(_key(p), a): rec for p, a, rec in
                   zip(summary["plant_seed"], summary["architecture"],
                       summary.to_dict("records"), strict=True)}
        decrease = {(_key(p), v, s, m): x for p, v, s, m, x in
                    zip(improvement["plant_seed"], improvement["versus"],
                        improvement["statistic"], improvement["metric"],
                        improvement["improvement_pct"], strict=True)}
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
                **{f"median_{m}": float(med[f"{m}_p50"]) for m in METRICS},
                "t_diverged_median": r.t_diverged_median,
            }
            compared = pair is not None and r.architecture in pair[1]
            for statistic in STATISTICS:
                for metric in METRICS:
                    record[f"decrease_{statistic}_{metric}_pct"] = (
                        decrease[(plant, r.architecture, statistic, metric)] if compared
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


# ------------------------------------------------------------------------------------------
# over plant draws
# ------------------------------------------------------------------------------------------


def improvement_spread(study: Study, table: pd.DataFrame,
                       reference: Reference = NO_REFERENCE) -> pd.DataFrame:
    """Per grid point, compared network, statistic and metric: the spread over plant draws.

    Columns: the grid columns, ``point`` (its index), ``versus``, ``statistic``,
    ``metric``, ``plants``; ``plants_compared`` (both runs finished),
    ``plants_resnet_lower`` (of those, the ResNet's norm is lower),
    ``plants_other_diverged`` (the other's run diverged, the ResNet's did not),
    ``plants_resnet_diverged``, ``plants_both_diverged``, ``plants_advantage``
    (``plants_resnet_lower + plants_other_diverged``) and its share of the plants,
    ``plants_at_least_paper`` (a decrease at least the paper's), and the median, 10th and
    90th percentile (linear interpolation), min and max of the decrease over the plants
    compared, and ``paper_pct`` (the paper's decrease, fully-connected only).
    """
    pair = versus(study)
    records = []
    if pair is None:
        return pd.DataFrame(records)
    kinds = {a.name: a.kind for a in study.architectures}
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
                    paper = (reference.improvement.get(metric, math.nan)
                             if kinds[other] == "fully-connected" else math.nan)
                    q = (np.percentile(defined, [50, *BAND]) if len(defined)
                         else [math.nan] * 3)
                    lower = int((defined > 0).sum())
                    other_div = int((outcome == OTHER_DIVERGED).sum())
                    plants = len(mine)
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
                        "median_pct": q[0], f"p{BAND[0]}_pct": q[1], f"p{BAND[1]}_pct": q[2],
                        "min_pct": defined.min() if len(defined) else math.nan,
                        "max_pct": defined.max() if len(defined) else math.nan,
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


# ------------------------------------------------------------------------------------------
# the claim, in words
# ------------------------------------------------------------------------------------------


def _size(rec: Mapping[str, Any]) -> str:
    """The decrease over the plant draws compared: one value, or median and band."""
    if rec["plants_compared"] == 1:
        return f"{rec['median_pct']:.1f} %"
    return (f"median {rec['median_pct']:.1f} % ({BAND[0]}–{BAND[1]} %: "
            f"{rec[f'p{BAND[0]}_pct']:.1f} to {rec[f'p{BAND[1]}_pct']:.1f} %)")


def points_text(points: Sequence[GridPoint]) -> str:
    """Grid points in words: ``σ_e ∈ {1, 2, 5}`` for one swept key, else each point's."""
    if not points:
        return "no grid point"
    if len(points) == 1:
        return point_text(points[0])
    if len(points[0].values) == 1:
        key = points[0].values[0][0]
        return f"{symbol(key)} ∈ {{{', '.join(show(p.values[0][1]) for p in points)}}}"
    return "; ".join(point_text(p) for p in points)


def _plural(count: int, word: str) -> str:
    return f"{count} {word}" + ("" if count == 1 else "s")


def claim_lines(study: Study, spread: pd.DataFrame, divergence: pd.DataFrame,
                reference: Reference = NO_REFERENCE) -> list[str]:
    """What the sweep shows about the paper's claim, ResNet vs the fully-connected DNN.

    First the verdict over the whole grid (where the ResNet's advantage holds, how large
    it is, where it reaches the paper's decrease, at the best-J and at the median runs),
    then one sentence per grid point. Every number comes from ``spread`` and
    ``divergence``; the paper's decrease and settings from ``reference``.
    """
    pair = versus(study)
    dense = next((a.name for a in study.architectures if a.kind == "fully-connected"), None)
    if pair is None or dense is None:
        return ["The study has no ResNet and fully-connected DNN to compare: the sweep says "
                "nothing about the paper's claim."]
    resnet = pair[0]
    baseline = next((a.name for a in study.architectures if a.kind == "none"), None)
    paper_e = reference.improvement.get("e_rms")
    n_plants = len(study.plant.plant_seeds())
    points = study.grid_points()
    fc = spread[spread["versus"] == dense]

    def rows(statistic: str, metric: str) -> list[dict[str, Any]]:
        return fc[(fc["statistic"] == statistic) & (fc["metric"] == metric)].to_dict("records")

    best_e, median_e, best_f = rows("best", "e_rms"), rows("median", "e_rms"), \
        rows("best", "f_tilde_rms")
    where = {r["point"]: point_text(points[r["point"]]) for r in best_e}
    settings = "".join(f", {symbol(k)} = {show(reference.settings[k])}"
                       for k in study.grid_columns if k in reference.settings)
    lines = [("The paper's claim: the ResNet's ‖e_rms‖ is "
              + (f"{paper_e:.2f} % " if paper_e is not None else "")
              + f"below the fully-connected DNN's (best-J runs, one plant draw{settings}). "
              f"This sweep: {len(points)} grid points × {n_plants} plant draws × "
              f"{len(study.monte_carlo.seed_range())} seeds per architecture.")]

    total = sum(r["plants"] for r in best_e)
    holds = sum(r["plants_advantage"] for r in best_e)
    by_divergence = sum(r["plants_other_diverged"] for r in best_e)
    if not total:
        return lines + ["No runs of the ResNet and the fully-connected DNN are stored."]
    everywhere = points_text([points[r["point"]] for r in best_e
                              if r["plants_advantage"] == r["plants"]])
    partly = [f"{where[r['point']]} ({r['plants_advantage']} of {r['plants']})"
              for r in best_e if r["plants_advantage"] < r["plants"]]
    lines.append(
        f"Where the ResNet's advantage holds (its best-J ‖e_rms‖ lower than the "
        f"fully-connected DNN's, or it finished where the fully-connected DNN diverged in "
        f"every run): on {holds} of {total} (grid point, plant draw) pairs "
        f"({100 * holds / total:.0f} %), {by_divergence} of them by the fully-connected DNN "
        f"diverging. On every plant draw at {everywhere}"
        + (f"; on fewer at: {', '.join(partly)}." if partly else "."))
    compared = [r for r in best_e if r["plants_compared"]]
    if compared:
        sizes = "; ".join(f"{where[r['point']]}: {_size(r)}, {r['plants_compared']} of "
                          f"{r['plants']} compared" for r in compared)
        lines.append(f"How large, where both finished (decrease of the best-J ‖e_rms‖ over "
                     f"the plant draws): {sizes}.")
        lo = min(compared, key=lambda r: r["median_pct"])
        hi = max(compared, key=lambda r: r["median_pct"])
        if len(compared) > 1:
            lines.append(f"The median decrease runs from {lo['median_pct']:.1f} % "
                         f"({where[lo['point']]}) to {hi['median_pct']:.1f} % "
                         f"({where[hi['point']]}).")
        if paper_e is not None:
            reach = points_text([points[r["point"]] for r in compared
                                 if r["median_pct"] >= paper_e])
            n_reach = sum(r["plants_at_least_paper"] for r in compared)
            n_comp = sum(r["plants_compared"] for r in compared)
            lines.append(
                f"The paper's {paper_e:.2f} % or more: as the median over plant draws at "
                f"{reach}; on {n_reach} of the {n_comp} "
                f"(grid point, plant draw) pairs where both finished "
                f"({100 * n_reach / n_comp:.0f} %).")
    else:
        lines.append("On no grid point and plant draw did both finish a run: no decrease can "
                     "be computed.")
    med = [r for r in median_e if r["plants_compared"]]
    if med:
        lower = sum(r["plants_resnet_lower"] for r in med)
        n_med = sum(r["plants_compared"] for r in med)
        lines.append(
            f"At the median runs (the typical run, not the luckiest): the ResNet's ‖e_rms‖ "
            f"is lower on "
            f"{lower} of the {n_med} pairs where both median runs finished; decrease "
            + "; ".join(f"{where[r['point']]}: {_size(r)}" for r in med) + ".")
    else:
        lines.append("At the median runs: on no grid point and plant draw did both median "
                     "runs finish.")

    for b, m, f in zip(best_e, median_e, best_f, strict=True):
        div = divergence[divergence["point"] == b["point"]].set_index("architecture")
        fc_all = int(div.loc[dense, "plants_all_diverged"])
        res_all = int(div.loc[resnet, "plants_all_diverged"])
        text = (f"{where[b['point']]}: the fully-connected DNN diverged in every run on "
                f"{fc_all} of {_plural(b['plants'], 'plant draw')} "
                f"({100 * div.loc[dense, 'diverged_share']:.0f} % of its runs), the ResNet on "
                f"{res_all} ({100 * div.loc[resnet, 'diverged_share']:.0f} %)")
        if baseline is not None:
            text += (f", the robust controller alone (none) on "
                     f"{int(div.loc[baseline, 'plants_all_diverged'])}")
        text += "."
        if b["plants_compared"]:
            at_paper = (f"; at least the paper's {paper_e:.2f} % on "
                        f"{b['plants_at_least_paper']}" if paper_e is not None else "")
            text += (f" Where both finished, the ResNet's best-J ‖e_rms‖ is lower on "
                     f"{b['plants_resnet_lower']} of {b['plants_compared']}; decrease "
                     f"{_size(b)}{at_paper}; of ‖f̃_rms‖ {_size(f)}.")
        if b["plants_resnet_diverged"] or b["plants_both_diverged"]:
            text += (f" The ResNet diverged in every run where the fully-connected DNN "
                     f"finished on {b['plants_resnet_diverged']}, both on "
                     f"{b['plants_both_diverged']}.")
        text += (" Median runs: " + (f"lower on {m['plants_resnet_lower']} of "
                                     f"{m['plants_compared']}; decrease {_size(m)}."
                                     if m["plants_compared"] else "never both finished."))
        lines.append(text)
    return lines


# ------------------------------------------------------------------------------------------
# Markdown
# ------------------------------------------------------------------------------------------


def _decrease_cell(study: Study, rec: Mapping[str, Any], statistic: str, metric: str) -> str:
    outcome = rec[f"comparison_{statistic}"]
    if not outcome:
        return ""
    if outcome == COMPARED:
        return f"{rec[f'decrease_{statistic}_{metric}_pct']:.1f} %"
    other = short_name(study, rec["architecture"])
    return {OTHER_DIVERGED: f"{other} diverged", RESNET_DIVERGED: "ResNet diverged",
            BOTH_DIVERGED: "both diverged", NO_RUNS: "no runs"}[outcome]


def spread_markdown(study: Study, spread: pd.DataFrame, versus_name: str) -> str:
    """The spread over plant draws of the decrease vs one network, a row per grid point."""
    keys = list(study.grid_columns)
    rows = spread[spread["versus"] == versus_name]
    header = [symbol(k) for k in keys] + ["statistic", "metric", "advantage", "compared",
                                          "ResNet lower", "other diverged", "median",
                                          f"p{BAND[0]}", f"p{BAND[1]}", "≥ paper"]
    body = []
    for rec in rows.to_dict("records"):
        body.append([show(rec[k]) for k in keys] + [
            rec["statistic"], METRIC_NAMES[rec["metric"]],
            f"{rec['plants_advantage']} of {rec['plants']}",
            str(rec["plants_compared"]), str(rec["plants_resnet_lower"]),
            str(rec["plants_other_diverged"]),
            *[fmt(rec[c], 1) for c in ("median_pct", f"p{BAND[0]}_pct", f"p{BAND[1]}_pct")],
            str(rec["plants_at_least_paper"]) if math.isfinite(rec["paper_pct"]) else "—"])
    return md_table(header, body, [True] * len(keys) + [False, False] + [True] * 8)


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
    text += [f"- {line}" for line in lines] + ["", f"_{BEST_OF_N}_", ""]
    if pair is not None:
        for other in pair[1]:
            text += [f"## ResNet vs {names[other]}, over plant draws", "",
                     "Per grid point: plant draws where the ResNet's advantage holds (its "
                     "norm lower, or it finished where the other diverged), where both "
                     "finished, and the decrease over those (median, "
                     f"{BAND[0]}th and {BAND[1]}th percentile, %); ≥ paper: plant draws with "
                     "a decrease at least the paper's.", "",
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
        "decrease best ‖f̃_rms‖", "decrease median ‖f̃_rms‖"]
    body = []
    for rec in table.to_dict("records"):
        best = [fmt(rec[f"best_{m}"]) if not pd.isna(rec["best_seed"]) else
                ("diverged" if rec["runs"] else "—") for m in METRICS]
        body.append([show(rec[k]) for k in keys] + [
            "—" if pd.isna(rec["plant_seed"]) else str(rec["plant_seed"]), rec["label"],
            str(rec["runs"]), f"{rec['diverged']} ({100 * rec['diverged_share']:.0f} %)"
            if rec["runs"] else "0",
            best[0], fmt(rec["median_e_rms"]), best[1], fmt(rec["median_f_tilde_rms"]),
            *[_decrease_cell(study, rec, s, m) for m in METRICS for s in STATISTICS]])
    text += ["## Every grid point, plant draw and architecture", "",
             "Decrease columns: the ResNet's, from this row's architecture's norm.", "",
             md_table(header, body, [True] * (len(keys) + 1) + [False] + [True] * 10), ""]
    return "\n".join(text)

