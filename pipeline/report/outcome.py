"""What ``mc report`` made (:class:`Report`: its folder, files, rows, checks and notes),
why it could not make one (:class:`ReportError`), and how the stored runs that did not
finish ended (:func:`stored_outcomes`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import pandas as pd

from resnet_mc.pipeline.report.checks import Check
from resnet_mc.pipeline.report.selection import BestRun
from resnet_mc.pipeline.study import Study


def stored_outcomes(frame: pd.DataFrame) -> str:
    """``96 diverged``, and ``, 3 stopped at a non-finite plant f(x) (plant_nonfinite)``
    where a Python plant returned NaN or ±inf (``, 2 stopped at a singular input gain
    (gain_singular)`` where g(x, t) could not be inverted): the runs of ``frame`` that did
    not finish, counted by their status."""
    status = frame["status"]
    nonfinite = int((status == "plant_nonfinite").sum())
    singular = int((status == "gain_singular").sum())
    return f"{int((status == 'diverged').sum())} diverged" + (
        f", {nonfinite} stopped at a non-finite plant f(x) (plant_nonfinite)" if nonfinite
        else "") + (
        f", {singular} stopped at a singular input gain (gain_singular)" if singular else "")


class ReportError(ValueError):
    """A report that cannot be made as asked; ``str()`` is the user's message."""


@dataclass
class Report:
    """What :func:`~.build.build_report` made."""

    study: Study
    folder: Path
    rows: list[BestRun]
    comparison: list[str]
    #: The claims of the sections after What the data support (best of N), for claims.json.
    more_claims: list = field(default_factory=list)
    checks: list[Check] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)
    robustness: tuple[pd.DataFrame, pd.DataFrame] | None = None
    #: A swept study's (table, improvement spread, divergence spread); see
    #: :mod:`~resnet_mc.pipeline.report.sweep.grid`.
    sensitivity: tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame] | None = None

    @property
    def index(self) -> Path:
        return self.folder / "index.md"

    @property
    def html(self) -> Path:
        """``index.html``, the page (:mod:`~resnet_mc.pipeline.report.page.html`)."""
        return self.folder / "index.html"

    def moved_to(self, folder: Path) -> Report:
        """This report with its folder and files where ``folder`` now holds them."""
        return replace(self, folder=folder,
                       files=[folder / p.relative_to(self.folder) for p in self.files])

    @property
    def checks_passed(self) -> bool:
        return all(c.passed for c in self.checks)
