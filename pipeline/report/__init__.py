"""The report stage (``mc report``): from a study's stored runs to a shareable folder.

:func:`build_report` (:mod:`~.build`) writes ``<results>/<study>/report/``, whole, into a
new folder that then replaces it (:mod:`~.swap`); :func:`rich_table1` (:mod:`~.console`) is
its table for the terminal. One package per kind of report, one module per topic:

- :mod:`~.table1`: a plain study (Table I, distributions, comparisons, best-of-N, figures);
- :mod:`~.sweep`: a swept study (the numbers per grid point, ``sensitivity.md``, figures);
- :mod:`~.decomposition`: the ablation's decomposition of a decrease into its steps;
- :mod:`~.claims`: every statement as a record (``claims.json``) and its one renderer;
- :mod:`~.page`: numbers in cells, Markdown as HTML, the page ``index.html``;
- shared by all: the run each architecture is represented by (:mod:`~.selection`),
  distributions and comparisons (:mod:`~.statistics`), intervals and the chance that one run
  beats another (:mod:`~.uncertainty`), the re-simulation checks (:mod:`~.checks`), the
  metrics and their names (:mod:`~.metrics`), what a report made (:mod:`~.outcome`), the
  paper's numbers (:mod:`~.reference`, from ``paper_reference.toml`` beside it) and the
  figures' common style (:mod:`~.figures`).
"""

from resnet_mc.pipeline.report.build import build_report
from resnet_mc.pipeline.report.claims import Claim, render
from resnet_mc.pipeline.report.console import rich_table1
from resnet_mc.pipeline.report.metrics import SUMMARY_METRICS
from resnet_mc.pipeline.report.outcome import Report, ReportError
from resnet_mc.pipeline.report.reference import Reference, load_reference, paper_claim
from resnet_mc.pipeline.report.selection import select_best, table1
from resnet_mc.pipeline.report.statistics import (
    distribution_summary,
    improvement_pct,
    improvements,
    robustness,
)
from resnet_mc.pipeline.report.table1.sentences import comparison_claims
from resnet_mc.pipeline.report.table1.tables import table1_frame, table1_markdown, table1_tex

__all__ = [
    "SUMMARY_METRICS",
    "Claim",
    "Reference",
    "Report",
    "ReportError",
    "build_report",
    "comparison_claims",
    "distribution_summary",
    "improvement_pct",
    "improvements",
    "load_reference",
    "paper_claim",
    "render",
    "rich_table1",
    "robustness",
    "select_best",
    "table1",
    "table1_frame",
    "table1_markdown",
    "table1_tex",
]
