"""The decomposition's part of a report: sentences, Markdown and files of :mod:`~.decomposition`.

:func:`decomposition_report` is the one entry point: for a study with the architectures the
steps need it writes ``decomposition.md``, ``decomposition.csv`` (per grid point, plant draw,
statistic and metric), ``decomposition_spread.csv`` (over plant draws) and the figure
(:mod:`~.decomposition_figures`), and returns a :class:`Decomposition` whose ``lines`` are a
section for ``index.md``. :func:`decomposition_sentences` says, from the data, what part of
the ResNet's decrease of ‖e_rms‖ learning gives at the paper's settings and elsewhere.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from resnet_mc.pipeline.report.decomposition import (
    METRICS,
    ROLES,
    STEP_NAMES,
    STEPS,
    Roles,
    decomposition_spread,
    decomposition_table,
    roles,
)
from resnet_mc.pipeline.report.decomposition_figures import decomposition_figure
from resnet_mc.pipeline.report.metrics import METRIC_NAMES
from resnet_mc.pipeline.report.reference import Reference, load_reference
from resnet_mc.pipeline.report.render import fmt, md_table, write_csv
from resnet_mc.pipeline.report.selection import labels
from resnet_mc.pipeline.report.sweep import BAND, STATISTICS, point_text, show, symbol
from resnet_mc.pipeline.study import GridPoint, Study

#: How the sentences and tables name a statistic's runs.
RUNS = {"best": "the best-J run", "median": "the median run"}


@dataclass(frozen=True)
class Decomposition:
    """What :func:`decomposition_report` made: the per-draw table and the spread over plant
    draws (:mod:`~.decomposition`), the sentences, the Markdown section for ``index.md``
    (a ``##`` heading) and the files written."""

    table: pd.DataFrame
    spread: pd.DataFrame
    sentences: list[str]
    lines: list[str]
    files: list[Path]


def _percent(share: float) -> str:
    return f"{round(100 * share)} %"  # an int: never "-0 %"


def _share(rec: Mapping[str, Any], column: str, *, band: bool = False, note: str = "") -> str:
    """A median over plant draws and its 10–90 % range: ``12 % (5 to 20 %)``; with
    ``band``, ``12 % (10–90 %: 5 to 20 %)``; ``note`` inside the brackets, after the range.
    Shares are fractions, ``total_pct`` percent."""
    scale = 0.01 if column == "total_pct" else 1.0
    median, low, high = (scale * rec[f"{column}_{q}"] for q in ("median", *(f"p{b}" for b in
                                                                          BAND)))
    if not math.isfinite(median):
        return "—"
    where = f"{BAND[0]}–{BAND[1]} %: " if band else ""
    return f"{_percent(median)} ({where}{round(100 * low)} to {_percent(high)}{note})"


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
    return (f"{at}, learning gives {_share(rec, 'share_learning', band=True)} of the ResNet's "
            f"decrease of ‖e_rms‖ {_against(rec, who)}, so {before} % of it is there before "
            f"any weight adapts: the shortcut's feedback gives "
            f"{_share(rec, 'share_feedback')}, the frozen initial weights "
            f"{_share(rec, 'share_weights')} (medians over the {rec['draws_split']} of "
            f"{rec['draws']} plant draws where every run compared finished and the ResNet's "
            f"‖e_rms‖ is lower{others}; the decrease itself is {_share(rec, 'total_pct')} of "
            f"the comparator's ‖e_rms‖). Learning lowers ‖e_rms‖ on {rec['learning_helps']} "
            f"of {rec['draws']} plant draws, the shortcut's feedback on "
            f"{rec['feedback_helps']}, the initial weights on {rec['weights_helps']}.")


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
                _share(rec, "share_learning", note=f", on {rec['draws_split']} of "
                                                   f"{rec['draws']} plant draws")
                if rec["draws_split"]
                else "not split on any plant draw"))
        lines.append(f"At the {'other ' if head else ''}grid points, on {RUNS[statistic]}, "
                     "learning gives this share of the ResNet's decrease of ‖e_rms‖ (median "
                     f"and {BAND[0]}–{BAND[1]} % over plant draws): " + "; ".join(cells) + ".")
    return lines


def _helps(rec: Mapping[str, Any], step: str) -> str:
    cell = f"{rec[f'{step}_helps']} of {rec['draws']}"
    if rec[f"{step}_from_divergence"]:
        cell += f" ({rec[f'{step}_from_divergence']} from divergence)"
    if rec[f"{step}_to_divergence"]:
        cell += f"; diverges on {rec[f'{step}_to_divergence']}"
    return cell


def _spread_markdown(study: Study, rows: pd.DataFrame) -> str:
    """One row per grid point: comparator, draws split, each step's share and where it helps."""
    keys = list(study.grid_columns)
    header = ([symbol(k) for k in keys] or ["grid point"]) + [
        "comparator", "split on", "decrease"] + [
        cell for s in STEPS for cell in (f"{STEP_NAMES[s]}: share", "helps on")] + ["not split"]
    body = []
    for rec in rows.to_dict("records"):
        vs = rec["draws_vs_baseline"]
        comparator = "none" if vs == rec["draws"] else f"FC (none on {vs})" if vs else "FC"
        body.append(([show(rec[k]) for k in keys] or ["all runs"]) + [
            comparator, f"{rec['draws_split']} of {rec['draws']}", _share(rec, "total_pct"),
            *[c for s in STEPS for c in (_share(rec, f"share_{s}"), _helps(rec, s))],
            rec["not_split"] or "—"])
    return md_table(header, body, [True] * max(len(keys), 1) + [False] + [True] * 8 + [False])


def _comparators(who: Roles, names: Mapping[str, str]) -> str:
    if who.dense is None or who.baseline is None:
        return names[who.dense or str(who.baseline)]
    return f"{names[who.dense]}, or {names[who.baseline]} where its run diverged"


def _section(study: Study, spread: pd.DataFrame, who: Roles, sentences: Sequence[str],
             figure: tuple[str, str, list[Path]]) -> list[str]:
    """The ``##`` section: what the steps are, the sentences, the tables, the figure."""
    names = labels(study)
    stem, caption, _ = figure
    text = ["## Where the ResNet's advantage comes from", "",
            f"The decrease of each norm from the comparator ({_comparators(who, names)}) to "
            f"the adaptive ResNet, split into three steps: the shortcut's feedback (to "
            f"{names[who.identity]}), the random initial weights (to {names[who.frozen]}) and "
            f"learning (to {names[who.resnet]}). Share: a step's decrease over the whole "
            "decrease, given on the plant draws where every run compared finished and the "
            "ResNet's norm is lower (the three shares then sum to 100 %); per grid point the "
            f"median (and {BAND[0]}–{BAND[1]} % range) of each share over those plant draws. "
            "Decrease: the whole one, in percent of the comparator's norm. Helps on: plant "
            "draws where the step lowers the norm (or ends a divergence). "
            "[Every plant draw](decomposition.md) · [CSV](decomposition.csv) · "
            "[over plant draws](decomposition_spread.csv); docs/ablation.md explains it.", ""]
    text += [f"- {line}" for line in sentences] + [""]
    for metric in METRICS:
        for statistic in STATISTICS:
            rows = spread[(spread["metric"] == metric) & (spread["statistic"] == statistic)]
            text += [f"### {METRIC_NAMES[metric]}, {RUNS[statistic].removeprefix('the ')}s",
                     "", _spread_markdown(study, rows), ""]
    text += [f"### {stem}", "", caption, "", f"![{stem}]({stem}.png)", "",
             f"[PNG]({stem}.png) · [PDF]({stem}.pdf)", ""]
    return text


def _draws_markdown(study: Study, table: pd.DataFrame, who: Roles) -> str:
    """Every plant draw's split of ‖e_rms‖."""
    keys = list(study.grid_columns)
    names = labels(study)
    header = [symbol(k) for k in keys] + [
        "plant", "runs", "comparator", "‖e_rms‖: comparator",
        *[names[n] for n in (who.identity, who.frozen, who.resnet)], "decrease",
        *[STEP_NAMES[s] for s in STEPS], "not split"]
    body = []
    for rec in table[table["metric"] == "e_rms"].to_dict("records"):
        shares = ["—" if rec["reason"] else _percent(rec[f"share_{s}"]) for s in STEPS]
        body.append([show(rec[k]) for k in keys] + [
            "—" if pd.isna(rec["plant_seed"]) else str(rec["plant_seed"]), rec["statistic"],
            rec["comparator"], *[fmt(rec[f"value_{r}"]) for r in ROLES],
            f"{rec['total_pct']:.1f} %" if math.isfinite(rec["total_pct"]) else "—", *shares,
            rec["reason"] or "—"])
    return md_table(header, body, [True] * (len(keys) + 1) + [False, False] + [True] * 8
                    + [False])


def decomposition_report(study: Study, frame: pd.DataFrame, folder: Path
                         ) -> Decomposition | None:
    """The decomposition of a study's stored rows (all grid points; one for a study without
    a sweep), written into ``folder`` (which exists): ``decomposition.md``,
    ``decomposition.csv``, ``decomposition_spread.csv`` and the figure. None, and nothing
    written, when the study lacks an adaptive ResNet, a frozen ResNet, ``identity`` or both
    comparators (an adaptive fully-connected DNN, ``none``)."""
    who = roles(study)
    if who is None:
        return None
    reference = load_reference(study.name)
    table = decomposition_table(study, frame, who)
    spread = decomposition_spread(study, table, who)
    sentences = decomposition_sentences(study, spread, who, reference)
    figure = decomposition_figure(study, spread, reference, folder)
    section = _section(study, spread, who, sentences, figure)
    page = [f"# Decomposition: {study.name}, every plant draw", "",
            "The ResNet's decrease of ‖e_rms‖ at each grid point, plant draw and statistic: "
            "each architecture's run (best-J or median; “diverged”: it diverged), the "
            "decrease from the comparator to the ResNet in percent of the comparator's, and "
            "each step's share of it, or why there is none. The spread over plant draws, the "
            "other norms and the figure are in index.md; every number is in "
            "decomposition.csv.", "", _draws_markdown(study, table, who), ""]
    (folder / "decomposition.md").write_text("\n".join(page), encoding="utf-8")
    files = [folder / "decomposition.md", write_csv(table, folder / "decomposition.csv"),
             write_csv(spread, folder / "decomposition_spread.csv"), *figure[2]]
    return Decomposition(table, spread, sentences, section, files)
