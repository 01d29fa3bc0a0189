"""Plant kernels (``regressor``, ``plant_drift``) vs the section "Simulations" of the paper."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from resnet_mc.kernels import plant_drift, regressor

from . import naive


@pytest.mark.parametrize("n", [1, 3, 10])
def test_regressor_matches_naive(n):
    x = np.random.default_rng(n).uniform(-3, 3, n)
    y = regressor(x)
    assert y.shape == (6 * n,) and y.dtype == np.float64
    np.testing.assert_allclose(y, naive.regressor(x), rtol=1e-14, atol=1e-300)


def test_regressor_blocks_explicit():
    x = np.array([0.0, 1.0, -2.0])
    y = regressor(x).reshape(6, 3)
    np.testing.assert_allclose(y[0], x, rtol=0)
    np.testing.assert_allclose(y[1], np.tanh(x), rtol=1e-15)
    np.testing.assert_allclose(y[2], np.sin(x), rtol=1e-15)
    np.testing.assert_allclose(y[3], 1 / np.cosh(x), rtol=1e-14)
    np.testing.assert_allclose(y[4], x * x, rtol=0)
    np.testing.assert_allclose(y[5], x * x * x, rtol=0)


def test_regressor_extreme_values():
    """Large |x|: sech underflows to 0 rather than producing nan/inf."""
    x = np.array([-800.0, -40.0, 40.0, 800.0])
    with np.errstate(over="ignore"):
        np.testing.assert_allclose(regressor(x), naive.regressor(x), rtol=1e-14, atol=1e-300)


@settings(max_examples=30, deadline=None)
@given(x=arrays(np.float64, st.integers(1, 12), elements=st.floats(-5, 5)),
       seed=st.integers(0, 2**31 - 1))
def test_plant_drift_matches_naive(x, seed):
    n = x.size
    A = np.random.default_rng(seed).uniform(0.0, 0.1, (n, 6 * n))
    f = plant_drift(A, x)
    assert f.shape == (n,) and f.dtype == np.float64
    ref = naive.plant_drift(A, x)
    np.testing.assert_allclose(f, ref, rtol=1e-13, atol=1e-13 * max(1.0, np.abs(ref).max()))
