"""Write pip constraints that pin each direct dependency of resnet-mc to its lower bound.

pip has no lowest-resolution mode, so ``make test-lowest`` installs the project with
``-c`` of this file's output: every dependency of ``[project.dependencies]`` and of the
optional groups named (``test`` and ``dask`` by default, what ``make venv`` installs) becomes
``name==lower bound``. A dependency without a ``>=`` bound, or with an upper one, is refused:
its lowest version would be whatever pip chose, and the check would prove nothing.

Usage: ``python .ci/lowest_constraints.py [--extras test,dask] > constraints.txt``.
"""

from __future__ import annotations

import argparse
import re
import sys
import tomllib
from pathlib import Path

PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"

#: ``name[extras]>=version``, nothing else: the form every bound in pyproject.toml has.
REQUIREMENT = re.compile(r"^\s*([A-Za-z0-9][A-Za-z0-9._-]*)\s*(?:\[[^\]]*\])?\s*>=\s*"
                         r"([0-9][A-Za-z0-9.]*)\s*$")


def lower_bounds(pyproject: Path, extras: list[str]) -> dict[str, str]:
    """The lower bound of each direct dependency and of those of ``extras``, by name."""
    project = tomllib.loads(pyproject.read_text())["project"]
    requirements = list(project["dependencies"])
    optional = project.get("optional-dependencies", {})
    for extra in extras:
        if extra not in optional:
            raise SystemExit(f"{pyproject}: no optional dependency group {extra!r}")
        requirements += optional[extra]
    bounds: dict[str, str] = {}
    for requirement in requirements:
        match = REQUIREMENT.match(requirement)
        if match is None:
            raise SystemExit(f"{pyproject}: {requirement!r} is not 'name>=version': give it "
                             "a lower bound and no other specifier")
        name = re.sub(r"[-_.]+", "-", match.group(1)).lower()
        bounds[name] = match.group(2)
    return bounds


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--extras", default="test,dask",
                        help="optional groups to pin too, comma-separated (default: test,dask)")
    parser.add_argument("--pyproject", type=Path, default=PYPROJECT)
    args = parser.parse_args(argv)
    extras = [e for e in args.extras.split(",") if e]
    for name, version in lower_bounds(args.pyproject, extras).items():
        sys.stdout.write(f"{name}=={version}\n")


if __name__ == "__main__":
    main()
