"""The forced Duffing oscillator as a first-order system, ẋ = f(x, t) (Duffing 1918).

ẍ + δẋ + αx + βx³ = γ cos ωt, the form and letters of I. Kovacic and M. J. Brennan (eds.),
"The Duffing Equation: Nonlinear Oscillators and their Behaviour", Wiley (2011), ch. 1,
here with x = (x, ẋ): ẋ1 = x2, ẋ2 = −δ x2 − α x1 − β x1³ + γ cos ωt. Its values are the
double-well oscillator of J. Guckenheimer and P. Holmes, "Nonlinear Oscillations, Dynamical
Systems, and Bifurcations of Vector Fields", Springer (1983), §2.2, ẍ + δẋ − x + x³ =
γ cos ωt: α = −1, β = 1, with δ = 0.25, γ = 0.3, ω = 1, where the unforced oscillator
has two wells at x = ±1 and the forced one a strange attractor. studies/duffing.toml draws
δ, α and β per plant seed around those values and actuates both states, ẋ = f(x, t) + u,
the paper's class of plants. Plain numpy and math: Numba compiles it as written.
"""

import math

import numpy as np


def drift(x, t, params):
    """f(x, t) of the forced Duffing oscillator at time t (s); params: delta, alpha, beta,
    gamma, omega. x1³ is written x1·x1·x1, so that a numpy transcription of it is the same
    arithmetic to the last bit."""
    restoring = params.alpha * x[0] + params.beta * (x[0] * x[0] * x[0])
    return np.array([x[1], -params.delta * x[1] - restoring
                     + params.gamma * math.cos(params.omega * t)])
