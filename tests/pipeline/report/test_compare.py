"""``mc compare A B`` end to end: two tiny studies run through the real CLI, the comparison's
CSV files read back and checked against an independent pandas/numpy/scipy computation from
the stored Parquet, the settings that differ, plant draws matched by seed, the page, the
claims, and every refusal (one line, exit 2, nothing written)."""

from __future__ import annotations

import json
import math
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from resnet_mc.pipeline.report.claims import from_record, render
from tests.pipeline.test_cli_startup import start

from .conftest import PLANTS_STUDY, STUDIES, invoke, run_ok

METRICS = ("cost", "e_rms", "f_tilde_rms", "u_rms")

#: Study B against smoke: another feedback gain, 7 seeds, no `none`, a description and a
#: [report] table of its own (neither counts as a setting).
SMOKE_B = """\
name = "smoke-b"
description = "smoke with a larger feedback gain"

[plant]
seed = 0
n = 4

[simulation]
t_final = 1.0
dt = 1e-3

[controller]
sigma_e = 3.0
sigma_s = 2.0
gamma = 1.0

[monte_carlo]
seeds = 7
weight_init = 0.05

[[architecture]]
name = "shallow-8"
kind = "shallow"
width = 8

[[architecture]]
name = "resnet"
kind = "resnet"
blocks = 3
width = 4

[[architecture]]
name = "fully-connected"
kind = "fully-connected"
blocks = 3
width = 4

[report]
subject = "resnet"
"""

#: The three-plant study on plant seeds 4, 5, 6 (it has 3, 4, 5) with 5 seeds: compared on
#: plants 4 (where `none` and the fully-connected net diverge in every run) and 5.
PLANTS_B = (PLANTS_STUDY.replace('name = "plants"', 'name = "plants-b"')
            .replace("seed = [3, 6]", "seed = [4, 7]").replace("seeds = 4", "seeds = 5"))


@pytest.fixture(scope="module")
def pair(tmp_path_factory) -> tuple[Path, Path, Path]:
    """smoke (A) and smoke-b (B) run into one results root: (A's file, B's file, root)."""
    folder = tmp_path_factory.mktemp("compare")
    results = folder / "results"
    b = folder / "smoke-b.toml"
    b.write_text(SMOKE_B)
    for study in (STUDIES / "smoke.toml", b):
        run_ok("run", study, "--results", results, "--jobs", "1", "--quiet")
    return STUDIES / "smoke.toml", b, results


@pytest.fixture(scope="module")
def compared(pair) -> Path:
    a, b, results = pair
    done = invoke("compare", a, b, "--results", results)
    assert done.returncode == 0, done.stdout + done.stderr
    folder = results / "compare" / "smoke-vs-smoke-b"
    assert f"compare: {folder / 'index.html'}" in done.stdout.replace("\n", "")
    return folder


@pytest.fixture(scope="module")
def plant_pair(tmp_path_factory) -> tuple[Path, Path, Path]:
    folder = tmp_path_factory.mktemp("compare-plants")
    results = folder / "results"
    files = []
    for name, text in (("plants", PLANTS_STUDY), ("plants-b", PLANTS_B)):
        files.append(folder / f"{name}.toml")
        files[-1].write_text(text)
        run_ok("run", files[-1], "--results", results, "--jobs", "1", "--quiet")
    return files[0], files[1], results


# -- the independent computation ----------------------------------------------------------

def _runs(results: Path, study: str) -> pd.DataFrame:
    frame = pd.read_parquet(results / study / "runs")
    frame["architecture"] = frame["architecture"].astype(str)
    return frame


def _values(frame: pd.DataFrame, arch: str, plant: int, metric: str) -> np.ndarray:
    rows = frame[(frame["architecture"] == arch) & (frame["plant_seed"] == plant)]
    return np.where(rows["status"] == "ok", rows[metric], np.inf).astype(float)


def _median(values: np.ndarray) -> float:
    """The median run: the sorted value of rank ceil(n/2)."""
    return float(np.sort(values)[math.ceil(len(values) / 2) - 1])


def _p_lower(b: np.ndarray, a: np.ndarray) -> float:
    """Pairs where B's run is lower, ties ½ (inf ties inf), over all pairs."""
    lower = (b[:, None] < a[None, :]).sum() + 0.5 * (b[:, None] == a[None, :]).sum()
    return float(lower / (len(a) * len(b)))


def _boot(samples, statistic) -> tuple[float, float]:
    def vectorised(*xs, axis=-1):
        return statistic(*(np.sort(x, axis=axis)[..., math.ceil(x.shape[axis] / 2) - 1]
                           for x in xs))
    result = stats.bootstrap(tuple(samples), vectorised, n_resamples=2000, vectorized=True,
                             paired=False, confidence_level=0.95, method="percentile",
                             rng=np.random.default_rng(0))
    return tuple(float(v) for v in result.confidence_interval)


def _check_row(row: pd.Series, va: np.ndarray, vb: np.ndarray) -> None:
    ma, mb = _median(va), _median(vb)
    assert row["runs_a"] == len(va) and row["runs_b"] == len(vb)
    assert row["diverged_a"] == np.isinf(va).sum() and row["diverged_b"] == np.isinf(vb).sum()
    assert row["median_a"] == ma and row["median_b"] == mb
    assert row["p_b_lower"] == _p_lower(vb, va)
    if np.isfinite(ma) and np.isfinite(mb):
        assert row["difference"] == mb - ma
        assert row["relative_pct"] == 100.0 * (mb - ma) / ma
    for side, values in (("a", va), ("b", vb)):
        if len(set(values)) == 1:
            assert row[f"median_{side}_method"] == "constant"
        elif len(values) >= 6:
            low, high = _boot([values], lambda m: m)
            assert (row[f"median_{side}_lo"], row[f"median_{side}_hi"]) == (low, high)
            assert row[f"median_{side}_level"] == 0.95
        else:  # below 6 runs: the range, no level
            assert (row[f"median_{side}_lo"], row[f"median_{side}_hi"]) == (values.min(),
                                                                               values.max())
            assert row[f"median_{side}_method"] == "range"
            assert pd.isna(row[f"median_{side}_level"])


# -- the tests ----------------------------------------------------------------------------

def test_numbers_equal_an_independent_computation(pair, compared):
    _, _, results = pair
    table = pd.read_csv(compared / "comparison.csv")
    a, b = _runs(results, "smoke"), _runs(results, "smoke-b")
    # the shared architectures in A's order, `none` (A's only) left out, every metric
    assert list(zip(table["architecture"], table["metric"], strict=True)) == [
        (arch, m) for arch in ("resnet", "fully-connected", "shallow-8") for m in METRICS]
    for _, row in table.iterrows():
        va, vb = (_values(f, row["architecture"], 0, row["metric"]) for f in (a, b))
        assert (len(va), len(vb)) == (8, 7)
        _check_row(row, va, vb)
        # with 8 and 7 finished runs: bootstrap intervals at 95 % of both differences
        low, high = _boot([vb, va], lambda mb, ma: mb - ma)
        assert (row["difference_lo"], row["difference_hi"]) == (low, high)
        low, high = _boot([vb, va], lambda mb, ma: 100.0 * (mb - ma) / ma)
        # the relative change is the reports' decrease (100 (a - b) / a) negated
        d_low, d_high = _boot([vb, va], lambda mb, ma: 100.0 * (ma - mb) / ma)
        assert (row["relative_pct_lo"], row["relative_pct_hi"]) == (-d_high, -d_low)
        assert row["relative_pct_lo"] == pytest.approx(low, rel=1e-12)
        assert row["relative_pct_hi"] == pytest.approx(high, rel=1e-12)
        for name in ("difference", "relative_pct"):
            assert row[f"{name}_method"] == "percentile bootstrap"
            assert row[f"{name}_level"] == 0.95 and row[f"{name}_n"] == 7


def test_settings_diff_lists_exactly_what_differs(compared):
    diff = pd.read_csv(compared / "settings.csv", keep_default_na=False)
    got = {r.key: (r.a, r.b) for r in diff.itertuples()}
    expected = {f"architecture {arch}.controller.sigma_e": ("2.0", "3.0")
                for arch in ("resnet", "fully-connected", "shallow-8")}
    expected["architecture none"] = ('"none"', "—")
    expected["monte_carlo.seeds"] = ("[0, 8]", "[0, 7]")
    assert got == expected  # description, [report] and the order of the tables do not count
    page = (compared / "index.md").read_text()
    for key in expected:
        assert f"`{key}`" in page


def test_claims_are_the_csv_rendered(compared):
    table = pd.read_csv(compared / "comparison.csv")
    records = json.loads((compared / "claims.json").read_text())
    page = (compared / "index.md").read_text()
    kinds = [(r["kind"], r["metric"], r["subject"]) for r in records]
    assert kinds == [(k, m, f"smoke-b:{arch}")
                     for arch in ("resnet", "fully-connected", "shallow-8")
                     for m in ("cost", "e_rms") for k in ("decrease", "probability")]
    for rec in records:
        row = table[(table["architecture"] == rec["subject"].split(":")[1])
                    & (table["metric"] == rec["metric"])].iloc[0]
        assert rec["other"] == f"smoke:{row['architecture']}"
        if rec["kind"] == "decrease":
            assert rec["base"] == rec["other"]
            assert rec["value"] == -row["relative_pct"]
            assert rec["value"] == 100.0 * (row["median_a"] - row["median_b"]) / row["median_a"]
            assert rec["interval"] == [-row["relative_pct_hi"], -row["relative_pct_lo"]]
            assert rec["direction"] == ("lower" if row["median_b"] < row["median_a"]
                                        else "higher")
        else:
            assert rec["value"] == row["p_b_lower"] and rec["n"] == 8 * 7
        assert rec["text"] == render(from_record(rec))
        assert f"- {rec['text']}" in page


class _Page(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.ids: set[str] = set()
        self.links: list[str] = []
        self.h2: list[str] = []
        self.cells = 0
        self._in_h2 = False

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if "id" in attrs:
            self.ids.add(attrs["id"])
        if tag == "a" and "href" in attrs:
            self.links.append(attrs["href"])
        self._in_h2 = tag == "h2"
        self.cells += tag == "td"

    def handle_data(self, data):
        if self._in_h2 and data.strip():
            self.h2.append(data.strip())
            self._in_h2 = False


def test_page_parses_and_its_links_resolve(compared):
    page = _Page()
    html = (compared / "index.html").read_text(encoding="utf-8")
    page.feed(html)
    assert page.h2 == ["What the data support", "Side by side", "B against A",
                       "Settings that differ", "Not compared", "How the numbers are made",
                       "Files"]
    # every cell of the tables, in full without the script: 12 rows of 6 (the medians; one
    # plant: no plant column) and of 5 (B against A), 5 settings of 3
    assert page.cells == 12 * 6 + 12 * 5 + 5 * 3
    # the page's own sorting script, its method note folded, its own footer
    assert "<script>" in html and "<details>" in html and "LaTeX" not in html
    assert page.links
    for href in page.links:
        if href.startswith("#"):
            assert href[1:] in page.ids, href
        else:
            assert (compared / href).is_file(), href
    markdown = (compared / "index.md").read_text()
    for name in ("comparison.csv", "settings.csv", "claims.json"):
        assert f"]({name})" in markdown and (compared / name).is_file()
    assert "Architectures of smoke only: none." in markdown


def test_same_runs_same_files_byte_for_byte(pair, compared, tmp_path):
    a, b, results = pair
    again = tmp_path / "again"
    assert invoke("compare", a, b, "--results", results, "-o", again).returncode == 0
    for name in ("comparison.csv", "settings.csv", "claims.json", "index.md", "index.html"):
        assert (again / name).read_bytes() == (compared / name).read_bytes(), name
    # an earlier comparison is replaced whole: a stray file in it is gone
    (again / "stray.txt").write_text("x")
    assert invoke("compare", a, b, "--results", results, "-o", again).returncode == 0
    assert not (again / "stray.txt").exists()


def test_plant_draws_are_matched_by_seed(plant_pair):
    a, b, results = plant_pair
    done = invoke("compare", a, b, "--results", results)
    assert done.returncode == 0, done.stderr
    folder = results / "compare" / "plants-vs-plants-b"
    table = pd.read_csv(folder / "comparison.csv")
    assert sorted(set(table["plant_seed"])) == [4, 5]  # never pooled; 3 and 6 left out
    runs = _runs(results, "plants"), _runs(results, "plants-b")
    diverged_both = 0
    for _, row in table.iterrows():
        va, vb = (_values(f, row["architecture"], row["plant_seed"], row["metric"])
                  for f in runs)
        assert (len(va), len(vb)) == (4, 5)
        _check_row(row, va, vb)
        if np.isinf(row["median_a"]) and np.isinf(row["median_b"]):
            diverged_both += 1
            assert math.isnan(row["difference"]) and math.isnan(row["relative_pct"])
            assert math.isnan(row["difference_lo"]) and pd.isna(row["difference_method"])
            assert row["p_b_lower"] == 0.5
        if np.isfinite(row["median_a"]) and np.isfinite(row["median_b"]) \
                and len(set(va)) > 1:
            # fewer than 6 runs on a side: a bootstrap with no level
            assert row["difference_method"].endswith("so no level")
            assert pd.isna(row["difference_level"]) and row["difference_n"] == 4
    assert diverged_both > 0  # plant 4: `none` and the fully-connected net diverge in both
    page = (folder / "index.md").read_text()
    assert "Plant draws of plants only: plant seeds 3." in page
    assert "Plant draws of plants-b only: plant seeds 6." in page
    assert "| plant |" in page and "†" in page
    records = json.loads((folder / "claims.json").read_text())
    assert {r["plant_seed"] for r in records} == {4, 5}
    assert any(r["kind"] == "no-comparison" and r["reason"] == "median-diverged"
               for r in records)


# -- refusals -----------------------------------------------------------------------------

SWEPT = SMOKE_B.replace('name = "smoke-b"', 'name = "swept"').replace(
    "sigma_e = 3.0\n", "") + """
[sweep]
sigma_e = [2.0, 3.0]
"""


def _refusals(a: Path, b: Path, results: Path, tmp: Path) -> list[tuple[str, list, str]]:
    never_run = tmp / "never.toml"
    never_run.write_text(SMOKE_B.replace('name = "smoke-b"', 'name = "never-run"'))
    swept = tmp / "swept.toml"
    swept.write_text(SWEPT)
    a_file = tmp / "a-file"
    a_file.write_text("x")
    other = tmp / "other-folder"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    changed = tmp / "smoke-b.toml"  # smoke-b's name, another horizon: not its stored runs
    changed.write_text(SMOKE_B.replace("t_final = 1.0", "t_final = 2.0"))
    return [
        ("missing file", [a, tmp / "missing.toml"], "missing.toml: no such study file"),
        ("same study twice", [a, a], "both are study 'smoke', so they name the same stored"),
        ("no stored runs", [a, never_run], "no runs of never-run are stored in"),
        ("a swept study", [a, swept], "sweeps sigma_e; mc compare takes studies without"),
        ("study changed", [a, changed], "(hash "),
        ("study changed", [a, changed], "now): simulation.t_final: 1.0 -> 2.0. Runs of"),
        ("-o is a file", [a, b, "-o", a_file], "is a file; expected a folder"),
        ("-o holds other files", [a, b, "-o", other], "holds files but no comparison.csv"),
    ]


def test_refusals_one_line_exit_2_nothing_written(pair, tmp_path):
    a, b, results = pair
    def tree() -> list[tuple[Path, float]]:
        return sorted((p, p.stat().st_mtime) for root in (tmp_path, results)
                      for p in root.rglob("*") if p.name != ".lock")

    for case, args, message in _refusals(a, b, results, tmp_path):
        before = tree()
        done = invoke("compare", *args, "--results", results)
        assert done.returncode == 2, (case, done.stdout, done.stderr)
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), (case, done.stderr)
        assert message in lines[0], (case, lines[0])
        assert "Traceback" not in done.stderr and not done.stdout.strip()
        assert tree() == before, case
    assert (tmp_path / "other-folder" / "notes.txt").read_text() == "mine"


def test_no_shared_architecture_is_refused(pair, tmp_path):
    a, _, results = pair
    lonely = tmp_path / "lonely.toml"
    lonely.write_text(SMOKE_B.replace('name = "smoke-b"', 'name = "lonely"')
                      .replace('name = "resnet"', 'name = "resnet-2"')
                      .replace('name = "shallow-8"', 'name = "shallow-2"')
                      .replace('name = "fully-connected"', 'name = "fc-2"')
                      .replace('subject = "resnet"', 'subject = "resnet-2"')
                      .replace("seeds = 7", "seeds = 2"))
    run_ok("run", lonely, "--results", results, "--jobs", "1", "--quiet")
    done = invoke("compare", a, lonely, "--results", results)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        f"error: {a} and {lonely} share no architecture with stored runs (by name): smoke has "
        "fully-connected, none, resnet, shallow-8; lonely has fc-2, resnet-2, shallow-2"]
    assert not (results / "compare" / "smoke-vs-lonely").exists()


def test_help_loads_no_heavy_package():
    # the command's body (pandas, scipy, the report) is imported only when it runs
    printed, loaded = start(["compare", "--help"])
    assert loaded == [] and any("B − A" in line for line in printed)


def test_an_architecture_stored_in_one_study_only_is_named(pair, tmp_path):
    """A study run for its ResNet only: its other networks are named, not compared."""
    a, _, results = pair
    b = tmp_path / "partial.toml"
    b.write_text(SMOKE_B.replace('name = "smoke-b"', 'name = "partial"')
                 .replace("seeds = 7", "seeds = 6"))
    run_ok("run", b, "--results", results, "--jobs", "1", "--quiet", "--arch", "resnet")
    done = invoke("compare", a, b, "--results", results)
    assert done.returncode == 0, done.stderr
    folder = results / "compare" / "smoke-vs-partial"
    assert set(pd.read_csv(folder / "comparison.csv")["architecture"]) == {"resnet"}
    page = (folder / "index.md").read_text()
    assert "- Architectures of smoke only: none." in page
    assert ("- Architectures of both with no runs of partial stored: shallow-8, "
            "fully-connected." in page)  # in its file's order


def test_no_shared_plant_draw_is_refused(plant_pair, tmp_path):
    a, _, results = plant_pair
    far = tmp_path / "far.toml"
    far.write_text(PLANTS_STUDY.replace('name = "plants"', 'name = "far"')
                   .replace("seed = [3, 6]", "seed = [7, 9]").replace("seeds = 4", "seeds = 2"))
    run_ok("run", far, "--results", results, "--jobs", "1", "--quiet", "--arch", "none")
    done = invoke("compare", a, far, "--results", results)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        f"error: {a} and {far} share no plant draw: plants has plant seeds 3, 4, 5; far has "
        "7, 8"]
    assert not (results / "compare" / "plants-vs-far").exists()


def test_a_study_still_running_is_noted(pair, tmp_path):
    """A plain mc run holds the study's lock: the comparison is made and says so."""
    import fcntl
    import os

    from resnet_mc.pipeline.storage import ResultsDir

    a, b, results = pair
    with open(ResultsDir.of(results, "smoke-b").lock_file, "a+") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        lock.write(str(os.getpid()))
        lock.flush()
        done = invoke("compare", a, b, "--results", results, "-o", tmp_path / "out")
        lock.truncate(0)
    assert done.returncode == 0, done.stderr
    assert "note: smoke-b is still running (mc run" in done.stderr
    assert "this comparison is of the batches finished so far." in (
        tmp_path / "out" / "index.md").read_text()
