"""The best-of-N curve: what the best-J run of N runs is worth, for N = 1 to all stored runs.

Table I shows each architecture's best-J run of its M stored runs, and the paper its best of
its N runs (:func:`~.reference.paper_runs`): an optimistic statistic that improves with N.
:func:`best_of_n_curve` gives, exactly from the sorted sample, the expected J of the best-J
run of N runs drawn without replacement from the M stored, the expected ‖e_rms‖ of that run
and the probability that every one of the N diverged: with the runs sorted by J (ties by
seed, as Table I breaks them; diverged runs last), the best of N is the i-th with probability
C(M − i, N − 1) / C(M, N), a product of exact ratios from N to N + 1. :func:`best_of_n_table`
is its CSV (``best_of_n.csv``), :func:`best_of_n_lines` its sentences (how optimistic the
best of N is, from how many runs the ResNet's lead holds), :func:`best_of_n_figure` its
figure.
"""

from __future__ import annotations

import math

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from resnet_mc.pipeline.report import figures
from resnet_mc.pipeline.report.selection import labels, plant_keys, plant_value, study_plants
from resnet_mc.pipeline.report.statistics import versus
from resnet_mc.pipeline.study import Study

#: The columns of ``best_of_n.csv``.
COLUMNS: tuple[str, ...] = ("plant_seed", "architecture", "N", "expected_best_cost",
                            "expected_e_rms_of_best", "p_best_diverged")


def best_of_n_curve(cost: np.ndarray, e_rms: np.ndarray, seed: np.ndarray) -> pd.DataFrame:
    """The best-of-N curve of one architecture's M runs, N = 1..M.

    Parameters
    ----------
    cost, e_rms, seed : ndarray
        Each run's J (+inf for a diverged run), ‖e_rms‖ and seed.

    Returns
    -------
    DataFrame
        ``N``, ``expected_best_cost`` and ``expected_e_rms_of_best`` (the expected J of the
        best-J run of N and that run's expected ‖e_rms‖, given that one of the N finished;
        NaN where none can), ``p_best_diverged`` (every one of the N diverged).
    """
    order = np.lexsort((seed, cost))
    cost, e_rms = np.asarray(cost, dtype=float)[order], np.asarray(e_rms, dtype=float)[order]
    m = len(cost)
    finished = int(np.isfinite(cost).sum())
    values = np.column_stack([cost[:finished], e_rms[:finished]])
    best = np.full((m, 2), math.nan)
    # P(all N diverged) = C(D, N) / C(M, N) = prod over k < N of (D - k) / (M - k)
    k = np.arange(m, dtype=float)
    p_diverged = np.cumprod(np.maximum(m - finished - k, 0.0) / (m - k))
    # w[i - 1] = P(the best of N is the i-th) = C(M - i, N - 1) / C(M, N): 1/M at N = 1, and
    # from N to N + 1 times (M - i - N + 1)(N + 1) / (N (M - N)) (0 once M - i < N), so
    # that each weight is a product of at most M exact ratios (no cancellation)
    after = (m - np.arange(1, m + 1, dtype=float) + 1)[:finished]
    w = np.full(m, 1.0 / m)[:finished]
    for n in range(1, m + 1):
        if n > 1:
            w *= np.maximum(after - (n - 1), 0.0) * (n / ((n - 1) * (m - n + 1)))
        total = w.sum()  # P(one of the N finished), summed: no cancellation in 1 - p
        if total > 0:
            best[n - 1] = (w @ values) / total
    return pd.DataFrame({"N": np.arange(1, m + 1), "expected_best_cost": best[:, 0],
                         "expected_e_rms_of_best": best[:, 1],
                         "p_best_diverged": p_diverged})


def best_of_n_table(study: Study, frame: pd.DataFrame) -> pd.DataFrame:
    """``best_of_n.csv``: :func:`best_of_n_curve` per plant draw and architecture (study
    order), a diverged run (status not ``ok``) counting as J = +inf."""
    frame = frame.assign(_plant=plant_keys(frame))
    groups = dict(tuple(frame.groupby(["_plant", "architecture"], sort=False)))
    parts = []
    for plant in study_plants(study):
        for arch in study.architectures:
            runs = groups.get((plant, arch.name))
            if runs is None:
                continue
            ok = (runs["status"] == "ok").to_numpy()
            curve = best_of_n_curve(np.where(ok, runs["cost"].to_numpy(dtype=float), np.inf),
                                    runs["e_rms"].to_numpy(dtype=float),
                                    runs["seed"].to_numpy())
            curve.insert(0, "architecture", arch.name)
            curve.insert(0, "plant_seed", plant_value(plant))
            parts.append(curve)
    if not parts:
        return pd.DataFrame(columns=list(COLUMNS))
    table = pd.concat(parts, ignore_index=True)
    table["plant_seed"] = table["plant_seed"].astype("Int64")
    return table


def shown_n(m: int, paper_n: int) -> list[int]:
    """The N a sentence quotes: 1, 10, 100, ... below ``m``, the paper's N, and ``m``."""
    at = [10 ** k for k in range(int(math.log10(m)) + 1) if 10 ** k < m]
    return sorted({*at, *([paper_n] if paper_n <= m else []), m})


def _pct(value: float) -> str:
    return f"{abs(value):.1f} % {'lower' if value >= 0 else 'higher'}"


def _papers(n: int, paper_n: int) -> str:
    return " (the paper's)" if n == paper_n else ""


def _of_plant(curve: pd.DataFrame, plant: int) -> pd.DataFrame:
    return curve[curve["plant_seed"].fillna(-1).astype(np.int64) == plant]


def best_of_n_lines(study: Study, curve: pd.DataFrame, paper_n: int) -> list[str]:
    """Sentences on the first plant draw's curve: per architecture that finished a run, the
    expected best J and its run's ‖e_rms‖ at N = 1, 10, ..., M; then, per network the ResNet
    is compared with, the decrease of the expected ‖e_rms‖ of the best-J run at those N and
    from which N on the ResNet's stays the lower."""
    names = labels(study)
    mine = _of_plant(curve, study_plants(study)[0])
    by_arch = {a: c.set_index("N") for a, c in mine.groupby("architecture", sort=False)}
    lines = []
    for name, c in by_arch.items():
        m = len(c)
        if c["expected_best_cost"].isna().all():
            continue
        at = shown_n(m, paper_n)
        values = "; ".join(
            f"N = {n}{_papers(n, paper_n)}: J {c.at[n, 'expected_best_cost']:.3f}, "
            f"‖e_rms‖ {c.at[n, 'expected_e_rms_of_best']:.3f}" for n in at)
        drop = c.at[1, "expected_e_rms_of_best"] - c.at[m, "expected_e_rms_of_best"]
        drop_pct = 100 * drop / c.at[1, "expected_e_rms_of_best"]
        diverged = c.at[1, "p_best_diverged"]
        # The least J need not have the least error: its ‖e_rms‖ may be above a single run's.
        lines.append(
            f"Best of N, {names[name]} (its {m} stored runs; the expected best-J run of N "
            f"drawn from them, given that one finished): {values}. The best of all {m} has "
            f"an ‖e_rms‖ {abs(drop_pct):.1f} % {'below' if drop_pct >= 0 else 'above'} a "
            "single run's expected"
            + (f"; {100 * diverged:.1f} % of single runs diverged" if diverged > 0 else "")
            + ".")
    pair = versus(study)
    if pair is None or pair[0] not in by_arch:
        return lines
    ours = by_arch[pair[0]]["expected_e_rms_of_best"]
    for other in pair[1]:
        if other not in by_arch or by_arch[other]["expected_best_cost"].isna().all():
            continue
        theirs = by_arch[other]["expected_e_rms_of_best"]
        m = min(len(ours), len(theirs))
        decrease = 100 * (theirs.loc[1:m] - ours.loc[1:m]) / theirs.loc[1:m]
        lower = (ours.loc[1:m] < theirs.loc[1:m]).to_numpy()
        losing = np.flatnonzero(~lower)
        since = ("the lower at every N from 1 (one run of each gives the ranking)"
                 if not len(losing) else
                 f"the lower from N = {losing[-1] + 2} on" if losing[-1] + 1 < m else
                 f"not the lower at N = {m}")
        at = ", ".join(f"{_pct(decrease.loc[n])} at N = {n}" for n in shown_n(m, paper_n))
        lines.append(
            f"Best of N, ResNet vs {names[other]}: the expected ‖e_rms‖ of the best-J run of N "
            f"is, for the ResNet, {at}; it is {since}.")
    return lines


def best_of_n_figure(study: Study, curve: pd.DataFrame, paper_n: int, title: str) -> Figure:
    """Against N (logarithmic), per architecture that finished a run on the first plant
    draw: above, how far the expected best J of N runs is below a single run's expected J
    (how optimistic the best of N is); below, the expected ‖e_rms‖ of that best-J run (the
    ranking at each N). The paper's N is marked where it is within the stored runs."""
    names = labels(study)
    styles = figures.styles(study)
    mine = _of_plant(curve, study_plants(study)[0])
    with plt.rc_context(figures.RC):
        fig, axes = figures.new_figure(2, 1, sharex=True)
        top, bottom = axes[0, 0], axes[1, 0]
        largest = 1
        for name, c in mine.groupby("architecture", sort=False):
            if c["expected_best_cost"].isna().all():
                continue
            m = len(c)
            largest = max(largest, m)
            # about 400 values of N, evenly on the log axis
            at = np.unique(np.round(np.logspace(0, math.log10(m), 400)).astype(int)) - 1
            n = c["N"].to_numpy()[at]
            cost = c["expected_best_cost"].to_numpy()
            diverged = int(round(c["p_best_diverged"].iloc[0] * m))
            label = names[name] + (f" ({diverged} of {m} runs diverged)" if diverged else "")
            kw = {"color": styles[name].color, "linestyle": styles[name].linestyle}
            top.plot(n, 100 * (1 - cost[at] / cost[0]), label=label, **kw)
            bottom.plot(n, c["expected_e_rms_of_best"].to_numpy()[at], **kw)
        if paper_n <= largest:
            for ax in (top, bottom):
                ax.axvline(paper_n, color="#555555", linestyle=(0, (1, 2)), linewidth=1.0,
                           label=f"the paper's N = {paper_n:,}" if ax is top else None)
        bottom.set_xscale("log")
        bottom.set_xlim(1, 1.25 * largest)  # room for the mark at N = all runs
        ticks = shown_n(largest, paper_n)
        bottom.set_xticks(ticks, [f"{t:,}" for t in ticks])
        bottom.minorticks_off()
        bottom.set_xlabel("N, runs drawn from the stored ones (the best-J run of them)")
        top.set_ylabel("% below one run's")
        top.set_title("expected best J of N runs", loc="left", fontsize=9.5)
        bottom.set_ylabel(r"$\|e_{\mathrm{rms}}\|$")
        bottom.set_title("expected ‖e_rms‖ of that run", loc="left", fontsize=9.5)
        handles, texts = top.get_legend_handles_labels()
        fig.legend(handles, texts, loc="outside lower center", ncols=2, frameon=False,
                   fontsize=8.5)
        fig.suptitle(title, fontsize=11)
    return fig


def best_of_n_caption(study: Study, paper_n: int, curve: pd.DataFrame) -> str:
    """The figure's caption (where the paper's N is, what the curves are given)."""
    m = int(curve.groupby("architecture").size().max()) if len(curve) else 0
    where = (f"the dotted line marks the paper's N = {paper_n:,}" if paper_n <= m else
             f"the paper's N = {paper_n:,} is beyond this study's {m} runs")
    return ("The best-J run of N runs drawn without replacement from the stored runs, "
            "against N (exact, from the sorted runs; given that one of the N finished, an "
            "architecture that diverged in every run has no curve): above, how far its "
            "expected J is below a single run's expected J, in %; below, its expected "
            f"‖e_rms‖; {where}. best_of_n.csv has every N and architecture"
            + (" and every plant draw; the figure shows the first" if
               len(study.plant.plant_seeds()) > 1 else "") + ".")
