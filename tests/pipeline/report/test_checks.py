"""The re-simulation checks fail when they should: a planted change of one stored number.

``mc report`` re-simulates the runs its figures show and compares each with the stored J
(a diverged run: its stored time of divergence); ``mc trace`` compares the run it traces.
Each test rewrites one value of one real batch file by a relative 1e-9 and asserts that the
report exits 1 and names that run, and only that run, as a MISMATCH.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest

from resnet_mc.pipeline import trace
from resnet_mc.pipeline.report.checks import Check, check_lines

from .conftest import run_mc

MISMATCH = "**MISMATCH**"


def test_the_comparison_answers_different_for_the_smallest_change():
    assert trace.same_cost(3.25, 3.25) and trace.same_cost(math.inf, math.inf)
    for stored, resimulated in ((3.25, float(np.nextafter(3.25, 4.0))), (3.25, 3.25 * (1 + 1e-9)),
                                (3.25, math.inf), (math.inf, 3.25), (0.0, 5e-324),
                                (3.25, math.nan)):
        assert not trace.same_cost(stored, resimulated), (stored, resimulated)
        assert not Check("run", stored, resimulated).passed
    lines = check_lines([Check("a, seed 1", 2.0, 2.0), Check("b, seed 2", 2.0, 2.0000001)])
    assert MISMATCH not in lines[0] and "same" in lines[0]
    assert lines[1].endswith(MISMATCH) and "relative difference 5.00e-08" in lines[1]


def _copy(results: Path, tmp_path: Path) -> Path:
    copy = tmp_path / "results"
    shutil.copytree(results, copy, ignore=shutil.ignore_patterns("report", "traces"))
    return copy


def _plant(results: Path, study: str, architecture: str, column: str, pick: str,
           plant_seed: int | None = None) -> tuple[int, float]:
    """Multiply ``column`` of one run by 1 + 1e-9 in its batch file; return (seed, old).

    ``pick``: ``"min"`` changes the run with the least value (the best-J run for ``cost``),
    ``"max"`` the one with the largest (the longest-lasting run for ``t_end``).
    """
    files = sorted((results / study / "runs" / f"architecture={architecture}").glob("*.parquet"))
    tables = [(path, pq.read_table(path)) for path in files]
    candidates = []
    for path, table in tables:
        rows = table.to_pydict()
        for i, value in enumerate(rows[column]):
            if plant_seed is None or rows["plant_seed"][i] == plant_seed:
                if math.isfinite(value):
                    candidates.append((value, rows["seed"][i], path, i))
    value, seed, path, index = (min if pick == "min" else max)(candidates)
    table = dict(tables)[path]
    values = table.column(column).to_numpy().copy()
    values[index] *= 1 + 1e-9
    field = table.schema.field(column)
    changed = table.set_column(table.schema.get_field_index(column), field,
                               pa.array(values, type=field.type))
    assert changed.schema == table.schema
    assert changed.schema.metadata == table.schema.metadata
    pq.write_table(changed, path)
    assert pc.sum(pc.not_equal(pq.read_table(path).column(column),
                               table.column(column))).as_py() == 1
    return seed, value


def _mismatches(index: str) -> list[str]:
    return [line for line in index.splitlines() if MISMATCH in line]


def test_a_changed_stored_j_is_a_mismatch_of_that_run_only(smoke, tmp_path):
    study, results, _ = smoke
    results = _copy(results, tmp_path)
    seed, cost = _plant(results, "smoke", "resnet", "cost", "min")
    done = run_mc("report", study, "--results", results)
    assert done.returncode == 1, done.stdout + done.stderr
    assert "check failed" in done.stderr and f"resnet, seed {seed}" in done.stderr
    index = (results / "smoke" / "report" / "index.md").read_text()
    [line] = _mismatches(index)
    assert line.startswith(f"- resnet, seed {seed}")
    assert f"stored J {cost * (1 + 1e-9)!r}, re-simulated {cost!r}" in line
    assert index.count("- ") > 1  # the other architectures' checks are there, and pass

    traced = run_mc("trace", study, "--arch", "resnet", "--seed", seed, "--results", results,
                    "-o", tmp_path / "t.parquet")
    assert traced.returncode == 1, traced.stdout + traced.stderr
    assert "stored J" in traced.stdout and "check failed" in traced.stderr
    assert (tmp_path / "t.parquet").exists()  # the trace is written all the same

    other = run_mc("trace", study, "--arch", "shallow-8", "--seed", 0, "--results", results,
                   "-o", tmp_path / "u.parquet")
    assert other.returncode == 0 and "equals the stored run" in other.stdout, other.stderr


def test_a_changed_time_of_divergence_is_a_mismatch(plants, tmp_path):
    """``none`` diverges in every run on plant 3: its longest-lasting run is checked."""
    study, results, _ = plants
    results = _copy(results, tmp_path)
    seed, t_end = _plant(results, "plants", "none", "t_end", "max", plant_seed=3)
    done = run_mc("report", study, "--results", results)
    assert done.returncode == 1, done.stdout + done.stderr
    index = (results / "plants" / "report" / "index.md").read_text()
    [line] = _mismatches(index)
    assert line.startswith(f"- none, seed {seed}, plant seed 3 (its longest-lasting run): "
                           f"stored time of divergence {t_end * (1 + 1e-9)!r}")


@pytest.mark.parametrize("seed", ["8", "999"])
def test_trace_refuses_a_seed_outside_the_study(smoke, tmp_path, seed):
    study, results, _ = smoke
    done = run_mc("trace", study, "--arch", "resnet", "--seed", seed, "--results", results,
                  "-o", tmp_path / "t.parquet")
    assert done.returncode == 2 and f"--seed {seed}" in done.stderr and "0 to 7" in done.stderr
    assert not (tmp_path / "t.parquet").exists()
