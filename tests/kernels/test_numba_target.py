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
    host = dict(llvm.get_host_cpu_features())
    got = wide_vector_features(host)
    if not host.get("avx512f"):
        assert got is None
        return
    flags = set(got.split(","))
    for name, on in host.items():
        if name != PREFER_256:
            assert f"{'+' if on else '-'}{name}" in flags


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
