"""resnet-mc: Monte Carlo reproduction of Lyapunov-based ResNet adaptive control."""

from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from resnet_mc._numba_cache import ensure_writable_cache
from resnet_mc._numba_target import prefer_wide_vectors

try:
    __version__ = version("resnet-mc")
except PackageNotFoundError:  # running from a source tree without install
    __version__ = "0.0.0+unknown"

# Before any kernel is imported: Numba needs a writable cache folder (read-only installs).
ensure_writable_cache(Path(__file__).parent)
# Before any kernel is compiled: 512-bit vectors where the CPU has AVX-512.
prefer_wide_vectors()

