"""Which table cells of a report's page link to a run's own page (:func:`run_cell_links`).

A run's page is always :func:`~resnet_mc.pipeline.report.runs.names.run_page` of what
identifies the run; a cell links to it only where that page is written in the report folder,
so every link of the page resolves. The cells that name a run:

- Table I (a table with ``Architecture`` and ``seed`` columns): the seed of each best-J run,
  the architecture found from its row's title in ``table1.csv``;
- a sweep's table of every grid point (``sensitivity.md``): the best-J ‖e_rms‖ cell, its run
  from ``sensitivity.csv`` (``best_seed`` at the row's grid point and plant draw).
"""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

from resnet_mc.pipeline.report.page.markdown import CellLink
from resnet_mc.pipeline.report.runs.names import run_page
from resnet_mc.pipeline.report.sweep.grid import show, symbol

#: The column of a sweep's table whose cell names the best-J run.
BEST_CELL = "best ‖e_rms‖"


def _page(folder: Path, architecture: str, seed: int, plant: int | None,
          point: dict[str, object] | None = None) -> str | None:
    """The run's page where it is written (with its plant draw named, or without)."""
    for candidate in dict.fromkeys([plant, None]):
        href = run_page(architecture, seed, candidate, point)
        if (folder / href).is_file():
            return href
    return None


def _plant(text: str) -> int | None:
    return int(text) if text.strip().lstrip("-").isdigit() else None


def run_cell_links(folder: Path) -> CellLink | None:
    """``(header, row) -> href`` of the cells of the report in ``folder`` that name a run
    with a page; None where the report has no run pages."""
    if not (folder / "runs").is_dir():
        return None
    titles: dict[str, str] = {}
    if (folder / "table1.csv").is_file():
        table1 = pd.read_csv(folder / "table1.csv")
        for rec in table1.to_dict("records"):
            title = (rec["label"] if rec["selection"] == "best J"
                     else f"{rec['label']}, {rec['selection']}")
            titles[title] = rec["architecture"]
    cells: dict[tuple[str, ...], tuple[str, int, int | None, dict[str, object]]] = {}
    keys: list[str] = []
    if (folder / "sensitivity.csv").is_file():
        sweep = pd.read_csv(folder / "sensitivity.csv")
        keys = list(sweep.columns[:list(sweep.columns).index("plant_seed")])
        for rec in sweep.to_dict("records"):
            if isinstance(rec["best_seed"], float) and math.isnan(rec["best_seed"]):
                continue
            plant = None if pd.isna(rec["plant_seed"]) else int(rec["plant_seed"])
            at = tuple(show(rec[k]) for k in keys) + ("—" if plant is None else str(plant),
                                                       rec["label"])
            cells[at] = (rec["architecture"], int(rec["best_seed"]), plant,
                         {k: rec[k] for k in keys})

    def link(header: str, row: dict[str, str]) -> str | None:
        if header == "seed" and "Architecture" in row and row["seed"].isdigit():
            name = titles.get(row["Architecture"])
            if name is None:
                return None
            return _page(folder, name, int(row["seed"]), _plant(row.get("plant", "")))
        if header == BEST_CELL and "Architecture" in row and "plant" in row:
            at = tuple(row.get(symbol(k), "") for k in keys) + (row["plant"],
                                                                 row["Architecture"])
            if at in cells:
                return _page(folder, *cells[at])
        return None

    return link
