"""What a sweep shows about the paper's claim (the ResNet's ‖e_rms‖ 63.93 % below the
fully-connected DNN's), in sentences, every number computed from the sweep's spreads.

:func:`claim_lines` gives the verdict over the whole grid (where the ResNet's advantage
holds, how large it is, with the median decrease's interval over the plant draws, where it
reaches the paper's decrease, at the best-J and at the median runs), then one sentence per
grid point, with the chance that a run of the ResNet has the lower ‖e_rms‖.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import pandas as pd

from resnet_mc.pipeline.report.reference import NO_REFERENCE, Reference
from resnet_mc.pipeline.report.statistics import versus
from resnet_mc.pipeline.report.sweep import BAND, point_text, show, symbol
from resnet_mc.pipeline.study import GridPoint, Study


def _size(rec: Mapping[str, Any]) -> str:
    """The decrease over the plant draws compared: one value, or the median with its 95 %
    interval over those plant draws and the band."""
    if rec["plants_compared"] == 1:
        return f"{rec['median_pct']:.1f} %"
    low, high = rec["median_pct_lo"], rec["median_pct_hi"]
    interval = "" if math.isnan(low) else f"95 % CI {low:.1f} to {high:.1f} %; "
    return (f"median {rec['median_pct']:.1f} % ({interval}{BAND[0]}–{BAND[1]} %: "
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
        if not math.isnan(m["p_resnet_lower_median"]):
            text += (f" A run of the ResNet has a lower ‖e_rms‖ than a run of the "
                     f"fully-connected DNN with probability {m['p_resnet_lower_median']:.3f} "
                     f"(the median over the {_plural(m['plants'], 'plant draw')}).")
        lines.append(text)
    return lines
