"""The plant and the reference across lanes: the batched kernel's f(x) and x_d(t).

The paper's drift f = A·y(x) for every lane of :mod:`~resnet_mc.kernels.batched` (lane
arrays: :mod:`~resnet_mc.kernels._lanes`), with the regressor y(x) of
:mod:`~resnet_mc.kernels.plant` and the per-run kernel's order of operations, so that both
kernels agree bit for bit; a user's plant called one lane at a time through its C
callback; and the
reference x_d(t_i), ẋ_d(t_i) tabulated once per call, as the per-run kernel computes it.
"""

from __future__ import annotations

import math

import numpy as np

from resnet_mc.kernels import elementary
from resnet_mc.kernels._jit import jit, jit_inline
from resnet_mc.kernels._lanes import chunks, u64


@jit_inline
def _drift_chunk(A, j, k0, width, y, f, first, lanes):
    """f[j, :] (+)= Σ_{k0 ≤ k < k0 + width} A[j, k] y[k, :], in the per-run kernel's order."""
    for s in range(lanes):
        acc = 0.0 if first else f[u64(j * lanes + s)]
        for k in range(width):
            acc += A[j, k0 + k] * y[u64((k0 + k) * lanes + s)]
        f[u64(j * lanes + s)] = acc


@jit_inline
def basis_drift(A, x, y, f, n, lanes):
    """f = A y(x) for every lane: the plant's drift (eq: xDot) with the regressor y(x) of
    :mod:`~resnet_mc.kernels.plant` kept in ``y``. ``n`` and ``lanes`` are compile-time
    constants; inlined into the kernel, its one caller."""
    for i in range(n * lanes):
        xj = x[i]
        y[i] = xj
        y[n * lanes + i] = elementary.tanh(xj)
        y[2 * n * lanes + i] = elementary.sin(xj)
        y[3 * n * lanes + i] = elementary.sech(xj)
        y[4 * n * lanes + i] = xj * xj
        y[5 * n * lanes + i] = xj * xj * xj
    n_chunks, chunk, rest = chunks(6 * n)
    for j in range(n):
        for c in range(n_chunks):
            _drift_chunk(A, j, c * chunk, chunk, y, f, c == 0, lanes)
        if rest > 0:
            _drift_chunk(A, j, n_chunks * chunk, rest, y, f, False, lanes)


@jit
def user_drift(plant, params, x, x_lane, f_lane, f, n, lanes):
    """f = drift(x, params) for every lane: the user's plant, one lane at a time, through its
    C callback (:mod:`~resnet_mc.kernels.user_plant`); ``x_lane`` and ``f_lane`` (n,) are
    scratch. Raises ValueError where the user's function raised."""
    for s in range(lanes):
        for j in range(n):
            x_lane[j] = x[j * lanes + s]
        if plant(x_lane.ctypes, n, params.ctypes, params.shape[0], f_lane.ctypes) != 0:
            raise ValueError("the plant's drift(x, params) raised an exception")
        for j in range(n):
            f[j * lanes + s] = f_lane[j]


@jit
def reference_table(omega, dt, n_steps):
    """x_d(t_i) and ẋ_d(t_i) for i = 0 … n_steps, shape (n_steps + 1, n) each.

    Evaluated exactly as the per-run kernel does (t = i·dt, libm sin and cos).
    """
    n = omega.shape[0]
    xd = np.empty((n_steps + 1, n))
    xd_dot = np.empty((n_steps + 1, n))
    for i in range(n_steps + 1):
        t = i * dt
        for j in range(n):
            wt = omega[j] * t
            xd[i, j] = 0.5 + math.sin(wt)
            xd_dot[i, j] = omega[j] * math.cos(wt)
    return xd, xd_dot
