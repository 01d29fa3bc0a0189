"""``mc report STUDY``: Table I (or a sweep's report), figures, index.md and index.html.

Builds the report from the stored runs (:func:`resnet_mc.pipeline.report.build_report`),
prints Table I and what the data support, and exits with 1 when a re-simulated run does not
reproduce its stored J (the report is written, the mismatch marked in it).
"""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.markup import escape

from resnet_mc.pipeline import part_runner
from resnet_mc.pipeline import report as reporting
from resnet_mc.pipeline.commands.common import (
    EXIT_CHECK_FAILED,
    err,
    fail,
    load,
    out,
    results_folder,
    say,
)


def report(study_file: Path, *, results: Path, weights_from: str | None) -> None:
    """The body of ``mc report``; the options are those of :func:`resnet_mc.pipeline.cli.report`."""
    study = load(study_file)
    incomplete = part_runner.missing_parts_note(study, results_folder(results, study))
    if incomplete:  # a study run in parts (mc run --part K/N) whose parts have not all ended
        say(f"note: {incomplete}", error=True)
    try:
        with err.status("report", spinner="dots") as spinner:
            made = reporting.build_report(
                study, results, weights_from=weights_from,
                status=lambda line: spinner.update(f"{study.name}: {line}"))
    except reporting.ReportError as exc:
        fail(str(exc))
    # Table I needs about 85 columns; a pipe or a log gets them rather than 80.
    console = out if out.is_terminal else Console(width=max(out.width, 100))
    console.print(reporting.rich_table1(made))
    for line in made.comparison:
        say(f"- {line}")
    for note in made.notes:
        say(f"note: {note}", error=True)
    failed = [c for c in made.checks if not c.passed]
    for check in failed:
        err.print(f"[bold red]check failed:[/] {escape(check.what)}: stored {check.quantity} "
                  f"{check.stored!r}, re-simulated {check.resimulated!r}", highlight=False,
                  soft_wrap=True)
    say(f"report: {made.html} (index.md beside it; {len(made.files)} files in {made.folder})")
    if failed:
        raise typer.Exit(EXIT_CHECK_FAILED)
