"""The best-of-N curve: what the best-J run of N runs is worth, for N = 1 to all stored runs.

Table I shows each architecture's best-J run of its M stored runs, and the paper its best of
its N runs (:func:`~.reference.paper_runs`): an optimistic statistic that improves with N.
:func:`best_of_n_curve` gives, exactly from the sorted sample, the expected J of the best-J
run of N runs drawn without replacement from the M stored, the expected ‖e_rms‖ of that run
and the probability that every one of the N diverged: with the runs sorted by J (ties by
seed, as Table I breaks them; diverged runs last), the best of N is the i-th with probability
C(M − i, N − 1) / C(M, N), a product of exact ratios from N to N + 1. :func:`best_of_n_table`
is its CSV (``best_of_n.csv``), :func:`best_of_n_claims` its claims (how optimistic the
best of N is, from how many runs the ResNet's lead holds), :func:`best_of_n_figure` its
figure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from resnet_mc.pipeline.report import figures
from resnet_mc.pipeline.report.claims import Claim
from resnet_mc.pipeline.report.selection import labels, plant_keys, plant_value, study_plants
from resnet_mc.pipeline.report.statistics import direction, versus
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
    cost, e_rms = cost[:finished], e_rms[:finished]
    best = np.full((m, 2), math.nan)
    # P(all N diverged) = C(D, N) / C(M, N) = prod over k < N of (D - k) / (M - k); a
    # cumulative product is sequential, so it is the same on every host
    k = np.arange(m, dtype=float)
    p_diverged = np.cumprod(np.maximum(m - finished - k, 0.0) / (m - k))
    # w[i - 1] = P(the best of N is the i-th) = C(M - i, N - 1) / C(M, N): 1/M at N = 1, and
    # from N to N + 1 times (M - i - N + 1)(N + 1) / (N (M - N)) (0 once M - i < N), so
    # that each weight is a product of at most M exact ratios (no cancellation)
    after = (m - np.arange(1, m + 1, dtype=float) + 1)[:finished]
    w = np.full(finished, 1.0 / m)
    for n in range(1, m + 1):
        support = min(finished, m - n + 1)  # w is 0 beyond: the best of N is among these
        if n > 1:
            w[:support] *= np.maximum(after[:support] - (n - 1), 0.0) * (
                n / ((n - 1) * (m - n + 1)))
        total, *sums = pairwise_sum(np.stack([w[:support], w[:support] * cost[:support],
                                              w[:support] * e_rms[:support]]))
        if total > 0:  # P(one of the N finished), summed: no cancellation in 1 - p
            best[n - 1] = [sums[0] / total, sums[1] / total]
    return pd.DataFrame({"N": np.arange(1, m + 1), "expected_best_cost": best[:, 0],
                         "expected_e_rms_of_best": best[:, 1],
                         "p_best_diverged": p_diverged})


def pairwise_sum(values: np.ndarray) -> np.ndarray:
    """The sum along the last axis of ``values`` in a fixed order: padded with zeros to a
    power of two, the second half added to the first, elementwise, until one is left.

    numpy's own sums and dot products group their terms by the machine's SIMD width and
    BLAS kernel, so their last digit depends on the host; an elementwise addition is the
    same everywhere, and so is this sum of them (a pairwise sum: a relative error of order
    log2(n) times the float64 epsilon, as numpy's).
    """
    values = np.asarray(values, dtype=float)
    width = 1 << max(values.shape[-1] - 1, 0).bit_length()
    tree = np.zeros((*values.shape[:-1], width))
    tree[..., :values.shape[-1]] = values
    while width > 1:
        width //= 2
        tree[..., :width] += tree[..., width:2 * width]
    return tree[..., 0]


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


def best_of_n_claims(study: Study, curve: pd.DataFrame, paper_n: int) -> list[Claim]:
    """The claims on the first plant draw's curve (kind ``best-of-n``): per architecture that
    finished a run, the expected best J and its run's ‖e_rms‖ at N = 1, 10, ..., M and how far
    the best of all M lies below a single run's expected ‖e_rms‖ (its base); then, for the
    subject against each other network, the decrease of the expected ‖e_rms‖ of the best-J run
    at those N and from which N on the subject's stays the lower. Rendered by
    :func:`render_best_of_n`."""
    names = labels(study)
    plants = study_plants(study)
    mine = _of_plant(curve, plants[0])
    by_arch = {a: c.set_index("N") for a, c in mine.groupby("architecture", sort=False)}
    base = {"study": study.name, "statistic": "best-of-n", "metric": "e_rms", "unit": "run",
            "plant_seed": plant_value(plants[0]) if len(plants) > 1 else None}
    claims = []
    for name, c in by_arch.items():
        m = len(c)
        if c["expected_best_cost"].isna().all():
            continue
        e_rms = c["expected_e_rms_of_best"]
        one, best = float(e_rms.at[1]), float(e_rms.at[m])
        at = [[n, float(c.at[n, "expected_best_cost"]), float(e_rms.at[n])]
              for n in shown_n(m, paper_n)]
        claims.append(Claim(
            "best-of-n", **base, subject=name, subject_label=names[name], subject_value=best,
            other="single run", other_value=one, value=100 * (one - best) / one,
            base="single run", direction=direction(best, one), n=m,
            extra={"at": at, "paper_n": paper_n,
                   "p_diverged": float(c.at[1, "p_best_diverged"])}))
    pair = versus(study)
    if pair is None or pair[0] not in by_arch:
        return claims
    ours = by_arch[pair[0]]["expected_e_rms_of_best"]
    for other in pair[1]:
        if other not in by_arch or by_arch[other]["expected_best_cost"].isna().all():
            continue
        theirs = by_arch[other]["expected_e_rms_of_best"]
        m = min(len(ours), len(theirs))
        decrease = 100 * (theirs.loc[1:m] - ours.loc[1:m]) / theirs.loc[1:m]
        losing = np.flatnonzero(~(ours.loc[1:m] < theirs.loc[1:m]).to_numpy())
        lower_from = (1 if not len(losing) else
                      int(losing[-1] + 2) if losing[-1] + 1 < m else None)
        claims.append(Claim(
            "best-of-n", **base, counts="pair", subject=pair[0], subject_label=names[pair[0]],
            other=other, other_label=names[other], subject_value=float(ours.loc[m]),
            other_value=float(theirs.loc[m]), value=float(decrease.loc[m]), base=other,
            direction=direction(float(ours.loc[m]), float(theirs.loc[m])), n=m,
            extra={"at": [[n, float(decrease.loc[n])] for n in shown_n(m, paper_n)],
                   "lower_from": lower_from}))
    return claims


def render_best_of_n(c: Claim) -> str:
    """The sentence of a ``best-of-n`` claim of :func:`best_of_n_claims`."""
    paper_n, m = c.extra.get("paper_n"), int(c.n)
    if c.counts == "pair":
        at = ", ".join(f"{_pct(v)} at N = {n}" for n, v in c.extra["at"])
        since = c.extra["lower_from"]
        since = ("the lower at every N from 1 (one run of each gives the ranking)"
                 if since == 1 else f"the lower from N = {since} on" if since is not None
                 else f"not the lower at N = {m}")
        return (f"Best of N, {c.subject_label} vs {c.other_label}: the expected ‖e_rms‖ of the "
                f"best-J run of N is, for {c.subject_label}, {at}; it is {since}.")
    values = "; ".join(f"N = {n}{_papers(n, paper_n)}: J {j:.3f}, ‖e_rms‖ {e:.3f}"
                       for n, j, e in c.extra["at"])
    diverged = c.extra.get("p_diverged", 0.0)
    # The least J need not have the least error: its ‖e_rms‖ may be above a single run's.
    return (f"Best of N, {c.subject_label} (its {m} stored runs; the expected best-J run of N "
            f"drawn from them, given that one finished): {values}. The best of all {m} has an "
            f"‖e_rms‖ {abs(c.value):.1f} % {'below' if c.value >= 0 else 'above'} a single "
            "run's expected"
            + (f"; {100 * diverged:.1f} % of single runs diverged" if diverged > 0 else "")
            + ".")


@dataclass(frozen=True)
class Drawn:
    """What ``fig7-best-of-n`` draws, from which its caption is written: one curve per
    architecture and plant draw where the architecture finished a run there."""

    #: (architecture, plant key, its curve) in study order, then plant order.
    curves: list[tuple[str, int, pd.DataFrame]]
    #: The study's plant keys (-1: a plant from a file).
    plants: list[int]
    #: The architectures with no curve on some plant draw: on how many (every run diverged).
    absent: dict[str, int]
    #: The paper's N, marked where it is within the runs of a curve.
    paper_n: int

    @property
    def largest(self) -> int:
        """The most runs of one curve (the end of the N axis)."""
        return max((len(c) for _, _, c in self.curves), default=1)

    @property
    def paper_marked(self) -> bool:
        return self.paper_n <= self.largest


def drawn(study: Study, curve: pd.DataFrame, paper_n: int) -> Drawn:
    """The curves of ``best_of_n.csv`` (``curve``) the figure draws: every plant draw's."""
    plants = study_plants(study)
    keys = curve["plant_seed"].fillna(-1).astype(np.int64)
    curves, absent = [], {}
    for arch in study.architectures:
        for plant in plants:
            c = curve[(keys == plant) & (curve["architecture"] == arch.name)]
            if not len(c):
                continue
            if c["expected_best_cost"].isna().all():
                absent[arch.name] = absent.get(arch.name, 0) + 1
            else:
                curves.append((arch.name, plant, c))
    return Drawn(curves, plants, absent, paper_n)


def best_of_n_figure(study: Study, curve: pd.DataFrame, paper_n: int, title: str) -> Figure:
    """Against N (logarithmic), per architecture and plant draw where it finished a run:
    above, how far the expected best J of N runs is below a single run's expected J (how
    optimistic the best of N is); below, the expected ‖e_rms‖ of that best-J run (the
    ranking at each N). Over several plant draws each architecture is a family of thin
    lines in its colour and dashes, one key entry each. The paper's N is marked where it is
    within the runs of a curve (:class:`Drawn`, which the caption reads too)."""
    plan = drawn(study, curve, paper_n)
    names = labels(study)
    styles = figures.styles(study)
    family = len(plan.plants) > 1
    with plt.rc_context(figures.RC):
        fig, axes = figures.new_figure(2, 1, sharex=True)
        top, bottom = axes[0, 0], axes[1, 0]
        keyed: set[str] = set()
        for name, _, c in plan.curves:
            m = len(c)
            # about 400 values of N, evenly on the log axis
            at = np.unique(np.round(np.logspace(0, math.log10(m), 400)).astype(int)) - 1
            n = c["N"].to_numpy()[at]
            cost = c["expected_best_cost"].to_numpy()
            kw = {"color": styles[name].color, "linestyle": styles[name].linestyle}
            if family:
                kw.update(linewidth=0.9, alpha=0.6)
            label = None
            if name not in keyed:
                keyed.add(name)
                label = _key(names[name], c, m, plan.absent.get(name, 0), len(plan.plants))
            top.plot(n, 100 * (1 - cost[at] / cost[0]), label=label, **kw)
            bottom.plot(n, c["expected_e_rms_of_best"].to_numpy()[at], **kw)
        if plan.paper_marked:
            for ax in (top, bottom):
                ax.axvline(paper_n, color=figures.PAPER.color, linestyle=(0, (1, 2)), linewidth=1.0,
                           label=f"the paper's N = {paper_n:,}" if ax is top else None)
        bottom.set_xscale("log")
        bottom.set_xlim(1, 1.25 * plan.largest)  # room for the mark at N = all runs
        ticks = shown_n(plan.largest, paper_n)
        bottom.set_xticks(ticks, [f"{t:,}" for t in ticks])
        bottom.minorticks_off()
        bottom.set_xlabel("N, runs drawn from the stored ones (the best-J run of them)")
        top.set_ylabel("% below one run's")
        top.set_title("expected best J of N runs", loc="left", fontsize=9.5)
        bottom.set_ylabel(r"$\|e_{\mathrm{rms}}\|$")
        bottom.set_title("expected ‖e_rms‖ of that run", loc="left", fontsize=9.5)
        handles, texts = top.get_legend_handles_labels()
        key = fig.legend(handles, texts, loc="outside lower center", ncols=2, frameon=False,
                         fontsize=8.5)
        for line in key.get_lines():  # the key in full, not as faint as a family's lines
            line.set_alpha(1.0)
            line.set_linewidth(max(line.get_linewidth(), 1.5))
        fig.suptitle(title, fontsize=11)
    return fig


def _key(name: str, c: pd.DataFrame, m: int, absent: int, plants: int) -> str:
    """An architecture's key entry: its diverged runs (one plant draw) or on how many of
    the plant draws it has a curve."""
    if plants == 1:
        diverged = int(round(c["p_best_diverged"].iloc[0] * m))
        return name + (f" ({diverged} of {m} runs diverged)" if diverged else "")
    return name + (f" ({plants - absent} of {plants} plant draws)" if absent else "")


def _plant_words(plants: list[int]) -> str:
    seeds = sorted(plants)
    if seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"plant seeds {seeds[0]} to {seeds[-1]}"
    return "plant seeds " + ", ".join(map(str, seeds))


def best_of_n_caption(study: Study, paper_n: int, curve: pd.DataFrame) -> str:
    """The figure's caption, read off what :func:`best_of_n_figure` draws (:func:`drawn`):
    which curves, which are missing and why, and whether the paper's N is marked."""
    plan = drawn(study, curve, paper_n)
    names = labels(study)
    count = len(plan.plants)
    per = " per plant draw" if count > 1 else ""
    where = (f"the dotted line marks the paper's N = {paper_n:,}" if plan.paper_marked else
             f"the paper's N = {paper_n:,} is beyond this study's {plan.largest:,} runs{per}")
    drawn_names = {name for name, _, _ in plan.curves}
    gone = [names[a.name] for a in study.architectures
            if a.name in plan.absent and a.name not in drawn_names]
    some = [f"{names[a]} on {k}" for a, k in plan.absent.items() if a in drawn_names]
    parts = ["The best-J run of N runs drawn without replacement from the stored runs"
             + (" of one plant draw" if count > 1 else "") + ", against N (exact, from the "
             "sorted runs, given that one of the N finished): above, how far its expected J "
             "is below a single run's expected J, in %; below, its expected ‖e_rms‖"]
    if count > 1:
        parts.append(f"one curve per architecture and plant draw (all {count}, "
                     f"{_plant_words(plan.plants)}), in the architecture's colour")
    if gone:
        parts.append(f"{_join(gone)} diverged in every run"
                     + (" on every plant draw" if count > 1 else "")
                     + (" and has no curve" if len(gone) == 1 else " and have no curves"))
    if some:
        parts.append(f"no curve where an architecture diverged in every run ({_join(some)} "
                     "plant draws)")
    parts.append(where)
    return ("; ".join(parts) + ". best_of_n.csv has every N"
            + (", architecture and plant draw." if count > 1 else " and architecture."))


def _join(items: list[str]) -> str:
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]
