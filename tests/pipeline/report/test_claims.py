"""Claims and their one renderer (issue 26): every sentence of "What the data support" is a
record first; a bound is true of the value as printed, a percentage is of its base, a tie is
a tie, a count says what it counts over, and a user's study gets no paper numbers. Fresh
small reports (smoke, three plants, e-mod) are checked against their own CSV files by the
independent :mod:`claims_naive`."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace

import pandas as pd
import pytest

from resnet_mc.pipeline.report.claims import (
    Claim,
    bound_above,
    claims_json,
    from_record,
    render,
)
from tests.pipeline.report.claims_naive import problems


def _decrease(subject_value: float, other_value: float, **more) -> Claim:
    from resnet_mc.pipeline.report.claims import direction

    return Claim("decrease", "lorenz", metric="e_rms", statistic="median",
                 subject="resnet", other="shallow-100", subject_label="ResNet",
                 other_label="Shallow NN, 100 neurons", subject_value=subject_value,
                 other_value=other_value, base="shallow-100",
                 value=100 * (other_value - subject_value) / other_value,
                 direction=direction(subject_value, other_value), tolerance=1e-9, **more)


def test_a_bound_is_true_of_the_value_as_printed():
    # item 1: paper-emod's best-J run, max ‖e‖ over t >= T/2 = 0.1461149 ("below 0.146")
    for value in (0.1461149, 0.146, 0.1459999, 1e-5, 2.0):
        bound = bound_above(value)
        assert float(f"{bound:.3f}") > value
        assert bound - value <= 1e-3 + 1e-12
    claim = Claim("bound", "paper-emod", subject="resnet", subject_label="ResNet",
                  subject_value=0.1461149, value=bound_above(0.1461149), seed=2871,
                  other="paper", other_value=0.15, direction="lower")
    assert "stays below 0.147 " in claim.text and "0.146115" in claim.text


def test_a_decrease_is_worded_against_its_base():
    # item 2: Lorenz medians, ResNet 1.884489, shallow-100 1.816584: the ResNet's is 3.74 %
    # above the shallow net's (its base); never "3.74 % below the ResNet's"
    claim = _decrease(1.884489, 1.816584)
    assert claim.direction == "higher" and claim.value == pytest.approx(-3.738, abs=5e-4)
    assert claim.text == ("Median runs: the ‖e_rms‖ of ResNet (1.884) is 3.74 % higher than "
                          "that of Shallow NN, 100 neurons (1.817).")
    # the same numbers with the other base: the shallow net's is 3.60 % below the ResNet's
    flipped = replace(claim, base="resnet", value=100 * (1.884489 - 1.816584) / 1.884489)
    assert "the ‖e_rms‖ of Shallow NN, 100 neurons (1.817) is 3.60 % lower than that of " \
           "ResNet (1.884)" in flipped.text


def test_a_tie_with_the_baseline_is_a_tie():
    # item 5: smoke's fully-connected J differs from none's by a relative 1e-11 to 1e-9
    tie = _decrease(3.4375743845 * (1 + 6e-10), 3.4375743845)
    assert tie.direction == "equal" and "equals that of" in tie.text and "%" not in tie.text
    assert _decrease(3.0, 3.4375743845).direction == "lower"


def test_a_count_says_what_it_counts_over():
    # item 6: init-scale's "lower on 99 of 100 pairs", 42 of them where the DNN diverged
    lower = Claim("count", "init-scale", counts="lower", metric="e_rms", statistic="best",
                  subject="resnet", other="fully-connected", subject_label="ResNet",
                  other_label="Fully-connected", value=57, n=58,
                  unit="(grid point, plant draw) pair", over="where both finished")
    assert "is lower than that of Fully-connected on 57 of the 58 (grid point, plant " \
           "draw) pairs where both finished." in lower.text
    gone = Claim("count", "init-scale", counts="other-diverged", subject="resnet",
                 other="fully-connected", subject_label="ResNet",
                 other_label="Fully-connected", value=42, n=100,
                 unit="(grid point, plant draw) pair")
    assert gone.text == ("Fully-connected diverged in every run while ResNet finished on 42 "
                         "of 100 (grid point, plant draw) pairs.")
    # item 12: counts agree in number
    one = Claim("count", "mine", counts="all-diverged", subject="resnet",
                subject_label="ResNet", value=1, n=1, unit="plant draw")
    assert one.text == "ResNet diverged in every run on 1 of 1 plant draw."


def test_claims_json_is_deterministic_and_reads_back():
    claims = [_decrease(1.884489, 1.816584), _decrease(0.5, 1.0, plant_seed=3)]
    text = claims_json(claims)
    assert text == claims_json(claims) and json.loads(text)[0]["id"] == \
        "lorenz/decrease-e_rms-median-resnet-shallow-100"
    assert json.loads(text)[1]["id"].endswith("-plant-3")
    for record in json.loads(text):
        assert {"id", "text", "kind", "metric", "statistic", "subject", "other",
                "subject_value", "other_value", "value", "base", "direction", "interval",
                "level", "method", "n", "unit"} <= set(record)
        assert render(from_record(record)) == record["text"]
    with pytest.raises(ValueError, match="same id"):
        claims_json([claims[0], claims[0]])


def test_fresh_reports_claims_hold(smoke, plants, emod):
    for study, results, _ in (smoke, plants, emod):
        folder = results / study.stem / "report"
        assert (folder / "claims.json").exists()
        assert problems(folder) == [], study.stem
        index = (folder / "index.md").read_text()
        for record in json.loads((folder / "claims.json").read_text()):
            assert f"- {record['text']}" in index


def test_smoke_ties_and_the_partial_wording(smoke):
    study, results, _ = smoke
    folder = results / "smoke" / "report"
    records = {r["id"]: r for r in json.loads((folder / "claims.json").read_text())}
    frame = pd.read_parquet(results / "smoke" / "runs")
    none = frame.loc[frame["architecture"] == "none", "cost"].iloc[0]
    dense = frame.loc[frame["architecture"] == "fully-connected", "cost"]
    ties = int(((dense - none).abs() <= 1e-9 * dense.abs().clip(lower=abs(none))).sum())
    below = records["smoke/count-below-cost-fully-connected-none"]
    assert below["value"] == int(((none - dense) > 1e-9 * abs(none)).sum()) < 4
    assert records["smoke/count-tie-cost-fully-connected-none"]["value"] == ties > 0
    assert "Never did: none" not in (folder / "index.md").read_text()


def test_plants_report_has_no_paper_and_a_bound_above_its_value(plants, emod):
    for study, results, _ in (plants, emod):
        records = json.loads((results / study.stem / "report" / "claims.json").read_text())
        assert all(r["paper_value"] is None for r in records)  # a user's study
        assert "paper" not in " ".join(r["text"] for r in records)
    records = json.loads((emod[1] / "smoke-emod" / "report" / "claims.json").read_text())
    bounds = [r for r in records if r["kind"] == "bound"]
    assert bounds and all(r["value"] > r["subject_value"] for r in bounds)


def test_a_corrupted_claim_is_found(smoke, tmp_path):
    study, results, _ = smoke
    copy = tmp_path / "report"
    shutil.copytree(results / "smoke" / "report", copy)
    records = json.loads((copy / "claims.json").read_text())
    first = next(r for r in records if r["kind"] == "decrease")
    first["value"] = -first["value"]  # the decrease against the wrong sign / base
    (copy / "claims.json").write_text(json.dumps(records))
    found = problems(copy)
    assert any(first["id"] in p and "base" in p for p in found), found


@pytest.fixture(scope="module")
def swept(ablation, tmp_path_factory):
    """The tiny ablation (a sweep of 2 gains × 2 plant draws with identity and the frozen
    ResNet) and the same without identity, run and reported: their report folders."""
    from tests.pipeline.report.conftest import invoke
    from tests.pipeline.report.decomposition_naive import STUDY

    _, results, _ = ablation
    folders = [results / "tiny-ablation" / "report"]
    user = STUDY[:STUDY.index("[report]")]  # a user's study: no reference, no paper numbers
    sweep = user.replace('[[architecture]]\nname = "identity"\nkind = "identity"\n', "")
    no_dense = sweep.replace('name = "tiny-ablation"', 'name = "no-dense"')
    no_dense = no_dense[:no_dense.index("[[architecture]]")] + "\n\n".join(
        block for block in no_dense[no_dense.index("[[architecture]]"):].split("\n\n")
        if 'kind = "fully-connected"' not in block and "[report]" not in block
        and "comparator" not in block)
    for name, text in (("tiny-sweep", sweep.replace('name = "tiny-ablation"',
                                                    'name = "tiny-sweep"')),
                       ("no-dense", no_dense)):
        folder = tmp_path_factory.mktemp(name)
        (folder / "study.toml").write_text(text)
        for command, extra in (("run", ("--jobs", "1", "--quiet")), ("report", ())):
            done = invoke(command, folder / "study.toml", "--results", folder / "results",
                          *extra)
            assert done.returncode == 0, done.stdout + done.stderr
        folders.append(folder / "results" / name / "report")
    return folders


def test_fresh_sweep_claims_hold(swept):
    ablation, sweep, no_dense = swept
    for folder in swept:
        assert problems(folder) == [], folder
        index = (folder / "index.md").read_text()
        records = json.loads((folder / "claims.json").read_text())
        assert all(f"- {r['text']}" in index for r in records)
        assert not any(" 1 plant draws" in r["text"] for r in records)  # in number
        if folder is not ablation:  # a user's study: no paper numbers
            assert not any("paper" in r["text"] for r in records)
    assert any(r["paper_value"] for r in json.loads((ablation / "claims.json").read_text()))
    kinds = {r["kind"] for r in json.loads((ablation / "claims.json").read_text())}
    assert {"share", "count", "median-decrease", "design"} <= kinds
    assert "share" not in {r["kind"] for r in json.loads((sweep / "claims.json").read_text())}


def test_a_copy_named_like_the_paper_quotes_no_paper(tmp_path):
    """Item 12: the paper's numbers come with a declared reference, not with the study's
    name: the smoke study renamed paper-table1 (without ``[report] reference``) gets
    claims about its own architectures and no paper number. The old report matched the
    name and quoted the paper's Table I beside the smoke study's nets."""
    from tests.pipeline.report.conftest import STUDIES, invoke

    study = tmp_path / "paper-table1.toml"
    study.write_text((STUDIES / "smoke.toml").read_text().replace('name = "smoke"',
                                                                  'name = "paper-table1"'))
    for command, extra in (("run", ("--jobs", "1", "--quiet")), ("report", ())):
        done = invoke(command, study, "--results", tmp_path / "results", *extra)
        assert done.returncode == 0, done.stdout + done.stderr
    folder = tmp_path / "results" / "paper-table1" / "report"
    records = json.loads((folder / "claims.json").read_text())
    assert records and all(r["paper_value"] is None for r in records)
    assert "paper" not in (folder / "table1.md").read_text().split("**What the data")[1]
    assert problems(folder) == []


def test_a_sweep_without_a_fully_connected_dnn_compares_what_is_there(swept):
    """Item 12: "The study has no ResNet and fully-connected DNN to compare" although a
    ResNet is there; now the ResNet is held against the network the study has."""
    records = json.loads((swept[2] / "claims.json").read_text())
    text = " ".join(r["text"] for r in records)
    assert "no ResNet and fully-connected DNN" not in text
    assert {r["other"] for r in records if r["kind"] == "median-decrease"} == {"resnet-frozen"}


def test_an_interval_that_ends_in_divergence_reads_back():
    """A decrease's interval ends at -inf where, in some resamples, the subject's median
    run diverged: it is kept (as "-inf" in claims.json) and said, not dropped."""
    import math

    claim = replace(_decrease(1.0, 2.0), interval=(-math.inf, 80.0), level=0.95,
                    method="percentile bootstrap", n=10)
    record = json.loads(claims_json([claim]))[0]
    assert record["interval"] == ["-inf", 80.0] and "(95 % CI −∞ to 80.00 %)" in record["text"]
    assert render(from_record(record)) == record["text"]


def test_an_increase_prints_its_band_in_the_sign_of_its_interval():
    """A negative median decrease reads as an increase: its interval and its 10–90 % band are
    both negated (init-scale's ‖f̃_rms‖ printed '44.0 % increase (95 % CI 28.2 to 58.9 %)
    (10–90 %: -59.0 to -27.6 %)')."""
    claim = Claim("median-decrease", study="s", metric="f_tilde_rms", statistic="best",
                  subject="resnet", subject_label="ResNet", other="fully-connected",
                  other_label="Fully-connected", value=-44.0, base="fully-connected",
                  interval=(-58.9, -28.2), level=0.95, method="order statistics", n=10,
                  unit="plant draw", over="where both finished",
                  extra={"band": [-59.0, -27.6]})
    assert ("Median 44.0 % increase (95 % CI over plant draws 28.2 to 58.9 %) (10–90 % over "
            "the plant draws: 27.6 to 59.0 %)") in render(claim)
