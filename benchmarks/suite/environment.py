"""The process environment of a pass: one BLAS thread here, the caller's in subprocesses.

Everything is timed on one core, so the BLAS thread counts (the numpy reference, the DGEMM)
are set to 1 here, unless the caller set them, before numpy is imported: the package's
``__init__.py`` imports this module before any other. The subprocesses (``mc run``, the
compile probe) get :data:`CALLER_ENV`, the environment as it was before.
"""

from __future__ import annotations

import os

#: The environment as the caller set it, for the subprocesses.
CALLER_ENV: dict[str, str] = dict(os.environ)

#: The thread counts set to 1 for this process.
BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")

for _var in BLAS_THREAD_VARS:
    os.environ.setdefault(_var, "1")
