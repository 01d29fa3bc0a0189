"""The one renderer of claims: each :class:`~.records.Claim` as the sentence a report prints
(:func:`render`), from the record alone.

A decrease is worded against its ``base`` only, a tie is never called a decrease, and a
bound is printed as the record holds it, so a sentence cannot say more than its record.
The kinds ``share`` and ``best-of-n`` are written by the modules that build them
(:data:`_RENDERED_ELSEWHERE`).
"""

from __future__ import annotations

import importlib
import math
from typing import TYPE_CHECKING

from resnet_mc.pipeline.report.claims.records import BOUND_DIGITS, TOLERANCE
from resnet_mc.pipeline.report.metrics import METRIC_NAMES

if TYPE_CHECKING:
    from resnet_mc.pipeline.report.claims.records import Claim


#: How a statistic's runs are named.
RUNS = {"best": "best-J runs", "median": "median runs"}


def plural(count: int, unit: str) -> str:
    """``1 plant draw``, ``2 plant draws``, ``3 (grid point, plant draw) pairs``."""
    return f"{count} {unit}" + ("" if count == 1 else "s")


def _of(count: int, total: int, unit: str, over: str | None) -> str:
    """``3 of 10 plant draws``; with what they are, ``3 of the 8 plant draws where …``."""
    if over:
        return f"{count} of the {plural(total, unit)} {over}"
    return f"{count} of {plural(total, unit)}"


def _name(metric: str | None) -> str:
    return METRIC_NAMES.get(metric or "", metric or "")


def _where(c: Claim) -> str:
    return f"{c.where}: " if c.where else ""


def _cap(text: str) -> str:
    return text[:1].upper() + text[1:]


def _interval(c: Claim, digits: int, negate: bool = False) -> str:
    """`` (95 % CI 39.51 to 39.95 %)`` of ``value`` (or of its negation, an increase), or
    ``(range … over 4 plant draws)`` where the method cannot reach a level."""
    if c.interval is None or any(math.isnan(v) for v in c.interval):
        return ""
    low, high = c.interval
    if negate:
        low, high = -high, -low

    def end(v: float) -> str:  # -inf: in some resamples the subject's median diverged
        return ("−∞" if v < 0 else "∞") if math.isinf(v) else f"{v:.{digits}f}"

    span = f"{end(low)} to {end(high)} %"
    if c.level is None:
        return f" (range {span} over {plural(c.n or 0, c.unit or 'plant draw')})"
    over = " over plant draws" if c.kind == "median-decrease" else ""
    return f" ({100 * c.level:g} % CI{over} {span})"


def _pct(value: float) -> str:
    """``|value|`` to two decimals, or to one significant digit where that shows 0.00."""
    size = abs(value)
    return f"{size:.2f}" if size >= 0.005 or size == 0 else f"{size:.1g}"


def _decrease(c: Claim) -> str:
    """``s``'s metric against ``base``'s: which is lower, by how much of base's value."""
    first, second = ((c.subject_label, c.other_label) if c.base == c.other
                     else (c.other_label, c.subject_label))
    fv, sv = ((c.subject_value, c.other_value) if c.base == c.other
              else (c.other_value, c.subject_value))
    head = f"{_where(c)}{_cap(RUNS.get(c.statistic, c.statistic or ''))}: the {_name(c.metric)}"
    if c.direction == "equal":
        return (f"{head} of {first} ({fv:.3f}) equals that of {second} ({sv:.3f}) within a "
                f"relative {c.tolerance:g}.")
    # value is the decrease of the first from the base (second): positive = lower
    word = "lower" if c.value > 0 else "higher"
    paper = ("" if c.paper_value is None else
             f" (paper: {abs(c.paper_value):.2f} % {'lower' if c.paper_value > 0 else 'higher'})")
    return (f"{head} of {first} ({fv:.3f}) is {_pct(c.value)} % {word} than that of "
            f"{second} ({sv:.3f}){_interval(c, 2, negate=c.value < 0)}{paper}.")


def _median_decrease(c: Claim) -> str:
    """``σ_e = 5: median 58.5 % decrease (95 % CI …) of the best-J ‖e_rms‖ of A from that
    of B, over the 8 plant draws where both finished``; one draw: its value."""
    word = "decrease" if c.value >= 0 else "increase"
    band = c.extra.get("band")
    if band and c.value < 0:  # an increase: its band in the same sign as its interval
        band = (-band[1], -band[0])
    spread = ("" if c.n == 1 or not band or c.level is None else
              f" (10–90 % over the plant draws: {band[0]:.1f} to {band[1]:.1f} %)")
    size = (f"{abs(c.value):.1f} % {word}" if c.n == 1 else
            f"median {abs(c.value):.1f} % {word}{_interval(c, 1, negate=c.value < 0)}"
            f"{spread}")
    over = (f"on the one {c.unit}" if c.n == 1 else f"over the {plural(c.n, c.unit)}")
    paper = ("" if c.paper_value is None else
             f" (the paper's, on one plant draw: {c.paper_value:.2f} %)")
    runs = RUNS[c.statistic].removesuffix(" runs")
    text = (f"{size} of the {runs} {_name(c.metric)} of {c.subject_label} from that of "
            f"{c.other_label}, {over} {c.over}{paper}.")
    return f"{c.where}: {text}" if c.where else _cap(text)


#: What a count counts, by its statistic: the sentence before "on k of n …".
_COUNTS = {
    "lower": "the {runs} {metric} of {s} is lower than that of {o}",
    "higher": "the {runs} {metric} of {s} is higher than that of {o}",
    "equal": "the {runs} {metric} of {s} equals that of {o} within a relative {tol:g}",
    "advantage": "the ResNet's advantage holds ({s}'s best-J {metric} lower than {o}'s, or "
                 "{s} finished where {o} diverged in every run)",
    "other-diverged": "{o} diverged in every run while {s} finished",
    "subject-diverged": "{s} diverged in every run while {o} finished",
    "both-diverged": "both {s} and {o} diverged in every run",
    "at-least-paper": "the decrease of the {runs} {metric} of {s} from that of {o} is at "
                      "least the paper's {paper:.2f} %",
    "all-diverged": "{s} diverged in every run",
    "beats-baseline": "{s} beats {o} (best J lower, or a finished run where {o} diverged "
                      "in every run)",
}


def _count(c: Claim) -> str:
    k, n = int(c.value), int(c.n)
    if c.counts == "finished":
        did = "none" if k == 0 else f"{k}"
        return (f"{_where(c)}{c.subject_label} kept the loop bounded in {did} of its "
                f"{plural(n, 'run')}.")
    if c.counts == "plant-nonfinite":
        return (f"{_where(c)}{c.subject_label}: {k} of its {plural(n, 'run')} stopped at a "
                f"non-finite plant f(x) (status plant_nonfinite, median t "
                f"{c.subject_value:.3g} s): the plant returned NaN or ±inf at a finite state, a "
                "fault of the plant function, not a divergence.")
    if c.counts == "gain-singular":
        return (f"{_where(c)}{c.subject_label}: {k} of its {plural(n, 'run')} stopped at a "
                f"singular or non-finite input gain g(x, t) (status gain_singular, median t "
                f"{c.subject_value:.3g} s): u = g⁻¹ v has no solution there, a plant that is "
                "not fully actuated along the run, not a divergence.")
    if c.counts in ("below", "tie") and c.unit == "run":
        what = ("below" if c.counts == "below" else "equal to")
        tol = (f"by more than a relative {c.tolerance:g}" if c.counts == "below"
               else f"within a relative {c.tolerance:g}")
        return (f"{_where(c)}{c.subject_label}: J {what} that of {c.other_label} "
                f"({c.other_value:.3f}) {tol} in {k} of its {plural(n, 'run')}.")
    phrase = _COUNTS[c.counts].format(
        runs=RUNS.get(c.statistic or "best", "best-J runs").removesuffix(" runs"),
        metric=_name(c.metric), s=c.subject_label, o=c.other_label,
        tol=c.tolerance or TOLERANCE, paper=c.paper_value or math.nan)
    return f"{_where(c)}{phrase if c.where else _cap(phrase)} on {_of(k, n, c.unit, c.over)}."


def _bound(c: Claim) -> str:
    paper = ("" if c.other_value is None
             else f" (the paper's ultimate bound: {c.other_value:g})")
    return (f"{c.subject_label}, {c.run or 'best J'} (seed {c.seed}): ‖e(t)‖ stays below "
            f"{c.value:.{BOUND_DIGITS}f} over the second half of the horizon (its maximum "
            f"there: {c.subject_value:.{BOUND_DIGITS + 3}f}){paper}.")


def _divergence(c: Claim) -> str:
    text = (f"{_where(c)}{c.subject_label} diverged in every one of its "
            f"{plural(int(c.n), 'run')} (median time of divergence {c.value:.3g} s)")
    if c.other is not None and c.direction == "equal":
        text += f", at the same time as {c.other_label}"
    return text + "."


def _probability(c: Claim) -> str:
    n1, n2 = c.extra["subject_runs"], c.extra["other_runs"]
    return (f"{_where(c)}A run of {c.subject_label} has a lower {_name(c.metric)} than a run "
            f"of {c.other_label} with probability {c.value:.3f} (from the ranks of their "
            f"{n1} × {n2} pairs of runs; a diverged run counts as worse than every finished "
            "one, two diverged runs as a tie).")


#: Why a decrease is undefined (``reason``).
_REASONS = {
    "other-diverged": "{o} diverged in every one of its {on}, so it has no best run",
    "subject-diverged": "{s} diverged in every one of its {sn} while {o} finished "
                        "{of_} of its {on}",
    "both-diverged": "both diverged in every run",
    "median-diverged": "the median run of {which} diverged ({sd} of {sn} of {s} and {od} of "
                       "{on} of {o} diverged)",
    "no-runs": "no runs of {which} are stored",
    "never-both": "on no plant draw do both have one to compare",
}


def _no_comparison(c: Claim) -> str:
    e = c.extra
    if c.reason == "nothing-to-compare":
        return (f"No network to compare {c.subject_label or 'a ResNet'} with: the study's "
                f"architectures are {e['there']}.")
    reason = _REASONS[c.reason].format(
        s=c.subject_label, o=c.other_label, which=e.get("which", ""),
        sn=plural(int(e.get("subject_runs", 0)), "run"),
        on=plural(int(e.get("other_runs", 0)), "run"),
        sd=e.get("subject_diverged", 0), od=e.get("other_diverged", 0),
        of_=e.get("other_finished", 0))
    paper = ("" if c.paper_value is None else
             f" (the paper's decrease, {c.paper_value:.2f} %, is between two finished runs)")
    return (f"{_where(c)}{_cap(RUNS.get(c.statistic, ''))}: no decrease of {_name(c.metric)} "
            f"of {c.subject_label} from {c.other_label} can be computed: {reason}{paper}.")


def _design(c: Claim) -> str:
    e = c.extra
    if c.statistic == "paper":
        return (f"The paper's claim: the ResNet's {_name(c.metric)} is {c.value:.2f} % below "
                f"the fully-connected DNN's (best-J runs, one plant draw{e.get('settings', '')}).")
    return (f"This sweep: {plural(e['points'], 'grid point')} × "
            f"{plural(e['plants'], 'plant draw')} × {plural(e['seeds'], 'seed')} per "
            "architecture.")


_RENDER = {"decrease": _decrease, "median-decrease": _median_decrease, "count": _count,
           "bound": _bound, "divergence": _divergence, "probability": _probability,
           "no-comparison": _no_comparison, "design": _design}


#: Kinds whose sentences the module that builds them writes, imported when first rendered
#: (not above: those modules build their claims with this one).
_RENDERED_ELSEWHERE = {
    "share": ("resnet_mc.pipeline.report.decomposition.sentences", "render_share"),
    "best-of-n": ("resnet_mc.pipeline.report.table1.best_of_n", "render_best_of_n"),
}


def render(claim: Claim) -> str:
    """The sentence of ``claim``: the one way a report writes a statement."""
    if claim.kind in _RENDERED_ELSEWHERE:
        module, name = _RENDERED_ELSEWHERE[claim.kind]
        return getattr(importlib.import_module(module), name)(claim)
    return _RENDER[claim.kind](claim)


__all__ = ["RUNS", "plural", "render"]
