"""Issue 28's plant and controller settings through the real CLI, read back from Parquet.

A time-varying Python plant with an input gain g(x, t) (``[plant] input_gain``), a
per-state sinusoidal disturbance, the sat robust term, the projection law: each setting
loads, enters the hash only where it is not the paper's, runs, and is checked against an
independent numpy Euler loop (``tests/kernels/naive.py``); each bad value is refused at load
(exit 2, one line, nothing written); a gain that turns singular stops its runs with status
``gain_singular``; ``mc trace`` records u, v and d. Every study here runs the one kernel
variant that tests/kernels/test_controllers.py compiles (a user's plant with an input gain,
a given reference, a shared disturbance, the sat term), so the suite compiles it once.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from resnet_mc.pipeline.study import load_study
from resnet_mc.pipeline.study.inputs import _disturbance, disturbance_table
from resnet_mc.pipeline.study.settings import Disturbance
from resnet_mc.pipeline.study.user_code import read_module
from tests.pipeline.report.claims_naive import problems

from .conftest import TINY_STUDY, rows
from .test_bad_input import _invoke, _message, _snapshot


def _load_naive():
    """The kernels' naive twin (tests/kernels/naive.py, plain numpy), loaded by its path."""
    import importlib.util
    import sys

    if "naive_twin" not in sys.modules:
        spec = importlib.util.spec_from_file_location(
            "naive_twin", Path(__file__).parents[1] / "kernels" / "naive.py")
        sys.modules["naive_twin"] = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(sys.modules["naive_twin"])
    return sys.modules["naive_twin"]


naive = _load_naive()

#: The plant module beside each study: a time-varying drift, a full g(x, t), and gains that
#: are wrong in one way each.
MODULE = """\
import numpy as np


def drift(x, t, params):
    return np.array([-params.a * x[0] + x[1] * x[1], -x[1] + 0.5 * np.sin(2.0 * t)])


def gain(x, t, params):
    return np.array([[1.0 + 0.5 * np.cos(x[1]), 0.3 + t],
                     [0.8 * np.sin(x[0]), 2.0 + x[0] * x[0]]])


def singular(x, t, params):
    return np.array([[1.0, 0.0], [0.0, 1.0 if t < params.t_off else 0.0]])


def flat(x, t, params):
    return x


def wide(x, t, params):
    return np.zeros((2, 3))


def zero(x, params):
    return np.zeros((2, 2))


def push(t, params):
    return np.array([0.2 * np.sin(3.0 * t + 1.0), 0.0])


def long_push(t, params):
    return np.zeros(3)
"""

STUDY = """\
name = "gain"

[plant]
kind = "python"
module = "p.py"
input_gain = "gain"
params = { a = 0.7 }
x0 = [0.9, 1.1]

[reference]
offset = 1.0
amplitude = 0.5
omega = [1.0, 2.0]

[disturbance]
kind = "sinusoid"
amplitude = [0.2, 0.0]
frequency = 0.477464829275686
phase = [1.0, 0.0]

[simulation]
t_final = 0.3
dt = 1e-3

[controller]
sigma_e = 2.0
sigma_s = 1.0
gamma = 5.0
robust = "sat"
robust_width = 0.05

[monte_carlo]
seeds = 2
weight_init = 0.3

[[architecture]]
name = "none"
kind = "none"

[[architecture]]
name = "shallow"
kind = "shallow"
width = 3
"""


def edit(*replacements: tuple[str, str], text: str = STUDY) -> str:
    for old, new in replacements:
        assert old in text, old
        text = text.replace(old, new, 1)
    return text


def write(folder: Path, text: str, name: str = "s.toml", module: str = MODULE) -> Path:
    (folder / "p.py").write_text(module)
    path = folder / name
    path.write_text(text)
    return path


def _naive_run(kind: str, theta0: np.ndarray, study_text: str = STUDY) -> naive.NaiveMetrics:
    """The study's run in numpy: drift, g, the reference, d_0 = 0.2 sin(2π f t + 1)."""
    f = 0.477464829275686
    net = naive.describe(kind, 2, **({"width": 3} if kind == "shallow" else {}))
    steps, dt = 300, 1e-3
    d = np.array([[0.2 * math.sin(2.0 * math.pi * f * (i * dt) + 1.0), 0.0]
                  for i in range(steps)])
    omega = np.array([1.0, 2.0])
    return naive.simulate(
        net, None, np.array([0.9, 1.1]), None, theta0, dt=dt, n_steps=steps, sigma_e=2.0,
        sigma_s=1.0, gamma=5.0, robust="sat", robust_width=0.05,
        drift=lambda x, t: np.array([-0.7 * x[0] + x[1] * x[1], -x[1] + 0.5 * np.sin(2 * t)]),
        reference=lambda t: (1.0 + 0.5 * np.sin(omega * t), 0.5 * omega * np.cos(omega * t)),
        disturbance=d,
        input_gain=lambda x, t: np.array([[1.0 + 0.5 * np.cos(x[1]), 0.3 + t],
                                          [0.8 * np.sin(x[0]), 2.0 + x[0] * x[0]]]))


def test_a_run_is_the_numpy_euler_loop_and_its_trace_records_u_v_d(tmp_path):
    """mc run of ẋ = f(x, t) + g(x, t) u + d: the stored J, ‖e_rms‖, ‖u_rms‖ of the
    network-free architecture are numpy's loop to 1e-12 relative (the shallow net's to the
    naive tolerance); mc trace writes u_i, v_i (g u = v) and d_i columns."""
    path = write(tmp_path, STUDY)
    results = tmp_path / "results"
    code, output = _invoke("run", path, "--results", results, "--quiet", "--jobs", "1")
    assert code == 0, output
    stored = rows(results, "gain")
    assert set(stored["status"]) == {"ok"}
    from resnet_mc.pipeline.randomness import initial_weights

    for arch, rtol in (("none", 1e-12), ("shallow", 1e-10)):
        n_weights = 0 if arch == "none" else 2 * 3 + 3 * 2
        theta0 = initial_weights([0, 1], n_weights, 0.3)
        for seed in (0, 1):
            ref = _naive_run(arch, theta0[seed])
            row = stored[(stored.architecture == arch) & (stored.seed == seed)].iloc[0]
            for name in ("cost", "e_rms", "u_rms", "f_tilde_rms", "e_final"):
                np.testing.assert_allclose(row[name], getattr(ref, name), rtol=rtol,
                                           err_msg=f"{arch} {seed} {name}")
    out = tmp_path / "t.parquet"
    code, output = _invoke("trace", path, "--arch", "shallow", "--seed", "1", "--results",
                           results, "-o", out)
    assert code == 0 and "equals the stored run" in output, output
    trace = pq.read_table(out).to_pandas()
    for j in range(2):
        assert {f"u_{j}", f"v_{j}", f"d_{j}"} <= set(trace.columns)
    g = np.array([[[1.0 + 0.5 * np.cos(x1), 0.3 + t], [0.8 * np.sin(x0), 2.0 + x0 * x0]]
                  for x0, x1, t in zip(trace.x_0, trace.x_1, trace.t, strict=True)])
    u, v = trace[["u_0", "u_1"]].to_numpy(), trace[["v_0", "v_1"]].to_numpy()
    np.testing.assert_allclose(np.einsum("kij,kj->ki", g, u), v, rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(trace.d_0, 0.2 * np.sin(2 * np.pi * 0.477464829275686
                                                       * trace.t + 1.0), rtol=1e-12)
    assert (trace.d_1 == 0.0).all()


def test_a_singular_gain_stops_its_runs_with_status_gain_singular(tmp_path):
    """g = diag(1, 0) from t = 0.1 s: every run stops there, status gain_singular and
    t_end = 0.1 s in the rows (not diverged, not plant_nonfinite), and mc run says so."""
    path = write(tmp_path, edit(('input_gain = "gain"', 'input_gain = "singular"'),
                                ("params = { a = 0.7 }", "params = { a = 0.7, t_off = 0.1 }")))
    results = tmp_path / "results"
    code, output = _invoke("run", path, "--results", results, "--jobs", "1")
    assert code == 0, output
    assert "4 stopped at a singular input gain g(x, t)" in output, output
    stored = rows(results, "gain")
    assert set(stored["status"]) == {"gain_singular"}
    assert (stored["t_end"] == 100 * 1e-3).all() and (stored["steps"] == 100).all()

    # the report counts them apart from divergence, in Table I and in a claim of their own
    code, output = _invoke("report", path, "--results", results)
    assert code == 0, output
    report = results / "gain" / "report"
    table = pd.read_csv(report / "table1.csv")
    assert (table["gain_singular"] == table["runs"]).all() and (table["diverged"] == 0).all()
    assert np.allclose(table["t_gain_singular_median"], 0.1)
    claims = [c for c in json.loads((report / "claims.json").read_text())
              if c.get("counts") == "gain-singular"]
    assert len(claims) == len(table) and all(c["value"] == c["n"] for c in claims)
    assert "stopped at a singular or non-finite input gain g(x, t)" in claims[0]["text"]
    assert "stopped at a singular input gain" in (report / "index.md").read_text()
    assert problems(report) == []


def test_new_settings_are_in_the_hash_only_where_they_are_not_the_papers(tmp_path):
    """robust = "sgn", adaptation's θ̄ and a disturbance's zero phase at their defaults
    leave a study's hash as it was; each other value is a new hash."""
    base = load_study(write(tmp_path, TINY_STUDY, "base.toml")).hash
    same = edit(("[controller]\n", '[controller]\nrobust = "sgn"\n'), text=TINY_STUDY)
    assert load_study(write(tmp_path, same, "same.toml")).hash == base
    hashes = {load_study(write(tmp_path, text, f"h{k}.toml")).hash for k, text in enumerate((
        STUDY, edit(("robust_width = 0.05", "robust_width = 0.1")),
        edit(('robust = "sat"', 'robust = "tanh"')),
        edit(('input_gain = "gain"\n', "")),
        edit(("phase = [1.0, 0.0]", "phase = [1.0, 0.5]")),
        edit(("gamma = 5.0\n", 'gamma = 5.0\nadaptation = "projection"\ntheta_bar = 2.0\n')),
        edit(("gamma = 5.0\n", 'gamma = 5.0\nadaptation = "projection"\ntheta_bar = 3.0\n')),
    ))}
    assert len(hashes) == 7 and base not in hashes


def test_robust_width_and_theta_bar_are_swept_into_columns(tmp_path):
    """[sweep] robust_width and theta_bar: a grid point each, a float64 column of the rows
    each; robust itself is not sweepable."""
    text = edit(("robust_width = 0.05\n", ""),
                ("gamma = 5.0\n", 'gamma = 5.0\nadaptation = "projection"\n'),
                ('[[architecture]]\nname = "none"\nkind = "none"\n\n', ""),
                ("seeds = 2", "seeds = 1"))
    text += "\n[sweep]\nrobust_width = [0.05, 0.2]\ntheta_bar = [0.1, 2.0]\n"
    study = load_study(write(tmp_path, text))
    assert [p.study.architectures[0].controller.robust_width for p in study.grid_points()] \
        == [0.05, 0.05, 0.2, 0.2]
    results = tmp_path / "results"
    code, output = _invoke("run", tmp_path / "s.toml", "--results", results, "--quiet",
                           "--jobs", "1")
    assert code == 0, output
    stored = rows(results, "gain")
    assert sorted(zip(stored.robust_width, stored.theta_bar, strict=True)) == [
        (0.05, 0.1), (0.05, 2.0), (0.2, 0.1), (0.2, 2.0)]
    assert stored.cost.nunique() == 4


@pytest.mark.parametrize(("text", "key", "allowed"), [
    (edit(('input_gain = "gain"', 'input_gain = "flat"')), "plant.input_gain",
     "must return an n x n array of numbers (n = 2, one input per state); got shape (2,)"),
    (edit(('input_gain = "gain"', 'input_gain = "wide"')), "plant.input_gain", "shape (2, 3)"),
    (edit(('input_gain = "gain"', 'input_gain = "zero"')), "plant.input_gain",
     "is singular at x0"),
    (edit(('input_gain = "gain"', 'input_gain = "nope"')), "plant.input_gain",
     "has no function 'nope'"),
    (edit(("robust_width = 0.05", "robust_width = 0.0")), "controller.robust_width",
     "must be > 0"),
    (edit(("robust_width = 0.05", "robust_width = -1.0")), "controller.robust_width",
     "must be > 0"),
    (edit(("robust_width = 0.05\n", "")), "controller.robust_width", "missing"),
    (edit(('robust = "sat"', 'robust = "sgn"')), "controller.robust_width",
     'robust = "sgn" has no boundary layer'),
    (edit(('robust = "sat"', 'robust = "smooth"')), "controller.robust",
     "allowed: sgn, sat, tanh"),
    (edit(("gamma = 5.0\n", 'gamma = 5.0\nadaptation = "projection"\ntheta_bar = 0.0\n')),
     "controller.theta_bar", "must be > 0"),
    (edit(("gamma = 5.0\n", 'gamma = 5.0\nadaptation = "projection"\n')),
     "controller.theta_bar", "missing"),
    (edit(("gamma = 5.0\n", 'gamma = 5.0\ntheta_bar = 1.0\n')), "controller.theta_bar",
     'adaptation = "gradient" does not use it'),
    (edit(("gamma = 5.0\n", 'gamma = 5.0\nadaptation = "proj"\n')), "controller.adaptation",
     "projection"),
    (edit(("phase = [1.0, 0.0]", "phase = [1.0, 0.0, 2.0]")), "disturbance",
     "must be one number or a list of n = 2 numbers"),
    (edit(('kind = "sinusoid"\namplitude = [0.2, 0.0]\nfrequency = 0.477464829275686\n'
           "phase = [1.0, 0.0]", 'kind = "python"\nmodule = "p.py"\nfunction = "long_push"')),
     "disturbance.function", "must return an array of shape (2,)"),
    (STUDY + '\n[sweep]\nrobust = ["sat", "tanh"]\n', "sweep.robust",
     "give each its own [[architecture]]"),
])
def test_a_bad_setting_is_refused_at_load(tmp_path, text, key, allowed):
    """Exit 2, one line naming the key and what is allowed, nothing written."""
    path = write(tmp_path, text)
    before = _snapshot(tmp_path)
    code, output = _invoke("run", path, "--results", tmp_path / "results", "--quiet")
    message = _message(output)
    assert code == 2, output
    assert key in message and allowed in message, message
    assert _snapshot(tmp_path) == before


def test_a_disturbance_per_state_keeps_the_single_sinusoid_to_the_bit(tmp_path):
    """A number for amplitude and frequency (no phase) is the table of before, to the bit;
    lists give d_i = A_i sin(2π f_i t + φ_i); a Python d(t, params) is its own table."""
    from resnet_mc import kernels

    n, dt, steps = 3, 1e-3, 50
    old, _ = kernels.sinusoid_tables(0.0, 0.5, np.full(n, 2.0 * math.pi * 0.7), 0.0, dt=dt,
                                     n_steps=steps)
    got, _ = _disturbance(Disturbance("sinusoid", 0.5, 0.7), [0], n, dt, steps)
    assert got.tobytes() == old[:steps].tobytes()
    amplitude, frequency, phase = (0.5, 0.0, 2.0), (0.7, 1.0, 0.3), (0.0, 1.0, -2.0)
    got, _ = _disturbance(Disturbance("sinusoid", amplitude, frequency, phase=phase), [0], n,
                          dt, steps)
    t = np.arange(steps)[:, None] * dt
    want = np.array(amplitude) * np.sin(2 * np.pi * np.array(frequency) * t + np.array(phase))
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-15)
    (tmp_path / "p.py").write_text(MODULE)
    push = read_module(tmp_path, "p.py", "push")
    table = disturbance_table(push, (("a", 0.7),), 2, dt, steps)
    np.testing.assert_allclose(table[:, 0], 0.2 * np.sin(3.0 * t[:, 0] + 1.0), rtol=1e-15)
    assert (table[:, 1] == 0.0).all()


def test_the_harvested_predator_prey_example_is_the_numpy_euler_loop(tmp_path):
    """studies/harvested-predator-prey.toml (its plant module as shipped, 0.5 s, 2 seeds,
    its resnet-sat architecture and `none` under the same sat term): mc run's stored J,
    ‖e_rms‖, ‖u_rms‖ are those of a numpy Euler loop of the Lotka–Volterra model with
    Schaefer harvesting written from the papers, ẋ = f(x) + g(x) u + d, u = g(x)⁻¹ v, to
    1e-12 relative without a network and to the naive tolerance with the ResNet."""
    import shutil

    from resnet_mc.pipeline.randomness import initial_weights

    root = Path(__file__).parents[2] / "studies"
    (tmp_path / "plants").mkdir()
    shutil.copy(root / "plants" / "harvested_predator_prey.py", tmp_path / "plants")
    text = (root / "harvested-predator-prey.toml").read_text()
    text = text.replace("t_final = 10.0", "t_final = 0.5").replace("seeds = 100", "seeds = 2")
    text = text.replace("gamma = 1.0\n\n[monte_carlo]",
                        'gamma = 1.0\nrobust = "sat"\nrobust_width = 0.05\n\n[monte_carlo]')
    head, *archs = text.split("[[architecture]]")
    keep = [a for a in archs if 'name = "resnet-sat"' in a or 'name = "none"' in a]
    keep = [a.replace('robust = "sat"\nrobust_width = 0.05\n', "") for a in keep]
    text = head + "".join("[[architecture]]" + a for a in keep)
    text = text.split("[report]")[0] + '[report]\nsubject = "resnet-sat"\n'
    path = tmp_path / "example.toml"
    path.write_text(text)
    results = tmp_path / "results"
    code, output = _invoke("run", path, "--results", results, "--quiet", "--jobs", "1")
    assert code == 0, output
    stored = rows(results, "harvested-predator-prey")
    alpha, beta, gamma, delta = 2.0 / 3.0, 4.0 / 3.0, 1.0, 1.0
    omega, dt, steps = np.array([0.5, 1.0]), 1e-3, 500
    d = np.array([[0.1 * math.sin(2.0 * math.pi * 0.1 * (i * dt)), 0.0] for i in range(steps)])
    for arch, kind, rtol in (("none", "none", 1e-12), ("resnet-sat", "resnet", 1e-10)):
        kw = {} if kind == "none" else {"blocks": 10, "hidden_layers": 1, "width": 10}
        net = naive.describe(kind, 2, **kw)
        theta0 = initial_weights([0, 1], net.n_weights, 0.05)
        for seed in (0, 1):
            ref = naive.simulate(
                net, None, np.array([1.0, 0.5]), None, theta0[seed], dt=dt, n_steps=steps,
                sigma_e=2.0, sigma_s=2.0, gamma=1.0, robust="sat", robust_width=0.05,
                drift=lambda x: np.array([alpha * x[0] - beta * x[0] * x[1],
                                          delta * x[0] * x[1] - gamma * x[1]]),
                reference=lambda t: (1.5 + 0.5 * np.sin(omega * t),
                                     0.5 * omega * np.cos(omega * t)),
                disturbance=d, input_gain=lambda x, t: np.diag([-x[0], -x[1]]))
            row = stored[(stored.architecture == arch) & (stored.seed == seed)].iloc[0]
            assert row["status"] == "ok"
            for name in ("cost", "e_rms", "u_rms", "f_tilde_rms", "e_final"):
                np.testing.assert_allclose(row[name], getattr(ref, name), rtol=rtol,
                                           err_msg=f"{arch} {seed} {name}")


def test_a_key_of_params_its_python_disturbance_reads_is_read(tmp_path):
    """params.k read by d(t, params) alone is a key of the plant's params that a run uses, so
    it is not refused as unread (it was: only the drift and the gain were read); a key that
    neither reads still is, by name."""
    module = MODULE + "\n\ndef kick(t, params):\n    return np.array([params.k * t, 0.0])\n"
    text = edit(("params = { a = 0.7 }", "params = { a = 0.7, k = 0.25 }"),
                ('kind = "sinusoid"\namplitude = [0.2, 0.0]\nfrequency = 0.477464829275686\n'
                 "phase = [1.0, 0.0]", 'kind = "python"\nmodule = "p.py"\nfunction = "kick"'))
    study = load_study(write(tmp_path, text, "kick.toml", module))
    assert dict(study.plant.params) == {"a": 0.7, "k": 0.25}
    assert study.disturbance.function.function == "kick"
    unread = text.replace("params = { a = 0.7, k = 0.25 }", "params = { a = 0.7, k = 0.25, "
                                                             "z = 1.0 }")
    code, output = _invoke("run", write(tmp_path, unread, "unread.toml", module),
                           "--results", tmp_path / "results")
    assert code == 2 and "params.z" in _message(output), output
    assert not (tmp_path / "results").exists()
