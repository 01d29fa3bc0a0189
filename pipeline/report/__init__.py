"""The report stage (``mc report``): from a study's stored runs to a shareable folder.

:func:`build_report` (:mod:`~.build`) writes ``<results>/<study>/report/``, whole, into a
new folder that then replaces it (:mod:`~.swap`); :func:`rich_table1` (:mod:`~.console`) is
its table for the terminal. One module per topic:

- a plain study (:mod:`~.table1_report`): the run each architecture is represented by
  (:mod:`~.selection`), distributions and comparisons (:mod:`~.statistics`), the best-of-N
  curve (:mod:`~.best_of_n`), what the data support (claims, :mod:`~.sentences`, each
  rendered by :mod:`~.claims`), Markdown / LaTeX /
  CSV (:mod:`~.render`), the figures (:mod:`~.table1_figures`, drawn by :mod:`~.figures`)
  and another study's best weights re-run (:mod:`~.weights_from`);
- a swept study (:mod:`~.sweep_report`): the numbers per grid point (:mod:`~.sweep`), the
  paper's claim in sentences (:mod:`~.sweep_claim`), ``sensitivity.md``
  (:mod:`~.sweep_markdown`) and the figures against each swept setting (:mod:`~.sweep_figures`);
- both: the intervals of every median and decrease and the chance that one run beats
  another (:mod:`~.uncertainty`), the re-simulation checks (:mod:`~.checks`), the metrics
  and their names
  (:mod:`~.metrics`), what a report made (:mod:`~.outcome`), the paper's numbers
  (:mod:`~.reference`, from the data file ``paper_reference.toml`` beside it) and the page
  ``index.html`` (:mod:`~.html_page`, its Markdown converted by :mod:`~.md_html`).
"""

from resnet_mc.pipeline.report.build import build_report
from resnet_mc.pipeline.report.claims import Claim, render
from resnet_mc.pipeline.report.console import rich_table1
from resnet_mc.pipeline.report.metrics import SUMMARY_METRICS
from resnet_mc.pipeline.report.outcome import Report, ReportError
from resnet_mc.pipeline.report.reference import Reference, load_reference, paper_claim
from resnet_mc.pipeline.report.render import table1_frame, table1_markdown, table1_tex
from resnet_mc.pipeline.report.selection import select_best, table1
from resnet_mc.pipeline.report.sentences import comparison_claims
from resnet_mc.pipeline.report.statistics import (
    distribution_summary,
    improvement_pct,
    improvements,
    robustness,
)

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
