"""Self-checks of the naive reference (no kernels needed).

The reference Jacobian of ``naive.py`` is built from the paper's closed-form expressions
(eq:Phi_prime .. eq:Phi_pj); here it is checked against central finite differences of the
reference forward pass, so that a kernel/reference disagreement can be blamed reliably.
"""

from __future__ import annotations

import numpy as np
import pytest

from . import naive
from .cases import NETWORK_CASES, case_id, fd_jacobian, fd_tolerance, random_theta


@pytest.mark.parametrize("case", NETWORK_CASES, ids=case_id)
def test_naive_jacobian_matches_finite_differences(case):
    kind, n, kw = case
    net = naive.describe(kind, n, **kw)
    theta = random_theta(net.n_weights, seed=1)
    x = np.random.default_rng(2).uniform(-1.5, 1.5, n)
    jac = naive.phi_prime(net, x, theta)
    assert jac.shape == (n, net.n_weights)
    fd = fd_jacobian(lambda th: naive.forward(net, x, th), theta)
    np.testing.assert_allclose(jac, fd, rtol=0, atol=fd_tolerance(fd))


@pytest.mark.parametrize("case", NETWORK_CASES, ids=case_id)
def test_naive_authors_code_two_routes_agree(case):
    kind, n, kw = case
    net = naive.describe(kind, n, **kw)
    theta = random_theta(net.n_weights, seed=3)
    rng = np.random.default_rng(4)
    x, e = rng.normal(size=n), rng.normal(size=n)
    np.testing.assert_allclose(naive.phi_prime_t_e(net, x, theta, e, "authors-code"),
                               naive.phi_prime_t_e_authors_kron(net, x, theta, e),
                               rtol=1e-13, atol=1e-15)


def test_naive_paper_weight_counts():
    assert naive.describe("resnet", 10, blocks=10, hidden_layers=1, width=10).n_weights == 2000
    assert naive.describe("fully-connected", 10, blocks=10, width=10).n_weights == 2000
    assert naive.describe("shallow", 10, width=10).n_weights == 200
    assert naive.describe("shallow", 10, width=100).n_weights == 2000
    assert naive.describe("none", 10).n_weights == 0


def test_naive_zero_weights():
    """Zero weights: the ResNet is the identity (shortcuts), as is `identity`; others are 0."""
    x = np.array([0.3, -1.2, 2.0])
    for kind, expected in (("resnet", x), ("fully-connected", 0 * x), ("shallow", 0 * x),
                           ("identity", x), ("none", 0 * x)):
        net = naive.describe(kind, 3, blocks=1 if kind == "shallow" else 2, width=4)
        np.testing.assert_array_equal(naive.forward(net, x, np.zeros(net.n_weights)), expected)


def test_colstack_permutation():
    V = np.arange(6.0).reshape(2, 3)
    colstack = V.T.ravel()  # column-stacked vec(V)
    perm = naive.colstack_to_c_order(2, 3)
    np.testing.assert_array_equal(colstack[perm], V.ravel())


def test_naive_closed_loop_none_is_pure_feedback():
    """With no network and sigma_s = 0, e_dot = f(x) - sigma_e e: check one Euler step."""
    n, dt = 3, 1e-3
    net = naive.describe("none", n)
    rng = np.random.default_rng(0)
    A, x0, omega = rng.uniform(0, 0.1, (n, 6 * n)), rng.uniform(0, 2, n), rng.uniform(0, 20, n)
    m = naive.simulate(net, A, x0, omega, np.zeros(0), dt=dt, n_steps=1, sigma_e=2.0,
                       sigma_s=0.0, gamma=1.0)
    e0 = x0 - 0.5
    u0 = omega - 2.0 * e0
    x1 = x0 + dt * (naive.plant_drift(A, x0) + u0)
    assert m.steps == 1 and not m.diverged
    np.testing.assert_allclose(m.cost, (e0 @ e0 + 0.01 * u0 @ u0) * dt, rtol=1e-15)
    np.testing.assert_allclose(m.e_final, np.linalg.norm(x1 - 0.5 - np.sin(omega * dt)),
                               rtol=1e-15)
