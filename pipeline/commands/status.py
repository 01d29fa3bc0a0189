"""``mc status STUDY``: runs done / diverged / missing per grid point and architecture.

Reads the finished batch files only (through the storage checks, which refuse a damaged
folder) and says so when an ``mc run`` is writing the study meanwhile. A column ``plant
non-finite`` counts the runs stopped by a user's plant that returned NaN or ±inf, where
there are any.
"""

from __future__ import annotations

from pathlib import Path

from rich.table import Table

from resnet_mc.pipeline import progress, storage
from resnet_mc.pipeline.commands.common import fail, load, out, results_folder, say

_COUNTS = ("done", "diverged", "missing", "total")


def status(study_file: Path, *, results: Path) -> None:
    """The body of ``mc status``; the options are those of :func:`resnet_mc.pipeline.cli.status`."""
    study = load(study_file)
    folder = results_folder(results, study)
    writer = storage.running_writer(folder)
    try:
        storage.check_study(folder, study, batches=False)  # study_status reads them, checked
        counts = progress.study_status(study, folder)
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
    if writer is not None:
        say(f"{study.name} is still running: mc run ({writer}) is writing to "
            f"{folder.root}; these counts are of the batches finished so far")
