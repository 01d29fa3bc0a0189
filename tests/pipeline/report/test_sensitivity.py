"""``mc report`` on a swept study: the sensitivity report, through the real CLI.

A small sweep (2 values of σ_e × 2 plant draws × 3 seeds, tiny networks, a 1 s horizon) is
run and reported by the installed ``mc``; every number of the written tables is recomputed
here from the Parquet rows with plain pandas (no code of the report stage).
"""

from __future__ import annotations

import math
import re

import numpy as np
import pandas as pd
import pytest

from resnet_mc.pipeline.report import paper_claim

from .conftest import check_figures, invoke

CELL = ["sigma_e", "plant_seed", "architecture"]
OTHERS = ["fully-connected", "shallow-8"]  # what the ResNet is compared with (not none)
FIGURES = ["sensitivity-improvement-sigma_e", "sensitivity-diverged-sigma_e"]


@pytest.fixture(scope="module")
def swept(sweep):
    """The sweep run and reported: (study file, results, report folder, mc report's output)."""
    study, results, done = sweep
    return study, results, results / "tiny-sweep" / "report", done


@pytest.fixture(scope="module")
def expected(swept) -> pd.DataFrame:
    """The sensitivity table recomputed from the Parquet rows with pandas alone."""
    _, results, _, _ = swept
    rows = pd.read_parquet(results / "tiny-sweep" / "runs")
    rows["architecture"] = rows["architecture"].astype(str)
    records = []
    for (sigma_e, plant, arch), runs in rows.groupby(CELL):
        finished = runs[runs["status"] == "ok"].sort_values(["cost", "seed"])
        best = finished.iloc[0] if len(finished) else None
        record = {"sigma_e": sigma_e, "plant_seed": plant, "architecture": arch,
                  "runs": len(runs), "diverged": int((runs["status"] == "diverged").sum()),
                  "best_seed": None if best is None else int(best["seed"])}
        for metric in ("e_rms", "f_tilde_rms"):
            record[f"best_{metric}"] = math.nan if best is None else float(best[metric])
            values = sorted(np.where(runs["status"] == "ok", runs[metric], np.inf))
            record[f"median_{metric}"] = values[math.ceil(len(values) / 2) - 1]
        records.append(record)
    table = pd.DataFrame(records).set_index(CELL)
    resnet = table.xs("resnet", level="architecture")
    for statistic in ("best", "median"):
        for metric in ("e_rms", "f_tilde_rms"):
            ours = resnet[f"{statistic}_{metric}"].reindex(table.index.droplevel(2)).to_numpy()
            theirs = table[f"{statistic}_{metric}"].to_numpy()
            with np.errstate(invalid="ignore"):
                pct = 100 * (theirs - ours) / theirs
            pct[~(np.isfinite(ours) & np.isfinite(theirs))] = np.nan
            table[f"decrease_{statistic}_{metric}_pct"] = pct
    return table


def _written(report) -> pd.DataFrame:
    return pd.read_csv(report / "sensitivity.csv").set_index(CELL)


def test_the_study_exercises_divergence(expected):
    """The grid has what the report must handle: an architecture that diverged in every
    run at one gain and finished at the other, and a median run that diverged."""
    fc = expected.xs("fully-connected", level="architecture")
    assert (fc.loc[0.8, "diverged"] == [0, 3]).all()
    assert (fc.loc[5.0, "diverged"] == 0).all()
    shallow = expected.loc[(0.8, 23, "shallow-8")]
    assert shallow["diverged"] == 2 and math.isinf(shallow["median_e_rms"])
    assert math.isfinite(shallow["best_e_rms"])


def test_sensitivity_table_equals_the_parquet_rows(swept, expected):
    _, _, report, _ = swept
    written = _written(report)
    assert sorted(written.index) == sorted(expected.index)  # every grid point x plant x arch
    written = written.loc[expected.index]
    assert (written["runs"] == expected["runs"]).all() and (written["runs"] == 3).all()
    assert (written["diverged"] == expected["diverged"]).all()
    assert np.allclose(written["diverged_share"], expected["diverged"] / expected["runs"])
    np.testing.assert_array_equal(written["best_seed"].to_numpy(float),  # NaN: all diverged
                                  expected["best_seed"].to_numpy(float))
    for column in ("best_e_rms", "best_f_tilde_rms", "median_e_rms", "median_f_tilde_rms"):
        np.testing.assert_allclose(written[column], expected[column], rtol=1e-12,
                                   equal_nan=True, err_msg=column)
    for arch in OTHERS:
        mine, theirs = written.xs(arch, level=2), expected.xs(arch, level=2)
        for statistic in ("best", "median"):
            for metric in ("e_rms", "f_tilde_rms"):
                column = f"decrease_{statistic}_{metric}_pct"
                np.testing.assert_allclose(mine[column], theirs[column], rtol=1e-9,
                                           equal_nan=True, err_msg=f"{arch} {column}")
    for arch in ("resnet", "none"):  # not compared
        assert written.xs(arch, level=2)["decrease_best_e_rms_pct"].isna().all()
    # "FC diverged": where it diverged in every run, and where its median run diverged
    fc = written.xs("fully-connected", level=2)
    assert fc.loc[(0.8, 23), "comparison_best"] == "other diverged"
    assert (fc.loc[5.0, "comparison_best"] == "compared").all()
    assert written.loc[(0.8, 23, "shallow-8"), "comparison_median"] == "other diverged"
    assert written.loc[(0.8, 23, "shallow-8"), "comparison_best"] == "compared"
    md = (report / "sensitivity.md").read_text()
    assert "| FC diverged | FC diverged | FC diverged | FC diverged |" in md
    assert "Shallow NN, 8 neurons diverged" in md  # the network's label, not its kind's


def test_spread_over_plants_equals_the_parquet_rows(swept, expected):
    _, _, report, _ = swept
    spread = pd.read_csv(report / "sensitivity_spread.csv")
    claim = paper_claim()
    for arch in OTHERS:
        for statistic in ("best", "median"):
            for metric in ("e_rms", "f_tilde_rms"):
                column = f"decrease_{statistic}_{metric}_pct"
                for sigma_e in (0.8, 5.0):
                    cells = expected.xs(arch, level=2).loc[sigma_e]
                    values = cells[column].dropna()
                    rec = spread[(spread["versus"] == arch) & (spread["statistic"] == statistic)
                                 & (spread["metric"] == metric)
                                 & (spread["sigma_e"] == sigma_e)].iloc[0]
                    assert rec["plants"] == 2 and rec["plants_compared"] == len(values)
                    assert rec["plants_resnet_lower"] == (values > 0).sum()
                    assert rec["median_pct"] == pytest.approx(values.median(), rel=1e-12)
                    assert rec["p10_pct"] == pytest.approx(values.quantile(0.1), rel=1e-12)
                    assert rec["p90_pct"] == pytest.approx(values.quantile(0.9), rel=1e-12)
                    if arch == "fully-connected":
                        assert rec["paper_pct"] == claim[metric]
                        assert rec["plants_at_least_paper"] == (values >= claim[metric]).sum()
    divergence = pd.read_csv(report / "sensitivity_divergence.csv").set_index(
        ["sigma_e", "architecture"])
    per = expected.groupby(["sigma_e", "architecture"])
    np.testing.assert_allclose(divergence.loc[per.size().index, "diverged_share"],
                               per["diverged"].sum() / per["runs"].sum())
    all_div = (expected["diverged"] == expected["runs"]).groupby(["sigma_e", "architecture"])
    assert (divergence.loc[per.size().index, "plants_all_diverged"] == all_div.sum()).all()


def test_index_states_the_claim_from_the_data(swept, expected):
    _, _, report, done = swept
    index = (report / "index.md").read_text()
    claim = paper_claim()["e_rms"]
    assert "## What the sweep shows about the paper's claim" in index
    assert f"{claim:.2f} %" in index
    fc = expected.xs("fully-connected", level="architecture")
    resnet = expected.xs("resnet", level="architecture")
    lower = (fc["decrease_best_e_rms_pct"] > 0).sum()
    fc_gone = (fc["best_seed"].isna() & resnet["best_seed"].notna()).sum()
    assert f"on {lower + fc_gone} of {len(fc)} (grid point, plant draw) pairs" in index
    for sigma_e in (0.8, 5.0):
        values = fc.loc[sigma_e, "decrease_best_e_rms_pct"].dropna()
        size = (f"{values.iloc[0]:.1f} %" if len(values) == 1 else
                f"median {values.median():.1f} %")
        assert f"σ_e = {sigma_e:g}: {size}" in index, size
    reached = (fc["decrease_best_e_rms_pct"] >= claim).sum()
    assert f"on {reached} of the {fc['decrease_best_e_rms_pct'].notna().sum()}" in index
    for name in ["sensitivity.md", "sensitivity.csv", "sensitivity_spread.csv",
                 "sensitivity_divergence.csv"] + [f"{s}.png" for s in FIGURES]:
        assert f"({name})" in index, name
    # the re-simulation checks: one per grid point, each the stored J
    checks = re.findall(r"^- sigma_e=.*: stored J .*: same$", index, flags=re.M)
    assert len(checks) == 2 and "MISMATCH" not in index
    assert not re.search(r"table1\.(md|csv|tex)", index)  # no Table I ([report] names one)
    assert not (report / "table1.md").exists()
    assert "ResNet vs fully-connected" in done.stdout
    assert done.stdout.splitlines()[-1].startswith(f"report: {report / 'index.html'} (index.md ")
    assert "Traceback" not in done.stderr


def test_figures_are_images(swept):
    _, _, report, _ = swept
    check_figures(report, FIGURES)


def test_weights_from_is_refused_for_a_sweep(swept):
    study, results, _, _ = swept
    done = invoke("report", study, "--results", results, "--weights-from", study)
    assert done.returncode == 2 and "sweeps sigma_e" in done.stderr, done.stderr


def test_the_claim_and_the_papers_settings_come_from_the_reference_file():
    from resnet_mc.pipeline.report import load_reference

    text = ('[improvement]\nstudies = ["a"]\ne_rms = 50.0\n\n[settings]\nsigma_e = 3.0\n'
            'dt = 1e-3\n')
    assert paper_claim(text) == {"e_rms": 50.0}
    assert load_reference("b", text).improvement == {}  # quoted for "a" only
    assert load_reference("b", text).settings == {"sigma_e": 3.0, "dt": 1e-3}
    shipped = load_reference("sensitivity")
    assert shipped.settings["sigma_e"] == 2.0 and set(paper_claim()) == {"e_rms", "f_tilde_rms"}


def _scipy_interval(samples, statistic) -> tuple[float, float]:
    """The reports' interval, as docs/report.md states it: scipy's percentile bootstrap,
    2000 resamples, a generator seeded 0; NaN for a sample of fewer than two."""
    import warnings

    from scipy import stats

    if min(len(s) for s in samples) < 2:
        return math.nan, math.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # its standard error of +inf values
        result = stats.bootstrap(samples, statistic, n_resamples=2000, method="percentile",
                                 paired=False, vectorized=True, rng=np.random.default_rng(0))
    return tuple(map(float, result.confidence_interval))


def _median(x, axis=-1):
    return np.percentile(x, 50, axis=axis, method="inverted_cdf")


def _decrease(resnet, other, axis=-1):
    """The decrease between the median runs; 100 % where only the other's diverged."""
    ours, theirs = _median(resnet, axis), _median(other, axis)
    with np.errstate(invalid="ignore"):
        return np.where(np.isinf(theirs), 100.0, 100 * (theirs - ours) / theirs)


def test_intervals_equal_the_parquet_rows(swept):
    """Every interval and P(lower) of sensitivity.csv, recomputed from the Parquet rows with
    scipy and a pairwise count (no code of the report stage)."""
    _, results, report, _ = swept
    rows = pd.read_parquet(results / "tiny-sweep" / "runs")
    rows["architecture"] = rows["architecture"].astype(str)
    written = _written(report)
    values = {key: np.where(runs["status"] == "ok", runs["e_rms"], np.inf)
              for key, runs in rows.groupby(CELL)}
    for key, rec in written.iterrows():
        low, high = _scipy_interval((values[key],), _median)
        np.testing.assert_array_equal([rec["median_e_rms_lo"], rec["median_e_rms_hi"]],
                                      [low, high], err_msg=str(key))
        if key[2] not in OTHERS:
            assert math.isnan(rec["p_resnet_lower_e_rms"])
            continue
        ours, theirs = values[(key[0], key[1], "resnet")], values[key]
        pairs = (ours[:, None] < theirs[None, :]) + 0.5 * (ours[:, None] == theirs[None, :])
        assert rec["p_resnet_lower_e_rms"] == pytest.approx(pairs.mean(), abs=1e-12)
        expected = ((math.nan, math.nan) if math.isnan(rec["decrease_median_e_rms_pct"])
                    else _scipy_interval((ours, theirs), _decrease))
        np.testing.assert_array_equal(
            [rec["decrease_median_e_rms_pct_lo"], rec["decrease_median_e_rms_pct_hi"]],
            expected, err_msg=str(key))
    spread = pd.read_csv(report / "sensitivity_spread.csv")
    for rec in spread[spread["metric"] == "e_rms"].to_dict("records"):
        cells = written.xs(rec["versus"], level=2).loc[rec["sigma_e"]]
        per_plant = cells[f"decrease_{rec['statistic']}_e_rms_pct"].dropna().to_numpy()
        # 2 plant draws: the range, with no level (the order statistics need 6)
        bounds = ([per_plant.min(), per_plant.max()] if len(per_plant) else [math.nan] * 2)
        np.testing.assert_array_equal([rec["median_pct_lo"], rec["median_pct_hi"]], bounds)
        assert rec["median_pct_n"] == len(per_plant)
        if len(per_plant):
            assert rec["median_pct_method"] == "range" and math.isnan(rec["median_pct_level"])
        assert rec["p_resnet_lower_median"] == np.median(cells["p_resnet_lower_e_rms"])
    md = (report / "sensitivity.md").read_text()
    fc = written.loc[(5.0, 22, "fully-connected")]
    assert (f"{fc['decrease_median_e_rms_pct']:.1f} % [{fc['decrease_median_e_rms_pct_lo']:.1f}, "
            f"{fc['decrease_median_e_rms_pct_hi']:.1f}]") in md
    assert "percentile bootstrap of scipy.stats.bootstrap (2000 resamples" in md
