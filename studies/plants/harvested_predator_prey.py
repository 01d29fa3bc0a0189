"""The Lotka–Volterra predator–prey model under Schaefer harvesting: ẋ = f(x) + g(x) u.

A. J. Lotka, "Elements of Physical Biology" (1925) and V. Volterra, "Variazioni e
fluttuazioni del numero d'individui in specie animali conviventi" (1926): prey x1 and
predators x2, x1' = α x1 − β x1 x2, x2' = δ x1 x2 − γ x2. Each species is harvested with an
effort E_i, and the catch is proportional to effort and stock, h_i = q_i E_i x_i (M. B.
Schaefer, Bull. Inter-Am. Trop. Tuna Comm. 1(2), 1954; C. W. Clark, "Mathematical
Bioeconomics", 2nd ed., Wiley 1990, ch. 1 and 9). With the efforts as the inputs, u = E,

    ẋ = f(x) + g(x) u,  f(x) = (α x1 − β x1 x2, δ x1 x2 − γ x2),  g(x) = −diag(q1 x1, q2 x2):

a fully actuated plant (two inputs, two states) whose input gain depends on the state and
is invertible while both populations are positive. α = 2/3, β = 4/3, γ = δ = 1 are the
textbook values of the model (its cycle around the equilibrium (γ/δ, α/β) = (1, 0.5));
q1 = q2 = 1 (effort in units of catchability). Plain numpy: Numba compiles it as written.
"""

import numpy as np


def drift(x, params):
    """f(x): the unharvested predator–prey dynamics."""
    return np.array([params.alpha * x[0] - params.beta * x[0] * x[1],
                     params.delta * x[0] * x[1] - params.gamma * x[1]])


def gain(x, params):
    """g(x) = −diag(q1 x1, q2 x2): the catch per unit effort of each species."""
    return np.array([[-params.q1 * x[0], 0.0], [0.0, -params.q2 * x[1]]])
