"""The whole suite's set-up: the kernels of the pipeline tests' tiny study, compiled once, and
which tests share a process.

``make test`` runs the suite in one process per core (pytest-xdist, ``--dist loadgroup``).
Each test file runs whole in one process (its module fixtures run once), and so do together
all the files that use one of the report tests' session fixtures (:data:`SHARED_BUILDS`:
each runs and reports a study, a few seconds to 20 s), so that each of those is built once
per suite, not once per process (:func:`pytest_collection_modifyitems`).

Many test files run ``mc run`` on the tiny study of ``tests/pipeline/conftest.py`` (n = 3,
hidden widths 3 and 4); their first ``mc run`` in either process would compile its kernels,
both processes at the same moment, and under load a compile outlasts a command's time-out.
So the session starts with one ``mc warm`` of that study (its distinct kernels in parallel,
into the usual Numba cache; ``make venv`` warmed the paper's and smoke's): every test then
loads them. Under xdist only the controlling process warms, before it starts the workers.
"""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

import pytest

TINY = Path(__file__).resolve().parent / "pipeline" / "conftest.py"

#: The session fixtures of tests/pipeline/report/conftest.py: each a study run and reported.
SHARED_BUILDS = frozenset({"smoke", "emod", "plants", "sweep", "ablation"})

#: The xdist group of the test files that use one of :data:`SHARED_BUILDS`.
SHARED_GROUP = "report-builds"


def _tiny_study() -> str:
    """``TINY_STUDY`` of tests/pipeline/conftest.py, read from its source (importing that
    conftest here would register its fixtures twice)."""
    for node in ast.parse(TINY.read_text()).body:
        if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == "TINY_STUDY" for t in node.targets):
            return str(ast.literal_eval(node.value))
    raise LookupError(f"no TINY_STUDY in {TINY}")


@pytest.hookimpl(tryfirst=True)
def pytest_sessionstart(session: pytest.Session) -> None:
    if hasattr(session.config, "workerinput"):  # an xdist worker: the controller warmed
        return
    script = shutil.which("mc", path=str(Path(sys.executable).parent))
    if script is None:  # the tests that need mc say so themselves
        return
    with tempfile.TemporaryDirectory(prefix="resnet-mc-tests-warm-") as tmp:
        study = Path(tmp) / "tiny.toml"
        study.write_text(_tiny_study())
        subprocess.run([script, "warm", str(study), "--jobs", str(os.cpu_count() or 1)],
                       capture_output=True, text=True, timeout=1800, check=False)


@pytest.hookimpl(tryfirst=True)  # before xdist reads the groups
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Each test file's group (``--dist loadgroup``): its own path, or :data:`SHARED_GROUP`
    where one of its tests uses a shared build (as an argument of the test or of one of its
    fixtures: a fixture only looked up with ``request.getfixturevalue`` is not seen)."""
    files: dict[Path, list[pytest.Item]] = defaultdict(list)
    for item in items:
        files[item.path].append(item)
    for path, tests in files.items():
        shared = any(SHARED_BUILDS.intersection(getattr(t, "fixturenames", ())) for t in tests)
        group = SHARED_GROUP if shared else path.relative_to(config.rootpath).as_posix()
        for test in tests:
            test.add_marker(pytest.mark.xdist_group(group))
