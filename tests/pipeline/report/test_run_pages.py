"""The run pages (``report/runs/``): a page for exactly the runs a report names, each with
its seeds and the ``mc trace`` command that reproduces its stored J, every link and image
resolving; and ``mc trace --at KEY=VALUE``, a run of a swept study's grid point, with its
refusals. Through the real CLI on small studies (the ``plants`` study over three plant
draws, a tiny sweep), the rows read back from the real Parquet.
"""

from __future__ import annotations

import base64
import json
import math
import re
import shlex
import shutil
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest

from tests.pipeline.report.conftest import SWEEP_STUDY, invoke, run_mc

ROOT = Path(__file__).resolve().parents[3]


class _Page(HTMLParser):
    """The links, images, ``<pre><code>`` blocks and table cells of a page."""

    def __init__(self) -> None:
        super().__init__()
        self.hrefs: list[str] = []
        self.images: list[str] = []
        self.code: list[str] = []
        self.cells: list[str] = []
        self._in: list[str] = []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "a":
            self.hrefs.append(attrs["href"])
        if tag == "img":
            self.images.append(attrs["src"])
        if tag in ("pre", "td", "th"):
            self._in.append(tag)
            (self.code if tag == "pre" else self.cells).append("")

    def handle_endtag(self, tag):
        if self._in and tag == self._in[-1]:
            self._in.pop()

    def handle_data(self, data):
        if self._in:
            (self.code if self._in[-1] == "pre" else self.cells)[-1] += data


def parse(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text(encoding="utf-8"))
    return page


def naive_named(frame: pd.DataFrame, plants: list[int], archs: list[str],
                subject: str) -> set[tuple[str, int, int, str]]:
    """The runs the report must name, from the rows alone: on the first plant draw each
    architecture's rank 1 and ⌈n/2⌉ by J (a run that did not finish last, the
    longest-lasting first, then the lowest seed); on the others the subject's rank 1."""
    named = set()
    for plant in plants:
        for arch in archs if plant == plants[0] else [subject]:
            runs = frame[(frame["architecture"] == arch) & (frame["plant_seed"] == plant)].copy()
            ok = (runs["status"] == "ok") & runs["cost"].map(math.isfinite)
            runs["j"] = runs["cost"].where(ok, math.inf)
            runs["late"] = (-runs["t_end"]).where(~ok, 0.0)
            ranked = runs.sort_values(["j", "late", "seed"]).reset_index(drop=True)
            ranks = {0} if plant != plants[0] else {0, math.ceil(len(ranked) / 2) - 1}
            named |= {(arch, int(ranked["seed"][r]), plant, f"-plant{plant}") for r in ranks}
    return named


def command_of(page: _Page) -> list[str]:
    (text,) = [c for c in page.code if c.startswith("mc trace ")]
    words = shlex.split(text)
    script = shutil.which("mc", path=str(Path(sys.executable).parent))
    return [script, *words[1:]]


def stored_row(results: Path, study: str, arch: str, seed: int, plant: int,
               **point) -> dict:
    rows = pd.read_parquet(results / study / "runs")
    mask = ((rows["architecture"] == arch) & (rows["seed"] == seed)
            & (rows["plant_seed"] == plant))
    for key, value in point.items():
        mask &= rows[key] == value
    (row,) = rows[mask].to_dict("records")
    return row


# --- a plain study over three plant draws -------------------------------------------------


def test_pages_are_written_for_exactly_the_named_runs(plants):
    study, results, _ = plants
    frame = pd.read_parquet(results / "plants" / "runs")
    expected = naive_named(frame, [3, 4, 5], ["resnet", "fully-connected", "shallow-8", "none"],
                           "resnet")
    pages = sorted(p.name for p in (results / "plants" / "report" / "runs").glob("*.html"))
    assert pages == sorted({f"{a}-seed{s}{suffix}.html" for a, s, _, suffix in expected})
    svgs = sorted(p.name for p in (results / "plants" / "report" / "runs").glob("*.svg"))
    assert svgs == [p.replace(".html", ".svg") for p in pages]


def test_named_runs_is_the_set_the_links_look_up(plants):
    """What the tables' links call (``NamedRuns.page``, ``role_page``) names the pages."""
    from resnet_mc.pipeline.report.runs import MEDIAN, named_runs, run_page
    from resnet_mc.pipeline.report.selection import read_frame, select_best
    from resnet_mc.pipeline.storage import ResultsDir
    from resnet_mc.pipeline.study import load_study

    study_file, results, _ = plants
    study = load_study(study_file)
    frame = read_frame(ResultsDir.of(results, "plants"))
    named = named_runs(study, frame)
    folder = results / "plants" / "report"
    assert {p.relative_to(folder).as_posix() for p in folder.glob("runs/*.html")} == \
        {r.page for r in named}
    for best in select_best(frame).itertuples():  # Table I's best-J runs
        page = named.page(best.architecture, best.seed, best.plant_seed)
        if best.plant_seed == 3 or best.architecture == "resnet":
            assert page == run_page(best.architecture, best.seed, best.plant_seed)
        else:
            assert page is None  # not named: no link, no page
    assert named.page("resnet", 10**6, 3) is None
    median = named.role_page("shallow-8", MEDIAN, 3)
    assert median is not None and (folder / median).is_file()


def test_each_page_names_its_seeds_its_command_and_links_back(plants):
    _, results, _ = plants
    folder = results / "plants" / "report" / "runs"
    for path in sorted(folder.glob("*.html")):
        arch, seed, plant = re.fullmatch(r"(.+)-seed(\d+)-plant(\d+)\.html", path.name).groups()
        page = parse(path)
        words = shlex.split(next(c for c in page.code if c.startswith("mc trace ")))
        assert words[words.index("--arch") + 1] == arch
        assert words[words.index("--seed") + 1] == seed
        assert words[words.index("--plant-seed") + 1] == plant
        assert words[words.index("--results") + 1] == str(results)
        assert f"{seed}: SeedSequence({seed}, spawn_key=(1,))" in " ".join(page.cells)
        assert f"{plant}: SeedSequence({plant}, spawn_key=(0,))" in " ".join(page.cells)
        assert "../index.html" in page.hrefs
        for href in page.hrefs:  # every link resolves
            assert (folder / href).is_file(), href
        (image,) = page.images
        assert image.startswith("data:image/png;base64,")
        png = base64.b64decode(image.split(",", 1)[1])
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) < 80_000
        assert path.with_suffix(".svg").read_text(encoding="utf-8").lstrip().startswith("<?xml")


def test_each_page_shows_its_stored_row_and_the_same_J_again(plants):
    _, results, _ = plants
    for path in sorted((results / "plants" / "report" / "runs").glob("*.html")):
        arch, seed, plant = re.fullmatch(r"(.+)-seed(\d+)-plant(\d+)\.html", path.name).groups()
        row = stored_row(results, "plants", arch, int(seed), int(plant))
        text = path.read_text(encoding="utf-8")
        cells = parse(path).cells
        j = "+inf" if row["cost"] == math.inf else repr(float(row["cost"]))
        at = cells.index("J")
        assert cells[at + 1: at + 3] == [j, j], path.name  # stored, re-simulated
        assert "reproduces the stored J, t_end and status bit for bit" in text
        if row["status"] == "diverged":
            assert f"drawn up to the divergence at t = {row['t_end']!r} s" in text


@pytest.mark.parametrize("which", ["finished", "diverged"])
def test_the_command_of_a_page_reproduces_its_stored_J(plants, which, tmp_path):
    _, results, _ = plants
    frame = pd.read_parquet(results / "plants" / "runs")
    pages = sorted((results / "plants" / "report" / "runs").glob("*.html"))
    for path in pages:
        arch, seed, plant = re.fullmatch(r"(.+)-seed(\d+)-plant(\d+)\.html", path.name).groups()
        row = stored_row(results, "plants", arch, int(seed), int(plant))
        if (row["status"] == "ok") == (which == "finished"):
            break
    else:
        pytest.fail(f"no {which} run has a page: {[p.name for p in pages]}")
    assert len(frame)
    out = tmp_path / "trace.parquet"
    done = subprocess.run([*command_of(parse(path)), "-o", str(out)], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "equals the stored run" in done.stdout
    meta = json.loads(pq.read_schema(out).metadata[b"resnet_mc.trace"])
    cost = meta["metrics"]["cost"]
    assert (math.inf if cost is None else cost) == row["cost"]
    assert meta["metrics"]["t_end"] == row["t_end"]


# --- a sweep ------------------------------------------------------------------------------


def test_a_sweep_names_each_grid_points_best_runs(sweep):
    """At each gain, on the first plant draw, each network's best-J run (its longest-lasting
    where every run diverged): sensitivity.csv's best_seed, one page each."""
    _, results, _ = sweep
    frame = pd.read_parquet(results / "tiny-sweep" / "runs")
    table = pd.read_csv(results / "tiny-sweep" / "report" / "sensitivity.csv")
    expected = set()
    for rec in table[table["plant_seed"] == 22].to_dict("records"):
        seed = rec["best_seed"]
        if pd.isna(seed):  # every run diverged: the longest-lasting, lowest seed
            runs = frame[(frame["architecture"] == rec["architecture"])
                         & (frame["plant_seed"] == 22) & (frame["sigma_e"] == rec["sigma_e"])]
            seed = runs.sort_values(["t_end", "seed"], ascending=[False, True])["seed"].iloc[0]
        expected.add(f"{rec['architecture']}-seed{int(seed)}-plant22-sigma_e="
                     f"{rec['sigma_e']:g}.html")
    pages = {p.name for p in (results / "tiny-sweep" / "report" / "runs").glob("*.html")}
    assert pages == expected and len(pages) == 8


def test_a_sweep_pages_command_traces_its_grid_point(sweep, tmp_path):
    _, results, _ = sweep
    folder = results / "tiny-sweep" / "report" / "runs"
    for name in ("resnet", "none"):  # the subject and the baseline, at the weak gain
        (path,) = folder.glob(f"{name}-seed*-plant22-sigma_e=0.8.html")
        words = command_of(parse(path))
        assert words[words.index("--at") + 1] == "sigma_e=0.8"
        seed = int(words[words.index("--seed") + 1])
        out = tmp_path / f"{name}.parquet"
        done = subprocess.run([*words, "-o", str(out)], capture_output=True, text=True,
                              timeout=300)
        assert done.returncode == 0, done.stdout + done.stderr
        assert "tiny-sweep sigma_e=0.8" in done.stdout and "equals the stored run" in done.stdout
        row = stored_row(results, "tiny-sweep", name, seed, 22, sigma_e=0.8)
        meta = json.loads(pq.read_schema(out).metadata[b"resnet_mc.trace"])
        cost = meta["metrics"]["cost"]
        assert (math.inf if cost is None else cost) == row["cost"]
        assert meta["metrics"]["t_end"] == row["t_end"]


def test_trace_at_a_grid_point_writes_beside_the_other_traces(sweep):
    study, results, _ = sweep
    done = invoke("trace", study, "--arch", "resnet", "--seed", "1", "--plant-seed", "23",
                  "--at", "sigma_e=5", "--results", results, "--weights", "0")
    assert done.returncode == 0, done.stdout + done.stderr
    out = results / "tiny-sweep" / "traces" / "resnet-seed1-plant23-sigma_e=5.parquet"
    assert out.is_file() and "equals the stored run" in done.stdout
    row = stored_row(results, "tiny-sweep", "resnet", 1, 23, sigma_e=5.0)
    assert json.loads(pq.read_schema(out).metadata[b"resnet_mc.trace"])["metrics"]["cost"] \
        == row["cost"]


@pytest.mark.parametrize(("args", "message"), [
    ((), "{study} sweeps sigma_e: name the grid point with --at sigma_e=VALUE "
         "(e.g. --at sigma_e=0.8)"),
    (("--at", "sigma_e=3"), "--at sigma_e=3: {study} sweeps sigma_e over 0.8, 5"),
    (("--at", "gamma=1"), "--at gamma=1: {study} sweeps sigma_e, not gamma"),
    (("--at", "sigma_e"), "--at 'sigma_e': expected KEY=VALUE, e.g. --at sigma_e=0.8"),
    (("--at", "sigma_e=five"), "--at sigma_e=five: {study} sweeps sigma_e over 0.8, 5"),
    (("--at", "sigma_e=5", "--at", "sigma_e=0.8"),
     "--at sigma_e=0.8: sigma_e is named twice; give each swept key once"),
    (("--at", "plant_seed=22"),
     "--at plant_seed=22: plant draws are not grid points; name one with --plant-seed 22"),
])
def test_trace_refuses_what_names_no_grid_point(sweep, args, message, tmp_path):
    study, _, _ = sweep
    done = run_mc("trace", study, "--arch", "resnet", "--seed", "0", "--plant-seed", "22",
                  *args, "--results", tmp_path)
    assert done.returncode == 2, done.stdout + done.stderr
    assert done.stderr.strip() == f"error: {message.format(study=study)}", done.stderr
    assert not (tmp_path / "tiny-sweep").exists()


def test_trace_refuses_a_grid_point_of_a_study_without_sweep(tmp_path):
    study = ROOT / "studies" / "smoke.toml"
    done = run_mc("trace", study, "--arch", "resnet", "--seed", "0", "--at", "sigma_e=2",
                  "--results", tmp_path)
    assert done.returncode == 2, done.stdout + done.stderr
    assert done.stderr.strip() == f"error: --at sigma_e=2: {study} has no [sweep]; drop --at"


# --- committed ----------------------------------------------------------------------------


def test_run_pages_are_committed_and_their_svgs_are_not():
    done = subprocess.run(["git", "check-ignore", "--no-index", "results/a/report/runs/b.html",
                           "results/a/report/runs/b.svg"], cwd=ROOT, capture_output=True,
                          text=True, timeout=60)
    if done.returncode == 128:
        pytest.skip(f"not a git checkout: {done.stderr.strip()}")
    assert done.stdout.split() == ["results/a/report/runs/b.svg"]


def _committed_pages() -> list[str]:
    done = subprocess.run(["git", "ls-files", "results/*/report/runs/*.html"], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    return done.stdout.split() if done.returncode == 0 else []


@pytest.mark.parametrize("path", _committed_pages())
def test_a_committed_run_page_names_its_seeds_and_command(path):
    file = ROOT / path
    arch, seed = re.fullmatch(r"(.+?)-seed(\d+)(-plant\d+)?(-.+)?\.html", file.name).group(1, 2)
    page = parse(file)
    words = shlex.split(next(c for c in page.code if c.startswith("mc trace ")))
    assert words[words.index("--arch") + 1] == arch
    assert words[words.index("--seed") + 1] == seed
    assert f"{seed}: SeedSequence({seed}, spawn_key=(1,))" in " ".join(page.cells)
    assert all((file.parent / h).is_file() or (file.parent / h).resolve() ==
               (file.parent.parent / "index.html") for h in page.hrefs)
    assert file.stat().st_size <= 150 * 1024


def test_a_report_names_at_most_fifty_runs_the_subjects_first():
    """20 gains x 4 networks = 80 best-J runs: the 50 named are the ResNet's and the
    fully-connected DNN's at every gain, then the shallow net's and the baseline's at the
    first 5 gains."""
    import tomllib

    from resnet_mc.pipeline.report.runs import MAX_PAGES, named_runs
    from resnet_mc.pipeline.study import parse_study

    gains = [0.5 + k for k in range(20)]
    text = SWEEP_STUDY.replace("sigma_e = [0.8, 5.0]", f"sigma_e = {gains}").replace(
        "plant_seed = [22, 23]", "plant_seed = [22]")
    study = parse_study(tomllib.loads(text), file="many.toml", text=text)
    archs = [a.name for a in study.architectures]
    frame = pd.DataFrame([{"architecture": a, "plant_seed": 22, "seed": s, "sigma_e": g,
                           "status": "ok", "cost": 1.0 + s + k, "t_end": 1.0}
                          for g in gains for k, a in enumerate(archs) for s in range(3)])
    frame["plant_seed"] = frame["plant_seed"].astype("Int64")
    named = named_runs(study, frame)
    assert len(named) == MAX_PAGES == 50
    kept = {(r.architecture, r.point[0][1]) for r in named}
    assert all(r.seed == 0 and r.roles == ("best J",) for r in named)
    assert kept == {(a, g) for a in ("resnet", "fully-connected") for g in gains} | {
        (a, g) for a in ("shallow-8", "none") for g in gains[:5]}
    assert [r.point[0][1] for r in named] == sorted(r.point[0][1] for r in named)


def test_runs_csv_lists_each_page_with_its_roles(plants, sweep):
    """``runs.csv`` beside ``index.md``: one row per page, what a link looks up by role."""
    for results, name, grid in ((plants[1], "plants", []), (sweep[1], "tiny-sweep",
                                                            ["sigma_e"])):
        folder = results / name / "report"
        table = pd.read_csv(folder / "runs.csv")
        assert list(table.columns) == [*grid, "plant_seed", "architecture", "seed", "roles",
                                       "rank", "runs", "page"]
        assert sorted(table["page"]) == sorted(p.relative_to(folder).as_posix()
                                               for p in folder.glob("runs/*.html"))
        for rec in table.to_dict("records"):
            row = stored_row(results, name, rec["architecture"], rec["seed"],
                             rec["plant_seed"], **{k: rec[k] for k in grid})
            finished = row["status"] == "ok"
            roles = rec["roles"].split(";")
            assert roles[0] == ("best J" if finished else "longest-lasting") or \
                roles == ["median J"], rec
            assert (rec["rank"] == 1) == (roles[0] != "median J")
    plain = pd.read_csv(plants[1] / "plants" / "report" / "runs.csv")
    medians = plain[plain["roles"].str.contains("median J")]
    assert set(medians["architecture"]) == {"resnet", "fully-connected", "shallow-8", "none"}
    assert (medians["rank"] == 2).all() and (medians["runs"] == 4).all()  # ⌈4/2⌉ of 4 seeds
