"""How ``make test`` spreads the suite over its processes (tests/conftest.py): every test file
whole in one, and the files that use a shared report build together in one."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace

import pytest

from tests.conftest import SHARED_GROUP, pytest_collection_modifyitems

ROOT = Path(__file__).resolve().parents[1]


@dataclass
class Item:
    """What the hook reads of a collected test, and the marks it adds."""

    path: Path
    fixturenames: list[str]
    marks: list[pytest.Mark] = field(default_factory=list)

    def add_marker(self, mark: pytest.MarkDecorator) -> None:
        self.marks.append(mark.mark)


def _groups(items: list[Item]) -> dict[str, set[str]]:
    pytest_collection_modifyitems(SimpleNamespace(rootpath=ROOT), items)
    found: dict[str, set[str]] = {}
    for item in items:
        assert [m.name for m in item.marks] == ["xdist_group"]
        found.setdefault(item.path.name, set()).add(item.marks[0].args[0])
    return found


def test_a_file_with_one_test_on_a_shared_build_goes_whole_to_the_shared_group():
    report = ROOT / "tests" / "pipeline" / "report"
    items = [Item(report / "test_a.py", ["tmp_path"]), Item(report / "test_a.py", ["plants"]),
             Item(report / "test_b.py", ["request", "emod", "smoke"]),
             Item(ROOT / "tests" / "kernels" / "test_c.py", ["tmp_path", "sweeps"]),
             Item(ROOT / "tests" / "kernels" / "test_c.py", [])]
    assert _groups(items) == {"test_a.py": {SHARED_GROUP}, "test_b.py": {SHARED_GROUP},
                              "test_c.py": {"tests/kernels/test_c.py"}}


def test_the_collected_suite_has_its_groups(request):
    """The hook ran on this session's items: this file's tests are its own group."""
    items = [i for i in request.session.items if i.path == Path(__file__)]
    assert items and {m.args[0] for i in items for m in i.iter_markers("xdist_group")} == \
        {"tests/test_suite_groups.py"}
