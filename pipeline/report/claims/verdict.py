"""The verdict a report opens with: at most :data:`VERDICT_LINES` of its claims
(:func:`verdict`), chosen by what they say about the study's declared roles
(:mod:`resnet_mc.pipeline.study.roles`), never by their order in the report.

First what the report is about, the subject against the comparator on ‖e_rms‖ (a decrease,
a median decrease over plant draws, why none can be computed, or where the advantage holds;
best-J runs before median runs); then whether the comparator or the subject diverged or kept
the loop bounded, the chance that a run of the subject is lower, and the bound on its ‖e(t)‖;
then the subject against each other network on ‖e_rms‖ (a decrease before why none can be
computed). Only the claims about the whole study count (not one grid
point's, not one plant draw's of several), and design statements (what was run) are none.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from resnet_mc.pipeline.report.claims.records import Claim, from_record
from resnet_mc.pipeline.study.roles import Roles

#: The most lines of a verdict.
VERDICT_LINES = 5

_STATISTIC = {"best": 0, "median": 1}
_PAIR_KINDS = ("decrease", "median-decrease", "no-comparison")
_PAIR_COUNTS = ("advantage", "lower", "at-least-paper")


def _rank(c: Claim, roles: Roles, others: Mapping[str, int]) -> tuple[int, ...] | None:
    """Where ``c`` stands in the verdict (lower first); None if it is not a verdict line."""
    if c.point or c.kind in ("design", "best-of-n", "share"):
        return None
    statistic = _STATISTIC.get(c.statistic or "", 2)
    about_subject = c.subject is not None and c.subject == roles.subject
    vs_comparator = c.other is not None and c.other == roles.comparator
    e_rms = c.metric in ("e_rms", None)
    pair = c.kind in _PAIR_KINDS or (c.kind == "count" and c.counts in _PAIR_COUNTS)
    if about_subject and vs_comparator and pair and e_rms:
        return (0, statistic, _PAIR_COUNTS.index(c.counts) if c.kind == "count" else 0)
    if c.kind == "divergence" and c.subject in (roles.comparator, roles.subject):
        return (1, 0, 0)
    if c.kind == "count" and c.counts in ("all-diverged", "other-diverged") and \
            (c.subject == roles.comparator or (about_subject and vs_comparator)):
        return (1, 0, 1)
    if c.kind == "count" and c.counts == "finished" and about_subject:
        return (1, 1, 0)
    if c.kind == "probability" and about_subject and vs_comparator and e_rms:
        return (1, 2, 0)
    if c.kind == "bound" and about_subject:
        return (1, 3, 0)
    if about_subject and c.kind in _PAIR_KINDS and c.metric == "e_rms" and c.other:
        # a number before why there is none
        return (2, c.kind == "no-comparison", others.get(c.other, len(others)), statistic)
    return None


def verdict(claims: Iterable[Claim | Mapping[str, Any]], roles: Roles,
            limit: int = VERDICT_LINES) -> list[Claim]:
    """The claims a report opens with, at most ``limit``, most telling first: of
    ``claims`` (records of ``claims.json`` or :class:`Claim`), ranked by what they say of
    ``roles`` (see the module's docstring); ties keep the report's order."""
    given = [c if isinstance(c, Claim) else from_record(c) for c in claims]
    if any(c.plant_seed is None for c in given):  # the claims over all plant draws
        given = [c for c in given if c.plant_seed is None]
    others = {name: i for i, name in enumerate(dict.fromkeys(
        c.other for c in given if c.other is not None))}
    ranked = [(rank, i, c) for i, c in enumerate(given)
              if (rank := _rank(c, roles, others)) is not None]
    chosen: list[Claim] = []
    for _, _, c in sorted(ranked, key=lambda r: (r[0], r[1])):
        if len(chosen) == limit:
            break
        if c.kind in _PAIR_KINDS and c.statistic == "median" and c.other != roles.comparator:
            continue  # a network beyond the comparator: its best-J run suffices
        chosen.append(c)
    return chosen


__all__ = ["VERDICT_LINES", "verdict"]
