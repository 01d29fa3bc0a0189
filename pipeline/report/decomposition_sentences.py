"""The decomposition's sentences (:mod:`~.decomposition`): what part of the ResNet's decrease
of ‖e_rms‖ learning gives, said from the spread over plant draws, and the few formats of a
share that its sentences and tables (:mod:`~.decomposition_report`) write.

:func:`decomposition_sentences` says it in detail at each grid point at the paper's settings
(or a study's one point) and compactly at every other grid point; every number in it is a
column of ``decomposition_spread.csv``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import pandas as pd

from resnet_mc.pipeline.report.decomposition import Roles
from resnet_mc.pipeline.report.reference import Reference
from resnet_mc.pipeline.report.sweep import BAND, point_text, show
from resnet_mc.pipeline.study import GridPoint, Study

#: How the sentences and tables name a statistic's runs.
RUNS = {"best": "the best-J run", "median": "the median run"}


def percent(share: float) -> str:
    """A fraction in whole percent: ``12 %``."""
    return f"{round(100 * share)} %"  # an int: never "-0 %"


def share_text(rec: Mapping[str, Any], column: str, *, band: bool = False,
               note: str = "") -> str:
    """A median over plant draws and its 10–90 % range: ``12 % (5 to 20 %)``; with
    ``band``, ``12 % (10–90 %: 5 to 20 %)``; ``note`` inside the brackets, after the range.
    Shares are fractions, ``total_pct`` percent."""
    scale = 0.01 if column == "total_pct" else 1.0
    median, low, high = (scale * rec[f"{column}_{q}"] for q in ("median", *(f"p{b}" for b in
                                                                          BAND)))
    if not math.isfinite(median):
        return "—"
    where = f"{BAND[0]}–{BAND[1]} %: " if band else ""
    return f"{percent(median)} ({where}{round(100 * low)} to {percent(high)}{note})"


def _where(study: Study, point: GridPoint, who: Roles) -> str:
    if point.values:
        return point_text(point)
    sigma_e = study.architecture(who.resnet).controller.sigma_e
    return f"this study's settings (σ_e = {show(sigma_e)})"


def _against(rec: Mapping[str, Any], who: Roles) -> str:
    """From which comparator the decrease is, in words."""
    if who.dense is None or rec["draws_vs_baseline"] == rec["draws"]:
        return ("from the controller without a network (`none`"
                + ("; the fully-connected DNN diverged)" if who.dense else ")"))
    if rec["draws_vs_baseline"]:
        return (f"from the fully-connected DNN (from `none` on {rec['draws_vs_baseline']} "
                "plant draws, where the DNN's run diverged)")
    return "from the fully-connected DNN"


def _at_paper(reference: Reference, point: GridPoint) -> bool:
    """The point is at the paper's settings (of the swept ones that the paper gives)."""
    return all(reference.settings.get(k, v) == v for k, v in point.values)


def _headline(study: Study, rec: Mapping[str, Any], point: GridPoint, who: Roles) -> str:
    at = f"At {_where(study, point, who)}, on {RUNS[rec['statistic']]}"
    if not rec["draws_split"]:
        return (f"{at}, the ResNet's decrease of ‖e_rms‖ cannot be split on any of the "
                f"{rec['draws']} plant draws ({rec['not_split']}).")
    others = f"; on the others: {rec['not_split']}" if rec["not_split"] else ""
    before = round(100 - 100 * rec["share_learning_median"])
    return (f"{at}, learning gives {share_text(rec, 'share_learning', band=True)} of the "
            f"ResNet's decrease of ‖e_rms‖ {_against(rec, who)}, so {before} % of it is there "
            f"before any weight adapts: the shortcut's feedback gives "
            f"{share_text(rec, 'share_feedback')}, the frozen initial weights "
            f"{share_text(rec, 'share_weights')} (medians over the {rec['draws_split']} of "
            f"{rec['draws']} plant draws where every run compared finished and the ResNet's "
            f"‖e_rms‖ is lower{others}; the decrease itself is {share_text(rec, 'total_pct')} "
            f"of the comparator's ‖e_rms‖). Learning lowers ‖e_rms‖ on "
            f"{rec['learning_helps']} of {rec['draws']} plant draws, the shortcut's feedback "
            f"on {rec['feedback_helps']}, the initial weights on {rec['weights_helps']}.")


def decomposition_sentences(study: Study, spread: pd.DataFrame, who: Roles,
                            reference: Reference) -> list[str]:
    """What part of the ResNet's decrease of ‖e_rms‖ learning gives, in sentences: in detail
    at each grid point at the paper's settings (or the study's one point), then learning's
    share at every other grid point; every number from ``spread``."""
    rows = spread[spread["metric"] == "e_rms"].set_index(["point", "statistic"])
    points = study.grid_points()
    head = [p for p in points if _at_paper(reference, p)]
    lines = [_headline(study, rows.loc[(p.index, s)].to_dict() | {"statistic": s}, p, who)
             for p in head for s in ("median", "best")]
    others = [p for p in points if p not in head]
    for statistic in ("median", "best") if others else ():
        cells = []
        for point in others:
            rec = rows.loc[(point.index, statistic)]
            cells.append(f"{point_text(point)}: " + (
                share_text(rec, "share_learning", note=f", on {rec['draws_split']} of "
                                                       f"{rec['draws']} plant draws")
                if rec["draws_split"]
                else "not split on any plant draw"))
        lines.append(f"At the {'other ' if head else ''}grid points, on {RUNS[statistic]}, "
                     "learning gives this share of the ResNet's decrease of ‖e_rms‖ (median "
                     f"and {BAND[0]}–{BAND[1]} % over plant draws): " + "; ".join(cells) + ".")
    return lines
