"""Table I selection, distributions and comparisons on hand-made rows (no simulation)."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pandas as pd
import pytest

from resnet_mc.pipeline import report as tables
from resnet_mc.pipeline.study import parse_study

STUDY = """\
name = "hand-made"
[plant]
seed = [0, 2]
n = 2
[simulation]
t_final = 1.0
dt = 0.1
[controller]
sigma_e = 1.0
sigma_s = 1.0
gamma = 1.0
[monte_carlo]
seeds = 10
weight_init = 0.05
[[architecture]]
name = "resnet"
kind = "resnet"
[[architecture]]
name = "fully-connected"
kind = "fully-connected"
[[architecture]]
name = "none"
kind = "none"
"""

INF = math.inf


def _row(arch, plant, seed, cost, status="ok", t_end=1.0):
    value = INF if status == "diverged" and cost is None else cost
    return {"architecture": arch, "plant_seed": plant, "seed": seed, "status": status,
            "cost": value, "e_rms": value / 10, "f_tilde_rms": value / 5, "u_rms": value + 1,
            "e_tail_max": value / 100, "t_end": t_end}


def _frame(records):
    frame = pd.DataFrame.from_records(records)
    frame["plant_seed"] = frame["plant_seed"].astype("Int64")
    return frame


@pytest.fixture
def study():
    return parse_study(tomllib.loads(STUDY), file="hand-made.toml", text=STUDY)


@pytest.fixture
def frame():
    """Plant 0: resnet with a tie at the least J (seeds 7 and 3) and a diverged run whose
    stored cost is (wrongly) the smallest; fully-connected and none diverged in every run.
    Plant 1: every architecture finished; the resnet tie is between seeds 9 and 4."""
    rows = [
        _row("resnet", 0, 7, 2.0), _row("resnet", 0, 3, 2.0), _row("resnet", 0, 5, 3.0),
        _row("resnet", 0, 1, 0.5, status="diverged", t_end=0.4),
        _row("resnet", 0, 2, INF, status="ok"),          # not finite: never selected
        *[_row("fully-connected", 0, s, None, "diverged", t_end=t)
          for s, t in ((0, 0.3), (1, 0.5), (2, 0.4))],
        *[_row("none", 0, s, None, "diverged", t_end=0.3) for s in range(3)],
        _row("resnet", 1, 9, 1.0), _row("resnet", 1, 4, 1.0), _row("resnet", 1, 6, 1.5),
        _row("fully-connected", 1, 0, 4.0), _row("fully-connected", 1, 1, 3.0),
        _row("none", 1, 0, 5.0), _row("none", 1, 1, 5.0),
    ]
    return _frame(rows)


def test_best_j_excludes_diverged_and_breaks_ties_by_lowest_seed(frame):
    best = tables.select_best(frame)
    got = {(int(p), a): (int(s), c) for p, a, s, c in
           zip(best["plant_seed"], best["architecture"], best["seed"], best["cost"],
               strict=True)}
    assert got == {(0, "resnet"): (3, 2.0), (1, "resnet"): (4, 1.0),
                   (1, "fully-connected"): (1, 3.0), (1, "none"): (0, 5.0)}


@pytest.mark.parametrize("order", range(5))
def test_best_j_does_not_depend_on_row_order(frame, order):
    shuffled = frame.sample(frac=1.0, random_state=order)
    pd.testing.assert_frame_equal(tables.select_best(shuffled), tables.select_best(frame),
                                  check_exact=True)


def test_table1_rows_say_when_every_run_diverged(study, frame):
    rows = tables.table1(study, frame)
    assert [(r.plant_seed, r.architecture) for r in rows] == [
        (p, a) for p in (0, 1) for a in ("resnet", "fully-connected", "none")]
    resnet0, fc0, none0 = rows[:3]
    assert (resnet0.seed, resnet0.cost, resnet0.runs, resnet0.diverged) == (3, 2.0, 5, 1)
    assert resnet0.e_rms == 0.2 and resnet0.status() == "best"
    assert fc0.seed is None and fc0.all_diverged and fc0.status() == "all diverged"
    assert (fc0.runs, fc0.diverged, fc0.t_diverged_median) == (3, 3, 0.4)
    assert math.isnan(fc0.cost)
    assert "diverged in all 3 runs" in fc0.verdict() and "0.4 s" in fc0.verdict()
    markdown = tables.table1_markdown(study, rows, tables.Reference(), pd.DataFrame())
    # the cell is short, its meaning once in a note under the table (issue 27)
    assert "| diverged (t ≈ 0.4 s) |" in markdown
    assert markdown.count("diverged (t ≈ x s): every run of that architecture diverged") == 1
    assert "diverged in all 3 runs" not in markdown
    assert "diverged in all 3 runs" in tables.table1_tex(study, rows)


def test_table1_frame_keeps_every_number(study, frame):
    rows = tables.table1(study, frame)
    written = tables.table1_frame(rows)
    assert list(written["seed"].astype("object").where(written["seed"].notna(), None)) == [
        3, None, None, 4, 1, 0]
    assert written.loc[3, "cost"] == 1.0 and written.loc[1, "status"] == "all diverged"


def test_percentiles_count_a_diverged_run_as_worse_than_any(study):
    rows = [_row("resnet", 0, s, float(s + 1)) for s in range(4)]
    rows += [_row("resnet", 0, s, None, "diverged") for s in range(4, 10)]
    summary = tables.distribution_summary(study, _frame(rows))
    resnet = summary[(summary["architecture"] == "resnet") & (summary["plant_seed"] == 0)]
    rec = resnet.iloc[0]
    assert (rec["runs"], rec["diverged"], rec["cost_min"], rec["cost_p10"]) == (10, 6, 1.0, 1.0)
    assert rec["cost_p50"] == INF and rec["cost_p90"] == INF
    # the same as numpy's inverted-CDF percentiles with +inf for a diverged run
    values = np.array([1, 2, 3, 4] + [INF] * 6)
    assert rec["cost_p10"] == np.percentile(values, 10, method="inverted_cdf")
    empty = summary[summary["architecture"] == "none"].iloc[0]
    assert empty["runs"] == 0 and math.isnan(empty["cost_p50"])


def test_improvement_is_the_decrease_from_the_other_network():
    assert tables.improvement_pct(0.329, 0.912) == pytest.approx(63.93, abs=0.005)
    assert tables.improvement_pct(2.0, 1.0) == -100.0
    assert math.isnan(tables.improvement_pct(1.0, INF))
    assert math.isnan(tables.improvement_pct(math.nan, 1.0))


def test_comparison_says_what_the_data_support(study, frame):
    rows = tables.table1(study, frame)
    summary = tables.distribution_summary(study, frame)
    claims = tables.comparison_claims(study, rows, summary, frame, plant_seed=0)
    text = " ".join(c.text for c in claims)
    assert "Fully-connected diverged in every one of its 3 runs" in text
    assert "no decrease of ‖e_rms‖ of ResNet from Fully-connected can be computed" in text
    assert "kept the loop bounded in 4 of its 5 runs" in text
    assert "None (no network) diverged in every one of its 3 runs" in text
    assert claims[0].kind == "no-comparison" and "%" not in claims[0].text
    assert all(c.text == tables.render(c) == str(c) for c in claims)

    claims = tables.comparison_claims(study, rows, summary, frame, plant_seed=1)
    first = claims[0]
    assert first.text.startswith("Plant seed 1: Best-J runs: the ‖e_rms‖ of ResNet (0.100) is "
                                 "66.67 % lower than that of Fully-connected (0.300)")
    assert (first.base, first.direction, first.value) == ("fully-connected", "lower",
                                                          pytest.approx(200 / 3))
    below = [c for c in claims if c.kind == "count" and c.counts == "below"]
    assert [(c.subject, c.value, c.n) for c in below] == [("resnet", 3, 3),
                                                          ("fully-connected", 2, 2)]
    assert "(5.000)" in below[0].text


def test_robustness_over_plants(study, frame):
    rows = tables.table1(study, frame)
    summary = tables.distribution_summary(study, frame)
    improvement = tables.improvements(study, rows, summary)
    archs, spread = tables.robustness(study, rows, summary, improvement)
    by = archs.set_index("architecture")
    assert by.loc["fully-connected", "plants_all_diverged"] == 1
    assert by.loc["resnet", "plants_beating_none"] == 2  # none diverged on plant 0
    assert by.loc["fully-connected", "plants_beating_none"] == 1
    best_e = spread[(spread["statistic"] == "best") & (spread["metric"] == "e_rms")].iloc[0]
    assert (best_e["plants"], best_e["plants_defined"], best_e["plants_resnet_better"]) == (
        2, 1, 1)
    assert best_e["median"] == pytest.approx(100 * (0.3 - 0.1) / 0.3)


def test_reference_numbers_come_from_one_file():
    table1 = tables.load_reference("paper-table1")
    assert table1.values["resnet"] == {"e_rms": 0.329, "f_tilde_rms": 3.395, "u_rms": 24.332}
    assert table1.values["fully-connected"] == {"e_rms": 0.912, "f_tilde_rms": 9.636,
                                                "u_rms": 24.816}
    assert table1.values["shallow-10"]["e_rms"] == 0.727
    assert table1.values["shallow-100"]["f_tilde_rms"] == 4.979
    assert table1.improvement == {"e_rms": 63.93, "f_tilde_rms": 64.77}
    # the quoted improvement is the one the paper's Table I implies
    for metric, pct in table1.improvement.items():
        implied = tables.improvement_pct(table1.values["resnet"][metric],
                                         table1.values["fully-connected"][metric])
        assert implied == pytest.approx(pct, abs=0.005)
    emod = tables.load_reference("paper-emod")
    assert emod.values["resnet"] == {"e_rms": 0.269, "f_tilde_rms": 4.669, "u_rms": 23.194}
    assert (emod.ultimate_bound, emod.weights_from) == (0.15, "paper-table1")
    assert tables.load_reference("smoke").empty
    assert tables.load_reference("robustness").improvement["e_rms"] == 63.93


def test_where_the_baseline_diverges_each_network_is_named(study):
    """Issue 26, item 7: with the baseline diverged and every network finishing some run
    (a partial study), the old sentence ended "Never did: none.", which reads as the
    architecture ``none``; each network now has its own count."""
    rows = [_row("resnet", 0, s, 2.0 + s) for s in range(3)]
    rows += [_row("fully-connected", 0, 0, 4.0),
             _row("fully-connected", 0, 1, None, "diverged", t_end=0.5)]
    rows += [_row("none", 0, s, None, "diverged", t_end=0.3) for s in range(2)]
    frame = _frame(rows)
    table = tables.table1(study, frame)
    summary = tables.distribution_summary(study, frame)
    claims = tables.comparison_claims(study, table, summary, frame, plant_seed=0)
    text = " ".join(c.text for c in claims)
    assert "Never did" not in text and ": none." not in text
    finished = {c.subject: (c.value, c.n) for c in claims if c.counts == "finished"}
    assert finished == {"resnet": (3, 3), "fully-connected": (1, 2)}
    assert "Fully-connected kept the loop bounded in 1 of its 2 runs." in text
