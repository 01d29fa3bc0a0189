"""The report in the terminal: :func:`rich_table1`, Table I as a rich table (across plant
draws for a study over many, the ResNet vs the fully-connected DNN per grid point for a
sweep); the files hold everything, this shows the gist.
"""

from __future__ import annotations

import math

from rich import box
from rich.table import Table

from resnet_mc.pipeline.report.metrics import METRIC_NAMES, PAPER_METRICS, TABLE_METRICS
from resnet_mc.pipeline.report.outcome import Report
from resnet_mc.pipeline.report.page.cells import fmt
from resnet_mc.pipeline.report.sweep.grid import BAND, show, symbol
from resnet_mc.pipeline.report.table1.tables import has_paper


def rich_table1(report: Report) -> Table:
    """Table I for the terminal (the across-plants table for a study over many plants)."""
    study = report.study
    if report.sensitivity is not None:
        return _rich_sensitivity(report)
    if report.robustness is not None:
        archs, _ = report.robustness
        table = Table(title=f"{study.name}: over {len(study.plant.plant_seeds())} plant draws "
                            "(per-plant Table I in table1.md)")
        for column in ("architecture", "plants", "all diverged", "beat none", "median best J",
                       "median best ‖e_rms‖", "diverged runs"):
            table.add_column(column, justify="left" if column == "architecture" else "right")
        for rec in archs.to_dict("records"):
            table.add_row(rec["label"], str(rec["plants"]), str(rec["plants_all_diverged"]),
                          "—" if not math.isfinite(rec["plants_beating_none"])
                          else str(int(rec["plants_beating_none"])),
                          fmt(rec["best_cost_median"]), fmt(rec["best_e_rms_median"]),
                          f"{100 * rec['diverged_share']:.1f} %")
        return table
    paper = has_paper(report.rows)
    captions = ["tail ‖e‖: max ‖e(t)‖ over t ≥ T/2"]
    captions += [f"{r.architecture}*: {r.selection} (seed {r.seed}), {r.source}"
                 for r in report.rows if r.selection != "best J"]
    table = Table(title=f"Table I: {study.name}, best-J run per architecture"
                        + (" (dim: the paper's)" if paper else ""),
                  box=box.SIMPLE_HEAD, pad_edge=False, collapse_padding=True,
                  caption="; ".join(captions))
    short = {**METRIC_NAMES, "e_tail_max": "tail ‖e‖"}
    columns = ["architecture", "runs", "div.", "seed"] + [short[m] for m in TABLE_METRICS]
    for column in columns:
        table.add_column(column, justify="left" if column == "architecture" else "right",
                         no_wrap=True)
    for r in report.rows:
        name = r.architecture if r.selection == "best J" else f"{r.architecture}*"
        cells = [name, str(r.runs), str(r.diverged), "—" if r.seed is None else str(r.seed)]
        if r.seed is None:
            if r.every_run_diverged:
                cells += ["diverged", f"t={r.t_diverged_median:.3g}"]
            elif r.all_diverged:  # some stopped at a plant fault
                cells += ["unfinished", f"{r.plant_nonfinite + r.gain_singular} plant faults"]
            else:
                cells += ["no runs", ""]
            cells += [""] * (len(TABLE_METRICS) - 2)
        else:
            cells += [fmt(r.value(m)) for m in TABLE_METRICS]
        table.add_row(*cells)
        if r.paper:
            table.add_row("  paper", "", "", "", "", *[fmt(r.paper.get(m, math.nan))
                                                       for m in PAPER_METRICS], "",
                          style="dim")
    return table


def _rich_sensitivity(report: Report) -> Table:
    """The ResNet vs the fully-connected DNN per grid point, for the terminal."""
    study = report.study
    _, spread, divergence = report.sensitivity
    keys = list(study.grid_columns)
    dense = next((a.name for a in study.architectures if a.kind == "fully-connected"), None)
    n = len(study.plant.plant_seeds())
    rows = spread[(spread["versus"] == dense) & (spread["metric"] == "e_rms")
                  & (spread["statistic"] == "best")] if dense is not None else spread.iloc[:0]
    if not len(rows):
        table = Table(title=f"{study.name}: runs diverged per grid point (sensitivity.md)")
        for column in [*map(symbol, keys), "architecture", "diverged"]:
            table.add_column(column)
        for rec in divergence.to_dict("records"):
            table.add_row(*[show(rec[k]) for k in keys], rec["label"],
                          f"{100 * rec['diverged_share']:.1f} %")
        return table
    table = Table(title=f"{study.name}: ResNet vs fully-connected, best-J ‖e_rms‖, over {n} "
                        "plant draws per grid point (all in sensitivity.md)",
                  box=box.SIMPLE_HEAD)
    lo, hi = BAND
    for column in [*map(symbol, keys), "FC all diverged", "both finished",
                   "ResNet lower", "median decrease", f"p{lo}", f"p{hi}", "advantage"]:
        table.add_column(column, justify="right")
    for rec in rows.to_dict("records"):
        fc = divergence[(divergence["point"] == rec["point"])
                        & (divergence["architecture"] == dense)].iloc[0]
        table.add_row(*[show(rec[k]) for k in keys],
                      f"{fc['plants_all_diverged']}/{n}", str(rec["plants_compared"]),
                      str(rec["plants_resnet_lower"]),
                      *[fmt(rec[c], 1) + (" %" if math.isfinite(rec[c]) else "")
                        for c in ("median_pct", f"p{lo}_pct", f"p{hi}_pct")],
                      f"{rec['plants_advantage']}/{rec['plants']}")
    return table
