"""The report stage (``mc report``): from a study's stored runs to a shareable folder.

:func:`build_report` writes ``<results>/<study>/report/``: Table I, the distributions, the
comparisons, figures and an ``index.md`` for a plain study, the sensitivity report for a
study with a ``[sweep]``; :func:`rich_table1` is its table for the terminal. The paper's
numbers come from the data file ``paper_reference.toml`` beside this module.
"""

from resnet_mc.pipeline.report.metrics import SUMMARY_METRICS
from resnet_mc.pipeline.report.reference import Reference, load_reference, paper_claim
from resnet_mc.pipeline.report.render import table1_frame, table1_markdown, table1_tex
from resnet_mc.pipeline.report.selection import select_best, table1
from resnet_mc.pipeline.report.sentences import comparison_lines
from resnet_mc.pipeline.report.statistics import (
    distribution_summary,
    improvement_pct,
    improvements,
    robustness,
)
from resnet_mc.pipeline.report.table1_report import Report, ReportError, build_report, rich_table1

__all__ = [
    "SUMMARY_METRICS",
    "Reference",
    "Report",
    "ReportError",
    "build_report",
    "comparison_lines",
    "distribution_summary",
    "improvement_pct",
    "improvements",
    "load_reference",
    "paper_claim",
    "rich_table1",
    "robustness",
    "select_best",
    "table1",
    "table1_frame",
    "table1_markdown",
    "table1_tex",
]
