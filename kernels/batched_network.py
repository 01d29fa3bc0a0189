"""The network across lanes: the batched kernel's forward pass and its fused reverse pass.

Same equations as the per-run kernels of :mod:`~resnet_mc.kernels.network`, for every lane
of :mod:`~resnet_mc.kernels.batched` at once (lane arrays: :mod:`~resnet_mc.kernels._lanes`)
and in the per-run kernel's order of operations, so that both agree bit for bit:

- :func:`forward_pass`: Φ(x; θ̂) (eq:varphi_pj, eq:ResNet1_arch, eq:eta_p_recursion), keeping
  every matrix's input φ_{p,j} (η_p for a block's first matrix) for the reverse pass;
- :func:`reverse_pass`: θ̂ ← decay·θ̂ + dt·γ·Φ′ᵀe, the Euler step of the adaptation law
  (eq:adaptation_law) with Φ′ (eq:Phi_prime … eq:Phi_pj) applied as a vector–Jacobian
  product, each matrix's backward signal g_φ = V g_z fused with its update
  V ← decay·V + dt·γ·φ ⊗ g_z in one pass over θ̂.

Arguments: the network as ``layout_arrays = (fan_in, fan_out, offset, block_start,
act_offset)`` (:attr:`~resnet_mc.kernels.layout.NetworkLayout.arrays`), ``shortcut`` and the
activation's code (:mod:`~resnet_mc.kernels.activation`); the lanes' scratch as ``work``
(:func:`work_arrays`). Sizes — n, the hidden width w, the
lane count, a matrix's fan-in and fan-out — are separate scalar arguments, compile-time
constants at every call (:mod:`~resnet_mc.kernels._jit`): every matrix of a block is n×w
(its first), w×w or w×n (its last), and each helper gets the loop counts it unrolls from
them. ``work`` packs the reverse pass's per-matrix signals in two arrays of
``signal_rows = max(n, w)``-row blocks: ``backprop_in`` holds g_z (rows 0 …), dt·γ·φ (rows
``signal_rows`` …) and the decay (row ``2 signal_rows``); ``backprop_out`` holds g_φ (rows
0 …) and ‖Δθ̂‖² (row ``signal_rows``).
"""

from __future__ import annotations

from resnet_mc.kernels import elementary
from resnet_mc.kernels._jit import jit, jit_inline
from resnet_mc.kernels._lanes import chunks, u64, zeros_aligned
from resnet_mc.kernels.activation import TANH, activate

#: Rows of a weight matrix handled by one pass of the fused backward/update loop. Kept small
#: so that the loop touches few enough distinct rows of θ for LLVM's runtime alias checks.
_ROWS_PER_PASS = 2
#: Outputs of a matrix–vector product computed together in the forward pass.
_COLS_PER_PASS = 2


@jit_inline
def work_arrays(n_layer_inputs, n, signal_rows, lanes):
    """The lanes' scratch of both passes: ``(layer_inputs, matrix_output, grad_block_out,
    backprop_in, backprop_out)``.

    ``layer_inputs`` (``n_layer_inputs`` = ``act_offset[M]`` rows) holds every matrix's
    input φ_{p,j}; ``matrix_output`` the product Vᵀφ of the current matrix;
    ``grad_block_out`` the gradient of eᵀΦ with respect to the current block's output;
    ``backprop_in`` and ``backprop_out`` are packed as the module docstring says. Inlined
    into the kernel, like :func:`forward_pass`.
    """
    return (zeros_aligned(n_layer_inputs * lanes), zeros_aligned(signal_rows * lanes),
            zeros_aligned(n * lanes), zeros_aligned((2 * signal_rows + 1) * lanes),
            zeros_aligned((signal_rows + 1) * lanes))


# ---- forward: Vᵀφ of one matrix ----


@jit_inline
def _matvec_block(theta, offset, fan_out, col0, n_cols, layer_inputs, input_row, row0, n_rows,
                  matrix_output, first, lanes):
    """out[b, :] (+)= Σ_{row0 ≤ a < row0 + n_rows} V[a, b] φ[a, :] for col0 ≤ b < col0 + n_cols.

    φ is ``layer_inputs`` from row ``input_row``, out is ``matrix_output``. Lanes outermost:
    each lane's inputs are loaded once for ``n_cols`` outputs, whose partial sums stay in
    registers.
    """
    for s in range(lanes):
        for b in range(n_cols):
            acc = 0.0 if first else matrix_output[u64((col0 + b) * lanes + s)]
            for a in range(n_rows):
                acc += theta[u64((offset + (row0 + a) * fan_out + col0 + b) * lanes + s)] \
                    * layer_inputs[u64((input_row + row0 + a) * lanes + s)]
            matrix_output[u64((col0 + b) * lanes + s)] = acc


@jit_inline
def _forward_columns(theta, offset, fan_in, fan_out, col0, n_cols, layer_inputs, input_row,
                     matrix_output, lanes):
    """Outputs col0 … col0+n_cols-1 of the product, the sum over a in chunks from 0.0."""
    n_chunks, chunk, rest = chunks(fan_in)
    for c in range(n_chunks):
        _matvec_block(theta, offset, fan_out, col0, n_cols, layer_inputs, input_row, c * chunk,
                      chunk, matrix_output, c == 0, lanes)
    if rest > 0:
        _matvec_block(theta, offset, fan_out, col0, n_cols, layer_inputs, input_row,
                      n_chunks * chunk, rest, matrix_output, False, lanes)


@jit_inline
def _tanh_columns(matrix_output, col0, n_cols, layer_inputs, tanh_row, lanes):
    """φ = tanh of outputs col0 … col0+n_cols-1 into ``layer_inputs`` from row ``tanh_row``."""
    for i in range(col0 * lanes, (col0 + n_cols) * lanes):
        layer_inputs[u64(tanh_row * lanes + i)] = elementary.tanh(matrix_output[u64(i)])


@jit
def forward_matrix(theta, offset, fan_in, fan_out, layer_inputs, input_row, matrix_output,
                   tanh_row, lanes):
    """matrix_output[b, s] = Σ_a V[a, b] φ[a, s] (a in order from 0.0) for b < fan_out.

    V is the fan_in × fan_out matrix at ``theta[offset …]`` (C order, one value per lane),
    φ the rows of ``layer_inputs`` from ``input_row``. With ``tanh_row`` ≥ 0 (a hidden
    layer of tanh) the outputs' tanh go to ``layer_inputs`` from that row, each pass of
    columns right after its products, so that the tanh overlap the next columns' loads of
    θ̂. Called with compile-time constant sizes, so the chunk loops are unrolled.
    """
    n_col_passes = fan_out // _COLS_PER_PASS
    for cp in range(n_col_passes):
        _forward_columns(theta, offset, fan_in, fan_out, cp * _COLS_PER_PASS, _COLS_PER_PASS,
                         layer_inputs, input_row, matrix_output, lanes)
        if tanh_row >= 0:
            _tanh_columns(matrix_output, cp * _COLS_PER_PASS, _COLS_PER_PASS, layer_inputs,
                          tanh_row, lanes)
    if fan_out % _COLS_PER_PASS > 0:
        _forward_columns(theta, offset, fan_in, fan_out, n_col_passes * _COLS_PER_PASS,
                         fan_out % _COLS_PER_PASS, layer_inputs, input_row, matrix_output,
                         lanes)
        if tanh_row >= 0:
            _tanh_columns(matrix_output, n_col_passes * _COLS_PER_PASS,
                          fan_out % _COLS_PER_PASS, layer_inputs, tanh_row, lanes)


@jit_inline
def forward_pass(theta, x, phi, work, layer_slopes, layout_arrays, shortcut, activation, n, w,
                 lanes):
    """phi = Φ(x; θ̂) for every lane, the inputs of every matrix kept in ``work``.

    Block p: φ_{p,0} = η_p, φ_{p,j+1} = φ(V_{p,j}ᵀ φ_{p,j}) (eq:varphi_pj; φ = tanh, or the
    ``activation`` of :mod:`~resnet_mc.kernels.activation`, whose φ′ goes to
    ``layer_slopes``, laid out like ``layer_inputs``; unused for tanh), output
    Φ_p = V_{p,k}ᵀ φ_{p,k}; η_{p+1} = η_p + Φ_p (ResNet, eq:eta_p_recursion) or Φ_p
    (no shortcut); without blocks Φ = x with the shortcut (identity), else 0. ``n``, ``w``,
    ``activation`` and ``lanes`` are compile-time constants. Inlined into its caller, the
    kernel: as a jit function of its own it would add a round of optimizing and compiling its
    callees' code to a cold compile.
    """
    _, _, offset, block_start, act_offset = layout_arrays
    layer_inputs, matrix_output, _, _, _ = work
    n_blocks = block_start.shape[0] - 1
    for i in range(n * lanes):
        phi[i] = x[i] if n_blocks > 0 or shortcut else 0.0  # phi holds the running η_p
    for p in range(n_blocks):
        first = block_start[p]
        last = block_start[p + 1] - 1
        eta_start = act_offset[first] * lanes
        for i in range(n * lanes):
            layer_inputs[u64(eta_start + i)] = phi[i]
        for m in range(first, last + 1):
            # a hidden layer's tanh is taken in forward_matrix; another activation (and φ′)
            # after it
            tanh_row = act_offset[m + 1] if m < last and activation == TANH else -1
            if m == first:  # n x w
                forward_matrix(theta, offset[m], n, w, layer_inputs, act_offset[m],
                               matrix_output, tanh_row, lanes)
            elif m < last:  # w x w
                forward_matrix(theta, offset[m], w, w, layer_inputs, act_offset[m],
                               matrix_output, tanh_row, lanes)
            else:  # w x n
                forward_matrix(theta, offset[m], w, n, layer_inputs, act_offset[m],
                               matrix_output, tanh_row, lanes)
            if m < last and activation != TANH:  # φ and φ′ of another activation
                next_start = act_offset[m + 1] * lanes
                for i in range(w * lanes):
                    h, slope = activate(matrix_output[i], activation)
                    layer_inputs[u64(next_start + i)] = h
                    layer_slopes[u64(next_start + i)] = slope
        if shortcut:
            for i in range(n * lanes):
                phi[i] += matrix_output[i]
        else:
            for i in range(n * lanes):
                phi[i] = matrix_output[i]


# ---- reverse: g_φ = V g_z fused with V ← decay·V + dt·γ·φ ⊗ g_z, one matrix ----


@jit_inline
def _fused_rows(theta, offset, fan_out, row0, n_rows, col0, n_cols, backprop_in, signal_rows,
                backprop_out, first, lanes):
    """For rows row0 … row0+n_rows-1 and columns col0 … col0+n_cols-1 of the matrix:

    g_φ[a] (+)= Σ_b V[a, b] g_z[b] with the current V, then V[a, b] ← decay·V + hs[a]·g_z[b]
    with hs = dt·γ·φ. g_z, hs and decay are read from ``backprop_in``, g_φ is kept in
    ``backprop_out`` (rows as in the module docstring). The plain gradient law's decay is 1,
    whose product 1·V = V is exact: one code for every law (a second copy without the
    product ran within 1 % of this one, the reverse pass being bound by θ̂'s traffic, and
    cost a third of a cold compile).
    """
    for s in range(lanes):
        decay = backprop_in[u64(2 * signal_rows * lanes + s)]
        for a in range(n_rows):
            g_phi = 0.0 if first else backprop_out[u64((row0 + a) * lanes + s)]
            hs = backprop_in[u64((signal_rows + row0 + a) * lanes + s)]
            for b in range(n_cols):
                i = u64((offset + (row0 + a) * fan_out + col0 + b) * lanes + s)
                v = theta[i]
                g_z = backprop_in[u64((col0 + b) * lanes + s)]
                g_phi += v * g_z
                theta[i] = decay * v + hs * g_z
            backprop_out[u64((row0 + a) * lanes + s)] = g_phi


@jit_inline
def _backprop_rows(theta, offset, fan_out, row0, n_rows, col0, n_cols, backprop_in,
                   backprop_out, first, lanes):
    """g_φ[a] (+)= Σ_b V[a, b] g_z[b] for rows row0 … row0+n_rows-1 (no update)."""
    for s in range(lanes):
        for a in range(n_rows):
            g_phi = 0.0 if first else backprop_out[u64((row0 + a) * lanes + s)]
            for b in range(n_cols):
                g_phi += theta[u64((offset + (row0 + a) * fan_out + col0 + b) * lanes + s)] \
                    * backprop_in[u64((col0 + b) * lanes + s)]
            backprop_out[u64((row0 + a) * lanes + s)] = g_phi


@jit_inline
def _update_norm_squared(fan_in, fan_out, backprop_in, signal_rows, backprop_out, lanes):
    """‖Δθ̂‖² += ‖hs‖²·‖g_z‖², the squared Frobenius norm of this matrix's update hs ⊗ g_z.

    Summed over the matrices it is ‖Δθ̂‖², which bounds how far ‖θ̂‖ can move in one step
    (see the divergence test in :mod:`~resnet_mc.kernels.batched`).
    """
    for s in range(lanes):
        hh = 0.0
        for a in range(fan_in):
            h = backprop_in[u64((signal_rows + a) * lanes + s)]
            hh += h * h
        gg = 0.0
        for b in range(fan_out):
            g = backprop_in[u64(b * lanes + s)]
            gg += g * g
        backprop_out[u64(signal_rows * lanes + s)] += hh * gg


@jit
def backprop_update_matrix(theta, offset, fan_in, fan_out, backprop_in, backprop_out,
                           signal_rows, gradient_layout, lanes):
    """Backward signal g_φ = V g_z of the current V, fused with V ← decay·V + hs ⊗ g_z.

    ``hs[a, s]`` = dt·γ·(input a of this matrix). The sums over b run in order from 0.0,
    exactly as in the per-run kernel. ``gradient_layout`` 1 writes the update block
    transposed (the authors' wiring), which lands on other weights than the ones read and
    so takes a second pass. Adds ‖hs‖²‖g_z‖² to ‖Δθ̂‖². Called with compile-time constant
    sizes.
    """
    n_chunks, chunk, rest = chunks(fan_out)
    n_row_passes, row_rest = fan_in // _ROWS_PER_PASS, fan_in % _ROWS_PER_PASS
    _update_norm_squared(fan_in, fan_out, backprop_in, signal_rows, backprop_out, lanes)
    if gradient_layout == 0:
        for rp in range(n_row_passes + (1 if row_rest > 0 else 0)):
            row0 = rp * _ROWS_PER_PASS
            if rp < n_row_passes:  # two copies, so that the row count is a constant
                for c in range(n_chunks):
                    _fused_rows(theta, offset, fan_out, row0, _ROWS_PER_PASS, c * chunk, chunk,
                                backprop_in, signal_rows, backprop_out, c == 0, lanes)
                if rest > 0:
                    _fused_rows(theta, offset, fan_out, row0, _ROWS_PER_PASS, n_chunks * chunk,
                                rest, backprop_in, signal_rows, backprop_out, False, lanes)
            else:
                for c in range(n_chunks):
                    _fused_rows(theta, offset, fan_out, row0, row_rest, c * chunk, chunk,
                                backprop_in, signal_rows, backprop_out, c == 0, lanes)
                if rest > 0:
                    _fused_rows(theta, offset, fan_out, row0, row_rest, n_chunks * chunk, rest,
                                backprop_in, signal_rows, backprop_out, False, lanes)
        return
    for a in range(fan_in):
        for c in range(n_chunks):
            _backprop_rows(theta, offset, fan_out, a, 1, c * chunk, chunk, backprop_in,
                           backprop_out, c == 0, lanes)
        if rest > 0:
            _backprop_rows(theta, offset, fan_out, a, 1, n_chunks * chunk, rest, backprop_in,
                           backprop_out, False, lanes)
    for a in range(fan_in):
        for b in range(fan_out):
            k = offset + b * fan_in + a
            for s in range(lanes):
                theta[u64(k * lanes + s)] = \
                    backprop_in[u64(2 * signal_rows * lanes + s)] * theta[u64(k * lanes + s)] \
                    + backprop_in[u64((signal_rows + a) * lanes + s)] \
                    * backprop_in[u64(b * lanes + s)]


@jit
def reverse_pass(theta, e, work, layer_slopes, layout_arrays, shortcut, activation, dt_gamma,
                 gradient_layout, n, w, signal_rows, lanes):
    """θ̂ ← decay·θ̂ + dt·γ·Φ′ᵀe for every lane, as one reverse pass over the network.

    The decay of each lane is row ``2 signal_rows`` of ``backprop_in``; leaves ‖Δθ̂‖² in row
    ``signal_rows`` of ``backprop_out`` (zeroed by the caller). ``layer_inputs`` must hold
    the inputs (and ``layer_slopes`` the φ′) stored by :func:`forward_pass` at the same x and
    θ̂. ``activation``, ``n``, ``w``, ``signal_rows`` (= max(n, w)) and ``lanes`` are
    compile-time constants.
    """
    fan_in, _, offset, block_start, act_offset = layout_arrays
    layer_inputs, _, grad_block_out, backprop_in, backprop_out = work
    n_blocks = block_start.shape[0] - 1
    for i in range(n * lanes):
        grad_block_out[i] = e[i]  # ∂(eᵀΦ)/∂Φ
    for p in range(n_blocks - 1, -1, -1):
        first = block_start[p]
        last = block_start[p + 1] - 1
        for i in range(n * lanes):
            backprop_in[i] = grad_block_out[i]  # g_z of the block's last matrix
        for m in range(last, first - 1, -1):
            input_start = act_offset[m] * lanes
            fi = fan_in[m]
            for i in range(fi * lanes):  # hs = dt·γ·φ
                backprop_in[signal_rows * lanes + i] = \
                    dt_gamma * layer_inputs[u64(input_start + i)]
            if m == first:  # n x w
                backprop_update_matrix(theta, offset[m], n, w, backprop_in, backprop_out,
                                       signal_rows, gradient_layout, lanes)
            elif m < last:  # w x w
                backprop_update_matrix(theta, offset[m], w, w, backprop_in, backprop_out,
                                       signal_rows, gradient_layout, lanes)
            else:  # w x n
                backprop_update_matrix(theta, offset[m], w, n, backprop_in, backprop_out,
                                       signal_rows, gradient_layout, lanes)
            if m > first:  # through the φ that made this matrix's input: tanh′ = 1 − φ²
                if activation == TANH:
                    for i in range(fi * lanes):
                        h = layer_inputs[u64(input_start + i)]
                        backprop_in[i] = backprop_out[i] * (1.0 - h * h)
                else:
                    for i in range(fi * lanes):
                        backprop_in[i] = backprop_out[i] * layer_slopes[u64(input_start + i)]
        if shortcut:
            for i in range(n * lanes):
                grad_block_out[i] += backprop_out[i]
        else:
            for i in range(n * lanes):
                grad_block_out[i] = backprop_out[i]
