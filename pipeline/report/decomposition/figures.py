"""The figure of the decomposition (:mod:`~.decomposition`): each step's share of the ResNet's
decrease of ‖e_rms‖ against the grid points (σ_e), at the best-J and at the median runs, and,
where the comparator diverged, which step ends the divergence on how many plant draws.

Grouped bars, one per step, coloured as the architecture the step ends at and hatched (so a
grey-scale print tells them apart), their height the median share over the plant draws and
their whiskers its 10–90 % range; below them (where the comparator diverged on some draw),
stacked bars of the draws each step ends, best-J runs left, median runs right; in the size
and style of every report figure (:mod:`~.figures`).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.axes import Axes

from resnet_mc.pipeline.report import figure_files, figures
from resnet_mc.pipeline.report.decomposition.steps import NEVER, STEP_NAMES, STEPS
from resnet_mc.pipeline.report.figures import RC, Style, new_figure
from resnet_mc.pipeline.report.reference import Reference
from resnet_mc.pipeline.report.sweep.grid import BAND, point_text, show, symbol
from resnet_mc.pipeline.study import Study

#: Each step's look: the style of the architecture it ends at, and a hatch.
_LOOKS = {"feedback": (figures.style_for("identity"), "//"),
          "weights": (figures.style_for("resnet", 1), ".."),
          "learning": (figures.style_for("resnet"), "")}
#: The look of the draws where nothing ends the divergence (the ResNet diverged too): the
#: report's grey of "diverged", which nothing else in the figure uses (the paper's settings
#: are a pale amber band).
_NEVER_LOOK = (Style(figures.DIVERGED, "-", "x"), figures.DIVERGED_HATCH)
#: The shares drawn, in percent; a whisker beyond is cut at the frame.
_YLIM = (-100.0, 200.0)
STEM = "decomposition-e_rms"


def _tick(study: Study, index: int) -> str:
    point = study.grid_points()[index]
    if not point.values:
        return "all runs"
    return show(point.values[0][1]) if len(point.values) == 1 else point_text(point)


def _endings_panel(ax: Axes, spread: pd.DataFrame, x: np.ndarray) -> None:
    """Per grid point, the draws where the comparator diverged, stacked by the step that ends
    the divergence: the best-J runs' bar left, the median runs' right, each count written."""
    width = 0.36
    for offset, statistic in ((-0.2, "best"), (0.2, "median")):
        rows = spread[(spread["metric"] == "e_rms") & (spread["statistic"] == statistic)]
        rows = rows.set_index("point").reindex(range(len(x)))
        bottom = np.zeros(len(x))
        for ending in (*STEPS, NEVER):
            style, hatch = _LOOKS.get(ending, _NEVER_LOOK)
            counts = rows[f"ended_{ending}"].fillna(0).to_numpy(dtype=float)
            ax.bar(x + offset, counts, width, bottom=bottom, color=style.color, alpha=0.85,
                   hatch=hatch, edgecolor="white",
                   linewidth=0.5, label=(f"{STEP_NAMES[ending]} ends it" if ending in STEPS
                                         else "nothing ends it (ResNet diverged)"))
            for i in np.flatnonzero(counts):
                ax.text(x[i] + offset, bottom[i] + counts[i] / 2, f"{counts[i]:.0f}",
                        ha="center", va="center", fontsize=6.5,
                        color="black" if ending == "weights" else "white")
            bottom += counts
    draws = float(np.nanmax(spread["draws"].to_numpy(dtype=float)))
    ax.set_ylim(0, draws * 1.05)
    ax.set_ylabel("plant draws")
    ax.grid(axis="x", visible=False)
    ax.set_title("comparator diverged: the draws each step ends (left: best-J, right: median "
                 "runs)", loc="left", fontsize=9.5)


def decomposition_figure(study: Study, spread: pd.DataFrame, reference: Reference,
                         folder: Path) -> tuple[str, str, list[Path]]:
    """Draw and save the figure; (stem, caption, paths of the PNG and PDF)."""
    points = study.grid_points()
    keys = study.grid_columns
    xlabel = (symbol(keys[0]) if len(keys) == 1 else "grid point") if keys else ""
    paper = [i for i, p in enumerate(points)
             if p.values and all(reference.settings.get(k, v) == v for k, v in p.values)]
    x = np.arange(len(points), dtype=float)
    width = 0.26
    lows, highs = [0.0], [100.0]
    ended = bool(spread["draws_diverged"].any())
    with plt.rc_context(RC):
        fig, axes = new_figure(3 if ended else 2, 1, sharex=True,
                               height_ratios=[1, 1, 0.8] if ended else None)
        for ax, statistic, title in ((axes[0, 0], "best", "best-J runs"),
                                     (axes[1, 0], "median", "median runs")):
            rows = spread[(spread["metric"] == "e_rms") & (spread["statistic"] == statistic)]
            rows = rows.set_index("point").reindex(range(len(points)))
            for k, step in enumerate(STEPS):
                style, hatch = _LOOKS[step]
                y = 100 * rows[f"share_{step}_median"].to_numpy(dtype=float)
                low = 100 * rows[f"share_{step}_p{BAND[0]}"].to_numpy(dtype=float)
                high = 100 * rows[f"share_{step}_p{BAND[1]}"].to_numpy(dtype=float)
                lows.append(float(np.nanmin(low, initial=0.0)))
                highs.append(float(np.nanmax(high, initial=100.0)))
                ax.bar(x + (k - 1) * width, y, width, color=style.color, alpha=0.85,
                       hatch=hatch, edgecolor="white", linewidth=0.5, label=STEP_NAMES[step],
                       yerr=np.vstack([y - low, high - y]), capsize=2.5,
                       error_kw={"elinewidth": 0.9, "ecolor": "#333333"})
            every = (rows["draws_diverged"] == rows["draws"]).to_numpy()
            for i, split in enumerate(rows["draws_split"].to_numpy(dtype=float)):
                if not split:  # no plant draw to split: say so (and why) where the bars would be
                    ax.text(x[i], 5, "diverged" if every[i] else "not split",
                            ha="center", fontsize=7, rotation=90,
                            color=figures.DIVERGED if every[i] else "black",
                            fontweight="bold" if every[i] else "normal")
            ax.axhline(0.0, color="black", linewidth=0.8)
            ax.axhline(100.0, color="black", linestyle=(0, (1, 2)), linewidth=0.9)
            ax.set_ylabel("share, %")
            ax.grid(axis="x", visible=False)  # categories: a vertical line would cut the bars
            ax.set_title(f"{title}: median share over plant draws, whiskers {BAND[0]}–"
                         f"{BAND[1]} %", loc="left", fontsize=9.5)
        for ax in axes[:2, 0]:
            ax.set_ylim(max(_YLIM[0], min(lows) - 5), min(_YLIM[1], max(highs) + 5))
            for i in paper:
                ax.axvspan(x[i] - 0.45, x[i] + 0.45, color=figures.PAPER_BAND, zorder=0,
                           label="the paper's settings" if i == paper[0] else None)
        if ended:
            _endings_panel(axes[2, 0], spread, x)
            for i in paper:
                axes[2, 0].axvspan(x[i] - 0.45, x[i] + 0.45, color=figures.PAPER_BAND, zorder=0)
        notes = rows["draws_split"].astype("Int64").astype(str) + "/" + \
            rows["draws"].astype("Int64").astype(str)
        bottom = axes[-1, 0]
        bottom.set_xticks(x, [f"{_tick(study, i)}\n{n}" for i, n in enumerate(notes)])
        bottom.set_xlabel(f"{xlabel} (under it: plant draws split, of all)".strip())
        bottom.set_xlim(-0.6, len(points) - 0.4)
        handles, texts = axes[0, 0].get_legend_handles_labels()
        if paper:  # the shading last, after the steps
            handles.append(handles.pop(0))
            texts.append(texts.pop(0))
        if ended and spread["ended_never"].any():  # the one look the steps' legend lacks
            more, said = axes[2, 0].get_legend_handles_labels()
            handles.insert(len(STEPS), more[len(STEPS)])
            texts.insert(len(STEPS), said[len(STEPS)])
        fig.legend(handles, texts, loc="outside lower center", ncols=2, frameon=False,
                   fontsize=8)
        fig.suptitle("Where the ResNet's decrease of ‖e_rms‖ comes from", fontsize=11)
    band = f"{BAND[0]}–{BAND[1]} %"
    caption = (f"Each step's share of the ResNet's decrease of ‖e_rms‖ from the comparator "
               f"(the fully-connected DNN, or `none` where its run diverged), against "
               f"{xlabel or 'the study'}: above at the best-J runs, below at the median runs; "
               f"bars: the median over the plant draws split, whiskers: their {band} "
               f"(cut at {_YLIM[0]:.0f} and {_YLIM[1]:.0f} %); dotted: 100 %. Under each "
               "value: the plant draws split (every run compared finished and the ResNet's "
               "‖e_rms‖ is lower), of all" + (
                   ". At the bottom, where the comparator diverged (no decrease to split): on "
                   "how many plant draws each step is the first to end the divergence (its "
                   "end the first run to finish: identity, the frozen or the adaptive ResNet; "
                   "grey, crossed: none, the ResNet diverged too), at the best-J runs left and the "
                   "median runs right" if ended else "")
               + ("; the pale amber band: the paper's settings." if paper else "."))
    return STEM, caption, figure_files.save(fig, folder, STEM)
