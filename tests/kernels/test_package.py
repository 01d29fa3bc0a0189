"""The package ``resnet_mc.kernels`` loads its public names lazily: each is its module's
object, and every way into a kernel module settles Numba's cache and vector width first."""

from __future__ import annotations

import importlib
import os
import subprocess
import sys

import llvmlite.binding as llvm
import pytest

import resnet_mc.kernels as kernels
from resnet_mc.kernels._numba_target import PREFER_256, wide_vector_features


def _fresh(code: str) -> str:
    """What ``code`` prints in a fresh interpreter without a user's Numba CPU settings."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("NUMBA_CPU_FEATURES", "NUMBA_CPU_NAME")}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_every_public_name_is_its_modules_object():
    for name in kernels.__all__:
        home = importlib.import_module(f"resnet_mc.kernels.{kernels._HOMES[name]}")
        assert getattr(kernels, name) is getattr(home, name)
    assert set(kernels._HOMES) == set(kernels.__all__)
    assert set(kernels.__all__) <= set(dir(kernels))
    with pytest.raises(AttributeError, match="has no attribute 'simulated'"):
        kernels.simulated  # noqa: B018


def test_simulate_is_the_function_after_its_module_was_imported():
    # The import system binds a loaded submodule to its name on the package.
    assert _fresh("import resnet_mc.kernels.simulate\n"
                  "from resnet_mc import kernels\n"
                  "from resnet_mc.kernels import simulate\n"
                  "print(type(simulate).__name__, kernels.simulate is simulate)") \
        == "function True"


def test_a_kernel_module_imported_first_gets_the_vector_width():
    """plant.py imports numba (through elementary.py) before anything else of the package."""
    features = _fresh("import resnet_mc.kernels.plant\n"
                      "from numba.core.registry import cpu_target\n"
                      "print(cpu_target.target_context.codegen()._tm_features)")
    expected = wide_vector_features(dict(llvm.get_host_cpu_features()))
    if expected is None:
        assert PREFER_256 not in features
    else:
        assert features == expected
