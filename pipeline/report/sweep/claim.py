"""What a sweep shows, as claims (:mod:`~.claims`), every number from the sweep's spreads:
the subject (the ResNet) against its comparator (the fully-connected DNN, the paper's pair).

:func:`sweep_claims` gives the verdict over the whole grid (on how many (grid point, plant
draw) pairs the subject's advantage holds, and of those how many by the comparator
diverging; on how many of the pairs where both finished the subject's ‖e_rms‖ is lower;
where it reaches the paper's decrease), then per grid point where each diverged, the
median decrease over the plant draws with its interval, and the same at the median runs.
The paper's claim and numbers appear only where ``reference`` has them (a study that
reproduces the paper); a user's study gets claims about its own architectures.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import pandas as pd

from resnet_mc.pipeline.report.claims import TOLERANCE, Claim
from resnet_mc.pipeline.report.reference import NO_REFERENCE, Reference
from resnet_mc.pipeline.report.selection import labels
from resnet_mc.pipeline.report.sweep.grid import BAND, point_text, show, symbol
from resnet_mc.pipeline.report.table1.sentences import interval_level, roles_of
from resnet_mc.pipeline.study import GridPoint, Study


def points_text(points: Sequence[GridPoint]) -> str:
    """Grid points in words: ``σ_e ∈ {1, 2, 5}`` for one swept key, else each point's."""
    if not points:
        return "no grid point"
    if len(points) == 1:
        return point_text(points[0])
    if len(points[0].values) == 1:
        key = points[0].values[0][0]
        return f"{symbol(key)} ∈ {{{', '.join(show(p.values[0][1]) for p in points)}}}"
    return "; ".join(point_text(p) for p in points)


def comparator_of(study: Study, others: Sequence[str]) -> str | None:
    """The network the subject is held against: the declared comparator, else the first
    other network (a study with no fully-connected DNN compares what it has)."""
    return study.roles.comparator or (others[0] if others else None)


def sweep_claims(study: Study, spread: pd.DataFrame, divergence: pd.DataFrame,
                 reference: Reference = NO_REFERENCE) -> list[Claim]:
    """What the sweep shows, the subject against its comparator: the verdict over the
    whole grid, then each grid point; every number from ``spread`` and ``divergence``,
    the paper's decrease and settings from ``reference`` (none for a user's study)."""
    who = roles_of(study)
    names = labels(study)
    subject = who.subject
    dense = comparator_of(study, who.others) if subject is not None else None
    n_plants = len(study.plant.plant_seeds())
    points = study.grid_points()
    # the paper's decrease only for a study that reproduces the paper, of the paper's pair
    paper_e = (reference.improvement.get("e_rms")
               if study.roles.reference is not None and dense == study.roles.comparator
               else None)
    claims: list[Claim] = []
    if paper_e is not None:
        settings = "".join(f", {symbol(k)} = {show(reference.settings[k])}"
                           for k in study.grid_columns if k in reference.settings)
        claims.append(Claim("design", study.name, statistic="paper", metric="e_rms",
                            value=paper_e, extra={"settings": settings}))
    claims.append(Claim("design", study.name, statistic="sweep", extra={
        "points": len(points), "plants": n_plants,
        "seeds": len(study.monte_carlo.seed_range())}))
    if dense is None or spread.empty:
        there = ", ".join(f"{names[a.name]} ({a.name})" for a in study.architectures)
        claims.append(Claim("no-comparison", study.name, subject=subject,
                            subject_label=names.get(subject, subject) if subject else None,
                            statistic="best", metric="e_rms", reason="nothing-to-compare",
                            extra={"there": there}))
        return claims
    pair = {"study": study.name, "subject": subject, "other": dense,
            "subject_label": names[subject], "other_label": names[dense]}
    fc = spread[spread["versus"] == dense]

    def rows(statistic: str, metric: str) -> list[dict[str, Any]]:
        return fc[(fc["statistic"] == statistic) & (fc["metric"] == metric)].to_dict("records")

    best_e, median_e, best_f = (rows("best", "e_rms"), rows("median", "e_rms"),
                                rows("best", "f_tilde_rms"))
    pairs = "(grid point, plant draw) pair"
    total = sum(r["plants"] for r in best_e)
    if not total:
        return claims + [Claim("no-comparison", **pair, statistic="best", metric="e_rms",
                               reason="no-runs", extra={"which": "either"})]

    def count(counts: str, recs: Sequence[Mapping[str, Any]], column: str, of: str,
              statistic: str = "best", over: str | None = None, **more: Any) -> Claim:
        return Claim("count", **pair, counts=counts, metric="e_rms", statistic=statistic,
                     value=sum(int(r[column]) for r in recs),
                     n=sum(int(r[of]) for r in recs), unit=pairs, over=over, **more)

    claims.append(count("advantage", best_e, "plants_advantage", "plants"))
    claims.append(count("other-diverged", best_e, "plants_other_diverged", "plants"))
    both = "where both finished"
    claims.append(count("lower", best_e, "plants_resnet_lower", "plants_compared", over=both,
                        direction="lower", tolerance=TOLERANCE))
    if paper_e is not None and any(r["plants_compared"] for r in best_e):
        claims.append(count("at-least-paper", best_e, "plants_at_least_paper",
                            "plants_compared", over=both, paper_value=paper_e))
    claims.append(count("lower", median_e, "plants_resnet_lower", "plants_compared",
                        statistic="median", over="where both median runs finished",
                        direction="lower", tolerance=TOLERANCE))
    for b, m, f in zip(best_e, median_e, best_f, strict=True):
        point = points[b["point"]]
        at = {"where": point_text(point), "point": point.as_dict()}
        div = divergence[divergence["point"] == b["point"]].set_index("architecture")
        for arch in (dense, subject, who.baseline):
            if arch is None or arch not in div.index or not div.loc[arch, "plants"]:
                continue
            claims.append(Claim("count", study.name, **at, counts="all-diverged",
                                subject=arch, subject_label=names[arch],
                                value=int(div.loc[arch, "plants_all_diverged"]),
                                n=int(div.loc[arch, "plants"]), unit="plant draw"))
        for rec, statistic, metric in ((b, "best", "e_rms"), (f, "best", "f_tilde_rms"),
                                       (m, "median", "e_rms")):
            if not rec["plants_compared"]:
                continue
            over = both if statistic == "best" else "where both median runs finished"
            claims.append(_median_decrease(pair, at, rec, statistic, metric, over))
            if metric == "e_rms":
                claims.append(Claim("count", **pair, **at, counts="lower", metric=metric,
                                    statistic=statistic, value=int(rec["plants_resnet_lower"]),
                                    n=int(rec["plants_compared"]), unit="plant draw",
                                    over=over, direction="lower", tolerance=TOLERANCE))
        if paper_e is not None and b["plants_compared"]:
            claims.append(Claim("count", **pair, **at, counts="at-least-paper",
                                metric="e_rms", statistic="best",
                                value=int(b["plants_at_least_paper"]),
                                n=int(b["plants_compared"]), unit="plant draw", over=both,
                                paper_value=paper_e))
        for counts, column in (("other-diverged", "plants_other_diverged"),
                               ("subject-diverged", "plants_resnet_diverged"),
                               ("both-diverged", "plants_both_diverged")):
            if b[column]:
                claims.append(Claim("count", **pair, **at, counts=counts, metric="e_rms",
                                    statistic="best", value=int(b[column]),
                                    n=int(b["plants"]), unit="plant draw"))
    return claims


def _median_decrease(pair: Mapping[str, Any], at: Mapping[str, Any], rec: Mapping[str, Any],
                     statistic: str, metric: str, over: str) -> Claim:
    """The median over plant draws of the decrease at one grid point, with its interval."""
    low, high = rec["median_pct_lo"], rec["median_pct_hi"]
    interval = ((float(low), float(high)) if rec["plants_compared"] > 1
                and math.isfinite(low) and math.isfinite(high) else None)
    level = interval_level(rec.get("median_pct_level", 0.95))
    return Claim("median-decrease", **pair, **at, metric=metric, statistic=statistic,
                 value=float(rec["median_pct"]), base=pair["other"], interval=interval,
                 level=level if interval else None,
                 method=(rec.get("median_pct_method", "percentile bootstrap over plant draws")
                         if interval else None),
                 n=int(rec["plants_compared"]), unit="plant draw", over=over,
                 extra={"band": [float(rec[f"p{BAND[0]}_pct"]), float(rec[f"p{BAND[1]}_pct"])]})


def claim_lines(study: Study, spread: pd.DataFrame, divergence: pd.DataFrame,
                reference: Reference = NO_REFERENCE) -> list[Claim]:
    """:func:`sweep_claims` (its items write themselves as their sentences)."""
    return sweep_claims(study, spread, divergence, reference)
