"""The controllers' terms beyond the paper's: boundary-layer robust terms, u = g⁻¹ v, projection.

Small scalar and vector kernels that the per-run closed loop
(:mod:`~resnet_mc.kernels.closed_loop`) calls in its variants of issue 28:

- :func:`robust_term`: ρ(e) in σ_s ρ(e), the sliding-mode term of the control law eq:u:
  sgn(e) (the paper's), clip(e/ε, −1, 1) or tanh(e/ε);
- :func:`solve_gain`: u = g⁻¹ v for an input gain g (ẋ = f(x, t) + g(x, t) u, eq: xDot with a
  known invertible g), Gaussian elimination with partial pivoting in place, no inverse;
- :func:`project`: the Euler step of the projection law (the authors' ``proj.m``), the
  gradient law eq:adaptation_law kept inside ‖θ̂‖ ≤ θ̄.

Arrays and scalars in, arrays and scalars out; nothing allocated.
"""

from __future__ import annotations

import math

from resnet_mc.kernels._jit import jit
from resnet_mc.kernels.scenario import ROBUST_SAT, ROBUST_TANH
from resnet_mc.kernels.vocabulary import GAIN_SINGULAR

_EPS = 2.220446049250313e-16  # 2⁻⁵², the spacing of doubles at 1


@jit
def robust_term(e, robust, width):
    """ρ(e) of the control law: sgn(e) (the paper's), clip(e/ε, −1, 1) or tanh(e/ε)."""
    if robust == ROBUST_SAT:
        return min(max(e / width, -1.0), 1.0)
    if robust == ROBUST_TANH:
        return math.tanh(e / width)
    return 1.0 if e > 0.0 else (-1.0 if e < 0.0 else 0.0)  # sgn, sgn(0) = 0


@jit
def solve_gain(a, b, n):
    """u = g⁻¹ v in place: ``a`` (n·n, g row by row) is overwritten by its elimination and
    ``b`` (n, v) by u. Gaussian elimination with partial pivoting, allocation-free.

    Returns 0, or :data:`GAIN_SINGULAR` where an entry of g is not finite or a pivot is at
    most n·ε_mach·max|g_ij| (g singular to working precision); ``b`` is then not u.
    """
    big = 0.0
    for k in range(n * n):
        if not math.isfinite(a[k]):
            return GAIN_SINGULAR
        big = max(big, abs(a[k]))
    tol = n * _EPS * big
    for c in range(n):
        p = c
        best = abs(a[c * n + c])
        for r in range(c + 1, n):
            if abs(a[r * n + c]) > best:
                best = abs(a[r * n + c])
                p = r
        if not best > tol:
            return GAIN_SINGULAR
        if p != c:
            for k in range(c, n):
                tmp = a[c * n + k]
                a[c * n + k] = a[p * n + k]
                a[p * n + k] = tmp
            tmp = b[c]
            b[c] = b[p]
            b[p] = tmp
        pivot = a[c * n + c]
        for r in range(c + 1, n):
            m = a[r * n + c] / pivot
            for k in range(c + 1, n):
                a[r * n + k] -= m * a[c * n + k]
            b[r] -= m * b[c]
    for c in range(n - 1, -1, -1):
        s = b[c]
        for k in range(c + 1, n):
            s -= a[c * n + k] * b[k]
        b[c] = s / a[c * n + c]
    return 0


@jit
def project(theta, lam, theta_bar_sq, dt):
    """θ̂ ← θ̂ + dt θ̂̇ of the projection law (the authors' ``proj.m``): θ̂̇ = Λ if
    ‖θ̂‖² < θ̄² or θ̂ᵀΛ ≤ 0, else Λ − θ̂ (θ̂ᵀΛ / ‖θ̂‖²)."""
    tl = 0.0
    tt = 0.0
    for k in range(theta.shape[0]):
        tl += theta[k] * lam[k]
        tt += theta[k] * theta[k]
    if tt < theta_bar_sq or tl <= 0.0:
        for k in range(theta.shape[0]):
            theta[k] += dt * lam[k]
    else:
        c = tl / tt
        for k in range(theta.shape[0]):
            theta[k] += dt * (lam[k] - theta[k] * c)
