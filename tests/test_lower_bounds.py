"""pyproject.toml's lower bounds: pinned by .ci/lowest_constraints.py, run on by test-lowest.

``make test-lowest`` installs the pins of ``.ci/lowest_constraints.py`` in ``.venv-lowest`` and
runs a fast part of the suite there with ``RESNET_MC_LOWEST`` naming the pins; then
:func:`test_the_lowest_venv_holds_exactly_the_lower_bounds` checks that those versions, and
Python's lowest, are the ones the tests ran on (a pin pip did not honour would prove nothing).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / ".ci" / "lowest_constraints.py"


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
