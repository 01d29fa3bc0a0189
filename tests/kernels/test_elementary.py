"""The vectorizable tanh / sin / sech / exp of ``kernels.elementary`` against numpy (libm).

The kernels use these instead of libm so that LLVM can vectorize across runs; they must
stay within a few units in the last place (ulp) of libm over every argument a live run can
produce, and behave at the edges (±0, ±inf, huge arguments).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit

from resnet_mc.kernels import elementary

MAX_ULP = 4.0


@njit
def _apply(func, x, out):
    for i in range(x.shape[0]):
        out[i] = func(x[i])


def _evaluate(func, x):
    x = np.ascontiguousarray(x, dtype=np.float64)
    out = np.empty_like(x)
    _apply(func, x, out)
    return out


def _ulps(got, want):
    return np.abs(got - want) / np.spacing(np.maximum(np.abs(want), np.finfo(float).tiny))


def _log_uniform(rng, lo_exp, hi_exp, size):
    return rng.choice([-1.0, 1.0], size) * 10.0 ** rng.uniform(lo_exp, hi_exp, size)


CASES = {
    "tanh": (elementary.tanh, np.tanh, lambda rng: _log_uniform(rng, -300, 3, 100_000)),
    "sech": (elementary.sech, lambda x: 1.0 / np.cosh(x),
             lambda rng: rng.uniform(-700.0, 700.0, 100_000)),
    "sin": (elementary.sin, np.sin,
            lambda rng: np.concatenate([rng.uniform(-10, 10, 50_000),
                                        rng.uniform(-1e6, 1e6, 50_000)])),
    "expm1_negative": (elementary.expm1_negative, np.expm1,
                       lambda rng: -np.abs(_log_uniform(rng, -300, 2.8, 100_000))),
    "exp_negative": (elementary.exp_negative, np.exp,
                     lambda rng: rng.uniform(-700.0, 0.0, 100_000)),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_within_a_few_ulp_of_libm(name):
    func, reference, draw = CASES[name]
    x = draw(np.random.default_rng(12345))
    ulps = _ulps(_evaluate(func, x), reference(x))
    assert ulps.max() <= MAX_ULP, f"{name}: {ulps.max():.1f} ulp at x = {x[np.argmax(ulps)]!r}"


@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=-50.0, max_value=50.0, allow_nan=False))
def test_tanh_property(x):
    got = _evaluate(elementary.tanh, np.array([x]))[0]
    assert _ulps(np.array([got]), np.array([np.tanh(x)]))[0] <= MAX_ULP
    assert -1.0 <= got <= 1.0


def test_edges():
    tanh = _evaluate(elementary.tanh, np.array([0.0, -0.0, 20.0, -20.0, 1e300, np.inf, -np.inf]))
    np.testing.assert_array_equal(tanh, [0.0, -0.0, 1.0, -1.0, 1.0, 1.0, -1.0])
    assert np.signbit(tanh[1]) and not np.signbit(tanh[0])
    sech = _evaluate(elementary.sech, np.array([0.0, 800.0, -800.0, np.inf]))  # e^-800: 0
    np.testing.assert_array_equal(sech, [1.0, 0.0, 0.0, 0.0])
    sin = _evaluate(elementary.sin, np.array([0.0, -0.0, 1e-300]))
    np.testing.assert_array_equal(sin, [0.0, -0.0, 1e-300])
    assert _evaluate(elementary.exp_negative, np.array([0.0]))[0] == 1.0
    assert _evaluate(elementary.expm1_negative, np.array([0.0]))[0] == 0.0
