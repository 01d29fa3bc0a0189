"""The best-of-N curve against exact enumeration (tiny M) and brute-force resampling, and
in the Table I report (the smoke study's and the three-plant study's)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pandas as pd
import pytest

from resnet_mc.pipeline.report.best_of_n import best_of_n_curve, shown_n
from resnet_mc.pipeline.report.reference import paper_runs

from .conftest import check_figures

INF = math.inf


def _best(cost, e_rms, seed, chosen):
    """The best-J run of the runs ``chosen`` (ties to the lowest seed), None if all diverged."""
    finished = [i for i in chosen if math.isfinite(cost[i])]
    if not finished:
        return None
    return min(finished, key=lambda i: (cost[i], seed[i]))


def _sample():
    """Nine runs: a tie in J (seeds 5 and 2: seed 2 wins), three diverged, seeds shuffled."""
    cost = np.array([3.0, 1.5, 2.0, INF, 2.0, 0.7, INF, 4.0, INF])
    e_rms = np.array([0.30, 0.21, 0.26, 9.0, 0.24, 0.19, 9.0, 0.35, 9.0])
    seed = np.array([8, 0, 5, 1, 2, 7, 3, 6, 4])
    return cost, e_rms, seed


def test_exact_enumeration_of_every_subset():
    cost, e_rms, seed = _sample()
    m = len(cost)
    curve = best_of_n_curve(cost, e_rms, seed)
    assert list(curve["N"]) == list(range(1, m + 1))
    for n in range(1, m + 1):
        bests = [_best(cost, e_rms, seed, c) for c in itertools.combinations(range(m), n)]
        finished = [b for b in bests if b is not None]
        rec = curve.iloc[n - 1]
        assert rec["p_best_diverged"] == pytest.approx(1 - len(finished) / len(bests),
                                                       abs=1e-14)
        assert rec["expected_best_cost"] == pytest.approx(np.mean(cost[finished]), rel=1e-13)
        assert rec["expected_e_rms_of_best"] == pytest.approx(np.mean(e_rms[finished]),
                                                              rel=1e-13)


def test_brute_force_resampling():
    """N of 400 runs drawn without replacement 20,000 times: the mean of the best-J run's J
    and ‖e_rms‖ within four standard errors of the exact curve."""
    rng = np.random.default_rng(11)
    m, draws = 400, 20_000
    cost = rng.gamma(4.0, 1.0, m)
    cost[rng.random(m) < 0.25] = INF
    e_rms = 0.1 * cost + rng.normal(0, 0.05, m)  # correlated with J, not its function
    seed = rng.permutation(m)
    curve = best_of_n_curve(cost, e_rms, seed)
    order = np.argsort(rng.random((draws, m)), axis=1)  # each row: a random permutation
    for n in (1, 2, 7, 40, 399):
        chosen = order[:, :n]
        sub = cost[chosen]
        key = np.where(np.isfinite(sub), sub, np.nan)
        finished = np.isfinite(sub).any(axis=1)
        pick = np.nanargmin(np.where(finished[:, None], key, 0.0), axis=1)
        best = chosen[np.arange(draws), pick][finished]
        rec = curve.iloc[n - 1]
        for column, values in (("expected_best_cost", cost[best]),
                               ("expected_e_rms_of_best", e_rms[best])):
            se = values.std() / math.sqrt(len(values)) + 1e-12
            assert abs(values.mean() - rec[column]) < 4 * se, (n, column)
        p = 1 - finished.mean()
        assert abs(p - rec["p_best_diverged"]) < 4 * math.sqrt(
            rec["p_best_diverged"] * (1 - rec["p_best_diverged"]) / draws) + 1e-12


def test_the_ends_of_the_curve():
    """N = 1: the mean over the finished runs; N = M: Table I's best-J run."""
    rng = np.random.default_rng(12)
    m = 2000
    cost = np.round(rng.gamma(4.0, 1.0, m), 2)  # many ties in J
    cost[:300] = INF
    e_rms = rng.random(m)
    seed = rng.permutation(m)
    curve = best_of_n_curve(cost, e_rms, seed)
    ok = np.isfinite(cost)
    assert curve.iloc[0]["expected_best_cost"] == pytest.approx(cost[ok].mean(), rel=1e-12)
    assert curve.iloc[0]["p_best_diverged"] == pytest.approx(300 / m, rel=1e-12)
    best = min(np.flatnonzero(ok), key=lambda i: (cost[i], seed[i]))
    last = curve.iloc[-1]
    assert last["expected_best_cost"] == pytest.approx(cost[best], rel=1e-12)
    assert last["expected_e_rms_of_best"] == pytest.approx(e_rms[best], rel=1e-9)
    assert last["p_best_diverged"] == 0.0
    assert (np.diff(curve["expected_best_cost"]) <= 1e-12).all()  # the best only improves
    every = best_of_n_curve(np.full(5, INF), np.full(5, INF), np.arange(5))
    assert every["expected_best_cost"].isna().all() and (every["p_best_diverged"] == 1).all()


def test_the_quoted_n():
    assert shown_n(8, 10_000) == [1, 8]
    assert shown_n(10_000, 10_000) == [1, 10, 100, 1000, 10_000]
    assert shown_n(1000, 10_000) == [1, 10, 100, 1000]
    assert paper_runs() == 10_000


# --- in the report ------------------------------------------------------------------------


def _stored(results, name) -> pd.DataFrame:
    frame = pd.read_parquet(results / name / "runs")
    frame["architecture"] = frame["architecture"].astype(str)
    return frame


def test_the_smoke_report_has_the_curve(smoke):
    _, results, _ = smoke
    folder = results / "smoke" / "report"
    curve = pd.read_csv(folder / "best_of_n.csv")
    assert list(curve.columns) == ["plant_seed", "architecture", "N", "expected_best_cost",
                                   "expected_e_rms_of_best", "p_best_diverged"]
    stored = _stored(results, "smoke")
    table1 = pd.read_csv(folder / "table1.csv").set_index("architecture")
    for arch, runs in stored.groupby("architecture"):
        mine = curve[curve["architecture"] == arch]
        assert list(mine["N"]) == list(range(1, len(runs) + 1))
        ok = runs["status"] == "ok"
        last = mine.iloc[-1]
        if ok.any():  # N = M: Table I's best-J run
            assert last["expected_best_cost"] == pytest.approx(table1.loc[arch, "cost"],
                                                               rel=1e-12)
            assert last["expected_e_rms_of_best"] == pytest.approx(table1.loc[arch, "e_rms"],
                                                                   rel=1e-9)
            assert mine.iloc[0]["expected_best_cost"] == pytest.approx(
                runs.loc[ok, "cost"].mean(), rel=1e-12)
        assert mine.iloc[0]["p_best_diverged"] == pytest.approx((~ok).mean(), abs=1e-12)
    check_figures(folder, ["fig7-best-of-n"])
    index = (folder / "index.md").read_text()
    assert "(best_of_n.csv)" in index and "fig7-best-of-n.png" in index
    assert "Best of N, ResNet (its 8 stored runs" in index
    assert "the paper's N = 10,000 is beyond this study's 8 runs" in index


def test_the_curve_covers_every_plant(plants):
    _, results, _ = plants
    curve = pd.read_csv(results / "plants" / "report" / "best_of_n.csv")
    assert sorted(set(curve["plant_seed"])) == [3, 4, 5]
    assert len(curve) == 3 * 4 * 4  # plants x architectures x N = 1..4


def test_the_sentences_say_from_which_n_the_resnet_leads():
    """A ResNet whose typical run is worse than the other's but whose best runs are better:
    its best of N is the lower only from some N on, and the sentence says from which."""
    import tomllib

    from resnet_mc.pipeline.report.best_of_n import best_of_n_lines, best_of_n_table
    from resnet_mc.pipeline.study import parse_study

    from .test_tables import STUDY

    study = parse_study(tomllib.loads(STUDY), file="hand-made.toml", text=STUDY)
    records = []
    for plant in (0, 1):
        for seed in range(40):
            good = seed % 10 == 0  # 4 of 40 ResNet runs are excellent, the rest poor
            for arch, e in (("resnet", 0.1 if good else 1.0), ("fully-connected", 0.5),
                            ("none", 0.7)):
                cost = 10 * e + seed * 1e-3
                status = "diverged" if arch == "none" and seed < 5 else "ok"
                records.append({"architecture": arch, "plant_seed": plant, "seed": seed,
                                "status": status, "cost": cost, "e_rms": e})
    frame = pd.DataFrame.from_records(records)
    frame["plant_seed"] = frame["plant_seed"].astype("Int64")
    curve = best_of_n_table(study, frame)
    mine = curve[(curve["plant_seed"] == 0)]
    ours = mine[mine["architecture"] == "resnet"]["expected_e_rms_of_best"].to_numpy()
    theirs = mine[mine["architecture"] == "fully-connected"]["expected_e_rms_of_best"].to_numpy()
    first = next(n for n in range(1, 41) if (ours[n - 1:] < theirs[n - 1:]).all())
    assert 1 < first < 40
    lines = best_of_n_lines(study, curve, paper_runs())
    [versus] = [line for line in lines if line.startswith("Best of N, ResNet vs")]
    assert versus.endswith(f"it is the lower from N = {first} on.")
    assert ours[0] > 0.5 and f"{100 * (ours[0] - 0.5) / 0.5:.1f} % higher at N = 1" in versus
    [none] = [line for line in lines if line.startswith("Best of N, None")]
    assert "12.5 % of single runs diverged" in none  # 5 of its 40
    none_curve = mine[mine["architecture"] == "none"]
    assert none_curve.iloc[1]["p_best_diverged"] == pytest.approx(5 * 4 / (40 * 39))


def test_a_best_j_run_of_higher_error_reads_above():
    """The least J need not have the least error: when the best-J run's ‖e_rms‖ is above a
    single run's expected, the sentence says "above" (it said "-0.4 % below")."""
    import tomllib

    from resnet_mc.pipeline.report.best_of_n import best_of_n_lines, best_of_n_table
    from resnet_mc.pipeline.study import parse_study

    from .test_tables import STUDY

    study = parse_study(tomllib.loads(STUDY), file="hand-made.toml", text=STUDY)
    records = [{"architecture": arch, "plant_seed": plant, "seed": seed, "status": "ok",
                "cost": 10 - seed * 1e-2 if arch == "fully-connected" else 10 + seed * 1e-2,
                "e_rms": 0.5 + seed * 1e-2}
               for plant in (0, 1) for seed in range(20)
               for arch in ("resnet", "fully-connected", "none")]
    frame = pd.DataFrame.from_records(records)
    frame["plant_seed"] = frame["plant_seed"].astype("Int64")
    lines = best_of_n_lines(study, best_of_n_table(study, frame), paper_runs())
    [fc] = [line for line in lines if line.startswith("Best of N, Fully-connected")]
    [res] = [line for line in lines if line.startswith("Best of N, ResNet (")]
    mean = 0.5 + 9.5e-2  # a single run's expected ‖e_rms‖; the best-J runs: 0.69 and 0.5
    assert f"{100 * (0.69 - mean) / mean:.1f} % above a single run's expected" in fc
    assert f"{100 * (mean - 0.5) / mean:.1f} % below a single run's expected" in res
