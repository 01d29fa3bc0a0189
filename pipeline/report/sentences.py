"""What the data support, in sentences: the ResNet vs each other network and vs the
baseline on one plant (:func:`comparison_lines`), and over plant draws
(:func:`robustness_lines`).

Only what the stored runs support: a percentage where both architectures have a finished run,
and otherwise what can be said (which finished, which diverged when); each median and median
decrease with its 95 % interval, and the chance that a run of the ResNet has the lower
‖e_rms‖ (:mod:`~.uncertainty`). The robust controller alone (``none``) is the baseline every
network must beat.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import pandas as pd

from resnet_mc.pipeline.report.metrics import IMPROVEMENT_METRICS, METRIC_NAMES
from resnet_mc.pipeline.report.reference import NO_REFERENCE, Reference
from resnet_mc.pipeline.report.render import fmt_ci
from resnet_mc.pipeline.report.selection import BestRun, labels, plant_keys
from resnet_mc.pipeline.report.statistics import improvement_pct, improvements, versus
from resnet_mc.pipeline.report.uncertainty import comparison_intervals, median_intervals
from resnet_mc.pipeline.study import Study


def _pct(value: float) -> str:
    return f"{abs(value):.2f} % {'lower' if value >= 0 else 'higher'}"


def _change(value: float, low: float, high: float) -> str:
    """``39.73 % lower (95 % CI 39.51 to 39.95 %)``: a decrease and its interval, or an
    increase and the interval of the increase (the decrease's, negated)."""
    if value >= 0:
        return f"{_pct(value)}{_interval(low, high)}"
    return f"{_pct(value)}{_interval(-high, -low)}"


def _interval(low: float, high: float, digits: int = 2, over: str = "") -> str:
    """`` (95 % CI 39.51 to 39.95 %)``, or nothing where the interval is undefined."""
    if math.isnan(low) or math.isnan(high):
        return ""
    return f" (95 % CI{over} {low:.{digits}f} to {high:.{digits}f} %)"


def comparison_lines(study: Study, rows: Sequence[BestRun], summary: pd.DataFrame,
                     frame: pd.DataFrame, reference: Reference = NO_REFERENCE,
                     plant_seed: int | None = None,
                     improvement: pd.DataFrame | None = None) -> list[str]:
    """Sentences on the ResNet vs the other networks and the baseline, for one plant.

    Only what the stored runs support: a percentage where both architectures have a
    finished run, and otherwise what can be said (which finished, which diverged when).
    ``improvement`` is :func:`~.uncertainty.comparison_intervals`' frame; without it, it is
    computed from ``summary`` (:func:`~.statistics.distribution_summary`'s, without its
    intervals) and ``frame``.
    """
    plant = study.plant.plant_seeds()[0] if plant_seed is None else plant_seed
    by_name = {r.architecture: r for r in rows
               if r.plant_seed == plant and r.selection == "best J"}
    if improvement is None:
        improvement = comparison_intervals(
            study, frame, improvements(study, rows, summary, reference),
            median_intervals(study, frame, summary, IMPROVEMENT_METRICS))
    lines: list[str] = []
    pair = versus(study)
    if pair is not None:
        for other in pair[1]:
            mine = improvement[(improvement["versus"] == other)
                               & (improvement["plant_seed"].astype("Int64").fillna(-1)
                                  == (-1 if plant is None else plant))]
            lines += _versus_lines(by_name[pair[0]], by_name[other], mine)
            lines += _p_lower_lines(by_name[pair[0]], by_name[other], mine)
    baseline = next((a.name for a in study.architectures if a.kind == "none"), None)
    if baseline is not None:
        lines += _baseline_lines(by_name, by_name[baseline], frame, plant)
    bound_rows = [r for r in rows if r.plant_seed == plant and r.seed is not None
                  and (reference.ultimate_bound is not None
                       or study.architecture(r.architecture).controller.adaptation
                       != "gradient")]
    for r in bound_rows:
        paper = ("" if reference.ultimate_bound is None
                 else f" (the paper's ultimate bound: {reference.ultimate_bound:g})")
        lines.append(f"{r.label}, {r.selection} (seed {r.seed}): ‖e(t)‖ stays below "
                     f"{r.e_tail_max:.3f} over the second half of the horizon{paper}.")
    return lines


def _versus_lines(res: BestRun, other: BestRun, improvement: pd.DataFrame) -> list[str]:
    """The comparison of the ResNet with one other network on one plant."""
    name = other.label
    if res.runs == 0 or other.runs == 0:
        missing = " and ".join(r.label for r in (res, other) if r.runs == 0)
        return [f"No runs of {missing} are stored: no comparison with {name}."]
    value = {(rec["statistic"], rec["metric"]): rec for rec in improvement.to_dict("records")}
    if res.seed is not None and other.seed is not None:
        parts = []
        for metric in ("e_rms", "f_tilde_rms", "u_rms"):
            rec = value[("best", metric)]
            paper = ("" if not math.isfinite(rec["paper_pct"])
                     else f" (paper: {_pct(rec['paper_pct'])})")
            parts.append(f"{METRIC_NAMES[metric]} {rec['resnet']:.3f} vs {rec['other']:.3f}, "
                         f"{_pct(rec['improvement_pct'])}{paper}")
        lines = [f"Best-J runs, ResNet vs {name}: " + "; ".join(parts) + "."]
        e50, f50 = value.get(("median", "e_rms")), value.get(("median", "f_tilde_rms"))
        if e50 is None or f50 is None:
            return lines
        if math.isfinite(e50["improvement_pct"]):
            lines.append(
                f"Median runs, ResNet vs {name} (the typical run of {res.runs} and "
                f"{other.runs}; in brackets the 95 % interval over the seeds): "
                + "; ".join(f"{METRIC_NAMES[m]} {_with_interval(rec, 'resnet')} vs "
                            f"{_with_interval(rec, 'other')}, "
                            + _change(rec["improvement_pct"], rec["improvement_lo"],
                                      rec["improvement_hi"])
                            for m, rec in (("e_rms", e50), ("f_tilde_rms", f50))) + ".")
        else:
            which = [r.label for r, m in ((res, "resnet"), (other, "other"))
                     if not math.isfinite(e50[m])]
            lines.append(f"The median run of {' and '.join(which)} diverged "
                         f"({res.diverged} of {res.runs} ResNet and {other.diverged} of "
                         f"{other.runs} {name} runs diverged): no median comparison with "
                         f"{name}.")
        return lines
    claim = [f"{rec['paper_pct']:.2f} %" for (stat, metric), rec in value.items()
             if stat == "best" and metric in ("e_rms", "f_tilde_rms")
             and math.isfinite(rec["paper_pct"])]
    if other.seed is None and res.seed is not None:
        return [
            f"{name} diverged in every one of its {other.runs} runs (median time of "
            f"divergence {other.t_diverged_median:.3g} s), so it has no best run and no "
            "percentage improvement can be computed"
            + (f" (the paper's decrease of {' and '.join(claim)} in ‖e_rms‖ and ‖f̃_rms‖ "
               "compares two finished runs)" if len(claim) == 2 else "") + ". "
            f"What the data support: the ResNet kept the loop bounded in {res.finished} of its "
            f"{res.runs} runs (best ‖e_rms‖ {res.e_rms:.3f}, ‖f̃_rms‖ {res.f_tilde_rms:.3f}); "
            f"{name} kept it bounded in none."]
    if res.seed is None and other.seed is not None:
        return [
            f"The ResNet diverged in every one of its {res.runs} runs (median time of "
            f"divergence {res.t_diverged_median:.3g} s) while {name} finished "
            f"{other.finished} of {other.runs}: the data do not support the ResNet's advantage "
            "here."]
    return [f"Both the ResNet and {name} diverged in every run (median times "
            f"{res.t_diverged_median:.3g} s and {other.t_diverged_median:.3g} s): the data "
            "support no comparison between them."]


def _with_interval(rec: Mapping, which: str) -> str:
    return fmt_ci(rec[which], rec[f"{which}_lo"], rec[f"{which}_hi"])


def _p_lower_lines(res: BestRun, other: BestRun, improvement: pd.DataFrame) -> list[str]:
    """The chance that a run of the ResNet has the lower ‖e_rms‖ than a run of the other."""
    rec = improvement[(improvement["statistic"] == "median")
                      & (improvement["metric"] == "e_rms")]
    if res.runs == 0 or other.runs == 0 or not len(rec):
        return []
    rec = rec.iloc[0]
    return [f"A run of the ResNet has a lower ‖e_rms‖ than a run of {other.label} with "
            f"probability {rec['p_resnet_lower']:.3f} (from the ranks of their "
            f"{res.runs} × {other.runs} pairs of runs; a diverged run counts as worse than "
            "every finished one, two diverged runs as a tie)."]


def _baseline_lines(by_name: Mapping[str, BestRun], none: BestRun, frame: pd.DataFrame,
                    plant: int | None) -> list[str]:
    networks = [r for r in by_name.values() if r.kind != "none" and r.runs > 0]
    if none.runs == 0:
        return ["No runs of the robust controller alone (none) are stored: no baseline."]
    if none.seed is None:
        same = [r.label for r in networks
                if r.all_diverged and abs(r.t_diverged_median - none.t_diverged_median) < 1e-9]
        bounded = [f"{r.label} ({r.finished} of {r.runs} runs)" for r in networks if r.finished]
        never = [r.label for r in networks if r.runs and not r.finished]
        text = (f"The robust controller alone (none) diverges (median time "
                f"{none.t_diverged_median:.3g} s; its runs do not depend on the seed), so a "
                "network must keep the loop bounded to beat it. Kept it bounded: "
                + (", ".join(bounded) or "none") + ". Never did: " + (", ".join(never) or "none")
                + ".")
        if same:
            text += (" " + " and ".join(same) + " diverged at the same time as the robust "
                     "controller alone.")
        return [text]
    parts = []
    plants = plant_keys(frame)
    key = -1 if plant is None else plant
    for r in networks:
        runs = frame[(frame["architecture"] == r.architecture) & (plants == key)]
        below = int(((runs["status"] == "ok") & (runs["cost"] < none.cost)).sum())
        best = (f"best J {_pct(improvement_pct(r.cost, none.cost))}" if r.seed is not None
                else "no finished run")
        parts.append(f"{r.label}: {best}, J below the baseline in {below} of {r.runs} runs")
    return [f"Baseline, the robust controller alone (none): J = {none.cost:.3f}, ‖e_rms‖ = "
            f"{none.e_rms:.3f}. " + "; ".join(parts) + "."]


def robustness_lines(study: Study, architectures: pd.DataFrame, spread: pd.DataFrame) -> list[str]:
    """Sentences on the spread over plants."""
    n = len(study.plant.plant_seeds())
    names = labels(study)
    lines = []
    for rec in architectures.to_dict("records"):
        if rec["plants_all_diverged"]:
            lines.append(f"{rec['label']} diverged in every run on {rec['plants_all_diverged']} "
                         f"of {n} plants.")
    for other, group in spread.groupby("versus", sort=False):
        name = names.get(other, other)
        shown = group[group["metric"].isin(["e_rms", "f_tilde_rms"])]
        if not shown["plants_defined"].any():
            lines.append(f"ResNet vs {name}: no plant where both have a finished run, so no "
                         "improvement can be computed on any plant.")
            continue
        for rec in shown.to_dict("records"):
            what = "best-J runs" if rec["statistic"] == "best" else "median runs"
            metric = METRIC_NAMES[rec["metric"]]
            if not rec["plants_defined"]:
                lines.append(f"ResNet vs {name}, {what}, {metric}: no plant to compare.")
                continue
            paper = "" if not math.isfinite(rec["paper_pct"]) else \
                f" (paper, one plant: {rec['paper_pct']:.2f} %)"
            lines.append(
                f"ResNet vs {name}, {what}, decrease of {metric}: median {rec['median']:.1f} %"
                f"{_interval(rec['median_lo'], rec['median_hi'], 1, ' over plant draws')} "
                f"over the {rec['plants_defined']} of {n} plants where both have one "
                f"(interquartile {rec['q25']:.1f} to {rec['q75']:.1f} %, range "
                f"{rec['min']:.1f} to {rec['max']:.1f} %); the ResNet's is smaller on "
                f"{rec['plants_resnet_better']}{paper}.")
    return lines
