"""The report's figures (matplotlib, Agg backend): time series of re-simulated runs and
distributions over seeds and plants, sized and styled to be read in print.

Every figure has the same size (:data:`FIGSIZE` at :data:`DPI`, so a PNG is exactly
:func:`pixel_size`) and is saved as PNG (a palette of :data:`PALETTE_COLOURS`, so that
a committed figure stays small) and PDF by :func:`save`. Lines differ in colour
(Okabe-Ito, safe for colour-blind readers) *and* in dash pattern, so a grey-scale print
still tells them apart. The functions take plain data (traces, arrays) and return a
figure; which runs to draw is decided by :mod:`~.table1_figures`, and the curves against a
swept setting are in :mod:`~.sweep_figures`.
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from PIL import Image, PngImagePlugin  # noqa: E402

from resnet_mc.kernels import Trace  # noqa: E402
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
}


@dataclass(frozen=True)
class Style:
    """How one run or architecture is drawn."""

    color: str
    linestyle: str | tuple = "-"
    marker: str = "o"


_BLUE, _VERMILLION, _GREEN, _PURPLE, _ORANGE, _SKY, _YELLOW = (
    "#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#B8A000")
_KIND_STYLES = {
    "resnet": [Style(_BLUE, "-", "o"), Style(_SKY, (0, (5, 1.5)), "D")],
    "fully-connected": [Style(_VERMILLION, "--", "s"), Style(_ORANGE, (0, (1, 1)), "v")],
    "shallow": [Style(_GREEN, "-.", "^"), Style(_PURPLE, (0, (1, 1.2)), "v"),
                Style(_YELLOW, (0, (3, 1, 1, 1, 1, 1)), "P")],
    "identity": [Style("#222222", (0, (4, 1, 1, 1)), "*")],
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


def _thin(*arrays: np.ndarray) -> list[np.ndarray]:
    step = max(1, math.ceil(len(arrays[0]) / MAX_POINTS))
    return [a[::step] for a in arrays]


@dataclass(frozen=True)
class Series:
    """One re-simulated run in a time-series figure.

    ``diverged_at`` is set for a run that diverged: it is drawn up to that time, a vertical
    line marks the time, and the y-axis is scaled to the finished runs (a diverged run's
    values grow without bound and leave the plot).
    """

    label: str
    style: Style
    trace: Trace
    diverged_at: float | None = None


def _finished_top(series: Sequence[Series], values) -> float | None:
    """1.05 x the largest value of the finished runs (None if every run diverged)."""
    tops = [float(np.max(values(s))) for s in series if s.diverged_at is None and len(s.trace.t)]
    return 1.05 * max(tops) if tops else None


def _mark_divergence(ax, s: Series, *, label: bool) -> None:
    ax.axvline(s.diverged_at, color=s.style.color, linestyle=(0, (1, 1.5)), linewidth=1.0,
               label=f"diverged at t = {s.diverged_at:.3g} s" if label else None)


def errors_figure(series: Sequence[Series], title: str, *,
                  bounds: Sequence[tuple[float, float, str, Style]] = (),
                  t_final: float | None = None) -> Figure:
    """‖e(t)‖ above ‖f̃(t)‖ for each run (the paper's error plots).

    ``bounds`` are horizontal marks on the ‖e‖ panel: (value, t_from, label, style), drawn
    from ``t_from`` to the end of the horizon (e.g. an ultimate bound over t ≥ T/2).
    """
    with plt.rc_context(RC):
        fig, axes = new_figure(2, 1, sharex=True)
        top, bottom = axes[0, 0], axes[1, 0]
        t_end = t_final or max((float(s.trace.t[-1]) for s in series if len(s.trace.t)),
                               default=1.0)
        for s in series:
            t, e, f = _thin(s.trace.t, s.trace.e_norm, s.trace.f_tilde_norm)
            kw = {"color": s.style.color, "linestyle": s.style.linestyle, "label": s.label}
            top.plot(t, e, **kw)
            bottom.plot(t, f, **kw)
            if s.diverged_at is not None:
                _mark_divergence(top, s, label=True)
                _mark_divergence(bottom, s, label=False)
        for value, t_from, label, style in bounds:
            top.hlines(value, t_from, t_end, colors=style.color,
                       linestyles=style.linestyle, linewidth=1.2, label=label)
        for ax, values in ((top, lambda s: s.trace.e_norm),
                           (bottom, lambda s: s.trace.f_tilde_norm)):
            limit = _finished_top(series, values)
            if limit is None:
                ax.set_yscale("log")
            else:
                ax.set_ylim(0, max([limit] + [1.1 * b[0] for b in bounds if ax is top]))
        top.set_ylabel(r"$\|e(t)\|$")
        bottom.set_ylabel(r"$\|\tilde f(t)\|$")
        bottom.set_xlabel("time $t$ (s)")
        bottom.set_xlim(0, t_end)
        top.legend(loc="upper right", frameon=True, framealpha=0.9)
        top.set_title(title)
    return fig


def weights_figure(panels: Sequence[Series], title: str, *,
                   t_final: float | None = None) -> Figure:
    """Recorded weight estimates over time, one panel per run, a common y-axis.

    The y-axis is scaled to the finished runs; a diverged run is drawn up to its
    divergence, marked by a vertical line.
    """
    with plt.rc_context(RC):
        fig, axes = new_figure(len(panels), 1, sharex=True, sharey=True)
        colours = plt.get_cmap("viridis")
        for ax, s in zip(axes[:, 0], panels, strict=True):
            count = s.trace.weights.shape[1]
            for j in range(count):
                t, w = _thin(s.trace.t, s.trace.weights[:, j])
                ax.plot(t, w, color=colours(j / max(count - 1, 1)), linewidth=1.1)
            if s.diverged_at is not None:
                _mark_divergence(ax, s, label=True)
                ax.legend(loc="upper right", fontsize=8)
            ax.set_ylabel(r"$\hat\theta_k(t)$")
            ax.set_title(s.label, loc="left", fontsize=10)
        finished = [s.trace.weights for s in panels
                    if s.diverged_at is None and s.trace.weights.size]
        if finished:
            low = min(float(w.min()) for w in finished)
            high = max(float(w.max()) for w in finished)
            pad = 0.05 * (high - low or 1.0)
            axes[0, 0].set_ylim(low - pad, high + pad)
        axes[-1, 0].set_xlabel("time $t$ (s)")
        axes[-1, 0].set_xlim(0, t_final)
        fig.suptitle(title, fontsize=11)
    return fig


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
                ax.axhline(paper, color="#555555", linestyle="--", linewidth=1.0,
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


#: A PNG has at most this many colours (an adaptive palette): the figures are lines and
#: text on white, so a palette keeps them sharp at about a third of the bytes of RGBA, and
#: a committed report's figures stay small (docs/report.md, Committed files).
PALETTE_COLOURS = 256


def save(fig: Figure, folder: Path, stem: str) -> list[Path]:
    """Write ``fig`` as ``stem.png`` (palette, optimised: :func:`write_png`) and
    ``stem.pdf`` in ``folder``; return both paths."""
    folder.mkdir(parents=True, exist_ok=True)
    png, pdf = folder / f"{stem}.png", folder / f"{stem}.pdf"
    with plt.rc_context(RC):
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png", dpi=DPI)
        fig.savefig(pdf, dpi=DPI, metadata=_metadata(".pdf"))
    write_png(buffer.getvalue(), png)
    return [png, pdf]


def write_png(rendered: bytes, path: Path) -> Path:
    """The PNG matplotlib rendered, as a palette PNG of :data:`PALETTE_COLOURS` colours
    (median cut, no dithering: the lines stay solid), optimised, with no date in it."""
    with Image.open(io.BytesIO(rendered)) as image:
        rgb = image.convert("RGB")  # the figure's background is opaque white
    # 0, 0: Image.Quantize.MEDIANCUT, Image.Dither.NONE (the enums are Pillow >= 9.1's)
    palette = rgb.quantize(PALETTE_COLOURS, method=0, dither=0)
    info = PngImagePlugin.PngInfo()
    for key, value in _metadata(".png").items():
        info.add_text(key, value)
    palette.save(path, format="PNG", optimize=True, pnginfo=info)
    return path


def _metadata(suffix: str) -> dict[str, str | None]:
    # No creation dates: the same report gives the same files.
    if suffix == ".pdf":
        return {"Creator": "resnet-mc", "Producer": None, "CreationDate": None}
    return {"Software": "resnet-mc"}
