"""A user's plant as the kernels take it: a C callback per process, the kernels from the cache.

The kernels of a :data:`~resnet_mc.kernels.scenario.USER_PLANT` variant take the plant as a
function argument (:mod:`resnet_mc.kernels.user_plant`), so a second process loads them from
Numba's cache instead of compiling them again, and a changed plant function is a new
callback whose numbers are its own, never a stale kernel's.
"""

from __future__ import annotations

import collections
import ctypes
import json
import os
import subprocess
import sys

import numpy as np
from numba import njit

from resnet_mc.kernels import (
    PLANT_NONFINITE,
    RunMetrics,
    Scenario,
    network_layout,
    simulate,
    simulate_trace,
)
from resnet_mc.kernels.precompile import watch_compiles
from resnet_mc.kernels.user_plant import plant_callback

from . import naive
from .test_closed_loop import NAIVE_RTOL

#: One process: both kernels of a user's plant read from the module at argv[1], then the
#: cache hits and misses of every kernel built, the costs of the runs and what the kernels
#: say of a plant function that raises, as JSON.
SCRIPT = """
import json, sys
from pathlib import Path
import numba
import numpy as np
from resnet_mc.kernels import Scenario, network_layout, simulate
from resnet_mc.kernels import batched, closed_loop
module = {}
exec(Path(sys.argv[1]).read_text(), module)
layout = network_layout("shallow", 2, width=2)
theta0 = np.linspace(-0.2, 0.2, 3 * layout.n_weights).reshape(3, layout.n_weights)
def run(drift, method):
    scenario = Scenario(drift=numba.njit(drift), params=np.array([0.5]))
    return simulate(layout, None, np.array([0.2, -0.1]), np.ones(2), theta0, dt=1e-3,
                    n_steps=20, sigma_e=3.0, sigma_s=1.0, gamma=2.0, lanes=4, method=method,
                    scenario=scenario).cost.tolist()
def raises(x, params):
    if x[0] > 0.0:
        raise ZeroDivisionError("x[0] > 0")
    return x
methods = ("batched", "per-run")
cost = {m: run(module["drift"], m) for m in methods}
kernels = [*batched._KERNELS.values(), *closed_loop._KERNELS.values()]
said = {}
for m in methods:
    try:
        run(raises, m)
    except ValueError as exc:
        said[m] = str(exc)
print(json.dumps({"hits": sum(sum(k.stats.cache_hits.values()) for k in kernels),
                  "misses": sum(sum(k.stats.cache_misses.values()) for k in kernels),
                  "cost": cost, "raised": said}))
"""

#: What both kernels raise for ``raises``: x0 = (0.2, -0.1) has x[0] > 0 at t = 0 in row 0.
RAISED = ("the plant's drift(x, params) raised ZeroDivisionError('x[0] > 0') at t = 0 s, "
          "x = [0.2, -0.1] (row 0)")

SOURCES = {"linear": "def drift(x, params):\n    return -params[0] * x\n",
           "cubic": "def drift(x, params):\n    return -params[0] * x * x * x\n"}
NAIVE_DRIFTS = {"linear": lambda x: -0.5 * x, "cubic": lambda x: -0.5 * x * x * x}


def _run(script_env: dict[str, str], module) -> dict:
    done = subprocess.run([sys.executable, "-c", SCRIPT, str(module)], env=script_env,
                          capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def _naive_costs(name: str) -> list[float]:
    layout = network_layout("shallow", 2, width=2)
    net = naive.describe("shallow", 2, width=2)
    theta0 = np.linspace(-0.2, 0.2, 3 * layout.n_weights).reshape(3, layout.n_weights)
    return [naive.simulate(net, None, np.array([0.2, -0.1]), np.ones(2), th, dt=1e-3,
                           n_steps=20, sigma_e=3.0, sigma_s=1.0, gamma=2.0,
                           drift=NAIVE_DRIFTS[name]).cost for th in theta0]


def test_a_new_process_loads_the_user_plant_kernels_from_numbas_cache(tmp_path):
    """Compiled in the first process, loaded in the next ones, even with the plant's module
    changed between them: the kernels no longer hold the user's function, the callback does,
    and the numbers are the changed function's (the naive loop's), never the old one's. A
    function that raises stops both kernels with a ValueError (never stale numbers) that
    names its exception, the t and the x of the first run it raised in."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    module = tmp_path / "plant.py"
    runs = []
    for name in ("linear", "cubic", "linear"):
        module.write_text(SOURCES[name])
        runs.append((name, _run(env, module)))
    assert (runs[0][1]["hits"], runs[0][1]["misses"]) == (0, 2)  # compiled and saved
    for _, run in runs[1:]:
        assert (run["hits"], run["misses"]) == (2, 0)  # both kernels loaded
    for name, run in runs:
        assert run["cost"]["batched"] == run["cost"]["per-run"]  # bit for bit
        np.testing.assert_allclose(run["cost"]["batched"], _naive_costs(name), rtol=NAIVE_RTOL)
        assert run["raised"] == dict.fromkeys(("batched", "per-run"), RAISED)
    assert runs[0][1]["cost"] == runs[2][1]["cost"]
    assert runs[0][1]["cost"] != runs[1][1]["cost"]


Params = collections.namedtuple("Params", ("a", "b"))


@njit
def _scaled(x, params):
    return np.array([params[0] * x[0], params[1] * x[1]])


@njit
def _named(x, params):
    return np.array([params.a * x[0], params.b * x[1]])


@njit
def _other(x, params):
    return np.array([params[0] + x[0], params[1] + x[1]])


def _call(callback, x, params) -> np.ndarray:
    """f = callback(x, params) through its C pointer, as the kernels call it."""
    pointer = ctypes.POINTER(ctypes.c_double)
    x = np.ascontiguousarray(x, dtype=np.float64)
    p = np.ascontiguousarray(params, dtype=np.float64)
    f = np.zeros_like(x)
    status = callback.ctypes(x.ctypes.data_as(pointer), x.size, 0.0,
                             p.ctypes.data_as(pointer), p.size, f.ctypes.data_as(pointer))
    assert status == 0
    return f


def test_the_callback_is_built_once_per_function_and_kind_of_params():
    """The same function and kind of params: the same callback; another function, or params
    of another kind (vector, tuple, named tuple): another, each giving its own f(x)."""
    x = np.array([2.0, 3.0])
    vector, plain, named = np.array([0.5, 4.0]), (0.5, 4.0), Params(0.5, 4.0)
    first = plant_callback(_scaled, vector)
    assert plant_callback(_scaled, np.array([7.0, 8.0])) is first
    assert plant_callback(_scaled, plain) is not first
    assert plant_callback(_other, vector) is not first
    assert plant_callback(_named, named) is plant_callback(_named, Params(1.0, 2.0))
    for drift, params in ((_scaled, vector), (_scaled, plain), (_named, named),
                          (_other, vector)):
        expected = drift(x, params)
        assert np.array_equal(_call(plant_callback(drift, params), x, params), expected)
    assert not np.array_equal(_scaled(x, vector), _other(x, vector))


@njit
def _sqrt_of_x1(x, params):
    return np.array([-np.sqrt(x[0]) - params[0], -x[1]])


@njit
def _raises_above(x, params):
    if x[0] > params[0]:
        raise ValueError("x[0] above the bound")
    return -x


def _user_run(drift, params, theta0, method, n_steps=400, omega=1.0):
    layout = network_layout("shallow", 2, width=2)
    return simulate(layout, None, np.array([0.2, -0.1]), np.full(2, omega), theta0, dt=1e-3,
                    n_steps=n_steps, sigma_e=3.0, sigma_s=1.0, gamma=2.0, lanes=4,
                    method=method, scenario=Scenario(drift=drift, params=params))


def test_a_non_finite_plant_stops_the_run_where_the_naive_loop_first_sees_it():
    """f = (−√x1 − 10, −x2) pulls x1 from 0.2 below 0 (the control law cannot hold it):
    both kernels stop every run at the step i where the naive loop's f first is NaN (the
    naive loop diverges one step later, at i + 1, its x NaN), with plant_fault set, not
    diverged, t_end = i·dt, the metrics +inf; the two kernels agree bit for bit, and 6 runs
    in 4 lanes keep the queue's lanes apart."""
    layout = network_layout("shallow", 2, width=2)
    theta0 = np.linspace(-0.2, 0.2, 6 * layout.n_weights).reshape(6, layout.n_weights)
    net = naive.describe("shallow", 2, width=2)
    got = {m: _user_run(_sqrt_of_x1, np.array([10.0]), theta0, m) for m in ("batched", "per-run")}
    for name in RunMetrics._fields:
        assert getattr(got["batched"], name).tobytes() == getattr(got["per-run"], name).tobytes()
    m = got["batched"]
    for row, th in enumerate(theta0):
        ref = naive.simulate(net, None, np.array([0.2, -0.1]), np.ones(2), th, dt=1e-3,
                             n_steps=400, sigma_e=3.0, sigma_s=1.0, gamma=2.0,
                             drift=lambda x: np.array([-np.sqrt(x[0]) - 10.0, -x[1]]))
        assert ref.diverged and 1 < ref.steps < 400  # NaN x after the step of the NaN f
        assert (m.plant_fault[row], m.diverged[row]) == (PLANT_NONFINITE, False)
        assert m.steps[row] == ref.steps - 1 and m.t_end[row] == (ref.steps - 1) * 1e-3
        assert np.isinf(m.cost[row]) and np.isinf(m.e_rms[row])


def test_an_idle_lane_never_calls_the_plant():
    """One run in 4 lanes: the 3 idle lanes' dummy state, stuck at x_d(0) with ẋ_d(0) = ω,
    climbs far above the bound that the run itself (tracking 0.5 + sin ωt) never reaches.
    Calling the plant there raised for a run that never failed; now the run finishes, as
    in the per-run kernel."""
    layout = network_layout("shallow", 2, width=2)
    theta0 = np.full((1, layout.n_weights), 0.01)
    got = [_user_run(_raises_above, np.array([5.0]), theta0, m, omega=50.0)
           for m in ("batched", "per-run")]
    assert not got[0].diverged[0] and got[0].steps[0] == 400
    assert got[0].cost.tobytes() == got[1].cost.tobytes()


@njit
def _forced(x, t, params):
    return np.array([-params[0] * x[0] + np.cos(3.0 * t), -x[1] + t])


def test_a_time_varying_plant_is_called_at_t_i_in_both_kernels():
    """drift(x, t, params) (told apart from drift(x, params) by its signature) is called at
    t_i = i·dt: both kernels agree bit for bit, and with the naive loop that calls f(x, t_i);
    6 runs in 4 lanes, so lanes at different steps each get their own t."""
    layout = network_layout("shallow", 2, width=2)
    theta0 = np.linspace(-0.2, 0.2, 6 * layout.n_weights).reshape(6, layout.n_weights)
    net = naive.describe("shallow", 2, width=2)
    got = {m: _user_run(_forced, np.array([0.7]), theta0, m) for m in ("batched", "per-run")}
    for name in RunMetrics._fields:
        assert getattr(got["batched"], name).tobytes() == getattr(got["per-run"], name).tobytes()
    for row, th in enumerate(theta0):
        ref = naive.simulate(net, None, np.array([0.2, -0.1]), np.ones(2), th, dt=1e-3,
                             n_steps=400, sigma_e=3.0, sigma_s=1.0, gamma=2.0,
                             drift=lambda x, t: np.array([-0.7 * x[0] + np.cos(3.0 * t),
                                                          -x[1] + t]))
        assert not ref.diverged
        for name in ("cost", "e_rms", "f_tilde_rms", "u_rms", "e_final"):
            np.testing.assert_allclose(getattr(got["batched"], name)[row], getattr(ref, name),
                                       rtol=NAIVE_RTOL)


def test_a_new_plant_of_compiled_shapes_compiles_only_its_callback():
    """The plant, its input gain and every other part of a scenario are run-time data: once
    a network's kernels exist (here from the paper's plant), a user's plant with that
    network, and one with an input gain, compile no kernel, only the code around the
    user's functions that no cache keeps (issue 29)."""
    layout = network_layout("shallow", 2, width=2)
    theta0 = np.linspace(-0.2, 0.2, 3 * layout.n_weights).reshape(3, layout.n_weights)
    sim = dict(dt=1e-3, n_steps=20, sigma_e=3.0, sigma_s=1.0, gamma=2.0, lanes=4)
    A = np.zeros((2, 12))
    A[0, 0] = A[1, 1] = -0.5
    x0, omega = np.array([0.2, -0.1]), np.ones(2)
    basis = {m: simulate(layout, A, x0, omega, theta0, method=m, **sim)
             for m in ("batched", "per-run")}
    simulate_trace(layout, A, x0, omega, theta0[0], **{k: v for k, v in sim.items()
                                                       if k != "lanes"})

    @njit
    def linear(x, params):
        return -params[0] * x

    @njit
    def unit_gain(x, t, params):
        return np.eye(2)

    plant = Scenario(drift=linear, params=np.array([0.5]))
    gained = Scenario(drift=linear, params=np.array([0.5]), input_gain=unit_gain)
    with watch_compiles() as compiles:
        user = {m: simulate(layout, None, x0, omega, theta0, method=m, scenario=plant, **sim)
                for m in ("batched", "per-run")}
        with_gain = simulate(layout, None, x0, omega, theta0, scenario=gained, **sim)
    assert compiles.cached == [], [f.py_func.__qualname__ for f in compiles.cached]
    assert compiles.per_process  # the callbacks around linear and unit_gain
    # f = −0.5 x is the basis plant A·y(x) here, and g = I: the same bits
    for m in ("batched", "per-run"):
        np.testing.assert_array_equal(user[m].cost, basis[m].cost)
    np.testing.assert_array_equal(with_gain.cost, basis["per-run"].cost)
