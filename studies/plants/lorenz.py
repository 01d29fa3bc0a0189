"""The Lorenz system, ẋ = f(x) with f the drift below (Lorenz 1963, eqs. 25-27).

E. N. Lorenz, "Deterministic nonperiodic flow", Journal of the Atmospheric Sciences 20(2),
130-141 (1963): X' = -σX + σY, Y' = -XZ + rX - Y, Z' = XY - bZ, with σ = 10, r = 28 and
b = 8/3 the values of its numerical example. studies/lorenz.toml adds a full control input,
ẋ = f(x) + u, the class of plants of the paper. Plain numpy: Numba compiles it as written.
"""

import numpy as np


def drift(x, params):
    """f(x) of the Lorenz system: params.sigma, params.rho and params.beta are σ, r and b."""
    return np.array([
        params.sigma * (x[1] - x[0]),
        x[0] * (params.rho - x[2]) - x[1],
        x[0] * x[1] - params.beta * x[2],
    ])
