"""The vectorizable tanh / sin / sech / exp / sigmoid / softplus of ``kernels.elementary``
against the exact values.

The kernels use these instead of libm so that LLVM can vectorize across runs. Each must stay
within its :data:`~resnet_mc.kernels.elementary.ULP_BOUNDS` entry (the number the docs
quote) over the whole double range of its domain — subnormals, ±0, huge arguments — and
behave at the edges: NaN in, NaN out; ±inf; the sign of zero; sin is NaN past 2²¹. The exact
value is libm's in numpy's 64-bit-mantissa long double (glibc's tanhl, sinl, ...), 11 bits
more than a double, so an error is measured to about 1/1000 ulp.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit

from resnet_mc.kernels import elementary
from resnet_mc.kernels.elementary import SIN_MAX_ARG, ULP_BOUNDS

LD = np.longdouble
DOCS = Path(__file__).resolve().parents[2] / "docs" / "numerics.md"
#: The activations' functions (sigmoid, softplus and their log1p) are documented with them.
SCENARIO_DOCS = DOCS.with_name("scenarios.md")
ACTIVATION_FUNCTIONS = ("sigmoid", "log1p_unit", "softplus")
BIGGEST = np.finfo(float).max
SMALLEST = 5e-324  # the smallest subnormal, 2⁻¹⁰⁷⁴
TINY = np.finfo(float).tiny  # the smallest normal, 2⁻¹⁰²²

needs_extended = pytest.mark.skipif(
    np.finfo(LD).nmant < 63,
    reason="the exact reference needs numpy.longdouble with a 64-bit mantissa (x86-64)",
)

EXACT = {
    "tanh": np.tanh,
    "sech": lambda x: 1.0 / np.cosh(x),
    "sin": np.sin,
    "expm1_negative": np.expm1,
    "exp_negative": np.exp,
    "sigmoid": lambda x: 1.0 / (1.0 + np.exp(-x)),
    "log1p_unit": np.log1p,
    "softplus": lambda x: np.logaddexp(LD(0), x),
}


@njit
def _apply(func, x, out):
    for i in range(x.shape[0]):
        out[i] = func(x[i])


def _evaluate(name, x):
    x = np.ascontiguousarray(x, dtype=np.float64)
    out = np.empty_like(x)
    _apply(getattr(elementary, name), x, out)
    return out


def _ulp_errors(name, x):
    """|got − exact| in ulp of the exact value (2⁻¹⁰⁷⁴ for a subnormal one; 0 where both are
    the same infinity, as softplus(inf))."""
    with np.errstate(over="ignore"):  # cosh (exp) overflows to inf where sech (sigmoid) is 0
        exact = EXACT[name](np.asarray(x, dtype=LD))
    got = _evaluate(name, x).astype(LD)
    finite = np.isfinite(exact)
    with np.errstate(over="ignore"):  # the spacing of the largest double is inf
        ulp = np.spacing(np.maximum(np.abs(np.where(finite, exact, 1.0).astype(np.float64)),
                                    TINY))
    errors = np.abs(got - np.where(finite, exact, 0.0)) / ulp.astype(LD)
    return np.where(finite, errors, np.where(got == exact, 0.0, np.inf)).astype(np.float64)


def _bit_patterns(rng, size, largest):
    """Doubles of either sign whose bit patterns are uniform up to ``largest``'s.

    Every binade, the subnormal one included, gets the same share of the draws.
    """
    top = np.float64(largest).view(np.int64)
    magnitude = rng.integers(0, top, size, endpoint=True).view(np.float64)
    return magnitude * rng.choice([-1.0, 1.0], size)


def _tanh_arguments(rng):
    return np.concatenate([_bit_patterns(rng, 300_000, BIGGEST), rng.uniform(-20, 20, 700_000)])


def _sech_arguments(rng):
    return np.concatenate([_bit_patterns(rng, 300_000, BIGGEST), rng.uniform(-10, 10, 500_000),
                           rng.uniform(-750, 750, 200_000)])


def _sin_arguments(rng):
    return np.concatenate([_bit_patterns(rng, 300_000, SIN_MAX_ARG),
                           rng.uniform(-np.pi, np.pi, 100_000), rng.uniform(-1e4, 1e4, 300_000),
                           rng.uniform(-SIN_MAX_ARG, SIN_MAX_ARG, 300_000)])


def _expm1_arguments(rng):
    return -np.abs(np.concatenate([_bit_patterns(rng, 300_000, BIGGEST),
                                   rng.uniform(-5, 0, 700_000)]))


def _exp_arguments(rng):
    return -np.abs(np.concatenate([_bit_patterns(rng, 300_000, BIGGEST),
                                   rng.uniform(-750, 0, 700_000)]))


def _sigmoid_arguments(rng):
    return np.concatenate([_bit_patterns(rng, 300_000, BIGGEST), rng.uniform(-40, 40, 500_000),
                           rng.uniform(-750, 750, 200_000)])


def _log1p_arguments(rng):
    return np.abs(np.concatenate([_bit_patterns(rng, 300_000, 1.0), rng.uniform(0, 1, 700_000)]))


ARGUMENTS = {
    "sigmoid": _sigmoid_arguments,
    "softplus": _sigmoid_arguments,
    "log1p_unit": _log1p_arguments,
    "tanh": _tanh_arguments,
    "sech": _sech_arguments,
    "sin": _sin_arguments,
    "expm1_negative": _expm1_arguments,
    "exp_negative": _exp_arguments,
}


@needs_extended
@pytest.mark.parametrize("name", sorted(ULP_BOUNDS))
def test_ulp_bound_is_the_measured_maximum(name):
    x = ARGUMENTS[name](np.random.default_rng(12345))
    errors = _ulp_errors(name, x)
    worst = errors.max()
    where = f"{name}: {worst:.3f} ulp at x = {x[np.argmax(errors)]!r}"
    assert worst <= ULP_BOUNDS[name], where
    assert math.ceil(worst) == ULP_BOUNDS[name], f"the bound is loose; {where}"


@needs_extended
def test_sin_next_to_every_multiple_of_half_pi():
    """The double nearest k·π/2 and its two neighbours, for every k·π/2 ≤ 2²¹.

    There r is tiniest, so an inexact reduction would show (the closest, 2⁻⁵⁹·⁵ from its
    multiple, is next to 58·π/2). sin(−x) = −sin(x) bit for bit: its arithmetic is odd.
    """
    half_pi = 2 * np.arctan(LD(1))
    nearest = (np.arange(1, SIN_MAX_ARG / (np.pi / 2) + 1, dtype=LD) * half_pi).astype(float)
    x = np.concatenate([nearest - np.spacing(nearest), nearest, nearest + np.spacing(nearest)])
    x = x[x <= SIN_MAX_ARG]
    errors = _ulp_errors("sin", x)
    worst = errors.argmax()
    assert errors[worst] <= ULP_BOUNDS["sin"], f"{errors[worst]:.3f} ulp at x = {x[worst]!r}"
    np.testing.assert_array_equal(_evaluate("sin", -x), -_evaluate("sin", x))


def _assert_same(got, want):
    """Equal values, the sign of zero included, NaN where NaN is expected."""
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(np.signbit(got), np.signbit(want))


def test_tanh_edges():
    x = np.array([0.0, -0.0, SMALLEST, -SMALLEST, TINY, 1e-300, 20.0, -20.0, BIGGEST, -BIGGEST,
                  np.inf, -np.inf])
    _assert_same(_evaluate("tanh", x),
                 [0.0, -0.0, SMALLEST, -SMALLEST, TINY, 1e-300, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0])


def test_sin_edges():
    x = np.array([0.0, -0.0, SMALLEST, -SMALLEST, TINY, -1e-300])
    _assert_same(_evaluate("sin", x), x)
    beyond = np.array([np.nextafter(SIN_MAX_ARG, np.inf), -np.nextafter(SIN_MAX_ARG, np.inf),
                       1e7, 1e300, BIGGEST, np.inf, -np.inf])
    assert np.isnan(_evaluate("sin", beyond)).all()
    edge = np.array([SIN_MAX_ARG, -SIN_MAX_ARG])
    np.testing.assert_array_equal(_evaluate("sin", edge), np.sin(edge))


def test_sech_edges():
    x = np.array([0.0, -0.0, SMALLEST, -1e-300, 746.0, -800.0, BIGGEST, np.inf, -np.inf])
    _assert_same(_evaluate("sech", x), [1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    # 2e^{-|x|} = 1.14 and 0.69 times the smallest subnormal
    np.testing.assert_array_equal(_evaluate("sech", np.array([745.0, -745.5])), SMALLEST)


def test_exp_edges():
    x = np.array([0.0, -0.0, -SMALLEST, -1e-300, -745.0, -745.2, -BIGGEST, -np.inf])
    # e^-745 and e^-745.2 are 0.57 and 0.47 times the smallest subnormal
    _assert_same(_evaluate("exp_negative", x), [1.0, 1.0, 1.0, 1.0, SMALLEST, 0.0, 0.0, 0.0])
    x = np.array([0.0, -0.0, -SMALLEST, -TINY, -40.0, -800.0, -BIGGEST, -np.inf])
    _assert_same(_evaluate("expm1_negative", x),
                 [0.0, -0.0, -SMALLEST, -TINY, math.expm1(-40.0), -1.0, -1.0, -1.0])


@needs_extended
def test_past_the_normal_range():
    """e^x and 2e^{-|x|} where they are subnormal (0 before the fix) are still within bound."""
    x = np.array([-708.5, -709.0, -710.0, -720.0, -730.0, -740.0, -744.5])
    for name, args in [("exp_negative", x), ("sech", -x), ("sech", x)]:
        assert (_evaluate(name, args) > 0.0).all(), name
        assert _ulp_errors(name, args).max() <= ULP_BOUNDS[name], name


NANS = np.array([np.nan, -np.nan, np.uint64(0x7FF0000000000001).view(np.float64),
                 np.uint64(0xFFF8000000000123).view(np.float64)])


@pytest.mark.parametrize("name", sorted(ULP_BOUNDS))
def test_nan_propagates(name):
    assert np.isnan(_evaluate(name, NANS)).all()


def _holds_anywhere(name, x):
    got = _evaluate(name, np.array([x]))[0]
    if math.isnan(x) or (name == "sin" and not abs(x) <= SIN_MAX_ARG):
        assert math.isnan(got), f"{name}({x!r}) = {got!r}"
    else:
        error = _ulp_errors(name, np.array([x]))[0]
        assert error <= ULP_BOUNDS[name], f"{name}({x!r}): {error:.3f} ulp"
    return got


@needs_extended
@settings(max_examples=300, deadline=None)
@given(st.floats())
def test_odd_and_even_functions_anywhere(x):
    """Any double, NaN and ±inf included (hypothesis favours the edges of the range)."""
    assert -1.0 <= _holds_anywhere("tanh", x) <= 1.0 or math.isnan(x)
    _holds_anywhere("sech", x)
    _holds_anywhere("sin", x)


def test_sigmoid_and_softplus_edges():
    x = np.array([0.0, -0.0, SMALLEST, -SMALLEST, 40.0, -40.0, 800.0, -800.0, BIGGEST,
                  -BIGGEST, np.inf, -np.inf])
    _assert_same(_evaluate("sigmoid", x),
                 [0.5, 0.5, 0.5, 0.5, 1.0, math.exp(-40.0) / (1.0 + math.exp(-40.0)), 1.0, 0.0,
                  1.0, 0.0, 1.0, 0.0])
    ln2 = math.log(2.0)
    _assert_same(_evaluate("softplus", x),
                 [ln2, ln2, ln2, ln2, 40.0, math.log1p(math.exp(-40.0)), 800.0, 0.0, BIGGEST,
                  0.0, np.inf, 0.0])
    t = np.array([0.0, SMALLEST, TINY, 1e-300, 1.0])
    _assert_same(_evaluate("log1p_unit", t), [0.0, SMALLEST, TINY, 1e-300, ln2])


@needs_extended
@settings(max_examples=300, deadline=None)
@given(st.floats())
def test_activation_functions_anywhere(x):
    assert 0.0 <= _holds_anywhere("sigmoid", x) <= 1.0 or math.isnan(x)
    assert _holds_anywhere("softplus", x) >= 0.0 or math.isnan(x)


@needs_extended
@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=0.0, max_value=1.0))
def test_log1p_anywhere_in_its_domain(t):
    _holds_anywhere("log1p_unit", t)


@needs_extended
@settings(max_examples=300, deadline=None)
@given(st.floats(max_value=0.0))
def test_exponentials_anywhere_in_their_domain(x):
    _holds_anywhere("expm1_negative", x)
    _holds_anywhere("exp_negative", x)


def test_docs_state_the_bounds():
    for name, bound in ULP_BOUNDS.items():
        docs = SCENARIO_DOCS if name in ACTIVATION_FUNCTIONS else DOCS
        text = docs.read_text(encoding="utf-8")
        assert f"`{name}` ≤ {bound} ulp" in text, f"{docs.name} does not say `{name}` ≤ {bound} ulp"
