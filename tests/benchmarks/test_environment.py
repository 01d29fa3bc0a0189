"""benchmarks/suite/environment.py: BLAS single-threaded before numpy loads, caller's kept.

Every timing of ``make bench`` runs on one core, so the suite sets the BLAS thread counts
before numpy or numba is imported, and hands the caller's environment, unchanged, to its
subprocesses. A fresh interpreter records the variables at the moment numpy and numba are
first looked for: through the entry point and through a section imported on its own.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BENCHMARKS = ROOT / "benchmarks"
THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")

WATCH = """
import importlib, json, os, sys

VARS = {vars!r}
seen = {{}}


class Watch:
    def find_spec(self, name, path=None, target=None):
        if name in ("numpy", "numba") and name not in seen:
            seen[name] = {{v: os.environ.get(v) for v in VARS}}
        return None


sys.meta_path.insert(0, Watch())
sys.path.insert(0, {benchmarks!r})
importlib.import_module({module!r})
caller = importlib.import_module("suite.environment").CALLER_ENV
print(json.dumps({{"seen": seen, "caller": {{v: caller.get(v) for v in VARS}}}}))
"""


@pytest.mark.parametrize("module", ["bench", "suite.kernels", "suite.report"])
def test_blas_threads_are_set_before_numpy_and_numba_load(module):
    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARS}
    code = WATCH.format(vars=THREAD_VARS, benchmarks=str(BENCHMARKS), module=module)
    proc = subprocess.run([sys.executable, "-c", code], env=env, cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    found = json.loads(proc.stdout)
    ones = {v: "1" for v in THREAD_VARS}
    assert found["seen"] == {"numpy": ones, "numba": ones}
    # the subprocesses (mc run, the compile probe) get the caller's settings: none here
    assert found["caller"] == {v: None for v in THREAD_VARS}


def test_caller_thread_settings_are_kept():
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "2"}
    code = WATCH.format(vars=THREAD_VARS, benchmarks=str(BENCHMARKS), module="suite.kernels")
    proc = subprocess.run([sys.executable, "-c", code], env=env, cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    found = json.loads(proc.stdout)
    assert found["seen"]["numpy"]["OPENBLAS_NUM_THREADS"] == "2"
    assert found["caller"]["OPENBLAS_NUM_THREADS"] == "2"
