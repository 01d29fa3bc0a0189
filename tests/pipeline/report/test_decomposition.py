"""The decomposition of the ResNet's advantage (shortcut feedback, initial weights, learning).

A small ablation (2 values of σ_e × 2 plant draws × 3 seeds, tiny networks, a 1 s horizon)
is run by ``mc run``; :func:`decomposition_report` is made of its stored rows, and every
number it writes is recomputed from the Parquet rows with plain pandas (no code of the
report stage: :mod:`.decomposition_naive`). A second frame, the same rows with some runs
marked diverged, exercises the comparator falling back to ``none`` and a step that ends in
divergence; a third, where the comparator diverged, each step that can end the divergence
(and none that does).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from resnet_mc.pipeline.report.decomposition.report import decomposition_report
from resnet_mc.pipeline.report.selection import read_frame
from resnet_mc.pipeline.storage import ResultsDir
from resnet_mc.pipeline.study import load_study

from .conftest import check_figures
from .decomposition_naive import (
    DOCTOR,
    KEY,
    METRICS,
    STEPS,
    doctored,
    expected_table,
    rescued,
)


@pytest.fixture(scope="module")
def ran(ablation):
    """The study run: (study, results root, its stored rows as pandas reads them)."""
    path, results, _ = ablation
    rows = pd.read_parquet(results / "tiny-ablation" / "runs")
    rows["architecture"] = rows["architecture"].astype(str)
    return load_study(path), results, rows


@pytest.fixture(scope="module", params=list(DOCTOR))
def made(request, ran, tmp_path_factory):
    """(the rows, the report folder, what decomposition_report returned)."""
    study, results, rows = ran
    frame = read_frame(ResultsDir.of(results, study.name))
    frame, rows = DOCTOR[request.param](frame), DOCTOR[request.param](rows)
    folder = tmp_path_factory.mktemp(request.param)
    return rows, folder, decomposition_report(study, frame, folder)


def test_the_frames_exercise_divergence(ran):
    """What the report must handle: a comparator that diverged (the DNN, then none), the
    comparator falling back to none, and a frozen ResNet whose median run diverged."""
    _, _, rows = ran
    for frame, fallback in ((rows, 0), (doctored(rows), 2)):
        table = expected_table(frame).xs("e_rms", level="metric")
        assert math.isinf(table.loc[(0.8, 23, "best"), "values"][0])
        assert ((table["comparator"] == "none")
                & table["values"].map(lambda v: math.isfinite(v[0]))).sum() == fallback
        assert table["split"].sum() >= 4
    marked = expected_table(doctored(rows)).loc[(2.0, 23, "median", "e_rms")]
    assert math.isinf(marked["values"][2]) and math.isfinite(marked["values"][3])


def test_the_rescued_frame_exercises_every_ending(ran):
    """Where the comparator diverged: each step ends the divergence on some draw, and on one
    nothing does; where identity finished, there is a split from identity."""
    _, _, rows = ran
    table = expected_table(rescued(rows)).xs("e_rms", level="metric")
    assert table["values"].map(lambda v: math.isinf(v[0])).all()
    assert table["ended_by"].to_dict() == {
        (0.8, 22, "best"): "weights", (0.8, 22, "median"): "never",
        (0.8, 23, "best"): "feedback", (0.8, 23, "median"): "feedback",
        (2.0, 22, "best"): "learning", (2.0, 22, "median"): "learning",
        (2.0, 23, "best"): "feedback", (2.0, 23, "median"): "feedback"}
    assert table["from_identity_share_learning"].notna().sum() == 4


def test_every_draw_equals_the_parquet_rows(made):
    rows, folder, made = made
    expected = expected_table(rows)
    written = pd.read_csv(folder / "decomposition.csv", keep_default_na=False,
                          na_values=[""]).set_index(KEY)
    assert sorted(written.index) == sorted(expected.index)
    written = written.loc[expected.index]
    assert (written["comparator"] == expected["comparator"]).all()
    values = np.array(expected["values"].tolist())
    for k, role in enumerate(("comparator", "identity", "frozen", "resnet")):
        np.testing.assert_allclose(written[f"value_{role}"], values[:, k], rtol=1e-12)
    np.testing.assert_allclose(written["total_pct"], expected["total_pct"], rtol=1e-9)
    for step in STEPS:
        assert (written[f"outcome_{step}"] == expected[f"outcome_{step}"]).all()
        compared = expected[f"outcome_{step}"] == "compared"
        np.testing.assert_allclose(written.loc[compared, f"step_{step}"],
                                   expected.loc[compared, f"step_{step}"], rtol=1e-9)
        assert written.loc[~compared, f"step_{step}"].isna().all()
        np.testing.assert_allclose(written[f"share_{step}"], expected[f"share_{step}"],
                                   rtol=1e-9, atol=1e-12)
    # a reason wherever there are no shares, and the shares sum to 1 where there are
    split = expected["split"]
    assert written.loc[split, "reason"].isna().all()
    assert written.loc[~split, "reason"].notna().all()
    diverged = expected["values"].map(lambda v: any(map(math.isinf, v)))
    assert written.loc[diverged, "reason"].str.startswith("diverged: ").all()
    total = written.loc[split, [f"share_{s}" for s in STEPS]].sum(axis=1)
    np.testing.assert_allclose(total, 1.0, rtol=1e-9)
    # where the comparator diverged: which step ends it, the split from identity
    assert (written["ended_by"].fillna("") == expected["ended_by"].fillna("")).all()
    for column in ("from_identity_pct", "from_identity_share_weights",
                   "from_identity_share_learning"):
        np.testing.assert_allclose(written[column], expected[column], rtol=1e-9, atol=1e-12)
    returned = made.table.set_index(KEY).loc[expected.index]  # what the lead gets back
    np.testing.assert_array_equal(returned["total"].to_numpy(), written["total"].to_numpy())


def test_spread_over_plant_draws_equals_the_parquet_rows(made):
    rows, folder, made = made
    expected = expected_table(rows)
    spread = pd.read_csv(folder / "decomposition_spread.csv", keep_default_na=False,
                         na_values=[""])
    assert len(spread) == 2 * 2 * len(METRICS)
    for rec in spread.to_dict("records"):
        at = expected.xs((rec["sigma_e"], rec["statistic"], rec["metric"]),
                         level=["sigma_e", "statistic", "metric"])
        split = at[at["split"]]
        assert rec["draws"] == 2 and rec["draws_split"] == len(split)
        assert rec["draws_vs_baseline"] == (at["comparator"] == "none").sum()
        for column in ("total_pct", *(f"share_{s}" for s in STEPS)):
            for name, q in (("median", 0.5), ("p10", 0.1), ("p90", 0.9)):
                want = split[column].quantile(q) if len(split) else math.nan
                assert rec[f"{column}_{name}"] == pytest.approx(want, rel=1e-9, nan_ok=True)
        for step in STEPS:
            outcome = at[f"outcome_{step}"]
            lower = ((outcome == "compared") & (at[f"step_{step}"] > 0)).sum()
            start = (outcome == "starts from divergence").sum()
            assert rec[f"{step}_lower"] == lower
            assert rec[f"{step}_from_divergence"] == start
            assert rec[f"{step}_to_divergence"] == (outcome == "ends in divergence").sum()
            assert rec[f"{step}_helps"] == lower + start
        assert pd.isna(rec["not_split"]) == bool(at["split"].all())
        ended = at["ended_by"]
        assert rec["draws_diverged"] == ended.notna().sum()
        for ending in (*STEPS, "never"):
            assert rec[f"ended_{ending}"] == (ended == ending).sum()
        assert rec["ended_no_runs"] == 0
        rescued = at[at["from_identity_share_learning"].notna()]
        assert rec["draws_from_identity"] == len(rescued)
        for column in ("from_identity_pct", "from_identity_share_weights",
                       "from_identity_share_learning"):
            for name, q in (("median", 0.5), ("p10", 0.1), ("p90", 0.9)):
                want = rescued[column].quantile(q) if len(rescued) else math.nan
                assert rec[f"{column}_{name}"] == pytest.approx(want, rel=1e-9, abs=1e-12,
                                                                 nan_ok=True)


def _pct(share: float) -> str:
    return f"{round(100 * share)} %"


def _fine(share: float) -> str:
    """A share in percent to a decimal, to one significant digit where that shows 0.0."""
    value = 100 * share
    return f"{value:.1f} %" if value == 0 or abs(value) >= 0.05 else f"{value:.1g} %"


#: How the sentences name what ends the divergence.
ENDERS = {"feedback": "the shortcut's feedback alone", "weights": "the frozen initial weights",
          "learning": "learning", "never": "nothing (the adaptive ResNet diverges too)"}


def _endings(ended: pd.Series) -> list[tuple[str, int]]:
    counts = ended.value_counts()
    return [(ENDERS[e], int(counts[e])) for e in ENDERS if e in counts]


def _check_divergence_sentences(sentences, expected, statistic, run):
    """At sigma_e = 2 (the paper's): on how many draws the comparator diverged, which step
    ends it on how many, the split from identity; at 0.8 the same compactly."""
    diverged = "the fully-connected DNN and `none` diverge on "
    at = expected.xs((2.0, statistic, "e_rms"), level=["sigma_e", "statistic", "metric"])
    ended = at["ended_by"].dropna()
    lines = [k for k, s in enumerate(sentences) if s.startswith(f"At σ_e = 2, on {run}, "
                                                                 f"{diverged}")]
    assert len(lines) == (1 if len(ended) else 0)
    if len(ended):
        line = sentences[lines[0]]
        n = len(ended)
        assert f"{diverged}{'all 2 plant draws' if n == 2 else f'{n} of the 2 plant draws'}; "\
            in line
        parts = _endings(ended)
        first, count = parts[0]
        said = [f"{first} {'end' if first == ENDERS['weights'] else 'ends'} the divergence on "
                + ("all of them" if count == n else f"{count} of them")]
        said += [f"{name} on {'the other ' if k == len(parts) - 1 and c > 1 else ''}{c}"
                 for k, (name, c) in enumerate(parts[1:], start=1)]
        assert ", ".join(said) in line
        frozen_too = "weights" not in set(ended) and set(ended) & {"learning", "never"}
        assert ("(the frozen ResNet diverges where identity does)" in line) == bool(frozen_too)
        split = at[at["from_identity_share_learning"].notna()]
        if len(split):
            after = sentences[lines[0] + 1]
            pct, learning = split["from_identity_pct"] / 100, split["from_identity_share_learning"]
            assert after.startswith("Where identity finishes, measured from identity's ‖e_rms‖")
            assert (f"lowers it by a median {_pct(pct.median())} (10–90 %: "
                    f"{round(100 * pct.quantile(0.1))} to {_pct(pct.quantile(0.9))})") in after
            assert (f"learning giving {_fine(learning.median())} (10–90 %: "
                    f"{_fine(learning.quantile(0.1))[:-2]} to {_fine(learning.quantile(0.9))}) "
                    "of that decrease and the initial weights "
                    f"{_fine(split['from_identity_share_weights'].median())}") in after
    at = expected.xs((0.8, statistic, "e_rms"), level=["sigma_e", "statistic", "metric"])
    ended = at["ended_by"].dropna()
    compact = [k for k, s in enumerate(sentences)
               if s.startswith(f"At the other grid points, on {run}, {diverged}")]
    assert len(compact) == (1 if len(ended) else 0)
    if len(ended):
        line = sentences[compact[0]]
        parts = ", ".join(f"{name} {'ends it ' if not k else ''}on {c}"
                          for k, (name, c) in enumerate(_endings(ended)))
        assert f"σ_e = 0.8: {len(ended)} of 2 ({parts})" in line
        split = at[at["from_identity_share_learning"].notna()]
        if len(split):
            after = sentences[compact[0] + 1]
            learning = split["from_identity_share_learning"]
            k = len(split)
            assert after.startswith("Where they diverge and identity finishes, learning gives")
            assert (f"σ_e = 0.8: {_fine(learning.median())} ({_fine(learning.quantile(0.1))[:-2]}"
                    f" to {_fine(learning.quantile(0.9))}; a "
                    f"{_pct(split['from_identity_pct'].median() / 100)} decrease, on {k} plant "
                    f"draw{'s' if k != 1 else ''})") in after


def _check_divergence_tables(section, page, expected):
    """The section's table of where the comparator diverged, and each draw's row."""
    e_rms = expected.xs("e_rms", level="metric")
    if not e_rms["ended_by"].notna().any():
        assert "### Where the comparator diverged" not in section
        return
    assert "### Where the comparator diverged, ‖e_rms‖" in section
    assert "**measured from the identity feedback, not from the comparator**" in section
    for (sigma_e, statistic), at in e_rms.groupby(["sigma_e", "statistic"]):
        ended = at["ended_by"]
        counts = " | ".join(str((ended == e).sum()) for e in ENDERS)
        run = "best-J run" if statistic == "best" else "median run"
        assert (f"| {sigma_e:g} | {run} | {ended.notna().sum()} of 2 | {counts} |"
                in section)
    for (sigma_e, plant, statistic), rec in e_rms.iterrows():
        if pd.isna(rec["ended_by"]):
            continue
        cell = "—" if math.isnan(rec["from_identity_pct"]) else (
            f"{rec['from_identity_pct']:.1f} %, "
            + ("—" if math.isnan(rec["from_identity_share_learning"])
               else _fine(rec["from_identity_share_learning"])))
        row = next(r for r in page.splitlines()
                   if r.startswith(f"| {sigma_e:g} | {plant} | {statistic} |"))
        assert row.endswith(f"| {rec['ended_by']} | {cell} |")


def test_sentences_and_markdown_say_the_numbers(made):
    rows, folder, made = made
    expected = expected_table(rows)
    page = (folder / "decomposition.md").read_text()
    section = "\n".join(made.lines)
    assert section.startswith("## Where the ResNet's advantage comes from")
    assert all(f"- {line}" in section for line in made.sentences)
    assert "(decomposition.md)" in section and "(decomposition-e_rms.png)" in section
    for statistic, run in (("median", "the median run"), ("best", "the best-J run")):
        at = expected.xs((2.0, statistic, "e_rms"), level=["sigma_e", "statistic", "metric"])
        shares = at.loc[at["split"], "share_learning"]
        headline = [s for s in map(str, made.sentences)
                    if s.startswith(f"At σ_e = 2, on {run}") and " diverge on " not in s]
        if not len(shares):  # left out where the comparator diverged on every draw
            assert (not headline if at["ended_by"].notna().all()
                    else "cannot be split" in headline[0])
        else:
            line = headline[0]
            assert (f"learning gives {_pct(shares.median())} (10–90 %: "
                    f"{round(100 * shares.quantile(0.1))} to "
                    f"{_pct(shares.quantile(0.9))})") in line
            assert f"so {round(100 - 100 * shares.median())} % of it is there before" in line
            assert f"over the {len(shares)} of 2 plant draws" in line
        other = next(s for s in map(str, made.sentences)
                     if s.startswith(f"At the other grid points, on {run}, learning gives"))
        at = expected.xs((0.8, statistic, "e_rms"), level=["sigma_e", "statistic", "metric"])
        shares = at.loc[at["split"], "share_learning"]
        if len(shares):
            assert f"σ_e = 0.8: {_pct(shares.median())} (" in other
            assert f"on {len(shares)} of 2 plant draws" in other
        else:
            assert "σ_e = 0.8: not split on any plant draw" in other
        _check_divergence_sentences(list(map(str, made.sentences)), expected, statistic, run)
    # a draw that cannot be split says why, in the tables and on the page
    assert "diverged: FC, none" in section  # the architectures' short names (issue 27)
    if (expected["outcome_weights"] == "ends in divergence").any():  # the doctored rows
        assert "diverged: frozen" in section and "; diverges on 1 |" in section
        assert "2 of 2 (1 from divergence)" in section  # learning, from the frozen one
    assert "| 0.8 | 23 | best | none | diverged |" in page
    _check_divergence_tables(section, page, expected)
    for metric in ("‖e_rms‖", "‖f̃_rms‖", "J"):
        for run in ("best-J runs", "median runs"):
            assert f"### {metric}, {run}" in section
    names = [p.name for p in made.files]
    assert names == ["decomposition.md", "decomposition.csv", "decomposition_spread.csv",
                     "decomposition-e_rms.png", "decomposition-e_rms.pdf",
                     "decomposition-e_rms.svg"]
    assert all(p.exists() for p in made.files)
    check_figures(folder, ["decomposition-e_rms"])


def test_a_study_without_a_sweep_and_one_without_the_steps(ran, tmp_path):
    """One grid point (the σ_e = 2 point as a study of its own): the same numbers, the
    headline sentences at its settings; without identity, no decomposition at all."""
    study, results, rows = ran
    point = study.grid_points()[1]
    frame = read_frame(ResultsDir.of(results, study.name))
    one = decomposition_report(point.study, frame[frame["sigma_e"] == 2.0], tmp_path)
    swept = expected_table(rows).xs(2.0, level="sigma_e")
    table = one.table.set_index(["plant_seed", "statistic", "metric"]).loc[swept.index]
    np.testing.assert_allclose(table["share_learning"], swept["share_learning"], rtol=1e-9)
    assert len(one.sentences) == 2
    assert str(one.sentences[0]).startswith("At this study's settings (σ_e = 2), on the median run")
    check_figures(tmp_path, ["decomposition-e_rms"])
    from dataclasses import replace
    lacking = replace(point.study, architectures=tuple(
        a for a in point.study.architectures if a.kind != "identity"))
    assert decomposition_report(lacking, frame, tmp_path / "none") is None
    assert not (tmp_path / "none").exists()
