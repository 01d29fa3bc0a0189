"""What the kernels rely on from kernels/_jit.py and Numba's typing of helper calls."""

from __future__ import annotations

import numpy as np
from numba import types
from numba.extending import overload

from resnet_mc.kernels._jit import jit, jit_inline


def is_constant(x):
    """Probe: True where ``x`` is a compile-time constant of the code that calls it."""
    return False


@overload(is_constant, prefer_literal=True)
def _is_constant(x):
    constant = isinstance(x, types.Literal)
    return lambda x: constant


@jit
def helper_sees(count):
    return is_constant(count), count * 2


@jit_inline
def inlined_sees(count):
    return is_constant(count), count * 2


SIZE = 4


def make_kernel(size: int):
    @jit
    def kernel(n):
        return helper_sees(3), helper_sees(size), helper_sees(n), inlined_sees(7)
    return kernel


@jit
def fill(out, value, count):
    for i in range(count):
        out[i] = value


@jit
def fill_twice(out, value, n):
    fill(out, value, 3)  # a constant count
    fill(out[3:], value + 1.0, n)  # a count known only at run time


@jit
def reciprocal_of_zero():
    return 1.0 / 0.0


def test_a_helper_called_with_constants_is_compiled_for_them():
    # the batched kernel's helpers get their sizes this way (literal or factory closure)
    literal, closure, runtime, inlined = make_kernel(SIZE)(5)
    assert literal == (True, 6)
    assert closure == (True, 8)
    assert runtime == (False, 10)  # compiled for any int64
    assert inlined == (True, 14)


def test_constant_and_runtime_calls_give_the_same_results():
    out = np.zeros(6)
    fill_twice(out, 1.0, 2)
    np.testing.assert_array_equal(out, [1.0, 1.0, 1.0, 2.0, 2.0, 0.0])


def test_kernels_use_numpys_error_model():
    # divergence is a normal outcome: 1/0 is inf, not a ZeroDivisionError
    assert reciprocal_of_zero() == np.inf
