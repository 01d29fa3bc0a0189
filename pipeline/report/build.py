"""``mc report``'s entry point: :func:`build_report` checks that a study's runs are stored
and are of this version of the study, then writes the Table I report of a plain study
(:mod:`~.table1.report`) or the sensitivity report of a swept one (:mod:`~.sweep.report`),
the records of its sentences, ``claims.json`` (:mod:`~.claims`), a page per run it names
(``runs/``, :mod:`~.runs`) and its page, ``index.html`` (:mod:`~.page.html`), into a new
folder that then takes the place of ``<results>/<study>/report/`` whole (:mod:`~.swap`).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from resnet_mc.pipeline import storage
from resnet_mc.pipeline.report.claims import Claim, write_claims
from resnet_mc.pipeline.report.outcome import Report, ReportError
from resnet_mc.pipeline.report.page.html import write_page
from resnet_mc.pipeline.report.runs.write import write_run_pages
from resnet_mc.pipeline.report.selection import read_frame
from resnet_mc.pipeline.report.swap import swapped_in
from resnet_mc.pipeline.report.sweep.report import build_sweep_report
from resnet_mc.pipeline.report.table1.report import build_table1_report
from resnet_mc.pipeline.storage import ResultsDir
from resnet_mc.pipeline.study import Study


def build_report(study: Study, results_root: Path, *, weights_from: str | None = None,
                 status: Callable[[str], None] | None = None) -> Report:
    """Write the report of ``study`` from its stored runs into ``<results>/<study>/report/``.

    The report is written into a new folder beside it, which replaces ``report/`` once
    complete: nothing of an earlier report stays, and a report that fails leaves the earlier
    one as it was.

    Parameters
    ----------
    study : Study
    results_root : Path
        The results root (``--results``).
    weights_from : str, optional
        A study (file or stored name) whose best ResNet initial weights are re-run under
        this study's settings (figure 4; the paper does so for its e-modification run).
        Default: the reference file's ``weights_from`` for this study, if it is stored.
    status : callable, optional
        Called with a short line before each slow step (for a spinner).

    Raises
    ------
    ReportError
        Nothing stored; the folder belongs to another version of the study; an explicit
        ``weights_from`` that is not stored or does not fit.
    """
    say = status or (lambda line: None)
    results = ResultsDir.of(results_root, study.name)
    try:
        storage.check_study(results, study)
    except storage.StudyChanged as exc:
        raise ReportError(str(exc)) from None
    writer = storage.running_writer(results)
    frame = read_frame(results)
    if frame.empty:
        raise ReportError(f"no runs of {study.name} are stored in {results.runs}; run them "
                          f"first: mc run {study.path or study.name}")
    if study.grid_columns and weights_from is not None:
        raise ReportError(f"--weights-from: {study.path or study.name} sweeps "
                          f"{', '.join(study.grid_columns)}; its report (sensitivity) "
                          "re-runs no other study's weights")
    folder = results.root / "report"
    with swapped_in(folder) as staging:
        if study.grid_columns:
            made = build_sweep_report(study, frame, staging, say)
        else:
            made = build_table1_report(study, frame, staging, results_root, weights_from, say)
        if writer is not None:
            made.notes.append(f"{study.name} is still running (mc run, {writer}); this report "
                              "is of the batches finished so far")
        # the records of every sentence of the report, beside index.md
        claims = [c for c in made.comparison if isinstance(c, Claim)] + made.more_claims
        made.files.append(write_claims(claims, staging / "claims.json"))
        # a page per run the tables and claims name (runs/), each re-simulated
        made.files += write_run_pages(study, frame, staging, rows=made.rows,
                                      results_root=results_root, status=say)
        say("writing index.html")
        made.files.append(write_page(made))
    return made.moved_to(folder)
