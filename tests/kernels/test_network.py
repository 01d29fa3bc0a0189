"""Network kernels (``network_layout``, ``forward``, ``phi_prime``, ``phi_prime_t_e``) vs naive.

References: the paper's eq:ResNet1_arch / eq:eta_p_recursion (forward) and eq:Phi_prime,
eq:Phi_p_prime, eq:Lambda_p, eq:Lambda_p0, eq:Lambda_pj, eq:Phi_pj (Jacobian), transcribed
in ``naive.py``; the flat layout and the "authors-code" wiring of ``docs/kernel-api.md``.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from resnet_mc.kernels import forward, network_layout, phi_prime, phi_prime_t_e

from . import naive
from .cases import NETWORK_CASES, case_id, fd_jacobian, fd_tolerance, random_theta

JAC_RTOL = 1e-12


def _assert_close(actual, desired, rtol=JAC_RTOL):
    """Elementwise closeness with an absolute floor at ``rtol`` times the array's scale."""
    desired = np.asarray(desired)
    scale = max(1.0, float(np.abs(desired).max(initial=0.0)))
    np.testing.assert_allclose(actual, desired, rtol=rtol, atol=rtol * scale)


def _setup(case, seed=0, scale=0.5):
    kind, n, kw = case
    layout = network_layout(kind, n, **kw)
    net = naive.describe(kind, n, **kw)
    theta = random_theta(net.n_weights, seed=seed, scale=scale)
    rng = np.random.default_rng(seed + 100)
    x = rng.uniform(-1.5, 1.5, n)
    e = rng.normal(size=n)
    return layout, net, theta, x, e


# ---------------------------------------------------------------------------------------
# Layout
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("case", NETWORK_CASES, ids=case_id)
def test_layout_fields(case):
    kind, n, kw = case
    layout = network_layout(kind, n, **kw)
    net = naive.describe(kind, n, **kw)
    assert layout.kind == kind and layout.n == n
    assert bool(layout.shortcut) == (kind in ("resnet", "identity"))
    for name in ("fan_in", "fan_out", "offset", "block_start"):
        arr = getattr(layout, name)
        assert isinstance(arr, np.ndarray) and arr.dtype == np.int64, name
    shapes = list(zip(layout.fan_in.tolist(), layout.fan_out.tolist(), strict=True))
    assert shapes == net.shapes
    assert layout.offset.tolist() == net.offsets
    assert int(layout.offset[-1]) == layout.n_weights == net.n_weights
    assert int(layout.block_start[-1]) == len(shapes)
    # blocks reproduce the independent description, and every block maps n -> n
    assert naive.from_layout(layout).blocks == net.blocks
    for p in range(len(layout.block_start) - 1):
        lo, hi = int(layout.block_start[p]), int(layout.block_start[p + 1])
        if hi > lo:
            assert layout.fan_in[lo] == n and layout.fan_out[hi - 1] == n
            assert np.all(layout.fan_out[lo:hi - 1] == layout.fan_in[lo + 1:hi])


@pytest.mark.parametrize(
    ("kind", "kw", "n_weights", "n_matrices"),
    [
        ("resnet", dict(blocks=10, hidden_layers=1, width=10), 2000, 20),
        ("fully-connected", dict(blocks=10, hidden_layers=1, width=10), 2000, 20),
        ("shallow", dict(width=10), 200, 2),
        ("shallow", dict(width=100), 2000, 2),
        ("identity", {}, 0, 0),
        ("none", {}, 0, 0),
    ],
)
def test_layout_paper_configs(kind, kw, n_weights, n_matrices):
    layout = network_layout(kind, 10, **kw)
    assert layout.n_weights == n_weights
    assert len(layout.fan_in) == len(layout.fan_out) == n_matrices
    assert len(layout.offset) == n_matrices + 1


def test_layout_default_width_is_n():
    assert network_layout("resnet", 7, blocks=2).n_weights == 2 * 2 * 49
    assert network_layout("shallow", 7).n_weights == 2 * 49


@pytest.mark.parametrize(
    ("args", "kw", "argname"),
    [
        (("resnet-ish", 3), {}, "kind"),
        (("resnet", 3), dict(blocks=0), "blocks"),
        (("fully-connected", 3), dict(blocks=-1), "blocks"),
        (("resnet", 3), dict(width=0), "width"),
        (("shallow", 3), dict(width=0), "width"),
        (("resnet", 0), {}, "n"),
        (("none", 0), {}, "n"),
        (("shallow", 3), dict(blocks=2), "blocks"),
        (("shallow", 3), dict(hidden_layers=2), "hidden_layers"),
        (("resnet", 3), dict(hidden_layers=0), "hidden_layers"),  # paper: k_p > 0
        (("fully-connected", 3), dict(hidden_layers=0), "hidden_layers"),
    ],
)
def test_layout_bad_arguments(args, kw, argname):
    with pytest.raises(ValueError, match=argname):
        network_layout(*args, **kw)


def test_bad_gradient_layout():
    layout, _, theta, x, e = _setup(NETWORK_CASES[0])
    with pytest.raises(ValueError):
        phi_prime_t_e(layout, x, theta, e, "column-major")


@pytest.mark.parametrize("fun", [forward, phi_prime, phi_prime_t_e],
                         ids=["forward", "phi_prime", "phi_prime_t_e"])
def test_wrong_theta_length(fun):
    layout, _, theta, x, e = _setup(NETWORK_CASES[0])
    args = (e,) if fun is phi_prime_t_e else ()
    for bad in (theta[:-1], np.concatenate([theta, [0.0]])):
        with pytest.raises(ValueError):
            fun(layout, x, bad, *args)


# ---------------------------------------------------------------------------------------
# forward / phi_prime / phi_prime_t_e vs the naive transcription
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("case", NETWORK_CASES, ids=case_id)
def test_forward_matches_naive(case):
    layout, net, theta, x, _ = _setup(case)
    out = forward(layout, x, theta)
    assert out.shape == (net.n,) and out.dtype == np.float64
    _assert_close(out, naive.forward(net, x, theta), rtol=1e-13)


@pytest.mark.parametrize("case", NETWORK_CASES, ids=case_id)
def test_phi_prime_matches_naive(case):
    layout, net, theta, x, _ = _setup(case, seed=1)
    jac = phi_prime(layout, x, theta)
    assert jac.shape == (net.n, net.n_weights) and jac.dtype == np.float64
    _assert_close(jac, naive.phi_prime(net, x, theta))


@pytest.mark.parametrize("case", NETWORK_CASES, ids=case_id)
def test_phi_prime_t_e_matches_naive_and_transpose(case):
    layout, net, theta, x, e = _setup(case, seed=2)
    g = phi_prime_t_e(layout, x, theta, e)
    assert g.shape == (net.n_weights,) and g.dtype == np.float64
    _assert_close(g, naive.phi_prime_t_e(net, x, theta, e))
    _assert_close(g, phi_prime(layout, x, theta).T @ e)
    # the default layout is "consistent": equal to it, and unequal to "authors-code"
    # wherever some weight matrix is not a vector (there the two layouts differ)
    np.testing.assert_array_equal(phi_prime_t_e(layout, x, theta, e, "consistent"), g)
    if any(min(a, b) > 1 for a, b in zip(layout.fan_in, layout.fan_out, strict=True)):
        assert not np.array_equal(phi_prime_t_e(layout, x, theta, e, "authors-code"), g)


@pytest.mark.parametrize("case", NETWORK_CASES, ids=case_id)
def test_jacobian_matches_finite_differences(case):
    layout, net, theta, x, e = _setup(case, seed=3)
    fd = fd_jacobian(lambda th: forward(layout, x, th), theta)
    np.testing.assert_allclose(phi_prime(layout, x, theta), fd, rtol=0, atol=fd_tolerance(fd))
    fd_g = fd_jacobian(lambda th: np.atleast_1d(e @ forward(layout, x, th)), theta)[0]
    np.testing.assert_allclose(phi_prime_t_e(layout, x, theta, e), fd_g, rtol=0,
                               atol=fd_tolerance(fd_g))


@pytest.mark.parametrize("case", NETWORK_CASES, ids=case_id)
def test_authors_code_is_blockwise_transpose(case):
    layout, net, theta, x, e = _setup(case, seed=4)
    g = phi_prime_t_e(layout, x, theta, e, "consistent")
    ga = phi_prime_t_e(layout, x, theta, e, "authors-code")
    assert ga.shape == g.shape
    off = layout.offset
    for i, (a, b) in enumerate(zip(layout.fan_in, layout.fan_out, strict=True)):
        block = g[off[i]:off[i + 1]].reshape(a, b)
        np.testing.assert_array_equal(ga[off[i]:off[i + 1]], block.T.ravel())
    # and against the unpermuted Kronecker formula of the paper
    _assert_close(ga, naive.phi_prime_t_e_authors_kron(net, x, theta, e))


def test_none_architecture_is_zero():
    layout = network_layout("none", 3)
    x, e, theta = np.array([1.0, -2.0, 0.5]), np.ones(3), np.zeros(0)
    np.testing.assert_array_equal(forward(layout, x, theta), np.zeros(3))
    assert phi_prime(layout, x, theta).shape == (3, 0)
    assert phi_prime_t_e(layout, x, theta, e).shape == (0,)


def test_identity_architecture_is_the_shortcut_alone():
    """Φ(x) = x with no weights: what the ResNet outputs at zero weights, bit for bit."""
    layout = network_layout("identity", 3)
    x, e, theta = np.array([1.0, -2.0, 0.5]), np.ones(3), np.zeros(0)
    assert layout.n_weights == 0 and layout.shortcut
    np.testing.assert_array_equal(forward(layout, x, theta), x)
    resnet = network_layout("resnet", 3, blocks=2, width=4)
    np.testing.assert_array_equal(forward(resnet, x, np.zeros(resnet.n_weights)), x)
    assert phi_prime(layout, x, theta).shape == (3, 0)
    assert phi_prime_t_e(layout, x, theta, e).shape == (0,)


def test_paper_resnet_against_naive_and_fd_subset():
    """The paper's ResNet (10 blocks x 1 hidden layer x 10 neurons, P = 2000)."""
    kw = dict(blocks=10, hidden_layers=1, width=10)
    layout, net = network_layout("resnet", 10, **kw), naive.describe("resnet", 10, **kw)
    theta = random_theta(2000, seed=5, scale=0.3)
    rng = np.random.default_rng(6)
    x, e = rng.uniform(0, 2, 10), rng.normal(size=10)
    jac = phi_prime(layout, x, theta)
    _assert_close(forward(layout, x, theta), naive.forward(net, x, theta), rtol=1e-13)
    _assert_close(jac, naive.phi_prime(net, x, theta))
    _assert_close(phi_prime_t_e(layout, x, theta, e), jac.T @ e)
    cols = rng.choice(2000, size=40, replace=False)
    h = 1e-6
    for k in cols:
        tp, tm = theta.copy(), theta.copy()
        tp[k] += h
        tm[k] -= h
        fd = (forward(layout, x, tp) - forward(layout, x, tm)) / (2 * h)
        np.testing.assert_allclose(jac[:, k], fd, rtol=0, atol=fd_tolerance(jac))


def test_fully_connected_gradient_vanishes_relative_to_resnet():
    """Remark rem:vanishing gradient: same weights, first block's gradient is far smaller."""
    kw = dict(blocks=10, hidden_layers=1, width=10)
    theta = random_theta(2000, seed=7, scale=0.05)
    x = np.full(10, 0.7)
    res = phi_prime(network_layout("resnet", 10, **kw), x, theta)[:, :200]
    fc = phi_prime(network_layout("fully-connected", 10, **kw), x, theta)[:, :200]
    assert np.linalg.norm(fc) < 1e-6 * np.linalg.norm(res)


# ---------------------------------------------------------------------------------------
# Random shapes (hypothesis)
# ---------------------------------------------------------------------------------------
@st.composite
def network_cases(draw):
    kind = draw(st.sampled_from(["resnet", "fully-connected", "shallow"]))
    n = draw(st.integers(1, 6))
    width = draw(st.integers(1, 7))
    if kind == "shallow":
        kw = dict(width=width)
    else:
        kw = dict(blocks=draw(st.integers(1, 4)), hidden_layers=draw(st.integers(1, 3)),
                  width=width)
    return kind, n, kw


@settings(max_examples=40, deadline=None)
@given(case=network_cases(), seed=st.integers(0, 2**31 - 1),
       scale=st.sampled_from([0.05, 0.5, 1.5]))
def test_random_networks_match_naive(case, seed, scale):
    layout, net, theta, x, e = _setup(case, seed=seed, scale=scale)
    assert layout.n_weights == net.n_weights
    _assert_close(forward(layout, x, theta), naive.forward(net, x, theta), rtol=1e-13)
    jac = naive.phi_prime(net, x, theta)
    _assert_close(phi_prime(layout, x, theta), jac)
    _assert_close(phi_prime_t_e(layout, x, theta, e), jac.T @ e)
    _assert_close(phi_prime_t_e(layout, x, theta, e, "authors-code"),
                  naive.phi_prime_t_e(net, x, theta, e, "authors-code"))
