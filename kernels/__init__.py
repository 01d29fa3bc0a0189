"""Numba-jitted numerical core of resnet-mc: networks, plant and closed loop.

Arrays and scalars in, arrays and scalars out: no I/O, no randomness, no configuration
objects. The public functions below validate their arguments and call the jitted kernels;
see ``docs/kernel-api.md`` for the contract and each module for the paper's equations.

Importing this package first settles where Numba caches the machine code
(:mod:`~resnet_mc.kernels._numba_cache`) and which vector width it may use
(:mod:`~resnet_mc.kernels._numba_target`): both must happen before any kernel is compiled.
"""

from pathlib import Path

from resnet_mc.kernels._numba_cache import ensure_writable_cache
from resnet_mc.kernels._numba_target import prefer_wide_vectors

ensure_writable_cache(Path(__file__).parent)
prefer_wide_vectors()

# The kernel modules import numba: only after the two settings above.

from resnet_mc.kernels.batched import DEFAULT_LANES
from resnet_mc.kernels.closed_loop import ESCAPE_NORM, METRIC_FIELDS
from resnet_mc.kernels.layout import (
    GRADIENT_LAYOUTS,
    NETWORK_KINDS,
    WEIGHTLESS_KINDS,
    NetworkLayout,
    network_layout,
)
from resnet_mc.kernels.network import forward, phi_prime, phi_prime_t_e
from resnet_mc.kernels.plant import plant_drift, regressor, sinusoid_tables
from resnet_mc.kernels.scenario import Scenario
from resnet_mc.kernels.simulate import METHODS, RunMetrics, Trace, simulate, simulate_trace
from resnet_mc.kernels.vocabulary import ACTIVATIONS, ADAPTATION_LAWS

__all__ = [
    "ACTIVATIONS",
    "ADAPTATION_LAWS",
    "DEFAULT_LANES",
    "ESCAPE_NORM",
    "GRADIENT_LAYOUTS",
    "METHODS",
    "METRIC_FIELDS",
    "NETWORK_KINDS",
    "NetworkLayout",
    "RunMetrics",
    "Scenario",
    "Trace",
    "WEIGHTLESS_KINDS",
    "forward",
    "network_layout",
    "phi_prime",
    "phi_prime_t_e",
    "plant_drift",
    "regressor",
    "simulate",
    "simulate_trace",
    "sinusoid_tables",
]
