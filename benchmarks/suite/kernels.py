"""Kernel timings: per-run, batched (lane sweep) and the numpy reference, with their flop count.

Each architecture runs on the benchmark plant (:class:`KernelCase`); every (architecture,
method) is timed repeat by repeat, interleaved, after a warm-up that compiles each lane count
(:func:`measure_kernels`). :func:`flop_count` is the documented arithmetic of one Euler step
(``benchmarks/bench.py``, "Flop count") that the GFLOP/s columns divide by.
"""

from __future__ import annotations

import importlib.util
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from types import ModuleType

from resnet_mc.kernels import DEFAULT_LANES, NetworkLayout, simulate
from resnet_mc.pipeline.randomness import draw_plant, initial_weights

from .config import N_STATE, ROOT, Arch, Config, Controller, log, median

NAIVE_PATH = ROOT / "tests" / "kernels" / "naive.py"


@dataclass(frozen=True)
class FlopCount:
    """Floating-point operations per Euler step of one run (see ``benchmarks/bench.py``)."""

    forward: int
    reverse_update: int
    plant_control: int
    transcendental: int

    @property
    def total(self) -> int:
        return self.forward + self.reverse_update + self.plant_control


def flop_count(layout: NetworkLayout, adaptation: str = "gradient") -> FlopCount:
    """The documented flop count per step of ``layout`` (bench.py, "Flop count")."""
    n = int(layout.n)
    fan_in = [int(v) for v in layout.fan_in]
    fan_out = [int(v) for v in layout.fan_out]
    starts = [int(v) for v in layout.block_start]
    firsts = set(starts[:-1])
    P = sum(a * b for a, b in zip(fan_in, fan_out, strict=True))
    hidden = sum(fan_in[m] for m in range(len(fan_in)) if m not in firsts)
    shortcut_adds = n * (len(starts) - 1) if layout.shortcut and fan_in else 0
    forward = 2 * P + shortcut_adds
    update = 2 * P + (P if adaptation in ("e-mod", "sigma-mod") else 0)
    reverse_update = 2 * P + 3 * hidden + shortcut_adds + sum(fan_in) + update
    plant_control = 2 * n * 6 * n + 3 * n + n + 5 * n + n + 6 * n + 3 * n + 7
    return FlopCount(forward, reverse_update, plant_control, hidden + 3 * n)


def load_naive() -> ModuleType:
    """The tests' plain-numpy reference (``tests/kernels/naive.py``), imported by path."""
    spec = importlib.util.spec_from_file_location("resnet_mc_bench_naive", NAIVE_PATH)
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot load {NAIVE_PATH}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses resolve annotations through sys.modules
    spec.loader.exec_module(module)
    return module


@dataclass
class Timing:
    """Repeated timings of one (architecture, method); steps and divergences of one call."""

    seconds: list[float] = field(default_factory=list)
    steps: int = 0
    runs: int = 0
    diverged: int = 0

    @property
    def us_per_step(self) -> float:
        return median(self.seconds) / self.steps * 1e6


class KernelCase:
    """One architecture on the benchmark plant: layout, initial weights and timed calls."""

    def __init__(self, arch: Arch, controller: Controller, max_runs: int):
        self.arch = arch
        self.layout = arch.build()
        self.controller = controller
        plant = draw_plant(controller.plant_seed, N_STATE)
        self.plant = (plant.A, plant.x0, plant.omega)
        self.theta0 = initial_weights(range(max_runs), self.layout.n_weights,
                                      controller.weight_init)

    def simulate(self, method: str, lanes: int, runs: int, steps: int,
                 gamma: float | None = None) -> tuple[float, int, int]:
        """Wall seconds, Euler steps taken (all runs) and runs diverged of one call; ``gamma``
        replaces the controller's adaptation gain (0: a frozen network)."""
        gains = self.controller.kwargs()
        if gamma is not None:
            gains["gamma"] = gamma
        start = time.perf_counter()
        metrics = simulate(self.layout, *self.plant, self.theta0[:runs], n_steps=steps,
                           method=method, lanes=lanes, **gains)
        seconds = time.perf_counter() - start
        return seconds, int(metrics.steps.sum()), int(metrics.diverged.sum())

    def naive(self, naive: ModuleType, steps: int) -> tuple[float, int, int]:
        """The same for one run of the numpy reference."""
        net = naive.from_layout(self.layout)
        start = time.perf_counter()
        metrics = naive.simulate(net, *self.plant, self.theta0[0], n_steps=steps,
                                 **self.controller.kwargs())
        seconds = time.perf_counter() - start
        return seconds, int(metrics.steps), int(metrics.diverged)


@dataclass
class KernelResult:
    """All timings of one architecture."""

    arch: str
    n_weights: int
    flops: FlopCount
    per_run: Timing
    batched: dict[int, Timing]
    naive: Timing

    @property
    def best_lanes(self) -> int:
        return min(self.batched, key=lambda lanes: self.batched[lanes].us_per_step)

    @property
    def best_batched(self) -> Timing:
        return self.batched[self.best_lanes]


def _record(timing: Timing, sample: tuple[float, int, int], runs: int) -> None:
    seconds, steps, diverged = sample
    timing.seconds.append(seconds)
    timing.steps, timing.runs, timing.diverged = steps, runs, diverged


def measure_kernels(archs: Sequence[Arch], config: Config,
                    controller: Controller) -> list[KernelResult]:
    """Time every (architecture, method), interleaved repeat by repeat."""
    naive = load_naive()
    max_runs = max(config.per_run_runs, config.batched_runs)
    cases = [KernelCase(arch, controller, max_runs) for arch in archs]
    results = [KernelResult(c.arch.name, c.layout.n_weights, flop_count(c.layout), Timing(),
                            {lanes: Timing() for lanes in config.lanes}, Timing())
               for c in cases]
    log("kernels: warming up (compiles each lane count once on a cold Numba cache)")
    start = time.perf_counter()
    for case in cases:
        case.simulate("per-run", DEFAULT_LANES, 1, 2)
        for lanes in config.lanes:
            case.simulate("batched", lanes, 1, 2)
    log(f"kernels: warm-up took {time.perf_counter() - start:.1f} s")
    for rep in range(config.repeats):
        log(f"kernels: repeat {rep + 1}/{config.repeats}")
        for case, res in zip(cases, results, strict=True):
            _record(res.per_run, case.simulate("per-run", DEFAULT_LANES, config.per_run_runs,
                                               config.kernel_steps), config.per_run_runs)
            for lanes in config.lanes:
                _record(res.batched[lanes],
                        case.simulate("batched", lanes, config.batched_runs,
                                      config.kernel_steps), config.batched_runs)
            _record(res.naive, case.naive(naive, config.naive_steps), 1)
    return results
