"""The uncertainty of a report's comparisons: bootstrap intervals and the chance one run beats
another.

:func:`median_interval` (a median over seeds), :func:`decrease_interval` (the decrease from
one architecture's median to the ResNet's) and :func:`plant_median_interval` (a median over
plant draws) are 95 % percentile-bootstrap confidence intervals from
``scipy.stats.bootstrap``, each drawn from its own generator seeded :data:`SEED`, so that a
report is the same byte for byte. A diverged run counts as +inf, as in the medians of
:mod:`~.statistics`: a resample whose median run diverged has an infinite median, and an
interval may reach +inf (“diverged”). :func:`p_lower` is the probability that a run of one
architecture has a lower norm than a run of the other, exact from the ranks
(``scipy.stats.mannwhitneyu``). :func:`median_intervals` and :func:`comparison_intervals`
add these to the frames of :func:`~.statistics.distribution_summary` and
:func:`~.statistics.improvements`. A best-J value (a minimum) gets no interval
(:data:`UNCERTAINTY_NOTE` says why).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence

import numpy as np
import pandas as pd
from scipy import stats

from resnet_mc.pipeline.report.selection import plant_keys
from resnet_mc.pipeline.study import Study

#: The confidence level of every interval, the bootstrap's resamples and its generator's seed.
CONFIDENCE = 0.95
N_RESAMPLES = 2000
SEED = 0
#: Bootstrap values held in memory at once (resamples x sample size).
_CHUNK = 2_000_000

#: How the reports state their intervals.
UNCERTAINTY_NOTE = (
    "[lo, hi]: a 95 % confidence interval, the percentile bootstrap of scipy.stats.bootstrap "
    f"({N_RESAMPLES} resamples, each interval from a generator seeded {SEED}, so a report "
    "is the same byte for byte): over the seeds of a plant draw for a median and a decrease "
    "between medians, over the plant draws for a median over plant draws. A diverged run "
    "counts as +inf, so an interval that ends in “diverged” means that in some resamples "
    "the median run diverged. Best-J values (a minimum over the runs) get none: a "
    "resample's minimum is never below the sample's, so a bootstrap of a minimum says "
    "nothing about the best of more runs. P(lower): the probability that a run of the "
    "ResNet has a lower norm than a run of the other network, exact from the ranks "
    "(Mann–Whitney U / (n₁ n₂), ties counting ½, a diverged run worse than every finished "
    "run).")


def run_median(values: np.ndarray, axis: int = -1) -> np.ndarray:
    """The median run along ``axis``: the observed value of rank ⌈n/2⌉, the inverted-CDF
    median of :func:`~.statistics.distribution_summary` (+inf stays +inf)."""
    k = (values.shape[axis] + 1) // 2 - 1
    return np.take(np.partition(values, k, axis=axis), k, axis=axis)


def _decrease(resnet: np.ndarray, other: np.ndarray) -> np.ndarray:
    """``100 (other - resnet) / other`` elementwise, at its limits where a median is +inf:
    100 where only the other's is, -inf where only the ResNet's is, NaN where both are."""
    with np.errstate(invalid="ignore", divide="ignore"):
        value = 100.0 * (other - resnet) / other
    value = np.where(np.isinf(other) & np.isfinite(resnet), 100.0, value)
    return np.where(np.isinf(resnet) & np.isfinite(other), -math.inf, value)


def _bootstrap(samples: Sequence[np.ndarray], statistic: Callable[..., np.ndarray]
               ) -> tuple[float, float]:
    """The percentile-bootstrap interval of ``statistic`` over independent ``samples``."""
    batch = max(1, _CHUNK // sum(len(s) for s in samples))
    with warnings.catch_warnings():
        # the standard error scipy computes beside the interval is inf - inf with +inf values
        warnings.simplefilter("ignore", RuntimeWarning)
        result = stats.bootstrap(tuple(samples), statistic, n_resamples=N_RESAMPLES,
                                 batch=batch, vectorized=True, paired=False,
                                 confidence_level=CONFIDENCE, method="percentile",
                                 rng=np.random.default_rng(SEED))
    low, high = result.confidence_interval
    return float(low), float(high)


def _constant(values: np.ndarray) -> bool:
    return bool(np.all(values == values[0]))


def median_interval(values: Sequence[float] | np.ndarray) -> tuple[float, float]:
    """The 95 % interval of the median run of ``values`` (+inf for a diverged run).

    (NaN, NaN) for fewer than two values; (v, v) when every value is v (every resample's
    median is v: e.g. ``none``, whose runs do not depend on the seed, or all diverged).
    """
    values = np.asarray(values, dtype=float)
    if len(values) < 2:
        return math.nan, math.nan
    if _constant(values):
        return float(values[0]), float(values[0])
    return _bootstrap([values], run_median)


def decrease_interval(resnet: Sequence[float] | np.ndarray,
                      other: Sequence[float] | np.ndarray) -> tuple[float, float]:
    """The 95 % interval of the decrease from the other's median run to the ResNet's, in %.

    Each architecture's runs are resampled on their own (they are independent draws). A
    resample whose other median run diverged counts as a decrease of 100 %, one whose
    ResNet median run diverged as -inf. (NaN, NaN) when either has fewer than two runs or
    the decrease itself is undefined (a median run diverged), or when a resample's two
    median runs both diverged.
    """
    resnet, other = np.asarray(resnet, dtype=float), np.asarray(other, dtype=float)
    if len(resnet) < 2 or len(other) < 2:
        return math.nan, math.nan
    if not (np.isfinite(run_median(resnet)) and np.isfinite(run_median(other))):
        return math.nan, math.nan
    if _constant(resnet) and _constant(other):
        value = float(_decrease(resnet[:1], other[:1])[0])
        return value, value

    def statistic(r: np.ndarray, o: np.ndarray, axis: int = -1) -> np.ndarray:
        return _decrease(run_median(r, axis), run_median(o, axis))

    return _bootstrap([resnet, other], statistic)


def plant_median_interval(values: Sequence[float] | np.ndarray) -> tuple[float, float]:
    """The 95 % interval of the median over plant draws of ``values`` (one per plant draw),
    the median of ``numpy.median`` (the mean of the middle two for an even count), as the
    spreads over plant draws are. (NaN, NaN) for fewer than two plant draws."""
    values = np.asarray(values, dtype=float)
    if len(values) < 2:
        return math.nan, math.nan
    if _constant(values):
        return float(values[0]), float(values[0])
    return _bootstrap([values], np.median)


def p_lower(resnet: Sequence[float] | np.ndarray, other: Sequence[float] | np.ndarray) -> float:
    """The probability that a run of the ResNet has a lower value than a run of the other.

    ``U / (n₁ n₂)``, U the Mann–Whitney statistic of ``other`` (the pairs where the other's
    value is the larger), ties counting ½; +inf (a diverged run) is larger than every
    finished run and ties with another +inf. NaN when either has no run.
    """
    resnet, other = np.asarray(resnet, dtype=float), np.asarray(other, dtype=float)
    if not len(resnet) or not len(other):
        return math.nan
    with warnings.catch_warnings():
        # its p-value, which is not used, divides by zero when every value ties
        warnings.simplefilter("ignore", RuntimeWarning)
        u = stats.mannwhitneyu(other, resnet, method="asymptotic").statistic
    return float(u) / (len(resnet) * len(other))


def run_values(frame: pd.DataFrame, metric: str) -> np.ndarray:
    """``metric`` of each run of ``frame``, +inf for a run that did not finish."""
    return np.where(frame["status"] != "ok", np.inf, frame[metric].to_numpy(dtype=float))


def _groups(frame: pd.DataFrame) -> dict[tuple[int, str], pd.DataFrame]:
    frame = frame.assign(_plant=plant_keys(frame))
    return dict(tuple(frame.groupby(["_plant", "architecture"], sort=False)))


def _key(plant) -> int:
    return -1 if plant is None or pd.isna(plant) else int(plant)


def median_intervals(study: Study, frame: pd.DataFrame, summary: pd.DataFrame,
                     metrics: Sequence[str]) -> pd.DataFrame:
    """``summary`` (:func:`~.statistics.distribution_summary` of ``frame``) with
    ``<metric>_p50_lo`` and ``<metric>_p50_hi`` after each ``<metric>_p50``: the interval
    of the median run over the seeds of its plant draw (:func:`median_interval`)."""
    groups = _groups(frame)
    empty = frame.iloc[:0]
    out = summary.copy()
    for metric in metrics:
        bounds = [median_interval(run_values(groups.get((_key(p), a), empty), metric))
                  for p, a in zip(summary["plant_seed"], summary["architecture"], strict=True)]
        at = out.columns.get_loc(f"{metric}_p50") + 1
        out.insert(at, f"{metric}_p50_lo", [b[0] for b in bounds])
        out.insert(at + 1, f"{metric}_p50_hi", [b[1] for b in bounds])
    return out


#: The columns :func:`comparison_intervals` adds to the improvement frame.
COMPARISON_COLUMNS: tuple[str, ...] = (
    "resnet_lo", "resnet_hi", "other_lo", "other_hi", "improvement_lo", "improvement_hi",
    "p_resnet_lower", "runs_resnet", "runs_other")


def comparison_intervals(study: Study, frame: pd.DataFrame, improvement: pd.DataFrame,
                         summary: pd.DataFrame, metrics: Sequence[str] | None = None
                         ) -> pd.DataFrame:
    """``improvement`` (:func:`~.statistics.improvements` of ``frame``) with the columns of
    :data:`COMPARISON_COLUMNS`.

    On a ``median`` row: the intervals of the two median runs (from ``summary``, the
    :func:`median_intervals` of ``frame`` for these metrics) and of the decrease between
    them, over the seeds of the plant draw; on a ``best`` row these are NaN (a minimum gets
    none). On every row: ``p_resnet_lower`` (:func:`p_lower` of that metric over all runs
    of the plant draw, the same for both statistics) and the runs behind it. Rows of a metric
    not in ``metrics`` (default: all) get NaN.
    """
    resnet = next((a.name for a in study.architectures if a.kind == "resnet"), None)
    groups = _groups(frame)
    empty = frame.iloc[:0]
    medians = {(_key(rec["plant_seed"]), rec["architecture"]): rec
               for rec in summary.to_dict("records")}
    records = []
    for rec in improvement.to_dict("records"):
        row = dict.fromkeys(COMPARISON_COLUMNS, math.nan)
        metric = rec["metric"]
        if metrics is None or metric in metrics:
            plant = _key(rec["plant_seed"])
            ours = run_values(groups.get((plant, resnet), empty), metric)
            theirs = run_values(groups.get((plant, rec["versus"]), empty), metric)
            row.update(p_resnet_lower=p_lower(ours, theirs), runs_resnet=len(ours),
                       runs_other=len(theirs))
            if rec["statistic"] == "median":
                for side, arch in (("resnet", resnet), ("other", rec["versus"])):
                    for end in ("lo", "hi"):
                        row[f"{side}_{end}"] = medians[(plant, arch)][f"{metric}_p50_{end}"]
                row["improvement_lo"], row["improvement_hi"] = decrease_interval(ours, theirs)
        records.append(row)
    added = pd.DataFrame.from_records(records, columns=list(COMPARISON_COLUMNS),
                                      index=improvement.index)
    out = pd.concat([improvement, added], axis=1)
    for column in ("runs_resnet", "runs_other"):
        out[column] = out[column].astype("Int64")
    return out
