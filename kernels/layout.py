"""The shape of a network and where its weights live in θ: :class:`NetworkLayout`.

:func:`network_layout` builds the layout of a ResNet (eq:ResNet1_arch, eq:eta_p_recursion),
of the same stack without shortcuts, of a shallow network or of no network at all; every
kernel reads the network from its arrays (``NetworkLayout.arrays``). The gradient layouts
say where the adaptation law's update of each matrix lands in θ.

Flat weight layout
------------------
θ holds the matrices in network order (block 1's V_{1,0}, V_{1,1}, …, then block 2, …;
shallow: V_0 then V_1). Each matrix V of shape (fan_in, fan_out) is stored in C order,
``theta[offset[i] + a * fan_out[i] + b] == V_i[a, b]`` — the paper's row-by-row vec().

The paper's Kronecker formulas (eq:Lambda_p0, eq:Lambda_pj use ``I ⊗ φᵀ``) hold for the
*column*-stacking vec, not for the row-by-row vec it defines. The Jacobian of
:mod:`~resnet_mc.kernels.network` is the true derivative with respect to the C-order layout
above: column ``offset + a*fan_out + b`` of Λ_{p,j} is ``B_j[:, b] * φ_{p,j}[a]`` with
``B_j = ∏_{l=j+1}^{k} V_{p,l}^T φ'_{p,l}``.

Gradient layouts
----------------
``"consistent"`` (code 0): Φ′ᵀe is the true gradient in the layout above.
``"authors-code"`` (code 1): reproduces the authors' published MATLAB simulator, which
stores each matrix column by column but builds Φ′ with the Kronecker formulas; measured
against that code, the update each matrix receives is the consistent gradient block
G (fan_in × fan_out) replaced by Gᵀ flattened in C order. For the paper's square 10×10
matrices every matrix therefore receives the transpose of its gradient.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from resnet_mc.kernels.vocabulary import (
    ACTIVATIONS,
    GRADIENT_LAYOUTS,
    NETWORK_KINDS,
    WEIGHTLESS_KINDS,
)


class NetworkLayout(NamedTuple):
    """Shape of a network and where each weight matrix lives in the flat vector θ.

    Attributes
    ----------
    kind : str
        ``"resnet"``, ``"fully-connected"``, ``"shallow"``, ``"identity"`` or ``"none"``.
    n : int
        Input and output width (the plant's state dimension).
    fan_in, fan_out : ndarray of int64, shape (M,)
        Matrix ``i`` is ``V_i`` of shape ``(fan_in[i], fan_out[i])``.
    offset : ndarray of int64, shape (M + 1,)
        ``V_i`` occupies ``theta[offset[i]:offset[i + 1]]`` (C order).
    block_start : ndarray of int64, shape (m + 1,)
        Block ``p`` is made of matrices ``block_start[p] .. block_start[p + 1] - 1``.
    shortcut : bool
        Whether each block's input is added to its output (ResNet); with no blocks
        (``"identity"``), Φ(x) = x.
    n_weights : int
        P, the number of weights.
    act_offset : ndarray of int64, shape (M + 1,)
        Where the input of matrix ``i`` is kept in a forward-pass activation buffer of
        ``act_offset[M]`` entries.
    activation : str
        The hidden layers' φ, one of :data:`~resnet_mc.kernels.vocabulary.ACTIVATIONS`
        (``"tanh"``, the paper's, by default).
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
    activation: str = "tanh"

    @property
    def n_matrices(self) -> int:
        return int(self.fan_in.shape[0])

    @property
    def n_blocks(self) -> int:
        return int(self.block_start.shape[0]) - 1

    @property
    def arrays(self) -> tuple[np.ndarray, ...]:
        """``(fan_in, fan_out, offset, block_start, act_offset)``: the ``layout_arrays``
        tuple the network kernels take."""
        return self.fan_in, self.fan_out, self.offset, self.block_start, self.act_offset

    @property
    def activation_code(self) -> int:
        """The activation's index in ``ACTIVATIONS``, as the kernels take it."""
        return ACTIVATIONS.index(self.activation)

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
    activation: str = "tanh",
) -> NetworkLayout:
    """Build the :class:`NetworkLayout` of one architecture.

    Parameters
    ----------
    kind : {"resnet", "fully-connected", "shallow", "identity", "none"}
        ResNet (eq:ResNet1_arch), the same stack without shortcuts, the shallow network
        ``V_1ᵀ tanh(V_0ᵀ x)``, the ResNet's shortcut alone (Φ(x) = x, no weights: the
        feedback a ResNet gives at zero weights), or no network at all (Φ ≡ 0, the robust
        controller alone).
    n : int
        State dimension (input and output width of every block).
    blocks : int
        m, the number of building blocks (resnet / fully-connected; 1 for shallow).
    hidden_layers : int
        k_p, hidden layers per block (1 for shallow).
    width : int, optional
        Neurons per hidden layer (default ``n``). For shallow, the hidden width H.
    activation : {"tanh", "sigmoid", "swish", "softplus"}
        φ of every hidden layer (:mod:`~resnet_mc.kernels.activation`). The weightless kinds
        have no hidden layer and take only the default.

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
    if activation not in ACTIVATIONS:
        raise ValueError(f"activation must be one of {', '.join(ACTIVATIONS)}; "
                         f"got {activation!r}")
    if kind in WEIGHTLESS_KINDS and activation != "tanh":
        raise ValueError(f"a {kind!r} network has no hidden layer, so no activation; "
                         f"got activation={activation!r}")
    n = _positive_int("n", n)
    if kind in WEIGHTLESS_KINDS:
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
        shortcut=kind in ("resnet", "identity"),
        n_weights=int(offset[-1]),
        act_offset=act_offset,
        activation=activation,
    )


def gradient_layout_code(gradient_layout: str) -> int:
    """0 for ``"consistent"``, 1 for ``"authors-code"``; ValueError otherwise."""
    if gradient_layout not in GRADIENT_LAYOUTS:
        raise ValueError(
            f"gradient_layout must be one of {', '.join(GRADIENT_LAYOUTS)}; "
            f"got {gradient_layout!r}"
        )
    return GRADIENT_LAYOUTS.index(gradient_layout)
