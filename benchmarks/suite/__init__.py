"""The sections of ``make bench``, one module each, run by ``benchmarks/bench.py``.

Importing any of them runs this file first, and this file imports ``environment`` before
anything else, so the BLAS thread counts are set (and the caller's environment kept for the
subprocesses) before numpy or numba can load: keep that import the first statement here.
"""

from . import environment  # noqa: F401  (first: before any module that imports numpy)
