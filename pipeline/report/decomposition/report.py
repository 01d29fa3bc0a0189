"""The decomposition's part of a report: the Markdown and files of :mod:`~.decomposition`.

:func:`decomposition_report` is the one entry point: for a study with the architectures the
steps need it writes ``decomposition.md``, ``decomposition.csv`` (per grid point, plant draw,
statistic and metric), ``decomposition_spread.csv`` (over plant draws) and the figure
(:mod:`~.decomposition_figures`), and returns a :class:`Decomposition` whose ``lines`` are a
section for ``index.md``, with the sentences of :mod:`~.decomposition_sentences`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from resnet_mc.pipeline.report.decomposition.figures import decomposition_figure
from resnet_mc.pipeline.report.decomposition.sentences import (
    RUNS,
    decomposition_sentences,
    fine_band,
    fine_percent,
    percent,
    share_text,
)
from resnet_mc.pipeline.report.decomposition.steps import (
    METRICS,
    ROLES,
    STEPS,
    Roles,
    decomposition_spread,
    decomposition_table,
    roles,
)
from resnet_mc.pipeline.report.metrics import METRIC_NAMES
from resnet_mc.pipeline.report.page.cells import md_table, num, write_csv
from resnet_mc.pipeline.report.reference import study_reference
from resnet_mc.pipeline.report.selection import labels
from resnet_mc.pipeline.report.sweep.grid import BAND, STATISTICS, show, symbol
from resnet_mc.pipeline.study import Study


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


#: A step as a column's header names it.
SHORT_STEPS = {"feedback": "feedback", "weights": "init. weights", "learning": "learning"}


def _helps(rec: Mapping[str, Any], step: str) -> str:
    cell = f"{rec[f'{step}_helps']} of {rec['draws']}"
    if rec[f"{step}_from_divergence"]:
        cell += f" ({rec[f'{step}_from_divergence']} from divergence)"
    if rec[f"{step}_to_divergence"]:
        cell += f"; diverges on {rec[f'{step}_to_divergence']}"
    return cell


def _short(who: Roles, names: Mapping[str, str]) -> dict[str, str]:
    """Each architecture's label as a cell names it (``FC``, ``none``, ``identity``,
    ``frozen``, ``ResNet``)."""
    short = {who.dense: "FC", who.baseline: "none", who.identity: "identity",
             who.frozen: "frozen", who.resnet: "ResNet"}
    return {names[name]: text for name, text in short.items() if name is not None}


def _reasons(text: str, short: Mapping[str, str]) -> str:
    """Why a draw is not split, with the architectures' short names:
    ``6 × diverged: FC, none, identity, frozen``."""
    if not text:
        return "—"
    for label, name in sorted(short.items(), key=lambda item: -len(item[0])):
        text = text.replace(label, name)
    return text.replace(" and ", ", ")


def _keys(study: Study) -> list[str]:
    return [symbol(k) for k in study.grid_columns] or ["grid point"]


def _point(study: Study, rec: Mapping[str, Any]) -> list[str]:
    return [show(rec[k]) for k in study.grid_columns] or ["all runs"]


def _spread_markdown(study: Study, rows: pd.DataFrame, short: Mapping[str, str]) -> str:
    """Per grid point: the comparator, the draws split, the decrease and each step's share
    (median and 10–90 % over those draws)."""
    width = len(_keys(study))
    body = []
    for rec in rows.to_dict("records"):
        vs = rec["draws_vs_baseline"]
        comparator = "none" if vs == rec["draws"] else f"FC (none on {vs})" if vs else "FC"
        body.append(_point(study, rec) + [
            comparator, f"{rec['draws_split']} of {rec['draws']}", share_text(rec, "total_pct"),
            *[share_text(rec, f"share_{s}") for s in STEPS]])
    header = _keys(study) + ["comparator", "split on", "decrease"] + [
        f"{SHORT_STEPS[s]}" for s in STEPS]
    return md_table(header, body, [True] * width + [False] + [True] * 5)


def _helps_markdown(study: Study, rows: pd.DataFrame, short: Mapping[str, str]) -> str:
    """Per grid point: on how many draws each step lowers the norm (or ends a divergence),
    and why the others are not split."""
    width = len(_keys(study))
    body = [_point(study, rec) + [_helps(rec, s) for s in STEPS]
            + [_reasons(rec["not_split"], short)] for rec in rows.to_dict("records")]
    return md_table(_keys(study) + [SHORT_STEPS[s] for s in STEPS] + ["not split"], body,
                    [True] * width + [True] * 3 + [False])


def _ended_markdown(study: Study, spread: pd.DataFrame) -> str:
    """One row per grid point and statistic of ‖e_rms‖: on how many draws the comparator
    diverged and which step ends it on how many."""
    width = len(_keys(study))
    header = _keys(study) + ["run", "diverged on", *[SHORT_STEPS[s] for s in STEPS],
                             "none (ResNet diverged too)"]
    body = []
    for rec in spread[spread["metric"] == "e_rms"].to_dict("records"):
        never = str(rec["ended_never"]) + (f"; no runs on {rec['ended_no_runs']}"
                                           if rec["ended_no_runs"] else "")
        body.append(_point(study, rec) + [
            RUNS[rec["statistic"]].removeprefix("the "),
            f"{rec['draws_diverged']} of {rec['draws']}",
            *[str(rec[f"ended_{s}"]) for s in STEPS], never])
    return md_table(header, body, [True] * width + [False] + [True] * 5)


def _from_identity_markdown(study: Study, spread: pd.DataFrame) -> str:
    """Where the comparator diverged and identity finished: the decrease from identity's
    ‖e_rms‖ and its split into the initial weights and learning."""
    width = len(_keys(study))
    header = _keys(study) + ["run", "split on", "decrease", "init. weights", "learning"]
    body = []
    for rec in spread[(spread["metric"] == "e_rms")
                      & (spread["draws_from_identity"] > 0)].to_dict("records"):
        body.append(_point(study, rec) + [
            RUNS[rec["statistic"]].removeprefix("the "),
            f"{rec['draws_from_identity']} of {rec['ended_feedback']}",
            share_text(rec, "from_identity_pct"),
            fine_band(rec, "from_identity_share_weights", where=""),
            fine_band(rec, "from_identity_share_learning", where="")])
    return md_table(header, body, [True] * width + [False] + [True] * 4)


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
            f"median (and {BAND[0]}–{BAND[1]} % range) of each share over those plant draws "
            "(columns feedback, init. weights, learning). "
            "Decrease: the whole one, in percent of the comparator's norm. Helps on: plant "
            "draws where the step lowers the norm (or ends a divergence). "
            "[Every plant draw](decomposition.md) · [CSV](decomposition.csv) · "
            "[over plant draws](decomposition_spread.csv); docs/ablation.md explains it.", ""]
    text += [f"- {line}" for line in sentences] + [""]
    short = _short(who, names)
    if spread["draws_diverged"].any():
        text += ["### Where the comparator diverged, ‖e_rms‖", "",
                 "There is no decrease from a comparator that diverged. Per grid point: on how "
                 "many plant draws it diverged and which step first ends the divergence (its "
                 "end is the first run to finish: identity, the frozen ResNet, the adaptive "
                 "ResNet, or none):", "", _ended_markdown(study, spread), ""]
        if (spread["draws_from_identity"] > 0).any():
            text += ["Where identity finished: the decrease from identity's ‖e_rms‖ to the "
                     "adaptive ResNet's, **measured from the identity feedback, not from the "
                     "comparator**, split into the initial weights and learning (median and "
                     f"{BAND[0]}–{BAND[1]} % over those plant draws):", "",
                     _from_identity_markdown(study, spread), ""]
    for metric in METRICS:
        for statistic in STATISTICS:
            rows = spread[(spread["metric"] == metric) & (spread["statistic"] == statistic)]
            title = f"{METRIC_NAMES[metric]}, {RUNS[statistic].removeprefix('the ')}s"
            text += [f"### {title}", "", _spread_markdown(study, rows, short), "",
                     f"#### {title}: where each step helps", "",
                     _helps_markdown(study, rows, short), ""]
    text += [f"### {stem}", "", caption, "", f"![{stem}]({stem}.png)", ""]
    return text


def _draws_markdown(study: Study, table: pd.DataFrame, who: Roles) -> str:
    """Every plant draw's split of ‖e_rms‖: two tables, the runs' values and the split."""
    names = labels(study)
    short = _short(who, names)
    keys = _keys(study) + ["plant", "run"]
    width = len(keys)
    values, split = [], []
    for rec in table[table["metric"] == "e_rms"].to_dict("records"):
        at = _point(study, rec) + [
            "—" if pd.isna(rec["plant_seed"]) else str(rec["plant_seed"]), rec["statistic"]]
        values.append(at + [short.get(names.get(rec["comparator"], ""), rec["comparator"]),
                            *[num(rec[f"value_{r}"]) for r in ROLES]])
        shares = ["—" if rec["reason"] else percent(rec[f"share_{s}"]) for s in STEPS]
        split.append(at + [
            f"{rec['total_pct']:.1f} %" if math.isfinite(rec["total_pct"]) else "—", *shares,
            _reasons(rec["reason"], short) if rec["reason"] else "—",
            rec["ended_by"] or "—",
            _from_identity_cell(rec)])
    return "\n".join([
        "The decrease from the comparator and each step's share of it (ended by: the step "
        "that first ends the comparator's divergence):", "",
        md_table(keys + ["decrease", *[SHORT_STEPS[s] for s in STEPS], "not split",
                         "ended by", "from identity"], split,
                 [True] * (width - 1) + [False] + [True] * 4 + [False, False, True]), "",
        "‖e_rms‖ of each run compared (comparator: FC, or none where FC's run diverged):", "",
        md_table(keys + ["comparator", "comparator ‖e_rms‖", "identity", "frozen", "ResNet"],
                 values, [True] * (width - 1) + [False, False] + [True] * 4)])


def _from_identity_cell(rec: Mapping[str, Any]) -> str:
    """``20.6 %, 95.6 %``: the decrease from identity and learning's share of it."""
    if not math.isfinite(rec["from_identity_pct"]):
        return "—"
    share = rec["from_identity_share_learning"]
    return f"{rec['from_identity_pct']:.1f} %, " + (
        fine_percent(share) if math.isfinite(share) else "—")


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
    reference = study_reference(study)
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
            "decomposition.csv. Architectures: FC the fully-connected DNN, none the robust "
            "controller alone, identity Φ(x) = x, frozen the ResNet with γ = 0.", "",
            _draws_markdown(study, table, who), ""]
    (folder / "decomposition.md").write_text("\n".join(page), encoding="utf-8")
    files = [folder / "decomposition.md", write_csv(table, folder / "decomposition.csv"),
             write_csv(spread, folder / "decomposition_spread.csv"), *figure[2]]
    return Decomposition(table, spread, sentences, section, files)
