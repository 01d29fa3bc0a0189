"""The reports' intervals and rank probabilities, on seeded synthetic cases with a known
answer (no simulation).

The coverage tests draw 200 samples of 200 runs each from a distribution whose median (and
decrease between two medians) is known; a 95 % interval must cover it in 95 % of them,
within three binomial standard deviations of 200 trials: sqrt(0.95 · 0.05 / 200) = 1.54 %,
so 90.4 % to 99.6 %. The draws are seeded, so the count is the same on every run.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from resnet_mc.pipeline.report import uncertainty
from resnet_mc.pipeline.report.uncertainty import (
    decrease_ci,
    decrease_interval,
    median_interval,
    p_lower,
    plant_median_ci,
    plant_median_interval,
    run_median,
)

TRIALS, SIZE = 200, 200
COVERAGE = (0.95 - 3 * math.sqrt(0.95 * 0.05 / TRIALS), 0.95 + 3 * math.sqrt(0.95 * 0.05 / TRIALS))
INF = math.inf


def _runs(rng: np.random.Generator, size: int, scale: float, diverged: float) -> np.ndarray:
    """Exponential norms of the given scale, a share ``diverged`` of runs +inf."""
    values = rng.exponential(scale, size)
    values[rng.random(size) < diverged] = INF
    return values


def _exp_median(scale: float, diverged: float) -> float:
    """The median of :func:`_runs`' distribution: P(X ≤ x) = (1 - diverged)(1 - e^(-x/scale))."""
    return -scale * math.log(1 - 0.5 / (1 - diverged))


def test_the_median_is_the_reports_inverted_cdf_median():
    rng = np.random.default_rng(1)
    for n in (1, 2, 3, 10, 11, 200):
        x = _runs(rng, n, 1.0, 0.3)
        assert run_median(x) == np.percentile(x, 50, method="inverted_cdf")
    assert run_median(np.array([1.0, INF])) == 1.0 and run_median(np.array([1.0, INF, INF])) == INF


def test_median_interval_covers_the_true_median():
    """Runs with 30 % diverged: the median is finite and the bootstrap meets +inf."""
    rng = np.random.default_rng(2024)
    truth = _exp_median(1.0, 0.3)
    covered = 0
    for _ in range(TRIALS):
        low, high = median_interval(_runs(rng, SIZE, 1.0, 0.3))
        assert low <= high
        covered += low <= truth <= high
    assert COVERAGE[0] <= covered / TRIALS <= COVERAGE[1], covered


def test_decrease_interval_covers_the_true_decrease():
    """The ResNet's runs Exp(1), the other's Exp(2) with 10 % diverged."""
    rng = np.random.default_rng(7)
    ours, theirs = _exp_median(1.0, 0.0), _exp_median(2.0, 0.1)
    truth = 100 * (theirs - ours) / theirs
    covered = 0
    for _ in range(TRIALS):
        low, high = decrease_interval(_runs(rng, SIZE, 1.0, 0.0), _runs(rng, SIZE, 2.0, 0.1))
        covered += low <= truth <= high
    assert COVERAGE[0] <= covered / TRIALS <= COVERAGE[1], covered


def test_intervals_are_scipys_percentile_bootstrap_seeded():
    rng = np.random.default_rng(3)
    x, y = _runs(rng, 50, 1.0, 0.2), _runs(rng, 40, 2.0, 0.0)

    def scipy_interval(samples, statistic):
        result = stats.bootstrap(samples, statistic, n_resamples=uncertainty.N_RESAMPLES,
                                 method="percentile", paired=False, vectorized=True,
                                 rng=np.random.default_rng(uncertainty.SEED))
        return tuple(map(float, result.confidence_interval))

    z = _runs(rng, 30, 3.0, 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # scipy's standard error of +inf
        assert median_interval(x) == scipy_interval((x,), run_median)
    assert decrease_interval(y, z) == scipy_interval(
        (y, z), lambda a, b, axis: 100 * (run_median(b, axis) - run_median(a, axis))
        / run_median(b, axis))
    assert median_interval(x) == median_interval(x.copy())  # the same every time


def test_an_interval_reaches_diverged_when_the_median_run_nearly_did():
    rng = np.random.default_rng(4)
    low, high = median_interval(_runs(rng, 200, 1.0, 0.48))
    assert math.isfinite(low) and high == INF


def test_degenerate_samples():
    assert median_interval([2.0, 2.0, 2.0]) == (2.0, 2.0)  # none: one value whatever the seed
    assert median_interval([INF] * 5) == (INF, INF)  # diverged in every run
    assert all(math.isnan(v) for v in median_interval([1.0]))
    assert plant_median_interval([1.0]) == (1.0, 1.0)  # the range of one plant draw
    assert all(math.isnan(v) for v in plant_median_interval([]))
    assert all(math.isnan(v) for v in decrease_interval([1.0, 2.0], [INF, INF, 3.0]))
    assert decrease_interval([1.0, 1.0], [4.0, 4.0]) == (75.0, 75.0)


def _brute_p_lower(ours, theirs) -> float:
    """Every pair counted: 1 where ours is lower, ½ where equal (inf = inf included)."""
    total = 0.0
    for a in ours:
        for b in theirs:
            total += 1.0 if a < b else 0.5 if a == b else 0.0
    return total / (len(ours) * len(theirs))


@pytest.mark.parametrize("seed", range(4))
def test_p_lower_is_the_pairwise_count(seed):
    rng = np.random.default_rng(seed)
    ours = np.round(_runs(rng, 37, 1.0, 0.2), 1)  # rounded: ties among finished runs too
    theirs = np.round(_runs(rng, 23, 1.5, 0.4), 1)
    assert p_lower(ours, theirs) == pytest.approx(_brute_p_lower(ours, theirs), abs=1e-12)
    assert p_lower(ours, theirs) + p_lower(theirs, ours) == pytest.approx(1.0, abs=1e-12)


def test_p_lower_with_divergence_and_nothing():
    assert p_lower([0.3, 0.5], [INF, INF, INF]) == 1.0  # a finished run beats a diverged one
    assert p_lower([INF, INF], [INF]) == 0.5
    assert math.isnan(p_lower([], [1.0]))


def test_comparison_columns_from_the_rows():
    """comparison_intervals reads each architecture's runs of each plant from the frame."""
    import tomllib

    from resnet_mc.pipeline import report as tables
    from resnet_mc.pipeline.study import parse_study

    from .test_tables import STUDY

    study = parse_study(tomllib.loads(STUDY), file="hand-made.toml", text=STUDY)
    rng = np.random.default_rng(5)
    records = []
    for plant in (0, 1):
        for arch, scale in (("resnet", 1.0), ("fully-connected", 3.0), ("none", 5.0)):
            for seed in range(10):
                value = float(rng.exponential(scale))
                status = "diverged" if arch == "fully-connected" and seed < 3 else "ok"
                records.append({"architecture": arch, "plant_seed": plant, "seed": seed,
                                "status": status, "cost": value, "e_rms": value,
                                "f_tilde_rms": value, "u_rms": value, "e_tail_max": value,
                                "t_end": 1.0})
    frame = pd.DataFrame.from_records(records)
    frame["plant_seed"] = frame["plant_seed"].astype("Int64")
    rows = tables.table1(study, frame)
    summary = uncertainty.median_intervals(study, frame, tables.distribution_summary(
        study, frame), ["e_rms"])
    improvement = uncertainty.comparison_intervals(
        study, frame, tables.improvements(study, rows, summary), summary, ["e_rms"])
    assert list(summary.columns[summary.columns.get_loc("e_rms_p50"):][:3]) == [
        "e_rms_p50", "e_rms_p50_lo", "e_rms_p50_hi"]
    for plant in (0, 1):
        ours = frame[(frame["plant_seed"] == plant) & (frame["architecture"] == "resnet")]
        theirs = frame[(frame["plant_seed"] == plant)
                       & (frame["architecture"] == "fully-connected")]
        values = [np.where(r["status"] == "ok", r["e_rms"], INF) for r in (ours, theirs)]
        rec = improvement[(improvement["plant_seed"] == plant)
                          & (improvement["statistic"] == "median")
                          & (improvement["metric"] == "e_rms")].iloc[0]
        assert (rec["improvement_lo"], rec["improvement_hi"]) == decrease_interval(*values)
        assert (rec["other_lo"], rec["other_hi"]) == median_interval(values[1])
        assert rec["p_resnet_lower"] == _brute_p_lower(*values)
        assert (rec["runs_resnet"], rec["runs_other"]) == (10, 10)
        assert rec["improvement_lo"] <= rec["improvement_pct"] <= rec["improvement_hi"]
        best = improvement[(improvement["plant_seed"] == plant)
                           & (improvement["statistic"] == "best")]
        assert best["improvement_lo"].isna().all()  # a minimum gets no interval
        assert (best.loc[best["metric"] == "e_rms", "p_resnet_lower"] == rec["p_resnet_lower"]
                ).all()
        assert best.loc[best["metric"] == "cost", "p_resnet_lower"].isna().all()
        cell = summary[(summary["plant_seed"] == plant)
                       & (summary["architecture"] == "resnet")].iloc[0]
        assert (cell["e_rms_p50_lo"], cell["e_rms_p50_hi"]) == median_interval(values[0])


# --- in the Table I reports ---------------------------------------------------------------


def test_the_table1_reports_intervals_equal_the_parquet_rows(smoke):
    """summary.csv's and improvement.csv's intervals, recomputed from the stored runs with
    scipy as docs/report.md states them."""
    from resnet_mc.pipeline.storage import ResultsDir, read_runs

    from .test_sensitivity import _decrease, _median, _scipy_interval

    _, results, _ = smoke
    folder = results / "smoke" / "report"
    stored = read_runs(ResultsDir.of(results, "smoke")).to_pandas()
    stored["architecture"] = stored["architecture"].astype(str)

    def runs(arch, metric):
        mine = stored[stored["architecture"] == arch]
        return np.where(mine["status"] == "ok", mine[metric], np.inf)

    summary = pd.read_csv(folder / "summary.csv")
    for rec in summary.to_dict("records"):
        for metric in ("cost", "e_rms", "f_tilde_rms", "u_rms"):
            assert (rec[f"{metric}_p50_lo"], rec[f"{metric}_p50_hi"]) == _scipy_interval(
                (runs(rec["architecture"], metric),), _median)
            assert rec[f"{metric}_p50_lo"] <= rec[f"{metric}_p50"] <= rec[f"{metric}_p50_hi"]
    improvement = pd.read_csv(folder / "improvement.csv")
    median = improvement[improvement["statistic"] == "median"]
    assert len(median) == 4 * 2  # 4 metrics x (fully-connected, shallow-8)
    for rec in median.to_dict("records"):
        ours, theirs = runs("resnet", rec["metric"]), runs(rec["versus"], rec["metric"])
        assert (rec["improvement_lo"], rec["improvement_hi"]) == _scipy_interval(
            (ours, theirs), _decrease)
        assert (rec["other_lo"], rec["other_hi"]) == _scipy_interval((theirs,), _median)
        assert rec["p_resnet_lower"] == _brute_p_lower(ours, theirs)
    assert improvement.loc[improvement["statistic"] == "best", "improvement_lo"].isna().all()
    e_rms = median[(median["versus"] == "fully-connected") & (median["metric"] == "e_rms")]
    rec = e_rms.iloc[0]
    index = (folder / "index.md").read_text()
    assert (f"{rec['improvement_pct']:.2f} % lower than that of Fully-connected "
            f"({rec['other']:.3f}) (95 % CI {rec['improvement_lo']:.2f} to "
            f"{rec['improvement_hi']:.2f} %)") in index
    assert rec["improvement_method"] == "percentile bootstrap"
    assert (rec["improvement_level"], rec["improvement_n"]) == (0.95, 8)
    assert (f"A run of ResNet has a lower ‖e_rms‖ than a run of Fully-connected with "
            f"probability {rec['p_resnet_lower']:.3f}") in index
    assert "percentile bootstrap of scipy.stats.bootstrap" in (folder / "summary.md").read_text()


def _order_interval(values) -> tuple[float, float]:
    """The distribution-free interval of a median as scipy computes it (quantile_test, from
    scipy 1.12), or by hand from the binomial where scipy is older: the widest symmetric pair
    of order statistics (k, n + 1 - k) with P(Bin(n, 1/2) <= k - 1) <= 2.5 %."""
    values = np.sort(np.asarray(values, dtype=float))
    if hasattr(stats, "quantile_test"):
        ci = stats.quantile_test(values, q=float(np.median(values)), p=0.5
                                 ).confidence_interval(0.95)
        return float(ci.low), float(ci.high)
    n = len(values)
    ks = [k for k in range(1, n // 2 + 1) if stats.binom.cdf(k - 1, n, 0.5) <= 0.025]
    return (float(values[max(ks) - 1]), float(values[n - max(ks)])) if ks else (math.nan,) * 2


def test_the_robustness_intervals_are_over_plant_draws(plants):
    """The three-plant study: every interval over its plant draws is the range of 3 values,
    with no level (3 < 6: even the range covers the median with probability 75 % only)."""
    _, results, _ = plants
    folder = results / "plants" / "report"
    improvement = pd.read_csv(folder / "improvement.csv")
    spread = pd.read_csv(folder / "robustness_spread.csv")
    for rec in spread.to_dict("records"):
        mine = improvement[(improvement["versus"] == rec["versus"])
                           & (improvement["statistic"] == rec["statistic"])
                           & (improvement["metric"] == rec["metric"])]
        per_plant = mine["improvement_pct"].dropna().to_numpy()
        assert rec["median_n"] == len(per_plant)
        if len(per_plant):
            np.testing.assert_array_equal([rec["median_lo"], rec["median_hi"]],
                                          [per_plant.min(), per_plant.max()])
            assert rec["median_method"] == "range" and math.isnan(rec["median_level"])
    archs = pd.read_csv(folder / "robustness.csv").set_index("architecture")
    table1 = pd.read_csv(folder / "table1.csv")
    best = table1[table1["status"] == "best"].groupby("architecture")["e_rms"]
    for arch, values in best:
        np.testing.assert_array_equal(
            archs.loc[arch, ["best_e_rms_median_lo", "best_e_rms_median_hi"]].to_numpy(float),
            [values.min(), values.max()])
        assert archs.loc[arch, "best_e_rms_median_method"] == "range"
        assert archs.loc[arch, "best_e_rms_median_n"] == len(values)


# --- a median over few plant draws ---------------------------------------------------------

SMALL_TRIALS = 4000
#: ... of which this many are compared with scipy's interval (the ranks depend on n alone).
SCIPY_TRIALS = 200


@pytest.mark.parametrize("n", range(6, 11))
def test_order_statistic_interval_covers_the_median_at_small_n(n):
    """4000 samples of n log-normal values: the interval covers the true median (1) in at
    least 95 % of them, less three binomial standard deviations (1.0 %). Its exact coverage,
    1 - 2 P(Bin(n, 1/2) <= k - 1) (96.9 % for n = 6, 97.9 % for n = 10), is at least 95 %
    by construction, and the simulated share agrees with it within the same allowance. The
    first :data:`SCIPY_TRIALS` intervals are scipy's (its 4000 calls took 5 s per n)."""
    rng = np.random.default_rng(100 + n)
    samples = rng.lognormal(0.0, 1.0, size=(SMALL_TRIALS, n))
    allowance = 3 * math.sqrt(0.95 * 0.05 / SMALL_TRIALS)
    covered = 0
    for trial, values in enumerate(samples):
        interval = plant_median_ci(values)
        assert (interval.method, interval.level, interval.n) == ("order statistics", 0.95, n)
        if trial < SCIPY_TRIALS:
            assert (interval.lo, interval.hi) == _order_interval(values)
        covered += interval.lo <= 1.0 <= interval.hi
    k = uncertainty.order_statistic_ranks(n)[0]
    exact = 1 - 2 * stats.binom.cdf(k - 1, n, 0.5)
    assert exact >= 0.95
    assert covered / SMALL_TRIALS >= 0.95 - allowance, covered
    assert abs(covered / SMALL_TRIALS - exact) <= allowance, (covered, exact)


@pytest.mark.parametrize("n", range(1, 6))
def test_below_six_plant_draws_the_interval_is_the_range_with_no_level(n):
    """With n = 4 the range covers the median with probability 1 - 2/2**4 = 87.5 %: it is
    given as a range, never as a 95 % interval."""
    values = np.random.default_rng(n).lognormal(size=n)
    interval = plant_median_ci(values)
    assert (interval.lo, interval.hi) == (values.min(), values.max())
    assert (interval.method, interval.level, interval.n) == ("range", None, n)
    assert interval.columns("median") == {
        "median_lo": values.min(), "median_hi": values.max(), "median_method": "range",
        "median_level": None, "median_n": n}


def test_the_range_of_four_covers_less_than_95_percent():
    rng = np.random.default_rng(4)
    samples = rng.lognormal(size=(SMALL_TRIALS, 4))
    covered = np.mean((samples.min(axis=1) <= 1.0) & (1.0 <= samples.max(axis=1)))
    assert abs(covered - 0.875) <= 3 * math.sqrt(0.875 * 0.125 / SMALL_TRIALS)


# --- a decrease whose resamples may both diverge ---------------------------------------------


def _both_diverge_sometimes(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Two samples of 30 runs, 14 of each diverged: the medians are finite (rank 15), but a
    resample's median run diverges on a side in about 40 % of resamples, on both in some."""
    rng = np.random.default_rng(seed)
    ours, theirs = rng.exponential(1.0, 30), rng.exponential(2.0, 30)
    ours[:14] = theirs[:14] = INF
    return ours, theirs


def test_a_decrease_gets_an_interval_when_some_resamples_both_diverged():
    """Before, one resample with both medians diverged made the interval (NaN, NaN) although
    the decrease is defined. Now the undefined resamples are taken at either end: the
    interval is that of the same resamples with them at -inf (lower bound) and at 100 %
    (upper), and its method says how many there were."""
    ours, theirs = _both_diverge_sometimes(11)
    point = 100 * (run_median(theirs) - run_median(ours)) / run_median(theirs)
    assert math.isfinite(point)
    interval = decrease_ci(ours, theirs)

    def decrease(a, b, axis=-1):
        return uncertainty._decrease(run_median(a, axis), run_median(b, axis))

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        plain = stats.bootstrap((ours, theirs), decrease, n_resamples=uncertainty.N_RESAMPLES,
                                method="percentile", paired=False, vectorized=True,
                                rng=np.random.default_rng(uncertainty.SEED))
    dist = plain.bootstrap_distribution
    undefined = int(np.isnan(dist).sum())
    assert undefined > 0 and math.isnan(plain.confidence_interval.low)  # what it was
    for value, bound in ((-INF, 0), (100.0, 1)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            filled = stats.bootstrap(
                (ours, theirs), lambda a, b, axis=-1, v=value: np.where(
                    np.isnan(decrease(a, b, axis)), v, decrease(a, b, axis)),
                n_resamples=uncertainty.N_RESAMPLES, method="percentile", paired=False,
                vectorized=True, rng=np.random.default_rng(uncertainty.SEED))
        assert (interval.lo, interval.hi)[bound] == float(filled.confidence_interval[bound])
    assert not (math.isnan(interval.lo) or math.isnan(interval.hi))
    assert interval.lo <= interval.hi and interval.hi <= 100.0
    assert (interval.level, interval.n) == (0.95, 30)
    assert interval.method == (f"percentile bootstrap; in {undefined} of "
                               f"{uncertainty.N_RESAMPLES} resamples both median runs "
                               "diverged, taken at either end")


def test_the_filled_interval_is_never_narrower_than_the_defined_resamples():
    """Whatever value the undefined resamples stand for, the interval holds the percentile
    interval of the resamples with that value: check it for a few values between."""
    ours, theirs = _both_diverge_sometimes(12)
    interval = decrease_ci(ours, theirs)
    for value in (-1e6, -50.0, 0.0, 50.0, 99.0):
        def filled(a, b, axis=-1, v=value):
            d = uncertainty._decrease(run_median(a, axis), run_median(b, axis))
            return np.where(np.isnan(d), v, d)

        low, high = uncertainty._bootstrap([ours, theirs], filled)
        assert interval.lo <= low and high <= interval.hi


def test_a_decrease_without_undefined_resamples_is_scipys_interval_unchanged():
    rng = np.random.default_rng(3)
    y, z = _runs(rng, 40, 2.0, 0.0), _runs(rng, 30, 3.0, 0.0)
    interval = decrease_ci(y, z)
    assert (interval.lo, interval.hi) == decrease_interval(y, z)
    assert (interval.method, interval.level, interval.n) == ("percentile bootstrap", 0.95, 30)


@pytest.mark.parametrize("n", range(2, 9))
def test_a_median_over_few_seeds_has_no_level(n):
    """Below 6 runs the percentile bootstrap of a median is the range (each extreme carries
    more than 2.5 % of the resampled medians), which covers the median with probability
    1 - 2^(1-n) < 95 %: the interval keeps its numbers but is called a range, with no level.
    From 6 runs it is the 95 % bootstrap."""
    rng = np.random.default_rng(n)
    x = rng.exponential(size=n)
    x[0] = INF
    interval = uncertainty.median_ci(x)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        boot = uncertainty._bootstrap([x], run_median)
    assert (interval.lo, interval.hi) == boot
    if n < 6:
        assert boot == (x.min(), x.max())
        assert (interval.method, interval.level, interval.n) == ("range", None, n)
    else:
        assert (interval.method, interval.level, interval.n) == ("percentile bootstrap",
                                                                 0.95, n)
    ours, theirs = rng.exponential(1.0, n), rng.exponential(2.0, n)
    decrease = decrease_ci(ours, theirs)
    assert (decrease.level is None) == (n < 6)
    assert ("no level" in decrease.method) == (n < 6)
