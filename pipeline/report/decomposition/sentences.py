"""The decomposition's sentences (:mod:`~.decomposition`): where the comparator diverged, which
step ends the divergence and what learning gives of the decrease from identity; where it
finished, what part of the ResNet's decrease of ‖e_rms‖ learning gives; and the few formats
of a share that its sentences and tables (:mod:`~.decomposition_report`) write.

:func:`decomposition_sentences` says it in detail at each grid point at the paper's settings
(or a study's one point) and compactly at every other grid point; every number in it is a
column of ``decomposition_spread.csv``. Each sentence is a claim (:mod:`~.claims`, kind
``share``) that holds the row of ``decomposition_spread.csv`` it speaks of; :func:`render_share`
writes it (the one renderer, :func:`~.claims.render`, calls it for that kind).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import pandas as pd

from resnet_mc.pipeline.report.claims import Claim
from resnet_mc.pipeline.report.decomposition.steps import STEPS, Roles
from resnet_mc.pipeline.report.reference import Reference
from resnet_mc.pipeline.report.sweep.grid import BAND, point_text, show
from resnet_mc.pipeline.study import GridPoint, Study

#: How the sentences and tables name a statistic's runs.
RUNS = {"best": "the best-J run", "median": "the median run"}


def percent(share: float) -> str:
    """A fraction in whole percent: ``12 %``."""
    return f"{round(100 * share)} %"  # an int: never "-0 %"


def fine_percent(share: float) -> str:
    """A fraction in percent to one decimal, or to one significant digit where that would
    show 0.0: ``92.2 %``, ``-0.01 %``."""
    value = 100 * share
    if value == 0 or abs(value) >= 0.05:
        return f"{value:.1f} %"
    return f"{value:.1g} %"


def share_text(rec: Mapping[str, Any], column: str, *, band: bool = False,
               note: str = "") -> str:
    """A median over plant draws and its 10–90 % range: ``12 % (5 to 20 %)``; with
    ``band``, ``12 % (10–90 %: 5 to 20 %)``; ``note`` inside the brackets, after the range.
    Shares are fractions, ``total_pct`` and ``from_identity_pct`` percent."""
    scale = 0.01 if column.endswith("_pct") else 1.0
    median, low, high = (scale * rec[f"{column}_{q}"] for q in ("median", *(f"p{b}" for b in
                                                                          BAND)))
    if not math.isfinite(median):
        return "—"
    where = f"{BAND[0]}–{BAND[1]} %: " if band else ""
    return f"{percent(median)} ({where}{round(100 * low)} to {percent(high)}{note})"


def _where(study: Study, point: GridPoint, who: Roles) -> str:
    if point.values:
        return point_text(point)
    sigma_e = study.architecture(who.resnet).controller.sigma_e
    return f"this study's settings (σ_e = {show(sigma_e)})"


@dataclass(frozen=True)
class _Ends:
    """What the sentences need of the roles: whether the comparators are there."""

    dense: bool
    baseline: bool


def _against(rec: Mapping[str, Any], who: _Ends) -> str:
    """From which comparator the decrease is, in words."""
    if who.dense is None or rec["draws_vs_baseline"] == rec["draws"]:
        return ("from the controller without a network (`none`"
                + ("; the fully-connected DNN diverged)" if who.dense else ")"))
    if rec["draws_vs_baseline"]:
        return (f"from the fully-connected DNN (from `none` on "
                f"{_draws(rec['draws_vs_baseline'])}, where the DNN's run diverged)")
    return "from the fully-connected DNN"


def _at_paper(reference: Reference, point: GridPoint) -> bool:
    """The point is at the paper's settings (of the swept ones that the paper gives)."""
    return all(reference.settings.get(k, v) == v for k, v in point.values)


def _headline(where: str, rec: Mapping[str, Any], who: _Ends) -> str:
    at = f"At {where}, on {RUNS[rec['statistic']]}"
    if not rec["draws_split"]:
        return (f"{at}, the ResNet's decrease of ‖e_rms‖ cannot be split on "
                f"{'any of the ' if rec['draws'] > 1 else ''}{_draws(rec['draws'])} "
                f"({rec['not_split']}).")
    others = f"; on the others: {rec['not_split']}" if rec["not_split"] else ""
    before = round(100 - 100 * rec["share_learning_median"])
    return (f"{at}, learning gives {share_text(rec, 'share_learning', band=True)} of the "
            f"ResNet's decrease of ‖e_rms‖ {_against(rec, who)}, so {before} % of it is there "
            f"before any weight adapts: the shortcut's feedback gives "
            f"{share_text(rec, 'share_feedback')}, the frozen initial weights "
            f"{share_text(rec, 'share_weights')} (medians over the {rec['draws_split']} of "
            f"{_draws(rec['draws'])} where every run compared finished and the ResNet's "
            f"‖e_rms‖ is lower{others}; the decrease itself is {share_text(rec, 'total_pct')} "
            f"of the comparator's ‖e_rms‖). Learning lowers ‖e_rms‖ on "
            f"{rec['learning_helps']} of {_draws(rec['draws'])}, the shortcut's feedback "
            f"on {rec['feedback_helps']}, the initial weights on {rec['weights_helps']}.")


#: How the divergence sentences name each step that ends it.
_ENDERS = {"feedback": "the shortcut's feedback alone", "weights": "the frozen initial weights",
           "learning": "learning"}


def _diverged(who: _Ends) -> str:
    """The comparators that diverged, in words (both, where the DNN falls back to none)."""
    if who.dense is None:
        return "`none`"
    return "the fully-connected DNN" + (" and `none`" if who.baseline else "")


def _draws(count: int) -> str:
    return f"{count} plant draw" + ("s" if count != 1 else "")


def _of(count: int, total: int) -> str:
    if count == total:
        return f"all {total} plant draws" if total > 1 else "its one plant draw"
    return f"{count} of the {_draws(total)}"


def _endings(rec: Mapping[str, Any]) -> list[tuple[str, int]]:
    """(what ends the divergence, on how many draws), in step order, the zero ones left out."""
    parts = [(_ENDERS[s], rec[f"ended_{s}"]) for s in STEPS]
    parts += [("nothing (the adaptive ResNet diverges too)", rec["ended_never"]),
              ("no runs stored", rec["ended_no_runs"])]
    return [(name, int(n)) for name, n in parts if n]


def _ended(rec: Mapping[str, Any]) -> str:
    """Which step ends the divergence, on how many of the draws where it diverged."""
    parts = _endings(rec)
    total = rec["draws_diverged"]
    first, count = parts[0]
    verb = "end" if first == _ENDERS["weights"] else "ends"
    said = [f"{first} {verb} the divergence on "
            + (("all of them" if total > 1 else "it") if count == total else f"{count} of them")]
    for k, (name, count) in enumerate(parts[1:], start=2):
        other = "the other " if k == len(parts) and count > 1 else ""
        said.append(f"{name} on {other}{count}")
    text = ", ".join(said)
    if not rec["ended_weights"] and rec["ended_learning"] + rec["ended_never"]:
        text += " (the frozen ResNet diverges where identity does)"
    return text


def _from_identity(rec: Mapping[str, Any]) -> str:
    """The decrease from identity to the ResNet and learning's share of it, in a sentence."""
    split, finished = rec["draws_from_identity"], rec["ended_feedback"]
    over = ((f"those {_draws(split)}" if split > 1 else "that one plant draw")
            if split == finished
            else f"the {split} of those {finished} plant draws where the frozen ResNet "
                 "finishes too and the ResNet's ‖e_rms‖ is lower")
    return (f"Where identity finishes, measured from identity's ‖e_rms‖ (not the "
            f"comparator's, which diverged), the adaptive ResNet lowers it by a median "
            f"{share_text(rec, 'from_identity_pct', band=True)}, learning giving "
            f"{fine_band(rec, 'from_identity_share_learning')} of that decrease and the "
            f"initial weights {fine_percent(rec['from_identity_share_weights_median'])} "
            f"({'medians over' if split > 1 else 'on'} {over}).")


def fine_band(rec: Mapping[str, Any], column: str, *, note: str = "",
               where: str = f"{BAND[0]}–{BAND[1]} %: ") -> str:
    """``100.0 % (10–90 %: 99.9 to 100.2 %)``: a share's median and band, to a decimal."""
    low, high = (fine_percent(rec[f"{column}_p{b}"]) for b in BAND)
    return (f"{fine_percent(rec[f'{column}_median'])} ({where}{low.removesuffix(' %')} to "
            f"{high}{note})")


def _divergence(where: str, rec: Mapping[str, Any], who: _Ends) -> str:
    """At one grid point and statistic: on how many draws the comparator diverged and which
    step ends it."""
    return (f"At {where}, on {RUNS[rec['statistic']]}, {_diverged(who)} diverge on "
            f"{_of(rec['draws_diverged'], rec['draws'])}; {_ended(rec)}.")


def _divergence_elsewhere(cells: list, never: list[str], statistic: str, who: _Ends) -> str:
    """The divergence at the other grid points, compactly, on one statistic's runs."""
    parts = [f"{where}: {r['draws_diverged']} of {r['draws']} (" + ", ".join(
        f"{name} {'ends it ' if not k else ''}on {n}" for k, (name, n) in enumerate(_endings(r)))
        + ")" for where, r in cells]
    if never:
        parts.append("on no plant draw at " + ", ".join(never))
    return (f"At the other grid points, on {RUNS[statistic]}, {_diverged(who)} diverge on "
            "(and which step ends the divergence on how many of them): "
            + "; ".join(parts) + ".")


def _identity_elsewhere(cells: list) -> str:
    return (
        "Where they diverge and identity finishes, learning gives this share of the "
        "ResNet's decrease of ‖e_rms‖ measured from identity's (median and "
        f"{BAND[0]}–{BAND[1]} % over plant draws; the decrease in percent of identity's "
        "‖e_rms‖): " + "; ".join(
            f"{where}: " + fine_band(
                r, "from_identity_share_learning", where="",
                note=f"; a {percent(r['from_identity_pct_median'] / 100)} decrease, on "
                     f"{_draws(r['draws_from_identity'])}") for where, r in cells) + ".")


def _shares_elsewhere(cells: list, statistic: str, head: bool) -> str:
    parts = [f"{where}: " + (
        share_text(r, "share_learning", note=f", on {r['draws_split']} of "
                                             f"{_draws(r['draws'])}")
        if r["draws_split"] else "not split on any plant draw") for where, r in cells]
    return (f"At the {'other ' if head else ''}grid points, on {RUNS[statistic]}, "
            "learning gives this share of the ResNet's decrease of ‖e_rms‖ (median "
            f"and {BAND[0]}–{BAND[1]} % over plant draws): " + "; ".join(parts) + ".")


def render_share(claim: Claim) -> str:
    """The sentence of a decomposition claim (kind ``share``), from its record alone."""
    e = _nan(claim.extra)
    who = _Ends(bool(e["dense"]), bool(e["baseline"]))
    if claim.counts == "headline":
        return _headline(e["at"], e["rec"], who)
    if claim.counts == "divergence":
        return _divergence(e["at"], e["rec"], who)
    if claim.counts == "from-identity":
        return _from_identity(e["rec"])
    if claim.counts == "divergence-elsewhere":
        return _divergence_elsewhere(e["cells"], e["never"], claim.statistic, who)
    if claim.counts == "identity-elsewhere":
        return _identity_elsewhere(e["cells"])
    return _shares_elsewhere(e["cells"], claim.statistic, bool(e["head"]))


def _nan(value: Any) -> Any:
    """A record read back from claims.json: null (a NaN there) is NaN again."""
    if isinstance(value, Mapping):
        return {k: _nan(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_nan(v) for v in value]
    return math.nan if value is None else value


def _record(rec: Mapping[str, Any]) -> dict[str, Any]:
    """A spread row as a claim holds it: plain numbers (ints as ints), no NaN."""
    out = {}
    for key, value in rec.items():
        if hasattr(value, "item"):
            value = value.item()
        if isinstance(value, float) and value.is_integer() and (
                key.startswith(("draws", "ended_")) or key.endswith(
                    ("_helps", "_compared", "_lower", "_divergence"))):
            value = int(value)
        out[str(key)] = value
    return out


def decomposition_sentences(study: Study, spread: pd.DataFrame, who: Roles,
                            reference: Reference) -> list[Claim]:
    """What the ResNet's decrease of ‖e_rms‖ comes from, as claims: in detail at each grid
    point at the paper's settings (or the study's one point), first where the comparator
    diverged (which step ends it, the split from identity), then learning's share where it
    finished (left out where it diverged on every draw: nothing is split there); then the
    same at every other grid point, compactly; every number from ``spread``, each claim
    holding the rows it speaks of."""
    rows = spread[spread["metric"] == "e_rms"].set_index(["point", "statistic"])
    points = study.grid_points()
    head = [p for p in points if _at_paper(reference, p)]
    ends = {"dense": who.dense is not None, "baseline": who.baseline is not None}
    base = {"study": study.name, "kind": "share", "metric": "e_rms", "subject": who.resnet,
            "other": who.dense or who.baseline, "unit": "plant draw"}
    claims: list[Claim] = []
    for point in head:
        at = {"point": point.as_dict() or None, "where": point_text(point) or None}
        for statistic in ("median", "best"):
            rec = _record(rows.loc[(point.index, statistic)].to_dict() | {"point": point.index,
                                                                          "statistic": statistic})
            extra = {**ends, "at": _where(study, point, who), "rec": rec}
            if rec["draws_diverged"]:
                claims.append(Claim(**base, **at, statistic=statistic, counts="divergence",
                                    value=rec["draws_diverged"], n=rec["draws"], extra=extra))
                if rec["draws_from_identity"]:
                    claims.append(Claim(
                        **base, **at, statistic=statistic, counts="from-identity",
                        value=rec["from_identity_share_learning_median"],
                        n=rec["draws_from_identity"], method="median over plant draws",
                        extra=extra))
            if rec["draws_split"] or rec["draws_diverged"] < rec["draws"]:
                claims.append(Claim(**base, **at, statistic=statistic, counts="headline",
                                    value=rec["share_learning_median"], n=rec["draws_split"],
                                    method="median over plant draws", extra=extra))
    others = [p for p in points if p not in head]
    for statistic in ("median", "best") if others else ():
        recs = [(point_text(p), _record(rows.loc[(p.index, statistic)].to_dict()
                                        | {"point": p.index, "statistic": statistic}))
                for p in others]
        diverged = [(w, r) for w, r in recs if r["draws_diverged"]]
        if diverged:
            never = [w for w, r in recs if not r["draws_diverged"]]
            claims.append(Claim(**base, statistic=statistic, counts="divergence-elsewhere",
                                value=sum(r["draws_diverged"] for _, r in diverged),
                                n=sum(r["draws"] for _, r in recs),
                                extra={**ends, "cells": diverged, "never": never}))
            split = [(w, r) for w, r in diverged if r["draws_from_identity"]]
            if split:
                claims.append(Claim(**base, statistic=statistic, counts="identity-elsewhere",
                                    value=sum(r["draws_from_identity"] for _, r in split),
                                    n=sum(r["draws"] for _, r in split),
                                    extra={**ends, "cells": split}))
        claims.append(Claim(**base, statistic=statistic, counts="shares-elsewhere",
                            value=sum(r["draws_split"] for _, r in recs),
                            n=sum(r["draws"] for _, r in recs),
                            extra={**ends, "cells": recs, "head": bool(head)}))
    return claims
