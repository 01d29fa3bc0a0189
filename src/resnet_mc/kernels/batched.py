"""The batched closed loop: many Monte Carlo runs of one plant advanced together.

Same equations and metrics as :mod:`resnet_mc.kernels.closed_loop` (see its docstring),
laid out for SIMD: every per-run quantity is an array whose *last*, contiguous axis is the
run ("lane"), so each matrix–vector product, tanh and weight update is one vector
operation across runs. What all runs share (x_d, ẋ_d, A) is computed once per step.

The forward pass, the reverse pass Φ′ᵀe and the weight update are fused: each weight is
read once per step for the backward signal and written once with its update.

A run that escapes is written out and its lane is replaced by the last live lane
(swap-remove), so the vector width always equals the number of live runs and diverged runs
cost nothing afterwards. Every lane performs exactly the floating-point operations of the
per-run kernel in the same order, so the two agree bit for bit.
"""

from __future__ import annotations

import math

import numpy as np

from resnet_mc.kernels._jit import jit
from resnet_mc.kernels.closed_loop import ESCAPE_NORM, write_diverged, write_finished
from resnet_mc.kernels.network import _max_width

#: Runs advanced together; 64 lanes of θ for the paper's 2,000 weights are 1 MB (fits L2).
DEFAULT_LANES = 64


@jit
def _forward_lanes(x, theta, fan_in, fan_out, offset, block_start, shortcut, act_offset,
                   acts, block_out, phi, w):
    """Φ(x; θ) for lanes 0..w-1; ``x`` (n, L), ``theta`` (P, L), ``acts`` (A, L)."""
    n = x.shape[0]
    n_blocks = block_start.shape[0] - 1
    if n_blocks == 0:
        for j in range(n):
            for s in range(w):
                phi[j, s] = 0.0
        return
    for j in range(n):
        for s in range(w):
            phi[j, s] = x[j, s]
    for p in range(n_blocks):
        first = block_start[p]
        last = block_start[p + 1] - 1
        a0 = act_offset[first]
        for j in range(n):
            for s in range(w):
                acts[a0 + j, s] = phi[j, s]
        for i in range(first, last + 1):
            fi = fan_in[i]
            fo = fan_out[i]
            off = offset[i]
            h0 = act_offset[i]
            hidden = i < last
            for b in range(fo):
                if hidden:
                    dst = acts[act_offset[i + 1] + b]
                else:
                    dst = block_out[b]
                for s in range(w):
                    dst[s] = 0.0
                for a in range(fi):
                    wrow = theta[off + a * fo + b]
                    hrow = acts[h0 + a]
                    for s in range(w):
                        dst[s] += wrow[s] * hrow[s]
                if hidden:
                    for s in range(w):
                        dst[s] = math.tanh(dst[s])
        if shortcut:
            for j in range(n):
                for s in range(w):
                    phi[j, s] += block_out[j, s]
        else:
            for j in range(n):
                for s in range(w):
                    phi[j, s] = block_out[j, s]


@jit
def _reverse_update_lanes(e, theta, fan_in, fan_out, offset, block_start, shortcut,
                          act_offset, acts, gradient_layout, decay, use_decay, step, g_out,
                          g_z, g_h, hs, tt, w):
    """θ ← decay·θ + step·Φ′ᵀe for lanes 0..w-1, accumulating ‖θ_new‖² into ``tt``."""
    n = e.shape[0]
    n_blocks = block_start.shape[0] - 1
    for s in range(w):
        tt[s] = 0.0
    for j in range(n):
        for s in range(w):
            g_out[j, s] = e[j, s]
    for p in range(n_blocks - 1, -1, -1):
        first = block_start[p]
        last = block_start[p + 1] - 1
        for b in range(n):
            for s in range(w):
                g_z[b, s] = g_out[b, s]
        for i in range(last, first - 1, -1):
            fi = fan_in[i]
            fo = fan_out[i]
            off = offset[i]
            h0 = act_offset[i]
            for a in range(fi):
                hrow = acts[h0 + a]
                for s in range(w):
                    hs[a, s] = step * hrow[s]
            for a in range(fi):
                gh = g_h[a]
                for s in range(w):
                    gh[s] = 0.0
                ha = hs[a]
                for b in range(fo):
                    gz = g_z[b]
                    wrow = theta[off + a * fo + b]
                    if gradient_layout == 0:
                        if use_decay:
                            for s in range(w):
                                v = wrow[s]
                                gh[s] += v * gz[s]
                                nv = decay[s] * v + ha[s] * gz[s]
                                wrow[s] = nv
                                tt[s] += nv * nv
                        else:
                            for s in range(w):
                                v = wrow[s]
                                gh[s] += v * gz[s]
                                nv = 1.0 * v + ha[s] * gz[s]
                                wrow[s] = nv
                                tt[s] += nv * nv
                    else:
                        for s in range(w):
                            gh[s] += wrow[s] * gz[s]
            if gradient_layout != 0:
                # the authors' wiring: block G[a, b] lands at b*fan_in + a (Gᵀ in C order)
                for a in range(fi):
                    ha = hs[a]
                    for b in range(fo):
                        gz = g_z[b]
                        wrow = theta[off + b * fi + a]
                        for s in range(w):
                            nv = decay[s] * wrow[s] + ha[s] * gz[s]
                            wrow[s] = nv
                            tt[s] += nv * nv
            if i > first:
                for a in range(fi):
                    hrow = acts[h0 + a]
                    for s in range(w):
                        h = hrow[s]
                        g_z[a, s] = g_h[a, s] * (1.0 - h * h)
        if shortcut:
            for j in range(n):
                for s in range(w):
                    g_out[j, s] += g_h[j, s]
        else:
            for j in range(n):
                for s in range(w):
                    g_out[j, s] = g_h[j, s]


@jit
def _move_lane(src, dst, x, theta, sums, lane_run):
    """Copy the state of lane ``src`` into lane ``dst`` (swap-remove of a finished run)."""
    for j in range(x.shape[0]):
        x[j, dst] = x[j, src]
    for k in range(theta.shape[0]):
        theta[k, dst] = theta[k, src]
    for c in range(sums.shape[0]):
        sums[c, dst] = sums[c, src]
    lane_run[dst] = lane_run[src]


@jit
def batch_kernel(A, x0, omega, theta0, fan_in, fan_out, offset, block_start, shortcut,
                 act_offset, dt, n_steps, sigma_e, sigma_s, gamma, adaptation, sigma_theta,
                 gradient_layout, q, r, lanes, metrics):
    """Simulate every row of ``theta0`` (B, P), ``lanes`` runs at a time.

    Writes ``metrics[b]`` (columns of :data:`~resnet_mc.kernels.closed_loop.METRIC_FIELDS`)
    for each run b. Parameters as in :func:`~resnet_mc.kernels.closed_loop.run_kernel`.
    """
    n = x0.shape[0]
    n_runs = theta0.shape[0]
    n_weights = theta0.shape[1]
    width = _max_width(fan_in, fan_out, n)
    L = lanes
    theta = np.zeros((n_weights, L))
    x = np.zeros((n, L))
    e = np.zeros((n, L))
    u = np.zeros((n, L))
    phi = np.zeros((n, L))
    f = np.zeros((n, L))
    y = np.zeros((6 * n, L))
    acts = np.zeros((act_offset[act_offset.shape[0] - 1], L))
    block_out = np.zeros((n, L))
    g_out = np.zeros((n, L))
    g_z = np.zeros((width, L))
    g_h = np.zeros((width, L))
    hs = np.zeros((width, L))
    # per-lane running sums: cost, ee, ff, uu, tail max
    sums = np.zeros((5, L))
    ee = np.zeros(L)
    uu = np.zeros(L)
    ff = np.zeros(L)
    xx = np.zeros(L)
    tt = np.zeros(L)
    decay = np.ones(L)
    xd = np.zeros(n)
    xd_dot = np.zeros(n)
    lane_run = np.zeros(L, dtype=np.int64)
    step = dt * gamma
    use_decay = adaptation != 0
    for c0 in range(0, n_runs, L):
        w = min(L, n_runs - c0)
        for s in range(w):
            lane_run[s] = c0 + s
            for j in range(n):
                x[j, s] = x0[j]
            for k in range(n_weights):
                theta[k, s] = theta0[c0 + s, k]
            for c in range(5):
                sums[c, s] = 0.0
        for i in range(n_steps):
            if w == 0:
                break
            t = i * dt
            for j in range(n):
                wt = omega[j] * t
                xd[j] = 0.5 + math.sin(wt)
                xd_dot[j] = omega[j] * math.cos(wt)
            for s in range(w):
                ee[s] = 0.0
                uu[s] = 0.0
                ff[s] = 0.0
            for j in range(n):
                xdj = xd[j]
                for s in range(w):
                    ej = x[j, s] - xdj
                    e[j, s] = ej
                    ee[s] += ej * ej
            _forward_lanes(x, theta, fan_in, fan_out, offset, block_start, shortcut,
                           act_offset, acts, block_out, phi, w)
            # plant: y(x) then f = A y
            for j in range(n):
                for s in range(w):
                    xj = x[j, s]
                    y[j, s] = xj
                    y[n + j, s] = math.tanh(xj)
                    y[2 * n + j, s] = math.sin(xj)
                    y[3 * n + j, s] = 1.0 / math.cosh(xj)
                    y[4 * n + j, s] = xj * xj
                    y[5 * n + j, s] = xj * xj * xj
            for j in range(n):
                for s in range(w):
                    f[j, s] = 0.0
                for k in range(6 * n):
                    ajk = A[j, k]
                    for s in range(w):
                        f[j, s] += ajk * y[k, s]
            for j in range(n):
                xdd = xd_dot[j]
                for s in range(w):
                    ej = e[j, s]
                    sg = 1.0 if ej > 0.0 else (-1.0 if ej < 0.0 else 0.0)
                    uj = xdd - phi[j, s] - sigma_e * ej - sigma_s * sg
                    u[j, s] = uj
                    uu[s] += uj * uj
                    ft = f[j, s] - phi[j, s]
                    ff[s] += ft * ft
            tail_on = 2 * i >= n_steps
            for s in range(w):
                sums[0, s] += q * ee[s] + r * uu[s]
                sums[1, s] += ee[s]
                sums[2, s] += ff[s]
                sums[3, s] += uu[s]
                if tail_on:
                    sums[4, s] = max(sums[4, s], math.sqrt(ee[s]))
            if adaptation == 1:
                for s in range(w):
                    decay[s] = 1.0 - dt * sigma_theta * math.sqrt(ee[s])
            elif adaptation == 2:
                for s in range(w):
                    decay[s] = 1.0 - dt * sigma_theta
            else:
                for s in range(w):
                    decay[s] = 1.0
            if n_weights > 0:
                _reverse_update_lanes(e, theta, fan_in, fan_out, offset, block_start,
                                      shortcut, act_offset, acts, gradient_layout, decay,
                                      use_decay, step, g_out, g_z, g_h, hs, tt, w)
            else:
                for s in range(w):
                    tt[s] = 0.0
            for s in range(w):
                xx[s] = 0.0
            for j in range(n):
                for s in range(w):
                    xj = x[j, s] + dt * (f[j, s] + u[j, s])
                    x[j, s] = xj
                    xx[s] += xj * xj
            for s in range(w - 1, -1, -1):
                if not (math.sqrt(xx[s]) <= ESCAPE_NORM and math.sqrt(tt[s]) <= ESCAPE_NORM):
                    write_diverged(metrics, lane_run[s], i + 1, dt)
                    if s != w - 1:
                        _move_lane(w - 1, s, x, theta, sums, lane_run)
                    w -= 1
        t = n_steps * dt
        for s in range(w):
            eT = 0.0
            for j in range(n):
                ej = x[j, s] - (0.5 + math.sin(omega[j] * t))
                eT += ej * ej
            write_finished(metrics, lane_run[s], n_steps, dt, sums[0, s], sums[1, s],
                           sums[2, s], sums[3, s], math.sqrt(eT), sums[4, s])
