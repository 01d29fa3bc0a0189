"""Numba-jitted numerical core of resnet-mc: networks, plant and closed loop.

Arrays and scalars in, arrays and scalars out: no I/O, no randomness, no configuration
objects. The public functions below validate their arguments and call the jitted kernels;
see ``docs/kernel-api.md`` for the contract and each module for the paper's equations.

Importing this package first settles where Numba caches the machine code
(:mod:`~resnet_mc.kernels._numba_cache`) and which vector width it may use
(:mod:`~resnet_mc.kernels._numba_target`): both must happen before any kernel is compiled,
and every kernel module is imported after this file has run. The public names are loaded
lazily (PEP 562): ``from resnet_mc.kernels import simulate`` imports its module, and Numba,
on first use, so that the pipeline can import :mod:`~resnet_mc.kernels.vocabulary` to
validate a study (``mc status``) without loading Numba.
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

from resnet_mc.kernels._numba_cache import ensure_writable_cache
from resnet_mc.kernels._numba_target import prefer_wide_vectors

ensure_writable_cache(Path(__file__).parent)
prefer_wide_vectors()

#: The module of each public name, imported when the name is first looked up.
_HOMES: dict[str, str] = {
    "DEFAULT_LANES": "vocabulary",
    "ESCAPE_NORM": "closed_loop",
    "METRIC_FIELDS": "closed_loop",
    "PLANT_NONFINITE": "closed_loop",
    "GAIN_SINGULAR": "closed_loop",
    "ROBUST_TERMS": "vocabulary",
    "GRADIENT_LAYOUTS": "layout",
    "NETWORK_KINDS": "layout",
    "WEIGHTLESS_KINDS": "layout",
    "NetworkLayout": "layout",
    "network_layout": "layout",
    "forward": "network",
    "phi_prime": "network",
    "phi_prime_t_e": "network",
    "plant_drift": "plant",
    "regressor": "plant",
    "sinusoid_tables": "plant",
    "Scenario": "scenario",
    "PlantRaised": "user_plant",
    "METHODS": "simulate",
    "RunMetrics": "simulate",
    "Trace": "simulate",
    "simulate": "simulate",
    "simulate_trace": "simulate",
    "ACTIVATIONS": "vocabulary",
    "ADAPTATION_LAWS": "vocabulary",
}

__all__ = [
    "ACTIVATIONS",
    "ADAPTATION_LAWS",
    "DEFAULT_LANES",
    "ESCAPE_NORM",
    "GAIN_SINGULAR",
    "GRADIENT_LAYOUTS",
    "METHODS",
    "METRIC_FIELDS",
    "NETWORK_KINDS",
    "NetworkLayout",
    "PLANT_NONFINITE",
    "PlantRaised",
    "ROBUST_TERMS",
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

if TYPE_CHECKING:  # what type checkers and IDEs see; at run time __getattr__ loads them
    from resnet_mc.kernels.closed_loop import (
        ESCAPE_NORM,
        GAIN_SINGULAR,
        METRIC_FIELDS,
        PLANT_NONFINITE,
    )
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
    from resnet_mc.kernels.simulate import (
        METHODS,
        RunMetrics,
        Trace,
        simulate,
        simulate_trace,
    )
    from resnet_mc.kernels.user_plant import PlantRaised
    from resnet_mc.kernels.vocabulary import (
        ACTIVATIONS,
        ADAPTATION_LAWS,
        DEFAULT_LANES,
        ROBUST_TERMS,
    )


def __getattr__(name: str) -> Any:
    """The public ``name``, from its module (imported now if it is not yet)."""
    if name not in _HOMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_HOMES[name]}"), name)
    globals()[name] = value  # later look-ups find it without calling __getattr__
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})


class _Package(ModuleType):
    """This package's module type: a public name stays bound to its function or value."""

    def __setattr__(self, name: str, value: Any) -> None:
        # The import system binds each loaded submodule to its name on the package; the
        # module simulate.py must not replace the function simulate that this package names.
        if name in _HOMES and isinstance(value, ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
