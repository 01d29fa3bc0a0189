"""Where a batched run's time goes: the plant and control law, the forward pass, the reverse pass.

Issue 18 asks the batched kernel for ≤ 7 ms per paper run. This part of the kernels section
splits a run's time, through the public ``simulate`` only, at the default lane count:

- ``none``'s kernel: the plant (its tanh, sin and sech), the control law, the running sums
  and the lane bookkeeping, which every architecture pays;
- the architecture with γ = 0 (a frozen network: under the gradient law, the bench's, the
  kernels then skip the reverse pass and change nothing else; under e- or σ-modification
  they would still run it), minus ``none``: the forward pass Φ(x; θ̂), its hidden layers'
  tanh included;
- the architecture as the paper runs it (γ = 1) minus γ = 0: the reverse pass fused with the
  update of θ̂.

The three are timed interleaved, repeat by repeat, in an order that reverses from one repeat
to the next (CPU time, one core), and each part is the median of its per-repeat differences,
so that a machine that slows down during the section biases no part. The kernel is branch
free, so each part costs the same whatever the values (a frozen network's runs stay bounded
too); the split is still approximate, as the core overlaps neighbouring parts. Beside it,
:func:`tanh_ns` times ``elementary.tanh`` (what the kernels call) over an array of as many
lane values as one step has, so that the forward pass's share of tanh is count × ns.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from resnet_mc.kernels import DEFAULT_LANES, NetworkLayout, elementary
from resnet_mc.kernels._jit import jit_per_process

from .config import PAPER_STEPS, Arch, Config, Controller, log, median
from .kernels import KernelCase
from .tables import md_table

#: The architecture whose kernel has no network: the plant, the control law and bookkeeping.
BASE_ARCH = "none"
#: The adaptation gain of a frozen network (the kernels then skip the gradient law's reverse
#: pass).
FROZEN_GAMMA = 0.0
#: tanh calls per timing of :func:`tanh_ns` (over one array of lane values, repeated).
_TANH_CALLS = 2_000_000


@dataclass
class ArchAnatomy:
    """One architecture's run, in ms per 10 s run: γ = 1 (the paper's) and γ = 0 (frozen)."""

    arch: str
    tanh_per_step: int
    full_ms: list[float] = field(default_factory=list)
    frozen_ms: list[float] = field(default_factory=list)


@dataclass
class Anatomy:
    """The split of every timed architecture, ``none``'s run and the cost of one tanh."""

    lanes: int
    base_ms: list[float] = field(default_factory=list)
    archs: list[ArchAnatomy] = field(default_factory=list)
    tanh_ns: float | None = None

    def parts_ms(self, arch: ArchAnatomy) -> dict[str, float]:
        """Medians: ``base`` (none), ``forward`` (γ = 0 − none, repeat by repeat),
        ``reverse`` (γ = 1 − γ = 0, repeat by repeat), ``total`` (γ = 1) and, with
        :attr:`tanh_ns`, ``tanh`` (the forward pass's tanh)."""
        base, full, frozen = self.base_ms, arch.full_ms, arch.frozen_ms
        parts = {"base": median(base),
                 "forward": median([f - b for f, b in zip(frozen, base, strict=True)]),
                 "reverse": median([u - f for u, f in zip(full, frozen, strict=True)]),
                 "total": median(full)}
        if self.tanh_ns is not None:
            parts["tanh"] = arch.tanh_per_step * PAPER_STEPS * self.tanh_ns * 1e-6
        return parts


def tanh_per_step(layout: NetworkLayout) -> int:
    """Hidden-layer tanh per Euler step of one run: every matrix's outputs but a block's last."""
    last = set((layout.block_start[1:] - 1).tolist())
    return int(sum(int(layout.fan_out[m]) for m in range(layout.fan_out.shape[0])
                   if m not in last))


@jit_per_process
def _tanh_loop(values, out, rounds):
    for _ in range(rounds):
        for i in range(values.shape[0]):
            out[i] = elementary.tanh(values[i])
    return out[0]


def tanh_ns(values_per_round: int, repeats: int) -> float:
    """Median ns per ``elementary.tanh`` over ``values_per_round`` values in U(−3, 3), in a
    plain loop that LLVM vectorizes (CPU time)."""
    values = np.random.default_rng(0).uniform(-3.0, 3.0, values_per_round)
    out = np.empty_like(values)
    rounds = max(1, _TANH_CALLS // values_per_round)
    _tanh_loop(values, out, 1)  # compile
    seconds = []
    for _ in range(repeats):
        start = time.process_time()
        _tanh_loop(values, out, rounds)
        seconds.append(time.process_time() - start)
    return median(seconds) / (rounds * values_per_round) * 1e9


def _ms_per_run(case: KernelCase, config: Config, gamma: float | None,
                lanes: int) -> float:
    start = time.process_time()
    _, steps, _ = case.simulate("batched", lanes, config.batched_runs, config.kernel_steps,
                                gamma=gamma)
    return (time.process_time() - start) / steps * PAPER_STEPS * 1e3


def measure_anatomy(archs: Sequence[Arch], config: Config, controller: Controller,
                    lanes: int = DEFAULT_LANES) -> Anatomy | None:
    """Time ``none`` and each weighted architecture at γ = 1 and γ = 0, interleaved; None if
    ``archs`` has no ``none`` or no network to split."""
    base = next((a for a in archs if a.name == BASE_ARCH), None)
    networks = [a for a in archs if a.name != BASE_ARCH and a.build().n_weights > 0]
    if base is None or not networks:
        return None
    base_case = KernelCase(base, controller, config.batched_runs)
    cases = [KernelCase(a, controller, config.batched_runs) for a in networks]
    result = Anatomy(lanes, archs=[ArchAnatomy(c.arch.name, tanh_per_step(c.layout))
                                   for c in cases])
    log(f"anatomy: none and {len(cases)} networks at γ = 1 and γ = {FROZEN_GAMMA:g}, L = {lanes}")
    for case in (base_case, *cases):  # γ is an argument: one kernel serves both gains
        case.simulate("batched", lanes, 1, 2)
    for rep in range(config.repeats):
        timings = [(result.base_ms, base_case, None)]
        for case, found in zip(cases, result.archs, strict=True):
            timings += [(found.full_ms, case, None), (found.frozen_ms, case, FROZEN_GAMMA)]
        for into, case, gamma in (timings if rep % 2 == 0 else timings[::-1]):
            into.append(_ms_per_run(case, config, gamma, lanes))
    widest = max(a.tanh_per_step for a in result.archs)
    result.tanh_ns = tanh_ns(max(widest, 1) * lanes, config.repeats)
    return result


ANATOMY_COLUMNS = ["architecture", "hidden tanh per step", "plant and control law (none)",
                   "forward pass (γ = 0 − none)", "… its tanh (count × ns)",
                   "reverse pass and update (γ = 1 − γ = 0)", "run (γ = 1)"]


def markdown(result: Anatomy, target_ms: float) -> str:
    """The section: one row per architecture, ms per 10 s run."""
    rows = []
    for arch in result.archs:
        p = result.parts_ms(arch)
        tanh = f"{p['tanh']:.2f}" if "tanh" in p else "n/a"
        rows.append([arch.arch, f"{arch.tanh_per_step}", f"{p['base']:.2f}",
                     f"{p['forward']:.2f}", tanh, f"{p['reverse']:.2f}", f"{p['total']:.2f}"])
    tanh = ("" if result.tanh_ns is None else
            f" One elementary.tanh (what the kernels call) costs {result.tanh_ns:.2f} ns on "
            f"lane arrays (CPU time), so the forward column's tanh is count × "
            f"{PAPER_STEPS:,} steps × that.")
    return (f"## Batched kernel: where a run's time goes (L = {result.lanes}, ms per 10 s run, "
            f"CPU time, medians of {len(result.base_ms)})\n\n"
            f"{md_table(ANATOMY_COLUMNS, rows)}\n\n"
            f"- none's kernel is the plant (its tanh, sin and sech), the control law and the "
            f"lanes' bookkeeping; γ = 0 freezes the network, so that its kernel skips the "
            f"reverse pass and nothing else. The core overlaps neighbouring parts, so the "
            f"split is approximate.{tanh} Issue 18's target for a run: ≤ {target_ms:.1f} ms.\n")
