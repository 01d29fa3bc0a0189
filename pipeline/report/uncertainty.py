"""The uncertainty of a report's comparisons: confidence intervals and the chance one run beats
another.

Every interval is an :class:`Interval`: ``lo``, ``hi``, the ``method`` that made it, its
``level`` (0.95, or None where the method cannot reach a level at that sample size) and the
``n`` it is over. In a report's frames and CSV files an interval of a value ``<v>`` is five
columns: ``<v>_lo``, ``<v>_hi``, ``<v>_method``, ``<v>_level`` and ``<v>_n``
(:meth:`Interval.columns`). The methods (:data:`METHODS`):

- ``order statistics`` (:func:`plant_median_ci`, a median over n plant draws): the
  distribution-free interval [x₍ₖ₎, x₍ₙ₊₁₋ₖ₎] between order statistics, k the largest with
  P(Bin(n, ½) ≤ k − 1) ≤ 2.5 %, so that it covers the true median with probability at least
  95 % whatever the distribution (the interval of ``scipy.stats.quantile_test``). It needs
  n ≥ 6 (with n = 5 even the range covers only 1 − 2/2⁵ = 93.75 %).
- ``range`` (n ≤ 5 plant draws): the smallest and largest value, and n; no level.
- ``percentile bootstrap`` (:func:`median_ci`, a median over seeds, from 6 runs, the
  ``range`` below; :func:`decrease_ci`, the decrease from one architecture's median to the
  subject's, with no level below 6 runs on a side): the 95 % percentile bootstrap of
  ``scipy.stats.bootstrap``, each from its own generator seeded
  :data:`SEED`, so that a report is the same byte for byte. A diverged run counts as +inf, as
  in the medians of :mod:`~.statistics`: a resample whose median run diverged has an
  infinite median, and an interval may reach +inf (“diverged”). A resample of a decrease
  where *both* medians diverged has no decrease; the interval then takes those resamples at
  either end, −inf for its lower bound and 100 % for its upper, so that it holds whatever
  value they stand for (wider, never narrower), and its method says how many there were.
- ``constant``: every value the same (v, v) (e.g. ``none``, whose runs do not depend on the
  seed).

An interval is missing (NaN, method None) only where its value is: no value, or a decrease
whose own median run diverged, or fewer than two runs for a bootstrap.

:func:`p_lower` is the probability that a run of one architecture has a lower norm than a
run of the other, exact from the ranks (``scipy.stats.mannwhitneyu``).
:func:`median_intervals` and :func:`comparison_intervals` add these to the frames of
:func:`~.statistics.distribution_summary` and :func:`~.statistics.improvements`. A best-J
value (a minimum) gets no interval (:data:`UNCERTAINTY_NOTE` says why).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache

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
#: The methods of an interval (its ``method``; None where there is no interval).
ORDER_STATISTICS, RANGE, BOOTSTRAP, CONSTANT = (
    "order statistics", "range", "percentile bootstrap", "constant")
METHODS: tuple[str, ...] = (ORDER_STATISTICS, RANGE, BOOTSTRAP, CONSTANT)
#: The fewest plant draws whose order-statistic interval reaches :data:`CONFIDENCE`.
MIN_ORDER_N = 6


@dataclass(frozen=True)
class Interval:
    """A confidence interval with what it is: ``[lo, hi]`` by ``method`` at ``level``
    (None: no level, e.g. a range) over a sample of ``n``; NaN and method None where none."""

    lo: float
    hi: float
    method: str | None
    level: float | None
    n: int

    def columns(self, prefix: str) -> dict[str, float | str | int | None]:
        """``{prefix}_lo``, ``_hi``, ``_method``, ``_level``, ``_n``."""
        return {f"{prefix}_lo": self.lo, f"{prefix}_hi": self.hi,
                f"{prefix}_method": self.method, f"{prefix}_level": self.level,
                f"{prefix}_n": self.n}


def _missing(n: int) -> Interval:
    return Interval(math.nan, math.nan, None, None, n)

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
    low, high = _bootstrap_result(samples, statistic).confidence_interval
    return float(low), float(high)


def _bootstrap_result(samples: Sequence[np.ndarray], statistic: Callable[..., np.ndarray]):
    """``scipy.stats.bootstrap``'s result (interval and distribution), seeded :data:`SEED`."""
    batch = max(1, _CHUNK // sum(len(s) for s in samples))
    with warnings.catch_warnings():
        # the standard error scipy computes beside the interval is inf - inf with +inf values
        warnings.simplefilter("ignore", RuntimeWarning)
        result = stats.bootstrap(tuple(samples), statistic, n_resamples=N_RESAMPLES,
                                 batch=batch, vectorized=True, paired=False,
                                 confidence_level=CONFIDENCE, method="percentile",
                                 rng=np.random.default_rng(SEED))
    return result


def _constant(values: np.ndarray) -> bool:
    return bool(np.all(values == values[0]))


def median_ci(values: Sequence[float] | np.ndarray) -> Interval:
    """The interval of the median run of ``values`` over the seeds (+inf for a diverged run).

    ``percentile bootstrap`` at 95 % from 6 runs; with fewer, the ``range`` with no level (a
    bootstrap of fewer than 6 runs gives the range anyway, and the range of 5 covers the
    median with probability 93.75 % only); NaN for fewer than two; ``constant`` (v, v) when
    every value is v (every resample's median is v: e.g. ``none``, whose runs do not depend
    on the seed, or all diverged).
    """
    values = np.asarray(values, dtype=float)
    n = len(values)
    if n < 2:
        return _missing(n)
    if _constant(values):
        return Interval(float(values[0]), float(values[0]), CONSTANT, CONFIDENCE, n)
    if n < MIN_ORDER_N:
        return Interval(float(values.min()), float(values.max()), RANGE, None, n)
    low, high = _bootstrap([values], run_median)
    return Interval(low, high, BOOTSTRAP, CONFIDENCE, n)


def median_interval(values: Sequence[float] | np.ndarray) -> tuple[float, float]:
    """``(lo, hi)`` of :func:`median_ci`."""
    interval = median_ci(values)
    return interval.lo, interval.hi


def decrease_ci(resnet: Sequence[float] | np.ndarray,
                other: Sequence[float] | np.ndarray) -> Interval:
    """The 95 % interval of the decrease from the other's median run to the subject's, in %.

    Each architecture's runs are resampled on their own (they are independent draws). A
    resample whose other median run diverged counts as a decrease of 100 %, one whose
    subject median run diverged as -inf. A resample where both diverged has no decrease: it
    is taken as -inf for the lower bound and as 100 % for the upper (the interval holds
    whatever it stands for), and the method says in how many resamples. Missing (NaN) only
    when either has fewer than two runs or the decrease itself is undefined (a median run of
    the sample diverged). ``n``: the smaller of the two samples; with fewer than 6 runs on
    a side the interval has no level (its method says so).
    """
    resnet, other = np.asarray(resnet, dtype=float), np.asarray(other, dtype=float)
    n = min(len(resnet), len(other))
    if n < 2:
        return _missing(n)
    if not (np.isfinite(run_median(resnet)) and np.isfinite(run_median(other))):
        return _missing(n)
    if _constant(resnet) and _constant(other):
        value = float(_decrease(resnet[:1], other[:1])[0])
        return Interval(value, value, CONSTANT, CONFIDENCE, n)

    def statistic(r: np.ndarray, o: np.ndarray, axis: int = -1) -> np.ndarray:
        return _decrease(run_median(r, axis), run_median(o, axis))

    return two_sample_ci(resnet, other, statistic, upper=100.0)


def two_sample_ci(x: np.ndarray, y: np.ndarray, statistic: Callable[..., np.ndarray], *,
                  upper: float = math.inf) -> Interval:
    """The 95 % percentile bootstrap of ``statistic(x, y)``, each sample resampled on its own
    (independent draws), seeded :data:`SEED`. A resample where the statistic is undefined
    (NaN: both median runs diverged) is taken as -inf for the lower bound and as ``upper``
    for the upper, from the same resamples, and the method says in how many; ``n`` the
    smaller sample, with no level below :data:`MIN_ORDER_N` runs on a side."""
    n = min(len(x), len(y))
    result = _bootstrap_result([x, y], statistic)
    undefined = int(np.isnan(np.asarray(result.bootstrap_distribution, dtype=float)).sum())
    level = CONFIDENCE if n >= MIN_ORDER_N else None
    few = "" if level else f"; fewer than {MIN_ORDER_N} runs on a side, so no level"
    if not undefined:
        low, high = result.confidence_interval
        return Interval(float(low), float(high), BOOTSTRAP + few, level, n)
    low = _bootstrap_result([x, y], _at(statistic, -math.inf)).confidence_interval[0]
    high = _bootstrap_result([x, y], _at(statistic, upper)).confidence_interval[1]
    method = (f"{BOOTSTRAP}; in {undefined} of {N_RESAMPLES} resamples both median runs "
              f"diverged, taken at either end{few}")
    return Interval(float(low), float(high), method, level, n)


def _at(statistic: Callable[..., np.ndarray], value: float) -> Callable[..., np.ndarray]:
    """``statistic`` with its undefined (NaN) values replaced by ``value``."""
    def replaced(*samples: np.ndarray, axis: int = -1) -> np.ndarray:
        result = statistic(*samples, axis=axis)
        return np.where(np.isnan(result), value, result)
    return replaced


def decrease_interval(resnet: Sequence[float] | np.ndarray,
                      other: Sequence[float] | np.ndarray) -> tuple[float, float]:
    """``(lo, hi)`` of :func:`decrease_ci`."""
    interval = decrease_ci(resnet, other)
    return interval.lo, interval.hi


@lru_cache(maxsize=256)
def order_statistic_ranks(n: int, level: float = CONFIDENCE) -> tuple[int, int] | None:
    """The 1-based ranks (k, n + 1 - k) of the distribution-free interval of a median over n
    values: k the largest with P(Bin(n, ½) ≤ k − 1) ≤ (1 − level) / 2; None where even the
    range does not reach ``level`` (n < 6 for 95 %)."""
    alpha = (1 - level) / 2
    if n < 1 or stats.binom.cdf(0, n, 0.5) > alpha:
        return None
    k = int(stats.binom.ppf(alpha, n, 0.5))  # least k with cdf(k) >= alpha
    if stats.binom.cdf(k, n, 0.5) > alpha:   # ppf's k may just exceed alpha: step back
        k -= 1
    return k + 1, n - k


def plant_median_ci(values: Sequence[float] | np.ndarray) -> Interval:
    """The interval of the median over plant draws of ``values`` (one per plant draw; +inf a
    diverged median): ``order statistics`` at 95 % from 6 draws, below that the ``range``
    of the values with no level; NaN for none. The point estimate beside it is
    ``numpy.median`` (the mean of the middle two for an even count)."""
    values = np.sort(np.asarray(values, dtype=float))
    n = len(values)
    if n == 0:
        return _missing(0)
    ranks = order_statistic_ranks(n)
    if ranks is None:
        return Interval(float(values[0]), float(values[-1]), RANGE, None, n)
    return Interval(float(values[ranks[0] - 1]), float(values[ranks[1] - 1]),
                    ORDER_STATISTICS, CONFIDENCE, n)


def plant_median_interval(values: Sequence[float] | np.ndarray) -> tuple[float, float]:
    """``(lo, hi)`` of :func:`plant_median_ci`."""
    interval = plant_median_ci(values)
    return interval.lo, interval.hi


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
    ``<metric>_p50_lo``, ``_hi``, ``_method``, ``_level`` and ``_n`` after each
    ``<metric>_p50``: the interval of the median run over the seeds of its plant draw
    (:func:`median_ci`)."""
    groups = _groups(frame)
    empty = frame.iloc[:0]
    out = summary.copy()
    for metric in metrics:
        bounds = [median_ci(run_values(groups.get((_key(p), a), empty), metric))
                  for p, a in zip(summary["plant_seed"], summary["architecture"], strict=True)]
        at = out.columns.get_loc(f"{metric}_p50") + 1
        for offset, end in enumerate(("lo", "hi", "method", "level", "n")):
            out.insert(at + offset, f"{metric}_p50_{end}",
                       pd.Series([getattr(b, end) for b in bounds], index=out.index,
                                 dtype=object if end in ("method", "level") else None))
    return out


#: The columns :func:`comparison_intervals` adds to the improvement frame.
COMPARISON_COLUMNS: tuple[str, ...] = (
    "resnet_lo", "resnet_hi", "other_lo", "other_hi", "improvement_lo", "improvement_hi",
    "improvement_method", "improvement_level", "improvement_n", "p_resnet_lower",
    "runs_resnet", "runs_other")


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
    resnet = study.roles.subject
    groups = _groups(frame)
    empty = frame.iloc[:0]
    medians = {(_key(rec["plant_seed"]), rec["architecture"]): rec
               for rec in summary.to_dict("records")}
    records = []
    for rec in improvement.to_dict("records"):
        row: dict[str, object] = dict.fromkeys(COMPARISON_COLUMNS, math.nan)
        row["improvement_method"] = None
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
                row.update(decrease_ci(ours, theirs).columns("improvement"))
        records.append(row)
    added = pd.DataFrame.from_records(records, columns=list(COMPARISON_COLUMNS),
                                      index=improvement.index)
    out = pd.concat([improvement, added], axis=1)
    for column in ("runs_resnet", "runs_other", "improvement_n"):
        out[column] = out[column].astype("Int64")
    out["improvement_method"] = out["improvement_method"].astype(object)
    return out
