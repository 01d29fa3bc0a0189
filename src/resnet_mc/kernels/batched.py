"""The batched closed loop: many Monte Carlo runs of one plant advanced together.

Same equations and metrics as :mod:`resnet_mc.kernels.closed_loop` (see its docstring),
laid out for SIMD: every per-run quantity is an array whose *last*, contiguous axis is the
lane (one run per lane), so each matrix–vector product, tanh and weight update is one
vector operation across runs.

How it is made fast
-------------------
- The kernel is built per (n, w, lanes) with those sizes as compile-time constants
  (:func:`batch_kernel_for`): the loops over a matrix's rows and columns are unrolled in
  chunks and the loop over lanes has a constant trip count.
- Every per-lane array is flat, (row, lane) row-major, indexed with unsigned integers: row
  distances are then compile-time multiples of the lane count and no negative-index
  wrap-around hides the address pattern, so LLVM can prove that the rows of θ it streams
  through do not overlap and vectorizes nearly every loop (checked with its remarks).
- The backward signal g_h = V g_z, the weight update and ‖θ̂‖² are one pass over θ (a few
  rows at a time, few enough for LLVM's runtime alias checks), after the forward pass's
  read: θ is streamed twice per step, the minimum for a forward then a reverse pass.
- Work queue: a lane whose run finishes or escapes takes the next run of the batch at once,
  so lanes never idle while runs are left (diverging architectures cost only the steps they
  actually take). Lanes therefore sit at different times; the reference x_d(t_i), ẋ_d(t_i)
  shared by all runs is tabulated once per call and gathered per lane.
- tanh, sin and sech are :mod:`~resnet_mc.kernels.elementary`'s vectorizable versions.

Every lane performs exactly the floating-point operations of the per-run kernel in the same
order, so the two agree bit for bit (tested); only ‖θ̂‖², used for the divergence test
alone, is summed in another order.
"""

from __future__ import annotations

import math

import numpy as np

from resnet_mc.kernels import elementary
from resnet_mc.kernels._jit import jit, jit_inline
from resnet_mc.kernels.closed_loop import ESCAPE_NORM, write_diverged, write_finished

#: Runs advanced together by default (see ``make bench`` for the choice).
DEFAULT_LANES = 32


def _chunking(size: int, largest: int) -> tuple[int, int, int]:
    """Split a loop of ``size`` into ``count`` chunks of ``chunk`` plus ``rest``.

    LLVM fully unrolls such short constant loops, which lets it vectorize the loop over
    lanes around them with the partial sums held in registers.
    """
    chunk = min(size, largest)
    return size // chunk, chunk, size % chunk


#: Rows of a weight matrix handled by one pass of the fused backward/update loop. Kept small
#: so that the loop touches few enough distinct rows of θ for LLVM's runtime alias checks.
_ROWS_PER_PASS = 2
#: Columns (forward: rows) per unrolled chunk.
_CHUNK = 16


@jit_inline
def _u(index):
    """An index as uint64: Numba adds no negative-index wrap-around to unsigned indices,
    which keeps the address an affine function of the lane for LLVM's vectorizer."""
    return np.uint64(index)


@jit_inline
def _matvec_chunk(theta, off, fo, b, acts, h0, a0, width, zbuf, first, lanes):
    """zbuf[b, :] (+)= Σ_{a0 ≤ a < a0 + width} V[a, b] acts[h0 + a, :]  (flat arrays)."""
    for s in range(lanes):
        acc = 0.0 if first else zbuf[b * lanes + s]
        for a in range(width):
            acc += theta[_u((off + (a0 + a) * fo + b) * lanes + s)] \
                * acts[_u((h0 + a0 + a) * lanes + s)]
        zbuf[b * lanes + s] = acc


@jit_inline
def _forward_matrix(theta, off, fo, acts, h0, zbuf, n_chunks, chunk, rest, lanes):
    """zbuf[b, s] = Σ_a V[a, b] acts[h0 + a, s] (a in order from 0.0) for b < fo.

    Called with compile-time constant sizes so the chunk loops are unrolled.
    """
    for b in range(fo):
        for c in range(n_chunks):
            _matvec_chunk(theta, off, fo, b, acts, h0, c * chunk, chunk, zbuf, c == 0, lanes)
        if rest > 0:
            _matvec_chunk(theta, off, fo, b, acts, h0, n_chunks * chunk, rest, zbuf, False,
                          lanes)


@jit_inline
def _fused_rows(theta, off, fo, a0, rows, b0, width, sig, hs0, dec0, acc, tt0, first,
                lanes):
    """For rows a0 … a0+rows-1 and columns b0 … b0+width-1 of the matrix at ``off``:

    g_h[a] (+)= Σ_b V[a, b] g_z[b] with the current V, then V[a, b] ← decay·V + hs[a]·g_z[b],
    and tt += Σ V_new². ``sig`` holds g_z (rows 0…), hs (rows hs0…) and the decay (row
    dec0); ``acc`` holds g_h (rows 0…) and tt (row tt0). Flat arrays, lane-contiguous.
    """
    for s in range(lanes):
        dec = sig[dec0 * lanes + s]
        t_acc = 0.0
        for a in range(rows):
            gh = 0.0 if first else acc[(a0 + a) * lanes + s]
            ha = sig[(hs0 + a0 + a) * lanes + s]
            for b in range(width):
                i = _u((off + (a0 + a) * fo + b0 + b) * lanes + s)
                v = theta[i]
                gz = sig[(b0 + b) * lanes + s]
                gh += v * gz
                nv = dec * v + ha * gz
                theta[i] = nv
                t_acc += nv * nv
            acc[(a0 + a) * lanes + s] = gh
        acc[tt0 * lanes + s] += t_acc


@jit_inline
def _backprop_rows(theta, off, fo, a0, rows, b0, width, sig, acc, first, lanes):
    """g_h[a] (+)= Σ_b V[a, b] g_z[b] for rows a0 … a0+rows-1 (no update)."""
    for s in range(lanes):
        for a in range(rows):
            gh = 0.0 if first else acc[(a0 + a) * lanes + s]
            for b in range(width):
                gh += theta[_u((off + (a0 + a) * fo + b0 + b) * lanes + s)] \
                    * sig[(b0 + b) * lanes + s]
            acc[(a0 + a) * lanes + s] = gh


@jit_inline
def _backprop_update_matrix(theta, off, fi, fo, sig, hs0, dec0, acc, tt0, gradient_layout,
                            n_chunks, chunk, rest, n_row_passes, row_rest, lanes):
    """Backward signal g_h = V g_z of the current V, fused with V ← decay·V + hs ⊗ g_z.

    ``hs[a, s]`` = dt·γ·(input a of this matrix). The sums over b run in order from 0.0,
    exactly as in the per-run kernel. ``gradient_layout`` 1 writes the update block
    transposed (the authors' wiring), which lands on other weights than the ones read and
    so takes a second pass. Called with compile-time constant sizes.
    """
    if gradient_layout == 0:
        for rp in range(n_row_passes + (1 if row_rest > 0 else 0)):
            a0 = rp * _ROWS_PER_PASS
            if rp < n_row_passes:
                for c in range(n_chunks):
                    _fused_rows(theta, off, fo, a0, _ROWS_PER_PASS, c * chunk, chunk, sig,
                                hs0, dec0, acc, tt0, c == 0, lanes)
                if rest > 0:
                    _fused_rows(theta, off, fo, a0, _ROWS_PER_PASS, n_chunks * chunk, rest,
                                sig, hs0, dec0, acc, tt0, False, lanes)
            else:
                for c in range(n_chunks):
                    _fused_rows(theta, off, fo, a0, row_rest, c * chunk, chunk, sig, hs0,
                                dec0, acc, tt0, c == 0, lanes)
                if rest > 0:
                    _fused_rows(theta, off, fo, a0, row_rest, n_chunks * chunk, rest, sig,
                                hs0, dec0, acc, tt0, False, lanes)
        return
    for a in range(fi):
        for c in range(n_chunks):
            _backprop_rows(theta, off, fo, a, 1, c * chunk, chunk, sig, acc, c == 0, lanes)
        if rest > 0:
            _backprop_rows(theta, off, fo, a, 1, n_chunks * chunk, rest, sig, acc, False,
                           lanes)
    for a in range(fi):
        for b in range(fo):
            k = off + b * fi + a
            for s in range(lanes):
                nv = sig[dec0 * lanes + s] * theta[_u(k * lanes + s)] \
                    + sig[(hs0 + a) * lanes + s] * sig[b * lanes + s]
                theta[_u(k * lanes + s)] = nv
                acc[tt0 * lanes + s] += nv * nv


@jit
def _start_lane(s, run, theta0, x0, theta, x, sums, lane_step, lane_run, lanes):
    """Put run ``run`` (its initial weights and state, zero sums) into lane ``s``.

    ``run = -1`` leaves the lane idle, with zero weights: it keeps stepping with the others
    (the loops run over all lanes) but is never written out.
    """
    lane_run[s] = run
    lane_step[s] = 0
    for c in range(5):
        sums[c * lanes + s] = 0.0
    for j in range(x0.shape[0]):
        x[j * lanes + s] = x0[j]
    for k in range(theta0.shape[1]):
        theta[k * lanes + s] = theta0[run, k] if run >= 0 else 0.0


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
    # (count, chunk, rest) of the unrolled loops, for loops over n and over w entries
    NC_N, CH_N, R_N = _chunking(N, _CHUNK)
    NC_W, CH_W, R_W = _chunking(W, _CHUNK)
    RP_N, RR_N = N // _ROWS_PER_PASS, N % _ROWS_PER_PASS
    RP_W, RR_W = W // _ROWS_PER_PASS, W % _ROWS_PER_PASS
    N6 = 6 * N
    BIG = max(N, W)
    HS0 = BIG  # sig rows: g_z [0, BIG), hs [BIG, 2 BIG), decay 2 BIG
    DEC0 = 2 * BIG
    TT0 = BIG  # acc rows: g_h [0, BIG), ‖θ̂‖² BIG

    @jit
    def batch_kernel(A, x0, omega, theta0, fan_in, fan_out, offset, block_start, shortcut,
                     act_offset, dt, n_steps, sigma_e, sigma_s, gamma, adaptation,
                     sigma_theta, gradient_layout, q, r, metrics):
        """Simulate every row of ``theta0`` (B, P); write ``metrics[b]`` for each run b.

        Columns of ``metrics`` are :data:`~resnet_mc.kernels.closed_loop.METRIC_FIELDS`;
        arguments as in :func:`~resnet_mc.kernels.closed_loop.run_kernel`. ``fan_in`` and
        ``fan_out`` must follow the n×w, w×w, w×n pattern the kernel was built for.
        Every per-lane array is flat, row-major (row, lane), so that row distances are
        compile-time multiples of the lane count.
        """
        n_runs = theta0.shape[0]
        n_weights = theta0.shape[1]
        n_blocks = block_start.shape[0] - 1
        xd_tab, xd_dot_tab = reference_table(omega, dt, n_steps)
        theta = np.zeros(n_weights * L)
        x = np.zeros(N * L)
        e = np.zeros(N * L)
        xd = np.zeros(N * L)
        xd_dot = np.zeros(N * L)
        u = np.zeros(N * L)
        phi = np.zeros(N * L)
        f = np.zeros(N * L)
        y = np.zeros(N6 * L)
        acts = np.zeros(act_offset[act_offset.shape[0] - 1] * L)
        zbuf = np.zeros(BIG * L)
        g_out = np.zeros(N * L)
        sig = np.zeros((2 * BIG + 1) * L)
        acc = np.zeros((BIG + 1) * L)
        sums = np.zeros(5 * L)  # per lane: Σ(q‖e‖²+r‖u‖²), Σ‖e‖², Σ‖f̃‖², Σ‖u‖², tail max
        ee = np.zeros(L)
        uu = np.zeros(L)
        ff = np.zeros(L)
        xx = np.zeros(L)
        lane_step = np.zeros(L, dtype=np.int64)  # steps taken by the lane's run
        lane_run = np.full(L, -1, dtype=np.int64)  # -1: idle
        step = dt * gamma
        for s in range(L):
            sig[DEC0 * L + s] = 1.0
        # ---- fill the lanes ----
        for s in range(L):
            _start_lane(s, s if s < n_runs else -1, theta0, x0, theta, x, sums, lane_step,
                        lane_run, L)
        next_run = min(L, n_runs)
        live = next_run
        while live > 0:
            # ---- reference, tracking error ----
            for s in range(L):
                ee[s] = 0.0
                uu[s] = 0.0
                ff[s] = 0.0
            for s in range(L):  # gather each lane's x_d(t), ẋ_d(t)
                row = lane_step[s]
                for j in range(N):
                    xd[j * L + s] = xd_tab[row, j]
                    xd_dot[j * L + s] = xd_dot_tab[row, j]
            for j in range(N):
                for s in range(L):
                    ej = x[j * L + s] - xd[j * L + s]
                    e[j * L + s] = ej
                    ee[s] += ej * ej
            # ---- forward pass Φ(x; θ) ----
            for i in range(N * L):
                phi[i] = 0.0 if n_blocks == 0 else x[i]
            for p in range(n_blocks):
                first = block_start[p]
                last = block_start[p + 1] - 1
                a0 = act_offset[first] * L
                for i in range(N * L):
                    acts[_u(a0 + i)] = phi[i]
                for m in range(first, last + 1):
                    if m == first:  # n x w
                        _forward_matrix(theta, offset[m], W, acts, act_offset[m], zbuf,
                                        NC_N, CH_N, R_N, L)
                    elif m < last:  # w x w
                        _forward_matrix(theta, offset[m], W, acts, act_offset[m], zbuf,
                                        NC_W, CH_W, R_W, L)
                    else:  # w x n
                        _forward_matrix(theta, offset[m], N, acts, act_offset[m], zbuf,
                                        NC_W, CH_W, R_W, L)
                    if m < last:  # hidden layer: φ = tanh(Vᵀ h)
                        z0 = act_offset[m + 1] * L
                        for i in range(W * L):
                            acts[_u(z0 + i)] = elementary.tanh(zbuf[i])
                if shortcut:
                    for i in range(N * L):
                        phi[i] += zbuf[i]
                else:
                    for i in range(N * L):
                        phi[i] = zbuf[i]
            # ---- plant f = A y(x) ----
            for i in range(N * L):
                xj = x[i]
                y[i] = xj
                y[N * L + i] = elementary.tanh(xj)
                y[2 * N * L + i] = elementary.sin(xj)
                y[3 * N * L + i] = elementary.sech(xj)
                y[4 * N * L + i] = xj * xj
                y[5 * N * L + i] = xj * xj * xj
            for j in range(N):
                for s in range(L):
                    f[j * L + s] = 0.0
                for k in range(N6):
                    ajk = A[j, k]
                    for s in range(L):
                        f[j * L + s] += ajk * y[k * L + s]
            # ---- control law and running sums ----
            for j in range(N):
                for s in range(L):
                    ej = e[j * L + s]
                    sg = 1.0 if ej > 0.0 else (-1.0 if ej < 0.0 else 0.0)
                    uj = xd_dot[j * L + s] - phi[j * L + s] - sigma_e * ej - sigma_s * sg
                    u[j * L + s] = uj
                    uu[s] += uj * uj
                    ft = f[j * L + s] - phi[j * L + s]
                    ff[s] += ft * ft
            for s in range(L):
                sums[s] += q * ee[s] + r * uu[s]
                sums[L + s] += ee[s]
                sums[2 * L + s] += ff[s]
                sums[3 * L + s] += uu[s]
                if 2 * lane_step[s] >= n_steps:
                    sums[4 * L + s] = max(sums[4 * L + s], math.sqrt(ee[s]))
            # ---- adaptation law: reverse pass fused with the update ----
            if adaptation == 1:
                for s in range(L):
                    sig[DEC0 * L + s] = 1.0 - dt * sigma_theta * math.sqrt(ee[s])
            elif adaptation == 2:
                for s in range(L):
                    sig[DEC0 * L + s] = 1.0 - dt * sigma_theta
            for s in range(L):
                acc[TT0 * L + s] = 0.0
            for i in range(N * L):
                g_out[i] = e[i]
            for p in range(n_blocks - 1, -1, -1):
                first = block_start[p]
                last = block_start[p + 1] - 1
                for i in range(N * L):
                    sig[i] = g_out[i]  # g_z of the block's last matrix
                for m in range(last, first - 1, -1):
                    h0 = act_offset[m] * L
                    fi = fan_in[m]
                    for i in range(fi * L):
                        sig[HS0 * L + i] = step * acts[_u(h0 + i)]
                    if m == first:  # n x w
                        _backprop_update_matrix(theta, offset[m], N, W, sig, HS0, DEC0, acc,
                                                TT0, gradient_layout, NC_W, CH_W, R_W, RP_N,
                                                RR_N, L)
                    elif m < last:  # w x w
                        _backprop_update_matrix(theta, offset[m], W, W, sig, HS0, DEC0, acc,
                                                TT0, gradient_layout, NC_W, CH_W, R_W, RP_W,
                                                RR_W, L)
                    else:  # w x n
                        _backprop_update_matrix(theta, offset[m], W, N, sig, HS0, DEC0, acc,
                                                TT0, gradient_layout, NC_N, CH_N, R_N, RP_W,
                                                RR_W, L)
                    if m > first:  # through the tanh that made this matrix's input
                        for i in range(fi * L):
                            h = acts[_u(h0 + i)]
                            sig[i] = acc[i] * (1.0 - h * h)
                if shortcut:
                    for i in range(N * L):
                        g_out[i] += acc[i]
                else:
                    for i in range(N * L):
                        g_out[i] = acc[i]
            # ---- Euler step of the plant ----
            for s in range(L):
                xx[s] = 0.0
            for j in range(N):
                for s in range(L):
                    xj = x[j * L + s] + dt * (f[j * L + s] + u[j * L + s])
                    x[j * L + s] = xj
                    xx[s] += xj * xj
            # ---- per lane: escaped, finished, or go on; refill from the queue ----
            for s in range(L):
                i = lane_step[s]  # the step just taken
                escaped = not (math.sqrt(xx[s]) <= ESCAPE_NORM
                               and math.sqrt(acc[TT0 * L + s]) <= ESCAPE_NORM)
                if lane_run[s] < 0:
                    done = escaped  # idle lane: only keep its dummy state bounded
                elif escaped:
                    write_diverged(metrics, lane_run[s], i + 1, dt)
                    done = True
                elif i + 1 == n_steps:
                    eT = 0.0
                    for j in range(N):
                        ej = x[j * L + s] - xd_tab[n_steps, j]
                        eT += ej * ej
                    write_finished(metrics, lane_run[s], n_steps, dt, sums[s], sums[L + s],
                                   sums[2 * L + s], sums[3 * L + s], math.sqrt(eT),
                                   sums[4 * L + s])
                    done = True
                else:
                    lane_step[s] = i + 1
                    done = False
                if done:
                    if lane_run[s] >= 0:
                        live -= 1
                    if next_run < n_runs:
                        _start_lane(s, next_run, theta0, x0, theta, x, sums, lane_step,
                                    lane_run, L)
                        next_run += 1
                        live += 1
                    else:
                        _start_lane(s, -1, theta0, x0, theta, x, sums, lane_step, lane_run, L)

    return batch_kernel
