"""The van der Pol oscillator as a first-order system, ẋ = f(x) (van der Pol 1926).

B. van der Pol, "On relaxation-oscillations", The London, Edinburgh, and Dublin
Philosophical Magazine and Journal of Science 2(11), 978-992 (1926): v'' - ε(1 - v²)v' + v = 0,
here with x = (v, v'): x1' = x2, x2' = μ(1 - x1²)x2 - x1 (μ = ε). A standard benchmark of
adaptive and neural-network control; studies/van-der-pol.toml actuates both states,
ẋ = f(x) + u, the class of plants of the paper. Plain numpy: Numba compiles it as written.
"""

import numpy as np


def drift(x, params):
    """f(x) of the van der Pol oscillator; params.mu is μ."""
    return np.array([x[1], params.mu * (1.0 - x[0] * x[0]) * x[1] - x[0]])
