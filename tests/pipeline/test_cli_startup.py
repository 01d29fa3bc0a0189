"""The command line answers at once: ``mc --help``, completion and ``import cli`` load no
heavy package (Numba, pandas, matplotlib, ...), nor does ``mc status`` load Numba or the
plotting packages, each checked in a fresh interpreter.

Wall-clock bounds would be flaky on a shared machine; what makes ``mc`` slow to start is
importing those packages, so the tests check which modules a start-up loaded.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from resnet_mc.pipeline import cli
from resnet_mc.pipeline import trace as tracing

from .test_progress import store_swept_tiny

#: What ``mc --help`` once loaded, ~2 s of start-up between them; only the commands that use
#: them import them now.
HEAVY = ("numba", "pandas", "matplotlib", "scipy", "pyarrow", "joblib", "resnet_mc.kernels")

#: What ``mc status`` needs none of: it reads the stored runs with pyarrow and counts them
#: (the storage checks move arrays to numpy by DLPack and buffers: pyarrow's conversions
#: through Python objects would import pandas).
NOT_FOR_STATUS = ("numba", "pandas", "matplotlib", "scipy", "joblib",
                  "resnet_mc.kernels.simulate", "resnet_mc.pipeline.report",
                  "resnet_mc.pipeline.trace")

#: Imports the CLI and the modules named in argv[3], runs ``mc ARGV`` (unless it is null) in
#: this fresh interpreter, then prints which of argv[2] it loaded, as JSON, on the last line.
PROBE = """\
import importlib, json, sys
argv = json.loads(sys.argv[1])
from resnet_mc.pipeline.cli import app
for name in json.loads(sys.argv[3]):
    importlib.import_module(name)
if argv is not None:
    try:
        app(argv, prog_name="mc")
    except SystemExit:
        pass
print(json.dumps(sorted(m for m in json.loads(sys.argv[2]) if m in sys.modules)))
"""


def start(argv: list[str] | None, modules: tuple[str, ...] = HEAVY, imports: tuple[str, ...] = (),
          **env: str) -> tuple[list[str], list[str]]:
    """What ``mc ARGV`` printed (its lines) and which of ``modules`` it (with ``imports``)
    loaded."""
    done = subprocess.run([sys.executable, "-c", PROBE, json.dumps(argv), json.dumps(modules),
                           json.dumps(imports)], capture_output=True, text=True, timeout=60,
                          env={**os.environ, "COLUMNS": "200", **env})
    assert done.returncode == 0, done.stderr
    *printed, loaded = done.stdout.strip().splitlines()
    return printed, json.loads(loaded)


@pytest.mark.parametrize("argv", [None, ["--help"], *([command, "--help"] for command in (
    "run", "status", "report", "trace", "compact", "query", "warm"))],
    ids=lambda argv: "import" if argv is None else "mc " + " ".join(argv))
def test_start_up_loads_no_heavy_package(argv):
    assert start(argv)[1] == []


def test_status_loads_no_report_or_plotting_module(tiny, tmp_path):
    printed, modules = start(["status", str(tiny), "--results", str(tmp_path / "results")],
                             ("matplotlib", "resnet_mc.pipeline.report",
                              "resnet_mc.pipeline.trace", "joblib"))
    assert any("tiny" in line for line in printed)
    assert modules == []


@pytest.mark.parametrize("module", ["resnet_mc.kernels.vocabulary",
                                    "resnet_mc.pipeline.commands.status"])
def test_what_status_imports_loads_no_numba_pandas_or_matplotlib(module):
    # The status command's chain (progress, storage, study) validates a study with the
    # kernels' vocabulary: the kernels package must not load its Numba modules for that.
    modules = (*NOT_FOR_STATUS, "resnet_mc.kernels.vocabulary")
    assert start(None, modules, imports=(module,))[1] == ["resnet_mc.kernels.vocabulary"]


def test_status_of_a_stored_study_loads_no_numba_pandas_or_plotting(tmp_path):
    study, results = store_swept_tiny(tmp_path)
    printed, modules = start(["status", str(study), "--results", str(results)], NOT_FOR_STATUS)
    rows = [" ".join(line.replace("│", " ").split()) for line in printed]
    assert "2 resnet 6 1 0 6" in rows and "4 shallow-4 0 0 6 6" in rows
    assert modules == []


def test_shell_completion_answers_without_heavy_packages():
    # What the shell runs at each TAB (typer's completion protocol): it must be quick too.
    printed, modules = start([], _MC_COMPLETE="complete_bash", COMP_WORDS="mc run --ba",
                             COMP_CWORD="2")
    assert printed == ["--batch-size", "--backend"]
    assert modules == []


def test_completion_can_be_shown_and_installed():
    shown = CliRunner().invoke(cli.app, ["--show-completion", "bash"], prog_name="mc")
    assert shown.exit_code == 0
    assert "complete -o default -F _mc_completion mc" in shown.output
    helped = CliRunner().invoke(cli.app, ["--help"], env={"COLUMNS": "200"})
    assert "--install-completion" in helped.output


def test_trace_weights_default_is_the_trace_modules():
    assert cli.TRACE_WEIGHTS == str(tracing.DEFAULT_WEIGHTS)


def test_run_loads_no_numba_in_the_parent(tmp_path):
    # The workers simulate; the parent plans and writes (planning takes the lane count from
    # the kernels' vocabulary), so its start-up, before it sends the first batch, is shorter.
    study = Path(__file__).resolve().parents[2] / "studies" / "smoke.toml"
    printed, modules = start(["run", str(study), "--jobs", "2", "--quiet", "--results",
                              str(tmp_path / "results")],
                             ("numba", "matplotlib", "resnet_mc.kernels.simulate"))
    assert any("32 runs (0 diverged)" in line for line in printed)
    assert modules == []


#: Runs ``mc ARGV`` in this fresh interpreter, then prints, as JSON, OPENBLAS_NUM_THREADS and
#: the thread count of the OpenBLAS that numpy loaded (None where numpy has another BLAS).
BLAS_PROBE = """\
import ctypes, json, os, sys
from resnet_mc.pipeline.cli import app
try:
    app(json.loads(sys.argv[1]), prog_name="mc")
except SystemExit:
    pass
maps = open("/proc/self/maps").read().splitlines()
lib = next((line.split()[-1] for line in maps if "openblas" in line.lower()), None)
threads = None
if lib is not None:
    blas = ctypes.CDLL(lib)
    for name in ("scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads",
                 "openblas_get_num_threads64_", "openblas_get_num_threads"):
        if hasattr(blas, name):
            threads = getattr(blas, name)()
            break
print(json.dumps({"variable": os.environ.get("OPENBLAS_NUM_THREADS"), "threads": threads}))
"""


@pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="reads /proc/self/maps")
@pytest.mark.parametrize("users", [None, "2"], ids=["unset", "set by the user"])
def test_run_starts_one_blas_thread_in_the_parent_unless_told(tmp_path, users):
    # OpenBLAS starts a spinning thread per core when numpy loads; the parent of mc run does
    # no linear algebra, and those threads took CPU from the workers starting beside it.
    study = Path(__file__).resolve().parents[2] / "studies" / "smoke.toml"
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    if users is not None:
        env["OPENBLAS_NUM_THREADS"] = users
    argv = ["run", str(study), "--jobs", "1", "--quiet", "--arch", "none",
            "--results", str(tmp_path / "results")]
    done = subprocess.run([sys.executable, "-c", BLAS_PROBE, json.dumps(argv)],
                          capture_output=True, text=True, timeout=120, env=env)
    assert done.returncode == 0, done.stderr
    seen = json.loads(done.stdout.strip().splitlines()[-1])
    expected = users or "1"
    assert seen["variable"] == expected
    if seen["threads"] is not None:  # numpy's OpenBLAS: the count it started with, at most
        assert seen["threads"] == min(int(expected), len(os.sched_getaffinity(0)))  # the cores
