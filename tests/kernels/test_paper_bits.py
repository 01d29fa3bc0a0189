"""The paper's closed loop, pinned to the bit: digests of kernel outputs taken before scenarios.

Both kernels agree with each other bit for bit (test_closed_loop.py), but a change to both
would pass that check. These digests were computed from the kernels before plant kinds,
references, disturbances and activations were added (issue 16); the paper's scenario (the
random-basis plant, the sinusoid reference, no disturbance, exact measurements, tanh) must
still give exactly these numbers, since results of it are stored and being computed.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from resnet_mc.kernels import network_layout, simulate, simulate_trace
from resnet_mc.pipeline.randomness import draw_plant, initial_weights

CASES = {
    "resnet": dict(blocks=3, hidden_layers=1, width=5),
    "fully-connected": dict(blocks=2, hidden_layers=2, width=4),
    "shallow": dict(width=6),
    "identity": {},
    "none": {},
}
LAWS = [{}, dict(adaptation="e-mod", sigma_theta=1.0),
        dict(adaptation="sigma-mod", sigma_theta=0.5), dict(gradient_layout="authors-code"),
        dict(gamma=0.0)]
GAINS = {"sigma_e": 2.0, "sigma_s": 1.0, "gamma": 3.0}

#: sha256 of every metric of both kernels over LAWS, then of one trace: first 16 hex digits.
DIGESTS = {
    "resnet": "f0e97ce9897b5dfd",
    "fully-connected": "5b52a5f6892e987b",
    "shallow": "9f6b0c72cf150c9a",
    "identity": "aeb753c8083b41d7",
    "none": "39df2d8250261c92",
}
#: The paper's ResNet (n = 10, 10 blocks of width 10) on plant seed 0, 40 runs, 300 steps.
PAPER_RESNET_DIGEST = "20220f5d13d6cf9a"
#: The metrics the digests were taken of; a later field (plant_fault, 0 for the paper's
#: plant, checked apart) is no part of them.
PINNED_FIELDS = ("cost", "e_rms", "f_tilde_rms", "u_rms", "e_final", "e_tail_max", "t_end",
                 "steps", "diverged")


def _pinned(metrics) -> list[np.ndarray]:
    """The :data:`PINNED_FIELDS` of ``metrics``, after checking that no plant failed."""
    assert not metrics.plant_fault.any()
    return [getattr(metrics, name) for name in PINNED_FIELDS]


def _digest(arrays) -> str:
    h = hashlib.sha256()
    for value in arrays:
        h.update(np.ascontiguousarray(value).tobytes())
    return h.hexdigest()[:16]


@pytest.mark.parametrize("kind", list(CASES))
def test_paper_scenario_is_bit_for_bit_what_it_was(kind):
    plant = draw_plant(7, 4)
    layout = network_layout(kind, 4, **CASES[kind])
    theta0 = initial_weights(range(5), layout.n_weights, 0.3)
    arrays = []
    for law in LAWS:
        for method in ("batched", "per-run"):
            arrays.extend(_pinned(simulate(layout, plant.A, plant.x0, plant.omega, theta0,
                                           dt=1e-3, n_steps=400, method=method,
                                           **{**GAINS, **law})))
    tr = simulate_trace(layout, plant.A, plant.x0, plant.omega, theta0[1], dt=1e-3,
                        n_steps=400, record_every=7, **GAINS)
    arrays.extend((tr.t, tr.e, tr.x, tr.x_d, tr.weights, tr.e_norm, tr.f_tilde_norm,
                   tr.u_norm))
    assert _digest(arrays) == DIGESTS[kind]


def test_paper_resnet_is_bit_for_bit_what_it_was():
    layout = network_layout("resnet", 10, blocks=10, hidden_layers=1, width=10)
    plant = draw_plant(0, 10)
    theta0 = initial_weights(range(40), layout.n_weights, 0.05)
    metrics = simulate(layout, plant.A, plant.x0, plant.omega, theta0, dt=5e-4, n_steps=300,
                       sigma_e=2.0, sigma_s=2.0, gamma=1.0)
    assert _digest(_pinned(metrics)) == PAPER_RESNET_DIGEST
