"""The example studies' plants against an independent plain-numpy Euler loop, to 1e-12.

studies/lorenz.toml and studies/van-der-pol.toml name a Python module's drift, a reference,
a disturbance and noise; what ``mc run`` gives the kernels for their runs
(``kernel_inputs``) is simulated here and compared with ``naive.simulate`` fed with the
systems written from their papers (``naive.lorenz``, ``naive.van_der_pol``), the reference
as a formula and the noise drawn again by the documented convention.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from resnet_mc import kernels
from resnet_mc.pipeline.randomness import initial_weights
from resnet_mc.pipeline.study import load_study
from resnet_mc.pipeline.study.inputs import kernel_inputs

from . import naive
from .test_closed_loop import FLOAT_FIELDS

STUDIES = Path(__file__).resolve().parents[2] / "studies"
EXAMPLE_RTOL = 1e-12
N_STEPS = 300
SEEDS = (0, 7)


def _noise(seed: int, shape: tuple[int, int], draws: int) -> list[np.ndarray]:
    """The documented convention written out: SeedSequence(seed, spawn_key=(2,)), N(0, 1)
    draws of the whole horizon, one after the other; the first N_STEPS steps of each."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2,)))
    return [rng.standard_normal(shape)[:N_STEPS] for _ in range(draws)]


def _reference(offset, amplitude, omega, phase):
    return lambda t: (offset + amplitude * np.sin(omega * t + phase),
                      amplitude * omega * np.cos(omega * t + phase))


def _naive_scenario(name: str, seed: int, dt: float, n: int, steps: int) -> dict:
    if name == "lorenz":
        w, v = _noise(seed, (steps, n), 2)
        return dict(drift=lambda x: naive.lorenz(x, 10.0, 28.0, 8.0 / 3.0),
                    reference=_reference(np.array([0.0, 0.0, 25.0]), 5.0,
                                         np.array([1.0, 1.0, 2.0]),
                                         np.array([0.0, np.pi / 2, 0.0])),
                    disturbance=0.1 / np.sqrt(dt) * w, noise=0.01 * v)
    t = np.arange(N_STEPS)[:, None] * dt
    return dict(drift=lambda x: naive.van_der_pol(x, 1.0),
                reference=_reference(0.0, 1.0, 1.0, np.array([0.0, np.pi / 2])),
                disturbance=np.repeat(0.5 * np.sin(2 * np.pi * 0.5 * t), n, axis=1))


#: The hidden width of each example's ResNet here: the tiny study's n = 3, w = 4 kernel and
#: the n = 2, w = 2 one of the pipeline's plant tests.
NAIVE_WIDTHS = {"lorenz": 4, "van-der-pol": 2}


@pytest.mark.parametrize("name", ["lorenz", "van-der-pol"])
def test_example_study_against_the_naive_euler_loop(name):
    study = load_study(STUDIES / f"{name}.toml")
    arch = study.architecture("resnet")
    # the study's kind, a net naive can afford, of shapes other tests compile too
    kw = dict(blocks=2, hidden_layers=1, width=NAIVE_WIDTHS[name])
    layout = kernels.network_layout(arch.kind, study.plant.n, **kw)
    net = naive.describe(arch.kind, study.plant.n, **kw)
    theta0 = initial_weights(SEEDS, layout.n_weights, study.monte_carlo.weight_init)
    dt = study.simulation.dt
    A, x0, omega, scenario = kernel_inputs(study.plant.plant(None), study.scenario,
                                           study.simulation, SEEDS)
    scenario = scenario._replace(**{k: v[:, :N_STEPS] for k, v in scenario._asdict().items()
                                    if k in ("disturbance", "measurement_noise")
                                    and v is not None and v.ndim == 3})
    if scenario.disturbance is not None and scenario.disturbance.ndim == 2:
        scenario = scenario._replace(disturbance=scenario.disturbance[:N_STEPS])
    scenario = scenario._replace(reference=tuple(r[:N_STEPS + 1] for r in scenario.reference))
    c = arch.controller
    gains = dict(dt=dt, n_steps=N_STEPS, sigma_e=c.sigma_e, sigma_s=c.sigma_s, gamma=c.gamma)
    # (the batched kernel, mc run's; test_scenario.py has it equal the per-run one bit for bit)
    batched = kernels.simulate(layout, A, x0, omega, theta0, scenario=scenario, **gains)
    for row, seed in enumerate(SEEDS):
        ref = naive.simulate(net, None, x0, None, theta0[row], **gains,
                             **_naive_scenario(name, seed, dt, study.plant.n,
                                               study.simulation.n_steps))
        assert not ref.diverged
        for field in FLOAT_FIELDS:
            np.testing.assert_allclose(getattr(batched, field)[row], getattr(ref, field),
                                       rtol=EXAMPLE_RTOL, atol=0, err_msg=f"{name} {field}")
