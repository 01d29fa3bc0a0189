"""``mc report`` of a study with the ablation's architectures: the sweep report carries the
decomposition (its section in index.md and index.html, its files, its sentences on the
terminal); a sweep without them has none of it."""

from __future__ import annotations

from html import unescape

import pandas as pd
import pytest

from .conftest import invoke
from .decomposition_naive import STUDY

DECOMPOSITION_FILES = ("decomposition.md", "decomposition.csv", "decomposition_spread.csv",
                       "decomposition-e_rms.png", "decomposition-e_rms.pdf",
                       "decomposition-e_rms.svg")


@pytest.fixture(scope="module")
def reported(ablation, tmp_path_factory):
    """(the report folder, mc report's stdout) of the tiny ablation, and of it without
    identity (no decomposition)."""
    _, results, done = ablation
    made = {"ablation": (results / "tiny-ablation" / "report", done.stdout)}
    folder = tmp_path_factory.mktemp("without-identity")
    path = folder / "study.toml"
    path.write_text(STUDY.replace('[[architecture]]\nname = "identity"\nkind = "identity"\n', "")
                    .replace('name = "tiny-ablation"', 'name = "tiny-sweep"'))
    results = folder / "results"
    for command in ("run", "report"):
        extra = ("--jobs", "1", "--quiet") if command == "run" else ()
        done = invoke(command, path, "--results", results, *extra)
        assert done.returncode == 0, done.stdout + done.stderr
    made["without identity"] = (results / "tiny-sweep" / "report", done.stdout)
    return made


def test_the_sweep_report_has_the_decomposition(reported):
    folder, stdout = reported["ablation"]
    for name in DECOMPOSITION_FILES:
        assert (folder / name).is_file(), name
    index = (folder / "index.md").read_text(encoding="utf-8")
    assert "## Where the ResNet's advantage comes from" in index
    assert index.index("## Where the ResNet's advantage comes from") < index.index("## Figures")
    assert "decomposition-e_rms.png" in index
    html = unescape((folder / "index.html").read_text(encoding="utf-8"))
    assert "Where the ResNet's advantage comes from" in html
    assert html.count("<img") >= index.count("![")  # the decomposition's figure included
    table = pd.read_csv(folder / "decomposition.csv")
    assert set(table["sigma_e"]) == {0.8, 2.0} and set(table["plant_seed"]) == {22, 23}
    assert "At σ_e = 2" in stdout  # the decomposition's sentences reach the terminal


def test_a_sweep_without_the_ablation_architectures_has_no_decomposition(reported):
    folder, _ = reported["without identity"]
    assert (folder / "index.md").is_file()
    assert not any((folder / name).exists() for name in DECOMPOSITION_FILES)
    assert "advantage comes from" not in (folder / "index.md").read_text(encoding="utf-8")
