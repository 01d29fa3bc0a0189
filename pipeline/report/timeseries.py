"""The report's time-series figures of re-simulated runs: ‖e(t)‖ and ‖f̃(t)‖
(:func:`errors_figure`, the paper's error plots) and the recorded weight estimates
(:func:`weights_figure`), in the common style of :mod:`~.figures`.

A run that diverged is drawn up to its divergence and must be seen to diverge: its values
grow by many orders of magnitude within a fraction of a second, so where a run diverged
the errors are drawn on a logarithmic y-axis over the whole horizon and, beside it, over
the first moments up to the divergence (:data:`ZOOM` times the latest time of divergence),
the escape ending in a cross; the weights of a diverged run get a panel over that window.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.legend_handler import HandlerTuple
from matplotlib.lines import Line2D

from resnet_mc.kernels import Trace
from resnet_mc.pipeline.report.figures import RC, Style, new_figure, thin

#: The window beside the whole horizon where a run diverged: [0, ZOOM x its time of
#: divergence] (the latest of them), so the escape fills most of its width.
ZOOM = 1.25


@dataclass(frozen=True)
class Series:
    """One re-simulated run in a time-series figure.

    ``diverged_at`` is set for a run that diverged: it is drawn up to that time, where a
    cross and a vertical line in its colour mark its divergence, and its label says when.
    """

    label: str
    style: Style
    trace: Trace
    diverged_at: float | None = None

    @property
    def key(self) -> str:
        """The key entry: the label, and for a diverged run the time of its divergence."""
        if self.diverged_at is None:
            return self.label
        return f"{self.label}; diverged at t = {self.diverged_at:.3g} s"


def _finished_top(series: Sequence[Series], values) -> float | None:
    """1.05 x the largest value of the finished runs (None if every run diverged)."""
    tops = [float(np.max(values(s))) for s in series if s.diverged_at is None and len(s.trace.t)]
    return 1.05 * max(tops) if tops else None


def _window(t: np.ndarray, *values: np.ndarray, until: float) -> list[np.ndarray]:
    """The samples with t ≤ ``until``, thinned on their own (the zoom keeps its detail)."""
    n = int(np.searchsorted(t, until, side="right"))
    return thin(t[:n], *(v[:n] for v in values))


def _log_limits(arrays: Sequence[np.ndarray]) -> tuple[float, float]:
    """y-limits of a log axis holding every positive value drawn (room for the cross)."""
    values = np.concatenate([a[np.isfinite(a) & (a > 0)] for a in arrays] or [np.ones(1)])
    if not len(values):
        return 0.1, 10.0
    high = float(values.max())
    low = max(float(values.min()), high * 1e-15)
    return low / 2, high * (high / low) ** 0.08


def errors_figure(series: Sequence[Series], title: str, *,
                  bounds: Sequence[tuple[float, float, str, Style]] = (),
                  t_final: float | None = None) -> Figure:
    """‖e(t)‖ above ‖f̃(t)‖ for each run (the paper's error plots).

    ``bounds`` are horizontal marks on the ‖e‖ panel: (value, t_from, label, style), drawn
    from ``t_from`` to the end of the horizon (e.g. an ultimate bound over t ≥ T/2). Where
    every run finished the axes are linear, fitted to the runs; where one diverged, see the
    module's note (:data:`ZOOM`).
    """
    t_end = t_final or max((float(s.trace.t[-1]) for s in series if len(s.trace.t)),
                           default=1.0)
    diverged = [s.diverged_at for s in series if s.diverged_at is not None]
    with plt.rc_context(RC):
        if not diverged:
            fig, axes = new_figure(2, 1, sharex=True)
            columns = [(axes[:, 0], t_end)]
        else:
            fig, axes = new_figure(2, 2, sharex="col", sharey="row", width_ratios=[2.3, 1])
            columns = [(axes[:, 0], t_end), (axes[:, 1], min(t_end, ZOOM * max(diverged)))]
        drawn: dict[int, list[np.ndarray]] = {0: [], 1: []}
        for column, (panels, until) in enumerate(columns):
            for s in series:
                t, e, f = (_window(s.trace.t, s.trace.e_norm, s.trace.f_tilde_norm,
                                   until=until) if column else
                           thin(s.trace.t, s.trace.e_norm, s.trace.f_tilde_norm))
                kw = {"color": s.style.color, "linestyle": s.style.linestyle}
                for row, (ax, y) in enumerate(zip(panels, (e, f), strict=True)):
                    ax.plot(t, y, label=s.key if row == column == 0 else None, **kw)
                    drawn[row].append(y)
                    if s.diverged_at is not None and len(t):
                        ax.axvline(s.diverged_at, color=s.style.color,
                                   linestyle=(0, (1, 1.5)), linewidth=1.0)
                        ax.plot(t[-1:], y[-1:], linestyle="none", marker="X", markersize=7,
                                color=s.style.color, markeredgecolor="black",
                                markeredgewidth=0.5, zorder=5)
            for value, t_from, label, style in bounds:
                if t_from < until:
                    panels[0].hlines(value, t_from, until, colors=style.color,
                                     linestyles=style.linestyle, linewidth=1.2,
                                     label=label if column == 0 else None)
            panels[-1].set_xlim(0, until)
            panels[-1].set_xlabel("time $t$ (s)")
        left = axes[:, 0]
        for row, (ax, values) in enumerate(((left[0], lambda s: s.trace.e_norm),
                                            (left[1], lambda s: s.trace.f_tilde_norm))):
            limit = _finished_top(series, values)
            if diverged or limit is None:
                ax.set_yscale("log")
                ax.set_ylim(*_log_limits(drawn[row] + [np.array([b[0] for b in bounds])]
                                         if row == 0 else drawn[row]))
            else:
                ax.set_ylim(0, max([limit] + [1.1 * b[0] for b in bounds if row == 0]))
        left[0].set_ylabel(r"$\|e(t)\|$")
        left[1].set_ylabel(r"$\|\tilde f(t)\|$")
        if diverged:
            left[0].set_title("the whole horizon", loc="left", fontsize=9.5)
            axes[0, 1].set_title("to the divergence", loc="left", fontsize=9.5)
            axes[0, 1].plot([], [], linestyle="none", marker="X", markersize=7, color="white",
                            markeredgecolor="black", label="a run's divergence")
            handles, texts = [], []
            for ax in axes[0]:
                for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
                    handles.append(h)
                    texts.append(lab)
            fig.legend(handles, texts, loc="outside lower center", ncols=1, frameon=False,
                       fontsize=8)
            fig.suptitle(title, fontsize=11)
        else:
            left[0].legend(loc="upper right", frameon=True, framealpha=0.9)
            left[0].set_title(title)
    return fig


def _common_y(axes, panels: Sequence[Series]) -> None:
    """One y-range for every panel, unless a diverged run's weights span ten times the
    finished runs' (θ̂ past 10⁶ is a divergence too): then each panel its own."""
    def span(s: Series) -> float:
        return float(np.max(np.abs(s.trace.weights))) if s.trace.weights.size else 0.0

    finished = [span(s) for s in panels if s.diverged_at is None]
    if finished and any(span(s) > 10 * max(finished) for s in panels):
        return
    drawn = [s.trace.weights for s in panels if s.trace.weights.size]
    if drawn:
        low = min(float(w.min()) for w in drawn)
        high = max(float(w.max()) for w in drawn)
        pad = 0.05 * (high - low or 1.0)
        for ax in axes:
            ax.set_ylim(low - pad, high + pad)


def weights_figure(panels: Sequence[Series], title: str, *,
                   t_final: float | None = None) -> Figure:
    """Recorded weight estimates over time, one panel per run, a common y-axis.

    The curves of a run are the weights it recorded, coloured dark to light in the order
    of their flat indices; one key entry names them (a row of their colours). A diverged
    run's panel spans [0, :data:`ZOOM` x its time of divergence] (over the whole horizon
    its weights would be a stub at t = 0), marked by a vertical line at the divergence; one
    y-range for all panels (:func:`_common_y`).
    """
    colours = plt.get_cmap("viridis")
    with plt.rc_context(RC):
        fig, axes = new_figure(len(panels), 1)
        shown: list[int] = []
        for ax, s in zip(axes[:, 0], panels, strict=True):
            count = s.trace.weights.shape[1]
            for j in range(count):
                t, w = thin(s.trace.t, s.trace.weights[:, j])
                ax.plot(t, w, color=colours(j / max(count - 1, 1)), linewidth=1.1)
            if len(s.trace.weight_indices) > len(shown):
                shown = [int(k) for k in s.trace.weight_indices]
            until = t_final
            if s.diverged_at is not None:
                until = ZOOM * s.diverged_at if t_final is None else min(
                    t_final, ZOOM * s.diverged_at)
                ax.axvline(s.diverged_at, color=s.style.color, linestyle=(0, (1, 1.5)),
                           linewidth=1.0)
            ax.set_xlim(0, until)
            ax.set_ylabel(r"$\hat\theta_k(t)$")
            ax.set_title(s.label, loc="left", fontsize=8.5)  # the time of divergence: the key
        _common_y(axes[:, 0], panels)
        axes[-1, 0].set_xlabel("time $t$ (s)")
        count = max((s.trace.weights.shape[1] for s in panels), default=0)
        handles = [tuple(Line2D([], [], color=colours(j / max(count - 1, 1)), linewidth=2.5)
                         for j in range(count))]
        which = ", ".join(map(str, shown)) if len(shown) <= 3 else (
            f"{shown[0]}, {shown[1]}, …, {shown[-1]}")
        texts = [f"the {count} weights $\\hat\\theta_k$ shown, k = {which} (dark to light)"]
        for s in panels:
            if s.diverged_at is not None:
                handles.append(Line2D([], [], color=s.style.color, linestyle=(0, (1, 1.5))))
                texts.append(f"divergence (t = {s.diverged_at:.3g} s)")
        fig.legend(handles, texts, loc="outside lower center", ncols=len(texts),
                   frameon=False, fontsize=8,
                   handler_map={tuple: HandlerTuple(ndivide=None, pad=0.0)}, handlelength=5)
        fig.suptitle(title, fontsize=11)
    return fig
