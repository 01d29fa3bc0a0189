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
#: The adaptation law: the gradient law, it with the e- or σ-modification, or it projected
#: onto the ball ‖θ̂‖ ≤ θ̄ (the authors' ``proj.m``).
ADAPTATION_LAWS: tuple[str, ...] = ("gradient", "e-mod", "sigma-mod", "projection")
#: The robust term ρ(e) of the control law: the paper's sgn(e), or a boundary layer of width
#: ε, clip(e/ε, −1, 1) or tanh(e/ε).
ROBUST_TERMS: tuple[str, ...] = ("sgn", "sat", "tanh")
#: The hidden layers' activation φ (see :mod:`.activation`); tanh is the paper's.
ACTIVATIONS: tuple[str, ...] = ("tanh", "sigmoid", "swish", "softplus")
#: ``plant_fault`` code of a run stopped at a singular (or non-finite) input gain g(x̂, t);
#: here, with the status it gets, so that the pipeline reads it without loading Numba.
GAIN_SINGULAR = 3
#: Runs the batched kernel advances together by default (see ``make bench`` for the choice);
#: here so that the pipeline plans batches of a multiple of it without loading Numba.
DEFAULT_LANES = 32
