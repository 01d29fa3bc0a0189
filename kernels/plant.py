"""The simulated plant of the paper's section Simulations, and sinusoids tabulated in time.

ẋ = f(x) + u (eq: xDot) with f(x) = A·y(x), A ∈ R^{n×6n} and the regressor
y(x) = [x, tanh x, sin x, sech x, x⊙x, x⊙x⊙x] ∈ R^{6n}. The reference is
x_d,i(t) = 0.5 + sin(ω_i t), so ẋ_d,i(t) = ω_i cos(ω_i t).

:func:`sinusoid_tables` tabulates the general sinusoid c + a sin(ω t + φ) and its rate at
t_i = i·dt, as a scenario's reference or disturbance
(:class:`~resnet_mc.kernels.scenario.Scenario`); with c = 0.5, a = 1, φ = 0 it is the
paper's reference to the last bit (the kernels' own arithmetic, libm's sin and cos).
"""

from __future__ import annotations

import math

import numpy as np

from resnet_mc.kernels import elementary
from resnet_mc.kernels._jit import jit


@jit
def regressor_kernel(x, y):
    """y(x) = [x, tanh x, sin x, sech x, x⊙x, x⊙x⊙x] into ``y`` (6n,).

    tanh, sin and sech come from :mod:`~resnet_mc.kernels.elementary` (a few ulp from libm)
    so that the batched kernel can vectorize the same arithmetic.
    """
    n = x.shape[0]
    for j in range(n):
        xj = x[j]
        y[j] = xj
        y[n + j] = elementary.tanh(xj)
        y[2 * n + j] = elementary.sin(xj)
        y[3 * n + j] = elementary.sech(xj)
        y[4 * n + j] = xj * xj
        y[5 * n + j] = xj * xj * xj


@jit
def drift_kernel(A, x, y, out):
    """f(x) = A·y(x) into ``out`` (n,); ``y`` (6n,) is scratch for the regressor."""
    regressor_kernel(x, y)
    n = out.shape[0]
    m = y.shape[0]
    for i in range(n):
        acc = 0.0
        for k in range(m):
            acc += A[i, k] * y[k]
        out[i] = acc


@jit
def sinusoid_kernel(offset, amplitude, omega, phase, dt, value, rate):
    """value[i] = c + a sin(ω t_i + φ), rate[i] = a ω cos(ω t_i + φ), t_i = i·dt, per column."""
    for i in range(value.shape[0]):
        t = i * dt
        for j in range(value.shape[1]):
            wt = omega[j] * t + phase[j]
            value[i, j] = offset[j] + amplitude[j] * math.sin(wt)
            rate[i, j] = amplitude[j] * omega[j] * math.cos(wt)


def _check(A: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x = np.ascontiguousarray(x, dtype=np.float64)
    A = np.ascontiguousarray(A, dtype=np.float64)
    if x.ndim != 1:
        raise ValueError(f"x must be a vector, got shape {x.shape}")
    if A.shape != (x.shape[0], 6 * x.shape[0]):
        raise ValueError(f"A must have shape ({x.shape[0]}, {6 * x.shape[0]}), got {A.shape}")
    return A, x


def regressor(x: np.ndarray) -> np.ndarray:
    """The plant's regressor y(x) ∈ R^{6n}. Jit-compiled core."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    if x.ndim != 1:
        raise ValueError(f"x must be a vector, got shape {x.shape}")
    y = np.empty(6 * x.shape[0])
    regressor_kernel(x, y)
    return y


def plant_drift(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The unknown drift f(x) = A·y(x). Jit-compiled core."""
    A, x = _check(A, x)
    out = np.empty(x.shape[0])
    drift_kernel(A, x, np.empty(6 * x.shape[0]), out)
    return out


def sinusoid_tables(offset, amplitude, omega, phase, *, dt: float,
                    n_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """c + a sin(ω t + φ) and its rate a ω cos(ω t + φ) at t_i = i·dt, i = 0 … n_steps.

    ``offset``, ``amplitude``, ``omega`` and ``phase`` are vectors of n (one sinusoid per
    state) or numbers (broadcast to the longest). Returns two tables (n_steps + 1, n): a
    :class:`~resnet_mc.kernels.scenario.Scenario`'s reference ``(x_d, ẋ_d)``, or (the first
    n_steps rows of the first) a disturbance d(t). Jit-compiled core.
    """
    columns = np.broadcast_arrays(*(np.atleast_1d(np.asarray(v, dtype=np.float64))
                                    for v in (offset, amplitude, omega, phase)))
    offset, amplitude, omega, phase = (np.ascontiguousarray(c) for c in columns)
    if offset.ndim != 1:
        raise ValueError(f"offset, amplitude, omega and phase must be vectors, got {offset.shape}")
    value = np.empty((int(n_steps) + 1, offset.shape[0]))
    rate = np.empty_like(value)
    sinusoid_kernel(offset, amplitude, omega, phase, float(dt), value, rate)
    return value, rate
