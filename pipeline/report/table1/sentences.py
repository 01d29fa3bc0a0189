"""What a plain study's data support, as claims (:mod:`~.claims`): the subject (the ResNet) vs
each other network and vs the baseline on one plant draw (:func:`comparison_claims`), and
over plant draws (:func:`robustness_claims`).

Only what the stored runs support: a decrease where both architectures have a finished run
(at the best-J runs, and at the median runs with its 95 % interval over the seeds), and
otherwise why none is defined and who diverged when; the chance that a run of the subject
has the lower ‖e_rms‖ (:mod:`~.uncertainty`); the baseline (``none``) every network must
beat, a run counting as below it only beyond :data:`~.claims.TOLERANCE`; a bound on ‖e(t)‖
that is true of the value it bounds. The paper's numbers appear only where ``reference``
has them (the study reproduces the paper). The sentences are the claims' :func:`render`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from resnet_mc.pipeline.report.claims import TOLERANCE, Claim, bound_above, direction
from resnet_mc.pipeline.report.metrics import IMPROVEMENT_METRICS
from resnet_mc.pipeline.report.reference import NO_REFERENCE, Reference
from resnet_mc.pipeline.report.selection import BestRun, labels, plant_keys
from resnet_mc.pipeline.report.statistics import improvements, versus
from resnet_mc.pipeline.report.uncertainty import comparison_intervals, median_intervals
from resnet_mc.pipeline.study import Study

#: The bootstrap of a median and of a decrease between medians (:mod:`~.uncertainty`).
SEED_METHOD = "percentile bootstrap over the seeds"


@dataclass(frozen=True)
class Roles:
    """Who a report compares: ``subject`` against each of ``others``, and ``baseline``."""

    subject: str | None
    others: tuple[str, ...]
    baseline: str | None


def roles_of(study: Study) -> Roles:
    """The study's declared roles (``study.roles``): its subject against the networks
    :func:`~.statistics.versus` gives (the comparator first), and its baseline."""
    pair = versus(study)
    return Roles(study.roles.subject, tuple(pair[1]) if pair else (), study.roles.baseline)


def comparison_claims(study: Study, rows: Sequence[BestRun], summary: pd.DataFrame,
                      frame: pd.DataFrame, reference: Reference = NO_REFERENCE,
                      plant_seed: int | None = None,
                      improvement: pd.DataFrame | None = None,
                      roles: Roles | None = None) -> list[Claim]:
    """The claims on one plant draw: subject vs each other network, vs the baseline, and
    the bound on ‖e(t)‖ of the runs shown under e-modification (or with a paper bound).

    ``improvement`` is :func:`~.uncertainty.comparison_intervals`' frame; without it, it is
    computed from ``summary`` and ``frame``. A study over several plant draws gets its
    plant draw in each claim (``plant_seed``, ``where``).
    """
    who = roles or roles_of(study)
    plants = study.plant.plant_seeds()
    plant = plants[0] if plant_seed is None else plant_seed
    multi = len(plants) > 1
    base = {"study": study.name, "plant_seed": plant if multi else None,
            "where": f"Plant seed {plant}" if multi else None}
    by_name = {r.architecture: r for r in rows
               if r.plant_seed == plant and r.selection == "best J"}
    if improvement is None:
        improvement = comparison_intervals(
            study, frame, improvements(study, rows, summary, reference),
            median_intervals(study, frame, summary, IMPROVEMENT_METRICS))
    claims: list[Claim] = []
    key = plant_keys(improvement) if len(improvement) else pd.Series(dtype="Int64")
    for other in who.others if who.subject is not None else ():
        mine = improvement[(improvement["versus"] == other)
                           & (key == (-1 if plant is None else plant))]
        claims += _versus(by_name[who.subject], by_name[other], mine, base)
    for r in by_name.values():
        if r.plant_nonfinite:  # a fault of the plant, counted apart from divergence
            claims.append(Claim("count", **base, subject=r.architecture, subject_label=r.label,
                                counts="plant-nonfinite", value=r.plant_nonfinite, n=r.runs,
                                subject_value=float(r.t_plant_nonfinite_median), unit="run"))
        if r.gain_singular:  # the input gain could not be inverted: not a divergence either
            claims.append(Claim("count", **base, subject=r.architecture, subject_label=r.label,
                                counts="gain-singular", value=r.gain_singular, n=r.runs,
                                subject_value=float(r.t_gain_singular_median), unit="run"))
    for r in by_name.values():
        if r.runs and r.every_run_diverged and r.architecture != who.baseline:
            claims.append(_diverged(r, by_name.get(who.baseline), base))
    if who.baseline is not None:
        claims += _baseline(by_name, by_name[who.baseline], frame, plant, base)
    for r in rows:
        if r.plant_seed == plant and r.seed is not None and (
                reference.ultimate_bound is not None
                or study.architecture(r.architecture).controller.adaptation != "gradient"):
            claims.append(Claim(
                "bound", **base, metric="e_tail_max", statistic="tail-max",
                subject=r.architecture, subject_label=r.label,
                subject_value=float(r.e_tail_max), value=bound_above(r.e_tail_max),
                other="paper" if reference.ultimate_bound is not None else None,
                other_value=reference.ultimate_bound,
                direction=(None if reference.ultimate_bound is None
                           else direction(r.e_tail_max, reference.ultimate_bound)),
                seed=r.seed, run=None if r.selection == "best J" else r.selection,
                unit="‖e‖"))
    return claims


def _pair(res: BestRun, other: BestRun, base: Mapping) -> dict:
    return dict(base, subject=res.architecture, other=other.architecture,
                subject_label=res.label, other_label=other.label)


def _versus(res: BestRun, other: BestRun, improvement: pd.DataFrame, base: Mapping
            ) -> list[Claim]:
    """The subject against one other network on one plant draw."""
    pair = _pair(res, other, base)
    sizes = {"subject_runs": res.runs, "other_runs": other.runs,
             "subject_diverged": res.diverged, "other_diverged": other.diverged,
             "other_finished": other.finished}
    if res.runs == 0 or other.runs == 0:
        which = " and ".join(r.label for r in (res, other) if r.runs == 0)
        return [Claim("no-comparison", **pair, statistic="best", metric="e_rms",
                      reason="no-runs", extra=sizes | {"which": which})]
    value = {(rec["statistic"], rec["metric"]): rec for rec in improvement.to_dict("records")}
    claims = []
    if res.seed is None or other.seed is None:
        reason = ("both-diverged" if res.seed is None and other.seed is None
                  else "subject-diverged" if res.seed is None else "other-diverged")
        paper = value.get(("best", "e_rms"), {}).get("paper_pct", math.nan)
        claims.append(Claim("no-comparison", **pair, statistic="best", metric="e_rms",
                            reason=reason, extra=sizes,
                            paper_value=float(paper) if math.isfinite(paper) else None))
        return claims + _p_lower(pair, res, other, value)
    for metric in ("e_rms", "f_tilde_rms", "u_rms"):
        rec = value[("best", metric)]
        claims.append(_decrease(pair, "best", metric, rec))
    for metric in ("e_rms", "f_tilde_rms"):
        rec = value.get(("median", metric))
        if rec is None:
            continue
        if math.isfinite(rec["improvement_pct"]):
            claims.append(_decrease(pair, "median", metric, rec, n=res.runs,
                                    extra={"other_runs": other.runs}))
        else:
            which = " and ".join(r.label for r, m in ((res, "resnet"), (other, "other"))
                                 if not math.isfinite(rec[m]))
            claims.append(Claim("no-comparison", **pair, statistic="median", metric=metric,
                                reason="median-diverged", extra=sizes | {"which": which}))
    return claims + _p_lower(pair, res, other, value)


def _p_lower(pair: Mapping, res: BestRun, other: BestRun, value: Mapping) -> list[Claim]:
    """The chance that a run of the subject has the lower ‖e_rms‖ (defined where one of
    them diverged in every run too: a diverged run is worse than every finished one)."""
    rec = value.get(("median", "e_rms"))
    if rec is None or not math.isfinite(rec.get("p_resnet_lower", math.nan)):
        return []
    return [Claim("probability", **pair, metric="e_rms", statistic="p-lower",
                  value=float(rec["p_resnet_lower"]), n=res.runs * other.runs,
                  method="Mann-Whitney U / (n1 n2), ties counting 1/2",
                  extra={"subject_runs": res.runs, "other_runs": other.runs})]


def _decrease(pair: Mapping, statistic: str, metric: str, rec: Mapping, n: int | None = None,
              extra: Mapping | None = None) -> Claim:
    """A decrease of ``metric`` from ``other``'s (the base) to ``subject``'s."""
    interval = level = method = None
    if statistic == "median":
        low, high = rec.get("improvement_lo", math.nan), rec.get("improvement_hi", math.nan)
        if not (math.isnan(low) or math.isnan(high)):  # an end may be -inf (diverged)
            interval = (float(low), float(high))
            level = interval_level(rec.get("improvement_level", 0.95))
            method = rec.get("improvement_method") or SEED_METHOD
            n = int(rec.get("improvement_n", n) if _finite(rec.get("improvement_n")) else n)
    paper = rec.get("paper_pct", math.nan)
    return Claim("decrease", **pair, metric=metric, statistic=statistic,
                 subject_value=float(rec["resnet"]), other_value=float(rec["other"]),
                 value=float(rec["improvement_pct"]), base=pair["other"],
                 direction=direction(rec["resnet"], rec["other"]), tolerance=TOLERANCE,
                 interval=interval, level=level, method=method, n=n, unit="%",
                 paper_value=float(paper) if math.isfinite(paper) else None,
                 extra=dict(extra or {}))


def _finite(value: object) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and math.isfinite(value)


def interval_level(value: object) -> float | None:
    """An interval's level as a claim holds it: None where it has none (a range)."""
    return float(value) if _finite(value) else None


def _diverged(r: BestRun, baseline: BestRun | None, base: Mapping) -> Claim:
    same = (baseline is not None and baseline.every_run_diverged and baseline is not r
            and direction(r.t_diverged_median, baseline.t_diverged_median) == "equal")
    return Claim("divergence", **base, subject=r.architecture, subject_label=r.label,
                 statistic="all-runs", value=float(r.t_diverged_median), n=r.runs, unit="s",
                 other=baseline.architecture if same else None,
                 other_label=baseline.label if same else None,
                 other_value=float(baseline.t_diverged_median) if same else None,
                 direction="equal" if same else None, tolerance=TOLERANCE if same else None)


def _baseline(by_name: Mapping[str, BestRun], none: BestRun, frame: pd.DataFrame,
              plant: int | None, base: Mapping) -> list[Claim]:
    """Each network against the baseline: kept the loop bounded where the baseline
    diverges; else its best J and how many of its runs have a J below the baseline's."""
    networks = [r for r in by_name.values()
                if r.architecture != none.architecture and r.kind != "none" and r.runs > 0]
    if none.runs == 0:
        return []
    claims: list[Claim] = []
    if none.seed is None:
        if none.every_run_diverged:  # else its plant-nonfinite count says why
            claims.append(_diverged(none, None, base))
        for r in networks:
            claims.append(Claim("count", **_pair(r, none, base), counts="finished",
                                value=r.finished, n=r.runs, unit="run"))
        return claims
    runs_of = frame.assign(_plant=plant_keys(frame))
    key = -1 if plant is None else plant
    for r in networks:
        pair = _pair(r, none, base)
        if r.seed is not None:
            claims.append(_decrease(pair, "best", "cost",
                                    {"resnet": r.cost, "other": none.cost,
                                     "improvement_pct": 100.0 * (none.cost - r.cost) / none.cost}))
        runs = runs_of[(runs_of["architecture"] == r.architecture) & (runs_of["_plant"] == key)]
        costs = runs.loc[runs["status"] == "ok", "cost"].to_numpy(dtype=float)
        ways = np.array([direction(c, none.cost) for c in costs])
        for statistic, way in (("below", "lower"), ("tie", "equal")):
            count = int((ways == way).sum())
            if statistic == "tie" and not count:
                continue
            claims.append(Claim("count", **pair, metric="cost", counts=statistic,
                                value=count, n=r.runs, unit="run", other_value=none.cost,
                                direction=way, tolerance=TOLERANCE))
    return claims


def robustness_claims(study: Study, architectures: pd.DataFrame, spread: pd.DataFrame,
                      improvement: pd.DataFrame, roles: Roles | None = None) -> list[Claim]:
    """Over the plant draws: where each architecture diverged in every run, and for the
    subject vs each other network the median decrease with its interval over the plant
    draws and on how many the subject's norm is lower (beyond the tolerance)."""
    n = len(study.plant.plant_seeds())
    names = labels(study)
    who = roles or roles_of(study)
    claims: list[Claim] = []
    for rec in architectures.to_dict("records"):
        if rec["plants_all_diverged"]:
            claims.append(Claim("count", study.name, subject=rec["architecture"],
                                subject_label=rec["label"], counts="all-diverged",
                                value=int(rec["plants_all_diverged"]), n=n,
                                unit="plant draw"))
    for rec in spread.to_dict("records"):
        if rec["metric"] not in ("e_rms", "f_tilde_rms"):
            continue
        other, statistic, metric = rec["versus"], rec["statistic"], rec["metric"]
        pair = {"study": study.name, "subject": who.subject, "other": other,
                "subject_label": names.get(who.subject, who.subject),
                "other_label": names.get(other, other)}
        mine = improvement[(improvement["versus"] == other)
                           & (improvement["statistic"] == statistic)
                           & (improvement["metric"] == metric)]
        both = mine[np.isfinite(mine["resnet"].to_numpy(dtype=float))
                    & np.isfinite(mine["other"].to_numpy(dtype=float))]
        over = ("where both have a finished run" if statistic == "best"
                else "where both median runs finished")
        if not len(both):
            claims.append(Claim("no-comparison", **pair, statistic=statistic, metric=metric,
                                reason="never-both"))
            continue
        low, high = rec["median_lo"], rec["median_hi"]
        level = interval_level(rec.get("median_level", 0.95))
        interval = ((float(low), float(high))
                    if math.isfinite(low) and math.isfinite(high) else None)
        claims.append(Claim(
            "median-decrease", **pair, metric=metric, statistic=statistic,
            value=float(rec["median"]), base=other, interval=interval,
            level=level if interval else None,
            method=(rec.get("median_method", "percentile bootstrap over plant draws")
                    if interval else None),
            n=int(rec["plants_defined"]), unit="plant draw", over=over,
            paper_value=(float(rec["paper_pct"]) if math.isfinite(rec["paper_pct"])
                         else None)))
        ways = [direction(s, o) for s, o in zip(both["resnet"], both["other"], strict=True)]
        claims.append(Claim("count", **pair, metric=metric, statistic=statistic,
                            counts="lower", value=ways.count("lower"), n=len(both),
                            unit="plant draw", over=over, direction="lower",
                            tolerance=TOLERANCE))
    return claims
