"""The report's figures (matplotlib, Agg backend): time series of re-simulated runs and
distributions over seeds and plants, sized and styled to be read in print.

Every figure has the same size (:data:`FIGSIZE` at :data:`DPI`, so a PNG is exactly
:func:`pixel_size`) and is saved as PNG (a palette, so that a committed figure stays
small), PDF and SVG by :func:`~.figure_files.save`, each the same bytes when made again.
Lines differ in colour (Okabe-Ito, safe for colour-blind readers) *and* in dash pattern,
so a grey-scale print still tells them apart; three colours are kept for meanings and used
by no architecture: :data:`PAPER` (what the paper says: its values,
settings and N, in black), :data:`PAPER_BAND` (its settings as a pale band) and
:data:`DIVERGED` (grey, hatched: diverged). Every family of curves has a key entry, and a
key holds at most :data:`MAX_KEY` entries (:func:`key` groups the rest). The functions
take plain data (traces, arrays) and return a figure; which runs to draw is decided by
:mod:`~.table1.figures`, and the curves against a swept setting are in
:mod:`~.sweep.figures`.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Sequence
from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.legend import Legend  # noqa: E402
from matplotlib.legend_handler import HandlerTuple  # noqa: E402

from resnet_mc.pipeline.study import Study  # noqa: E402

#: Size of every figure, inches (width, height), and its PNG resolution.
FIGSIZE = (6.4, 4.4)
DPI = 200

#: At most this many points per line; longer series are thinned evenly (e and f~ are
#: continuous, so nothing a reader could see is lost).
MAX_POINTS = 4000

#: The matplotlib settings of every figure (fonts, grid, resolution, embedded fonts).
RC = {
    "font.size": 10.5,
    "axes.titlesize": 11,
    "axes.labelsize": 10.5,
    "legend.fontsize": 9,
    "xtick.labelsize": 9.5,
    "ytick.labelsize": 9.5,
    "lines.linewidth": 1.5,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.6,
    "savefig.dpi": DPI,
    "pdf.fonttype": 42,
    "svg.fonttype": "none",
    # the ids of an SVG's clip paths and glyphs are hashes salted with this, else random
    "svg.hashsalt": "resnet-mc",
}


@dataclass(frozen=True)
class Style:
    """How one run or architecture is drawn."""

    color: str
    linestyle: str | tuple = "-"
    marker: str = "o"


_BLUE, _VERMILLION, _GREEN, _PURPLE, _ORANGE, _SKY, _YELLOW = (
    "#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#B8A000")
#: What the paper says (its values, settings, N, bounds): black lines, labelled in place.
PAPER = Style("#000000", (0, (5, 2)), "")
#: The paper's settings as a band behind a figure's bars or points (a pale amber, not grey).
PAPER_BAND = "#F7E6A8"
#: Diverged: a grey used by nothing else, with a hatch (cells, bars and words about it).
DIVERGED = "#9A9A9A"
DIVERGED_HATCH = "xxx"

_KIND_STYLES = {
    "resnet": [Style(_BLUE, "-", "o"), Style(_SKY, (0, (5, 1.5)), "D")],
    "fully-connected": [Style(_VERMILLION, "--", "s"), Style(_ORANGE, (0, (1, 1)), "v")],
    "shallow": [Style(_GREEN, "-.", "^"), Style(_PURPLE, (0, (1, 1.2)), "v"),
                Style(_YELLOW, (0, (3, 1, 1, 1, 1, 1)), "P")],
    "identity": [Style("#8C510A", (0, (4, 1, 1, 1)), "*")],  # brown: black is the paper's
    "none": [Style("#555555", (0, (2, 2)), "x")],
}


def style_for(kind: str, rank: int = 0) -> Style:
    """The style of the ``rank``-th architecture of ``kind`` in a study (0 for the first)."""
    styles = _KIND_STYLES.get(kind, _KIND_STYLES["shallow"])
    return styles[rank % len(styles)]


def styles(study: Study) -> dict[str, Style]:
    """Each architecture's style: by kind, in study order within a kind."""
    ranks: dict[str, int] = {}
    styles = {}
    for arch in study.architectures:
        styles[arch.name] = style_for(arch.kind, ranks.get(arch.kind, 0))
        ranks[arch.kind] = ranks.get(arch.kind, 0) + 1
    return styles



#: At most this many entries in a figure's key: :func:`key` groups the rest.
MAX_KEY = 6


def key(target, entries: Sequence[tuple[object, str, str]], **kwargs) -> Legend:
    """A key (``target.legend``: a figure's or an axes') of (handle, label, group) entries.

    While there are more than :data:`MAX_KEY`, the entries of the first group with several
    (a non-empty ``group``, e.g. an architecture's kind) become one, their handles side by
    side and their labels joined by " / " in the same order. Extra ``kwargs`` go to
    ``legend``.
    """
    rows = [([h], [lab], g) for h, lab, g in entries]
    while len(rows) > MAX_KEY:
        groups = [g for _, _, g in rows if g]
        merge = next((g for g in dict.fromkeys(groups) if groups.count(g) > 1), None)
        if merge is None:
            break
        members = [r for r in rows if r[2] == merge]
        first = rows.index(members[0])
        rows = [r for r in rows if r[2] != merge]
        rows.insert(first, ([h for m in members for h in m[0]],
                            [lab for m in members for lab in m[1]], merge))
    handles = [h[0] if len(h) == 1 else tuple(h) for h, _, _ in rows]
    labels = [" / ".join(lab) for _, lab, _ in rows]
    kwargs.setdefault("handler_map", {tuple: HandlerTuple(ndivide=None, pad=0.3)})
    return target.legend(handles, labels, **kwargs)


#: The style of a second run of the same architecture (e.g. the e-mod study's own best run).
SECOND_RUN = Style(_ORANGE, (0, (5, 2)), "D")


def pixel_size() -> tuple[int, int]:
    """(width, height) in pixels of every PNG."""
    return round(FIGSIZE[0] * DPI), round(FIGSIZE[1] * DPI)


def new_figure(rows: int = 1, cols: int = 1, **kwargs) -> tuple[Figure, np.ndarray]:
    """A figure of the common size with a ``rows`` x ``cols`` grid of axes (a 2-D array)."""
    with plt.rc_context(RC):
        fig = Figure(figsize=FIGSIZE, dpi=DPI, layout="constrained")
        axes = fig.subplots(rows, cols, squeeze=False, **kwargs)
    return fig, axes


def thin(*arrays: np.ndarray) -> list[np.ndarray]:
    """The arrays (one series' columns) thinned evenly to at most :data:`MAX_POINTS`."""
    step = max(1, math.ceil(len(arrays[0]) / MAX_POINTS)) if len(arrays[0]) else 1
    return [a[::step] for a in arrays]


_thin = thin

#: Names this module had before the time-series figures (:mod:`~.timeseries`) and the
#: figures' files (:mod:`~.figure_files`) got modules of their own.
_MOVED = {"Series": "timeseries", "errors_figure": "timeseries", "weights_figure": "timeseries",
          **dict.fromkeys(("save", "write_png", "FORMATS", "PALETTE_COLOURS", "SVG_LIMIT",
                           "RASTER_POINTS"), "figure_files")}


def __getattr__(name: str):
    if name in _MOVED:
        return getattr(importlib.import_module(f"resnet_mc.pipeline.report.{_MOVED[name]}"),
                       name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@dataclass(frozen=True)
class Distribution:
    """One architecture's values over its runs (+inf for a diverged run)."""

    label: str
    style: Style
    cost: np.ndarray
    e_rms: np.ndarray
    best_cost: float
    best_e_rms: float


def _ecdf(ax, values: np.ndarray, style: Style, label: str) -> None:
    values = np.sort(values)
    n = len(values)
    finite = values[np.isfinite(values)]
    if n == 0 or len(finite) == 0:
        ax.plot([], [], color=style.color, linestyle=style.linestyle, label=label)
        return
    y = np.arange(1, len(finite) + 1) / n
    x, y = _thin(finite, y)
    ax.step(np.r_[x[0], x], np.r_[0.0, y], where="post", color=style.color,
            linestyle=style.linestyle, label=label)


def distribution_figure(groups: Sequence[Distribution], title: str) -> Figure:
    """Empirical CDFs of J and ‖e_rms‖ over all runs per architecture, best-J run marked.

    A diverged run counts as +inf, so an architecture's curve stops at the share of its
    runs that finished; one that diverged in every run has no curve (its legend says so).
    The best-J run is marked on each panel at its own value and its rank there (the share
    of runs with a value ≤ its value), so on the ‖e_rms‖ panel it sits on the curve where
    that run is, which is not the lowest ‖e_rms‖ in general.
    """
    with plt.rc_context(RC):
        fig, axes = new_figure(1, 2, sharey=True)
        for ax, metric, xlabel in ((axes[0, 0], "cost", "$J$"),
                                   (axes[0, 1], "e_rms", r"$\|e_{\mathrm{rms}}\|$")):
            for g in groups:
                values = getattr(g, metric)
                diverged = int(np.count_nonzero(~np.isfinite(values)))
                label = g.label if not diverged else (
                    f"{g.label} (all {len(values)} diverged)" if diverged == len(values)
                    else f"{g.label} ({diverged} diverged)")
                _ecdf(ax, values, g.style, label)
                best = getattr(g, f"best_{metric}")
                if math.isfinite(best):
                    rank = np.searchsorted(np.sort(values), best, side="right")
                    ax.plot([best], [rank / len(values)], linestyle="none", marker="*",
                            markersize=11, color=g.style.color, markeredgecolor="black",
                            markeredgewidth=0.6, zorder=5)
            finite = np.concatenate([getattr(g, metric)[np.isfinite(getattr(g, metric))]
                                     for g in groups] or [np.zeros(0)])
            if len(finite) and finite.min() > 0 and finite.max() / finite.min() > 20:
                ax.set_xscale("log")
            ax.set_xlabel(xlabel)
            ax.axhline(0.5, color="black", linewidth=0.7, linestyle=":")
        axes[0, 0].set_ylabel("share of runs with a value ≤ x")
        axes[0, 0].set_ylim(0, 1.02)
        axes[0, 0].plot([], [], linestyle="none", marker="*", markersize=11, color="white",
                        markeredgecolor="black", label="best-J run (at its rank on each panel)")
        handles, labels = axes[0, 0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncols=2, frameon=False,
                   fontsize=8.5)
        fig.suptitle(title, fontsize=11)
    return fig


@dataclass(frozen=True)
class PerPlant:
    """One comparison's value on each plant (NaN where there is nothing to compare)."""

    label: str
    style: Style
    best: Sequence[float]
    median: Sequence[float]


def robustness_figure(plant_seeds: Sequence[int],
                      panels: Sequence[tuple[str, Sequence[PerPlant], float | None]],
                      title: str) -> Figure:
    """The improvement of the ResNet over each other network per plant draw.

    ``panels``: (y label, one :class:`PerPlant` per other network, the paper's value or
    None) per metric. Filled markers: best-J runs; open: median runs; a cross on the zero
    line: no best-J comparison on that plant (one of the two diverged in every run).
    """
    with plt.rc_context(RC):
        fig, axes = new_figure(len(panels), 1, sharex=True)
        x = np.asarray(plant_seeds, dtype=float)
        for ax, (ylabel, groups, paper) in zip(axes[:, 0], panels, strict=True):
            width = 0.6 / max(len(groups), 1)
            for k, g in enumerate(groups):
                dx = (k - (len(groups) - 1) / 2) * width
                best = np.asarray(g.best, dtype=float)
                median = np.asarray(g.median, dtype=float)
                ax.plot(x + dx, best, linestyle="none", marker=g.style.marker, markersize=6,
                        color=g.style.color, label=f"vs {g.label}")
                ax.plot(x + dx, median, linestyle="none", marker=g.style.marker, markersize=6,
                        markerfacecolor="none", color=g.style.color)
                gone = ~np.isfinite(best)
                if gone.any():
                    ax.plot(x[gone] + dx, np.zeros(int(gone.sum())), linestyle="none",
                            marker="x", markersize=7, color=g.style.color)
            ax.axhline(0.0, color="black", linewidth=0.8)
            if paper is not None:
                ax.axhline(paper, color=PAPER.color, linestyle=PAPER.linestyle, linewidth=1.0,
                           label="the paper (one plant, vs fully-connected)")
            ax.set_ylabel(ylabel)
        handles, labels = axes[0, 0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncols=2, frameon=False,
                   fontsize=8)
        axes[-1, 0].set_xlabel("plant seed (filled: best-J runs, open: median runs, "
                               "×: no comparison)")
        if len(x) <= 40:
            axes[-1, 0].set_xticks(x)
            axes[-1, 0].tick_params(axis="x", labelsize=8)
        fig.suptitle(title, fontsize=11)
    return fig
