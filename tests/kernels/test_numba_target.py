"""The vector-width setting of ``resnet_mc.kernels._numba_target``: what it sets, and when not."""

from __future__ import annotations

import os
import subprocess
import sys

import llvmlite.binding as llvm
import pytest

from resnet_mc.kernels._numba_target import PREFER_256, prefer_wide_vectors, wide_vector_features


def test_features_without_avx512_are_left_alone():
    assert wide_vector_features({"avx2": True, "fma": True, "avx512f": False}) is None
    assert wide_vector_features({"neon": True}) is None


def test_features_with_avx512_drop_the_256_bit_preference():
    got = wide_vector_features({"avx512f": True, "avx2": True, "amx-tile": False,
                                PREFER_256: True})
    flags = got.split(",")
    assert flags[-1] == f"-{PREFER_256}"
    assert f"+{PREFER_256}" not in flags
    assert {"+avx512f", "+avx2", "-amx-tile"} <= set(flags)
    assert len(flags) == 4


def test_the_host_string_keeps_every_host_feature():
    """Every feature of this host (given AVX-512F where it has none) is kept as it is."""
    host = {**dict(llvm.get_host_cpu_features()), "avx512f": True}
    flags = set(wide_vector_features(host).split(","))
    assert len(flags) == len(host) + (PREFER_256 not in host)
    for name, on in host.items():
        if name != PREFER_256:
            assert f"{'+' if on else '-'}{name}" in flags
    assert f"-{PREFER_256}" in flags


#: Simulates a few ResNet runs (both adaptation laws) with the batched and the per-run
#: kernels in a fresh process under the NUMBA_CPU_FEATURES it is given, and prints the
#: codegen's features and a digest of every metric's bytes.
_BITS = """
import hashlib, sys
import numpy as np
from resnet_mc.kernels import network_layout, simulate
from numba.core.registry import cpu_target
digest = hashlib.sha256()
rng = np.random.default_rng(5)
A, x0, omega = rng.uniform(0, 0.1, (3, 18)), rng.uniform(0, 2, 3), rng.uniform(0, 20, 3)
layout = network_layout("resnet", 3, blocks=2, hidden_layers=1, width=3)
theta0 = rng.uniform(-0.5, 0.5, (9, layout.n_weights))
for adaptation in ("gradient", "e-mod"):  # both reverse passes of the batched kernel
    for method in ("batched", "per-run"):
        m = simulate(layout, A, x0, omega, theta0, dt=1e-3, n_steps=400, sigma_e=2.0,
                     sigma_s=2.0, gamma=5.0, method=method, adaptation=adaptation,
                     sigma_theta=0.5)
        for value in m:
            digest.update(np.ascontiguousarray(value).tobytes())
print(cpu_target.target_context.codegen()._tm_features)
print(digest.hexdigest())
"""


def _bits(features: str | None) -> tuple[str, str]:
    env = {k: v for k, v in os.environ.items()
           if k not in ("NUMBA_CPU_FEATURES", "NUMBA_CPU_NAME")}
    if features is not None:
        env["NUMBA_CPU_FEATURES"] = features
    done = subprocess.run([sys.executable, "-c", _BITS], env=env, capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    codegen, digest = done.stdout.split()
    return codegen, digest


def test_vector_width_never_changes_a_result():
    """The docs claim: the same results with or without 512-bit vectors. The kernels built
    for this host as resnet-mc sets it (512-bit where there is AVX-512), with the host's own
    256-bit preference, and with no AVX at all (128-bit SSE) give the same bits."""
    host = dict(llvm.get_host_cpu_features())
    own = ",".join(f"{'+' if on else '-'}{name}" for name, on in sorted(host.items()))
    no_avx = ",".join(f"-{name}" if name.startswith(("avx", "fma", "f16c", "amx")) or
                      name in ("vaes", "vpclmulqdq", "gfni", "evex512")
                      else f"{'+' if on else '-'}{name}" for name, on in sorted(host.items()))
    builds = {name: _bits(features) for name, features in
              (("package default", None), ("host's own", own), ("no AVX", no_avx))}
    assert "-avx2" in builds["no AVX"][0]  # that build really had no 256/512-bit vectors
    digests = {digest for _, digest in builds.values()}
    assert len(digests) == 1, builds


@pytest.mark.parametrize("variable", ["NUMBA_CPU_FEATURES", "NUMBA_CPU_NAME"])
def test_a_users_own_setting_wins(monkeypatch, variable):
    monkeypatch.setenv(variable, "generic" if variable == "NUMBA_CPU_NAME" else "+sse2")
    before = dict(os.environ)
    assert prefer_wide_vectors() is None
    assert dict(os.environ) == before


def test_importing_the_package_sets_numbas_codegen():
    """In a fresh process, ``import resnet_mc.kernels`` reaches Numba's codegen (or, without
    AVX-512, leaves it on the host's own features)."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("NUMBA_CPU_FEATURES", "NUMBA_CPU_NAME")}
    code = ("import resnet_mc.kernels\n"
            "from numba.core.registry import cpu_target\n"
            "print(cpu_target.target_context.codegen()._tm_features)\n")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True).stdout.strip()
    expected = wide_vector_features(dict(llvm.get_host_cpu_features()))
    if expected is None:
        assert PREFER_256 not in out
    else:
        assert out == expected
