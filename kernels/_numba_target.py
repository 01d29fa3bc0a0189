"""Which vector width Numba's LLVM may use for the kernels: 512 bits where the CPU has it.

LLVM tunes most Intel CPUs with AVX-512 to prefer 256-bit vectors (``prefer-256-bit``), a
guard against the frequency drop of early AVX-512 parts. The batched kernel streams the
weights of 32 runs from L2 and is bound by loads and vector arithmetic; with 512-bit
vectors (and its lane arrays on 64-byte boundaries) it runs about 17 % faster on the
Sapphire Rapids-class machines this project is measured on (``make bench``). Vector width
never changes results here: ``fastmath`` is off, so LLVM vectorizes only where the
floating-point operations stay exactly the same (tested: per-run and batched kernels
agree bit for bit).

:func:`prefer_wide_vectors`, called when :mod:`resnet_mc.kernels` is imported (before any kernel
is compiled), sets ``NUMBA_CPU_FEATURES`` to the host's features without the 256-bit
preference, where the host has AVX-512F. It changes nothing where the user has set
``NUMBA_CPU_NAME`` or ``NUMBA_CPU_FEATURES`` (that is also how to opt out: e.g.
``NUMBA_CPU_FEATURES`` = the host's own features), and nothing for Numba code compiled in
the process before :mod:`resnet_mc.kernels` was imported. Worker processes inherit the setting,
so every process of a run compiles, and caches, the same machine code.
"""

from __future__ import annotations

import os

#: The LLVM tuning flag removed.
PREFER_256 = "prefer-256-bit"


def wide_vector_features(host_features: dict[str, bool]) -> str | None:
    """The LLVM feature string for ``host_features`` without the 256-bit preference.

    ``None`` where the host has no AVX-512F (nothing to change).
    """
    if not host_features.get("avx512f", False):
        return None
    flags = [f"{'+' if on else '-'}{name}" for name, on in sorted(host_features.items())
             if name != PREFER_256]
    return ",".join([*flags, f"-{PREFER_256}"])


def prefer_wide_vectors() -> str | None:
    """Set ``NUMBA_CPU_FEATURES`` as described in the module docstring.

    Returns
    -------
    str or None
        The feature string set, or ``None`` when nothing was changed.
    """
    if os.environ.get("NUMBA_CPU_FEATURES") or os.environ.get("NUMBA_CPU_NAME"):
        return None
    import llvmlite.binding as llvm

    features = wide_vector_features(dict(llvm.get_host_cpu_features()))
    if features is not None:
        os.environ["NUMBA_CPU_FEATURES"] = features
    return features
