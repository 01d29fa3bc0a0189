"""The numbers of a comparison: per shared architecture, plant draw and metric, the median
run of each study with its interval, the difference B − A and the relative change, each with
its interval, P(B lower) and the runs behind them (:func:`comparison_frame`).

Everything is over the runs of one plant draw, matched by plant seed (a plant from a file is
the one “plant draw” of its study); a diverged run counts as +inf, as in the reports
(:func:`~.uncertainty.run_values`). The definitions are those of the reports'
(:mod:`~.uncertainty`), with study A in the place of the “other” network and study B in the
subject's:

- ``median_a``, ``median_b``: the median run (rank ⌈n/2⌉), with :func:`~.uncertainty.median_ci`.
- ``difference`` = median_b − median_a, in the metric's units; +inf where only B's median
  run diverged, −inf where only A's did, NaN where both did. Its interval
  (:func:`difference_ci`): the percentile bootstrap of :func:`~.uncertainty.decrease_ci`'s
  scheme, each study's runs resampled on their own, 2,000 resamples from
  ``numpy.random.default_rng(0)``, 95 %; a resample where only one median diverged is ±inf,
  one where both did is taken at either end (−inf for the lower bound, +inf for the upper).
- ``relative_pct`` = 100 (median_b − median_a) / median_a, base A: the negated decrease
  ``−decrease_ci(b, a)`` (the same resamples, the same seed), its bounds swapped.
- ``p_b_lower``: :func:`~.uncertainty.p_lower` (b, a), the chance that a run of B has the
  lower metric than a run of A, Mann–Whitney U / (n_a n_b), ties counting ½.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd

from resnet_mc.pipeline.report.selection import plant_keys, plant_value
from resnet_mc.pipeline.report.uncertainty import (
    CONFIDENCE,
    CONSTANT,
    Interval,
    decrease_ci,
    median_ci,
    p_lower,
    run_median,
    run_values,
    two_sample_ci,
)

#: The interval's columns: ``<v>_lo``, ``_hi``, ``_method``, ``_level``, ``_n``.
_ENDS = ("lo", "hi", "method", "level", "n")


def _difference(b: np.ndarray, a: np.ndarray) -> np.ndarray:
    """``b − a`` elementwise; +inf − +inf (both medians diverged) is NaN."""
    with np.errstate(invalid="ignore"):
        return b - a


def difference_ci(b: Sequence[float] | np.ndarray, a: Sequence[float] | np.ndarray
                  ) -> Interval:
    """The 95 % percentile-bootstrap interval of median(b) − median(a) (module docstring).

    Missing (NaN, method None) where either sample has fewer than two runs or a median run of
    the samples diverged (the difference is then ±inf or undefined); ``constant`` where every
    run of each is one value; no level with fewer than 6 runs on a side.
    """
    b, a = np.asarray(b, dtype=float), np.asarray(a, dtype=float)
    n = min(len(a), len(b))
    if n < 2 or not (np.isfinite(run_median(b)) and np.isfinite(run_median(a))):
        return Interval(math.nan, math.nan, None, None, n)
    if np.all(b == b[0]) and np.all(a == a[0]):
        value = float(b[0] - a[0])
        return Interval(value, value, CONSTANT, CONFIDENCE, n)

    def statistic(x: np.ndarray, y: np.ndarray, axis: int = -1) -> np.ndarray:
        return _difference(run_median(x, axis), run_median(y, axis))

    return two_sample_ci(b, a, statistic)


def relative_ci(b: Sequence[float] | np.ndarray, a: Sequence[float] | np.ndarray) -> Interval:
    """The interval of 100 (median(b) − median(a)) / median(a): ``decrease_ci(b, a)``
    negated, its bounds swapped."""
    d = decrease_ci(b, a)
    return Interval(-d.hi, -d.lo, d.method, d.level, d.n)


def relative_pct(b: float, a: float) -> float:
    """100 (b − a) / a, base a: +inf where only b is +inf, −100 where only a is, NaN where
    both are, or a is 0."""
    if math.isinf(a) and math.isinf(b):
        return math.nan
    if math.isinf(b):
        return math.inf
    if math.isinf(a):
        return -100.0
    return math.nan if a == 0 else 100.0 * (b - a) / a


def _columns(prefix: str, interval: Interval) -> dict[str, object]:
    return {f"{prefix}_{end}": getattr(interval, end) for end in _ENDS}


def comparison_frame(a: pd.DataFrame, b: pd.DataFrame, architectures: Sequence[str],
                     plants: Sequence[int], metrics: Sequence[str]) -> pd.DataFrame:
    """One row per architecture (in the order given), plant key (−1: a plant from a file)
    and metric of the stored rows ``a`` and ``b`` of the two studies; columns in the module
    docstring, plus the runs and the diverged runs of each (``runs_a``, ``diverged_a``, …).
    """
    groups = [dict(tuple(f.assign(_plant=plant_keys(f)).groupby(["_plant", "architecture"],
                                                                 sort=False)))
              for f in (a, b)]
    records = []
    for arch in architectures:
        for plant in plants:
            runs_a, runs_b = (g[(plant, arch)] for g in groups)
            for metric in metrics:
                va, vb = run_values(runs_a, metric), run_values(runs_b, metric)
                ma, mb = float(run_median(va)), float(run_median(vb))
                records.append({
                    "architecture": arch, "plant_seed": plant_value(plant), "metric": metric,
                    "runs_a": len(va), "diverged_a": int(np.isinf(va).sum()),
                    "runs_b": len(vb), "diverged_b": int(np.isinf(vb).sum()),
                    "median_a": ma, **_columns("median_a", median_ci(va)),
                    "median_b": mb, **_columns("median_b", median_ci(vb)),
                    "difference": float(_difference(np.float64(mb), np.float64(ma))),
                    **_columns("difference", difference_ci(vb, va)),
                    "relative_pct": relative_pct(mb, ma),
                    **_columns("relative_pct", relative_ci(vb, va)),
                    "p_b_lower": p_lower(vb, va),
                })
    frame = pd.DataFrame.from_records(records)
    frame["plant_seed"] = frame["plant_seed"].astype("Int64")
    return frame
