"""Reports read the study's declared roles, never the order of its architecture tables.

A tiny ablation (2 values of σ_e × 2 plant draws × 3 seeds, tiny networks, a 1 s horizon, the
frozen fully-connected DNN beside the frozen ResNet) is run twice by ``mc run``: in file order
and with its ``[[architecture]]`` tables shuffled so that each frozen network comes before its
adaptive twin. Both are reported by ``mc report``; their CSV files must hold the same rows.
The paper's decrease attaches to the subject vs the comparator of a study with a reference
only; a user's study (no reference, one plant draw, no fully-connected DNN) speaks of its own
networks.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from resnet_mc.pipeline.report.selection import read_frame
from resnet_mc.pipeline.report.sweep.grid import improvement_spread, sensitivity_table
from resnet_mc.pipeline.report.sweep.markdown import sensitivity_markdown
from resnet_mc.pipeline.storage import ResultsDir
from resnet_mc.pipeline.study import load_study

from .conftest import invoke

HEAD = """\
name = "roles-ablation"
description = "roles test"

[plant]
n = 4

[simulation]
t_final = 1.0
dt = 1e-3

[controller]
sigma_s = 0.0
gamma = 1.0

[monte_carlo]
seeds = 3
weight_init = 0.3

[sweep]
sigma_e = [0.8, 2.0]
plant_seed = [22, 23]
"""

TABLES = {
    "resnet": 'name = "resnet"\nkind = "resnet"\nblocks = 3\nwidth = 4\n',
    "resnet-frozen": 'name = "resnet-frozen"\nkind = "resnet"\nblocks = 3\nwidth = 4\n'
                     "gamma = 0.0\n",
    "identity": 'name = "identity"\nkind = "identity"\n',
    "fully-connected": 'name = "fully-connected"\nkind = "fully-connected"\nblocks = 3\n'
                       "width = 4\n",
    "fully-connected-frozen": 'name = "fully-connected-frozen"\nkind = "fully-connected"\n'
                              "blocks = 3\nwidth = 4\ngamma = 0.0\n",
    "none": 'name = "none"\nkind = "none"\n',
}
#: Each frozen network before its adaptive twin, none first: the first ResNet of the file is
#: the frozen one, and the first fully-connected DNN too.
SHUFFLED = ("none", "fully-connected-frozen", "resnet-frozen", "identity", "fully-connected",
            "resnet")
CSV_FILES = ("sensitivity.csv", "sensitivity_spread.csv", "sensitivity_divergence.csv",
             "decomposition.csv", "decomposition_spread.csv")


def study_text(order=tuple(TABLES), report: str = "") -> str:
    text = HEAD + "".join(f"\n[[architecture]]\n{TABLES[name]}" for name in order)
    return text + (f"\n[report]\n{report}\n" if report else "")


def _run_and_report(folder: Path, text: str, name: str = "roles-ablation") -> Path:
    path = folder / "study.toml"
    path.write_text(text)
    results = folder / "results"
    for command in ("run", "report"):
        extra = ("--jobs", "1", "--quiet") if command == "run" else ()
        done = invoke(command, path, "--results", results, *extra)
        assert done.returncode == 0, done.stdout + done.stderr
    return results / name / "report"


def _read(folder: Path) -> dict[str, pd.DataFrame]:
    return {name: pd.read_csv(folder / name) for name in CSV_FILES}


@pytest.fixture(scope="module")
def reports(tmp_path_factory):
    """name -> the CSV files of a report: ``ordered`` (file order, no [report] table),
    ``shuffled`` (tables shuffled, no [report] table), ``paper`` (file order with
    ``reference = "paper-table1"``, the same runs: a [report] table keeps the hash)."""
    made = {}
    ordered = tmp_path_factory.mktemp("ordered")
    made["ordered"] = _read(_run_and_report(ordered, study_text()))
    made["paper"] = _read(_run_and_report(ordered, study_text(
        report='reference = "paper-table1"')))
    made["shuffled"] = _read(_run_and_report(tmp_path_factory.mktemp("shuffled"),
                                             study_text(SHUFFLED)))
    made["folder"] = ordered
    return made


def _sorted(frame: pd.DataFrame) -> pd.DataFrame:
    keys = [c for c in ("sigma_e", "plant_seed", "point", "architecture", "versus",
                        "statistic", "metric") if c in frame.columns]
    return frame.sort_values(keys, kind="mergesort").reset_index(drop=True)


@pytest.mark.parametrize("name", CSV_FILES)
def test_shuffling_the_architecture_tables_changes_no_number(reports, name):
    """Before, the shuffled study compared the frozen ResNet (the first of its kind) with
    everything, and the decomposition the adaptive one."""
    ordered, shuffled = _sorted(reports["ordered"][name]), _sorted(reports["shuffled"][name])
    assert list(ordered.columns) == list(reports["shuffled"][name].columns)
    assert len(ordered) > 0
    pd.testing.assert_frame_equal(ordered, shuffled, check_exact=True)


def test_the_comparisons_are_of_the_adaptive_resnet(reports):
    spread = reports["shuffled"]["sensitivity_spread.csv"]
    assert "resnet" not in set(spread["versus"])
    assert set(spread["versus"]) == {"resnet-frozen", "identity", "fully-connected",
                                     "fully-connected-frozen"}
    table = reports["shuffled"]["sensitivity.csv"]
    resnet = table[table["architecture"] == "resnet"]
    assert resnet["comparison_best"].isna().all()  # the subject is not compared with itself


def test_the_papers_decrease_attaches_to_the_papers_pair_only(reports):
    """The committed ablation's sensitivity_spread.csv had paper_pct 63.93 and 'at least the
    paper's' counts on its versus = fully-connected-frozen rows: the paper never compared
    against a frozen DNN."""
    spread = reports["paper"]["sensitivity_spread.csv"]
    paper = spread[spread["versus"] == "fully-connected"]
    assert set(paper.loc[paper["metric"] == "e_rms", "paper_pct"]) == {63.93}
    assert set(paper.loc[paper["metric"] == "f_tilde_rms", "paper_pct"]) == {64.77}
    for other in ("fully-connected-frozen", "resnet-frozen", "identity"):
        rows = spread[spread["versus"] == other]
        assert len(rows) and rows["paper_pct"].isna().all(), other
        assert (rows["plants_at_least_paper"] == 0).all(), other
    for name in CSV_FILES:  # the reference changes nothing else
        if name != "sensitivity_spread.csv":
            pd.testing.assert_frame_equal(reports["paper"][name], reports["ordered"][name])


def test_a_study_without_a_reference_quotes_no_paper_number(reports):
    spread = reports["ordered"]["sensitivity_spread.csv"]
    assert spread["paper_pct"].isna().all()
    report = reports["folder"] / "results" / "roles-ablation" / "report"
    # the last report of this folder is the one with the reference: re-made without it
    path = reports["folder"] / "study.toml"
    path.write_text(study_text())
    done = invoke("report", path, "--results", reports["folder"] / "results")
    assert done.returncode == 0, done.stdout + done.stderr
    for page in ("index.md", "sensitivity.md"):
        text = (report / page).read_text(encoding="utf-8")
        assert "63.93" not in text and "64.77" not in text, page
        assert "the paper's claim" not in text, page
        assert "≥ paper" not in text, page


def test_a_cell_names_the_network_that_diverged(reports):
    """sensitivity.md said "ResNet diverged" on the frozen ResNet's rows where the frozen
    net diverged and the adaptive ResNet finished (the CSV: ``other diverged``)."""
    folder = reports["folder"]
    study = load_study(folder / "study.toml")
    frame = read_frame(ResultsDir.of(folder / "results", study.name))
    at = ((frame["sigma_e"] == 2.0) & (frame["plant_seed"] == 22)
          & (frame["architecture"] == "resnet-frozen"))
    frame.loc[at, "status"] = "diverged"
    table = sensitivity_table(study, frame)
    spread = improvement_spread(study, table)
    cell = table[(table["sigma_e"] == 2.0) & (table["plant_seed"] == 22)
                 & (table["architecture"] == "resnet-frozen")].iloc[0]
    assert cell["comparison_best"] == "other diverged"
    assert cell["comparison_median"] == "other diverged"
    page = sensitivity_markdown(study, table, spread, table.iloc[:0], [])
    rows = [line for line in page.splitlines()
            if line.startswith("| 2 | 22 | ResNet (γ = 0) |")]
    # the wide table is split in two (its runs and values, then its comparisons): one row each
    assert len(rows) == 2, rows
    compared = [row for row in rows if "diverged |" in row and "(100 %)" not in row]
    assert len(compared) == 1, rows
    assert compared[0].count("ResNet (γ = 0) diverged") == 4  # best and median, both norms
    assert not any("| ResNet diverged" in row for row in rows)


USER_STUDY = """\
name = "user-sweep"
description = "a user's sweep: one plant draw, no fully-connected DNN"

[plant]
seed = 22
n = 4

[simulation]
t_final = 1.0
dt = 1e-3

[controller]
sigma_s = 0.0
gamma = 1.0

[monte_carlo]
seeds = 3
weight_init = 0.3

[sweep]
sigma_e = [2.0, 5.0]

[[architecture]]
name = "resnet"
kind = "resnet"
blocks = 3
width = 4

[[architecture]]
name = "shallow-8"
kind = "shallow"
width = 8

[[architecture]]
name = "none"
kind = "none"
"""


@pytest.fixture(scope="module")
def user_report(tmp_path_factory) -> Path:
    return _run_and_report(tmp_path_factory.mktemp("user"), USER_STUDY, "user-sweep")


def test_a_users_sweep_speaks_of_its_own_networks(user_report):
    """Before: "the paper's claim … 63.93 %", "1 plant draws", and "The study has no ResNet
    and fully-connected DNN to compare" although a ResNet is there."""
    index = (user_report / "index.md").read_text(encoding="utf-8")
    page = (user_report / "sensitivity.md").read_text(encoding="utf-8")
    for text in (index, page):
        assert "63.93" not in text and "64.77" not in text
        assert "paper's claim" not in text
        assert not re.search(r"\b1 plant draws\b", text)
        assert "no ResNet and fully-connected DNN" not in text
    assert "× 1 plant draw ×" in index
    assert "1 plant draw × 3 seeds × 3 architectures at every grid point" in page
    assert " of 1 plant draw |" in page and " plants |" not in page  # the divergence table
    assert "## ResNet vs Shallow NN, 8 neurons, over plant draws" in page
    spread = pd.read_csv(user_report / "sensitivity_spread.csv")
    assert set(spread["versus"]) == {"shallow-8"} and spread["paper_pct"].isna().all()
    # one plant draw: its interval over plant draws is that one value, with no level
    assert (spread["median_pct_method"].dropna() == "range").all()
    assert spread["median_pct_level"].isna().all()
    finite = spread[np.isfinite(spread["median_pct"])]
    assert len(finite) and (finite["median_pct_lo"] == finite["median_pct"]).all()
    assert not any(math.isfinite(v) for v in spread["paper_pct"])


def _shuffled_ablation(order: list[int]) -> str:
    """studies/ablation.toml with its [[architecture]] tables in ``order``."""
    text = (Path(__file__).resolve().parents[3] / "studies" / "ablation.toml").read_text()
    head, *tables = text.split("\n[[architecture]]\n")
    tail = tables[-1].split("\n[report]", 1)
    tables[-1] = tail[0].rstrip("\n") + "\n"
    report = "\n[report]" + tail[1] if len(tail) > 1 else ""
    return head + "".join(f"\n[[architecture]]\n{tables[i].rstrip(chr(10))}\n"
                          for i in order) + report


@pytest.mark.parametrize("seed", range(6))
def test_the_shipped_ablation_shuffled_has_the_same_pairs(seed):
    """studies/ablation.toml (98,000 runs, not run here) with its seven tables shuffled:
    the same subject, the same networks compared with it (the comparator first), the same
    decomposition steps and the paper's decrease on the same pair; the last permutation
    puts the frozen networks first, which is where table order used to decide."""
    import tomllib

    from resnet_mc.pipeline.report.decomposition.steps import roles
    from resnet_mc.pipeline.report.reference import study_reference
    from resnet_mc.pipeline.report.statistics import paper_decrease, versus
    from resnet_mc.pipeline.study import parse_study

    def parsed(text):
        return parse_study(tomllib.loads(text), file="ablation.toml", text=text,
                           base=Path(__file__).resolve().parents[3] / "studies")

    plain = parsed(_shuffled_ablation(list(range(7))))
    order = ([6, 4, 1, 2, 3, 5, 0] if seed == 5
             else list(np.random.default_rng(seed).permutation(7)))
    shuffled = parsed(_shuffled_ablation(order))
    assert [a.name for a in shuffled.architectures] != [a.name for a in plain.architectures]
    assert shuffled.roles == plain.roles
    (subject, others), (subject2, others2) = versus(plain), versus(shuffled)
    assert subject == subject2 == "resnet"
    assert others[0] == others2[0] == "fully-connected" and set(others) == set(others2)
    assert roles(shuffled) == roles(plain)
    reference = study_reference(shuffled)
    papers = {o: paper_decrease(shuffled, o, "e_rms", reference) for o in others2}
    assert papers.pop("fully-connected") == 63.93
    assert all(math.isnan(v) for v in papers.values())
