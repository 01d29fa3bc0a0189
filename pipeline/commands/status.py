"""``mc status STUDY``: runs done / diverged / missing per grid point and architecture.

Reads the finished batch files only (through the storage checks, which refuse a damaged
folder) and says so when an ``mc run`` is writing the study meanwhile. A column ``plant
non-finite`` counts the runs stopped by a user's plant that returned NaN or ±inf, where
there are any. Where parts ran (``mc run --part K/N``), a second table gives each part's
stored and missing runs and its lock: running (pid, host, start), killed, or free.
"""

from __future__ import annotations

from pathlib import Path

from rich.table import Table

from resnet_mc.pipeline import part_runner, progress, storage
from resnet_mc.pipeline.commands.common import fail, load, out, results_folder, say
from resnet_mc.pipeline.study import Study

_COUNTS = ("done", "diverged", "missing", "total")


def status(study_file: Path, *, results: Path) -> None:
    """The body of ``mc status``; the options are those of :func:`resnet_mc.pipeline.cli.status`."""
    study = load(study_file)
    folder = results_folder(results, study)
    writer = storage.running_writer(folder)
    states = storage.part_states(folder)
    try:
        storage.check_study(folder, study, batches=False)  # study_status reads them, checked
        counts = progress.study_status(study, folder)
        splits = {n: part_runner.stored_progress(study, folder, n)
                  for n in sorted({state.part.n for state in states})}
    except storage.StorageError as exc:
        fail(str(exc))
    nonfinite = any(row.plant_nonfinite for row in counts)
    table = Table(title=f"{study.name} ({study.hash}) in {folder.root}")
    for column in (*study.grid_columns, "architecture", *_COUNTS[:2],
                   *(["plant non-finite"] if nonfinite else []), *_COUNTS[2:]):
        table.add_column(column, justify="left" if column in (*study.grid_columns,
                                                               "architecture") else "right")
    for row in counts:
        values = [f"{v:g}" if isinstance(v, float) else str(v) for _, v in row.grid_point]
        table.add_row(*values, row.architecture, str(row.done), str(row.diverged),
                      *([str(row.plant_nonfinite)] if nonfinite else []),
                      str(row.missing), str(row.total))
    out.print(table)
    for n, parts in splits.items():
        _print_parts(study, n, parts, {state.part: state for state in states})
    if writer is not None:
        say(f"{study.name} is still running: mc run ({writer}) is writing to "
            f"{folder.root}; these counts are of the batches finished so far")
    running = [state for state in states if state.running]
    if running:
        listed = ", ".join(str(state.part) for state in running)
        say(f"{study.name} is still running: parts {listed} are writing to {folder.root}; "
            "these counts are of the batches finished so far")


def _print_parts(study: Study, n: int, parts: list[part_runner.PartProgress],
                 states: dict[storage.Part, storage.PartState]) -> None:
    """Each part of the split into ``n``: stored, missing, total, its lock."""
    table = Table(title=f"{study.name} in {n} parts (mc run --part K/{n})")
    for column in ("part", "stored", "missing", "total", "lock"):
        table.add_column(column, justify="left" if column in ("part", "lock") else "right")
    for part in parts:
        state = states.get(part.part)
        if state is None:
            lock = "never started"
        elif state.running:
            lock = f"running: {state.holder or 'starting'}"
        elif state.killed:
            lock = f"free: killed ({state.holder})"
        else:
            lock = "free"
        table.add_row(str(part.part), str(part.stored), str(part.missing), str(part.total),
                      lock)
    out.print(table)
