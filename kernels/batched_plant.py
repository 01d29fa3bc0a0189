"""The plant and the reference across lanes: the batched kernel's f(x) and x_d(t).

The paper's drift f = A·y(x) for every lane of :mod:`~resnet_mc.kernels.batched` (lane
arrays: :mod:`~resnet_mc.kernels._lanes`), with the regressor y(x) of
:mod:`~resnet_mc.kernels.plant` and the per-run kernel's order of operations, so that both
kernels agree bit for bit; a user's plant called one lane at a time through its C
callback, a lane whose plant fails marked; and the
reference x_d(t_i), ẋ_d(t_i) tabulated once per call, as the per-run kernel computes it.
"""

from __future__ import annotations

import math

import numpy as np

from resnet_mc.kernels import elementary
from resnet_mc.kernels._jit import jit, jit_inline
from resnet_mc.kernels._lanes import chunks, u64
from resnet_mc.kernels.closed_loop import plant_fault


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
def user_drift(plant, params, x, x_lane, f_lane, f, n, lanes, lane_run, lane_fault, fault_x,
               lane_step, dt):
    """f = drift(x, t, params) for every busy lane, t = (the lane's step)·dt: the user's
    plant, one lane at a time, through its C callback (:mod:`~resnet_mc.kernels.user_plant`);
    ``x_lane`` and ``f_lane`` (n,) are scratch.

    A lane whose plant fails (:func:`~resnet_mc.kernels.closed_loop.plant_fault`: it raised,
    or f is not finite) gets its code in ``lane_fault``, the x it was called with in
    ``fault_x[run]`` and a NaN f where none came, so that its x is not finite after the
    Euler step and the kernel stops the run there. An idle lane (``lane_run`` −1) is not
    called (f = 0): its dummy state could make the plant fail where no run does.
    """
    for s in range(lanes):
        run = lane_run[s]
        if run < 0:
            for j in range(n):
                f[j * lanes + s] = 0.0
            continue
        for j in range(n):
            x_lane[j] = x[j * lanes + s]
        status = plant(x_lane.ctypes, n, lane_step[s] * dt, params.ctypes, params.shape[0],
                       f_lane.ctypes)
        fault = plant_fault(status, f_lane)
        if fault != 0:
            lane_fault[s] = fault
            for j in range(n):
                fault_x[run, j] = x_lane[j]
        for j in range(n):
            f[j * lanes + s] = np.nan if status != 0 else f_lane[j]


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
