"""Fixtures of the benchmark tests: ``bench.py`` and its suite, imported as bench.py runs.

``bench.py`` runs with its folder first on ``sys.path`` and imports ``suite.<module>``;
importing the suite sets the BLAS thread counts for its own process, which the fixture undoes
so that the rest of the test session keeps its environment.
"""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import pytest

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"


@pytest.fixture(scope="session")
def bench_import() -> Callable[[str], ModuleType]:
    """``bench_import("suite.targets")`` is ``benchmarks/suite/targets.py``, ``"bench"`` is
    ``benchmarks/bench.py``."""

    def load(name: str) -> ModuleType:
        saved, saved_path = dict(os.environ), list(sys.path)
        sys.path.insert(0, str(BENCHMARKS))
        try:
            return importlib.import_module(name)
        finally:
            os.environ.clear()
            os.environ.update(saved)
            sys.path[:] = saved_path

    return load
