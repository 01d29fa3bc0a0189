"""Activations other than tanh: Φ, Φ′ and the closed loop against finite differences and naive.

Each of ``kernels.ACTIVATIONS`` is smooth, and its derivative enters the Jacobian Φ′ in
closed form (``kernels.activation``). Φ′ is checked against central finite differences of
the kernel's own Φ and against the naive twin's Kronecker formulas (``naive.py``, its own
φ and φ′ from their definitions); the closed loop of both kernels against the naive Euler
loop, and the two kernels against each other bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest

from resnet_mc.kernels import (
    ACTIVATIONS,
    forward,
    network_layout,
    phi_prime,
    phi_prime_t_e,
    simulate,
    simulate_trace,
)

from . import naive
from .cases import fd_jacobian, fd_tolerance, make_problem, random_theta
from .test_closed_loop import METHOD_RTOL, NAIVE_RTOL, assert_metrics_close, assert_row_matches

NETS = [("resnet", 3, dict(blocks=2, hidden_layers=2, width=4)),
        ("fully-connected", 3, dict(blocks=2, hidden_layers=1, width=5)),
        ("shallow", 4, dict(width=6))]
SIM = dict(dt=1e-3, n_steps=150, sigma_e=2.0, sigma_s=1.0, gamma=4.0)
#: The closed loop's nets: a ResNet and a fully-connected net of one hidden width, so that
#: each activation compiles one batched kernel (n = 3, w = 4) for both, not one per net.
LOOP_NETS = [NETS[0], ("fully-connected", 3, dict(blocks=2, hidden_layers=1, width=4))]


def _nets(kind, n, kw, activation):
    return (network_layout(kind, n, **kw, activation=activation),
            naive.describe(kind, n, **kw, activation=activation))


def test_the_naive_twin_knows_every_activation():
    assert tuple(naive.ACTIVATIONS) == ACTIVATIONS


@pytest.mark.parametrize("activation", ACTIVATIONS)
def test_naive_derivatives_are_the_derivatives(activation):
    """The twin's φ′ against central differences of its φ (the reference must be right)."""
    phi, dphi = naive.ACTIVATIONS[activation]
    z = np.linspace(-8.0, 8.0, 161)
    step = 1e-6
    np.testing.assert_allclose(dphi(z), (phi(z + step) - phi(z - step)) / (2 * step),
                               rtol=0, atol=1e-8)


@pytest.mark.parametrize("activation", ACTIVATIONS)
@pytest.mark.parametrize("net_case", NETS, ids=[c[0] for c in NETS])
def test_jacobian_against_finite_differences_and_naive(net_case, activation):
    kind, n, kw = net_case
    layout, net = _nets(kind, n, kw, activation)
    theta = random_theta(layout.n_weights, seed=3, scale=0.6)
    x = np.random.default_rng(4).uniform(-1.5, 1.5, n)
    e = np.random.default_rng(5).normal(size=n)
    jac = phi_prime(layout, x, theta)
    fd = fd_jacobian(lambda th: forward(layout, x, th), theta)
    np.testing.assert_allclose(jac, fd, rtol=0, atol=fd_tolerance(fd))
    np.testing.assert_allclose(jac, naive.phi_prime(net, x, theta), rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(forward(layout, x, theta), naive.forward(net, x, theta),
                               rtol=1e-13, atol=1e-14)
    for grad in ("consistent", "authors-code"):
        np.testing.assert_allclose(phi_prime_t_e(layout, x, theta, e, grad),
                                   naive.phi_prime_t_e(net, x, theta, e, grad),
                                   rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("activation", ACTIVATIONS)
@pytest.mark.parametrize("net_case", LOOP_NETS, ids=[c[0] for c in LOOP_NETS])
def test_closed_loop_against_naive(net_case, activation):
    kind, n, kw = net_case
    layout, net = _nets(kind, n, kw, activation)
    prob = make_problem(n, seed=6)
    theta0 = random_theta(layout.n_weights, seed=7, scale=0.4, rows=3)
    kw_sim = {**SIM, "adaptation": "e-mod", "sigma_theta": 0.5}
    batched = simulate(layout, *prob, theta0, method="batched", **kw_sim)
    per_run = simulate(layout, *prob, theta0, method="per-run", **kw_sim)
    assert_metrics_close(batched, per_run, METHOD_RTOL)
    for row, th in enumerate(theta0):
        assert_row_matches(batched, row, naive.simulate(net, *prob, th, **kw_sim), NAIVE_RTOL)
    trace = simulate_trace(layout, *prob, theta0[1], **kw_sim)
    assert_metrics_close(trace.metrics, simulate(layout, *prob, theta0[1:2], **kw_sim),
                         METHOD_RTOL)


def test_every_activation_is_its_own_network():
    kind, n, kw = NETS[0]
    prob = make_problem(n, seed=8)
    theta0 = random_theta(network_layout(kind, n, **kw).n_weights, seed=9, scale=0.4, rows=1)
    costs = {a: float(simulate(_nets(kind, n, kw, a)[0], *prob, theta0, **SIM).cost[0])
             for a in ACTIVATIONS}
    assert len(set(costs.values())) == len(ACTIVATIONS), costs


def test_bad_activations_are_refused():
    with pytest.raises(ValueError, match="activation must be one of tanh, sigmoid"):
        network_layout("resnet", 3, activation="relu")
    with pytest.raises(ValueError, match="no hidden layer"):
        network_layout("identity", 3, activation="swish")
    assert network_layout("none", 3).activation == "tanh"
