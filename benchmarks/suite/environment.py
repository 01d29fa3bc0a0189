"""The process environment of a pass: one BLAS thread here, the caller's in subprocesses.

Everything is timed on one core, so the BLAS thread counts (the numpy reference, the DGEMM)
are set to 1 here, unless the caller set them, before numpy is imported: the package's
``__init__.py`` imports this module before any other. The subprocesses (``mc run``, the
compile probe) get :data:`CALLER_ENV`, the environment as it was before; a baseline's
``mc`` (``--baseline CHECKOUT``) runs with that checkout's package first on ``PYTHONPATH``
(:func:`package_of`, :func:`mc_invocation`).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

#: The environment as the caller set it, for the subprocesses.
CALLER_ENV: dict[str, str] = dict(os.environ)

#: The thread counts set to 1 for this process.
BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")

for _var in BLAS_THREAD_VARS:
    os.environ.setdefault(_var, "1")


def package_of(checkout: Path, folder: Path) -> Path:
    """A folder whose ``resnet_mc`` package is ``checkout``'s kernels/ and pipeline/: on
    ``PYTHONPATH`` it is imported before the installed (editable) one."""
    package = folder / "resnet_mc"
    package.mkdir(parents=True)
    (package / "__init__.py").write_text("")
    for part in ("kernels", "pipeline"):
        (package / part).symlink_to((checkout / part).resolve(), target_is_directory=True)
    return folder


def mc_invocation(package: Path | None = None) -> tuple[list[str], dict[str, str]]:
    """The command that runs ``mc``, and its environment: the installed script, or (with
    ``package``, a folder of :func:`package_of`) the baseline's ``mc``, run by this
    interpreter."""
    if package is None:
        script = Path(sys.executable).parent / "mc"
        return [str(script) if script.exists() else "mc"], CALLER_ENV
    path = os.pathsep.join(p for p in (str(package), CALLER_ENV.get("PYTHONPATH", "")) if p)
    return ([sys.executable, "-c", "from resnet_mc.pipeline.cli import app; app(prog_name='mc')"],
            {**CALLER_ENV, "PYTHONPATH": path})
