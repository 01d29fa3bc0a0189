"""What the figures draw, read back from the matplotlib objects."""

from __future__ import annotations

import math

import numpy as np

from resnet_mc.pipeline.report import figures  # selects the Agg backend


def _stars(ax) -> list[tuple[float, float]]:
    return [(float(line.get_xdata()[0]), float(line.get_ydata()[0])) for line in ax.get_lines()
            if line.get_marker() == "*" and len(line.get_xdata())]


def test_fig5_marks_the_best_j_run_at_its_rank_on_each_panel():
    """Run 0 has the least J but only the 3rd-lowest ‖e_rms‖ of 5 runs (one diverged): its
    star sits at (its J, 1/5) and at (its ‖e_rms‖, 3/5), on each panel's curve."""
    cost = np.array([1.0, 2.0, 3.0, 4.0, np.inf])
    e_rms = np.array([0.30, 0.10, 0.20, 0.40, np.inf])
    group = figures.Distribution("resnet", figures.style_for("resnet"), cost, e_rms,
                                 best_cost=1.0, best_e_rms=0.30)
    fig = figures.distribution_figure([group], "test")
    cost_ax, e_ax = fig.axes[:2]
    assert _stars(cost_ax) == [(1.0, 1 / 5)]
    assert _stars(e_ax) == [(0.30, 3 / 5)]
    [curve] = [line for line in e_ax.get_lines() if line.get_marker() in ("None", "", None)
               and len(line.get_xdata()) > 2]
    x, y = np.asarray(curve.get_xdata()), np.asarray(curve.get_ydata())
    assert y[np.searchsorted(x, 0.30, side="right") - 1] == 3 / 5  # on the step curve
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any(label.startswith("best-J run") and "rank" in label for label in labels)


def test_fig5_has_no_star_for_an_architecture_that_always_diverged():
    group = figures.Distribution("fc", figures.style_for("fully-connected"),
                                 np.full(3, np.inf), np.full(3, np.inf), math.nan, math.nan)
    fig = figures.distribution_figure([group], "test")
    assert _stars(fig.axes[0]) == [] and _stars(fig.axes[1]) == []
