"""The hidden layers' activation φ and its derivative φ′ in closed form.

Every hidden layer of a network computes h = φ(z) of its pre-activation z = Vᵀφ_prev; the
reverse pass needs φ′(z). The Lyapunov analysis of the paper asks for a smooth φ, so the
choices are smooth ones (:data:`~resnet_mc.kernels.vocabulary.ACTIVATIONS`):

- ``tanh`` (the paper's): h = tanh z, φ′ = 1 − h², taken from h itself, so nothing more is
  stored (the paper's scenario computes exactly what it always did);
- ``sigmoid``: h = σ(z) = 1 / (1 + e^{−z}), φ′ = h (1 − h);
- ``swish``: h = z σ(z), φ′ = σ(z) + h (1 − σ(z));
- ``softplus``: h = ln(1 + e^z), φ′ = σ(z).

The three others need z (or σ(z)) for φ′, so the forward pass stores φ′ beside h and the
reverse pass reads it. Both kernels call :func:`activate` with the activation's code (its
index in ``ACTIVATIONS``, ``NetworkLayout.activation_code``) as a compile-time constant, so
each compiles to the code of one activation; the functions are
:mod:`~resnet_mc.kernels.elementary`'s, which vectorize.
"""

from __future__ import annotations

from resnet_mc.kernels import elementary
from resnet_mc.kernels._jit import jit_inline
from resnet_mc.kernels.vocabulary import ACTIVATIONS

TANH, SIGMOID, SWISH, SOFTPLUS = (ACTIVATIONS.index(name)
                                  for name in ("tanh", "sigmoid", "swish", "softplus"))


@jit_inline
def activate(z, code):
    """``(h, φ′)`` = (φ(z), φ′(z)) of activation ``code`` (φ′ = 1 − h² for tanh)."""
    if code == SIGMOID:
        h = elementary.sigmoid(z)
        return h, h * (1.0 - h)
    if code == SWISH:
        s = elementary.sigmoid(z)
        h = z * s
        return h, s + h * (1.0 - s)
    if code == SOFTPLUS:
        return elementary.softplus(z), elementary.sigmoid(z)
    h = elementary.tanh(z)
    return h, 1.0 - h * h
