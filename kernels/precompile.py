"""What a first call of the kernels compiles: which kernel a call uses, and whether it compiled.

Numba compiles a kernel on its first call in a process, or loads the machine code an earlier
process left in its cache (``cache=True``, see :mod:`~resnet_mc.kernels._jit`). Calls that
share a :class:`KernelKey` share one compiled kernel and one entry of that cache:
:func:`simulate_kernel_key` names the kernel :func:`~resnet_mc.kernels.simulate` (batched)
calls for a layout, scenario and controller (:func:`batched_kernel_key` where that is the
batched one), :func:`per_run_kernel_key` the one :func:`~resnet_mc.kernels.simulate_trace`
calls, so that ``mc warm`` compiles each once.
:func:`watch_compiles` records what Numba compiles while a block runs (its ``numba:compile``
events): nothing, where every kernel the block called was in memory or in the cache.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

from numba.core import event

from resnet_mc.kernels.batched import DEFAULT_LANES
from resnet_mc.kernels.layout import NetworkLayout
from resnet_mc.kernels.scenario import (
    USER_PLANT,
    Scenario,
    Variant,
    batched_variant,
    variant_of,
)
from resnet_mc.kernels.simulate import _hidden_width
from resnet_mc.kernels.vocabulary import ACTIVATIONS


@dataclass(frozen=True)
class KernelKey:
    """One compiled closed-loop kernel: its method, compile-time sizes and variant.

    ``n``, ``width`` and ``lanes`` are the batched kernel's constants (None for the per-run
    kernel, which takes any size). A user's plant function is not part of it: the kernels
    take it as an argument (:mod:`~resnet_mc.kernels.user_plant`); nor are a scenario's
    reference, disturbance and noise, the robust term or the law: run-time data.
    """

    method: str
    variant: Variant
    n: int | None = None
    width: int | None = None
    lanes: int | None = None

    def describe(self) -> str:
        """``batched kernel n=10 w=10 L=32, tanh`` and the variant's other choices."""
        v = self.variant
        parts = [ACTIVATIONS[v.activation]]
        if v.plant == USER_PLANT:
            parts.append("user plant")
        if v.input_gain:
            parts.append("input gain")
        sizes = f" n={self.n} w={self.width} L={self.lanes}" if self.method == "batched" else ""
        return f"{self.method} kernel{sizes}, {', '.join(parts)}"


def batched_kernel_key(layout: NetworkLayout, scenario: Scenario | None,
                       lanes: int = DEFAULT_LANES) -> KernelKey:
    """The batched kernel that ``simulate(layout, ..., scenario=scenario, lanes=lanes)`` calls."""
    return KernelKey("batched", variant_of(layout.activation_code, scenario), n=layout.n,
                     width=_hidden_width(layout), lanes=int(lanes))


def per_run_kernel_key(layout: NetworkLayout, scenario: Scenario | None) -> KernelKey:
    """The per-run kernel that ``simulate_trace(layout, ..., scenario=scenario)`` calls."""
    return KernelKey("per-run", variant_of(layout.activation_code, scenario))


def simulate_kernel_key(layout: NetworkLayout, scenario: Scenario | None, *,
                        robust: str = "sgn", adaptation: str = "gradient",
                        lanes: int = DEFAULT_LANES) -> KernelKey:
    """The kernel ``simulate(layout, ..., scenario=scenario, robust=robust,
    adaptation=adaptation)`` calls: the batched one, or the per-run one where the batched
    kernel does not hold the controller (a boundary layer, the projection law) or the
    scenario (an input gain)."""
    if robust == "sgn" and adaptation != "projection" \
            and batched_variant(variant_of(layout.activation_code, scenario)):
        return batched_kernel_key(layout, scenario, lanes)
    return per_run_kernel_key(layout, scenario)


@dataclass
class Compiles:
    """The functions Numba compiled while :func:`watch_compiles` watched: the outermost ones
    (a kernel, not the helpers its compilation compiled), as Numba dispatchers."""

    functions: list[Any] = field(default_factory=list)

    @property
    def cached(self) -> list[Any]:
        """Those Numba wrote to its cache: a later process loads them."""
        return [f for f in self.functions if f.stats.cache_path is not None]

    @property
    def per_process(self) -> list[Any]:
        """Those compiled for this process only (``cache=False``: code around a user's plant
        function)."""
        return [f for f in self.functions if f.stats.cache_path is None]


@contextmanager
def watch_compiles() -> Iterator[Compiles]:
    """Record what Numba compiles in the block; read the :class:`Compiles` after it ends."""
    found = Compiles()
    with event.install_recorder("numba:compile") as recorder:
        yield found
    depth = 0  # a kernel's compilation nests the compilations of the helpers it calls
    for _, ev in recorder.buffer:
        if ev.is_start:
            if depth == 0:
                found.functions.append(ev.data["dispatcher"])
            depth += 1
        else:
            depth -= 1
