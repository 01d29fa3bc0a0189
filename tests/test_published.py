"""The committed Table I reports are what this code computes: each best-J run they print is
re-simulated from its study file and seed and must give the printed figures.

The runs behind ``results/*/report/table1.md`` stay out of git (only the report tables are
committed), so nothing else ties a published table to the kernels, the plant draw and the
seed streams of today's code: a change to any of them that moves a printed digit would leave
the tables stale without a test failing. Each row with a seed is re-run with the per-run
kernel (``trace.resimulate``, what ``mc trace`` does) and its J, ‖e_rms‖, ‖f̃_rms‖, ‖u_rms‖
and max ‖e‖ over the second half are compared at the table's own precision (half a unit in
the last printed digit). A row of another study's initial weights (the e-modification
report's) names no architecture of its study and is skipped, as are diverged rows (no seed).
"""

from __future__ import annotations

from decimal import Decimal
from pathlib import Path

import pytest

from resnet_mc.pipeline import trace
from resnet_mc.pipeline.report.selection import labels
from resnet_mc.pipeline.study import load_study

ROOT = Path(__file__).resolve().parents[1]
TABLES = sorted(ROOT.glob("results/*/report/table1.md"))
#: Printed columns and the run's metric each shows.
METRICS = {"J": "cost", "‖e_rms‖": "e_rms", "‖f̃_rms‖": "f_tilde_rms", "‖u_rms‖": "u_rms",
           "max ‖e‖, t ≥ T/2": "e_tail_max"}


def best_rows(table: Path) -> list[dict[str, str]]:
    """The rows of the first table of ``table`` (Table I), as column → cell."""
    lines = [line for line in table.read_text().splitlines() if line.startswith("|")]
    header = [cell.strip() for cell in lines[0].strip("|").split("|")]
    rows = []
    for line in lines[2:]:
        cells = [cell.strip() for cell in line.strip("|").split("|")]
        if len(cells) != len(header):  # the next table
            break
        rows.append(dict(zip(header, cells, strict=True)))
    return rows


def runs_of(table: Path) -> list[tuple[str, str, int, int | None, dict[str, str]]]:
    """(study, architecture, seed, plant seed, printed figures) of every re-runnable row."""
    study_name = table.parent.parent.name
    study = load_study(ROOT / "studies" / f"{study_name}.toml")
    by_label = {label: name for name, label in labels(study).items()}
    found = []
    for row in best_rows(table):
        name = by_label.get(row["Architecture"])
        if name is None or not row["seed"].isdigit():
            continue
        plant = int(row["plant"]) if "plant" in row else None
        found.append((study_name, name, int(row["seed"]), plant,
                      {column: row[column] for column in METRICS}))
    return found


CASES = [case for table in TABLES for case in runs_of(table)]


def test_every_committed_table_has_rows_to_check():
    # the paper's Table I and each scenario study print at least one finished best run
    names = {case[0] for case in CASES}
    assert {"paper-table1", "paper-emod", "robustness", "lorenz", "van-der-pol"} <= names
    assert all(table.parent.parent.name in names for table in TABLES)


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"{c[0]}-{c[1]}-p{c[3]}-s{c[2]}")
def test_a_published_best_run_is_what_the_code_computes(case):
    study_name, arch, seed, plant_seed, printed = case
    study = load_study(ROOT / "studies" / f"{study_name}.toml")
    metrics = trace.resimulate(study, arch, seed, trace.check_plant_seed(study, plant_seed),
                               record_every=study.simulation.n_steps, weights=0).metrics
    assert not metrics.diverged[0]
    for column, field in METRICS.items():
        shown = Decimal(printed[column])
        half_unit = Decimal(1).scaleb(shown.as_tuple().exponent) / 2
        value = float(getattr(metrics, field)[0])
        assert abs(Decimal(value) - shown) <= half_unit, (column, value, printed[column])


def test_the_check_fails_on_a_digit_that_is_off(tmp_path):
    # a table that prints one digit the code does not give is caught
    table = ROOT / "results" / "paper-table1" / "report" / "table1.md"
    study_name, arch, seed, plant_seed, printed = runs_of(table)[0]
    off = dict(printed, J=f"{Decimal(printed['J']) + Decimal('0.001')}")
    with pytest.raises(AssertionError, match="'J'"):
        test_a_published_best_run_is_what_the_code_computes(
            (study_name, arch, seed, plant_seed, off))
