"""The figures of a sensitivity report: curves against a swept setting.

:func:`sweep_figure` draws one panel per quantity against the swept values
(:class:`SweepPanel`, each of :class:`SweepLine` curves, spreads as bands or whiskers), in the
size and style of every report figure (:mod:`~.figures`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from resnet_mc.pipeline.report.figures import RC, Style, new_figure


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


@dataclass(frozen=True)
class SweepPanel:
    """One panel of :func:`sweep_figure`: its curves, horizontal reference lines
    ((value, label, style); a label starting with ``_`` stays out of the legend), optionally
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
    ``mark`` draws a vertical line at one value (the paper's setting), labelled in the
    legend. The legend holds each label once.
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
                ax.axhline(value, color=style.color, linestyle=style.linestyle, linewidth=1.0,
                           label=label)
            if mark is not None:
                ax.axvline(mark[0], color="#555555", linestyle=(0, (1, 2)), linewidth=1.0,
                           label=mark[1])
            if panel.ylim is not None:
                ax.set_ylim(*panel.ylim)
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
            bottom.set_xticks(xs, names)
            bottom.minorticks_off()
            if ticklabels is not None:  # categories: room for the first and last label
                bottom.set_xlim(xs.min() - 0.5, xs.max() + 0.5)
        bottom.set_xlabel(xlabel)
        handles, labels = [], []
        for ax in axes[:, 0]:
            for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
                if lab not in labels:
                    handles.append(h)
                    labels.append(lab)
        if mark is not None:  # the mark last, after the curves
            i = labels.index(mark[1])
            handles.append(handles.pop(i))
            labels.append(labels.pop(i))
        fig.legend(handles, labels, loc="outside lower center", ncols=1 if len(labels) < 5
                   else 2, frameon=False, fontsize=8)
        fig.suptitle(title, fontsize=11)
    return fig
