"""Sweeps: the ``[sweep]`` table, its grid points, and swept studies through the real ``mc``.

End-to-end tests run the real CLI in a subprocess and read the real Parquet back with pandas.
"""

from __future__ import annotations

import itertools
import json
import signal
import time
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from resnet_mc.pipeline import progress
from resnet_mc.pipeline.cli import app
from resnet_mc.pipeline.storage import SCHEMA_VERSION, ResultsDir, read_manifest
from resnet_mc.pipeline.study import PARAMETER_COLUMNS, StudyError, load_study

from .conftest import TINY_STUDY, run_mc, start_mc

STUDIES = Path(__file__).resolve().parents[2] / "studies"

#: 2 values of sigma_e x 2 plant draws x 3 seeds x 2 architectures (a tiny ResNet and no
#: network), 0.2 s horizon: 24 runs in about a second.
SWEPT_STUDY = """\
name = "swept"
description = "sweep tests"

[plant]
n = 3

[simulation]
t_final = 0.2
dt = 1e-3

[controller]
sigma_s = 2.0
gamma = 1.0

[monte_carlo]
seeds = 3
weight_init = 0.05

[sweep]
sigma_e = [2.0, 5.0]
plant_seed = [3, 8]

[[architecture]]
name = "resnet"
kind = "resnet"
blocks = 2
width = 3

[[architecture]]
name = "none"
kind = "none"
"""

#: The same grid with the paper's ResNet over 5 s, one seed per batch (12 batches of about
#: 0.2 s): long enough to be killed mid-way.
SLOW_SWEPT_STUDY = (SWEPT_STUDY.replace('name = "swept"', 'name = "slow-swept"')
                    .replace("n = 3", "n = 10").replace("t_final = 0.2", "t_final = 5.0")
                    .replace("blocks = 2\nwidth = 3", "blocks = 10\nwidth = 10")
                    .replace('\n[[architecture]]\nname = "none"\nkind = "none"\n', ""))

KEYS = ["sigma_e", "plant_seed", "architecture", "seed"]


def _write(tmp_path: Path, text: str, name: str = "swept.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _parquet(results: Path, study: str) -> pd.DataFrame:
    """The stored rows as pandas reads the results folder, sorted by run."""
    frame = pd.read_parquet(results / study / "runs")
    frame["architecture"] = frame["architecture"].astype(str)
    return frame.sort_values(KEYS).reset_index(drop=True)


# ------------------------------------------------------------------------------------------
# the study file
# ------------------------------------------------------------------------------------------


def test_grid_points_and_helper(tmp_path):
    study = load_study(_write(tmp_path, SWEPT_STUDY))
    assert study.grid_columns == ("sigma_e",)
    assert study.plant.plant_seeds() == [3, 8]
    assert study.n_runs == 2 * 2 * 3 * 2
    points = study.grid_points()
    assert [p.as_dict() for p in points] == [{"sigma_e": 2.0}, {"sigma_e": 5.0}]
    assert [p.label for p in points] == ["sigma_e=2", "sigma_e=5"]
    for point in points:
        assert point.study.sweep.keys == ()
        assert {a.controller.sigma_e for a in point.study.architectures} == {
            point.as_dict()["sigma_e"]}
    assert study.point({"sigma_e": 5.0, "seed": 1}) == points[1]
    with pytest.raises(KeyError):
        study.point({"sigma_e": 3.0})
    records = study.grid_records()
    assert records == [{"point": p.index, "label": p.label, "sigma_e": p.as_dict()["sigma_e"],
                        "study_hash": p.hash} for p in points]
    assert len({p.hash for p in points} | {study.hash}) == 3
    assert set(PARAMETER_COLUMNS) >= set(study.grid_columns)


def test_two_swept_keys_make_a_product_first_key_slowest(tmp_path):
    text = SWEPT_STUDY.replace("sigma_e = [2.0, 5.0]",
                               'sigma_e = [2.0, 5.0, 10]\nadaptation = ["gradient", "e-mod"]')
    study = load_study(_write(tmp_path, text))
    assert study.grid_columns == ("sigma_e", "adaptation")
    assert [p.as_dict() for p in study.grid_points()] == [
        {"sigma_e": e, "adaptation": a}
        for e, a in itertools.product([2.0, 5.0, 10.0], ["gradient", "e-mod"])]


def test_a_grid_point_is_the_study_written_without_a_sweep(tmp_path):
    """Same settings, same hash: a point's rows are those of the unswept study."""
    ranged = SWEPT_STUDY.replace("plant_seed = [3, 8]",
                                 "plant_seed = {first = 3, last_exclusive = 5}")
    swept = load_study(_write(tmp_path, ranged, "a.toml"))
    plain = load_study(_write(tmp_path, TINY_STUDY.replace('name = "tiny"', 'name = "swept"')
                              .replace("seed = 3\nn = 3", "seed = [3, 5]\nn = 3")
                              .replace("t_final = 0.3", "t_final = 0.2")
                              .replace("sigma_e = 2.0", "sigma_e = 5.0")
                              .replace("seeds = 6", "seeds = 3")
                              .replace('name = "shallow-4"\nkind = "shallow"\nwidth = 4\n\n'
                                       "[[architecture]]\n", ""), "b.toml"))
    assert [a.name for a in plain.architectures] == ["resnet", "none"]
    assert swept.point({"sigma_e": 5.0}).hash == plain.hash
    assert swept.point({"sigma_e": 5.0}).study.canonical() == plain.canonical()
    assert "sweep" not in plain.canonical() and plain.grid_points()[0].study is plain
    # a list that is one contiguous range means (and hashes) the same as the range
    listed = load_study(_write(tmp_path, ranged.replace(
        "{first = 3, last_exclusive = 5}", "[4, 3]"), "c.toml"))
    assert listed.hash == swept.hash


def test_a_two_element_list_is_a_list_never_a_range(tmp_path):
    """The rule: in [sweep] an array is always the values; a range is {first, last_exclusive}."""
    study = load_study(_write(tmp_path, SWEPT_STUDY.replace("plant_seed = [3, 8]",
                                                            "plant_seed = [0, 10]")))
    assert study.plant.plant_seeds() == [0, 10]
    ranged = load_study(_write(tmp_path, SWEPT_STUDY.replace(
        "plant_seed = [3, 8]", "plant_seed = {first = 0, last_exclusive = 10}"), "r.toml"))
    assert ranged.plant.plant_seeds() == list(range(10))


def test_sensitivity_study():
    study = load_study(STUDIES / "sensitivity.toml")
    assert study.grid_columns == ("sigma_e",)
    assert [p.as_dict()["sigma_e"] for p in study.grid_points()] == [1, 2, 3, 5, 7, 10, 20]
    assert study.plant.plant_seeds() == list(range(10))
    assert study.monte_carlo.seed_range() == range(200)
    assert [a.name for a in study.architectures] == [
        "resnet", "fully-connected", "shallow-10", "shallow-100", "none"]
    assert study.simulation.dt == 5e-4 and study.simulation.t_final == 10.0
    table1 = load_study(STUDIES / "paper-table1.toml")
    paper = study.point({"sigma_e": table1.architecture("resnet").controller.sigma_e}).study
    assert paper.architectures == table1.architectures
    assert (paper.simulation, paper.cost) == (table1.simulation, table1.cost)
    assert study.n_runs == 7 * 10 * 200 * 5


# (replace this, with that) in SWEPT_STUDY, or several such pairs -> the key and words the
# message must contain
INVALID = {
    "key that cannot be swept": (("[sweep]", "[sweep]\nt_final = [1.0, 2.0]"),
                                 "sweep.t_final", "cannot be swept: the horizon"),
    "network key": (("[sweep]", "[sweep]\nwidth = [3, 5]"), "sweep.width",
                    "cannot be swept: networks are swept by listing them"),
    "Monte Carlo seeds": (("[sweep]", "[sweep]\nseeds = [3, 5]"), "sweep.seeds",
                          "cannot be swept"),
    "unknown key": (("[sweep]", "[sweep]\nsigma_ee = [1.0]"), "sweep.sigma_ee",
                    "unknown key (did you mean 'sigma_e'?); allowed in [sweep]: sigma_e"),
    "dotted key": (("[sweep]", "[sweep]\nsimulation.dt = [1e-3]"), "sweep.simulation",
                   "write a swept key by its bare name, e.g. [sweep] dt = [...]"),
    "empty list": (("sigma_e = [2.0, 5.0]", "sigma_e = []"), "sweep.sigma_e",
                   "is an empty list, which sweeps nothing"),
    "empty plant list": (("plant_seed = [3, 8]", "plant_seed = []"), "sweep.plant_seed",
                         "is an empty list, which sweeps nothing"),
    "empty range": (("plant_seed = [3, 8]", "plant_seed = {first = 4, last_exclusive = 4}"),
                    "sweep.plant_seed", "is an empty range"),
    "empty table": (("[sweep]\nsigma_e = [2.0, 5.0]\nplant_seed = [3, 8]\n", "[sweep]\n"),
                    "sweep", "is empty, which sweeps nothing"),
    "not a list": (("sigma_e = [2.0, 5.0]", "sigma_e = 2.0"), "sweep.sigma_e",
                   "must be a list of values"),
    "value twice": (("sigma_e = [2.0, 5.0]", "sigma_e = [2.0, 5.0, 2]"), "sweep.sigma_e[2]",
                    "2.0 is listed twice (also sweep.sigma_e[0])"),
    "set and swept": (("sigma_s = 2.0", "sigma_s = 2.0\nsigma_e = 2.0"), "sweep.sigma_e",
                      "is also set as controller.sigma_e = 2.0"),
    "plant seed set and swept": (("n = 3", "n = 3\nseed = 0"), "sweep.plant_seed",
                                 "is also set as plant.seed = 0"),
    "architecture overrides": (('kind = "none"', 'kind = "none"\nsigma_e = 3.0'),
                               "architecture[1] (none).sigma_e",
                               "an architecture cannot override a swept setting"),
    "bad value": (("sigma_e = [2.0, 5.0]", "sigma_e = [2.0, -5.0]"), "sweep.sigma_e[1]",
                  "must be >= 0; got -5.0"),
    "mistyped value": (("sigma_e = [2.0, 5.0]", 'sigma_e = [2.0, "5"]'), "sweep.sigma_e[1]",
                       'must be a number; got a string ("5")'),
    "dt not dividing": ((("dt = 1e-3\n", ""), ("[sweep]", "[sweep]\ndt = [1e-3, 0.07]")),
                        "sweep.dt[1]", "whole number of steps"),
    "bad combination": (("[sweep]", "[sweep]\nsigma_theta = [0.0, 1.0]"),
                        "sweep.sigma_theta[1]", 'adaptation = "gradient" does not use it'),
    "bad plant seed": (("plant_seed = [3, 8]", "plant_seed = [3, -8]"), "sweep.plant_seed[1]",
                       "must be a plant seed (an integer >= 0)"),
}


@pytest.mark.parametrize("case", list(INVALID), ids=list(INVALID))
def test_sweep_validation_error_through_cli(tmp_path, case):
    replacements, key, words = INVALID[case]
    text = SWEPT_STUDY
    for old, new in replacements if isinstance(replacements[0], tuple) else [replacements]:
        assert old in text
        text = text.replace(old, new, 1)
    path = _write(tmp_path, text)
    with pytest.raises(StudyError) as caught:
        load_study(path)
    assert caught.value.key == key
    results = tmp_path / "results"
    result = CliRunner().invoke(app, ["run", str(path), "--results", str(results)])
    assert result.exit_code == 2, result.output
    message = " ".join(result.output.split())
    assert f"{path}: {key}: " in message and words in message
    assert "Traceback" not in result.output
    assert not results.exists()


def test_sweep_validation_errors_in_a_real_process(tmp_path):
    for text, expected in [
        (SWEPT_STUDY.replace("[sweep]", "[sweep]\nt_final = [1.0, 2.0]"),
         "swept.toml: sweep.t_final: cannot be swept"),
        (SWEPT_STUDY.replace("sigma_e = [2.0, 5.0]", "sigma_e = []"),
         "swept.toml: sweep.sigma_e: is an empty list"),
    ]:
        path = _write(tmp_path, text)
        done = run_mc("run", path, "--results", tmp_path / "results")
        assert done.returncode == 2
        assert expected in " ".join(done.stderr.split())
        assert "Traceback" not in done.stderr + done.stdout
        assert not (tmp_path / "results").exists()


# ------------------------------------------------------------------------------------------
# mc run, resume, status, guard
# ------------------------------------------------------------------------------------------


def test_swept_study_stores_the_product_with_its_parameter_columns(tmp_path):
    path = _write(tmp_path, SWEPT_STUDY)
    study = load_study(path)
    results = tmp_path / "results"
    done = run_mc("run", path, "--results", results, "--jobs", "2", "--quiet")
    assert done.returncode == 0, done.stderr
    assert "swept: 24 runs" in done.stdout
    frame = _parquet(results, "swept")
    assert len(frame) == 2 * 2 * 3 * 2 and not frame.duplicated(KEYS).any()
    expected = set(itertools.product([2.0, 5.0], [3, 8], ["none", "resnet"], [0, 1, 2]))
    assert set(frame[KEYS].itertuples(index=False, name=None)) == expected
    constant = {"sigma_s": 2.0, "gamma": 1.0, "sigma_theta": 0.0, "weight_init": 0.05,
                "dt": 1e-3, "t_final": 0.2, "q": 1.0, "r": 0.01, "adaptation": "gradient",
                "gradient_layout": "consistent", "study": "swept"}
    for column, value in constant.items():
        assert (frame[column] == value).all(), column
    hashes = {p.as_dict()["sigma_e"]: p.hash for p in study.grid_points()}
    assert (frame["study_hash"] == frame["sigma_e"].map(hashes)).all()
    assert (frame["steps"] <= 200).all()
    # the swept value reached the kernel: the runs differ between the two gains
    resnet = frame[frame.architecture == "resnet"].set_index(["plant_seed", "seed"])
    low, high = resnet[resnet.sigma_e == 2.0], resnet[resnet.sigma_e == 5.0]
    assert (low.e_rms != high.e_rms).all()

    # one grid point equals the same settings run without a sweep
    plain_text = (SWEPT_STUDY.replace("[sweep]\nsigma_e = [2.0, 5.0]\nplant_seed = [3, 8]\n", "")
                  .replace("sigma_s = 2.0", "sigma_e = 5.0\nsigma_s = 2.0")
                  .replace("n = 3", "seed = 8\nn = 3"))
    plain = _write(tmp_path, plain_text, "plain.toml")
    assert run_mc("run", plain, "--results", tmp_path / "plain", "--quiet").returncode == 0
    alone = _parquet(tmp_path / "plain", "swept")
    point = frame[(frame.sigma_e == 5.0) & (frame.plant_seed == 8)].reset_index(drop=True)
    metrics = ["architecture", "seed", "cost", "e_rms", "f_tilde_rms", "u_rms", "e_final",
               "e_tail_max", "t_end", "status", "steps", *PARAMETER_COLUMNS]
    pd.testing.assert_frame_equal(point[metrics], alone[metrics], check_exact=True)


def _batch_files(results: Path) -> list[Path]:
    return list(results.rglob("*.parquet"))


def test_killed_swept_run_resumes_without_duplicates(tmp_path):
    path = _write(tmp_path, SLOW_SWEPT_STUDY, "slow-swept.toml")
    results = tmp_path / "results"
    process = start_mc("run", path, "--results", results, "--jobs", "2", "--batch-size", "1",
                       "--quiet")
    deadline = time.monotonic() + 60
    while len(_batch_files(results)) < 2:
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "no batch written within 60 s"
        time.sleep(0.005)
    process.send_signal(signal.SIGKILL)
    process.communicate(timeout=30)
    assert process.returncode == -signal.SIGKILL
    partial = _parquet(results, "slow-swept")
    assert 0 < len(partial) < 12, "the run was not killed mid-way"
    assert not partial.duplicated(KEYS).any()

    resumed = run_mc("run", path, "--results", results, "--jobs", "2", "--quiet")
    assert resumed.returncode == 0, resumed.stderr
    assert f"{len(partial)} of 12 were already stored" in resumed.stdout
    final = _parquet(results, "slow-swept")
    assert not list(results.rglob(".*.tmp"))
    assert len(final) == 12 and not final.duplicated(KEYS).any()
    assert set(final[KEYS].itertuples(index=False, name=None)) == set(
        itertools.product([2.0, 5.0], [3, 8], ["resnet"], [0, 1, 2]))
    kept = final.merge(partial[[*KEYS, "created_at"]], on=KEYS, suffixes=("", "_before"))
    assert len(kept) == len(partial) and (kept.created_at == kept.created_at_before).all()


def test_status_per_grid_point_and_architecture(tmp_path):
    path = _write(tmp_path, SWEPT_STUDY)
    study = load_study(path)
    results = tmp_path / "results"
    part = run_mc("run", path, "--results", results, "--arch", "resnet", "--seeds", "0:2",
                  "--quiet")
    assert part.returncode == 0, part.stderr
    assert "swept: 8 runs" in part.stdout and "of 8 were already stored" in part.stdout
    rows = progress.study_status(study, ResultsDir.of(results, "swept"))
    assert [(dict(r.grid_point)["sigma_e"], r.architecture, r.done, r.missing, r.total)
            for r in rows] == [(2.0, "resnet", 4, 2, 6), (2.0, "none", 0, 6, 6),
                               (5.0, "resnet", 4, 2, 6), (5.0, "none", 0, 6, 6)]
    shown = run_mc("status", path, "--results", results)
    assert shown.returncode == 0, shown.stderr
    lines = [" ".join(line.replace("│", " ").replace("┃", " ").split())
             for line in shown.stdout.splitlines()]
    assert "sigma_e architecture done diverged missing total" in lines
    assert "5 resnet 4 0 2 6" in lines
    assert sum(line.startswith(("2 none ", "5 none ")) for line in lines) == 2


def test_guard_per_grid_point(tmp_path):
    """A folder takes a study that keeps all its grid points (and runs only the new ones)."""
    results = tmp_path / "results"
    plain = _write(tmp_path, TINY_STUDY, "tiny.toml")
    assert run_mc("run", plain, "--results", results, "--quiet").returncode == 0
    stored = {p: p.stat().st_mtime_ns for p in _batch_files(results)}
    manifest = read_manifest(ResultsDir.of(results, "tiny"))
    assert manifest["schema"] == SCHEMA_VERSION and len(manifest["points"]) == 1

    # the same settings, now one value of a sweep: only the new value runs
    swept_text = TINY_STUDY.replace("sigma_e = 2.0\n", "").replace(
        "[monte_carlo]", "[sweep]\nsigma_e = [2.0, 4.0]\n\n[monte_carlo]")
    swept = _write(tmp_path, swept_text, "tiny.toml")
    more = run_mc("run", swept, "--results", results, "--quiet", "--no-compact")
    assert more.returncode == 0, more.stderr
    assert "has 1 grid point(s) more" in more.stdout
    assert "tiny: 18 runs" in more.stdout and "18 of 36 were already stored" in more.stdout
    assert {p: p.stat().st_mtime_ns for p in stored} == stored
    frame = _parquet(results, "tiny")
    assert len(frame) == 36 and sorted(frame.sigma_e.unique()) == [2.0, 4.0]
    manifest = read_manifest(ResultsDir.of(results, "tiny"))
    assert manifest["hash"] == load_study(swept).hash and len(manifest["extends"]) == 1
    again = run_mc("run", swept, "--results", results, "--quiet")
    assert again.returncode == 0 and "36 of 36 were already stored" in again.stdout

    # dropping a value, or changing a setting of the stored points, is refused
    for text, change in [
        (swept_text.replace("sigma_e = [2.0, 4.0]", "sigma_e = [4.0]"),
         "sweep.sigma_e: [2.0, 4.0] -> [4.0]"),
        (swept_text.replace("t_final = 0.3", "t_final = 0.2"), "simulation.t_final: 0.3 -> 0.2"),
    ]:
        refused = run_mc("run", _write(tmp_path, text, "tiny.toml"), "--results", results)
        assert refused.returncode == 2
        message = " ".join(refused.stderr.split())
        assert change in message and "--force-new" in message
    assert len(_parquet(results, "tiny")) == 36


def test_folder_of_the_previous_schema_is_refused_clearly(tmp_path, tiny):
    results = tmp_path / "results"
    assert run_mc("run", tiny, "--results", results, "--quiet").returncode == 0
    folder = ResultsDir.of(results, "tiny")
    manifest = json.loads(folder.manifest.read_text())
    for key in ("schema", "points"):
        del manifest[key]
    folder.manifest.write_text(json.dumps(manifest))
    for command in ("run", "status"):
        refused = run_mc(command, tiny, "--results", results)
        assert refused.returncode == 2
        message = " ".join(refused.stderr.split())
        assert "results schema version 1" in message
        assert f"writes version {SCHEMA_VERSION}" in message
        assert "--force-new" in message and "Traceback" not in refused.stderr
    fresh = run_mc("run", tiny, "--results", results, "--force-new", "--quiet")
    assert fresh.returncode == 0 and "moved the old runs aside" in fresh.stdout
    assert len(_parquet(results, "tiny")) == 18
