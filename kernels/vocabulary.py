"""The kernels' vocabulary: the names of the network kinds, adaptation laws, gradient layouts
and activations, and the batched kernel's default lane count.

These tuples are what a study file is checked against and what the public functions accept;
a name's index is the integer code the jitted kernels receive (``ADAPTATION_LAWS.index``,
:func:`~resnet_mc.kernels.layout.gradient_layout_code`). They live apart, in a module that
imports nothing, so that the pipeline can validate a study without loading Numba.
"""

from __future__ import annotations

#: ``network_layout(kind, ...)``: a ResNet, the same stack without shortcuts, a shallow
#: network, the ResNet's shortcut alone (Φ(x) = x) or no network (Φ ≡ 0).
NETWORK_KINDS: tuple[str, ...] = ("resnet", "fully-connected", "shallow", "identity", "none")
#: Kinds without weights: Φ(x) = x (what a ResNet outputs at zero weights) and Φ ≡ 0.
WEIGHTLESS_KINDS: tuple[str, ...] = ("identity", "none")
#: Where the update of each weight matrix lands in θ (see :mod:`.layout`).
GRADIENT_LAYOUTS: tuple[str, ...] = ("consistent", "authors-code")
#: The adaptation law: the gradient law, or it with the e- or σ-modification.
ADAPTATION_LAWS: tuple[str, ...] = ("gradient", "e-mod", "sigma-mod")
#: The hidden layers' activation φ (see :mod:`.activation`); tanh is the paper's.
ACTIVATIONS: tuple[str, ...] = ("tanh", "sigmoid", "swish", "softplus")
#: Runs the batched kernel advances together by default (see ``make bench`` for the choice);
#: here so that the pipeline plans batches of a multiple of it without loading Numba.
DEFAULT_LANES = 32
