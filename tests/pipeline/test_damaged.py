"""A damaged results folder is refused with a message naming the file, never a traceback."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from .conftest import run_mc


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file() and p.name != ".lock"}


@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    """The tiny study run once; each test damages a copy of its study.json."""
    from .conftest import TINY_STUDY

    folder = tmp_path_factory.mktemp("damaged")
    study = folder / "tiny.toml"
    study.write_text(TINY_STUDY)
    results = folder / "results"
    done = run_mc("run", study, "--results", results, "--quiet")
    assert done.returncode == 0, done.stderr
    return study, results


DAMAGE = {
    "truncated": lambda text: text[: len(text) // 2],
    "empty": lambda text: "",
    "not JSON": lambda text: "hello\n",
    "a JSON list": lambda text: "[1, 2]\n",
    "no study hash": lambda text: json.dumps({"study": "tiny"}),
    "not UTF-8": lambda text: "\udcff",
}


@pytest.mark.parametrize("damage", DAMAGE)
@pytest.mark.parametrize("command", ["run", "status", "report", "trace"])
def test_a_damaged_manifest_is_refused_and_nothing_changes(stored, damage, command):
    study, results = stored
    manifest = results / "tiny" / "study.json"
    good = manifest.read_bytes()
    try:
        text = DAMAGE[damage](good.decode())
        manifest.write_bytes(text.encode("utf-8", "surrogateescape"))
        before = _snapshot(results)
        extra = ["--arch", "resnet", "--seed", "0", "-o", str(results / "t.parquet")] \
            if command == "trace" else []
        done = run_mc(command, study, "--results", results, *extra)
        message = " ".join(done.stderr.split())
        assert done.returncode == 2, done.stdout + done.stderr
        assert f"{manifest} is damaged" in message and "Traceback" not in done.stderr
        assert "--force-new" in message
        assert _snapshot(results) == before
    finally:
        manifest.write_bytes(good)


def test_force_new_moves_a_folder_with_a_damaged_manifest_aside(stored, tmp_path):
    study, results = stored
    copy = tmp_path / "results"
    import shutil

    shutil.copytree(results, copy)
    (copy / "tiny" / "study.json").write_text("{")
    done = run_mc("run", study, "--results", copy, "--force-new", "--quiet")
    assert done.returncode == 0 and "moved the old runs aside" in done.stdout, done.stderr
    assert json.loads((copy / "tiny" / "study.json").read_text())["study"] == "tiny"
