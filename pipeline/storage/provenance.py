"""Provenance of stored rows: which resnet-mc wrote them, and when.

:func:`package_version` goes into every row's ``version`` column and every manifest;
:func:`now_utc` is the ``created_at`` of a batch and the stamp of a manifest.
"""

from __future__ import annotations

import subprocess
from datetime import UTC, datetime
from functools import cache
from pathlib import Path

import resnet_mc.pipeline


@cache
def package_version() -> str:
    """The package version, plus ``+g<commit>`` (and ``.dirty``) when run from its checkout."""
    version = resnet_mc.pipeline.__version__
    # The pipeline package's own folder, not this module's: in a checkout it is <top>/pipeline.
    source = Path(resnet_mc.pipeline.__file__).resolve().parent

    def git(*args: str) -> str:
        return subprocess.run(["git", "-C", str(source), *args], capture_output=True,
                              text=True, timeout=5, check=True).stdout.strip()

    try:
        if Path(git("rev-parse", "--show-toplevel")) / "pipeline" != source:
            return version
        commit = git("rev-parse", "--short=12", "HEAD")
        dirty = bool(git("status", "--porcelain", "--untracked-files=no"))
    except (OSError, subprocess.SubprocessError):
        return version
    return f"{version}+g{commit}" + (".dirty" if dirty else "")


def now_utc() -> datetime:
    """The current time, UTC, to the microsecond (the ``created_at`` of a batch)."""
    return datetime.now(UTC)
