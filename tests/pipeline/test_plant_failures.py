"""A Python plant that fails, through the real ``mc``: one that raises ends the command in one
line (exit 2) that names its exception, t, x and run, keeping the batches stored before; one
that returns NaN while x is finite is stored as ``plant_nonfinite`` at the step it did, which
a plain Python Euler loop of the same closed loop finds too.

Each study has one architecture, ``none`` (no network), so its user-plant kernel is one
small specialisation, compiled once into Numba's cache.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pytest

from resnet_mc.pipeline.report.outcome import stored_outcomes
from resnet_mc.pipeline.report.selection import table1
from resnet_mc.pipeline.study import load_study

from .conftest import rows, run_mc
from .report.claims_naive import problems

#: x1 falls from 1 towards the reference −1 + sin t, below ``limit`` after about 0.2 s.
STUDY = """\
name = "{name}"

[plant]
kind = "python"
module = "plants/{name}.py"
{params}x0 = [1.0, 0.0]

[reference]
offset = -1.0
amplitude = 1.0
omega = 1.0

[simulation]
t_final = 0.5
dt = 1e-3

[controller]
sigma_e = 2.0
sigma_s = 2.0
gamma = 1.0

[monte_carlo]
seeds = 3
weight_init = 0.05

[[architecture]]
name = "none"
kind = "none"
{sweep}"""

RAISES = """\
import numpy as np


def drift(x, params):
    if x[0] < params.limit:
        raise ValueError("x1 must stay positive")
    return np.array([-x[0], -x[1]])
"""

SQRT = """\
import numpy as np


def drift(x, params):
    return np.array([params.k * np.sqrt(x[0]), -x[1]])
"""

#: The one line of a plant that raised (t and x are those of the failing step).
RAISED_LINE = re.compile(
    r"error: plant drift\(x, params\) of plants/raises\.py raised "
    r"ValueError\('x1 must stay positive'\) at t = (?P<t>[0-9.e-]+) s, "
    r"x = \[(?P<x>[^\]]+)\], run seed (?P<seed>\d) \(architecture none\)\. The batches "
    r"written before are kept; fix the function and run the same command again")


def _study(folder: Path, name: str, source: str, param: str, value: float,
           sweep: str = "") -> Path:
    (folder / "plants").mkdir(exist_ok=True)
    (folder / "plants" / f"{name}.py").write_text(source)
    path = folder / f"{name}.toml"
    params = "" if sweep else f"params = {{ {param} = {value} }}\n"  # or swept
    path.write_text(STUDY.format(name=name, params=params, sweep=sweep))
    return path


def _naive_first_failure(k: float, dt: float = 1e-3, n_steps: int = 500) -> int | None:
    """The step i at which f(x_i) = (k √x1, −x2) is first not finite, by a plain Euler loop
    of the closed loop without a network (u = ẋ_d − σ_e e − σ_s sgn e), as the docs write it."""
    x = [1.0, 0.0]
    for i in range(n_steps):
        t = i * dt
        xd = [-1.0 + math.sin(t)] * 2
        xd_dot = [math.cos(t)] * 2
        if x[0] < 0.0:
            return i
        f = [k * math.sqrt(x[0]), -x[1]]
        e = [x[j] - xd[j] for j in range(2)]
        u = [xd_dot[j] - 2.0 * e[j] - 2.0 * (e[j] > 0) + 2.0 * (e[j] < 0) for j in range(2)]
        x = [x[j] + dt * (f[j] + u[j]) for j in range(2)]
    return None


def test_a_plant_that_raises_is_one_line_and_exit_2(tmp_path):
    """No traceback: the exception's type and message, its t, x and run, exit 2; the folder
    this run made holds no run, so nothing of it is left (no manifest, no lock file)."""
    study = _study(tmp_path, "raises", RAISES, "limit", 0.2)
    done = run_mc("run", study, "--results", tmp_path / "results", "--quiet", "--jobs", "1",
                  timeout=900)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    hit = RAISED_LINE.fullmatch(lines[0])
    assert hit, lines[0]
    x = [float(v) for v in hit["x"].split(", ")]
    assert x[0] < 0.2 and 0.0 < float(hit["t"]) < 0.5  # where drift raises, before T
    assert hit["seed"] == "0"  # the first run of the first batch
    assert "Traceback" not in done.stderr + done.stdout
    assert not (tmp_path / "results" / "raises").exists()
    trace = run_mc("trace", study, "--arch", "none", "--seed", "0", "--results",
                   tmp_path / "results")  # the same run, re-simulated alone: the same line
    assert trace.returncode == 2, trace.stderr
    assert trace.stderr.strip() == (
        f"error: plant drift(x, params) raised ValueError('x1 must stay positive') at "
        f"t = {hit['t']} s, x = [{hit['x']}], run seed 0 (architecture none); fix the plant")


def test_the_runs_stored_before_a_plant_raised_stay_stored(tmp_path):
    """A sweep of the bound: the grid point where drift never raises is stored first (one
    worker, batches in grid order), the other raises; its runs stay, the folder is healthy
    and not locked, and mc status counts them."""
    study = _study(tmp_path, "raises", RAISES, "limit", 0.2,
                   sweep="\n[sweep.params]\nlimit = [-10.0, 0.2]\n")
    results = tmp_path / "results"
    done = run_mc("run", study, "--results", results, "--quiet", "--jobs", "1", timeout=900)
    assert done.returncode == 2, done.stderr
    assert RAISED_LINE.fullmatch(done.stderr.strip()), done.stderr
    stored = rows(results, "raises")
    assert sorted(stored["seed"]) == [0, 1, 2]
    assert set(stored["params.limit"]) == {-10.0} and set(stored["status"]) == {"ok"}
    folder = results / "raises"
    assert (folder / ".lock").read_text() == ""  # no process id: not a killed run's lock
    assert not [p for p in folder.rglob(".*") if p.name != ".lock"]  # no temporary file
    status = run_mc("status", study, "--results", results)
    assert status.returncode == 0, status.stderr
    assert "damaged" not in status.stdout + status.stderr


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_a_non_finite_plant_is_a_status_of_its_own(tmp_path, jobs):
    """√x1 once x1 < 0: every run stops at the step a plain Euler loop finds, with status
    plant_nonfinite (not diverged), t_end = i·dt, its metrics +inf; mc status and mc run's
    lines count them apart."""
    study = _study(tmp_path, "sqrt", SQRT, "k", -1.0)
    results = tmp_path / "results"
    done = run_mc("run", study, "--results", results, "--jobs", jobs, timeout=900)
    assert done.returncode == 0, done.stderr
    assert "3 runs (0 diverged, 3 stopped at a non-finite plant f(x))" in done.stdout
    step = _naive_first_failure(-1.0)
    assert step is not None and 0 < step < 500
    stored = rows(results, "sqrt")
    assert list(stored["status"]) == ["plant_nonfinite"] * 3
    assert list(stored["steps"]) == [step] * 3
    assert list(stored["t_end"]) == [step * 1e-3] * 3
    assert all(math.isinf(v) for v in stored["cost"])
    # the report counts them apart (its header, and Table I's rows: none of them finished)
    assert stored_outcomes(stored) == \
        "0 diverged, 3 stopped at a non-finite plant f(x) (plant_nonfinite)"
    [row] = table1(load_study(study), stored)
    assert (row.runs, row.diverged, row.plant_nonfinite, row.finished) == (3, 0, 3, 0)
    trace = run_mc("trace", study, "--arch", "none", "--seed", "1", "--results", results)
    assert trace.returncode == 0, trace.stderr
    assert (f"sqrt none seed 1: stopped at t = {step * 1e-3:.4g} s: the plant returned a "
            "non-finite f(x) (plant_nonfinite); equals the stored run") in trace.stdout
    status = run_mc("status", study, "--results", results)
    assert re.search(r"plant non-finite", status.stdout), status.stdout
    assert re.search(r"none\s*│\s*3\s*│\s*0\s*│\s*3\s*│\s*0\s*│\s*3", status.stdout), \
        status.stdout
    if jobs == "1":  # mc report counts them apart too, and names them, in a checked claim
        report = run_mc("report", study, "--results", results, timeout=900)
        assert report.returncode == 0, report.stderr
        folder = results / "sqrt" / "report"
        claims = json.loads((folder / "claims.json").read_text())
        [fault] = [c for c in claims if c["counts"] == "plant-nonfinite"]
        assert (fault["subject"], fault["value"], fault["n"]) == ("none", 3, 3)
        assert fault["subject_value"] == step * 1e-3
        assert "stopped at a non-finite plant f(x)" in fault["text"]
        assert not [c for c in claims if c["kind"] == "divergence"]  # not called diverged
        assert fault["text"] in (folder / "index.md").read_text()
        assert problems(folder) == []
