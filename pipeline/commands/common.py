"""What the ``mc`` commands share: the consoles, the exit statuses, the one-line refusals.

Errors a user can cause print one line (:func:`fail`) and exit with :data:`EXIT_USAGE`,
writing nothing; the study file and the ``--results`` folder are checked here the same way
for every command.
"""

from __future__ import annotations

from pathlib import Path
from typing import NoReturn

import typer
from rich.console import Console
from rich.markup import escape

from resnet_mc.pipeline.storage import ResultsDir
from resnet_mc.pipeline.study import Study, StudyError, load_study

EXIT_CHECK_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
EXIT_WORKER_LOST = 1
EXIT_WRITE_FAILED = 1

out = Console()
err = Console(stderr=True)


def error(message: str, status: int) -> NoReturn:
    """Print ``error: message`` on stderr, one line, and exit with ``status``."""
    err.print(f"[bold red]error:[/] {escape(message)}", highlight=False, soft_wrap=True)
    raise typer.Exit(status)


def fail(message: str) -> NoReturn:
    """Refuse: ``error: message`` and exit with :data:`EXIT_USAGE`."""
    error(message, EXIT_USAGE)


def say(message: str, *, error: bool = False) -> None:
    """Print one plain line (no markup) on stdout, or on stderr with ``error``."""
    (err if error else out).print(message, highlight=False, markup=False, soft_wrap=True)


def load(path: Path) -> Study:
    """The study of ``path``, or the one-line refusal of its first bad key."""
    try:
        return load_study(path)
    except StudyError as exc:
        fail(str(exc))


def results_folder(results: Path, study: Study) -> ResultsDir:
    """The study's folder under ``--results``; refused where a file stands in its path."""
    folder = ResultsDir.of(results, study.name)
    for path in (folder.root, *folder.root.parents):
        if path.exists():
            if not path.is_dir():
                where = "" if path == results else f" {path}"
                fail(f"--results {results}:{where} is a file; expected a folder (made if "
                     "missing)")
            break
    return folder


def check_architecture(name: str, study: Study, study_file: Path) -> None:
    """Refuse ``--arch name`` where the study has no such architecture."""
    names = [a.name for a in study.architectures]
    if name not in names:
        fail(f"--arch {name!r}: {study_file} has no such architecture; it has "
             f"{', '.join(names)}")
