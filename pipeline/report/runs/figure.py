"""A run page's figure: ‖e‖, ‖f̃‖ (top) and ‖u‖, ‖θ̂‖ (bottom) of one re-simulated run
against t, on log y-axes so that a divergence (growth by orders of magnitude in a fraction
of a second) reads as plainly as a settling error; a diverged run is drawn on [0, t_div]
with the time marked. Drawn in the report's style (:mod:`~resnet_mc.pipeline.report.figures`)
at a small resolution (:data:`PAGE_DPI`): a palette PNG to embed in the page and an SVG.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import NullFormatter

from resnet_mc.kernels import Trace
from resnet_mc.pipeline.report import figure_files, figures

#: The PNG's resolution: 6.4 x 4.4 in at 100 dpi, 640 x 440 px (about 30 to 50 KB).
PAGE_DPI = 100

#: At most this many points per line (the SVG stays small; the lines are continuous).
PAGE_POINTS = 1200

#: How each norm is drawn: the report's line styles, one per quantity.
_LINES = {
    "e": ("‖e(t)‖", figures.style_for("resnet")),
    "f": ("‖f̃(t)‖", figures.style_for("fully-connected")),
    "u": ("‖u(t)‖", figures.style_for("shallow")),
    "theta": ("‖θ̂(t)‖", figures.style_for("shallow", 1)),
}


def norms(trace: Trace) -> dict[str, np.ndarray]:
    """The four norms of a recording (‖θ̂‖ of every weight recorded; none without weights),
    a non-finite value as NaN (a log axis cannot place it)."""
    out = {"e": trace.e_norm, "f": trace.f_tilde_norm, "u": trace.u_norm}
    if trace.weights.shape[1]:
        out["theta"] = np.linalg.norm(trace.weights, axis=1)
    return {k: np.where(np.isfinite(v), v, np.nan) for k, v in out.items()}


def run_figure(trace: Trace, title: str, t_final: float, diverged_at: float | None):
    """The figure of one recording (``diverged_at``: the time it diverged, or None)."""
    fig, axes = figures.new_figure(2, 1, sharex=True)
    values = norms(trace)
    step = max(1, math.ceil(len(trace.t) / PAGE_POINTS))
    t = trace.t[::step]
    with plt.rc_context(figures.RC):
        for ax, keys in ((axes[0, 0], ("e", "f")), (axes[1, 0], ("u", "theta"))):
            for key in keys:
                if key not in values:
                    continue
                label, style = _LINES[key]
                ax.plot(t, values[key][::step], color=style.color, linestyle=style.linestyle,
                        label=label)
            ax.set_yscale("log")
            ax.yaxis.set_minor_formatter(NullFormatter())  # 2×10¹, 3×10¹, … crowd a panel
            if diverged_at is not None:
                ax.axvline(diverged_at, color="#222222", linestyle=(0, (1, 1.5)),
                           linewidth=1.0, label=f"diverged, t = {diverged_at:.4g} s")
            ax.legend(loc="best")
        if "theta" not in values:
            axes[1, 0].set_title("no network: no weights θ̂", fontsize=9)
        axes[0, 0].set_title(title)
        axes[1, 0].set_xlabel("t (s)")
        axes[1, 0].set_xlim(0.0, diverged_at * 1.02 if diverged_at else t_final)
    return fig


def save_run_figure(fig, svg: Path) -> bytes:
    """Write ``fig`` as the SVG ``svg`` (no date in it); return its palette PNG's bytes."""
    svg.parent.mkdir(parents=True, exist_ok=True)
    png = io.BytesIO()
    with plt.rc_context(figures.RC):
        figure_files.write_png(fig, PAGE_DPI, png)
        fig.set_layout_engine("none")  # laid out once: the SVG keeps the PNG's layout
        fig.savefig(svg, format="svg", metadata={"Date": None})
    return png.getvalue()
