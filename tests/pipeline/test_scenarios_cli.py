"""Scenario studies through the real ``mc``: run, status, trace and report, then a changed
module refused by the results folder's guard; the example studies themselves.

Every run here compiles the kernels of a user's plant in its own process (they are never
cached on disk), so the studies are kept to one small network and a short horizon.
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest

from resnet_mc.pipeline import trace
from resnet_mc.pipeline.study import load_study

from .conftest import TINY_STUDY, rows, run_mc

STUDIES = Path(__file__).resolve().parents[2] / "studies"

#: The Lorenz plant under white noise and measurement noise: 4 seeds of a small ResNet and of
#: no network, 0.2 s at dt = 1e-3 (n = 3, w = 4, sigmoid: test_activation's kernel).
NOISY_LORENZ = """\
name = "noisy-lorenz"

[plant]
kind = "python"
module = "plants/lorenz.py"
params = { sigma = 10.0, rho = 28.0, beta = 2.6666666666666665 }
x0 = [0.0, 1.0, 0.0]

[reference]
offset = [0.0, 0.0, 25.0]
amplitude = 5.0
omega = [1.0, 1.0, 2.0]

[disturbance]
kind = "white"
intensity = 0.1
measurement_noise = 0.01

[simulation]
t_final = 0.2
dt = 1e-3

[controller]
sigma_e = 10.0
sigma_s = 2.0
gamma = 1.0

[monte_carlo]
seeds = 4
weight_init = 0.05

[[architecture]]
name = "resnet"
kind = "resnet"
blocks = 2
width = 4
activation = "sigmoid"

[[architecture]]
name = "none"
kind = "none"
"""


@pytest.fixture
def noisy(tmp_path: Path) -> Path:
    (tmp_path / "plants").mkdir()
    (tmp_path / "plants" / "lorenz.py").write_text((STUDIES / "plants" / "lorenz.py").read_text())
    path = tmp_path / "noisy-lorenz.toml"
    path.write_text(NOISY_LORENZ)
    return path


def test_a_noisy_python_plant_study_end_to_end(noisy, tmp_path):
    results = tmp_path / "results"
    done = run_mc("run", noisy, "--results", results, "--jobs", "1", "--quiet")
    assert done.returncode == 0, done.stderr
    frame = rows(results, "noisy-lorenz")
    assert len(frame) == 8 and (frame["status"] == "ok").all()
    assert frame["plant_seed"].isna().all()
    assert frame[frame.architecture == "resnet"]["cost"].nunique() == 4  # each its own noise

    # mc trace re-simulates a stored run exactly
    out = tmp_path / "trace.parquet"
    traced = run_mc("trace", noisy, "--arch", "resnet", "--seed", "2", "--results", results,
                    "--output", out)
    assert traced.returncode == 0, traced.stderr
    meta = json.loads(pq.read_schema(out).metadata[b"resnet_mc.trace"])
    stored = frame[(frame.architecture == "resnet") & (frame.seed == 2)]["cost"].item()
    assert meta["metrics"]["cost"] == stored
    assert trace.resimulate(load_study(noisy), "resnet", 2, None).metrics.cost[0] == stored

    # mc report writes its report, the scenario in its settings section
    report = run_mc("report", noisy, "--results", results, timeout=600)
    assert report.returncode == 0, report.stderr
    index = (results / "noisy-lorenz" / "report" / "index.md").read_text()
    assert 'kind = "white"' in index and "plants/lorenz.py" in index

    # a changed module is another study: refused, the stored rows untouched
    module = noisy.parent / "plants" / "lorenz.py"
    module.write_text(module.read_text().replace("params.beta * x[2]", "params.beta * x[2] + 0.0"))
    refused = run_mc("run", noisy, "--results", results, "--quiet")
    assert refused.returncode == 2 and "plant.sha256" in refused.stderr, refused.stderr
    pd.testing.assert_frame_equal(rows(results, "noisy-lorenz"), frame, check_exact=True)


@pytest.mark.parametrize("name", ["lorenz", "van-der-pol"])
def test_the_example_studies_run(name, tmp_path):
    """Two seeds of the cheapest architecture of each example, over its full horizon."""
    results = tmp_path / "results"
    done = run_mc("run", STUDIES / f"{name}.toml", "--results", results, "--seeds", "0:2",
                  "--arch", "none", "--quiet", timeout=600)
    assert done.returncode == 0, done.stderr
    frame = rows(results, name)
    assert len(frame) == 2 and (frame["status"] == "ok").all()
    assert (frame["steps"] == 10_000).all()


def _noisy_tiny(sweep: str) -> str:
    """The tiny study of the pipeline tests (random-basis plant, n = 3) under white noise and
    measurement noise, with ``sweep`` ("" for none) before its Monte Carlo table."""
    text = TINY_STUDY.replace("[simulation]", "[disturbance]\nkind = \"white\"\n"
                              "intensity = 0.5\nmeasurement_noise = 0.01\n\n[simulation]")
    if not sweep:
        return text
    for key in ("intensity = 0.5\n", "measurement_noise = 0.01\n"):
        text = text.replace(key, "")
    return text.replace("[monte_carlo]", f"[sweep]\n{sweep}\n[monte_carlo]")


SWEPT = ("disturbance_intensity = [0.0, 0.5]\nmeasurement_noise = [0.0, 0.01]\n")
SCENARIO_KEYS = ["disturbance_intensity", "measurement_noise"]


def test_a_swept_scenario_setting_is_a_column_of_its_study(tmp_path):
    """Sweeping scenario settings: each is a float64 column of the rows (read back by every
    reader, through compaction, status and query), a grid point's rows are the rows of the
    study written at its values, and a folder of the unswept study refuses the sweep."""
    results = tmp_path / "results"
    swept = tmp_path / "swept.toml"
    swept.write_text(_noisy_tiny(SWEPT).replace('name = "tiny"', 'name = "swept"'))
    # the first look, before any run: every count missing, the columns there
    first = run_mc("status", swept, "--results", results)
    assert first.returncode == 0 and "measurement_noise" in first.stdout, first.stderr
    none_yet = run_mc("query", swept, "SELECT count(measurement_noise) AS n FROM runs",
                      "--results", results)  # nothing to query yet: one line, exit 2
    assert none_yet.returncode == 2 and "no runs of swept are stored" in none_yet.stderr, \
        none_yet.stderr
    done = run_mc("run", swept, "--results", results, "--quiet")
    assert done.returncode == 0, done.stderr
    assert "swept: compacted" in done.stdout  # the compacted files keep the columns
    frame = rows(results, "swept")
    assert len(frame) == 4 * 3 * 6
    assert (frame[SCENARIO_KEYS].dtypes == "float64").all()
    assert sorted(frame.groupby(SCENARIO_KEYS).size().items()) == [
        ((i, v), 18) for i in (0.0, 0.5) for v in (0.0, 0.01)]
    by_reader = pd.read_parquet(results / "swept" / "runs")
    assert set(SCENARIO_KEYS) <= set(by_reader.columns) and len(by_reader) == len(frame)

    # one grid point is the study written at its values, bit for bit
    single = tmp_path / "single.toml"
    single.write_text(_noisy_tiny("").replace('name = "tiny"', 'name = "swept"'))
    alone = run_mc("run", single, "--results", tmp_path / "alone", "--quiet")
    assert alone.returncode == 0, alone.stderr
    point = frame[(frame.disturbance_intensity == 0.5) & (frame.measurement_noise == 0.01)]
    metrics = ["architecture", "seed", "cost", "e_rms", "f_tilde_rms", "u_rms", "steps"]
    expected = rows(tmp_path / "alone", "swept")
    pd.testing.assert_frame_equal(point[metrics].reset_index(drop=True),
                                  expected[metrics].reset_index(drop=True), check_exact=True)
    assert (point["study_hash"].to_numpy() == expected["study_hash"].to_numpy()).all()

    # the same study with its [sweep] keys in another order: the same runs, nothing to do
    reordered = tmp_path / "reordered.toml"
    reordered.write_text(swept.read_text().replace(SWEPT, "".join(reversed(
        SWEPT.splitlines(keepends=True)))))
    assert reordered.read_text() != swept.read_text()
    again = run_mc("run", reordered, "--results", results, "--quiet")
    assert again.returncode == 0 and "72 of 72 were already stored" in again.stdout, again.stderr

    status = run_mc("status", swept, "--results", results)
    assert status.returncode == 0 and "measurement_noise" in status.stdout, status.stderr
    counts = tmp_path / "counts.csv"
    query = run_mc("query", swept, "SELECT measurement_noise, count(*) AS n FROM runs "
                   "GROUP BY ALL ORDER BY 1", "--results", results, "-o", counts)
    assert query.returncode == 0, query.stderr
    assert pd.read_csv(counts).to_dict("list") == {"measurement_noise": [0.0, 0.01],
                                                   "n": [36, 36]}

    report = run_mc("report", swept, "--results", results, timeout=600)
    assert report.returncode == 0, report.stderr
    assert "measurement_noise" in (results / "swept" / "report" / "sensitivity.md").read_text()

    # the unswept study's folder does not take a study that sweeps its scenario settings
    refused = run_mc("run", swept, "--results", tmp_path / "alone", "--quiet")
    assert refused.returncode == 2
    message = " ".join(refused.stderr.split())
    assert ("sweeps the scenario setting(s) disturbance_intensity, measurement_noise; the "
            "runs stored in") in message and "--force-new" in message
    pd.testing.assert_frame_equal(rows(tmp_path / "alone", "swept"), expected,
                                  check_exact=True)
