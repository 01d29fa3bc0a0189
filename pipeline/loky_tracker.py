"""loky's resource tracker process, quiet about the resources of a tracker it replaced.

loky's worker pool has a helper process, the resource tracker, that unlinks the pool's
semaphores and memory-mapped folders when their last user is gone. If that process is
killed, loky starts a new one at its next use; the new tracker never saw the resources
registered with the old one, so each later "unregister" of such a resource ended in a
``KeyError: '/loky-…'`` traceback printed to the user's terminal, and each cleanup after a
killed process in a ``resource_tracker: …`` warning. Neither asks anything of the user
(the resources are unlinked by their owner, or at the tracker's exit), so :func:`main`
runs loky's tracker with both silenced; :func:`install` makes loky start this one.
:mod:`~resnet_mc.pipeline.backends` installs it for ``--backend loky``.
"""

from __future__ import annotations

import sys
import warnings
from types import TracebackType

from joblib.externals.loky.backend import resource_tracker

#: loky's own entry point of the tracker process, wrapped by :func:`main`.
_LOKY_MAIN = resource_tracker.main


def main(fd: int, verbose: int = 0) -> None:
    """Run loky's resource tracker on the pipe ``fd``, without the noise described above.

    loky launches the tracker as ``from <main's module> import main; main(fd, verbose)``,
    so this function must be called ``main``.
    """
    hook = sys.excepthook

    def quiet(kind: type[BaseException], value: BaseException,
              traceback: TracebackType | None) -> None:
        # The tracker reports a failed command through sys.excepthook and goes on; a
        # KeyError is a command about a resource registered with its predecessor.
        if not issubclass(kind, KeyError):
            hook(kind, value, traceback)

    sys.excepthook = quiet
    warnings.filterwarnings("ignore", message="resource_tracker: ", category=UserWarning)
    _LOKY_MAIN(fd, verbose)


def install() -> None:
    """Make loky start :func:`main` as its resource tracker from now on (in this process)."""
    resource_tracker.main = main
