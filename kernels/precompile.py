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

from resnet_mc.kernels.arguments import hidden_width
from resnet_mc.kernels.batched import DEFAULT_LANES
from resnet_mc.kernels.layout import NetworkLayout
from resnet_mc.kernels.scenario import Scenario, Variant
from resnet_mc.kernels.simulate import batched_holds
from resnet_mc.kernels.vocabulary import ACTIVATIONS


@dataclass(frozen=True)
class KernelKey:
    """One compiled closed-loop kernel: its method, compile-time sizes and variant.

    ``n``, ``width`` and ``lanes`` are the batched kernel's constants (None for the per-run
    kernel, which takes any size). No part of a scenario is in it, nor the robust term or
    the law: run-time data (a user's plant and input gain are arguments,
    :mod:`~resnet_mc.kernels.user_plant`).
    """

    method: str
    variant: Variant
    n: int | None = None
    width: int | None = None
    lanes: int | None = None

    def describe(self) -> str:
        """``batched kernel n=10 w=10 L=32, tanh``: the method, its sizes, the activation."""
        activation = ACTIVATIONS[self.variant.activation]
        sizes = f" n={self.n} w={self.width} L={self.lanes}" if self.method == "batched" else ""
        return f"{self.method} kernel{sizes}, {activation}"


def batched_kernel_key(layout: NetworkLayout, lanes: int = DEFAULT_LANES) -> KernelKey:
    """The batched kernel that ``simulate(layout, ..., lanes=lanes)`` calls, whatever the
    scenario."""
    return KernelKey("batched", Variant(layout.activation_code), n=layout.n,
                     width=hidden_width(layout), lanes=int(lanes))


def per_run_kernel_key(layout: NetworkLayout) -> KernelKey:
    """The per-run kernel that ``simulate_trace(layout, ...)`` calls, whatever the
    scenario."""
    return KernelKey("per-run", Variant(layout.activation_code))


def simulate_kernel_key(layout: NetworkLayout, scenario: Scenario | None, *,
                        robust: str = "sgn", adaptation: str = "gradient",
                        lanes: int = DEFAULT_LANES) -> KernelKey:
    """The kernel ``simulate(layout, ..., scenario=scenario, robust=robust,
    adaptation=adaptation)`` calls: the batched one, or the per-run one where the batched
    kernel does not hold the controller (a boundary layer, the projection law) or the
    scenario (an input gain): :func:`~resnet_mc.kernels.simulate.batched_holds`."""
    if batched_holds(scenario, robust, adaptation):
        return batched_kernel_key(layout, lanes)
    return per_run_kernel_key(layout)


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
