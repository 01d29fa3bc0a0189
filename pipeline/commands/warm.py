"""``mc warm [STUDY ...]``: compile every kernel the studies need, or find it in Numba's cache.

A cold kernel compiles in seconds (≈ 8 s for the paper's n = w = 10 batched kernel, ≈ 18 s
for shallow-100's); Numba then keeps its machine code in its cache, and every later process
loads it (a tenth of a second). ``mc warm`` pays that once, at install time (``make venv``
runs it, for the paper's studies and the README's first look): for each distinct compiled
kernel (:class:`~resnet_mc.kernels.precompile.KernelKey`) that the studies' ``mc run``
calls, it runs a batch of one run for two steps through
:func:`resnet_mc.pipeline.work.run_batch` itself, and for each per-run kernel that
``mc report``'s re-simulation and ``mc trace`` call, a two-step
:func:`resnet_mc.pipeline.trace.resimulate`: the same calls on the study's own inputs, so the
signatures it caches are the ones those commands load. It prints one line per kernel (compiled
or loaded, and how long it took) and a total. ``--jobs N`` warms distinct kernels in N
processes (Numba compiles one at a time per process); their cache entries are then checked
from this process, since Numba's cache index does not guard against two processes saving at
once. Code Numba does not cache (around a user's plant function) is compiled in every
process; its line says so.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import joblib
import typer

from resnet_mc import kernels
from resnet_mc.kernels.precompile import (
    KernelKey,
    per_run_kernel_key,
    simulate_kernel_key,
    watch_compiles,
)
from resnet_mc.pipeline import trace as tracing
from resnet_mc.pipeline import work
from resnet_mc.pipeline.commands.common import EXIT_INTERRUPTED, fail, load, say
from resnet_mc.pipeline.planning import BatchTask, plan
from resnet_mc.pipeline.study import Simulation, Study
from resnet_mc.pipeline.study.inputs import kernel_inputs
from resnet_mc.pipeline.study.user_code import UserCodeError

#: The paper's studies, whose runs (paper plant, n = 10) need three kernels: the batched one
#: of w = 10 (ResNet, fully-connected, shallow-10, identity, none), that of w = 100
#: (shallow-100) and the per-run one.
DEFAULT_STUDIES: tuple[Path, ...] = tuple(Path("studies") / f"{name}.toml" for name in (
    "paper-table1", "sensitivity", "paper-emod", "robustness", "ablation", "init-scale",
    "authors-code"))

#: The README's first look (n = 4): two batched kernels of its own (w = 4 and w = 8; its
#: per-run kernel is the paper's), else compiled by its first ``mc run`` (87 s on a fresh
#: clone, 2 cores, when make venv warmed only the paper's studies).
FIRST_LOOK = Path("studies") / "smoke.toml"


def studies_to_warm(study_files: Sequence[Path] | None) -> list[Path]:
    """The study files ``mc warm`` warms: those named, else (``make venv``'s call) the paper's
    studies and the first look. The scenario studies (lorenz, van-der-pol: twelve kernels of
    their own, minutes of compiling) are warmed when named."""
    return list(study_files) if study_files else [*DEFAULT_STUDIES, FIRST_LOOK]


#: Euler steps of a warming call: enough to run every part of the kernel once.
STEPS = 2


@dataclass(frozen=True)
class Job:
    """The call that warms one kernel (plain values, for a worker process): a batch of one
    run through ``run_batch``, or its re-simulation (``per_run``) in ``study``, both of
    :data:`STEPS` steps."""

    task: BatchTask
    study: Study
    per_run: bool


@dataclass(frozen=True)
class Kernel:
    """A kernel the studies need, who uses it, and the call that warms it."""

    key: KernelKey
    users: dict[str, list[str]]
    job: Job

    def describe(self) -> str:
        """The kernel and its first study's architectures, e.g. ``… (paper-table1: resnet)``."""
        (study, archs), *others = self.users.items()
        more = f"; +{len(others)} more stud{'y' if len(others) == 1 else 'ies'}" if others else ""
        return f"{self.key.describe()} ({study}: {', '.join(archs)}{more})"


@dataclass(frozen=True)
class Warmed:
    """What warming one kernel did: its wall time, whether it compiled code into Numba's
    cache (else that code was loaded from it) and whether it compiled code that no cache
    keeps (around a user's plant function: compiled in every process)."""

    seconds: float
    compiled: bool
    per_process: bool

    def outcome(self) -> str:
        if self.compiled:
            extra = " (part of it, a user's plant function, is compiled in every process)"
            return f"compiled in {self.seconds:.1f} s{extra if self.per_process else ''}"
        if self.per_process:
            return (f"compiled in {self.seconds:.1f} s for this process only (a user's plant "
                    "function: not cacheable)")
        return f"in the cache, loaded in {self.seconds:.1f} s"


def warm(study_files: Sequence[Path] | None, *, jobs: int | None) -> None:
    """The body of ``mc warm``; the options are those of :func:`resnet_mc.pipeline.cli.warm`."""
    start = time.perf_counter()
    if not study_files and not DEFAULT_STUDIES[0].is_file():
        fail(f"no STUDY given, and the paper's studies are not here ({DEFAULT_STUDIES[0]}): "
             "run mc warm in the project folder, or name the study files")
    studies = [load(path) for path in studies_to_warm(study_files)]
    try:
        needed = kernels_of(studies)
    except UserCodeError as exc:
        fail(str(exc))
    workers = min(jobs or os.cpu_count() or 1, len(needed))
    try:
        results = _warm_all(needed, workers)
    except KeyboardInterrupt:  # what was compiled before is in the cache
        say("interrupted; the kernels compiled so far are in the cache", error=True)
        raise typer.Exit(EXIT_INTERRUPTED) from None
    compiled = sum(r.compiled for r in results)
    say(f"mc warm: {len(needed)} kernel{'' if len(needed) == 1 else 's'} of {len(studies)} "
        f"stud{'y' if len(studies) == 1 else 'ies'} in {time.perf_counter() - start:.1f} s "
        f"({compiled} compiled, {len(needed) - compiled} in the cache; --jobs {workers})")


def kernels_of(studies: Sequence[Study]) -> list[Kernel]:
    """Every distinct kernel the studies' ``mc run``, ``mc report`` and ``mc trace`` call.

    One batch task of the first seed per (grid point, architecture, plant seed), as
    :func:`~resnet_mc.pipeline.planning.plan` cuts them, shortened to :data:`STEPS` steps;
    the batched kernels widest first (they compile the longest), then the per-run ones.
    """
    found: dict[KernelKey, Kernel] = {}
    for study in studies:
        names = [a.name for a in study.architectures]
        first = study.monte_carlo.seed_range()[:1]
        for task in plan(study, seeds=first, architectures=names, done=set(), batch_size=1,
                         jobs=1):
            simulation = Simulation(t_final=STEPS * task.simulation.dt, dt=task.simulation.dt)
            task = replace(task, simulation=simulation)
            arch = task.architecture
            layout = kernels.network_layout(arch.kind, task.plant.n, **arch.layout_args())
            scenario = kernel_inputs(task.plant, task.scenario, simulation, task.seeds).scenario
            point = replace(study.grid_points()[task.point].study, simulation=simulation)
            batched = simulate_kernel_key(layout, scenario, robust=arch.controller.robust,
                                          adaptation=arch.controller.adaptation)
            for key, per_run in ((batched, False), (per_run_kernel_key(layout), True)):
                kernel = found.setdefault(key, Kernel(key, {}, Job(task, point, per_run)))
                users = kernel.users.setdefault(study.name, [])
                if arch.name not in users:
                    users.append(arch.name)
    return sorted(found.values(), key=lambda k: (k.job.per_run, -(k.key.width or 0)))


def warm_one(job: Job) -> Warmed:
    """Make the call of ``job`` (in a worker process, or this one), watching Numba compile."""
    start = time.perf_counter()
    with watch_compiles() as compiles:
        if job.per_run:
            tracing.resimulate(job.study, job.task.architecture.name, job.task.seeds[0],
                               job.task.plant_seed)
        else:
            work.run_batch(job.task)
    return Warmed(time.perf_counter() - start, bool(compiles.cached),
                  bool(compiles.per_process))


def _warm_indexed(index: int, job: Job) -> tuple[int, Warmed]:
    return index, warm_one(job)


def _warm_all(needed: Sequence[Kernel], workers: int) -> list[Warmed]:
    """Warm each kernel, in ``workers`` processes (or this one), saying each as it ends."""
    if workers <= 1:
        results = []
        for kernel in needed:
            results.append(warm_one(kernel.job))
            say(f"{kernel.describe()}: {results[-1].outcome()}")
        return results
    parallel = joblib.Parallel(n_jobs=workers, return_as="generator_unordered", batch_size=1)
    done: dict[int, Warmed] = {}
    for index, result in parallel(joblib.delayed(_warm_indexed)(i, kernel.job)
                                  for i, kernel in enumerate(needed)):
        done[index] = result
        say(f"{needed[index].describe()}: {result.outcome()}")
    for index, kernel in enumerate(needed):
        if done[index].compiled:  # check that its entry survived the other processes' saves
            again = warm_one(kernel.job)
            if again.compiled:
                say(f"{kernel.describe()}: not in the cache after all (another process's "
                    f"save replaced its entry, or its source changed); {again.outcome()} here")
    return [done[index] for index in range(len(needed))]
