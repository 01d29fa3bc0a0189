"""The best-of-N curve against exact enumeration (tiny M) and brute-force resampling, and
in the Table I report (the smoke study's and the three-plant study's)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pandas as pd
import pytest

from resnet_mc.pipeline.report.reference import paper_runs
from resnet_mc.pipeline.report.table1.best_of_n import best_of_n_curve, shown_n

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

    from resnet_mc.pipeline.report.table1.best_of_n import best_of_n_claims, best_of_n_table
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
    lines = [str(c) for c in best_of_n_claims(study, curve, paper_runs())]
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

    from resnet_mc.pipeline.report.table1.best_of_n import best_of_n_claims, best_of_n_table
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
    lines = [str(c) for c in best_of_n_claims(study, best_of_n_table(study, frame), paper_runs())]
    [fc] = [line for line in lines if line.startswith("Best of N, Fully-connected")]
    [res] = [line for line in lines if line.startswith("Best of N, ResNet (")]
    mean = 0.5 + 9.5e-2  # a single run's expected ‖e_rms‖; the best-J runs: 0.69 and 0.5
    assert f"{100 * (0.69 - mean) / mean:.1f} % above a single run's expected" in fc
    assert f"{100 * (mean - 0.5) / mean:.1f} % below a single run's expected" in res


# --- the figure and its caption -------------------------------------------------------------


def _two_plants(runs: int = 40):
    """The hand-made study (plant seeds 0 and 1) with ``runs`` runs per plant draw and
    architecture; on plant 1 the fully-connected net diverged in every run."""
    import tomllib

    from resnet_mc.pipeline.report.table1.best_of_n import best_of_n_table
    from resnet_mc.pipeline.study import parse_study

    from .test_tables import STUDY

    study = parse_study(tomllib.loads(STUDY), file="hand-made.toml", text=STUDY)
    rng = np.random.default_rng(5)
    records = [{"architecture": arch, "plant_seed": plant, "seed": seed,
                "status": "diverged" if arch == "fully-connected" and plant == 1 else "ok",
                "cost": float(rng.gamma(4.0, 1.0)), "e_rms": float(rng.random())}
               for plant in (0, 1) for seed in range(runs)
               for arch in ("resnet", "fully-connected", "none")]
    frame = pd.DataFrame.from_records(records)
    frame["plant_seed"] = frame["plant_seed"].astype("Int64")
    return study, best_of_n_table(study, frame)


def _curves_and_marks(fig, paper_n):
    """Per axes of ``fig``'s two panels: (the curves' y-data, how many vertical lines at
    the paper's N)."""
    out = []
    for ax in fig.axes[:2]:
        marks = [line for line in ax.lines
                 if len(set(np.asarray(line.get_xdata(), dtype=float))) == 1]
        assert all(float(line.get_xdata()[0]) == paper_n for line in marks)
        out.append(([np.asarray(line.get_ydata()) for line in ax.lines if line not in marks],
                    len(marks)))
    return out


def test_the_figure_draws_every_plant_draw_and_the_caption_says_what_is_drawn():
    """Two plant draws of 40 runs: one curve per architecture and plant draw where it
    finished a run (fully-connected diverged on plant 1: none there), and the paper's N
    (here 50: within all 80 runs of an architecture, beyond one plant draw's 40) is
    neither marked nor said to be (the report said "the dotted line marks the paper's N"
    and drew only the first plant draw)."""
    from resnet_mc.pipeline.report.table1.best_of_n import best_of_n_caption, best_of_n_figure

    study, curve = _two_plants()
    caption = best_of_n_caption(study, 50, curve)
    fig = best_of_n_figure(study, curve, 50, "t")
    for ys, marks in _curves_and_marks(fig, 50):
        assert marks == 0
        assert len(ys) == 5  # resnet x 2, fully-connected x 1, none x 2
    top = _curves_and_marks(fig, 50)[0][0]
    expected = []
    for arch in ("resnet", "fully-connected", "none"):
        for plant in (0, 1):
            c = curve[(curve["plant_seed"] == plant) & (curve["architecture"] == arch)]
            cost = c["expected_best_cost"].to_numpy()
            if np.isfinite(cost).any():
                expected.append(100 * (1 - cost[-1] / cost[0]))
    assert [y[-1] for y in top] == pytest.approx(expected, rel=1e-12)
    assert "dotted line" not in caption
    assert "the paper's N = 50 is beyond this study's 40 runs per plant draw" in caption
    assert "one curve per architecture and plant draw (all 2, plant seeds 0 to 1)" in caption
    assert "no curve where an architecture diverged in every run (Fully-connected on 1 " \
           "plant draws)" in caption
    keys = [t.get_text() for t in fig.legends[0].get_texts()]
    assert keys == ["ResNet", "Fully-connected (1 of 2 plant draws)", "None (no network)"]

    caption = best_of_n_caption(study, 10, curve)  # within one plant draw's 40: marked
    assert "the dotted line marks the paper's N = 10." in caption
    fig = best_of_n_figure(study, curve, 10, "t")
    assert [marks for _, marks in _curves_and_marks(fig, 10)] == [1, 1]


def test_the_caption_of_the_plants_report_is_that_of_its_csv(plants):
    """The three-plant report: its caption names every plant draw and, read off
    best_of_n.csv, on how many plant draws each architecture has no curve."""
    _, results, _ = plants
    folder = results / "plants" / "report"
    curve = pd.read_csv(folder / "best_of_n.csv")
    index = (folder / "index.md").read_text()
    [caption] = [p for p in index.split("\n\n") if p.startswith("The best-J run of N runs")]
    absent = {arch: int(sum(c.groupby("plant_seed")["expected_best_cost"].count() == 0))
              for arch, c in curve.groupby("architecture", sort=False)}
    assert "all 3, plant seeds 3 to 5" in caption and "shows the first" not in caption
    assert set(absent) == {"resnet", "fully-connected", "shallow-8", "none"}
    study_labels = {"resnet": "ResNet", "fully-connected": "Fully-connected",
                    "shallow-8": "Shallow NN, 8 neurons", "none": "None (no network)"}
    for arch, k in absent.items():
        named = f"{study_labels[arch]} on {k}"
        assert (named in caption) == (0 < k < 3), (arch, k)
    assert "the paper's N = 10,000 is beyond this study's 4 runs per plant draw" in caption


# --- the same bytes on every host ----------------------------------------------------------


def _scalar_pairwise(values: list[float]) -> float:
    """The fixed-order sum of best_of_n.pairwise_sum, one Python float at a time."""
    width = 1 << max(len(values) - 1, 0).bit_length()
    tree = values + [0.0] * (width - len(values))
    while width > 1:
        width //= 2
        tree = [tree[i] + tree[i + width] for i in range(width)]
    return tree[0]


def _scalar_curve(cost, e_rms, seed):
    """best_of_n_curve in plain Python floats (no numpy sum, dot or SIMD loop): the same
    weights, each sum in the same fixed order."""
    m = len(cost)
    order = sorted(range(m), key=lambda i: (cost[i], seed[i]))
    finished = [i for i in order if math.isfinite(cost[i])]
    f = len(finished)
    w = [1.0 / m] * f
    p, rows = 1.0, []
    for n in range(1, m + 1):
        p *= max(m - f - (n - 1.0), 0.0) / (m - (n - 1.0))
        support = min(f, m - n + 1)
        if n > 1:
            ratio = n / ((n - 1) * (m - n + 1))
            w = [w[j] * (max(float(m - j) - (n - 1), 0.0) * ratio) if j < support else w[j]
                 for j in range(f)]
        total = _scalar_pairwise(w[:support])
        if total > 0:
            c = _scalar_pairwise([w[j] * cost[finished[j]] for j in range(support)]) / total
            e = _scalar_pairwise([w[j] * e_rms[finished[j]] for j in range(support)]) / total
        else:
            c = e = math.nan
        rows.append((c, e, p))
    return rows


def test_the_curve_is_the_same_number_whatever_the_host():
    """best_of_n.csv's sums must not depend on numpy's SIMD width or BLAS kernel (re-made
    on an AVX2 host, 6,736 of its lines differed in the last digit from the AVX-512
    host's): the curve equals, bit for bit, a transcription in Python floats with every sum
    in the same fixed order; its runs in another order give the same bytes; and it is as
    close to the correctly rounded sums (math.fsum) as a pairwise sum is."""
    from resnet_mc.pipeline.report.table1.best_of_n import pairwise_sum

    rng = np.random.default_rng(13)
    m = 700
    cost = rng.gamma(4.0, 1.0, m)
    cost[rng.random(m) < 0.3] = INF
    e_rms = rng.random(m)
    seed = rng.permutation(m)
    curve = best_of_n_curve(cost, e_rms, seed)
    rows = _scalar_curve(cost.tolist(), e_rms.tolist(), seed.tolist())
    got = curve[["expected_best_cost", "expected_e_rms_of_best", "p_best_diverged"]]
    differ = ~((got.to_numpy() == np.array(rows)) | (got.isna().to_numpy()
                                                    & np.isnan(np.array(rows))))
    assert not differ.any(), f"{differ.any(axis=1).sum()} of {m} N differ, first at N = " \
                             f"{np.flatnonzero(differ.any(axis=1))[:1] + 1}"
    shuffle = rng.permutation(m)
    again = best_of_n_curve(cost[shuffle], e_rms[shuffle], seed[shuffle])
    assert curve.to_csv(index=False) == again.to_csv(index=False)
    # the sum itself: a row alone or in a stack, contiguous or not, the same bytes
    x = rng.random((3, 1001)) * 10.0 ** rng.integers(-30, 30, (3, 1001))
    alone = [pairwise_sum(row) for row in x]
    assert np.array_equal(pairwise_sum(x), alone)
    assert np.array_equal(pairwise_sum(np.asfortranarray(x)), alone)
    assert [float(a) for a in alone] == [_scalar_pairwise(row.tolist()) for row in x]
    for row, a in zip(x, alone, strict=True):
        assert a == pytest.approx(math.fsum(row), rel=12 * np.finfo(float).eps)
    assert pairwise_sum(np.zeros((2, 0))).tolist() == [0.0, 0.0]
