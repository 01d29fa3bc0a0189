"""Where Numba keeps the kernels' compiled machine code (``cache=True``).

Numba writes it beside the kernels' source (``kernels/__pycache__``); where that
folder is not writable (a read-only or system-wide install) it falls back to the user's
cache folder (``$XDG_CACHE_HOME/numba``, by default ``~/.cache/numba``). ``NUMBA_CACHE_DIR``
overrides both, e.g. to give the workers of a cluster node one shared, writable cache.

Where neither folder is writable (say, a cluster worker with a read-only home), Numba has
nowhere to cache and refuses to import the kernels. :func:`ensure_writable_cache`, called
when :mod:`resnet_mc.kernels` is imported (before any kernel module is), then sets
``NUMBA_CACHE_DIR`` to a private folder in the temporary directory, so that the worker
processes of the machine compile the kernels once and share the result.
"""

from __future__ import annotations

import os
import stat
import sys
import tempfile
from pathlib import Path


def _writable(folder: Path) -> bool:
    """Whether ``folder`` exists or can be made, and a file can be written in it."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError:
        return False
    return True


def _private_temporary_folder() -> Path:
    """``<tmp>/resnet-mc-numba-<uid>``, made private; a fresh private folder if taken."""
    uid = os.getuid() if hasattr(os, "getuid") else None
    folder = Path(tempfile.gettempdir()) / f"resnet-mc-numba-{uid if uid is not None else 'user'}"
    try:
        folder.mkdir(mode=0o700, exist_ok=True)
        info = folder.stat()
        if (uid is None or info.st_uid == uid) and not info.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
            return folder
    except OSError:
        pass
    # Someone else's folder (its cached code would be loaded and run): use one of our own.
    return Path(tempfile.mkdtemp(prefix="resnet-mc-numba-"))


def ensure_writable_cache(kernels: Path) -> str | None:
    """Set ``NUMBA_CACHE_DIR`` where Numba would have no writable cache folder.

    Parameters
    ----------
    kernels : Path
        The installed ``resnet_mc.kernels`` package folder.

    Returns
    -------
    str or None
        The folder now set, or None where ``NUMBA_CACHE_DIR`` was set already or Numba has
        a writable folder of its own.
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return None
    user_cache = Path(os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"))
    if _writable(kernels / "__pycache__") or _writable(user_cache / "numba"):
        return None
    folder = str(_private_temporary_folder())
    os.environ["NUMBA_CACHE_DIR"] = folder
    numba = sys.modules.get("numba")
    if numba is not None:  # imported before us: its configuration was read already
        numba.config.CACHE_DIR = folder
    return folder
