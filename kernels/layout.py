"""ResNet, fully-connected and shallow networks: forward pass, Φ′ᵀe and the Jacobian Φ′.

Paper references (``\\label`` names of ``resnet-adaptive-control.tex``):

- block :math:`\\Phi_p(\\eta) = V_{p,k}^T \\tanh(\\dots V_{p,1}^T \\tanh(V_{p,0}^T \\eta))`
  (eq:varphi_pj), ResNet output :math:`\\eta_m + \\Phi_m(\\eta_m)` with
  :math:`\\eta_{p+1} = \\eta_p + \\Phi_p(\\eta_p)`, :math:`\\eta_1 = x`
  (eq:ResNet1_arch, eq:eta_p_recursion);
- the Jacobian Φ′ = [Φ′_1 … Φ′_m] (eq:Phi_prime) with
  Φ′_p = (∏_{l=p+1}^{m} (I + Ξ_l)) Λ_p (eq:Phi_p_prime), Λ_p, Λ_{p,0}, Λ_{p,j}, Ξ_p
  (eq:Lambda_p, eq:Lambda_p0, eq:Lambda_pj, eq:Phi_pj).

Flat weight layout
------------------
θ holds the matrices in network order (block 1's V_{1,0}, V_{1,1}, …, then block 2, …;
shallow: V_0 then V_1). Each matrix V of shape (fan_in, fan_out) is stored in C order,
``theta[offset[i] + a * fan_out[i] + b] == V_i[a, b]`` — the paper's row-by-row vec().

The paper's Kronecker formulas (eq:Lambda_p0, eq:Lambda_pj use ``I ⊗ φᵀ``) hold for the
*column*-stacking vec, not for the row-by-row vec it defines. The Jacobian here is the true
derivative with respect to the C-order layout above: column ``offset + a*fan_out + b`` of
Λ_{p,j} is ``B_j[:, b] * φ_{p,j}[a]`` with ``B_j = ∏_{l=j+1}^{k} V_{p,l}^T φ'_{p,l}``.

Gradient layouts
----------------
``"consistent"`` (code 0): Φ′ᵀe is the true gradient in the layout above.
``"authors-code"`` (code 1): reproduces the authors' published MATLAB simulator, which
stores each matrix column by column but builds Φ′ with the Kronecker formulas; measured
against that code, the update each matrix receives is the consistent gradient block
G (fan_in × fan_out) replaced by Gᵀ flattened in C order. For the paper's square 10×10
matrices every matrix therefore receives the transpose of its gradient.

The fully-connected comparator is the same stack of blocks without the shortcut additions:
:math:`\\eta_{p+1} = \\Phi_p(\\eta_p)`, output :math:`\\Phi_m(\\eta_m)`, so that
Φ′_p = (∏_{l>p} Ξ_l) Λ_p (the paper's Remark on vanishing gradients).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from resnet_mc.kernels import elementary
from resnet_mc.kernels._jit import jit

NETWORK_KINDS: tuple[str, ...] = ("resnet", "fully-connected", "shallow", "none")
GRADIENT_LAYOUTS: tuple[str, ...] = ("consistent", "authors-code")


class NetworkLayout(NamedTuple):
    """Shape of a network and where each weight matrix lives in the flat vector θ.

    Attributes
    ----------
    kind : str
        ``"resnet"``, ``"fully-connected"``, ``"shallow"`` or ``"none"``.
    n : int
        Input and output width (the plant's state dimension).
    fan_in, fan_out : ndarray of int64, shape (M,)
        Matrix ``i`` is ``V_i`` of shape ``(fan_in[i], fan_out[i])``.
    offset : ndarray of int64, shape (M + 1,)
        ``V_i`` occupies ``theta[offset[i]:offset[i + 1]]`` (C order).
    block_start : ndarray of int64, shape (m + 1,)
        Block ``p`` is made of matrices ``block_start[p] .. block_start[p + 1] - 1``.
    shortcut : bool
        Whether each block's input is added to its output (ResNet).
    n_weights : int
        P, the number of weights.
    act_offset : ndarray of int64, shape (M + 1,)
        Where the input of matrix ``i`` is kept in a forward-pass activation buffer of
        ``act_offset[M]`` entries.
    """

    kind: str
    n: int
    fan_in: np.ndarray
    fan_out: np.ndarray
    offset: np.ndarray
    block_start: np.ndarray
    shortcut: bool
    n_weights: int
    act_offset: np.ndarray

    @property
    def n_matrices(self) -> int:
        return int(self.fan_in.shape[0])

    @property
    def n_blocks(self) -> int:
        return int(self.block_start.shape[0]) - 1

    def matrix_shapes(self) -> list[tuple[int, int]]:
        """``[(fan_in, fan_out), …]`` of every matrix in network order."""
        return [(int(a), int(b)) for a, b in zip(self.fan_in, self.fan_out, strict=True)]


def _positive_int(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def network_layout(
    kind: str,
    n: int,
    *,
    blocks: int = 1,
    hidden_layers: int = 1,
    width: int | None = None,
) -> NetworkLayout:
    """Build the :class:`NetworkLayout` of one architecture.

    Parameters
    ----------
    kind : {"resnet", "fully-connected", "shallow", "none"}
        ResNet (eq:ResNet1_arch), the same stack without shortcuts, the shallow network
        ``V_1ᵀ tanh(V_0ᵀ x)``, or no network at all (Φ ≡ 0, the robust controller alone).
    n : int
        State dimension (input and output width of every block).
    blocks : int
        m, the number of building blocks (resnet / fully-connected; 1 for shallow).
    hidden_layers : int
        k_p, hidden layers per block (1 for shallow).
    width : int, optional
        Neurons per hidden layer (default ``n``). For shallow, the hidden width H.

    Returns
    -------
    NetworkLayout

    Examples
    --------
    The paper's ResNet: ``network_layout("resnet", 10, blocks=10, hidden_layers=1,
    width=10)`` has 20 matrices of 10×10, 2,000 weights.
    """
    if kind not in NETWORK_KINDS:
        raise ValueError(f"kind must be one of {', '.join(NETWORK_KINDS)}; got {kind!r}")
    n = _positive_int("n", n)
    if kind == "none":
        shapes: list[list[tuple[int, int]]] = []
    else:
        blocks = _positive_int("blocks", blocks)
        hidden_layers = _positive_int("hidden_layers", hidden_layers)
        width = n if width is None else _positive_int("width", width)
        if kind == "shallow" and (blocks != 1 or hidden_layers != 1):
            raise ValueError(
                f"a shallow network has blocks = 1 and hidden_layers = 1; got blocks={blocks}, "
                f"hidden_layers={hidden_layers} (use kind='fully-connected' for deeper stacks)"
            )
        widths = [n] + [width] * hidden_layers + [n]
        block = [(widths[j], widths[j + 1]) for j in range(hidden_layers + 1)]
        shapes = [list(block) for _ in range(blocks)]

    flat = [s for block in shapes for s in block]
    fan_in = np.array([a for a, _ in flat], dtype=np.int64)
    fan_out = np.array([b for _, b in flat], dtype=np.int64)
    offset = np.zeros(len(flat) + 1, dtype=np.int64)
    offset[1:] = np.cumsum(fan_in * fan_out)
    act_offset = np.zeros(len(flat) + 1, dtype=np.int64)
    act_offset[1:] = np.cumsum(fan_in)
    block_start = np.zeros(len(shapes) + 1, dtype=np.int64)
    block_start[1:] = np.cumsum([len(b) for b in shapes]) if shapes else []
    return NetworkLayout(
        kind=kind,
        n=n,
        fan_in=fan_in,
        fan_out=fan_out,
        offset=offset,
        block_start=block_start,
        shortcut=kind == "resnet",
        n_weights=int(offset[-1]),
        act_offset=act_offset,
    )


# --------------------------------------------------------------------------------------
# jitted kernels (arrays in, arrays out; all buffers preallocated by the caller)
# --------------------------------------------------------------------------------------


@jit
def forward_kernel(x, theta, fan_in, fan_out, offset, block_start, shortcut, act_offset,
                   acts, block_out, out):
    """Φ(x; θ) into ``out`` (n,), keeping every matrix input in ``acts``.

    ``acts[act_offset[i]:act_offset[i] + fan_in[i]]`` receives the input of matrix ``i``
    (η_p for a block's first matrix, φ_{p,j} = tanh(V_{p,j-1}ᵀ φ_{p,j-1}) otherwise), which
    is what the reverse pass needs. ``block_out`` is scratch of n entries.
    Implements eq:varphi_pj, eq:ResNet1_arch and eq:eta_p_recursion.
    """
    n = out.shape[0]
    n_blocks = block_start.shape[0] - 1
    if n_blocks == 0:
        for j in range(n):
            out[j] = 0.0
        return
    for j in range(n):
        out[j] = x[j]  # out holds the running eta_p
    for p in range(n_blocks):
        first = block_start[p]
        last = block_start[p + 1] - 1
        a0 = act_offset[first]
        for j in range(n):
            acts[a0 + j] = out[j]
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
                        acc += theta[off + a * fo + b] * acts[h0 + a]
                    acts[z0 + b] = elementary.tanh(acc)
            else:
                for b in range(fo):
                    acc = 0.0
                    for a in range(fi):
                        acc += theta[off + a * fo + b] * acts[h0 + a]
                    block_out[b] = acc
        if shortcut:
            for j in range(n):
                out[j] += block_out[j]
        else:
            for j in range(n):
                out[j] = block_out[j]


@jit
def reverse_kernel(e, theta, fan_in, fan_out, offset, block_start, shortcut, act_offset,
                   acts, gradient_layout, decay, step, g_out, g_z, g_h, theta_out):
    """Reverse pass for Φ′ᵀe, fused with the weight update.

    Writes ``theta_out[k] = decay * theta[k] + step * (Φ′ᵀ e)[k]`` for every weight k,
    in O(P) work and without forming Φ′ (eq:adaptation_law with the Jacobian of
    eq:Phi_prime … eq:Phi_pj applied as a vector–Jacobian product). With ``decay = 0`` and
    ``step = 1`` it writes Φ′ᵀe itself; ``theta_out`` may be ``theta`` (in-place update: each
    matrix is read for the backward signal before it is overwritten).

    ``gradient_layout`` 0 writes the consistent gradient block G[a, b] = φ[a]·g[b] at
    ``a*fan_out + b``; 1 writes it at ``b*fan_in + a`` (Gᵀ in C order, the authors' code).
    ``acts`` must hold the inputs stored by :func:`forward_kernel` at the same x and θ.
    ``g_out`` (n), ``g_z`` and ``g_h`` (max width) are scratch.
    """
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
                    ha = step * acts[h0 + a]
                    for b in range(fo):
                        k = off + a * fo + b
                        theta_out[k] = decay * theta[k] + ha * g_z[b]
            else:
                for a in range(fi):
                    ha = step * acts[h0 + a]
                    for b in range(fo):
                        k = off + b * fi + a
                        theta_out[k] = decay * theta[k] + ha * g_z[b]
            if i > first:
                # h = tanh(z_prev): dL/dz_prev = dL/dh * (1 - h^2)
                for a in range(fi):
                    h = acts[h0 + a]
                    g_z[a] = g_h[a] * (1.0 - h * h)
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
def jacobian_kernel(x, theta, fan_in, fan_out, offset, block_start, shortcut, act_offset,
                    out):
    """The full Jacobian Φ′ = ∂Φ/∂θ (n × P) into ``out``, following the paper's recursion.

    For each block p (eq:Lambda_p0, eq:Lambda_pj, eq:Phi_pj):
    ``B_j = ∏_{l=j+1}^{k} V_{p,l}ᵀ φ'_{p,l}`` (n × L_{j+1}),
    Λ_{p,j}[:, a*fan_out + b] = B_j[:, b] φ_{p,j}[a] (C-order layout, see module doc),
    Ξ_p = B_0 V_{p,0}ᵀ; then Φ′_p = C_p Λ_p with C_m = I and
    C_{p-1} = C_p (I + Ξ_p) for the ResNet (C_p Ξ_p without shortcuts), eq:Phi_p_prime.
    Allocates; meant for tests and analysis, not the time loop.
    """
    n = x.shape[0]
    n_blocks = block_start.shape[0] - 1
    out[:, :] = 0.0
    if n_blocks == 0:
        return
    n_acts = act_offset[act_offset.shape[0] - 1]
    acts = np.zeros(n_acts)
    block_out = np.zeros(n)
    phi = np.zeros(n)
    forward_kernel(x, theta, fan_in, fan_out, offset, block_start, shortcut, act_offset,
                   acts, block_out, phi)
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
                ha = acts[h0 + a]
                for b in range(fo):
                    for r in range(n):
                        out[r, off + a * fo + b] = lam[r, b] * ha
            vt = np.empty((fo, fi))
            for a in range(fi):
                for b in range(fo):
                    vt[b, a] = theta[off + a * fo + b]
            if i > first:
                # B_{j-1} = B_j V_jᵀ φ'_j, with φ'_j = diag(1 - φ_j²)
                nxt = _matmul(back, vt)
                for a in range(fi):
                    h = acts[h0 + a]
                    d = 1.0 - h * h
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
def _max_width(fan_in, fan_out, n):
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


def gradient_layout_code(gradient_layout: str) -> int:
    """0 for ``"consistent"``, 1 for ``"authors-code"``; ValueError otherwise."""
    if gradient_layout not in GRADIENT_LAYOUTS:
        raise ValueError(
            f"gradient_layout must be one of {', '.join(GRADIENT_LAYOUTS)}; "
            f"got {gradient_layout!r}"
        )
    return GRADIENT_LAYOUTS.index(gradient_layout)


def _buffers(layout: NetworkLayout) -> tuple[np.ndarray, ...]:
    width = int(_max_width(layout.fan_in, layout.fan_out, layout.n))
    acts = np.zeros(int(layout.act_offset[-1]))
    return acts, np.zeros(layout.n), np.zeros(layout.n), np.zeros(width), np.zeros(width)


def forward(layout: NetworkLayout, x: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Φ(x; θ), the network output (eq:ResNet1_arch). Jit-compiled core."""
    x = _as_vector("x", x, layout.n)
    theta = _as_vector("theta", theta, layout.n_weights)
    acts, block_out, _, _, _ = _buffers(layout)
    out = np.zeros(layout.n)
    forward_kernel(x, theta, layout.fan_in, layout.fan_out, layout.offset, layout.block_start,
                   layout.shortcut, layout.act_offset, acts, block_out, out)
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
    simulator applies it (see the module docstring). Jit-compiled core.
    """
    code = gradient_layout_code(gradient_layout)
    x = _as_vector("x", x, layout.n)
    theta = _as_vector("theta", theta, layout.n_weights)
    e = _as_vector("e", e, layout.n)
    acts, block_out, g_out, g_z, g_h = _buffers(layout)
    phi = np.zeros(layout.n)
    args = (layout.fan_in, layout.fan_out, layout.offset, layout.block_start, layout.shortcut,
            layout.act_offset)
    forward_kernel(x, theta, *args, acts, block_out, phi)
    out = np.zeros(layout.n_weights)
    reverse_kernel(e, theta, *args, acts, code, 0.0, 1.0, g_out, g_z, g_h, out)
    return out


def phi_prime(layout: NetworkLayout, x: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """The Jacobian Φ′ = ∂Φ/∂θ, shape (n, P), in the consistent C-order layout.

    Follows eq:Phi_prime, eq:Phi_p_prime, eq:Lambda_p0, eq:Lambda_pj and eq:Phi_pj (see
    :func:`jacobian_kernel`). Jit-compiled core.
    """
    x = _as_vector("x", x, layout.n)
    theta = _as_vector("theta", theta, layout.n_weights)
    out = np.zeros((layout.n, layout.n_weights))
    jacobian_kernel(x, theta, layout.fan_in, layout.fan_out, layout.offset, layout.block_start,
                    layout.shortcut, layout.act_offset, out)
    return out
