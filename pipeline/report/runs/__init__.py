"""A page per named run (``report/runs/``): the best-J and median runs a report's
tables and claims name, each with its seeds, settings, stored metrics, a figure from a
re-simulation and the ``mc trace`` command that reproduces it. Where a page lives is
:func:`~.names.run_page` alone, so that every link to it is written the same way; which
runs a report names is :func:`~.named.named_runs` alone, so that the links the tables write
(:meth:`~.named.NamedRuns.page`, :meth:`~.named.NamedRuns.role_page`) and the pages
:func:`~.write.write_run_pages` writes are the same set. The page's HTML and its command are
:mod:`~.page`, its figure :mod:`~.figure`."""

from resnet_mc.pipeline.report.runs.named import (
    BEST,
    LONGEST,
    MAX_PAGES,
    MEDIAN,
    NamedRun,
    NamedRuns,
    named_runs,
)
from resnet_mc.pipeline.report.runs.names import RUNS_FOLDER, run_page

__all__ = ["BEST", "LONGEST", "MAX_PAGES", "MEDIAN", "RUNS_FOLDER", "NamedRun",
           "NamedRuns", "named_runs", "run_page"]
