"""The figures of a sensitivity report: the ResNet's decrease and the divergence against
each swept setting.

:func:`sensitivity_figures` draws, for each swept key (and combination of the other keys'
values), the decrease of the norms from each network to the ResNet and the share of runs
and plant draws diverged; :func:`sweep_figure` draws one panel per quantity against the
swept values (:class:`SweepPanel` of :class:`SweepLine` curves, spreads as bands or
whiskers), in the size and style of every report figure (:mod:`~.figures`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from resnet_mc.pipeline.report import figure_files, figures
from resnet_mc.pipeline.report.figures import RC, Style, new_figure
from resnet_mc.pipeline.report.metrics import METRIC_NAMES
from resnet_mc.pipeline.report.reference import Reference
from resnet_mc.pipeline.report.selection import labels
from resnet_mc.pipeline.report.statistics import versus
from resnet_mc.pipeline.report.sweep.grid import BAND, METRICS, show, symbol
from resnet_mc.pipeline.study import Study


@dataclass(frozen=True)
class SweepLine:
    """One curve against a swept setting: a value per swept value (NaN: a gap), and
    optionally its spread, ``low`` to ``high`` (e.g. the 10th to 90th percentile over plant
    draws), drawn as a shaded band or, with ``whiskers``, as error bars (the curves of a
    panel with whiskers are set slightly apart, so that equal values stay visible)."""

    label: str
    style: Style
    y: Sequence[float]
    low: Sequence[float] | None = None
    high: Sequence[float] | None = None
    open_markers: bool = False
    linestyle: str | tuple | None = None
    whiskers: bool = False
    #: Lines of one group (e.g. an architecture's kind) share a key entry where the key
    #: would have more than :data:`~.figures.MAX_KEY` (:func:`~.figures.key`).
    group: str = ""


@dataclass(frozen=True)
class SweepPanel:
    """One panel of :func:`sweep_figure`: its curves, horizontal reference lines
    ((value, label, style), labelled in place over the line's right end; a label starting
    with ``_`` is not written), optionally
    fixed y-limits and a title (over the panel, left: what it shows, so that the y label
    can stay short)."""

    ylabel: str
    lines: Sequence[SweepLine]
    hlines: Sequence[tuple[float, str, Style]] = ()
    ylim: tuple[float, float] | None = None
    title: str = ""


def sweep_figure(x: Sequence[float], xlabel: str, panels: Sequence[SweepPanel], title: str,
                 *, mark: tuple[float, str] | None = None,
                 ticklabels: Sequence[str] | None = None,
                 ticknotes: Sequence[str] | None = None) -> Figure:
    """Curves against a swept setting, one panel per quantity, spreads as bands or whiskers.

    The x-axis is logarithmic when the values are positive and span a factor of 10 or
    more (and no ``ticklabels`` are given: a setting that is not a number is drawn at
    positions 0, 1, ... with its values as tick labels); its ticks are the swept values,
    with ``ticknotes`` (e.g. how many plant draws each value compares) under them.
    ``mark`` draws a vertical line at one value (the paper's setting), named under its tick
    ("(the paper's)"; in place at the top when it is not a tick): the key is for the curves, each
    label once, grouped (:attr:`SweepLine.group`) where there would be more than
    :data:`~.figures.MAX_KEY`.
    """
    with plt.rc_context(RC):
        fig, axes = new_figure(len(panels), 1, sharex=True)
        xs = np.asarray(x, dtype=float)
        log = bool(ticklabels is None and len(xs) and xs.min() > 0
                   and xs.max() / xs.min() >= 10)
        span = float(xs.max() - xs.min()) if len(xs) > 1 else 1.0
        for ax, panel in zip(axes[:, 0], panels, strict=True):
            apart = [line for line in panel.lines if line.whiskers]
            for line in panel.lines:
                y = np.asarray(line.y, dtype=float)
                at = xs
                if line.whiskers:
                    k = apart.index(line) - (len(apart) - 1) / 2
                    at = xs * math.exp(0.025 * k) if log else xs + 0.012 * span * k
                kw = {"color": line.style.color, "marker": line.style.marker, "markersize": 5,
                      "markerfacecolor": "none" if line.open_markers else line.style.color,
                      "linestyle": line.linestyle or line.style.linestyle,
                      "label": line.label}
                if line.low is not None and line.high is not None:
                    low = np.asarray(line.low, dtype=float)
                    high = np.asarray(line.high, dtype=float)
                    if line.whiskers:
                        ax.errorbar(at, y, yerr=np.vstack([y - low, high - y]), capsize=2.5,
                                    elinewidth=0.9, **kw)
                        continue
                    ax.fill_between(at, low, high, color=line.style.color,
                                    alpha=0.10 if line.open_markers else 0.18, linewidth=0)
                ax.plot(at, y, **kw)
            for value, label, style in panel.hlines:
                ax.axhline(value, color=style.color, linestyle=style.linestyle, linewidth=1.0)
                if not label.startswith("_"):
                    ax.annotate(label, (1, value), xycoords=("axes fraction", "data"),
                                xytext=(-3, 1.5), textcoords="offset points", ha="right",
                                va="bottom", fontsize=7.5, color=style.color)
            if mark is not None:
                ax.axvline(mark[0], color=figures.PAPER.color, linestyle=(0, (1, 2)),
                           linewidth=1.0)
                if ax is axes[0, 0] and not np.isin(mark[0], xs):
                    ax.annotate(mark[1], (mark[0], 1), xycoords=("data", "axes fraction"),
                                xytext=(3, -3), textcoords="offset points", ha="left",
                                va="top", fontsize=7.5, color=figures.PAPER.color)
            if panel.ylim is not None:
                ax.set_ylim(*panel.ylim)
            elif any(not label.startswith("_") for _, label, _ in panel.hlines):
                low, high = ax.get_ylim()  # room above the top reference line for its label
                top = max(v for v, label, _ in panel.hlines if not label.startswith("_"))
                ax.set_ylim(low, max(high, top + 0.13 * (max(high, top) - low)))
            ax.set_ylabel(panel.ylabel)
            if panel.title:
                ax.set_title(panel.title, loc="left", fontsize=9.5)
        bottom = axes[-1, 0]
        if log:
            bottom.set_xscale("log")
        if len(xs):
            names = (list(ticklabels) if ticklabels is not None
                     else [f"{v:g}" for v in xs])
            if ticknotes is not None:
                names = [f"{name}\n{note}" for name, note in zip(names, ticknotes, strict=True)]
            if mark is not None and np.isin(mark[0], xs):  # the mark named under its value
                i = int(np.flatnonzero(xs == mark[0])[0])
                names[i] += "\n(the paper's)"
            bottom.set_xticks(xs, names)
            bottom.minorticks_off()
            if ticklabels is not None:  # categories: room for the first and last label
                bottom.set_xlim(xs.min() - 0.5, xs.max() + 0.5)
        bottom.set_xlabel(xlabel)
        entries, texts = [], set()
        for ax, panel in zip(axes[:, 0], panels, strict=True):
            groups = {line.label: line.group for line in panel.lines}
            for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
                if lab not in texts:
                    texts.add(lab)
                    entries.append((h, lab, groups.get(lab, "")))
        figures.key(fig, entries, loc="outside lower center",
                    ncols=1 if len(entries) < 5 else 2, frameon=False, fontsize=8)
        fig.suptitle(title, fontsize=11)
    return fig


def _sweep_slices(study: Study) -> list[tuple[str, list, list, str]]:
    """Per swept key and combination of the other swept keys' values: (key, its values in
    increasing order, the grid points at them, the combination's label ('' if none))."""
    slices = []
    points = study.grid_points()
    for key in study.grid_columns:
        others = [k for k in study.grid_columns if k != key]
        combos = list(dict.fromkeys(tuple((k, p.as_dict()[k]) for k in others)
                                    for p in points))
        for combo in combos:
            at = [p for p in points if all(p.as_dict()[k] == v for k, v in combo)]
            at.sort(key=lambda p: _sort_key(p.as_dict()[key]))
            label = ", ".join(f"{symbol(k)} = {show(v)}" for k, v in combo)
            slices.append((key, [p.as_dict()[key] for p in at], at, label))
    return slices


def _sort_key(value) -> tuple:
    return (0, float(value), "") if isinstance(value, int | float) else (1, 0.0, str(value))


def _stem(kind: str, key: str, label: str) -> str:
    suffix = "".join(c if c.isalnum() or c in "._=" else "-" for c in
                     label.replace(" = ", "=").replace(", ", "-"))
    for greek, latin in (("σ", "sigma"), ("γ", "gamma"), ("θ", "theta")):
        suffix = suffix.replace(greek, latin)
    return f"sensitivity-{kind}-{key}" + (f"-{suffix}" if suffix else "")


def sensitivity_figures(study: Study, spread: pd.DataFrame, divergence: pd.DataFrame,
                        reference: Reference, folder: Path
                        ) -> list[tuple[str, str, list[Path]]]:
    """The improvement and the divergence against each swept setting."""
    made: list[tuple[str, str, list[Path]]] = []
    names = labels(study)
    styles = figures.styles(study)
    pair = versus(study)
    n_plants = len(study.plant.plant_seeds())
    low, high = (f"p{b}_pct" for b in BAND)
    band = f"{BAND[0]}–{BAND[1]} %"
    for key, values, points, label in _sweep_slices(study):
        numeric = all(isinstance(v, int | float) for v in values)
        x = [float(v) for v in values] if numeric else list(range(len(values)))
        ticks = None if numeric else [str(v) for v in values]
        sym = symbol(key)
        at = f" at {label}" if label else ""
        paper = reference.settings.get(key)
        mark = ((paper, f"the paper's {sym} = {paper:g}")
                if numeric and paper is not None and min(x) <= paper <= max(x) else None)
        index = [p.index for p in points]

        def series(frame: pd.DataFrame, column: str, idx: list[int] = index) -> list[float]:
            by = frame.set_index("point")[column]
            return [float(by.get(i, math.nan)) for i in idx]

        def decrease(frame: pd.DataFrame, column: str) -> list[float]:
            """A decrease over plant draws, where both finished on at least half of them
            (a median of fewer would stand for the plant draws that were not compared)."""
            enough = [2 * c >= n_plants for c in series(frame, "plants_compared")]
            return [v if ok else math.nan
                    for v, ok in zip(series(frame, column), enough, strict=True)]

        if pair is not None:
            resnet, others = pair
            dense = next((o for o in others
                          if study.architecture(o).kind == "fully-connected"), None)
            panels = []
            notes = None
            for metric in METRICS:
                lines = []
                for other in others:
                    sel = spread[(spread["versus"] == other) & (spread["metric"] == metric)]
                    best = sel[sel["statistic"] == "best"]
                    median = sel[sel["statistic"] == "median"]
                    if other == dense:
                        lines.append(SweepLine(
                            f"vs {names[other]}, best-J (median, {band})", styles[other],
                            decrease(best, "median_pct"), decrease(best, low),
                            decrease(best, high), linestyle="-", group=other))
                        lines.append(SweepLine(
                            f"vs {names[other]}, median runs (median, {band})",
                            styles[other], decrease(median, "median_pct"),
                            decrease(median, low), decrease(median, high), open_markers=True,
                            linestyle=(0, (1, 1.5)), group=other))
                        notes = [f"{int(c)}/{n_plants}"
                                 for c in series(best, "plants_compared")]
                    else:
                        lines.append(SweepLine(
                            f"vs {names[other]}, best-J (median)", styles[other],
                            decrease(best, "median_pct"),
                            group=study.architecture(other).kind))
                hlines = [(0.0, "_zero", Style("#000000", "-"))]
                claim = reference.improvement.get(metric)
                if claim is not None and dense is not None:
                    hlines.append((claim, f"the paper's decrease, {claim:g} % (one plant draw)",
                                   figures.PAPER))
                panels.append(SweepPanel(
                    "decrease, %", lines, hlines,
                    title=f"{METRIC_NAMES[metric]}: the ResNet's decrease"))
            stem = _stem("improvement", key, label)
            made.append((stem,
                         f"Decrease of ‖e_rms‖ and ‖f̃_rms‖ from each network to the ResNet "
                         f"against {sym}{at}: for each grid point the median over the plant "
                         f"draws where both runs compared finished, and (fully-connected) the "
                         f"{band} band over them, drawn where those are at least half the "
                         "plant draws (sensitivity.md has every one); filled markers: the "
                         "best-J runs, open: the "
                         "median runs; dashed: the paper's decrease (its one plant draw). "
                         "Under each value: the plant draws where both the ResNet and the "
                         "fully-connected DNN finished a run, of all (on the others one of "
                         "them diverged in every run; see the divergence figure).",
                         figure_files.save(sweep_figure(
                             x, sym if notes is None else f"{sym} (under it: plant draws "
                                                          "compared)", panels,
                             f"ResNet's decrease of the norms vs {sym}{at}", mark=mark,
                             ticklabels=ticks, ticknotes=notes), folder, stem)))
        runs_lines, plant_lines = [], []
        for arch in study.architectures:
            sel = divergence[divergence["architecture"] == arch.name]
            pct = [100 * v for v in series(sel, "diverged_share")]
            runs_lines.append(SweepLine(
                names[arch.name], styles[arch.name], pct,
                [100 * v for v in series(sel, "plant_share_p" + str(BAND[0]))],
                [100 * v for v in series(sel, "plant_share_p" + str(BAND[1]))],
                whiskers=True, group=arch.kind))
            plant_lines.append(SweepLine(
                names[arch.name], styles[arch.name],
                [100 * v for v in series(sel, "share_plants_all_diverged")], group=arch.kind))
        stem = _stem("diverged", key, label)
        made.append((stem,
                     f"Divergence against {sym}{at}: above, the share of each architecture's "
                     f"runs that diverged (all plant draws together; whiskers: {band} of the "
                     "share on each plant draw, the curves set slightly apart); below, the "
                     "share of plant draws on which every run diverged.",
                     figure_files.save(sweep_figure(
                         x, sym, [SweepPanel("runs, %", runs_lines, ylim=(-3, 103),
                                                     title="runs diverged"),
                                  SweepPanel("plant draws, %", plant_lines,
                                                     ylim=(-3, 103),
                                                     title="plant draws on which every run "
                                                           "diverged")],
                         f"Divergence vs {sym}{at}", mark=mark, ticklabels=ticks),
                         folder, stem)))
    return made
