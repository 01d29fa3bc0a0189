"""The one place where the kernels' compile-time choices live.

Every kernel in :mod:`resnet_mc.kernels` is compiled through :func:`jit` (small innermost
helpers through :func:`jit_inline`), so a flag is changed here and nowhere else.

- ``cache=True``: compiled machine code is written next to the source (or to
  ``NUMBA_CACHE_DIR``) so a new process, e.g. a joblib worker, loads it instead of compiling.
- ``fastmath=False``: results are compared by argmin over 10,000 runs and against an
  independent numpy transcription; no reassociation or FMA contraction may change them.
- ``error_model="numpy"``: a division by zero gives inf/nan like numpy instead of raising;
  divergence is a normal outcome that the closed loop detects and records.
- ``nogil=True``: kernels can run in threads (dask/ray thread workers) without the GIL.

Sizes as compile-time constants: a :func:`jit` helper that a kernel calls with a constant
argument (a literal, or a closure constant of a kernel factory) is compiled for that value,
Numba typing the argument as a literal; its loops over such sizes get constant trip counts
and LLVM unrolls and vectorizes them. Each distinct set of constants is compiled once per
process and cached. (tests/kernels/test_jit.py checks that Numba still does this.)
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import numba

F = TypeVar("F", bound=Callable[..., Any])

JIT_OPTIONS: dict[str, Any] = {
    "cache": True,
    "fastmath": False,
    "nogil": True,
    "error_model": "numpy",
    "boundscheck": False,
}


def jit(func: F) -> F:
    """Compile ``func`` with the project's :data:`JIT_OPTIONS` (``numba.njit``)."""
    return numba.njit(**JIT_OPTIONS)(func)


def jit_per_process(func: F) -> F:
    """Like :func:`jit`, but never written to Numba's cache: for the small adapters around a
    user's function (:mod:`~resnet_mc.kernels.user_plant`), which close over it and are
    built anew in every process. Compiled once per process that calls it."""
    return numba.njit(**{**JIT_OPTIONS, "cache": False})(func)


def callback(signature: Any) -> Callable[[F], Any]:
    """Compile a C callback of ``signature`` (``numba.cfunc``) with :data:`JIT_OPTIONS`,
    never cached (as :func:`jit_per_process`): a user's plant as the kernels take it, a
    first-class function argument whose type is ``signature`` in every process."""
    return numba.cfunc(signature, **{**JIT_OPTIONS, "cache": False})


def jit_inline(func: F) -> F:
    """Like :func:`jit`, and inlined into its callers at Numba IR level.

    For small innermost helpers that LLVM should see inside their caller's loops (e.g. a
    chunk of a matrix–vector product unrolled next to the next chunk). Numba deep-copies
    the helper's IR into every call site, nested inlined helpers included, so compile time
    grows with their product: a helper that holds other inlined helpers and is called from
    several places is a plain :func:`jit` function instead (see the module docstring).
    """
    return numba.njit(inline="always", **JIT_OPTIONS)(func)
