"""Scenarios in the kernels: a user's plant, a given reference, a disturbance, measurement noise.

Each part of a ``kernels.Scenario`` against the naive Euler loop (``naive.simulate`` with its
``drift``, ``reference``, ``disturbance`` and ``noise``, written from docs/scenarios.md),
both kernels against each other bit for bit, and the scenario that spells out the paper's
own world against the paper's kernel, bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from resnet_mc.kernels import Scenario, network_layout, simulate, simulate_trace
from resnet_mc.kernels.precompile import watch_compiles

from . import naive
from .cases import make_problem, random_theta
from .test_closed_loop import (
    METHOD_RTOL,
    NAIVE_RTOL,
    _mixed_batch,
    assert_metrics_close,
    assert_row_matches,
)

N_STEPS = 200
SIM = dict(dt=1e-3, n_steps=N_STEPS, sigma_e=3.0, sigma_s=1.0, gamma=4.0)
LAYOUT_ARGS = ("resnet", 3, dict(blocks=2, hidden_layers=1, width=4))


@njit
def lorenz_drift(x, params):
    sigma, rho, beta = params[0], params[1], params[2]
    return np.array([sigma * (x[1] - x[0]), x[0] * (rho - x[2]) - x[1],
                     x[0] * x[1] - beta * x[2]])


def _nets(kind="resnet", n=3, kw=None):
    kw = LAYOUT_ARGS[2] if kw is None else kw
    return network_layout(kind, n, **kw), naive.describe(kind, n, **kw)


def _sinusoid(offset, amplitude, omega, phase, n_steps=N_STEPS, dt=SIM["dt"]):
    t = np.arange(n_steps + 1)[:, None] * dt
    return (offset + amplitude * np.sin(omega * t + phase),
            amplitude * omega * np.cos(omega * t + phase))


def _reference_function(offset, amplitude, omega, phase):
    return lambda t: (offset + amplitude * np.sin(omega * t + phase),
                      amplitude * omega * np.cos(omega * t + phase))


def _check(layout, net, prob, theta0, scenario, naive_kw, kw_sim=None):
    """Both kernels agree bit for bit, each row matches the naive loop, the trace too."""
    kw_sim = SIM if kw_sim is None else kw_sim
    batched = simulate(layout, *prob, theta0, method="batched", scenario=scenario, **kw_sim)
    per_run = simulate(layout, *prob, theta0, method="per-run", scenario=scenario, **kw_sim)
    assert_metrics_close(batched, per_run, METHOD_RTOL)
    for row, th in enumerate(theta0):
        assert_row_matches(batched, row,
                           naive.simulate(net, *prob, th, **kw_sim, **naive_kw(row)), NAIVE_RTOL)
    one = scenario._replace(**{k: v[1:2] for k, v in scenario._asdict().items()
                               if k in ("disturbance", "measurement_noise") and v is not None
                               and v.ndim == 3})
    trace = simulate_trace(layout, *prob, theta0[1], scenario=one, **kw_sim)
    assert_metrics_close(trace.metrics, simulate(layout, *prob, theta0[1:2], scenario=one,
                                                 **kw_sim), METHOD_RTOL)
    return batched


def test_the_paper_spelled_out_as_a_scenario_is_the_paper():
    """The sinusoid of ω given as tables and a zero disturbance: the paper's numbers exactly."""
    layout, _ = _nets()
    prob = make_problem(3, seed=1)
    theta0 = random_theta(layout.n_weights, seed=2, scale=0.3, rows=5)
    xd, xd_dot = (np.empty((N_STEPS + 1, 3)) for _ in range(2))
    for i in range(N_STEPS + 1):  # the kernels' own arithmetic, libm's sin and cos
        t = i * SIM["dt"]
        xd[i] = [0.5 + math.sin(w * t) for w in prob.omega]
        xd_dot[i] = [w * math.cos(w * t) for w in prob.omega]
    for method in ("batched", "per-run"):
        paper = simulate(layout, *prob, theta0, method=method, **SIM)
        spelled = Scenario(reference=(xd, xd_dot), disturbance=np.zeros((N_STEPS, 3)))
        same = simulate(layout, prob.A, prob.x0, None, theta0, method=method,
                        scenario=spelled, **SIM)
        assert_metrics_close(same, paper, METHOD_RTOL)


def test_user_plant_against_naive():
    layout, net = _nets()
    params = np.array([10.0, 28.0, 8.0 / 3.0])
    x0 = np.array([1.0, 1.0, 1.0])
    prob = (None, x0, np.array([1.0, 2.0, 3.0]))
    theta0 = random_theta(layout.n_weights, seed=3, scale=0.3, rows=4)
    batched = _check(layout, net, prob, theta0, Scenario(drift=lorenz_drift, params=params),
                     lambda row: dict(drift=lambda x: naive.lorenz(x, *params)),
                     {**SIM, "sigma_e": 20.0})
    assert not batched.diverged.any()


def test_reference_tables_against_naive():
    layout, net = _nets()
    prob = make_problem(3, seed=4)
    theta0 = random_theta(layout.n_weights, seed=5, scale=0.3, rows=3)
    args = (np.array([0.2, -0.1, 0.4]), 1.5, np.array([3.0, 1.0, 7.0]), np.array([0.3, 1.2, 2.0]))
    tables = _sinusoid(*args)
    _check(layout, net, (prob.A, prob.x0, None), theta0, Scenario(reference=tables),
           lambda row: dict(reference=_reference_function(*args)))
    trace = simulate_trace(layout, prob.A, prob.x0, None, theta0[0],
                           scenario=Scenario(reference=tables), **SIM)
    np.testing.assert_array_equal(trace.x_d, tables[0][:-1])


@pytest.mark.parametrize("per_run", [False, True], ids=["shared", "per-run"])
def test_disturbance_against_naive(per_run):
    layout, net = _nets()
    prob = make_problem(3, seed=6)
    theta0 = random_theta(layout.n_weights, seed=7, scale=0.3, rows=3)
    rng = np.random.default_rng(8)
    d = rng.normal(size=(3, N_STEPS, 3) if per_run else (N_STEPS, 3)) * 5.0
    batched = _check(layout, net, prob, theta0, Scenario(disturbance=d),
                     lambda row: dict(disturbance=d[row] if per_run else d))
    calm = simulate(layout, *prob, theta0, **SIM)
    assert not np.any(batched.cost == calm.cost)


def test_measurement_noise_against_naive():
    layout, net = _nets()
    prob = make_problem(3, seed=9)
    theta0 = random_theta(layout.n_weights, seed=10, scale=0.3, rows=3)
    v = np.random.default_rng(11).normal(size=(3, N_STEPS, 3)) * 0.05
    kw_sim = {**SIM, "adaptation": "e-mod", "sigma_theta": 0.7}  # e-mod reads ‖ê‖
    _check(layout, net, prob, theta0, Scenario(measurement_noise=v),
           lambda row: dict(noise=v[row]), kw_sim)


def test_everything_at_once_with_diverging_runs_and_idle_lanes():
    """A user's plant, a reference, per-run disturbance and noise; runs that escape early, so
    lanes refill from the queue and idle at the end (B = 11 over 8 lanes)."""
    layout, net = _nets("shallow", 3, dict(width=5))
    params = np.array([10.0, 28.0, 8.0 / 3.0])
    prob = (None, np.array([0.5, -0.5, 1.0]), None)
    theta0 = _mixed_batch(layout.n_weights, 11, seed=12)
    rng = np.random.default_rng(13)
    d, v = rng.normal(size=(11, N_STEPS, 3)), rng.normal(size=(11, N_STEPS, 3)) * 0.01
    args = (0.0, 1.0, np.array([2.0, 3.0, 5.0]), 0.0)
    scenario = Scenario(drift=lorenz_drift, params=params, reference=_sinusoid(*args),
                        disturbance=d, measurement_noise=v)
    kw_sim = {**SIM, "sigma_e": 20.0}
    batched = simulate(layout, *prob, theta0, scenario=scenario, lanes=8, **kw_sim)
    assert batched.diverged.any() and not batched.diverged.all()
    assert_metrics_close(batched, simulate(layout, *prob, theta0, method="per-run",
                                           scenario=scenario, **kw_sim), METHOD_RTOL)
    for row in (0, 4, 6, 9):  # weights of 0.05, 1e5 (escapes at 167), 1e6 (at 1) and 0.05
        # (the rows of weights near 100 saturate the net: 1e-15 in x0 changes their J by 10 %)
        ref = naive.simulate(net, *prob, theta0[row], **kw_sim,
                             drift=lambda x: naive.lorenz(x, *params),
                             reference=_reference_function(*args), disturbance=d[row],
                             noise=v[row])
        assert_row_matches(batched, row, ref, NAIVE_RTOL)


def test_a_scenario_compiles_nothing_beyond_the_papers_kernels():
    """A given reference, a disturbance (shared or per run), measurement noise, a robust term
    and another law are run-time data: once the paper's two kernels of a network exist, every
    such call runs them and Numba compiles nothing (issue 29)."""
    layout, _ = _nets()
    prob = make_problem(3, seed=14)
    theta0 = random_theta(layout.n_weights, seed=15, scale=0.3, rows=3)
    for method in ("batched", "per-run"):  # compiled, or loaded from the cache, here
        simulate(layout, *prob, theta0, method=method, **SIM)
    simulate_trace(layout, *prob, theta0[0], **SIM)
    rng = np.random.default_rng(16)
    tables = _sinusoid(0.1, 1.0, np.array([1.0, 2.0, 3.0]), 0.0)
    scenarios = [Scenario(reference=tables), Scenario(disturbance=rng.normal(size=(N_STEPS, 3))),
                 Scenario(disturbance=rng.normal(size=(3, N_STEPS, 3))),
                 Scenario(measurement_noise=rng.normal(size=(3, N_STEPS, 3)) * 0.01),
                 Scenario(reference=tables, disturbance=rng.normal(size=(3, N_STEPS, 3)),
                          measurement_noise=rng.normal(size=(3, N_STEPS, 3)) * 0.01)]
    with watch_compiles() as compiles:
        for scenario in scenarios:
            for method in ("batched", "per-run"):
                simulate(layout, *prob, theta0, method=method, scenario=scenario, **SIM)
        for controller in (dict(robust="sat", robust_width=0.1),
                           dict(robust="tanh", robust_width=0.1),
                           dict(adaptation="projection", theta_bar=5.0),
                           dict(adaptation="e-mod", sigma_theta=0.5)):
            simulate(layout, *prob, theta0, scenario=scenarios[-1], **SIM, **controller)
        simulate_trace(layout, *prob, theta0[0], scenario=Scenario(
            measurement_noise=rng.normal(size=(1, N_STEPS, 3))), robust="sat",
            robust_width=0.1, **SIM)
    assert [f.py_func.__qualname__ for f in compiles.functions] == []


@pytest.mark.parametrize(("scenario", "words"), [
    (Scenario(reference=(np.zeros((N_STEPS, 3)), np.zeros((N_STEPS, 3)))),
     r"scenario.reference\[0\] must have shape \(201, 3\)"),
    (Scenario(disturbance=np.zeros((2, N_STEPS, 3))), r"scenario.disturbance must have shape"),
    (Scenario(measurement_noise=np.zeros((N_STEPS, 3))),
     r"scenario.measurement_noise must have shape \(1, 200, 3\)"),
    (Scenario(disturbance=np.full((N_STEPS, 3), np.nan)),
     r"scenario.disturbance must be finite; scenario.disturbance\[0, 0\] = nan"),
    (Scenario(drift=lambda x, p: x), "must be a Numba-compiled function"),
    (Scenario(drift=lorenz_drift, params=np.array([[1.0]])), "scenario.params must be a vector"),
], ids=["reference", "disturbance", "noise", "nan", "python-drift", "params"])
def test_bad_scenarios_are_refused(scenario, words):
    layout, _ = _nets()
    prob = make_problem(3, seed=0)
    theta0 = random_theta(layout.n_weights, seed=0, rows=1)
    with pytest.raises(ValueError, match=words):
        simulate(layout, *prob, theta0, scenario=scenario, **SIM)


def test_a_missing_plant_or_reference_is_refused():
    layout, _ = _nets()
    prob = make_problem(3, seed=0)
    theta0 = random_theta(layout.n_weights, seed=0, rows=1)
    with pytest.raises(ValueError, match="A is None: give A, or a scenario with a drift"):
        simulate(layout, None, prob.x0, prob.omega, theta0, **SIM)
    with pytest.raises(ValueError, match="omega is None"):
        simulate(layout, prob.A, prob.x0, None, theta0, scenario=Scenario(), **SIM)
