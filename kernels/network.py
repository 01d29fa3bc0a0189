"""The network's passes, one run at a time: Φ(x; θ), Φ′ᵀe fused with the update, and Φ′.

The jitted kernels take the network as ``layout_arrays = (fan_in, fan_out, offset,
block_start, act_offset)``, ``shortcut`` and the activation's code (see
:mod:`~resnet_mc.kernels.layout`, also for the flat weight layout and the gradient layouts,
and :mod:`~resnet_mc.kernels.activation`); the public functions at the end validate their
arguments and call them. Paper references (``\\label`` names of
``resnet-adaptive-control.tex``):

- block :math:`\\Phi_p(\\eta) = V_{p,k}^T \\tanh(\\dots V_{p,1}^T \\tanh(V_{p,0}^T \\eta))`
  (eq:varphi_pj), ResNet output :math:`\\eta_m + \\Phi_m(\\eta_m)` with
  :math:`\\eta_{p+1} = \\eta_p + \\Phi_p(\\eta_p)`, :math:`\\eta_1 = x`
  (eq:ResNet1_arch, eq:eta_p_recursion);
- the Jacobian Φ′ = [Φ′_1 … Φ′_m] (eq:Phi_prime) with
  Φ′_p = (∏_{l=p+1}^{m} (I + Ξ_l)) Λ_p (eq:Phi_p_prime), Λ_p, Λ_{p,0}, Λ_{p,j}, Ξ_p
  (eq:Lambda_p, eq:Lambda_p0, eq:Lambda_pj, eq:Phi_pj).

The fully-connected comparator is the same stack of blocks without the shortcut additions:
:math:`\\eta_{p+1} = \\Phi_p(\\eta_p)`, output :math:`\\Phi_m(\\eta_m)`, so that
Φ′_p = (∏_{l>p} Ξ_l) Λ_p (the paper's Remark on vanishing gradients).
"""

from __future__ import annotations

import numpy as np

from resnet_mc.kernels._jit import jit
from resnet_mc.kernels.activation import TANH, activate
from resnet_mc.kernels.layout import NetworkLayout, gradient_layout_code

# --------------------------------------------------------------------------------------
# jitted kernels (arrays in, arrays out; all buffers preallocated by the caller)
# --------------------------------------------------------------------------------------


@jit
def forward_kernel(x, theta, layout_arrays, shortcut, activation, layer_inputs, layer_slopes,
                   block_out, out):
    """Φ(x; θ) into ``out`` (n,), keeping every matrix input in ``layer_inputs``.

    ``layer_inputs[act_offset[i]:act_offset[i] + fan_in[i]]`` receives the input of matrix
    ``i`` (η_p for a block's first matrix, φ_{p,j} = φ(V_{p,j-1}ᵀ φ_{p,j-1}) otherwise),
    which is what the reverse pass needs, and ``layer_slopes`` (same layout) φ′ there,
    except for tanh (``activation`` 0), whose φ′ = 1 − φ² the reverse pass takes from φ.
    ``block_out`` is scratch of n entries.
    Implements eq:varphi_pj, eq:ResNet1_arch and eq:eta_p_recursion; without blocks
    Φ(x) = x with the shortcut (``identity``), 0 without (``none``).
    """
    fan_in, fan_out, offset, block_start, act_offset = layout_arrays
    n = out.shape[0]
    n_blocks = block_start.shape[0] - 1
    for j in range(n):
        out[j] = x[j] if n_blocks > 0 or shortcut else 0.0  # out holds the running eta_p
    for p in range(n_blocks):
        first = block_start[p]
        last = block_start[p + 1] - 1
        a0 = act_offset[first]
        for j in range(n):
            layer_inputs[a0 + j] = out[j]
        for i in range(first, last + 1):
            fi = fan_in[i]
            fo = fan_out[i]
            off = offset[i]
            h0 = act_offset[i]
            if i < last:
                z0 = act_offset[i + 1]
                for b in range(fo):
                    acc = 0.0
                    for a in range(fi):
                        acc += theta[off + a * fo + b] * layer_inputs[h0 + a]
                    h, slope = activate(acc, activation)
                    layer_inputs[z0 + b] = h
                    if activation != TANH:
                        layer_slopes[z0 + b] = slope
            else:
                for b in range(fo):
                    acc = 0.0
                    for a in range(fi):
                        acc += theta[off + a * fo + b] * layer_inputs[h0 + a]
                    block_out[b] = acc
        if shortcut:
            for j in range(n):
                out[j] += block_out[j]
        else:
            for j in range(n):
                out[j] = block_out[j]


@jit
def reverse_kernel(e, theta, layout_arrays, shortcut, activation, layer_inputs, layer_slopes,
                   gradient_layout, decay, step, g_out, g_z, g_h, theta_out):
    """Reverse pass for Φ′ᵀe, fused with the weight update.

    Writes ``theta_out[k] = decay * theta[k] + step * (Φ′ᵀ e)[k]`` for every weight k,
    in O(P) work and without forming Φ′ (eq:adaptation_law with the Jacobian of
    eq:Phi_prime … eq:Phi_pj applied as a vector–Jacobian product). With ``decay = 0`` and
    ``step = 1`` it writes Φ′ᵀe itself; ``theta_out`` may be ``theta`` (in-place update: each
    matrix is read for the backward signal before it is overwritten).

    ``gradient_layout`` 0 writes the consistent gradient block G[a, b] = φ[a]·g[b] at
    ``a*fan_out + b``; 1 writes it at ``b*fan_in + a`` (Gᵀ in C order, the authors' code).
    ``layer_inputs`` and ``layer_slopes`` must hold what :func:`forward_kernel` stored at the
    same x and θ. ``g_out`` (n), ``g_z`` and ``g_h`` (max width) are scratch.
    """
    fan_in, fan_out, offset, block_start, act_offset = layout_arrays
    n = e.shape[0]
    n_blocks = block_start.shape[0] - 1
    for j in range(n):
        g_out[j] = e[j]  # dL/d(block output), L = eᵀ Φ
    for p in range(n_blocks - 1, -1, -1):
        first = block_start[p]
        last = block_start[p + 1] - 1
        for b in range(n):
            g_z[b] = g_out[b]
        for i in range(last, first - 1, -1):
            fi = fan_in[i]
            fo = fan_out[i]
            off = offset[i]
            h0 = act_offset[i]
            # backward signal through V_i (old weights), then update V_i
            for a in range(fi):
                acc = 0.0
                for b in range(fo):
                    acc += theta[off + a * fo + b] * g_z[b]
                g_h[a] = acc
            if gradient_layout == 0:
                for a in range(fi):
                    ha = step * layer_inputs[h0 + a]
                    for b in range(fo):
                        k = off + a * fo + b
                        theta_out[k] = decay * theta[k] + ha * g_z[b]
            else:
                for a in range(fi):
                    ha = step * layer_inputs[h0 + a]
                    for b in range(fo):
                        k = off + b * fi + a
                        theta_out[k] = decay * theta[k] + ha * g_z[b]
            if i > first:
                # h = φ(z_prev): dL/dz_prev = dL/dh * φ′, for tanh 1 - h^2
                for a in range(fi):
                    if activation == TANH:
                        h = layer_inputs[h0 + a]
                        g_z[a] = g_h[a] * (1.0 - h * h)
                    else:
                        g_z[a] = g_h[a] * layer_slopes[h0 + a]
        if shortcut:
            for j in range(n):
                g_out[j] += g_h[j]
        else:
            for j in range(n):
                g_out[j] = g_h[j]


@jit
def _matmul(a, b):
    """a @ b by plain loops (numba's ``@`` would need SciPy's BLAS)."""
    out = np.zeros((a.shape[0], b.shape[1]))
    for i in range(a.shape[0]):
        for k in range(a.shape[1]):
            aik = a[i, k]
            for j in range(b.shape[1]):
                out[i, j] += aik * b[k, j]
    return out


@jit
def jacobian_kernel(x, theta, layout_arrays, shortcut, activation, out):
    """The full Jacobian Φ′ = ∂Φ/∂θ (n × P) into ``out``, following the paper's recursion.

    For each block p (eq:Lambda_p0, eq:Lambda_pj, eq:Phi_pj):
    ``B_j = ∏_{l=j+1}^{k} V_{p,l}ᵀ φ'_{p,l}`` (n × L_{j+1}),
    Λ_{p,j}[:, a*fan_out + b] = B_j[:, b] φ_{p,j}[a] (C-order layout, see
    :mod:`~resnet_mc.kernels.layout`), Ξ_p = B_0 V_{p,0}ᵀ; then Φ′_p = C_p Λ_p with C_m = I
    and C_{p-1} = C_p (I + Ξ_p) for the ResNet (C_p Ξ_p without shortcuts), eq:Phi_p_prime.
    Allocates; meant for tests and analysis, not the time loop.
    """
    fan_in, fan_out, offset, block_start, act_offset = layout_arrays
    n = x.shape[0]
    n_blocks = block_start.shape[0] - 1
    out[:, :] = 0.0
    if n_blocks == 0:
        return
    layer_inputs = np.zeros(act_offset[act_offset.shape[0] - 1])
    layer_slopes = np.zeros(act_offset[act_offset.shape[0] - 1])
    block_out = np.zeros(n)
    phi = np.zeros(n)
    forward_kernel(x, theta, layout_arrays, shortcut, activation, layer_inputs, layer_slopes,
                   block_out, phi)
    chain = np.eye(n)  # C_p = prod_{l>p} (I + Xi_l)
    for p in range(n_blocks - 1, -1, -1):
        first = block_start[p]
        last = block_start[p + 1] - 1
        back = np.eye(n)  # B_k = I (n x L_{k+1} = n x n)
        for i in range(last, first - 1, -1):
            fi = fan_in[i]
            fo = fan_out[i]
            off = offset[i]
            h0 = act_offset[i]
            lam = _matmul(chain, back)  # n x fo: C_p B_j
            for a in range(fi):
                ha = layer_inputs[h0 + a]
                for b in range(fo):
                    for r in range(n):
                        out[r, off + a * fo + b] = lam[r, b] * ha
            vt = np.empty((fo, fi))
            for a in range(fi):
                for b in range(fo):
                    vt[b, a] = theta[off + a * fo + b]
            if i > first:
                # B_{j-1} = B_j V_jᵀ φ'_j, with φ'_j = diag(φ′) (tanh: 1 - φ_j²)
                nxt = _matmul(back, vt)
                for a in range(fi):
                    h = layer_inputs[h0 + a]
                    d = 1.0 - h * h if activation == TANH else layer_slopes[h0 + a]
                    for r in range(n):
                        nxt[r, a] *= d
                back = nxt
            else:
                xi = _matmul(back, vt)  # Xi_p = B_0 V_0ᵀ, n x n
                if shortcut:
                    for r in range(n):
                        xi[r, r] += 1.0
                chain = _matmul(chain, xi)


@jit
def max_width(fan_in, fan_out, n):
    """The widest layer of the network, n included (the size of the reverse pass's scratch)."""
    w = n
    for i in range(fan_in.shape[0]):
        w = max(w, fan_in[i], fan_out[i])
    return w


# --------------------------------------------------------------------------------------
# public, validating wrappers
# --------------------------------------------------------------------------------------


def _as_vector(name: str, value: object, size: int) -> np.ndarray:
    arr = np.ascontiguousarray(value, dtype=np.float64)
    if arr.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got {arr.shape}")
    return arr


def _buffers(layout: NetworkLayout) -> tuple[np.ndarray, ...]:
    """``(layer_inputs, layer_slopes, block_out, g_out, g_z, g_h)`` of the passes."""
    width = int(max_width(layout.fan_in, layout.fan_out, layout.n))
    size = int(layout.act_offset[-1])
    return (np.zeros(size), np.zeros(size), np.zeros(layout.n), np.zeros(layout.n),
            np.zeros(width), np.zeros(width))


def forward(layout: NetworkLayout, x: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Φ(x; θ), the network output (eq:ResNet1_arch). Jit-compiled core."""
    x = _as_vector("x", x, layout.n)
    theta = _as_vector("theta", theta, layout.n_weights)
    layer_inputs, layer_slopes, block_out, _, _, _ = _buffers(layout)
    out = np.zeros(layout.n)
    forward_kernel(x, theta, layout.arrays, layout.shortcut, layout.activation_code,
                   layer_inputs, layer_slopes, block_out, out)
    return out


def phi_prime_t_e(
    layout: NetworkLayout,
    x: np.ndarray,
    theta: np.ndarray,
    e: np.ndarray,
    gradient_layout: str = "consistent",
) -> np.ndarray:
    """Φ′ᵀe, the direction of the adaptation law (eq:adaptation_law), in O(P) work.

    ``gradient_layout="authors-code"`` returns each matrix block transposed as the authors'
    simulator applies it (see :mod:`~resnet_mc.kernels.layout`). Jit-compiled core.
    """
    code = gradient_layout_code(gradient_layout)
    x = _as_vector("x", x, layout.n)
    theta = _as_vector("theta", theta, layout.n_weights)
    e = _as_vector("e", e, layout.n)
    layer_inputs, layer_slopes, block_out, g_out, g_z, g_h = _buffers(layout)
    phi = np.zeros(layout.n)
    act = layout.activation_code
    forward_kernel(x, theta, layout.arrays, layout.shortcut, act, layer_inputs, layer_slopes,
                   block_out, phi)
    out = np.zeros(layout.n_weights)
    reverse_kernel(e, theta, layout.arrays, layout.shortcut, act, layer_inputs, layer_slopes,
                   code, 0.0, 1.0, g_out, g_z, g_h, out)
    return out


def phi_prime(layout: NetworkLayout, x: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """The Jacobian Φ′ = ∂Φ/∂θ, shape (n, P), in the consistent C-order layout.

    Follows eq:Phi_prime, eq:Phi_p_prime, eq:Lambda_p0, eq:Lambda_pj and eq:Phi_pj (see
    :func:`jacobian_kernel`). Jit-compiled core.
    """
    x = _as_vector("x", x, layout.n)
    theta = _as_vector("theta", theta, layout.n_weights)
    out = np.zeros((layout.n, layout.n_weights))
    jacobian_kernel(x, theta, layout.arrays, layout.shortcut, layout.activation_code, out)
    return out
