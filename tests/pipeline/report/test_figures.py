"""What the figures draw, read back from the matplotlib objects."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from resnet_mc.pipeline.report import figure_files, figures  # figures: the Agg backend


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


# --- divergence seen, keys, colours, files ----------------------------------------------

T_DIV = 0.3785


def _trace(t: np.ndarray, e: np.ndarray, f: np.ndarray, weights: np.ndarray):
    from resnet_mc.kernels import Trace
    from resnet_mc.kernels.simulate import RunMetrics

    metrics = RunMetrics(*(np.zeros(1) for _ in RunMetrics._fields))
    count = weights.shape[1]
    return Trace(t, e, f, np.zeros_like(t), np.zeros((len(t), 2)), np.zeros((len(t), 2)),
                 np.zeros((len(t), 2)), weights, np.arange(count) * 222, metrics)


def _runs():
    """A finished run over 10 s (‖e‖ from 2 down to 1e-3) and one that escapes as the
    fully-connected DNN of paper-table1 does: from 2 to 1e5 (‖f̃‖ to 6e13) by t = 0.379 s."""
    from resnet_mc.pipeline.report import timeseries

    t = np.arange(20000) * 5e-4
    finished = _trace(t, 2 * np.exp(-3 * t) + 1e-3, 3 + np.sin(t), 0.1 * np.tanh(
        np.outer(t, np.linspace(-1, 1, 10))))
    s = t[t <= T_DIV]
    escape = np.exp(np.log(1e5 / 2) * (s / s[-1]) ** 8)
    diverged = _trace(s, 2 * escape, 6 * escape ** 2.6, 0.04 * np.ones((len(s), 10)))
    return [timeseries.Series("ResNet (seed 1)", figures.style_for("resnet"), finished),
            timeseries.Series("Fully-connected (seed 0)", figures.style_for("fully-connected"),
                              diverged, diverged_at=T_DIV)]


def _lines_of(ax, colour: str):
    return [line for line in ax.get_lines() if line.get_color() == colour
            and len(line.get_xdata()) > 2]


def test_a_diverged_run_is_seen_to_diverge_in_the_errors_figure():
    """Every point of the escaping run lies within the y-limits of each axes it is drawn in,
    up to its divergence, and some axes spans at most twice its time of divergence, so
    the escape is not a stub at t = 0 (before: linear axes fitted to the finished run, the
    escape leaving the top at t ≈ 0.03 s of a 10 s axis)."""
    from resnet_mc.pipeline.report import timeseries

    runs = _runs()
    fig = timeseries.errors_figure(runs, "test", t_final=10.0)
    colour = runs[1].style.color
    widths = []
    for ax in fig.axes:
        for line in _lines_of(ax, colour):
            x, y = np.asarray(line.get_xdata()), np.asarray(line.get_ydata())
            low, high = ax.get_ylim()
            assert low <= y.min() and y.max() <= high, (ax.get_title(), y.max(), high)
            assert x.max() >= T_DIV - 1e-3 and x.max() <= ax.get_xlim()[1]
            widths.append(ax.get_xlim()[1] - ax.get_xlim()[0])
    assert len(widths) == 4 and min(widths) <= 2 * T_DIV
    texts = [t.get_text() for t in fig.legends[0].get_texts()] if fig.legends else []
    assert any("diverged at t = 0.378 s" in t or "diverged at t = 0.379 s" in t for t in texts)


def test_a_diverged_runs_weights_span_their_panel():
    """The weights of the run that diverged fill at least half of their panel's width."""
    from resnet_mc.pipeline.report import timeseries

    runs = _runs()
    fig = timeseries.weights_figure(runs, "test", t_final=10.0)
    panel = fig.axes[1]
    assert T_DIV / (panel.get_xlim()[1] - panel.get_xlim()[0]) >= 0.5


def _entries(fig) -> list[tuple[object, str]]:
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    return [(h, t.get_text()) for legend in legends
            for h, t in zip(legend.legend_handles, legend.get_texts(), strict=True)]


def test_every_family_of_curves_has_a_key_entry():
    """fig1's runs each have an entry; fig2's ten weight curves one entry whose handle shows
    their ten colours (before: none)."""
    from matplotlib.colors import to_hex
    from matplotlib.lines import Line2D

    from resnet_mc.pipeline.report import timeseries

    runs = _runs()
    texts = [t for _, t in _entries(timeseries.errors_figure(runs, "test", t_final=10.0))]
    for s in runs:
        assert any(t.startswith(s.label) for t in texts), (s.label, texts)
    fig = timeseries.weights_figure(runs, "test", t_final=10.0)
    curves = {to_hex(line.get_color()) for ax in fig.axes for line in ax.get_lines()
              if len(line.get_xdata()) > 2}
    assert len(curves) == 10
    keyed = [t for _, t in _entries(fig) if "weights" in t]
    assert len(keyed) == 1 and "k = 0, 222, …, 1998" in keyed[0], _entries(fig)
    # the entry's handle (HandlerTuple) is drawn as lines inside the legend: all ten colours
    drawn = {to_hex(line.get_color()) for line in fig.legends[0].findobj(Line2D)}
    assert curves <= drawn


def _sweep_lines(n: int):
    from resnet_mc.pipeline.report.sweep.figures import SweepLine

    kinds = ["resnet", "resnet", "identity", "fully-connected", "fully-connected", "shallow",
             "none"][:n]
    ranks: dict[str, int] = {}
    lines = []
    for k, kind in enumerate(kinds):
        style = figures.style_for(kind, ranks.get(kind, 0))
        ranks[kind] = ranks.get(kind, 0) + 1
        lines.append(SweepLine(f"{kind} {k}", style, [10.0 * k, 20.0, 30.0], group=kind))
    return lines


def test_a_key_has_at_most_six_entries_and_names_every_curve():
    """The ablation's divergence figure draws seven architectures and marks the paper's
    setting (before: eight entries): the key groups by kind down to six, every curve's label
    in one of them; the paper's setting and decrease are labelled in place, not keyed."""
    from resnet_mc.pipeline.report.sweep.figures import SweepPanel, sweep_figure

    lines = _sweep_lines(7)
    fig = sweep_figure([1.0, 2.0, 3.0], "σ_e",
                       [SweepPanel("runs, %", lines,
                                   [(63.93, "the paper's decrease", figures.PAPER)])],
                       "test", mark=(2.0, "the paper's σ_e = 2"))
    texts = [t for _, t in _entries(fig)]
    assert len(texts) <= figures.MAX_KEY, texts
    for line in lines:
        assert sum(line.label in t.split(" / ") for t in texts) == 1, (line.label, texts)
    assert not any("paper" in t for t in texts)


def _is_grey(colour) -> bool:
    from matplotlib.colors import to_rgb

    r, g, b = to_rgb(colour)
    return max(r, g, b) - min(r, g, b) < 0.05


def test_annotations_are_coloured_apart_from_diverged_and_from_every_curve():
    """The paper's lines and band are neither the grey of diverged (nor any grey: before,
    the decomposition's band of the paper's settings was #DDDDDD) nor an architecture's
    colour (before, the paper's setting was marked in #555555, the colour of `none`)."""
    from resnet_mc.pipeline.report.sweep.figures import SweepPanel, sweep_figure

    assert not _is_grey(figures.PAPER_BAND) and figures.PAPER_BAND != figures.DIVERGED
    lines = _sweep_lines(7)
    fig = sweep_figure([1.0, 2.0, 3.0], "σ_e",
                       [SweepPanel("decrease, %", lines,
                                   [(63.93, "the paper's decrease", figures.PAPER)])],
                       "test", mark=(2.0, "the paper's σ_e = 2"))
    curves = {line.style.color.lower() for line in lines}
    from matplotlib.colors import to_hex

    ax = fig.axes[0]
    straight = [line for line in ax.get_lines() if len(set(np.asarray(line.get_xdata(),
                                                                      dtype=float))) == 1
                or len(set(np.asarray(line.get_ydata(), dtype=float))) == 1]
    annotations = {to_hex(line.get_color()) for line in straight}
    assert annotations and annotations.isdisjoint(curves | {figures.DIVERGED.lower()}), (
        annotations, curves)


def test_the_decomposition_keeps_the_paper_band_apart_from_diverged(tmp_path, monkeypatch):
    """The decomposition figure of a sweep whose comparator diverged: the paper's settings
    are a band in PAPER_BAND, the cells where every run diverged say so in DIVERGED, and
    the draws where nothing ends the divergence are bars in DIVERGED; the band is no grey
    and no step's colour."""
    import pandas as pd
    from matplotlib.colors import to_hex
    from matplotlib.patches import Rectangle

    from resnet_mc.pipeline.report.decomposition.figures import decomposition_figure
    from resnet_mc.pipeline.report.reference import load_reference
    from resnet_mc.pipeline.study import load_study

    drawn, save = [], figure_files.save
    monkeypatch.setattr(figure_files, "save", lambda fig, *a, **k: drawn.append(fig) or save(
        fig, *a, **k))
    study = load_study(Path(__file__).parents[3] / "studies" / "ablation.toml")
    rows = []
    for point, (split, diverged, never) in enumerate([(0, 4, 2), (0, 4, 0), (4, 0, 0)]):
        for statistic in ("best", "median"):
            row = {"point": point, "metric": "e_rms", "statistic": statistic, "draws": 4,
                   "draws_split": split, "draws_diverged": diverged, "ended_never": never,
                   "ended_feedback": diverged - never, "ended_weights": 0, "ended_learning": 0}
            for step, share in (("feedback", 0.8), ("weights", 0.05), ("learning", 0.15)):
                for q, v in (("median", share), ("p10", share - 0.05), ("p90", share + 0.05)):
                    row[f"share_{step}_{q}"] = v if split else np.nan
            rows.append(row)
    reference = load_reference("paper-table1")
    _, _, paths = decomposition_figure(study, pd.DataFrame(rows), reference, tmp_path)
    assert [p.suffix for p in paths] == [".png", ".pdf", ".svg"]
    [fig] = drawn
    patches = [p for ax in fig.axes for p in ax.patches if isinstance(p, Rectangle)]
    band = [p for p in patches if p.get_zorder() == 0]  # axvspan behind the bars
    bars = [p for p in patches if p.get_zorder() > 0 and p.get_height() > 0]
    assert band and all(to_hex(p.get_facecolor()) == figures.PAPER_BAND.lower() for p in band)
    assert not _is_grey(figures.PAPER_BAND)
    never = [p for p in bars if to_hex(p.get_facecolor()) == figures.DIVERGED.lower()]
    assert never, "no bar in the grey of diverged"
    words = [t for ax in fig.axes for t in ax.texts if t.get_text() == "diverged"]
    assert words and all(to_hex(t.get_color()) == figures.DIVERGED.lower() for t in words)
    steps = {to_hex(p.get_facecolor()) for p in bars} - {figures.DIVERGED.lower()}
    assert figures.PAPER_BAND.lower() not in steps


def _remake(tmp_path, name: str):
    """The same figure drawn twice from scratch and saved into two folders."""
    from resnet_mc.pipeline.report import timeseries

    made = []
    for k in range(2):
        fig = timeseries.errors_figure(_runs(), "test", t_final=10.0)
        made.append(figure_files.save(fig, tmp_path / f"{name}{k}", "fig1-errors"))
    return made


def test_every_figure_is_written_as_svg_too_the_same_bytes_when_remade(tmp_path):
    first, second = _remake(tmp_path, "made")
    assert [p.name for p in first] == ["fig1-errors.png", "fig1-errors.pdf", "fig1-errors.svg"]
    for a, b in zip(first, second, strict=True):
        assert a.read_bytes() == b.read_bytes(), a.name
    svg = first[2].read_text(encoding="utf-8")
    assert svg.startswith("<?xml") and "<svg" in svg and "<dc:date>" not in svg
    assert first[2].stat().st_size < figure_files.SVG_LIMIT


def test_a_figure_is_laid_out_once_for_its_three_files(tmp_path):
    """The PDF and the SVG keep the PNG's constrained layout (computing it is most of what
    a second and third save would cost again); the figure has its layout engine back."""
    from resnet_mc.pipeline.report import timeseries

    fig = timeseries.errors_figure(_runs(), "test", t_final=10.0)
    engine = fig.get_layout_engine()
    laid_out = []
    execute = engine.execute
    engine.execute = lambda f: laid_out.append(f) or execute(f)
    figure_files.save(fig, tmp_path, "fig1-errors")
    assert laid_out == [fig]
    assert fig.get_layout_engine() is engine
    figure_files.save(fig, tmp_path, "again", formats=("svg",))
    assert len(laid_out) == 2


def test_a_dense_figures_svg_draws_its_curves_as_an_image(tmp_path):
    """Four lines of 40,000 points of noise (megabytes as SVG vectors): the curves become an
    image inside the SVG, which stays under SVG_LIMIT; the text stays text."""
    import matplotlib.pyplot as plt

    rng = np.random.default_rng(0)
    fig, axes = figures.new_figure(1, 1)
    with plt.rc_context(figures.RC):
        for kind in ("resnet", "fully-connected", "shallow", "none"):
            axes[0, 0].plot(rng.normal(size=40_000),
                            color=figures.style_for(kind).color)
        axes[0, 0].set_xlabel("time")
    [svg] = figure_files.save(fig, tmp_path, "dense", formats=("svg",))
    text = svg.read_text(encoding="utf-8")
    assert svg.stat().st_size < figure_files.SVG_LIMIT and "<image" in text and ">time<" in text
    assert all(not line.get_rasterized() for line in axes[0, 0].get_lines())  # restored
