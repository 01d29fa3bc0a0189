"""The batched closed loop: many Monte Carlo runs of one plant advanced together.

Same equations and metrics as :mod:`resnet_mc.kernels.closed_loop` (see its docstring),
laid out for SIMD: every per-run quantity is an array whose *last*, contiguous axis is the
lane (one run per lane), so each matrix–vector product, tanh and weight update is one
vector operation across runs.

How it is made fast
-------------------
- The kernel is built per (n, w, lanes) with those sizes as compile-time constants
  (:func:`batch_kernel_for`): loops over a matrix's rows are unrolled in chunks of at most
  16 and the loop over lanes has a constant trip count, which lets LLVM keep partial sums in
  registers and prove that the rows of θ it streams through do not overlap.
- Work queue: a lane whose run finishes or escapes takes the next run of the batch at once,
  so lanes never idle while runs are left (diverging architectures cost only the steps they
  actually take). Lanes therefore sit at different times; the reference x_d(t_i), ẋ_d(t_i)
  shared by all runs is tabulated once per call and gathered per lane.
- Per weight and step the kernel streams θ three times (forward read; backward read, which
  also accumulates ‖θ̂‖²; update), the minimum for a forward pass followed by a reverse pass.
- tanh, sin and sech are :mod:`~resnet_mc.kernels.elementary`'s vectorizable versions.

Every lane performs exactly the floating-point operations of the per-run kernel in the same
order, so the two agree bit for bit. The one difference is where ‖θ̂‖ is summed for the
divergence test: here while the next step reads θ̂ (a run whose weights escape is stopped
with the same step count), which could only matter for a norm within rounding of 1e6.
"""

from __future__ import annotations

import math

import numpy as np

from resnet_mc.kernels import elementary
from resnet_mc.kernels._jit import jit, jit_inline
from resnet_mc.kernels.closed_loop import ESCAPE_NORM, write_diverged, write_finished

#: Runs advanced together by default (see ``make bench`` for the choice).
DEFAULT_LANES = 32


def _chunking(size: int) -> tuple[int, int, int]:
    """Split a loop of ``size`` into ``count`` chunks of ``chunk`` plus ``rest``.

    Chunks of at most 16 iterations are unrolled by LLVM, which lets it vectorize the loop
    over lanes around them with the partial sum held in a register.
    """
    chunk = min(size, 16)
    return size // chunk, chunk, size % chunk


@jit_inline
def _matvec_chunk(theta, off, fo, b, acts, h0, a0, width, dst, d0, first, lanes):
    """dst[d0 + b, :] (+)= Σ_{a0 ≤ a < a0 + width} V[a, b] acts[h0 + a, :]."""
    for s in range(lanes):
        acc = 0.0 if first else dst[d0 + b, s]
        for a in range(width):
            acc += theta[off + (a0 + a) * fo + b, s] * acts[h0 + a0 + a, s]
        dst[d0 + b, s] = acc


@jit_inline
def _forward_matrix(theta, off, fo, acts, h0, dst, d0, hidden, n_chunks, chunk, rest,
                    lanes):
    """dst[d0 + b, s] = Σ_a V[a, b] acts[h0 + a, s] (a in order from 0.0); tanh if hidden.

    Called with compile-time constant sizes so the chunk loops are unrolled.
    """
    for b in range(fo):
        for c in range(n_chunks):
            _matvec_chunk(theta, off, fo, b, acts, h0, c * chunk, chunk, dst, d0, c == 0,
                          lanes)
        if rest > 0:
            _matvec_chunk(theta, off, fo, b, acts, h0, n_chunks * chunk, rest, dst, d0,
                          False, lanes)
    if hidden:
        for b in range(fo):
            for s in range(lanes):
                dst[d0 + b, s] = elementary.tanh(dst[d0 + b, s])


@jit_inline
def _backprop_chunk(theta, row, b0, width, g_z, g_h, tt, a, first, lanes):
    """g_h[a] (+)= Σ_{b0 ≤ b < b0 + width} V[a, b] g_z[b];  tt += Σ V[a, b]²."""
    for s in range(lanes):
        gh = 0.0 if first else g_h[a, s]
        t_acc = 0.0
        for b in range(width):
            v = theta[row + b0 + b, s]
            gh += v * g_z[b0 + b, s]
            t_acc += v * v
        g_h[a, s] = gh
        tt[s] += t_acc


@jit_inline
def _backprop_update_matrix(theta, off, fi, fo, hs, g_z, g_h, decay, tt, gradient_layout,
                            n_chunks, chunk, rest, lanes):
    """Backward signal g_h = V g_z of the current V, then V ← decay·V + hs ⊗ g_z.

    ``hs[a, s]`` = dt·γ·(input a of this matrix). The sums over b run in order from 0.0,
    as in the per-run kernel; ``tt`` collects ‖V‖² of the weights read (those of this step).
    ``gradient_layout`` 1 writes the update block transposed (the authors' wiring).
    Called with compile-time constant sizes.
    """
    for a in range(fi):
        row = off + a * fo
        for c in range(n_chunks):
            _backprop_chunk(theta, row, c * chunk, chunk, g_z, g_h, tt, a, c == 0, lanes)
        if rest > 0:
            _backprop_chunk(theta, row, n_chunks * chunk, rest, g_z, g_h, tt, a, False,
                            lanes)
    for a in range(fi):
        for b in range(fo):
            if gradient_layout == 0:
                k = off + a * fo + b
            else:
                k = off + b * fi + a
            for s in range(lanes):
                theta[k, s] = decay[s] * theta[k, s] + hs[a, s] * g_z[b, s]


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


_KERNELS: dict[tuple[int, int, int], object] = {}


def batch_kernel_for(n: int, width: int, lanes: int = DEFAULT_LANES):
    """The batched closed-loop kernel for state width n, hidden width w and ``lanes`` lanes.

    Every matrix of a layout built by :func:`~resnet_mc.kernels.network.network_layout`
    is n×w (a block's first), w×w (middle) or w×n (last); the returned kernel has these
    sizes as compile-time constants. Built once per (n, w, lanes) and process; its machine
    code is loaded from Numba's cache after the first process.
    """
    key = (int(n), int(width), int(lanes))
    if key not in _KERNELS:
        _KERNELS[key] = _make_batch_kernel(*key)
    return _KERNELS[key]


def _make_batch_kernel(N: int, W: int, L: int):  # noqa: C901 - one fused time loop
    NC_N, CH_N, R_N = _chunking(N)  # loops over n entries
    NC_W, CH_W, R_W = _chunking(W)  # loops over w entries
    N6 = 6 * N
    BIG = max(N, W)

    @jit
    def batch_kernel(A, x0, omega, theta0, fan_in, fan_out, offset, block_start, shortcut,
                     act_offset, dt, n_steps, sigma_e, sigma_s, gamma, adaptation,
                     sigma_theta, gradient_layout, q, r, metrics):
        """Simulate every row of ``theta0`` (B, P); write ``metrics[b]`` for each run b.

        Columns of ``metrics`` are :data:`~resnet_mc.kernels.closed_loop.METRIC_FIELDS`;
        arguments as in :func:`~resnet_mc.kernels.closed_loop.run_kernel`. ``fan_in`` and
        ``fan_out`` must follow the n×w, w×w, w×n pattern the kernel was built for.
        """
        n_runs = theta0.shape[0]
        n_weights = theta0.shape[1]
        n_blocks = block_start.shape[0] - 1
        xd_tab, xd_dot_tab = reference_table(omega, dt, n_steps)
        theta = np.zeros((n_weights, L))
        x = np.zeros((N, L))
        e = np.zeros((N, L))
        u = np.zeros((N, L))
        phi = np.zeros((N, L))
        f = np.zeros((N, L))
        y = np.zeros((N6, L))
        acts = np.zeros((act_offset[act_offset.shape[0] - 1], L))
        block_out = np.zeros((N, L))
        g_out = np.zeros((N, L))
        g_z = np.zeros((BIG, L))
        g_h = np.zeros((BIG, L))
        hs = np.zeros((BIG, L))
        sums = np.zeros((5, L))  # per lane: Σ(q‖e‖²+r‖u‖²), Σ‖e‖², Σ‖f̃‖², Σ‖u‖², tail max
        ee = np.zeros(L)
        uu = np.zeros(L)
        ff = np.zeros(L)
        xx = np.zeros(L)
        tt = np.zeros(L)
        decay = np.ones(L)
        lane_step = np.zeros(L, dtype=np.int64)  # steps taken by the lane's run
        lane_run = np.full(L, -1, dtype=np.int64)  # -1: idle
        step = dt * gamma
        next_run = 0
        live = 0
        # ---- fill the lanes ----
        for s in range(L):
            if next_run < n_runs:
                lane_run[s] = next_run
                for k in range(n_weights):
                    theta[k, s] = theta0[next_run, k]
                next_run += 1
                live += 1
            for j in range(N):
                x[j, s] = x0[j]
        while live > 0:
            # ---- reference, tracking error ----
            for s in range(L):
                ee[s] = 0.0
                uu[s] = 0.0
                ff[s] = 0.0
            for j in range(N):
                for s in range(L):
                    ej = x[j, s] - xd_tab[lane_step[s], j]
                    e[j, s] = ej
                    ee[s] += ej * ej
            # ---- forward pass Φ(x; θ) ----
            for j in range(N):
                for s in range(L):
                    phi[j, s] = 0.0 if n_blocks == 0 else x[j, s]
            for p in range(n_blocks):
                first = block_start[p]
                last = block_start[p + 1] - 1
                a0 = act_offset[first]
                for j in range(N):
                    for s in range(L):
                        acts[a0 + j, s] = phi[j, s]
                for m in range(first, last + 1):
                    if m == first:  # n x w, hidden
                        _forward_matrix(theta, offset[m], W, acts, act_offset[m], acts,
                                        act_offset[m + 1], True, NC_N, CH_N, R_N, L)
                    elif m < last:  # w x w, hidden
                        _forward_matrix(theta, offset[m], W, acts, act_offset[m], acts,
                                        act_offset[m + 1], True, NC_W, CH_W, R_W, L)
                    else:  # w x n, linear
                        _forward_matrix(theta, offset[m], N, acts, act_offset[m],
                                        block_out, 0, False, NC_W, CH_W, R_W, L)
                if shortcut:
                    for j in range(N):
                        for s in range(L):
                            phi[j, s] += block_out[j, s]
                else:
                    for j in range(N):
                        for s in range(L):
                            phi[j, s] = block_out[j, s]
            # ---- plant f = A y(x) ----
            for j in range(N):
                for s in range(L):
                    xj = x[j, s]
                    y[j, s] = xj
                    y[N + j, s] = elementary.tanh(xj)
                    y[2 * N + j, s] = elementary.sin(xj)
                    y[3 * N + j, s] = elementary.sech(xj)
                    y[4 * N + j, s] = xj * xj
                    y[5 * N + j, s] = xj * xj * xj
            for j in range(N):
                for s in range(L):
                    f[j, s] = 0.0
                for k in range(N6):
                    ajk = A[j, k]
                    for s in range(L):
                        f[j, s] += ajk * y[k, s]
            # ---- control law and running sums ----
            for j in range(N):
                for s in range(L):
                    ej = e[j, s]
                    sg = 1.0 if ej > 0.0 else (-1.0 if ej < 0.0 else 0.0)
                    uj = xd_dot_tab[lane_step[s], j] - phi[j, s] - sigma_e * ej \
                        - sigma_s * sg
                    u[j, s] = uj
                    uu[s] += uj * uj
                    ft = f[j, s] - phi[j, s]
                    ff[s] += ft * ft
            for s in range(L):
                sums[0, s] += q * ee[s] + r * uu[s]
                sums[1, s] += ee[s]
                sums[2, s] += ff[s]
                sums[3, s] += uu[s]
                if 2 * lane_step[s] >= n_steps:
                    sums[4, s] = max(sums[4, s], math.sqrt(ee[s]))
            # ---- adaptation law: reverse pass and update ----
            if adaptation == 1:
                for s in range(L):
                    decay[s] = 1.0 - dt * sigma_theta * math.sqrt(ee[s])
            elif adaptation == 2:
                for s in range(L):
                    decay[s] = 1.0 - dt * sigma_theta
            for s in range(L):
                tt[s] = 0.0
            for j in range(N):
                for s in range(L):
                    g_out[j, s] = e[j, s]
            for p in range(n_blocks - 1, -1, -1):
                first = block_start[p]
                last = block_start[p + 1] - 1
                for j in range(N):
                    for s in range(L):
                        g_z[j, s] = g_out[j, s]
                for m in range(last, first - 1, -1):
                    h0 = act_offset[m]
                    fi = fan_in[m]
                    for a in range(fi):
                        for s in range(L):
                            hs[a, s] = step * acts[h0 + a, s]
                    if m == first:
                        _backprop_update_matrix(theta, offset[m], N, W, hs, g_z, g_h, decay,
                                                tt, gradient_layout, NC_W, CH_W, R_W, L)
                    elif m < last:
                        _backprop_update_matrix(theta, offset[m], W, W, hs, g_z, g_h, decay,
                                                tt, gradient_layout, NC_W, CH_W, R_W, L)
                    else:
                        _backprop_update_matrix(theta, offset[m], W, N, hs, g_z, g_h, decay,
                                                tt, gradient_layout, NC_N, CH_N, R_N, L)
                    if m > first:
                        for a in range(fi):
                            for s in range(L):
                                h = acts[h0 + a, s]
                                g_z[a, s] = g_h[a, s] * (1.0 - h * h)
                if shortcut:
                    for j in range(N):
                        for s in range(L):
                            g_out[j, s] += g_h[j, s]
                else:
                    for j in range(N):
                        for s in range(L):
                            g_out[j, s] = g_h[j, s]
            # ---- Euler step of the plant ----
            for s in range(L):
                xx[s] = 0.0
            for j in range(N):
                for s in range(L):
                    xj = x[j, s] + dt * (f[j, s] + u[j, s])
                    x[j, s] = xj
                    xx[s] += xj * xj
            # ---- per lane: escaped, finished, or go on; refill from the queue ----
            for s in range(L):
                i = lane_step[s]  # the step just taken
                done = False
                if lane_run[s] < 0:
                    # idle lane: keep its dummy state bounded
                    if not (math.sqrt(xx[s]) <= ESCAPE_NORM
                            and math.sqrt(tt[s]) <= ESCAPE_NORM):
                        done = True
                elif i > 0 and not math.sqrt(tt[s]) <= ESCAPE_NORM:
                    # the θ̂ read in this step came out of step i - 1
                    write_diverged(metrics, lane_run[s], i, dt)
                    done = True
                elif not math.sqrt(xx[s]) <= ESCAPE_NORM:
                    write_diverged(metrics, lane_run[s], i + 1, dt)
                    done = True
                elif i + 1 == n_steps:
                    t2 = 0.0
                    for k in range(n_weights):
                        t2 += theta[k, s] * theta[k, s]
                    if not math.sqrt(t2) <= ESCAPE_NORM:
                        write_diverged(metrics, lane_run[s], n_steps, dt)
                    else:
                        eT = 0.0
                        for j in range(N):
                            ej = x[j, s] - xd_tab[n_steps, j]
                            eT += ej * ej
                        write_finished(metrics, lane_run[s], n_steps, dt, sums[0, s],
                                       sums[1, s], sums[2, s], sums[3, s], math.sqrt(eT),
                                       sums[4, s])
                    done = True
                else:
                    lane_step[s] = i + 1
                if done:
                    if lane_run[s] >= 0:
                        live -= 1
                    lane_step[s] = 0
                    for c in range(5):
                        sums[c, s] = 0.0
                    for j in range(N):
                        x[j, s] = x0[j]
                    if next_run < n_runs:
                        lane_run[s] = next_run
                        for k in range(n_weights):
                            theta[k, s] = theta0[next_run, k]
                        next_run += 1
                        live += 1
                    else:
                        lane_run[s] = -1
                        for k in range(n_weights):
                            theta[k, s] = 0.0

    return batch_kernel
