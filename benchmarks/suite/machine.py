"""The machine the numbers come from: its CPU, the f64 peak, DGEMM and L2 rates, the commit.

:func:`peak_assumption` derives the peak of one core from the CPU flags and clock (the rule
is documented in ``benchmarks/bench.py``, "Peak assumption"); :func:`measure_dgemm` measures
the rate a one-thread numpy DGEMM reaches beside it and :func:`measure_l2_bandwidth` the rate
one core streams a cache-resident buffer (the ceiling of the batched kernel's θ̂ traffic);
:func:`machine_info` is the header of the report (date, commit, CPU, load average, versions).
"""

from __future__ import annotations

import datetime
import os
import platform
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numba
import numpy as np

from .config import ROOT, median


@dataclass(frozen=True)
class Peak:
    """The f64 peak of one core assumed for "% of peak", and how it was arrived at."""

    cpu_model: str
    gflops: float | None
    description: str


def cpu_info() -> tuple[str, set[str], float | None]:
    """Model name, flags and clock (MHz) of the first processor in /proc/cpuinfo."""
    model, flags, mhz = platform.processor() or platform.machine(), set(), None
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return model, flags, mhz
    for line in text.splitlines():
        key, _, value = line.partition(":")
        key, value = key.strip(), value.strip()
        if key == "model name":
            model = value
        elif key == "flags":
            flags = set(value.split())
        elif key == "cpu MHz" and mhz is None:
            mhz = float(value)
        if key == "" and flags:  # end of the first processor's block
            break
    return model, flags, mhz


def peak_assumption(fma_units: int = 2, ghz: float | None = None,
                    peak_gflops: float | None = None) -> Peak:
    """f64 peak per core from the CPU flags and clock (see ``benchmarks/bench.py``)."""
    model, flags, mhz = cpu_info()
    if peak_gflops is not None:
        return Peak(model, peak_gflops, f"{peak_gflops:.1f} GFLOP/s per core (--peak-gflops)")
    if "avx512f" in flags:
        lanes, isa = 8, "AVX-512"
    elif "avx2" in flags or "avx" in flags:
        lanes, isa = 4, "AVX2" if "avx2" in flags else "AVX"
    else:
        lanes, isa = 2, "SSE2"
    fma = "fma" in flags
    units = fma_units if fma else 1
    clock_source = "--ghz" if ghz is not None else "cpu MHz in /proc/cpuinfo"
    if ghz is None and mhz is not None:
        ghz = mhz / 1000.0
    if ghz is None:
        return Peak(model, None, "unknown clock (pass --ghz or --peak-gflops)")
    gflops = units * lanes * 2 * ghz
    how = (f"{units} FMA unit{'s' if units > 1 else ''} × {lanes} f64 lanes ({isa}) × "
           f"2 flop/FMA × {ghz:.2f} GHz" if fma else
           f"{lanes} f64 lanes ({isa}) × (1 add + 1 mul) × {ghz:.2f} GHz")
    return Peak(model, gflops, f"{how} = {gflops:.1f} GFLOP/s per core (clock: {clock_source})")


def measure_dgemm(size: int, repeats: int) -> float:
    """GFLOP/s of a one-thread numpy DGEMM of size × size matrices (median of repeats)."""
    rng = np.random.default_rng(0)
    a, b = rng.standard_normal((size, size)), rng.standard_normal((size, size))
    a @ b
    times = []
    for _ in range(max(repeats, 3)):
        start = time.perf_counter()
        a @ b
        times.append(time.perf_counter() - start)
    return 2.0 * size**3 / median(times) / 1e9


@numba.njit(cache=True)
def _stream(buffer: np.ndarray, passes: int) -> float:
    """Read and write every element of ``buffer`` ``passes`` times (an update pass's traffic)."""
    for _ in range(passes):
        for i in range(buffer.size):
            buffer[i] = buffer[i] * 0.5 + 1.0  # a fixed point at 2: stays finite, no denormals
    return buffer[0]


@dataclass(frozen=True)
class Bandwidth:
    """The streaming rate of one core over a buffer that stays in its cache."""

    buffer_bytes: int
    gbytes_per_s: float  # read + write bytes per second


def measure_l2_bandwidth(buffer_bytes: int, passes: int, repeats: int) -> Bandwidth:
    """GB/s (read + write) of ``passes`` read-modify-write sweeps over ``buffer_bytes`` bytes.

    The buffer is sized like the batched kernel's θ̂ (L lanes × P weights × 8 B, 512 KB for
    the ResNet at L = 32): it fits the core's L2 but not its L1, so the rate is L2's. Median
    of ``repeats`` (at least 3), after a call that compiles and warms the buffer.
    """
    buffer = np.ones(buffer_bytes // 8)
    _stream(buffer, 1)
    times = []
    for _ in range(max(repeats, 3)):
        start = time.perf_counter()
        _stream(buffer, passes)
        times.append(time.perf_counter() - start)
    return Bandwidth(buffer.nbytes, 2.0 * buffer.nbytes * passes / median(times) / 1e9)


def git_revision(checkout: Path = ROOT) -> str:
    """The short commit of the code measured (``checkout``: this one, or a baseline), marked
    if the working tree differs from it."""
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=checkout, text=True,
                             capture_output=True, check=True).stdout.strip()
        # the bench's own output (benchmarks/results) does not make the code dirty
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--",
                                ".", ":(exclude)benchmarks/results"],
                               cwd=checkout, text=True, capture_output=True).stdout.strip()
        return rev + (" (+ uncommitted changes)" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def load_average() -> str:
    """The 1, 5 and 15 minute load averages ("n/a" where the system has none)."""
    try:
        return " ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "n/a"


def machine_info() -> dict[str, Any]:
    """The report's header at the start of a pass (``load_after`` is added at its end)."""
    return {"date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
            "git": git_revision(), "cpu": cpu_info()[0], "cores": os.cpu_count(),
            "load_before": load_average(), "python": platform.python_version(),
            "numpy": np.__version__, "numba": numba.__version__}
