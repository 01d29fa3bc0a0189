"""The batched closed loop: many Monte Carlo runs of one plant advanced together.

Same equations and metrics as :mod:`resnet_mc.kernels.closed_loop` (see its docstring),
laid out for SIMD: every per-run quantity is an array whose *last*, contiguous axis is the
lane (one run per lane), so each matrix–vector product, tanh and weight update is one
vector operation across runs.

How it is made fast
-------------------
- The kernel is built per (n, w, lanes) with those sizes as compile-time constants
  (:func:`batch_kernel_for`): the loops over a matrix's rows and columns are unrolled in
  chunks and the loop over lanes has a constant trip count. The helpers that receive the
  sizes (one matrix's forward product, one matrix's backward/update pass, the reverse pass)
  are plain jit functions, compiled once per distinct set of constant arguments; only the
  innermost chunk loops are inlined at Numba IR level. (Inlining the helpers themselves
  gave the same machine code but made Numba deep-copy their IR into every call site:
  ≈ 50 s instead of ≈ 10 s to compile one kernel.)
- Every per-lane array is flat, (row, lane) row-major, indexed with unsigned integers: row
  distances are then compile-time multiples of the lane count and no negative-index
  wrap-around hides the address pattern, so LLVM can prove that the rows of θ it streams
  through do not overlap and vectorizes nearly every loop (checked with its remarks).
- The backward signal g_h = V g_z and the weight update are one pass over θ (a few rows at
  a time, few enough for LLVM's runtime alias checks), after the forward pass's read: θ is
  streamed twice per step, the minimum for a forward then a reverse pass. With the plain
  gradient law the exact product 1·θ̂ is skipped.
- ‖θ̂‖ (the divergence test) is not summed every step: each lane carries a rigorous upper
  bound, |decay|·bound + ‖Δθ̂‖ with ‖Δθ̂‖² = Σ over matrices of ‖hs‖²‖g_z‖² (each update is
  the outer product hs ⊗ g_z), widened for rounding. Only a bound near the threshold costs
  the exact sum, taken in the per-run kernel's order, so both kernels stop every run at
  the same step.
- Lane arrays start on 64-byte boundaries, so that no 512-bit load splits a cache line
  (:mod:`resnet_mc.kernels._numba_target` lets LLVM use 512-bit vectors where the CPU has them).
- Work queue: a lane whose run finishes or escapes takes the next run of the batch at once,
  so lanes never idle while runs are left (diverging architectures cost only the steps they
  actually take). Lanes therefore sit at different times; the reference x_d(t_i), ẋ_d(t_i)
  shared by all runs is tabulated once per call and gathered per lane.
- tanh, sin and sech are :mod:`~resnet_mc.kernels.elementary`'s vectorizable versions.

Every lane performs exactly the floating-point operations of the per-run kernel in the same
order, so the two agree bit for bit (tested).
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
#: Lane arrays start on a multiple of this many doubles (64 bytes).
_ALIGN_DOUBLES = 8
#: Outputs of a matrix–vector product computed together in the forward pass.
_COLS_PER_PASS = 2
#: Factor covering the rounding in one step's update of θ̂ and in its bound (relative
#: errors of order (width + 3)·2⁻⁵³, far below 1e-12 for any width this package builds).
_BOUND_GROWTH = 1.0 + 1e-12
#: A bound of ‖θ̂‖ below this proves that the exact sum of squares is below ESCAPE_NORM²,
#: whatever its rounding (relative n_weights·2⁻⁵³ < 1e-9).
_SURELY_INSIDE = ESCAPE_NORM * (1.0 - 1e-9)


@jit
def _u(index):
    """An index as uint64: Numba adds no negative-index wrap-around to unsigned indices,
    which keeps the address an affine function of the lane for LLVM's vectorizer."""
    return np.uint64(index)


@jit_inline
def _drift_chunk(A, j, k0, width, y, f, first, lanes):
    """f[j, :] (+)= Σ_{k0 ≤ k < k0 + width} A[j, k] y[k, :]: the plant's f = A y(x), in the
    per-run kernel's order."""
    for s in range(lanes):
        acc = 0.0 if first else f[_u(j * lanes + s)]
        for k in range(width):
            acc += A[j, k0 + k] * y[_u((k0 + k) * lanes + s)]
        f[_u(j * lanes + s)] = acc


@jit_inline
def _matvec_block(theta, off, fo, b0, cols, acts, h0, a0, width, zbuf, first, lanes):
    """zbuf[b, :] (+)= Σ_{a0 ≤ a < a0 + width} V[a, b] acts[h0 + a, :] for b0 ≤ b < b0 + cols.

    Lanes outermost: each lane's inputs are loaded once for ``cols`` outputs, whose partial
    sums stay in registers. Flat arrays, lane-contiguous.
    """
    for s in range(lanes):
        for b in range(cols):
            acc = 0.0 if first else zbuf[_u((b0 + b) * lanes + s)]
            for a in range(width):
                acc += theta[_u((off + (a0 + a) * fo + b0 + b) * lanes + s)] \
                    * acts[_u((h0 + a0 + a) * lanes + s)]
            zbuf[_u((b0 + b) * lanes + s)] = acc


@jit_inline
def _forward_columns(theta, off, fo, b0, cols, acts, h0, zbuf, n_chunks, chunk, rest, lanes):
    """Columns b0 … b0+cols-1 of the product, the sum over a in chunks, in order from 0.0."""
    for c in range(n_chunks):
        _matvec_block(theta, off, fo, b0, cols, acts, h0, c * chunk, chunk, zbuf, c == 0,
                      lanes)
    if rest > 0:
        _matvec_block(theta, off, fo, b0, cols, acts, h0, n_chunks * chunk, rest, zbuf, False,
                      lanes)


@jit
def _forward_matrix(theta, off, fo, acts, h0, zbuf, n_chunks, chunk, rest, n_col_blocks,
                    col_rest, lanes):
    """zbuf[b, s] = Σ_a V[a, b] acts[h0 + a, s] (a in order from 0.0) for b < fo.

    Called with compile-time constant sizes so the chunk loops are unrolled.
    """
    for cb in range(n_col_blocks):
        _forward_columns(theta, off, fo, cb * _COLS_PER_PASS, _COLS_PER_PASS, acts, h0, zbuf,
                         n_chunks, chunk, rest, lanes)
    if col_rest > 0:
        _forward_columns(theta, off, fo, n_col_blocks * _COLS_PER_PASS, col_rest, acts, h0,
                         zbuf, n_chunks, chunk, rest, lanes)


@jit_inline
def _fused_rows(theta, off, fo, a0, rows, b0, width, sig, hs0, dec0, acc, first, unit_decay,
                lanes):
    """For rows a0 … a0+rows-1 and columns b0 … b0+width-1 of the matrix at ``off``:

    g_h[a] (+)= Σ_b V[a, b] g_z[b] with the current V, then V[a, b] ← decay·V + hs[a]·g_z[b]
    (``unit_decay``: decay = 1, whose product 1·V = V is exact and skipped). ``sig`` holds
    g_z (rows 0…), hs (rows hs0…) and the decay (row dec0); ``acc`` holds g_h (rows 0…).
    Flat arrays, lane-contiguous.
    """
    for s in range(lanes):
        dec = sig[_u(dec0 * lanes + s)]
        for a in range(rows):
            gh = 0.0 if first else acc[_u((a0 + a) * lanes + s)]
            ha = sig[_u((hs0 + a0 + a) * lanes + s)]
            for b in range(width):
                i = _u((off + (a0 + a) * fo + b0 + b) * lanes + s)
                v = theta[i]
                gz = sig[_u((b0 + b) * lanes + s)]
                gh += v * gz
                if unit_decay:
                    theta[i] = v + ha * gz
                else:
                    theta[i] = dec * v + ha * gz
            acc[_u((a0 + a) * lanes + s)] = gh


@jit_inline
def _backprop_rows(theta, off, fo, a0, rows, b0, width, sig, acc, first, lanes):
    """g_h[a] (+)= Σ_b V[a, b] g_z[b] for rows a0 … a0+rows-1 (no update)."""
    for s in range(lanes):
        for a in range(rows):
            gh = 0.0 if first else acc[_u((a0 + a) * lanes + s)]
            for b in range(width):
                gh += theta[_u((off + (a0 + a) * fo + b0 + b) * lanes + s)] \
                    * sig[_u((b0 + b) * lanes + s)]
            acc[_u((a0 + a) * lanes + s)] = gh


@jit_inline
def _update_norm_squared(fi, fo, sig, hs0, acc, dd0, lanes):
    """acc[dd0] += ‖hs‖²·‖g_z‖², the squared Frobenius norm of this matrix's update hs ⊗ g_z.

    Summed over the matrices it is ‖Δθ̂‖², which bounds how far ‖θ̂‖ can move in one step
    (see the divergence test in :func:`batch_kernel_for`).
    """
    for s in range(lanes):
        hh = 0.0
        for a in range(fi):
            h = sig[_u((hs0 + a) * lanes + s)]
            hh += h * h
        gg = 0.0
        for b in range(fo):
            g = sig[_u(b * lanes + s)]
            gg += g * g
        acc[_u(dd0 * lanes + s)] += hh * gg


@jit
def _backprop_update_matrix(theta, off, fi, fo, sig, hs0, dec0, acc, dd0, gradient_layout,
                            unit_decay, n_chunks, chunk, rest, n_row_passes, row_rest, lanes):
    """Backward signal g_h = V g_z of the current V, fused with V ← decay·V + hs ⊗ g_z.

    ``hs[a, s]`` = dt·γ·(input a of this matrix). The sums over b run in order from 0.0,
    exactly as in the per-run kernel. ``gradient_layout`` 1 writes the update block
    transposed (the authors' wiring), which lands on other weights than the ones read and
    so takes a second pass. Adds ‖hs‖²‖g_z‖² to ``acc[dd0]``. Called with compile-time
    constant sizes.
    """
    _update_norm_squared(fi, fo, sig, hs0, acc, dd0, lanes)
    if gradient_layout == 0:
        for rp in range(n_row_passes + (1 if row_rest > 0 else 0)):
            a0 = rp * _ROWS_PER_PASS
            if rp < n_row_passes:  # two copies, so that the row count is a constant
                for c in range(n_chunks):
                    _fused_rows(theta, off, fo, a0, _ROWS_PER_PASS, c * chunk, chunk, sig,
                                hs0, dec0, acc, c == 0, unit_decay, lanes)
                if rest > 0:
                    _fused_rows(theta, off, fo, a0, _ROWS_PER_PASS, n_chunks * chunk, rest,
                                sig, hs0, dec0, acc, False, unit_decay, lanes)
            else:
                for c in range(n_chunks):
                    _fused_rows(theta, off, fo, a0, row_rest, c * chunk, chunk, sig, hs0,
                                dec0, acc, c == 0, unit_decay, lanes)
                if rest > 0:
                    _fused_rows(theta, off, fo, a0, row_rest, n_chunks * chunk, rest, sig,
                                hs0, dec0, acc, False, unit_decay, lanes)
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
                theta[_u(k * lanes + s)] = sig[_u(dec0 * lanes + s)] * theta[_u(k * lanes + s)] \
                    + sig[_u((hs0 + a) * lanes + s)] * sig[_u(b * lanes + s)]


@jit
def _zeros_aligned(size):
    """np.zeros(size) starting on a 64-byte boundary (a cache line; Numba aligns to 32).

    A lane row of 8 doubles then never straddles two cache lines, which matters for
    512-bit loads and stores.
    """
    buf = np.zeros(size + _ALIGN_DOUBLES)
    first = ((-buf.ctypes.data) % (8 * _ALIGN_DOUBLES)) // 8
    return buf[first:first + size]


@jit
def _start_lane(s, run, theta0, x0, theta, x, sums, lane_step, lane_run, theta_bound,
                lanes):
    """Put run ``run`` (its initial weights and state, zero sums) into lane ``s``.

    ``run = -1`` leaves the lane idle, with zero weights: it keeps stepping with the others
    (the loops run over all lanes) but is never written out.
    """
    lane_run[s] = run
    lane_step[s] = 0
    theta_bound[s] = np.inf  # no bound yet: the first step computes ‖θ̂‖ itself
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


@jit
def _reverse_pass(theta, acts, e, g_out, sig, acc, fan_in, offset, block_start, shortcut,
                  act_offset, step, gradient_layout, unit_decay, N, W, L, HS0, DEC0, DD0,
                  NC_N, CH_N, R_N, NC_W, CH_W, R_W, RP_N, RR_N, RP_W, RR_W):
    """θ̂ ← decay·θ̂ + dt·γ·Φ′ᵀe for every lane, as one reverse pass over the network.

    Leaves ‖Δθ̂‖² in ``acc[DD0]`` (zeroed by the caller). ``unit_decay`` (a constant at
    each call site) drops the exact product 1·θ̂ of the plain gradient law. The trailing
    arguments are the kernel's compile-time sizes (module level, not a closure of
    :func:`_make_batch_kernel`: a jitted closure would change the kernel's cache key in
    every process, and Numba's cache would never hit).
    """
    n_blocks = block_start.shape[0] - 1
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
                                        DD0, gradient_layout, unit_decay, NC_W, CH_W,
                                        R_W, RP_N, RR_N, L)
            elif m < last:  # w x w
                _backprop_update_matrix(theta, offset[m], W, W, sig, HS0, DEC0, acc,
                                        DD0, gradient_layout, unit_decay, NC_W, CH_W,
                                        R_W, RP_W, RR_W, L)
            else:  # w x n
                _backprop_update_matrix(theta, offset[m], W, N, sig, HS0, DEC0, acc,
                                        DD0, gradient_layout, unit_decay, NC_N, CH_N,
                                        R_N, RP_W, RR_W, L)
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
    CP_N, CR_N = N // _COLS_PER_PASS, N % _COLS_PER_PASS
    CP_W, CR_W = W // _COLS_PER_PASS, W % _COLS_PER_PASS
    N6 = 6 * N
    NC_Y, CH_Y, R_Y = _chunking(N6, _CHUNK)
    BIG = max(N, W)
    HS0 = BIG  # sig rows: g_z [0, BIG), hs [BIG, 2 BIG), decay 2 BIG
    DEC0 = 2 * BIG
    DD0 = BIG  # acc rows: g_h [0, BIG), ‖Δθ̂‖² BIG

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
        theta = _zeros_aligned(n_weights * L)
        x = _zeros_aligned(N * L)
        e = _zeros_aligned(N * L)
        xd = _zeros_aligned(N * L)
        xd_dot = _zeros_aligned(N * L)
        u = _zeros_aligned(N * L)
        phi = _zeros_aligned(N * L)
        f = _zeros_aligned(N * L)
        y = _zeros_aligned(N6 * L)
        acts = _zeros_aligned(act_offset[act_offset.shape[0] - 1] * L)
        zbuf = _zeros_aligned(BIG * L)
        g_out = _zeros_aligned(N * L)
        sig = _zeros_aligned((2 * BIG + 1) * L)
        acc = _zeros_aligned((BIG + 1) * L)
        sums = np.zeros(5 * L)  # per lane: Σ(q‖e‖²+r‖u‖²), Σ‖e‖², Σ‖f̃‖², Σ‖u‖², tail max
        ee = np.zeros(L)
        uu = np.zeros(L)
        ff = np.zeros(L)
        xx = np.zeros(L)
        lane_step = np.zeros(L, dtype=np.int64)  # steps taken by the lane's run
        lane_run = np.full(L, -1, dtype=np.int64)  # -1: idle
        theta_bound = np.zeros(L)  # per lane: an upper bound of ‖θ̂‖ (see below)
        step = dt * gamma
        for s in range(L):
            sig[DEC0 * L + s] = 1.0
        # ---- fill the lanes ----
        for s in range(L):
            _start_lane(s, s if s < n_runs else -1, theta0, x0, theta, x, sums, lane_step,
                        lane_run, theta_bound, L)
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
                                        NC_N, CH_N, R_N, CP_W, CR_W, L)
                    elif m < last:  # w x w
                        _forward_matrix(theta, offset[m], W, acts, act_offset[m], zbuf,
                                        NC_W, CH_W, R_W, CP_W, CR_W, L)
                    else:  # w x n
                        _forward_matrix(theta, offset[m], N, acts, act_offset[m], zbuf,
                                        NC_W, CH_W, R_W, CP_N, CR_N, L)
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
                for c in range(NC_Y):
                    _drift_chunk(A, j, c * CH_Y, CH_Y, y, f, c == 0, L)
                if R_Y > 0:
                    _drift_chunk(A, j, NC_Y * CH_Y, R_Y, y, f, False, L)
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
                acc[DD0 * L + s] = 0.0
            if adaptation == 0:  # two call sites, so that unit_decay is a constant
                _reverse_pass(theta, acts, e, g_out, sig, acc, fan_in, offset, block_start,
                              shortcut, act_offset, step, gradient_layout, True, N, W, L,
                              HS0, DEC0, DD0, NC_N, CH_N, R_N, NC_W, CH_W, R_W, RP_N, RR_N,
                              RP_W, RR_W)
            else:
                _reverse_pass(theta, acts, e, g_out, sig, acc, fan_in, offset, block_start,
                              shortcut, act_offset, step, gradient_layout, False, N, W, L,
                              HS0, DEC0, DD0, NC_N, CH_N, R_N, NC_W, CH_W, R_W, RP_N, RR_N,
                              RP_W, RR_W)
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
                # ‖θ̂‖ ≤ |decay|·(bound before) + ‖Δθ̂‖, rounding included (_BOUND_GROWTH);
                # only a bound near the threshold costs the exact sum, taken over θ̂ in
                # the per-run kernel's order, so both decide alike to the last bit
                bound = (abs(sig[DEC0 * L + s]) * theta_bound[s]
                         + math.sqrt(acc[DD0 * L + s])) * _BOUND_GROWTH
                if not bound <= _SURELY_INSIDE:
                    tt = 0.0
                    for k in range(n_weights):
                        tk = theta[_u(k * L + s)]
                        tt += tk * tk
                    bound = math.sqrt(tt)
                theta_bound[s] = bound
                escaped = not (math.sqrt(xx[s]) <= ESCAPE_NORM and bound <= ESCAPE_NORM)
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
                                    lane_run, theta_bound, L)
                        next_run += 1
                        live += 1
                    else:
                        _start_lane(s, -1, theta0, x0, theta, x, sums, lane_step, lane_run,
                                    theta_bound, L)

    return batch_kernel
