"""Closed-loop kernels (``simulate``, ``simulate_trace``) vs the naive Euler loop.

The naive loop (``naive.simulate``) transcribes the contract's "Closed loop" section: the
control law eq:u, the adaptation law eq:adaptation_law with ``Gamma = gamma I`` (plus the
e-modification / sigma-modification of Remark rem:sigma mod), forward Euler, the cost ``J`` and
the RMS metrics of the section "Simulations", and the divergence rule. It uses the explicit
Jacobian ``Phi'`` of eq:Phi_prime .. eq:Phi_pj, so horizons are kept short.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from resnet_mc.kernels import (
    ADAPTATION_LAWS,
    GRADIENT_LAYOUTS,
    RunMetrics,
    network_layout,
    simulate,
    simulate_trace,
)

from . import naive
from .cases import make_problem, random_theta

METHODS = ("per-run", "batched")
FLOAT_FIELDS = ("cost", "e_rms", "f_tilde_rms", "u_rms", "e_final", "e_tail_max", "t_end")
NAIVE_RTOL = 1e-10      # kernel vs naive (different summation orders, 50-300 Euler steps)
METHOD_RTOL = 0.0       # per-run vs batched kernel: bit for bit (the docs claim it)
SIM = dict(dt=1e-3, n_steps=200, sigma_e=2.0, sigma_s=2.0, gamma=5.0)

# (kind, n, layout keywords, n_steps)
LOOP_CASES = [
    ("resnet", 3, dict(blocks=2, hidden_layers=1, width=3), 300),
    ("resnet", 4, dict(blocks=3, hidden_layers=2, width=5), 200),
    ("fully-connected", 5, dict(blocks=2, hidden_layers=1, width=4), 200),
    ("shallow", 4, dict(width=8), 150),  # smoke's w = 8 kernel: none to compile
    ("resnet", 10, dict(blocks=2, hidden_layers=1, width=10), 100),
    ("identity", 3, {}, 300),
    ("none", 3, {}, 300),
]


def _loop_id(case):
    kind, n, kw, steps = case
    return f"{kind}-n{n}-" + "-".join(f"{k}{v}" for k, v in kw.items()) + f"-N{steps}"


@functools.cache
def _nets(kind, n, kw_items):
    kw = dict(kw_items)
    return network_layout(kind, n, **kw), naive.describe(kind, n, **kw)


def nets(kind, n, kw):
    return _nets(kind, n, tuple(sorted(kw.items())))


def assert_row_matches(kernel: RunMetrics, row: int, ref, rtol: float):
    """Row ``row`` of a kernel ``RunMetrics`` against a naive / another kernel result."""
    for name in FLOAT_FIELDS:
        got = float(getattr(kernel, name)[row])
        want = float(getattr(ref, name) if not isinstance(ref, RunMetrics)
                     else getattr(ref, name)[0])
        if math.isinf(want):
            assert got == want, (name, row, got, want)
        else:
            np.testing.assert_allclose(got, want, rtol=rtol, atol=0, err_msg=f"{name}, row {row}")
    steps = ref.steps if not isinstance(ref, RunMetrics) else ref.steps[0]
    div = ref.diverged if not isinstance(ref, RunMetrics) else ref.diverged[0]
    assert int(kernel.steps[row]) == int(steps), (row, kernel.steps[row], steps)
    assert bool(kernel.diverged[row]) == bool(div), row


def assert_metrics_close(a: RunMetrics, b: RunMetrics, rtol: float):
    assert a.steps.shape == b.steps.shape
    np.testing.assert_array_equal(a.steps, b.steps)
    np.testing.assert_array_equal(a.diverged, b.diverged)
    for name in FLOAT_FIELDS:
        if rtol == 0:  # a claim of identity: every bit (NaN where NaN)
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        else:
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=rtol, atol=0,
                                       err_msg=name)


def test_the_identity_check_fails_on_one_ulp():
    """assert_metrics_close(..., METHOD_RTOL) must tell a one-ulp change in any metric."""
    layout, _ = nets("resnet", 4, dict(blocks=2, hidden_layers=1, width=5))
    prob = make_problem(4, seed=2)
    metrics = simulate(layout, *prob, random_theta(layout.n_weights, seed=2)[None, :],
                       method="batched", **{**SIM, "n_steps": 50})
    assert_metrics_close(metrics, metrics, METHOD_RTOL)
    for name in FLOAT_FIELDS:
        changed = metrics._replace(**{name: np.nextafter(getattr(metrics, name), np.inf)})
        with pytest.raises(AssertionError):
            assert_metrics_close(metrics, changed, METHOD_RTOL)


def check_metrics_types(m: RunMetrics, B: int):
    for name in RunMetrics._fields:
        arr = getattr(m, name)
        assert isinstance(arr, np.ndarray) and arr.shape == (B,), name
    for name in FLOAT_FIELDS:
        assert getattr(m, name).dtype == np.float64, name
    assert m.steps.dtype == np.int64
    assert m.diverged.dtype == np.bool_


# ---------------------------------------------------------------------------------------
# Kernel vs naive Euler loop
# ---------------------------------------------------------------------------------------
def test_every_law_and_layout_is_its_own_loop():
    """Each name of the contract selects a different closed loop (no two give the same
    run), and the defaults are the paper's: the gradient law, the consistent layout."""
    layout, _ = nets("resnet", 4, dict(blocks=2, hidden_layers=1, width=5))
    prob = make_problem(4, seed=4)
    theta0 = random_theta(layout.n_weights, seed=4, scale=0.3)[None, :]
    kw_sim = {**SIM, "n_steps": 100, "sigma_theta": 0.5}
    runs = {(law, grad): simulate(layout, *prob, theta0, method="per-run", adaptation=law,
                                  gradient_layout=grad, **kw_sim,
                                  theta_bar=0.1 if law == "projection" else 0.0)
            for law in ADAPTATION_LAWS for grad in GRADIENT_LAYOUTS}
    costs = {key: float(m.cost[0]) for key, m in runs.items()}
    assert len(set(costs.values())) == len(costs), costs
    default = simulate(layout, *prob, theta0, method="per-run", **kw_sim)
    assert float(default.cost[0]) == costs[("gradient", "consistent")]


@functools.cache
def _naive_loop_case(idx):
    kind, n, kw, steps = LOOP_CASES[idx]
    _, net = nets(kind, n, kw)
    prob = make_problem(n, seed=10 + idx)
    theta0 = random_theta(net.n_weights, seed=20 + idx, scale=0.3, rows=2)
    kw_sim = {**SIM, "n_steps": steps}
    refs = [naive.simulate(net, *prob, th, **kw_sim) for th in theta0]
    return prob, theta0, kw_sim, refs


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("idx", range(len(LOOP_CASES)), ids=[_loop_id(c) for c in LOOP_CASES])
def test_simulate_matches_naive(idx, method):
    kind, n, kw, _ = LOOP_CASES[idx]
    layout, _ = nets(kind, n, kw)
    prob, theta0, kw_sim, refs = _naive_loop_case(idx)
    m = simulate(layout, *prob, theta0, method=method, **kw_sim)
    check_metrics_types(m, 2)
    for row, ref in enumerate(refs):
        assert not ref.diverged
        assert_row_matches(m, row, ref, NAIVE_RTOL)


VARIANTS = {
    "e-mod-paper": dict(adaptation="e-mod", sigma_theta=1.0, sigma_e=20.0, sigma_s=0.0),
    "sigma-mod": dict(adaptation="sigma-mod", sigma_theta=0.7),
    "gradient-no-sliding": dict(sigma_s=0.0),
    "e-mod-with-sliding": dict(adaptation="e-mod", sigma_theta=2.0),
    "authors-code": dict(gradient_layout="authors-code"),
    "authors-code-e-mod": dict(gradient_layout="authors-code", adaptation="e-mod",
                               sigma_theta=1.0, sigma_s=0.0),
    "q-r": dict(q=2.5, r=0.3),
    "gamma-zero": dict(gamma=0.0),
}


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("variant", list(VARIANTS))
@pytest.mark.parametrize(
    "net_case",
    [("resnet", 3, dict(blocks=2, hidden_layers=1, width=4)),  # non-square matrices
     ("shallow", 4, dict(width=4))],
    ids=["resnet-w4", "shallow-w4"],
)
def test_simulate_variants_match_naive(net_case, variant, method):
    kind, n, kw = net_case
    layout, net = nets(kind, n, kw)
    prob = make_problem(n, seed=3)
    theta0 = random_theta(net.n_weights, seed=4, scale=0.3, rows=1)
    kw_sim = {**SIM, "n_steps": 150, **VARIANTS[variant]}
    ref = _naive_variant(kind, n, tuple(sorted(kw.items())), variant)
    m = simulate(layout, *prob, theta0, method=method, **kw_sim)
    assert_row_matches(m, 0, ref, NAIVE_RTOL)


@functools.cache
def _naive_variant(kind, n, kw_items, variant):
    _, net = _nets(kind, n, kw_items)
    prob = make_problem(n, seed=3)
    theta0 = random_theta(net.n_weights, seed=4, scale=0.3, rows=1)[0]
    return naive.simulate(net, *prob, theta0, **{**SIM, "n_steps": 150, **VARIANTS[variant]})


def test_variants_change_the_result():
    """Guards against an option being silently ignored (all variants give distinct costs)."""
    layout, _ = nets("resnet", 3, dict(blocks=2, hidden_layers=1, width=4))
    prob = make_problem(3, seed=3)
    theta0 = random_theta(layout.n_weights, seed=4, scale=0.3, rows=1)
    costs = {v: float(simulate(layout, *prob, theta0, **{**SIM, "n_steps": 150, **kw}).cost[0])
             for v, kw in VARIANTS.items()}
    costs["base"] = float(simulate(layout, *prob, theta0, **{**SIM, "n_steps": 150}).cost[0])
    assert len(set(costs.values())) == len(costs), costs


def test_paper_plant_resnet_matches_naive():
    """The authors' plant instance (n = 10) with a 2-block ResNet, paper gains."""
    import json
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "studies" / "data" / "authors-plant.json"
    data = json.loads(path.read_text())
    A, omega, x0 = (np.asarray(data[k], dtype=float) for k in ("A", "omega", "xinit"))
    kw = dict(blocks=2, hidden_layers=1, width=10)
    layout, net = nets("resnet", 10, kw)
    theta0 = random_theta(net.n_weights, seed=8, scale=0.05, rows=1)
    kw_sim = dict(dt=1e-3, n_steps=120, sigma_e=2.0, sigma_s=2.0, gamma=1.0)
    ref = naive.simulate(net, A, x0, omega, theta0[0], **kw_sim)
    for method in METHODS:
        assert_row_matches(simulate(layout, A, x0, omega, theta0, method=method, **kw_sim),
                           0, ref, NAIVE_RTOL)


def test_sign_of_zero_is_zero():
    """sgn(0) = 0 in eq:u: a state component starting exactly on x_d(0) = 0.5."""
    layout, net = nets("resnet", 3, dict(blocks=1, hidden_layers=1, width=3))
    prob = make_problem(3, seed=5)
    x0 = np.array([0.5, 1.3, 0.5])
    theta0 = random_theta(net.n_weights, seed=6, scale=0.3, rows=1)
    kw_sim = dict(dt=1e-3, n_steps=2, sigma_e=2.0, sigma_s=5.0, gamma=1.0)
    ref = naive.simulate(net, prob.A, x0, prob.omega, theta0[0], **kw_sim)
    for method in METHODS:
        assert_row_matches(simulate(layout, prob.A, x0, prob.omega, theta0, method=method,
                                    **kw_sim), 0, ref, NAIVE_RTOL)


# ---------------------------------------------------------------------------------------
# Divergence
# ---------------------------------------------------------------------------------------
DIVERGENCE_CASES = {
    "huge-x0": dict(x0=10.0),
    "huge-gamma": dict(gamma=1e5),
    "huge-theta0": dict(theta_scale=1e5),
    "theta0-over-bound": dict(theta_scale=1e6),  # ||theta|| > 1e6 after the first step
}


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("name", list(DIVERGENCE_CASES))
def test_divergence_matches_naive(name, method):
    spec = DIVERGENCE_CASES[name]
    layout, net = nets("resnet", 4, dict(blocks=2, hidden_layers=1, width=5))
    prob = make_problem(4, seed=0)
    x0 = np.full(4, spec["x0"]) if "x0" in spec else prob.x0
    theta0 = random_theta(net.n_weights, seed=1, scale=spec.get("theta_scale", 0.3), rows=1)
    kw_sim = {**SIM, "gamma": spec.get("gamma", SIM["gamma"])}
    ref = naive.simulate(net, prob.A, x0, prob.omega, theta0[0], **kw_sim)
    assert ref.diverged and 1 <= ref.steps < SIM["n_steps"]
    m = simulate(layout, prob.A, x0, prob.omega, theta0, method=method, **kw_sim)
    assert bool(m.diverged[0])
    assert int(m.steps[0]) == ref.steps
    assert float(m.t_end[0]) == ref.steps * SIM["dt"]
    for f in ("cost", "e_rms", "f_tilde_rms", "u_rms", "e_final", "e_tail_max"):
        assert getattr(m, f)[0] == np.inf, f


def test_divergence_none_architecture():
    layout, net = nets("none", 3, {})
    prob = make_problem(3, seed=0)
    x0 = np.full(3, 30.0)
    ref = naive.simulate(net, prob.A, x0, prob.omega, np.zeros(0), **SIM)
    assert ref.diverged
    for method in METHODS:
        assert_row_matches(simulate(layout, prob.A, x0, prob.omega, np.zeros((1, 0)),
                                    method=method, **SIM), 0, ref, NAIVE_RTOL)


def _mixed_batch(P: int, rows: int, seed: int) -> np.ndarray:
    """Rows with weight scales that converge (0.05 .. 0.5) or blow up (100 .. 1e6)."""
    scales = np.array([0.05, 100.0, 0.5, 1e3, 1e5, 0.2, 1e6, 300.0, 0.01])
    rng = np.random.default_rng(seed)
    pick = np.resize(scales, rows)
    return rng.uniform(-1, 1, (rows, P)) * pick[:, None]


def test_mixed_batch_matches_naive():
    layout, net = nets("resnet", 4, dict(blocks=2, hidden_layers=1, width=5))
    prob = make_problem(4, seed=0)
    theta0 = _mixed_batch(net.n_weights, 9, seed=2)
    refs = [naive.simulate(net, *prob, th, **SIM) for th in theta0]
    div = [r.diverged for r in refs]
    assert any(div) and not all(div)
    assert len({r.steps for r in refs if r.diverged}) > 1  # divergence at different steps
    for method in METHODS:
        m = simulate(layout, *prob, theta0, method=method, **SIM)
        for row, ref in enumerate(refs):
            assert_row_matches(m, row, ref, NAIVE_RTOL)


# ---------------------------------------------------------------------------------------
# per-run vs batched, batch shapes, determinism
# ---------------------------------------------------------------------------------------
#: One network of each kind, (kind, n, layout keywords), for the batched-vs-per-run tests.
BATCHED_CASES = [("resnet", 4, dict(blocks=2, hidden_layers=1, width=5)),
                 ("fully-connected", 3, dict(blocks=3, hidden_layers=2, width=3)),
                 ("shallow", 5, dict(width=4)),  # n > w, as LOOP_CASES' n = 5
                 ("identity", 4, {}),
                 ("none", 3, {})]


@pytest.mark.parametrize("B", [1, 3, 67])
@pytest.mark.parametrize("net_case", BATCHED_CASES, ids=[c[0] for c in BATCHED_CASES])
def test_batched_equals_per_run(net_case, B):
    kind, n, kw = net_case
    layout, _ = nets(kind, n, kw)
    prob = make_problem(n, seed=B)
    theta0 = _mixed_batch(layout.n_weights, B, seed=B)
    kw_sim = {**SIM, "n_steps": 100}
    batched = simulate(layout, *prob, theta0, method="batched", **kw_sim)
    per_run = simulate(layout, *prob, theta0, method="per-run", **kw_sim)
    check_metrics_types(batched, B)
    check_metrics_types(per_run, B)
    assert_metrics_close(batched, per_run, METHOD_RTOL)
    # each row alone gives the same answer as inside the batch
    for row in {0, B // 2, B - 1}:
        single = simulate(layout, *prob, theta0[row:row + 1], method="batched", **kw_sim)
        assert_row_matches(batched, row, single, METHOD_RTOL)


@pytest.mark.parametrize("gradient_layout", list(GRADIENT_LAYOUTS))
@pytest.mark.parametrize("adaptation", [law for law in ADAPTATION_LAWS if law != "projection"])
@pytest.mark.parametrize("net_case", BATCHED_CASES, ids=[c[0] for c in BATCHED_CASES])
def test_batched_equals_per_run_for_every_law_and_layout(net_case, adaptation, gradient_layout):
    kind, n, kw = net_case
    layout, _ = nets(kind, n, kw)
    prob = make_problem(n, seed=9)
    theta0 = _mixed_batch(layout.n_weights, 5, seed=9)
    kw_sim = {**SIM, "n_steps": 100, "adaptation": adaptation, "sigma_theta": 1.0,
              "gradient_layout": gradient_layout}
    assert_metrics_close(simulate(layout, *prob, theta0, method="batched", **kw_sim),
                         simulate(layout, *prob, theta0, method="per-run", **kw_sim),
                         METHOD_RTOL)


def test_weights_escaping_at_the_threshold_stop_both_kernels_at_the_same_step():
    """‖θ̂‖ crossing 1e6 by a hair: the batched kernel tracks a rigorous bound of ‖θ̂‖ and sums
    θ̂² only near the threshold, in the per-run kernel's order, so that every run stops at
    the same step in both (and the ones that never cross run to the end)."""
    layout, _ = nets("resnet", 4, dict(blocks=2, hidden_layers=1, width=5))
    prob = make_problem(4, seed=3)
    base = random_theta(layout.n_weights, seed=3, scale=0.3)
    margins = [-1e-3, 1e-10, 1e-9, 3e-9, 1e-8, 3e-8, 1e-7, 1e-6, 1.0]
    theta0 = np.tile(base, (len(margins), 1))
    theta0[:, 0] = 0.0
    rest = np.sqrt(np.sum(theta0 ** 2, axis=1))
    # one huge first-layer weight: its tanh saturates, so x stays bounded while ‖θ̂‖ sits
    # just below 1e6 and the other weights' updates decide when it crosses
    theta0[:, 0] = np.sqrt((1e6 - np.array(margins)) ** 2 - rest ** 2)
    kw_sim = {**SIM, "n_steps": 300}
    batched = simulate(layout, *prob, theta0, method="batched", **kw_sim)
    per_run = simulate(layout, *prob, theta0, method="per-run", **kw_sim)
    np.testing.assert_array_equal(batched.steps, per_run.steps)
    np.testing.assert_array_equal(batched.diverged, per_run.diverged)
    assert_metrics_close(batched, per_run, 0.0)
    assert batched.steps[0] == 1  # above the threshold from the start
    assert 1 < batched.steps[1] < batched.steps[-2] == kw_sim["n_steps"]  # crossings later
    assert len(set(batched.steps[1:-2].tolist())) > 3
    assert not batched.diverged[-1]


def test_vector_theta0_is_batch_of_one():
    layout, _ = nets("resnet", 3, dict(blocks=2, hidden_layers=1, width=3))
    prob = make_problem(3, seed=1)
    theta0 = random_theta(layout.n_weights, seed=1, scale=0.3)
    for method in METHODS:
        m_vec = simulate(layout, *prob, theta0, method=method, **SIM)
        m_mat = simulate(layout, *prob, theta0[None, :], method=method, **SIM)
        check_metrics_types(m_vec, 1)
        assert_metrics_close(m_vec, m_mat, 0.0)


@pytest.mark.parametrize("method", METHODS)
def test_deterministic(method):
    layout, _ = nets("resnet", 4, dict(blocks=2, hidden_layers=1, width=5))
    prob = make_problem(4, seed=0)
    theta0 = _mixed_batch(layout.n_weights, 7, seed=0)
    theta_copy = theta0.copy()
    a = simulate(layout, *prob, theta0, method=method, **SIM)
    b = simulate(layout, *prob, theta0, method=method, **SIM)
    np.testing.assert_array_equal(theta0, theta_copy)  # inputs are not modified
    for name in RunMetrics._fields:
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name


@pytest.mark.parametrize(
    "bad",
    [dict(adaptation="lasso"), dict(gradient_layout="fortran"), dict(method="gpu"),
     dict(n_steps=0), dict(theta_width=-1)],
    ids=["adaptation", "gradient_layout", "method", "n_steps", "theta0-width"],
)
def test_simulate_bad_arguments(bad):
    layout, _ = nets("resnet", 3, dict(blocks=1, hidden_layers=1, width=3))
    prob = make_problem(3, seed=0)
    bad = dict(bad)
    theta0 = random_theta(layout.n_weights + bad.pop("theta_width", 0), seed=0, rows=1)
    with pytest.raises(ValueError):
        simulate(layout, *prob, theta0, **{**SIM, "n_steps": 5, **bad})


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf], ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize("argument", ["A", "x0", "omega", "theta0"])
@pytest.mark.parametrize("function", ["simulate", "simulate_trace"])
def test_non_finite_inputs_are_refused_by_name(function, argument, value):
    layout, _ = nets("resnet", 3, dict(blocks=1, hidden_layers=1, width=3))
    A, x0, omega = (np.array(a, dtype=np.float64) for a in make_problem(3, seed=0))
    theta0 = random_theta(layout.n_weights, seed=0)
    arrays = {"A": A, "x0": x0, "omega": omega, "theta0": theta0}
    arrays[argument].flat[-1] = value
    call = simulate if function == "simulate" else simulate_trace
    with pytest.raises(ValueError, match=rf"^{argument} must be finite; {argument}\[.*\] = "
                                          rf"{value!r}"):
        call(layout, A, x0, omega, theta0, **{**SIM, "n_steps": 5})


# ---------------------------------------------------------------------------------------
# simulate_trace
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("record_every", [1, 7])
@pytest.mark.parametrize("diverging", [False, True], ids=["ok", "diverging"])
def test_simulate_trace(record_every, diverging):
    layout, net = nets("resnet", 4, dict(blocks=2, hidden_layers=1, width=5))
    prob = make_problem(4, seed=0)
    theta0 = random_theta(net.n_weights, seed=1, scale=300.0 if diverging else 0.3)
    idx = np.array([0, 3, net.n_weights // 2, net.n_weights - 1], dtype=np.int64)
    kw_sim = dict(SIM)
    ref, ref_tr = naive.simulate(net, *prob, theta0, record=True, **kw_sim)
    assert ref.diverged == diverging

    tr = simulate_trace(layout, *prob, theta0, record_every=record_every, weight_indices=idx,
                        **kw_sim)
    steps = ref.steps
    sample = np.arange(0, steps, record_every)
    K = len(sample)
    assert K == math.ceil(steps / record_every)
    for name in ("t", "e_norm", "f_tilde_norm", "u_norm"):
        assert getattr(tr, name).shape == (K,), name
    for name in ("e", "x", "x_d"):
        assert getattr(tr, name).shape == (K, 4), name
    assert tr.weights.shape == (K, idx.size)
    np.testing.assert_array_equal(tr.weight_indices, idx)
    assert tr.weight_indices.dtype == np.int64

    np.testing.assert_allclose(tr.t, sample * kw_sim["dt"], rtol=1e-15, atol=0)
    np.testing.assert_allclose(tr.e_norm, np.linalg.norm(tr.e, axis=1), rtol=1e-14)
    np.testing.assert_allclose(tr.e, tr.x - tr.x_d, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(tr.x_d, 0.5 + np.sin(np.outer(tr.t, prob.omega)), rtol=1e-14)

    # against the naive loop, step by step
    rtol = NAIVE_RTOL
    np.testing.assert_allclose(tr.x, ref_tr.x[sample], rtol=rtol)
    np.testing.assert_allclose(tr.e, ref_tr.e[sample], rtol=rtol, atol=rtol)
    np.testing.assert_allclose(tr.weights, ref_tr.theta[sample][:, idx], rtol=rtol, atol=rtol)
    np.testing.assert_allclose(tr.u_norm, np.linalg.norm(ref_tr.u[sample], axis=1), rtol=rtol)
    np.testing.assert_allclose(tr.f_tilde_norm, np.linalg.norm(ref_tr.f_tilde[sample], axis=1),
                               rtol=rtol)

    # its metrics are simulate's
    check_metrics_types(tr.metrics, 1)
    for method in METHODS:
        assert_metrics_close(tr.metrics, simulate(layout, *prob, theta0[None, :],
                                                  method=method, **kw_sim), METHOD_RTOL)
    assert_row_matches(tr.metrics, 0, ref, NAIVE_RTOL)


def test_simulate_trace_default_weights_and_none():
    layout, _ = nets("none", 3, {})
    prob = make_problem(3, seed=0)
    tr = simulate_trace(layout, *prob, np.zeros(0), **{**SIM, "n_steps": 50})
    assert tr.t.shape == (50,)
    assert tr.weights.shape == (50, tr.weight_indices.size) and tr.weight_indices.size == 0

    layout, _ = nets("shallow", 3, dict(width=4))
    theta0 = random_theta(layout.n_weights, seed=0, scale=0.3)
    tr = simulate_trace(layout, *prob, theta0, **{**SIM, "n_steps": 50})
    assert tr.weights.shape == (50, tr.weight_indices.size)
    assert tr.weight_indices.dtype == np.int64
    np.testing.assert_array_equal(tr.weights[0], theta0[tr.weight_indices])


def test_a_new_process_loads_the_batched_kernel_from_numbas_cache(tmp_path):
    """Compiled once, then loaded: a kernel whose cache key changed per process (say, a
    jitted closure among its free variables) would recompile in every worker."""
    import os
    import subprocess
    import sys

    code = ("import numpy as np\n"
            "from resnet_mc.kernels import network_layout\n"
            "from resnet_mc.kernels.batched import batch_kernel_for\n"
            "from resnet_mc.kernels.closed_loop import N_METRICS\n"
            "from resnet_mc.kernels.simulate import kernel_scenario\n"
            "lay = network_layout('resnet', 2, blocks=1, hidden_layers=1, width=3)\n"
            "k = batch_kernel_for(2, 3, 8)\n"
            "m = np.zeros((1, N_METRICS))\n"
            "k(np.zeros((2, 12)), np.ones(2), np.ones(2), np.zeros((1, lay.n_weights)),\n"
            "  lay.fan_in, lay.fan_out, lay.offset, lay.block_start, lay.shortcut,\n"
            "  lay.act_offset, 1e-3, 3, 2.0, 2.0, 1.0, 0, 0.0, 0, 1.0, 0.01, m,\n"
            "  kernel_scenario(None, 1, 2))\n"
            "print(sum(k.stats.cache_hits.values()), sum(k.stats.cache_misses.values()))\n")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    runs = [subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                           text=True, check=True).stdout.split() for _ in range(2)]
    assert runs[0] == ["0", "1"]  # compiled and saved
    assert runs[1] == ["1", "0"]  # loaded


@pytest.mark.parametrize("kind", ["resnet", "fully-connected"])
def test_frozen_network_keeps_its_initial_weights_exactly(kind):
    """γ = 0: a network that never adapts. Every weight stays θ̂(0) bit for bit (even in a
    run whose θ̂ would blow up if it learned), both kernels agree bit for bit, and the
    metrics are the naive loop's with γ = 0."""
    layout, net = nets(kind, 4, dict(blocks=2, hidden_layers=1, width=5))
    prob = make_problem(4, seed=3)
    theta0 = _mixed_batch(layout.n_weights, 9, seed=4)
    frozen = {**SIM, "gamma": 0.0}
    tr = simulate_trace(layout, *prob, theta0[1], **frozen,
                        weight_indices=np.arange(layout.n_weights))
    assert np.array_equal(tr.weights, np.broadcast_to(theta0[1], tr.weights.shape))
    batched = simulate(layout, *prob, theta0, method="batched", **frozen)
    assert_metrics_close(batched, simulate(layout, *prob, theta0, method="per-run", **frozen),
                         METHOD_RTOL)
    for row, th in enumerate(theta0):
        assert_row_matches(batched, row, naive.simulate(net, *prob, th, **frozen), NAIVE_RTOL)


def test_identity_is_a_resnet_at_zero_weights_that_never_learns():
    """The identity architecture's run is the frozen ResNet's at θ̂(0) = 0, bit for bit."""
    resnet, _ = nets("resnet", 3, dict(blocks=2, hidden_layers=1, width=3))
    identity, _ = nets("identity", 3, {})
    prob = make_problem(3, seed=5)
    frozen = {**SIM, "gamma": 0.0}
    for method in METHODS:
        at_zero = simulate(resnet, *prob, np.zeros((2, resnet.n_weights)), method=method,
                           **frozen)
        alone = simulate(identity, *prob, np.zeros((2, 0)), method=method, **frozen)
        assert_metrics_close(alone, at_zero, METHOD_RTOL)
