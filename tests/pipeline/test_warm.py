"""``mc warm``: every kernel a study needs, compiled once into Numba's cache, then loaded.

The end-to-end test runs the real ``mc`` in fresh processes on a private, empty
``NUMBA_CACHE_DIR``, and tells compiling from loading twice over: by ``mc warm``'s own lines
(Numba's compile events) and by the cache folder, whose files a process that compiles
nothing leaves as they were. Each check is first seen to fail where it should.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

from typer.testing import CliRunner

from resnet_mc.pipeline import cli
from resnet_mc.pipeline.commands.warm import DEFAULT_STUDIES, kernels_of
from resnet_mc.pipeline.study import load_study

from .conftest import mc_command
from .test_cli_startup import start

ROOT = Path(__file__).resolve().parents[2]
SMOKE = ROOT / "studies" / "smoke.toml"


def mc(cache: Path, *args: str | Path) -> list[str]:
    """``mc ARGS`` in a fresh process with Numba's cache in ``cache``: its stdout lines."""
    done = subprocess.run([*mc_command(), *map(str, args)], capture_output=True, text=True,
                          timeout=300, cwd=ROOT,
                          env={**os.environ, "NUMBA_CACHE_DIR": str(cache), "COLUMNS": "200"})
    assert done.returncode == 0, done.stderr
    return done.stdout.splitlines()


def snapshot(cache: Path) -> dict[str, tuple[int, int]]:
    """Every file of the cache folder with its size and modification time."""
    return {str(p.relative_to(cache)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in cache.rglob("*") if p.is_file()}


def outcomes(lines: list[str]) -> dict[str, str]:
    """``mc warm``'s kernel lines: what each kernel did, by kernel (the label before ': ')."""
    return dict(line.rsplit(": ", 1) for line in lines[:-1])


def test_warm_compiles_once_then_warm_and_run_load_from_the_cache(tmp_path):
    cache, results = tmp_path / "numba", tmp_path / "results"
    # An mc run on an empty cache compiles: the cache check sees it (and the kernel it
    # compiled is then in the cache, so the first mc warm finds that one there).
    mc(cache, "run", SMOKE, "--results", results, "--arch", "none", "--seeds", "0:1", "-q",
       "--jobs", "1")
    assert snapshot(cache)
    first = mc(cache, "warm", SMOKE, "--jobs", "2")
    done = outcomes(first)
    assert len(done) == 3  # batched w = 4 and w = 8, per-run
    w4 = "batched kernel n=4 w=4 L=32, tanh (smoke: resnet, fully-connected, none)"
    assert done.pop(w4).startswith("in the cache, loaded in ")
    assert all(what.startswith("compiled in ") for what in done.values()), first
    assert first[-1].startswith("mc warm: 3 kernels of 1 study in ")
    assert first[-1].endswith("(2 compiled, 1 in the cache; --jobs 2)")

    before = snapshot(cache)
    second = mc(cache, "warm", SMOKE, "--jobs", "1")
    assert all(what.startswith("in the cache, loaded in ")
               for what in outcomes(second).values()), second
    assert second[-1].endswith("(0 compiled, 3 in the cache; --jobs 1)")
    assert snapshot(cache) == before

    mc(cache, "run", SMOKE, "--results", results, "-q", "--jobs", "2")
    assert snapshot(cache) == before  # the whole study ran on the warmed kernels


def test_the_paper_studies_need_three_kernels():
    needed = kernels_of([load_study(ROOT / path) for path in DEFAULT_STUDIES])
    assert [k.key.describe() for k in needed] == [
        "batched kernel n=10 w=100 L=32, tanh", "batched kernel n=10 w=10 L=32, tanh",
        "per-run kernel, tanh"]
    assert needed[1].users["paper-table1"] == ["resnet", "fully-connected", "shallow-10",
                                               "none"]
    assert len(needed[1].users) == len(DEFAULT_STUDIES)


def test_a_bad_study_is_refused_in_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    got = CliRunner().invoke(cli.app, ["warm", str(bad)], env={"COLUMNS": "200"})
    assert got.exit_code == 2
    assert got.output.strip().splitlines() == [f"error: {bad}: not valid TOML: Invalid value "
                                               "(at line 1, column 8)"]


def test_without_a_study_outside_the_project_it_says_what_to_do(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    got = CliRunner().invoke(cli.app, ["warm"], env={"COLUMNS": "200"})
    assert got.exit_code == 2
    assert "run mc warm in the project folder, or name the study files" in got.output


def test_warm_help_loads_no_heavy_package():
    printed, modules = start(["warm", "--help"])
    assert any("mc warm" in line for line in printed)
    assert modules == []
