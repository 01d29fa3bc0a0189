"""``mc`` with one fault injected into its own process: the fault tests run this file.

``MC_FAULT="ACTION@STAGE#K"`` strikes the K-th batch file this process writes, at STAGE:

- ``write``: half of the file's bytes are in its temporary file;
- ``rename``: the file is complete, about to be renamed into place;
- ``renamed``: just renamed into place (the folder not yet flushed).

ACTION is ``kill-parent`` (SIGKILL to this process alone), ``kill-group`` (SIGKILL to its
process group: the workers and loky's helpers too), ``enospc`` (the ``OSError`` a full
disk raises) or ``interrupt`` (the ``KeyboardInterrupt`` of a Ctrl-C).
``MC_FAULT="erofs@start"`` makes every file or folder this process would create under
``MC_FAULT_ROOT`` fail as on a read-only file system, from the start.

The product is not changed: the patches live in this process only (workers write nothing).
"""

from __future__ import annotations

import builtins
import errno
import io
import os
import signal
import sys
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq


def strike(action: str, path: str) -> None:
    if action == "kill-parent":
        os.kill(os.getpid(), signal.SIGKILL)
    elif action == "kill-group":
        os.killpg(os.getpgrp(), signal.SIGKILL)
    elif action == "enospc":
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), path)
    elif action == "interrupt":  # what Ctrl-C raises in the main thread
        raise KeyboardInterrupt
    else:
        raise ValueError(f"MC_FAULT: unknown action {action!r}")


def at_batch(action: str, stage: str, k: int) -> None:
    """Strike at the K-th batch file's ``stage``."""
    count = {"write": 0, "rename": 0}
    write_table, replace = pq.write_table, os.replace

    def faulty_write_table(table: Any, where: Any, **kwargs: Any) -> None:
        count["write"] += 1
        if stage != "write" or count["write"] != k:
            return write_table(table, where, **kwargs)
        buffer = io.BytesIO()
        write_table(table, buffer, **kwargs)
        data = buffer.getvalue()
        where.write(data[: len(data) // 2])
        where.flush()
        strike(action, getattr(where, "name", "?"))

    def faulty_replace(src: Any, dst: Any, **kwargs: Any) -> None:
        if not str(dst).endswith(".parquet"):
            return replace(src, dst, **kwargs)
        count["rename"] += 1
        if stage == "rename" and count["rename"] == k:
            strike(action, str(dst))
        replace(src, dst, **kwargs)
        if stage == "renamed" and count["rename"] == k:
            strike(action, str(dst))

    pq.write_table = faulty_write_table
    os.replace = faulty_replace


def read_only(root: Path) -> None:
    """Creating a file or folder under ``root`` fails with EROFS (reading works)."""
    opened, mkdir = builtins.open, os.mkdir

    def under(path: Any) -> bool:
        return isinstance(path, (str, os.PathLike)) and \
            Path(os.path.abspath(path)).is_relative_to(root)

    def faulty_open(file: Any, mode: str = "r", *args: Any, **kwargs: Any) -> Any:
        if under(file) and any(c in mode for c in "wax+"):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(file))
        return opened(file, mode, *args, **kwargs)

    def faulty_mkdir(path: Any, *args: Any, **kwargs: Any) -> None:
        if under(path) and not os.path.exists(path):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(path))
        mkdir(path, *args, **kwargs)

    builtins.open = io.open = faulty_open
    os.mkdir = faulty_mkdir


def main() -> None:
    fault = os.environ.get("MC_FAULT", "")
    if fault == "erofs@start":
        read_only(Path(os.environ["MC_FAULT_ROOT"]).resolve())
    elif fault:
        action, _, where = fault.partition("@")
        stage, _, k = where.partition("#")
        at_batch(action, stage, int(k))
    from resnet_mc.pipeline.cli import app

    app(sys.argv[1:], prog_name="mc")


if __name__ == "__main__":
    main()
