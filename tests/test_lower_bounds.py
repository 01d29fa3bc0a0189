"""pyproject.toml's lower bounds: pinned by .ci/lowest_constraints.py, run on by test-lowest.

``make test-lowest`` installs the pins of ``.ci/lowest_constraints.py`` in ``.venv-lowest`` and
runs a fast part of the suite there with ``RESNET_MC_LOWEST`` naming the pins; then
:func:`test_the_lowest_venv_holds_exactly_the_lower_bounds` checks that those versions, and
Python's lowest, are the ones the tests ran on (a pin pip did not honour would prove nothing).
:func:`test_smoke_through_the_cli_and_every_reader` runs the README's first look through the
real ``mc`` and reads its Parquet back with pandas, pyarrow, polars and DuckDB, and through
``mc query``: the readers whose versions the bounds name, on the kernels ``make venv`` warms.
"""

from __future__ import annotations

import csv
import os
import shutil
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import duckdb
import pandas as pd
import polars as pl
import pyarrow as pa
import pyarrow.dataset as ds
import pytest
from packaging.requirements import Requirement
from packaging.version import Version

from resnet_mc.pipeline.storage import SCHEMA, ResultsDir, read_runs

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / ".ci" / "lowest_constraints.py"
SMOKE = ROOT / "studies" / "smoke.toml"
KEYS = ["architecture", "plant_seed", "seed"]


def _pins(text: str) -> dict[str, Version]:
    pins = {}
    for line in text.splitlines():
        name, version = line.split("==")
        pins[name] = Version(version)
    return pins


def _constraints(*args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True,
                          text=True, timeout=60)


def test_each_direct_dependency_is_pinned_to_its_lower_bound():
    done = _constraints()
    assert done.returncode == 0, done.stderr
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    requirements = [Requirement(r) for r in (project["dependencies"]
                                             + project["optional-dependencies"]["test"]
                                             + project["optional-dependencies"]["dask"])]
    expected = {}
    for requirement in requirements:
        [bound] = requirement.specifier  # one specifier, a lower bound
        assert bound.operator == ">=", requirement
        expected[requirement.name.lower()] = Version(bound.version)
    assert _pins(done.stdout) == expected


@pytest.mark.parametrize("requirement", ['"scipy"', '"scipy>=1.15,<2"', '"scipy~=1.15"'])
def test_a_dependency_without_a_plain_lower_bound_is_refused(tmp_path, requirement):
    pyproject = tmp_path / "pyproject.toml"
    pyproject.write_text(f'[project]\ndependencies = ["numpy>=1.26", {requirement}]\n')
    done = _constraints("--extras", "", "--pyproject", pyproject)
    assert done.returncode != 0 and done.stdout == ""
    assert done.stderr.strip().splitlines() == [
        f"{pyproject}: '{requirement[1:-1]}' is not 'name>=version': give it a lower bound and "
        "no other specifier"]


@pytest.mark.skipif(not os.environ.get("RESNET_MC_LOWEST"),
                    reason="make test-lowest sets RESNET_MC_LOWEST to its pins")
def test_the_lowest_venv_holds_exactly_the_lower_bounds():
    pins = _pins((ROOT / os.environ["RESNET_MC_LOWEST"]).read_text())
    installed = {name: Version(metadata.version(name)) for name in pins}
    assert installed == pins
    python = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["requires-python"]
    assert python.startswith(">=")  # and so Python's lowest minor version is the one to run
    assert sys.version_info[:2] == Version(python.removeprefix(">=")).release[:2]


def _mc(*args: str | Path) -> subprocess.CompletedProcess[str]:
    mc = shutil.which("mc", path=str(Path(sys.executable).parent))
    assert mc is not None, "the mc console script is not installed"
    return subprocess.run([mc, *map(str, args)], capture_output=True, text=True, timeout=900,
                          env={**os.environ, "COLUMNS": "200"})


def _rows(table: pa.Table) -> pd.DataFrame:
    frame = table.to_pandas()
    frame["architecture"] = frame["architecture"].astype(str)
    frame["created_at"] = frame["created_at"].dt.tz_convert("UTC")
    return frame[SCHEMA.names].sort_values(KEYS).reset_index(drop=True)


def test_smoke_through_the_cli_and_every_reader(tmp_path):
    done = _mc("run", SMOKE, "--results", tmp_path, "--jobs", "2", "--quiet")
    assert done.returncode == 0, done.stderr
    assert "smoke: 32 runs (0 diverged)" in done.stdout
    runs = ResultsDir.of(tmp_path, "smoke").runs
    stored = _rows(read_runs(ResultsDir.of(tmp_path, "smoke")))
    assert len(stored) == 32
    con = duckdb.connect()  # kept: before 1.5, a relation does not keep its connection open
    readers = {
        "pandas": pa.Table.from_pandas(pd.read_parquet(runs), preserve_index=False),
        "pyarrow.dataset": ds.dataset(runs, partitioning="hive").to_table(),
        "polars": pl.scan_parquet(runs / "**/*.parquet", hive_partitioning=True).collect()
        .to_arrow(),
        "duckdb": con.sql(f"SELECT * FROM read_parquet('{runs}/**/*.parquet', "
                          "hive_partitioning = true)").to_arrow_table(),
    }
    for name, table in readers.items():
        pd.testing.assert_frame_equal(_rows(table), stored, check_exact=True, obj=name)

    sql = "SELECT architecture, min(cost) AS best_J, count(*) AS n FROM runs GROUP BY 1"
    output = tmp_path / "best.csv"
    queried = _mc("query", SMOKE, sql, "--results", tmp_path, "-o", output)
    assert queried.returncode == 0, queried.stderr
    with open(output) as handle:
        got = {r["architecture"]: (float(r["best_J"]), int(r["n"]))
               for r in csv.DictReader(handle)}
    expected = stored.groupby("architecture")["cost"].agg(["min", "count"])
    assert got == {a: (row["min"], row["count"]) for a, row in expected.iterrows()}
