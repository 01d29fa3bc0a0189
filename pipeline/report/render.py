"""Table I, distributions, comparisons and robustness over plants, from stored runs.

The numbers of ``mc report`` (:mod:`~resnet_mc.pipeline.report` writes them, with the
figures): plain functions of the stored rows (a pandas frame, :func:`read_frame`) and the
study, and their Markdown / LaTeX / CSV forms.

- :func:`select_best`: the run each architecture (and plant) is represented by in Table I:
  the finished run of least J. Diverged runs are excluded. **Ties in J are broken by the
  lowest seed**, so the choice never depends on the order in which rows were stored.
- :func:`table1`: one :class:`BestRun` per architecture and plant, with the paper's values
  beside ours where the paper has them (:func:`load_reference`, from the one data file
  ``pipeline/report/paper_reference.toml``). An architecture that diverged in every run
  gets a row that says so (runs, median time of divergence) instead of numbers.
- :func:`distribution_summary`: min / 10th / 50th / 90th percentile over *all* runs, a
  diverged run counting as +inf (worse than any finished run), so that a median is the
  median run, diverged or not. Percentiles are observed values (inverted CDF).
- :func:`improvements`: ResNet vs each other network (the fully-connected DNN first), the
  decrease of each norm in percent, at the best-J runs and at the median runs.
- :func:`comparison_lines`: what the data support, in sentences; the robust controller
  alone (``none``) is the baseline every network must beat.
- :func:`robustness`: for a study over many plant draws, the same per plant and its spread
  over plants.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from resnet_mc.pipeline import storage
from resnet_mc.pipeline.storage import ResultsDir
from resnet_mc.pipeline.study import Architecture, Study

#: The metrics of Table I, in its column order.
TABLE_METRICS: tuple[str, ...] = ("cost", "e_rms", "f_tilde_rms", "u_rms", "e_tail_max")
#: The metrics the paper gives per architecture.
PAPER_METRICS: tuple[str, ...] = ("e_rms", "f_tilde_rms", "u_rms")
#: The metrics of the distribution summary, and its percentiles.
SUMMARY_METRICS: tuple[str, ...] = ("cost", "e_rms", "f_tilde_rms", "u_rms")
PERCENTILES: tuple[int, ...] = (10, 50, 90)
#: The metrics whose decrease (ResNet vs fully-connected) is reported.
IMPROVEMENT_METRICS: tuple[str, ...] = ("e_rms", "f_tilde_rms", "u_rms", "cost")

#: How each metric is written in a table.
METRIC_NAMES = {"cost": "J", "e_rms": "‖e_rms‖", "f_tilde_rms": "‖f̃_rms‖",
                "u_rms": "‖u_rms‖", "e_tail_max": "max ‖e‖, t ≥ T/2"}
_TEX = {"cost": "$J$", "e_rms": r"$\|e_{\mathrm{rms}}\|$",
        "f_tilde_rms": r"$\|\tilde{f}_{\mathrm{rms}}\|$", "u_rms": r"$\|u_{\mathrm{rms}}\|$",
        "e_tail_max": r"$\max_{t\geq T/2}\|e\|$"}

BEST_OF_N_NOTE = (
    "The best of N runs is an optimistic statistic: it is the luckiest draw of initial "
    "weights, and it improves as N grows. The median run is the typical one; both are shown "
    "in summary.md.")


# ------------------------------------------------------------------------------------------
# the paper's numbers
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Reference:
    """The paper's numbers for one study (empty where the paper has none).

    Attributes
    ----------
    values : mapping
        architecture name → metric → the paper's value.
    improvement : mapping
        metric → the paper's decrease, ResNet vs fully-connected, in percent.
    ultimate_bound : float or None
        The paper's ultimate bound on ‖e(t)‖.
    weights_from : str or None
        The study whose best ResNet initial weights the paper re-simulates under this one.
    settings : mapping
        The paper's value of a setting a sweep may vary (``sigma_e`` -> 2.0, ...), to mark it
        in a sensitivity report.
    """

    values: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    improvement: Mapping[str, float] = field(default_factory=dict)
    ultimate_bound: float | None = None
    weights_from: str | None = None
    source: str = ""
    settings: Mapping[str, float] = field(default_factory=dict)

    @property
    def empty(self) -> bool:
        return not (self.values or self.improvement or self.ultimate_bound is not None)


def reference_text() -> str:
    """The text of the shipped reference file ``pipeline/report/paper_reference.toml``."""
    path = resources.files("resnet_mc.pipeline.report") / "paper_reference.toml"
    return path.read_text("utf-8")


def paper_claim(text: str | None = None) -> dict[str, float]:
    """The paper's decrease of each norm, ResNet vs the fully-connected DNN, in percent
    (the reference file's ``[improvement]``), whatever the study: what a sweep tests."""
    data = tomllib.loads(reference_text() if text is None else text)
    claim = data.get("improvement", {})
    return {m: float(claim[m]) for m in PAPER_METRICS if m in claim}


def load_reference(study_name: str, text: str | None = None) -> Reference:
    """The paper's numbers for the study called ``study_name`` (from ``text``, or the file)."""
    data = tomllib.loads(reference_text() if text is None else text)
    entry = data.get("studies", {}).get(study_name, {})
    values = {k: {m: float(v[m]) for m in PAPER_METRICS if m in v}
              for k, v in entry.items() if isinstance(v, dict)}
    claim = data.get("improvement", {})
    improvement = (paper_claim(text) if study_name in claim.get("studies", []) else {})
    bound = entry.get("ultimate_bound")
    return Reference(values=values, improvement=improvement,
                     ultimate_bound=None if bound is None else float(bound),
                     weights_from=entry.get("weights_from"), source=data.get("source", ""),
                     settings={k: float(v) for k, v in data.get("settings", {}).items()})


# ------------------------------------------------------------------------------------------
# stored rows
# ------------------------------------------------------------------------------------------


def read_frame(results: ResultsDir) -> pd.DataFrame:
    """Every stored row of a results folder; ``architecture`` as str, ``plant_seed`` Int64."""
    table = storage.read_runs(results)
    frame = table.to_pandas()
    frame["architecture"] = frame["architecture"].astype(str)
    frame["plant_seed"] = pd.array(table.column("plant_seed").to_pylist(), dtype="Int64")
    return frame


def plant_keys(frame: pd.DataFrame) -> pd.Series:
    """``plant_seed`` with a plant from a file (null) as -1, for grouping and sorting."""
    return frame["plant_seed"].fillna(-1).astype(np.int64)


def _plant_value(key: int) -> int | None:
    return None if key < 0 else int(key)


def select_best(frame: pd.DataFrame) -> pd.DataFrame:
    """The best-J finished run of each (plant, architecture) of ``frame``.

    A run counts if its status is ``ok`` and its J is finite. Among those, the least J wins;
    ties are broken by the lowest seed. Returns the winning rows (all columns), sorted by
    plant and architecture; a (plant, architecture) with no finished run has no row.
    """
    finished = frame[(frame["status"] == "ok") & np.isfinite(frame["cost"])].copy()
    finished["_plant"] = plant_keys(finished)
    ordered = finished.sort_values(["_plant", "architecture", "cost", "seed"], kind="mergesort")
    best = ordered.drop_duplicates(["_plant", "architecture"], keep="first")
    return best.drop(columns="_plant").reset_index(drop=True)


# ------------------------------------------------------------------------------------------
# Table I
# ------------------------------------------------------------------------------------------


def arch_label(arch: Architecture) -> str:
    """The paper's name of an architecture (ResNet, Fully-connected, Shallow NN, ...)."""
    if arch.kind == "resnet":
        return "ResNet"
    if arch.kind == "fully-connected":
        return "Fully-connected"
    if arch.kind == "shallow":
        return f"Shallow NN, {arch.width} neurons"
    return "None (no network)"


def labels(study: Study) -> dict[str, str]:
    """Architecture name → label, the name appended where two labels would be equal."""
    plain = {a.name: arch_label(a) for a in study.architectures}
    counts = pd.Series(list(plain.values())).value_counts()
    return {name: (label if counts[label] == 1 else f"{label} ({name})")
            for name, label in plain.items()}


@dataclass(frozen=True)
class BestRun:
    """One row of Table I: an architecture's best-J run on one plant, or why there is none.

    ``seed`` is None when no run finished (all diverged, or none stored); the metrics are
    then NaN. ``selection`` says how the run was chosen: ``"best J"``, or for the
    e-modification study ``"<study>'s best initial weights"`` (another study's best initial
    weights re-run under this study's settings). ``source`` is ``"stored"`` (the metrics
    are a stored row's) or ``"re-simulated"``.
    """

    architecture: str
    label: str
    kind: str
    plant_seed: int | None
    runs: int
    diverged: int
    seed: int | None = None
    cost: float = math.nan
    e_rms: float = math.nan
    f_tilde_rms: float = math.nan
    u_rms: float = math.nan
    e_tail_max: float = math.nan
    t_diverged_median: float = math.nan
    selection: str = "best J"
    source: str = "stored"
    paper: Mapping[str, float] = field(default_factory=dict)

    @property
    def finished(self) -> int:
        return self.runs - self.diverged

    @property
    def all_diverged(self) -> bool:
        return self.runs > 0 and self.seed is None and self.finished == 0

    def value(self, metric: str) -> float:
        return float(getattr(self, metric))

    def status(self) -> str:
        """``best``, ``all diverged`` or ``no runs``."""
        if self.seed is not None:
            return "best"
        return "all diverged" if self.all_diverged else "no runs"

    def verdict(self) -> str:
        """The text a row without numbers shows instead."""
        if self.all_diverged:
            return (f"diverged in all {self.runs} runs (median time of divergence "
                    f"{self.t_diverged_median:.3g} s)")
        return "no runs stored"


def table1(study: Study, frame: pd.DataFrame, reference: Reference = Reference()
           ) -> list[BestRun]:
    """Table I: each architecture's best-J run on each plant of the study, in study order."""
    names = labels(study)
    best = select_best(frame)
    best_by = {(int(k), a): row for k, a, row in
               zip(plant_keys(best), best["architecture"], best.itertuples(index=False),
                   strict=True)}
    frame = frame.assign(_plant=plant_keys(frame))
    groups = dict(tuple(frame.groupby(["_plant", "architecture"], sort=False)))
    rows = []
    for plant in _study_plants(study):
        for arch in study.architectures:
            runs = groups.get((plant, arch.name))
            n_runs = 0 if runs is None else len(runs)
            diverged = 0 if runs is None else int((runs["status"] == "diverged").sum())
            t_div = (float(runs.loc[runs["status"] == "diverged", "t_end"].median())
                     if diverged else math.nan)
            row = BestRun(arch.name, names[arch.name], arch.kind, _plant_value(plant), n_runs,
                          diverged, t_diverged_median=t_div,
                          paper=dict(reference.values.get(arch.name, {})))
            hit = best_by.get((plant, arch.name))
            if hit is not None:
                row = replace(row, seed=int(hit.seed),
                              **{m: float(getattr(hit, m)) for m in TABLE_METRICS})
            rows.append(row)
    return rows


def _study_plants(study: Study) -> list[int]:
    return [-1 if p is None else p for p in study.plant.plant_seeds()]


# ------------------------------------------------------------------------------------------
# distributions and improvements
# ------------------------------------------------------------------------------------------


def _percentile(values: np.ndarray, q: float) -> float:
    if len(values) == 0:
        return math.nan
    return float(np.percentile(values, q, method="inverted_cdf"))


def distribution_summary(study: Study, frame: pd.DataFrame) -> pd.DataFrame:
    """Per plant and architecture: runs, diverged, and min / p10 / p50 / p90 of each metric.

    Percentiles run over all runs, a diverged run counting as +inf; they are observed
    values (``numpy.percentile(..., method="inverted_cdf")``).
    """
    names = labels(study)
    frame = frame.assign(_plant=plant_keys(frame))
    groups = dict(tuple(frame.groupby(["_plant", "architecture"], sort=False)))
    records = []
    for plant in _study_plants(study):
        for arch in study.architectures:
            runs = groups.get((plant, arch.name), frame.iloc[:0])
            diverged = runs["status"] != "ok"
            record: dict[str, Any] = {
                "plant_seed": _plant_value(plant), "architecture": arch.name,
                "label": names[arch.name], "runs": len(runs),
                "diverged": int(diverged.sum()),
            }
            for metric in SUMMARY_METRICS:
                values = np.where(diverged, np.inf, runs[metric].to_numpy(dtype=float))
                record[f"{metric}_min"] = float(values.min()) if len(values) else math.nan
                for q in PERCENTILES:
                    record[f"{metric}_p{q}"] = _percentile(values, q)
            records.append(record)
    return pd.DataFrame.from_records(records)


def improvement_pct(resnet: float, other: float) -> float:
    """Decrease from the other network's value to the ResNet's, in percent (NaN if undefined).

    ``100 (other - resnet) / other``: positive when the ResNet's norm is smaller. Undefined
    (NaN) when either is not finite (no finished run, a diverged median) or other is 0.
    """
    if not (math.isfinite(resnet) and math.isfinite(other)) or other == 0:
        return math.nan
    return 100.0 * (other - resnet) / other


def comparison_pair(study: Study) -> tuple[str, str] | None:
    """Names of the study's ResNet and fully-connected architectures (the first of each)."""
    resnet = next((a.name for a in study.architectures if a.kind == "resnet"), None)
    dense = next((a.name for a in study.architectures if a.kind == "fully-connected"), None)
    return None if resnet is None or dense is None else (resnet, dense)


def versus(study: Study) -> tuple[str, list[str]] | None:
    """The ResNet and the networks it is compared with: the fully-connected DNN first (the
    paper's comparison), then every other network (shallow, further ResNets), not ``none``
    (the baseline has its own lines)."""
    resnet = next((a.name for a in study.architectures if a.kind == "resnet"), None)
    if resnet is None:
        return None
    others = [a for a in study.architectures if a.name != resnet and a.kind != "none"]
    others.sort(key=lambda a: a.kind != "fully-connected")
    return (resnet, [a.name for a in others]) if others else None


def improvements(study: Study, rows: Sequence[BestRun], summary: pd.DataFrame,
                 reference: Reference = Reference()) -> pd.DataFrame:
    """ResNet vs each other network per plant: the decrease of each norm, best-J and median.

    Columns: plant_seed, versus (the other network), statistic (``best`` | ``median``),
    metric, resnet, other, improvement_pct (:func:`improvement_pct`), paper_pct. The paper's
    percentage is the one it quotes (fully-connected) or, for the other networks, the one its
    Table I values imply. Empty when the study has no ResNet or nothing to compare it with.
    """
    columns = ["plant_seed", "versus", "statistic", "metric", "resnet", "other",
               "improvement_pct", "paper_pct"]
    pair = versus(study)
    if pair is None:
        return pd.DataFrame(columns=columns)
    resnet, others = pair
    kinds = {a.name: a.kind for a in study.architectures}
    records = []
    best = {(r.plant_seed, r.architecture): r for r in rows if r.selection == "best J"}
    medians = {(p if pd.notna(p) else None, a): rec for p, a, rec in
               zip(summary["plant_seed"], summary["architecture"],
                   summary.to_dict("records"), strict=True)}
    for plant in study.plant.plant_seeds():
        for other in others:
            res, oth = best[(plant, resnet)], best[(plant, other)]
            for metric in IMPROVEMENT_METRICS:
                if kinds[other] == "fully-connected" and metric in reference.improvement:
                    paper = reference.improvement[metric]
                else:
                    paper = improvement_pct(res.paper.get(metric, math.nan),
                                            oth.paper.get(metric, math.nan))
                records.append([plant, other, "best", metric, res.value(metric),
                                oth.value(metric),
                                improvement_pct(res.value(metric), oth.value(metric)), paper])
            for metric in IMPROVEMENT_METRICS:
                if f"{metric}_p50" not in summary:
                    continue
                r = medians[(plant, resnet)][f"{metric}_p50"]
                o = medians[(plant, other)][f"{metric}_p50"]
                records.append([plant, other, "median", metric, r, o, improvement_pct(r, o),
                                math.nan])
    return pd.DataFrame(records, columns=columns)


# ------------------------------------------------------------------------------------------
# what the data support
# ------------------------------------------------------------------------------------------


def _pct(value: float) -> str:
    return f"{abs(value):.2f} % {'lower' if value >= 0 else 'higher'}"


def comparison_lines(study: Study, rows: Sequence[BestRun], summary: pd.DataFrame,
                     frame: pd.DataFrame, reference: Reference = Reference(),
                     plant_seed: int | None = None,
                     improvement: pd.DataFrame | None = None) -> list[str]:
    """Sentences on the ResNet vs the other networks and the baseline, for one plant.

    Only what the stored runs support: a percentage where both architectures have a
    finished run, and otherwise what can be said (which finished, which diverged when).
    """
    plant = study.plant.plant_seeds()[0] if plant_seed is None else plant_seed
    by_name = {r.architecture: r for r in rows
               if r.plant_seed == plant and r.selection == "best J"}
    if improvement is None:
        improvement = improvements(study, rows, summary, reference)
    lines: list[str] = []
    pair = versus(study)
    if pair is not None:
        for other in pair[1]:
            mine = improvement[(improvement["versus"] == other)
                               & (improvement["plant_seed"].astype("Int64").fillna(-1)
                                  == (-1 if plant is None else plant))]
            lines += _versus_lines(by_name[pair[0]], by_name[other], mine)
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
                f"{other.runs}): ‖e_rms‖ {e50['resnet']:.3f} vs {e50['other']:.3f}, "
                f"{_pct(e50['improvement_pct'])}; ‖f̃_rms‖ {f50['resnet']:.3f} vs "
                f"{f50['other']:.3f}, {_pct(f50['improvement_pct'])}.")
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


# ------------------------------------------------------------------------------------------
# many plants
# ------------------------------------------------------------------------------------------


def robustness(study: Study, rows: Sequence[BestRun], summary: pd.DataFrame,
               improvement: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Across the plant draws: per architecture, and the spread of the improvement.

    Returns
    -------
    architectures : DataFrame
        Per architecture: plants, plants_all_diverged (and share), plants_beating_none
        (best J below the baseline's, or a finished run where the baseline diverged in every
        run), median over plants of the best J / ‖e_rms‖ (plants with a finished run) and of
        the median ‖e_rms‖, and the share of all runs that diverged.
    spread : DataFrame
        Per other network (versus), statistic (best / median) and metric: plants,
        plants_defined, plants where the ResNet's norm is smaller, and the median, 25th /
        75th percentile, min and max of the improvement over plants (linear interpolation),
        and the paper's value (of its one plant).
    """
    best = [r for r in rows if r.selection == "best J"]
    baseline = next((a.name for a in study.architectures if a.kind == "none"), None)
    none_by_plant = {r.plant_seed: r for r in best if r.architecture == baseline}
    records = []
    for arch in study.architectures:
        mine = [r for r in best if r.architecture == arch.name]
        stats = summary[summary["architecture"] == arch.name]
        runs, diverged = sum(r.runs for r in mine), sum(r.diverged for r in mine)
        finished = [r for r in mine if r.seed is not None]
        beating = math.nan
        if baseline is not None and arch.name != baseline:
            beating = sum(1 for r in finished if (none_by_plant[r.plant_seed].seed is None
                                                  or r.cost < none_by_plant[r.plant_seed].cost))
        all_div = sum(1 for r in mine if r.all_diverged)
        records.append({
            "architecture": arch.name, "label": mine[0].label if mine else arch.name,
            "plants": len(mine), "plants_all_diverged": all_div,
            "share_all_diverged": all_div / len(mine) if mine else math.nan,
            "plants_beating_none": beating,
            "best_cost_median": _median([r.cost for r in finished]),
            "best_e_rms_median": _median([r.e_rms for r in finished]),
            "median_e_rms_median": _median(stats["e_rms_p50"].to_numpy(dtype=float)),
            "runs": runs, "diverged_share": diverged / runs if runs else math.nan,
        })
    spread = []
    for (other, statistic, metric), group in improvement.groupby(
            ["versus", "statistic", "metric"], sort=False):
        values = group["improvement_pct"].to_numpy(dtype=float)
        defined = values[np.isfinite(values)]
        q = (np.percentile(defined, [50, 25, 75]) if len(defined)
             else [math.nan] * 3)
        spread.append({
            "versus": other, "statistic": statistic, "metric": metric, "plants": len(values),
            "plants_defined": len(defined), "plants_resnet_better": int((defined > 0).sum()),
            "median": q[0], "q25": q[1], "q75": q[2],
            "min": defined.min() if len(defined) else math.nan,
            "max": defined.max() if len(defined) else math.nan,
            "paper_pct": group["paper_pct"].iloc[0],
        })
    return pd.DataFrame.from_records(records), pd.DataFrame.from_records(spread)


def _median(values: Sequence[float] | np.ndarray) -> float:
    values = np.asarray(values, dtype=float)
    return float(np.median(values)) if len(values) else math.nan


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
                f"ResNet vs {name}, {what}, decrease of {metric}: median {rec['median']:.1f} % "
                f"over the {rec['plants_defined']} of {n} plants where both have one "
                f"(interquartile {rec['q25']:.1f} to {rec['q75']:.1f} %, range "
                f"{rec['min']:.1f} to {rec['max']:.1f} %); the ResNet's is smaller on "
                f"{rec['plants_resnet_better']}{paper}.")
    return lines


# ------------------------------------------------------------------------------------------
# writing tables
# ------------------------------------------------------------------------------------------


def fmt(value: float, digits: int = 3) -> str:
    """A number for a table: ``digits`` decimals, “—” for NaN, “diverged” for +inf."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "—"
    if math.isinf(value):
        return "diverged" if value > 0 else "−∞"
    return f"{value:.{digits}f}"


def md_table(header: Sequence[str], body: Sequence[Sequence[str]],
              right: Sequence[bool]) -> str:
    lines = ["| " + " | ".join(header) + " |",
             "|" + "|".join("---:" if r else "---" for r in right) + "|"]
    lines += ["| " + " | ".join(cells) + " |" for cells in body]
    return "\n".join(lines)


def has_paper(rows: Sequence[BestRun]) -> bool:
    return any(r.paper for r in rows)


def row_title(r: BestRun) -> str:
    return r.label if r.selection == "best J" else f"{r.label}, {r.selection}"


def table1_markdown(study: Study, rows: Sequence[BestRun], reference: Reference,
                    improvement: pd.DataFrame, comparison: Sequence[str] = ()) -> str:
    """Table I as Markdown, with the comparison of the best runs and ``comparison`` below."""
    multi = len(study.plant.plant_seeds()) > 1
    paper = has_paper(rows)
    header = (["plant"] if multi else []) + ["Architecture", "runs", "diverged", "seed"] + \
        [METRIC_NAMES[m] for m in TABLE_METRICS] + \
        ([f"paper {METRIC_NAMES[m]}" for m in PAPER_METRICS] if paper else [])
    body = []
    for r in rows:
        cells = ([str(r.plant_seed)] if multi else []) + [
            row_title(r), str(r.runs), str(r.diverged),
            "—" if r.seed is None else str(r.seed)]
        if r.seed is None:
            cells += [r.verdict()] + ["—"] * (len(TABLE_METRICS) - 1)
        else:
            cells += [fmt(r.value(m)) for m in TABLE_METRICS]
        if paper:
            cells += [fmt(r.paper.get(m, math.nan)) for m in PAPER_METRICS]
        body.append(cells)
    right = [True] * len(header)
    right[1 if multi else 0] = False
    text = [f"# Table I: {study.name}", "",
            "Each architecture's run of least J = Σ (q eᵀe + r uᵀu) dt over the "
            f"{study.simulation.t_final:g} s horizon, among its finished runs (diverged runs "
            "excluded; ties in J go to the lowest seed). ‖·_rms‖: norm of the RMS over the "
            "horizon; max ‖e‖, t ≥ T/2: the largest tracking error over the second half."
            + (" Paper: the values of the paper's Table I (it gives no J)." if paper else ""),
            "", md_table(header, body, right), ""]
    if len(improvement) and not multi:
        text += ["**ResNet vs the other networks**: decrease of each norm from theirs to the "
                 "ResNet's at the best-J runs (the paper's, where it has both runs, in "
                 "parentheses):", "", _improvement_markdown(study, improvement, "best"), ""]
    if comparison:
        text += ["**What the data support**", ""] + [f"- {line}" for line in comparison] + [""]
    text += [f"_{BEST_OF_N_NOTE}_", ""]
    return "\n".join(text)


def table1_frame(rows: Sequence[BestRun]) -> pd.DataFrame:
    """Table I as a frame (the CSV): every field of each row, the paper's values last."""
    records = []
    for r in rows:
        records.append({
            "plant_seed": r.plant_seed, "architecture": r.architecture, "label": r.label,
            "kind": r.kind, "selection": r.selection, "status": r.status(), "source": r.source,
            "runs": r.runs, "diverged": r.diverged, "seed": r.seed,
            **{m: r.value(m) for m in TABLE_METRICS},
            "t_diverged_median": r.t_diverged_median,
            **{f"paper_{m}": r.paper.get(m, math.nan) for m in PAPER_METRICS},
        })
    frame = pd.DataFrame.from_records(records)
    for column in ("plant_seed", "seed"):
        frame[column] = frame[column].astype("Int64")
    return frame


def _tex_escape(text: str) -> str:
    for a, b in (("\\", r"\textbackslash{}"), ("&", r"\&"), ("%", r"\%"), ("_", r"\_"),
                 ("#", r"\#"), ("$", r"\$"), ("{", r"\{"), ("}", r"\}")):
        text = text.replace(a, b)
    return text


def table1_tex(study: Study, rows: Sequence[BestRun]) -> str:
    """Table I as a LaTeX ``tabular`` (for ``\\input``; needs no package)."""
    multi = len(study.plant.plant_seeds()) > 1
    paper = has_paper(rows)
    cols = (["Plant"] if multi else []) + ["Architecture", "Seed"] + \
        [_TEX[m] for m in TABLE_METRICS] + ([f"paper {_TEX[m]}" for m in PAPER_METRICS]
                                            if paper else [])
    spec = ("r" if multi else "") + "lr" + "r" * len(TABLE_METRICS) + \
        ("r" * len(PAPER_METRICS) if paper else "")
    lines = [f"% Table I of study {study.name} (resnet-mc {storage.package_version()}): "
             "best-J run per architecture",
             f"\\begin{{tabular}}{{{spec}}}", r"\hline", " & ".join(cols) + r" \\", r"\hline"]
    for r in rows:
        cells = ([str(r.plant_seed)] if multi else []) + [_tex_escape(row_title(r))]
        if r.seed is None:
            text = (f"diverged in all {r.runs} runs (median at $t = "
                    f"{r.t_diverged_median:.3g}$\\,s)" if r.all_diverged else "no runs stored")
            cells += ["--", f"\\multicolumn{{{len(TABLE_METRICS)}}}{{c}}{{{text}}}"]
        else:
            cells += [str(r.seed)] + [fmt(r.value(m)) for m in TABLE_METRICS]
        if paper:
            cells += [fmt(r.paper.get(m, math.nan)).replace("—", "--") for m in PAPER_METRICS]
        lines.append(" & ".join(cells) + r" \\")
    lines += [r"\hline", r"\end{tabular}", ""]
    return "\n".join(lines)


def summary_markdown(study: Study, summary: pd.DataFrame, improvement: pd.DataFrame) -> str:
    """The distribution summary as Markdown."""
    multi = len(study.plant.plant_seeds()) > 1
    text = [f"# Distributions over seeds: {study.name}", "",
            "Per architecture: all stored runs; percentiles are over all runs with a diverged "
            "run counting as +inf (shown as “diverged”), so p50 is the median run, diverged "
            "or not. Values are observed runs (inverted CDF); each column is its own "
            "percentile (the p10 of J and the p10 of ‖e_rms‖ may be different runs).", ""]
    for metric in SUMMARY_METRICS:
        header = (["plant"] if multi else []) + ["Architecture", "runs", "diverged", "min"] + \
            [f"p{q}" for q in PERCENTILES]
        body = []
        for rec in summary.to_dict("records"):
            body.append(([str(rec["plant_seed"])] if multi else []) + [
                rec["label"], str(rec["runs"]), str(rec["diverged"]),
                fmt(rec[f"{metric}_min"])] + [fmt(rec[f"{metric}_p{q}"]) for q in PERCENTILES])
        right = [True] * len(header)
        right[1 if multi else 0] = False
        text += [f"## {METRIC_NAMES[metric]}", "", md_table(header, body, right), ""]
    if len(improvement) and not multi:
        text += ["## ResNet vs the other networks", "",
                 "Decrease of each norm from the other network's to the ResNet's, in percent "
                 "(negative: the ResNet's is larger), at the best-J runs and at the median "
                 "runs; the paper's in parentheses where it has both runs. “—”: one of the two "
                 "has no finished run (best) or its median run diverged (median).", "",
                 "### Best-J runs", "", _improvement_markdown(study, improvement, "best"), "",
                 "### Median runs", "", _improvement_markdown(study, improvement, "median"),
                 ""]
    text += [f"_{BEST_OF_N_NOTE}_", ""]
    return "\n".join(text)


def _improvement_markdown(study: Study, improvement: pd.DataFrame, statistic: str) -> str:
    """One row per other network, one column per metric: "decrease % (paper %)"."""
    names = labels(study)
    rows = improvement[improvement["statistic"] == statistic]
    metrics = list(dict.fromkeys(rows["metric"]))
    body = []
    for other, group in rows.groupby("versus", sort=False):
        by_metric = {rec["metric"]: rec for rec in group.to_dict("records")}
        cells = [f"vs {names.get(other, other)}"]
        for metric in metrics:
            rec = by_metric[metric]
            ours = ("—" if not math.isfinite(rec["improvement_pct"])
                    else f"{rec['improvement_pct']:.2f} %")
            paper = ("" if not math.isfinite(rec["paper_pct"])
                     else f" ({rec['paper_pct']:.2f} %)")
            cells.append(ours + paper)
        body.append(cells)
    return md_table(["ResNet", *[METRIC_NAMES[m] for m in metrics]], body,
                     [False] + [True] * len(metrics))


def robustness_markdown(study: Study, architectures: pd.DataFrame, spread: pd.DataFrame,
                        lines: Sequence[str]) -> str:
    """Robustness over plant draws as Markdown."""
    n = len(study.plant.plant_seeds())
    header = ["Architecture", "plants", "all diverged", "beat none", "median best J",
              "median best ‖e_rms‖", "median of median ‖e_rms‖", "diverged runs"]
    body = [[rec["label"], str(rec["plants"]),
             f"{rec['plants_all_diverged']} ({100 * rec['share_all_diverged']:.0f} %)",
             "—" if not math.isfinite(rec["plants_beating_none"])
             else str(int(rec["plants_beating_none"])),
             fmt(rec["best_cost_median"]), fmt(rec["best_e_rms_median"]),
             fmt(rec["median_e_rms_median"]), f"{100 * rec['diverged_share']:.1f} %"]
            for rec in architectures.to_dict("records")]
    text = [f"# Robustness over {n} plant draws: {study.name}", "",
            f"The paper's conclusion rests on one random plant (A, x0, ω). This study draws {n} "
            f"(plant seeds {study.plant.plant_seeds()[0]}..{study.plant.plant_seeds()[-1]}), "
            f"{len(study.monte_carlo.seed_range())} seeds each. Per architecture: on how many "
            "plants it diverged in every run, on how many its best J is below the robust "
            "controller alone (or it finished a run where that diverged), and medians over "
            "the plants (of the best J and ‖e_rms‖: over the plants where it finished a run).",
            "", md_table(header, body, [False] + [True] * 7), ""]
    if len(spread):
        names = labels(study)
        header = ["vs", "statistic", "metric", "plants compared", "ResNet better", "median",
                  "q25", "q75", "min", "max", "paper (one plant)"]
        body = [[names.get(rec["versus"], rec["versus"]), rec["statistic"],
                 METRIC_NAMES[rec["metric"]], f"{rec['plants_defined']} of {rec['plants']}",
                 str(rec["plants_resnet_better"])]
                + [fmt(rec[k], 1) for k in ("median", "q25", "q75", "min", "max")]
                + ["—" if not math.isfinite(rec["paper_pct"]) else f"{rec['paper_pct']:.2f}"]
                for rec in spread.to_dict("records")
                if rec["metric"] in ("e_rms", "f_tilde_rms", "cost")]
        text += ["## Decrease of the norms from each network to the ResNet over plants, %", "",
                 "Per plant, the decrease (ResNet vs the other network) at the best-J runs and "
                 "at the median runs; here its spread over the plants where both have the "
                 "run compared (robustness_spread.csv has ‖u_rms‖ too).", "",
                 md_table(header, body, [False, False, False] + [True] * 8), ""]
    text += [f"- {line}" for line in lines] + [""]
    return "\n".join(text)


def write_csv(frame: pd.DataFrame, path: Path) -> Path:
    """A CSV with every float at full precision (it reads back to the same numbers)."""
    frame.to_csv(path, index=False, float_format=None)
    return path
