"""The randomness convention, and that a stored row is the run the convention describes."""

from __future__ import annotations

import numpy as np

from resnet_mc import kernels
from resnet_mc.pipeline.randomness import draw_plant, initial_weights
from resnet_mc.pipeline.runner import plan, run_batch
from resnet_mc.pipeline.study import load_study


def test_plant_draw_order():
    rng = np.random.default_rng(7)
    A = rng.uniform(0, 0.1, (4, 24))
    x0 = rng.uniform(0, 2, 4)
    omega = rng.uniform(0, 20, 4)
    plant = draw_plant(7, 4)
    assert np.array_equal(plant.A, A) and np.array_equal(plant.x0, x0)
    assert np.array_equal(plant.omega, omega)


def test_initial_weights_one_generator_per_seed():
    theta0 = initial_weights([5, 2, 9], 30, 0.05)
    assert theta0.shape == (3, 30) and theta0.flags.c_contiguous
    for row, seed in zip(theta0, [5, 2, 9], strict=True):
        assert np.array_equal(row, np.random.default_rng(seed).uniform(-0.05, 0.05, 30))
    assert initial_weights([1, 2], 0, 0.05).shape == (2, 0)


def test_batch_is_the_documented_run(tiny):
    """Seed 4 of the tiny study, simulated by hand from the convention, equals its batch."""
    study = load_study(tiny)
    [task] = [t for t in plan(study, seeds=range(2, 6), architectures=["resnet"], done=set(),
                              batch_size=None, jobs=1)]
    assert task.seeds == (2, 3, 4, 5)
    result = run_batch(task)
    arch = study.architecture("resnet")
    layout = kernels.network_layout("resnet", 3, blocks=2, hidden_layers=1, width=3)
    rng = np.random.default_rng(3)  # plant.seed = 3
    A, x0, omega = rng.uniform(0, 0.1, (3, 18)), rng.uniform(0, 2, 3), rng.uniform(0, 20, 3)
    theta0 = np.random.default_rng(4).uniform(-0.05, 0.05, layout.n_weights)
    by_hand = kernels.simulate(layout, A, x0, omega, theta0, dt=1e-3, n_steps=300,
                               sigma_e=2.0, sigma_s=2.0, gamma=1.0,
                               adaptation=arch.controller.adaptation, method="per-run")
    for name in kernels.RunMetrics._fields:
        assert result.metrics[name][2] == getattr(by_hand, name)[0], name
