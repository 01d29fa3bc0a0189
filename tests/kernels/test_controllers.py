"""The controllers beyond the paper's (issue 28) vs the naive twin and independent numpy.

Boundary-layer robust terms (ρ = clip(e/ε, −1, 1), tanh(e/ε)), the projection law (the
authors' ``proj.m``), and an input gain ẋ = f(x, t) + g(x, t) u + d with u = g(x̂, t)⁻¹ v
(:mod:`resnet_mc.kernels.closed_loop`). Few kernel variants are compiled: the tanh robust
term on the paper's plant, and one user-plant variant (an input gain, a given reference, a
shared disturbance, the sat robust term) that every other test here, and the pipeline's
tests of issue 28, reuse.
"""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from resnet_mc.kernels import (
    GAIN_SINGULAR,
    RunMetrics,
    Scenario,
    network_layout,
    simulate,
    simulate_trace,
    sinusoid_tables,
)
from resnet_mc.kernels.controller import solve_gain

from . import naive
from .cases import make_problem, random_theta
from .test_closed_loop import FLOAT_FIELDS, NAIVE_RTOL

N_STEPS, DT = 300, 1e-3
GAINS = dict(sigma_e=2.0, sigma_s=1.0, gamma=5.0)


def _assert_metrics(got: RunMetrics, row: int, ref: naive.NaiveMetrics, rtol: float) -> None:
    assert (got.diverged[row], got.steps[row]) == (ref.diverged, ref.steps)
    for name in FLOAT_FIELDS:
        np.testing.assert_allclose(getattr(got, name)[row], getattr(ref, name), rtol=rtol,
                                   err_msg=name)


# ---- the robust term and the projection law on the paper's plant ------------------------

@pytest.fixture(scope="module")
def paper_case():
    layout = network_layout("shallow", 4, width=6)  # the paper-bits tests' batched shape
    net = naive.describe("shallow", 4, width=6)
    problem = make_problem(4, 11)
    theta0 = np.stack([random_theta(layout.n_weights, s, 0.5) for s in range(3)])
    return layout, net, problem, theta0


@pytest.mark.parametrize("robust", ["sgn", "tanh"])
def test_a_robust_term_is_the_naive_twins(paper_case, robust):
    """σ_s ρ(e) with ρ = sgn (the paper's) or tanh(e/ε), ε = 0.05, per run as the naive
    loop; ``method="batched"`` runs the boundary layer in the per-run kernel, the same
    numbers. (sat: the user-plant variant below.)"""
    layout, net, p, theta0 = paper_case
    kw = dict(robust=robust, robust_width=0.05 if robust != "sgn" else 0.0)
    got = simulate(layout, p.A, p.x0, p.omega, theta0, dt=DT, n_steps=N_STEPS, method="per-run",
                   **GAINS, **kw)
    batched = simulate(layout, p.A, p.x0, p.omega, theta0, dt=DT, n_steps=N_STEPS, **GAINS,
                       **kw)
    assert batched.cost.tobytes() == got.cost.tobytes()
    for row, th in enumerate(theta0):
        ref = naive.simulate(net, p.A, p.x0, p.omega, th, dt=DT, n_steps=N_STEPS, **GAINS, **kw)
        _assert_metrics(got, row, ref, NAIVE_RTOL)
    if robust == "tanh":  # a boundary layer is not sgn: the test can tell them apart
        sgn = simulate(layout, p.A, p.x0, p.omega, theta0, dt=DT, n_steps=N_STEPS, **GAINS)
        assert not np.allclose(sgn.cost, got.cost, rtol=1e-6)


def test_the_projection_law_is_the_naive_twins(paper_case):
    """adaptation = "projection" (proj.m) with a θ̄ the runs reach: per run as the naive
    loop, and unlike the gradient law's."""
    layout, net, p, theta0 = paper_case
    theta_bar = 0.9 * float(np.linalg.norm(theta0, axis=1).min())  # active from the start
    kw = dict(adaptation="projection", theta_bar=theta_bar)
    got = simulate(layout, p.A, p.x0, p.omega, theta0, dt=DT, n_steps=N_STEPS, **GAINS, **kw)
    for row, th in enumerate(theta0):
        ref = naive.simulate(net, p.A, p.x0, p.omega, th, dt=DT, n_steps=N_STEPS, **GAINS, **kw)
        _assert_metrics(got, row, ref, NAIVE_RTOL)
    gradient = simulate(layout, p.A, p.x0, p.omega, theta0, dt=DT, n_steps=N_STEPS, **GAINS)
    assert not np.allclose(gradient.cost, got.cost, rtol=1e-9)


def test_projection_keeps_the_weights_in_the_ball():
    """A run whose gradient law takes ‖θ̂‖ to about 9 θ̄ (γ = 10 from small weights): the
    projection law holds max ‖θ̂(t)‖ within θ̄ + O(dt): under 5 % past θ̄ at dt = 1e-3, and
    at least four times closer at dt/4 (same horizon), having reached θ̄."""
    layout = network_layout("shallow", 3, width=4)
    p = make_problem(3, 5)
    theta0 = random_theta(layout.n_weights, 3, 0.05)
    theta_bar = 0.5
    past = []
    for dt, n_steps in ((1e-3, 2000), (2.5e-4, 8000)):
        kw = dict(dt=dt, n_steps=n_steps, sigma_e=2.0, sigma_s=1.0, gamma=10.0,
                  weight_indices=np.arange(layout.n_weights))
        free = simulate_trace(layout, p.A, p.x0, p.omega, theta0, **kw)
        assert np.linalg.norm(free.weights, axis=1).max() > 5 * theta_bar
        held = simulate_trace(layout, p.A, p.x0, p.omega, theta0, adaptation="projection",
                              theta_bar=theta_bar, **kw)
        assert not held.metrics.diverged[0]
        past.append(np.linalg.norm(held.weights, axis=1).max() - theta_bar)
    assert 0.0 <= past[0] < 0.05 * theta_bar
    assert past[1] <= past[0] / 4


# ---- the linear solve of u = g⁻¹ v -------------------------------------------------------

def test_solve_gain_is_numpys_solve_and_refuses_a_singular_g():
    """Partial pivoting (a zero on the diagonal, a tiny pivot) gives numpy.linalg.solve's u
    to 1e-13; a singular g (exactly, or to working precision) and a NaN are GAIN_SINGULAR."""
    rng = np.random.default_rng(0)
    cases = [rng.normal(size=(n, n)) for n in (1, 2, 3, 5, 8)]
    cases += [np.array([[0.0, 1.0], [1.0, 0.0]]), np.array([[1e-12, 1.0], [1.0, 1.0]])]
    for g in cases:
        v = rng.normal(size=g.shape[0])
        u = v.copy()
        assert solve_gain(g.ravel().copy(), u, g.shape[0]) == 0
        np.testing.assert_allclose(u, np.linalg.solve(g, v), rtol=1e-13, atol=1e-13)
    for g in (np.zeros((2, 2)), np.array([[1.0, 2.0], [2.0, 4.0]]),
              np.array([[1.0, 1.0], [1.0, 1.0 + 1e-17]]), np.array([[1.0, np.nan], [0.0, 1.0]]),
              np.array([[np.inf, 0.0], [0.0, 1.0]])):
        assert solve_gain(g.ravel().copy(), np.ones(2), 2) == GAIN_SINGULAR


# ---- an input gain: the user-plant variant ------------------------------------------------

@njit
def _drift(x, t, params):
    return np.array([-params[0] * x[0] + x[1] * x[1], -x[1] + 0.5 * np.sin(2.0 * t)])


@njit
def _gain(x, t, params):
    """A full, state- and time-dependent g (pivoting happens where |g10| > |g00|)."""
    return np.array([[1.0 + 0.5 * np.cos(x[1]), 0.3 + t], [0.8 * np.sin(x[0]), 2.0 + x[0] * x[0]]])


def _naive_gain(x, t):
    return np.array([[1.0 + 0.5 * np.cos(x[1]), 0.3 + t], [0.8 * np.sin(x[0]), 2.0 + x[0] * x[0]]])


@njit
def _singular_from(x, t, params):
    """diag(1, 1) until t = params[1], then diag(1, 0): singular from that step on."""
    return np.array([[1.0, 0.0], [0.0, 1.0 if t < params[1] else 0.0]])


def gain_scenario(drift, gain, params, n_steps=N_STEPS, dt=DT):
    """The user-plant variant every input-gain test shares: a reference 1 + 0.5 sin(ω t),
    a disturbance 0.2 sin(3 t + 1), the sat robust term (at the call)."""
    xd, xd_dot = sinusoid_tables(1.0, 0.5, np.array([1.0, 2.0]), 0.0, dt=dt, n_steps=n_steps)
    d, _ = sinusoid_tables(0.0, 0.2, 3.0, np.array([1.0, 0.0]), dt=dt, n_steps=n_steps)
    return Scenario(drift=drift, params=params, reference=(xd, xd_dot),
                    disturbance=d[:n_steps], input_gain=gain), (xd, xd_dot, d[:n_steps])


SAT = dict(robust="sat", robust_width=0.05)


@pytest.mark.parametrize("kind", ["none", "shallow"])
def test_an_input_gain_is_an_independent_numpy_euler_loop(kind):
    """ẋ = f(x, t) + g(x, t) u + d, u = g(x, t)⁻¹ v, against numpy's loop (np.linalg.solve,
    g @ u): to 1e-12 relative without a network (Φ ≡ 0), to the naive tolerance with one."""
    layout = network_layout(kind, 2, **({"width": 3} if kind == "shallow" else {}))
    net = naive.describe(kind, 2, **({"width": 3} if kind == "shallow" else {}))
    params = np.array([0.7])
    scenario, (xd, xd_dot, d) = gain_scenario(_drift, _gain, params)
    theta0 = np.stack([random_theta(layout.n_weights, s, 0.3) for s in range(2)])
    x0 = np.array([0.9, 1.1])
    got = simulate(layout, None, x0, None, theta0, dt=DT, n_steps=N_STEPS, **GAINS, **SAT,
                   scenario=scenario)
    rtol = 1e-12 if kind == "none" else NAIVE_RTOL
    for row, th in enumerate(theta0):
        ref = naive.simulate(
            net, None, x0, None, th, dt=DT, n_steps=N_STEPS, **GAINS, **SAT,
            drift=lambda x, t: np.array([-0.7 * x[0] + x[1] * x[1], -x[1] + 0.5 * np.sin(2 * t)]),
            reference=lambda t: (xd[round(t / DT)], xd_dot[round(t / DT)]), disturbance=d,
            input_gain=_naive_gain)
        _assert_metrics(got, row, ref, rtol)


def test_a_singular_gain_stops_the_run_with_its_status_and_t():
    """g singular from t = 0.1 s on: each run stops at that step (i = 100) with
    plant_fault GAIN_SINGULAR, not diverged, t_end = i·dt, its metrics +inf; no crash."""
    layout = network_layout("shallow", 2, width=3)
    theta0 = np.stack([random_theta(layout.n_weights, s, 0.3) for s in range(2)])
    scenario, _ = gain_scenario(_drift, _singular_from, np.array([0.7, 0.1]))
    got = simulate(layout, None, np.array([0.9, 1.1]), None, theta0, dt=DT, n_steps=N_STEPS,
                   **GAINS, **SAT, scenario=scenario)
    assert got.plant_fault.tolist() == [GAIN_SINGULAR] * 2
    assert not got.diverged.any() and got.steps.tolist() == [100, 100]
    np.testing.assert_array_equal(got.t_end, 100 * DT)
    assert np.isinf(got.cost).all()


def test_the_trace_records_u_v_and_d():
    """simulate_trace's u, v and d: v is the control law, u = g(x, t)⁻¹ v (so g u = v at
    every step), d the disturbance table; u's norm is the recorded ‖u‖."""
    layout = network_layout("shallow", 2, width=3)
    scenario, (_, _, d) = gain_scenario(_drift, _gain, np.array([0.7]))
    tr = simulate_trace(layout, None, np.array([0.9, 1.1]), None,
                        random_theta(layout.n_weights, 0, 0.3), dt=DT, n_steps=N_STEPS,
                        **GAINS, **SAT, record_every=3, scenario=scenario)
    assert tr.u.shape == tr.v.shape == tr.d.shape == (100, 2)
    np.testing.assert_array_equal(tr.d, d[::3])
    np.testing.assert_allclose(np.linalg.norm(tr.u, axis=1), tr.u_norm, rtol=1e-15)
    for k, t in enumerate(tr.t):
        np.testing.assert_allclose(_naive_gain(tr.x[k], t) @ tr.u[k], tr.v[k], rtol=1e-12)
    assert not np.allclose(tr.u, tr.v)
