"""Where a named run's page lives: one file name per (architecture, seed, plant, grid point).

The name is built from what identifies the run, never from a table's order, so that a link
written by any table or claim and the page written for it agree:
``runs/resnet-seed87.html``, ``runs/resnet-seed87-plant3.html``,
``runs/resnet-seed87-plant3-sigma_e=5.html``.
"""

from __future__ import annotations

import re
from collections.abc import Mapping

#: The folder of the run pages, relative to the report folder (and to ``index.html``).
RUNS_FOLDER = "runs"

_UNSAFE = re.compile(r"[^A-Za-z0-9_.=+-]")


def _part(value: object) -> str:
    text = f"{value:g}" if isinstance(value, float) else str(value)
    return _UNSAFE.sub("_", text)


def run_page(architecture: str, seed: int, plant_seed: int | None = None,
             point: Mapping[str, object] | None = None) -> str:
    """The page of a run, relative to the report folder: ``runs/<arch>-seed<S>[-plant<P>]
    [-<name>=<value>…].html``, the grid point's swept settings in the study's order."""
    name = f"{_part(architecture)}-seed{int(seed)}"
    if plant_seed is not None:
        name += f"-plant{int(plant_seed)}"
    for key, value in (point or {}).items():
        name += f"-{_part(key)}={_part(value)}"
    return f"{RUNS_FOLDER}/{name}.html"


__all__ = ["RUNS_FOLDER", "run_page"]
