"""The randomness convention, and that a stored row is the run the convention describes."""

from __future__ import annotations

import numpy as np

from resnet_mc import kernels
from resnet_mc.pipeline.planning import plan
from resnet_mc.pipeline.randomness import draw_plant, initial_weights
from resnet_mc.pipeline.study import load_study
from resnet_mc.pipeline.work import run_batch


def _stream(seed: int, key: int) -> np.random.Generator:
    """The documented convention, written out again: SeedSequence(seed, spawn_key=(key,))."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(key,)))


def test_plant_draw_order():
    rng = _stream(7, 0)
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
        assert np.array_equal(row, _stream(seed, 1).uniform(-0.05, 0.05, 30))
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
    rng = _stream(3, 0)  # plant.seed = 3
    A, x0, omega = rng.uniform(0, 0.1, (3, 18)), rng.uniform(0, 2, 3), rng.uniform(0, 20, 3)
    theta0 = _stream(4, 1).uniform(-0.05, 0.05, layout.n_weights)
    by_hand = kernels.simulate(layout, A, x0, omega, theta0, dt=1e-3, n_steps=300,
                               sigma_e=2.0, sigma_s=2.0, gamma=1.0,
                               adaptation=arch.controller.adaptation, method="per-run")
    for name in kernels.RunMetrics._fields:
        assert result.metrics[name][2] == getattr(by_hand, name)[0], name


def _affine_fit(a: np.ndarray, b: np.ndarray) -> float:
    """|correlation| of b with a: 1 where b is an affine image of a."""
    return abs(float(np.corrcoef(a, b)[0, 1]))


def test_weights_of_run_s_are_independent_of_plant_s():
    """Seed 0 of Table I runs on plant 0: its weights must not be a copy of that plant's A.

    With one stream per seed (schema 2), weights[:600] = A.ravel() - 0.05 exactly; the same
    check on that convention shows the defect, so the check can fail.
    """
    n, P = 10, 1000  # more weights than A has entries (6n^2 = 600)
    for s in (0, 1, 7):
        A = draw_plant(s, n).A.ravel()
        weights = initial_weights([s], P, 0.05)[0]
        assert _affine_fit(A, weights[:A.size]) < 0.2, s  # 5 sigma of 1/sqrt(600)
        shared = np.random.default_rng(s)
        old_A = shared.uniform(0, 0.1, (n, 6 * n)).ravel()
        old_weights = np.random.default_rng(s).uniform(-0.05, 0.05, P)
        assert _affine_fit(old_A, old_weights[:old_A.size]) > 1 - 1e-12
        assert np.allclose(old_weights[:old_A.size], old_A - 0.05, rtol=0, atol=1e-15)
