"""Which figures a Table I report draws, and from which runs.

The error and weight plots of the ResNet and the fully-connected DNN (the paper's), the
ResNet vs the shallow networks, the ResNet under e-modification with its ultimate bound
(another study's best weights re-run here, :mod:`~.weights_from`), the distributions over
seeds, for a study over many plant draws the decrease per plant draw, and the best-of-N
curve of every plant draw (:mod:`~.best_of_n`); each drawn by :mod:`~.figures`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from resnet_mc.pipeline import trace
from resnet_mc.pipeline.report import figure_files, figures, timeseries
from resnet_mc.pipeline.report.checks import FigureRun
from resnet_mc.pipeline.report.metrics import METRIC_NAMES
from resnet_mc.pipeline.report.reference import Reference, paper_runs
from resnet_mc.pipeline.report.selection import BestRun, labels, plant_keys, resnet_of
from resnet_mc.pipeline.report.statistics import comparison_pair
from resnet_mc.pipeline.report.table1.best_of_n import best_of_n_caption, best_of_n_figure
from resnet_mc.pipeline.report.table1.weights_from import Rerun
from resnet_mc.pipeline.study import Study


def table1_figures(study: Study, rows: Sequence[BestRun], frame: pd.DataFrame,
                   traces: Mapping[str, FigureRun], emod: Rerun | None,
                   reference: Reference, improvement: pd.DataFrame, curve: pd.DataFrame,
                   plant: int | None, folder: Path) -> list[tuple[str, str, list[Path]]]:
    """Draw every figure that applies; returns (stem, caption, paths) per figure."""
    made: list[tuple[str, str, list[Path]]] = []
    names = labels(study)
    styles = figures.styles(study)
    where = "" if len(study.plant.plant_seeds()) == 1 else f", plant seed {plant}"
    best = {r.architecture: r for r in rows if r.plant_seed == plant and r.selection == "best J"}

    t_final = study.simulation.t_final

    def series(name: str) -> timeseries.Series:
        run = traces[name]
        if run.diverged_at is None:
            return timeseries.Series(f"{names[name]} (seed {run.seed})", styles[name], run.trace)
        return timeseries.Series(f"{names[name]} (seed {run.seed}, the longest-lasting of "
                                 f"its {best[name].runs} runs, all diverged)", styles[name],
                                 run.trace, diverged_at=run.diverged_at)

    def add(stem: str, caption: str, fig) -> None:
        made.append((stem, caption, figure_files.save(fig, folder, stem)))

    how = ("best-J runs; an architecture whose every run diverged is shown by its "
           "longest-lasting run, up to its divergence")

    def log(names_: Sequence[str]) -> str:
        """What the errors figure does where a run diverged (timeseries.errors_figure)."""
        if all(traces[n].diverged_at is None for n in names_):
            return ""
        return ("; on a logarithmic y-axis over the whole horizon (left) and up to the "
                "divergence (right), where a cross marks it")

    def zoom(names_: Sequence[str]) -> str:
        if all(traces[n].diverged_at is None for n in names_):
            return ""
        return "; a diverged run's panel spans the time up to just after its divergence"

    pair = comparison_pair(study)
    if pair is not None and all(n in traces for n in pair):
        add("fig1-errors",
            f"‖e(t)‖ and ‖f̃(t)‖ of the ResNet and the fully-connected DNN, {how}{log(pair)} "
            "(the paper's error plots).",
            timeseries.errors_figure([series(n) for n in pair],
                                     f"Tracking and approximation errors{where}", t_final=t_final))
        shown = traces[pair[0]].trace
        add("fig2-weights",
            "Ten weight estimates of each network over time, spread evenly over its weights "
            f"(flat indices {', '.join(map(str, shown.weight_indices))} of "
            f"{trace.layout_of(study, study.architecture(pair[0])).n_weights}); {how}{zoom(pair)} "
            "(the paper's weight plot).",
            timeseries.weights_figure([series(n) for n in pair], f"Weight estimates{where}",
                                      t_final=t_final))
    resnet = resnet_of(study)
    shallow = [a.name for a in study.architectures if a.kind == "shallow"]
    drawn = [n for n in ([resnet.name] if resnet else []) + shallow if n in traces]
    if resnet is not None and shallow and len(drawn) > 1:
        add("fig3-shallow",
            f"‖e(t)‖ and ‖f̃(t)‖ of the ResNet and the shallow networks, {how}{log(drawn)}.",
            timeseries.errors_figure([series(n) for n in drawn],
                                     f"ResNet vs shallow networks{where}", t_final=t_final))
    if resnet is not None and (emod is not None
                               or resnet.controller.adaptation != "gradient"):
        bound_series, bounds = [], []
        t_half = study.simulation.t_final / 2
        if emod is not None:
            row, tr, other, seed = emod.row, emod.trace, emod.study, emod.seed
            bound_series.append(timeseries.Series(
                f"{names[resnet.name]}, {other}'s best weights (seed {seed})",
                styles[resnet.name], tr))
            if row.seed is not None:
                bounds.append((row.e_tail_max, t_half,
                               f"max ‖e‖ for t ≥ T/2: {row.e_tail_max:.3f}",
                               figures.Style(styles[resnet.name].color, ":")))
        own = best[resnet.name]
        if resnet.name in traces and own.seed is not None:
            bound_series.append(timeseries.Series(
                f"{names[resnet.name]}, best J of {study.name} (seed {own.seed})",
                figures.SECOND_RUN, traces[resnet.name].trace))
            if emod is None or emod.row.seed != own.seed:
                bounds.append((own.e_tail_max, t_half,
                               f"max ‖e‖ for t ≥ T/2: {own.e_tail_max:.3f}",
                               figures.Style(figures.SECOND_RUN.color, ":")))
        if reference.ultimate_bound is not None:
            bounds.append((reference.ultimate_bound, 0.0,
                           f"paper's ultimate bound {reference.ultimate_bound:g}",
                           figures.Style(figures.PAPER.color, "--")))
        law = resnet.controller.adaptation
        if bound_series:
            add("fig4-emod",
                f"‖e(t)‖ and ‖f̃(t)‖ of the ResNet under {law} (σ_s = "
                f"{resnet.controller.sigma_s:g}, σ_θ = {resnet.controller.sigma_theta:g}, σ_e = "
                f"{resnet.controller.sigma_e:g}), with the ultimate bound marked"
                + (f": the initial weights of {emod.study}'s best ResNet run re-run under these "
                   "settings (as the paper does) and this study's own best-J run."
                   if emod is not None else "."),
                timeseries.errors_figure(bound_series, f"ResNet with {law}{where}", bounds=bounds,
                                      t_final=t_final))
    groups = []
    plants = plant_keys(frame)
    key = -1 if plant is None else plant
    for arch in study.architectures:
        runs = frame[(frame["architecture"] == arch.name) & (plants == key)]
        if not len(runs):
            continue
        ok = runs["status"] == "ok"
        r = best[arch.name]
        groups.append(figures.Distribution(
            names[arch.name], styles[arch.name],
            np.where(ok, runs["cost"].to_numpy(dtype=float), np.inf),
            np.where(ok, runs["e_rms"].to_numpy(dtype=float), np.inf),
            r.cost if r.seed is not None else math.nan,
            r.e_rms if r.seed is not None else math.nan))
    add("fig5-distributions",
        "Empirical CDF of J and of ‖e_rms‖ over all runs of each architecture (a diverged "
        "run counts as +inf, so a curve ends at the share of runs that finished); ★ the "
        "best-J run, on each panel at its own value and rank (on the ‖e_rms‖ panel it need "
        "not be the lowest ‖e_rms‖); dotted line the median.",
        figures.distribution_figure(groups, f"Distribution over seeds{where}"))
    if len(study.plant.plant_seeds()) > 1 and len(improvement):
        seeds = study.plant.plant_seeds()
        panels = []
        for metric in ("e_rms", "f_tilde_rms"):
            groups = []
            for other, sel in improvement[improvement["metric"] == metric].groupby(
                    "versus", sort=False):
                per = {k: sel[sel["statistic"] == k].set_index("plant_seed")["improvement_pct"]
                       for k in ("best", "median")}
                groups.append(figures.PerPlant(
                    names[other], styles[other],
                    [per["best"].get(p, math.nan) for p in seeds],
                    [per["median"].get(p, math.nan) for p in seeds]))
            panels.append((f"{METRIC_NAMES[metric]} decrease, %", groups,
                           reference.improvement.get(metric)))
        add("fig6-robustness",
            "Decrease of ‖e_rms‖ and ‖f̃_rms‖ from each other network to the ResNet on each "
            "plant draw, at the best-J runs (filled) and at the median runs (open); a cross: "
            "no comparison on that plant (one of the two diverged in every run).",
            figures.robustness_figure(seeds, panels, "Decrease from each network to the "
                                                     "ResNet, per plant draw"))
    count = len(study.plant.plant_seeds())
    add("fig7-best-of-n", best_of_n_caption(study, paper_runs(), curve),
        best_of_n_figure(study, curve, paper_runs(), "Best of N runs" + (
            f", on each of {count} plant draws" if count > 1 else "")))
    return made
