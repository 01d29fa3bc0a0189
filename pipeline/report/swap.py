"""A report folder written aside and swapped in whole: :func:`swapped_in` hands out a new
sibling folder (``report.tmp-<random>``) to write into and, once the report is complete,
puts it in the place of ``report/``, so that the folder never mixes two reports, and a
report that fails midway leaves the previous one as it was and no temporary folder behind.
"""

from __future__ import annotations

import secrets
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def swapped_in(folder: Path) -> Iterator[Path]:
    """Yield an empty folder beside ``folder``; on a normal exit it replaces ``folder``.

    On an exception (or an interrupt) inside the block, the new folder is removed and
    ``folder`` is left untouched. The replacement is two renames in the same parent
    (the old folder aside, the new one in), then the old one is removed.
    """
    folder.parent.mkdir(parents=True, exist_ok=True)
    staging = _sibling(folder, "tmp")
    staging.mkdir()
    try:
        yield staging
        _replace(folder, staging)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


def _replace(folder: Path, new: Path) -> None:
    if not folder.exists():
        new.rename(folder)
        return
    old = _sibling(folder, "old")
    folder.rename(old)
    try:
        new.rename(folder)
    except BaseException:
        old.rename(folder)
        raise
    # The new report is in place: a leftover old one would be clutter, not a wrong report.
    shutil.rmtree(old, ignore_errors=True)


def _sibling(folder: Path, kind: str) -> Path:
    return folder.with_name(f"{folder.name}.{kind}-{secrets.token_hex(4)}")
