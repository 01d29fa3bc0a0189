"""Planning a study's runs: which are missing, cut into batches, and which complete it.

A :class:`BatchTask` is one unit of work for a worker (plain values only, so any joblib
backend can ship it); :func:`plan` cuts the missing runs of a selection (seeds,
architectures) into tasks, ordered so that a partial run covers every grid point and
architecture alike; :func:`completed_by` says which architectures a plan leaves complete
(``mc run`` then compacts their folders). :mod:`.runner` runs the tasks.
:func:`estimated_work_s` and :func:`default_jobs` decide how many workers ``mc run`` starts
when ``--jobs`` is not given: none for a study too small for them to pay off.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from resnet_mc.kernels.layout import network_layout
from resnet_mc.kernels.vocabulary import DEFAULT_LANES
from resnet_mc.pipeline.randomness import Plant
from resnet_mc.pipeline.study import (
    Architecture,
    Cost,
    ScenarioSpec,
    Simulation,
    Study,
)

if TYPE_CHECKING:  # storage imports pyarrow, which a worker unpickling a BatchTask never needs
    from resnet_mc.pipeline.storage import RunKey

#: Largest batch the automatic batch size picks: four times the batched kernel's lanes, so
#: its work queue keeps the lanes busy while runs finish or escape at different times (about
#: 2.5 s for 128 paper-ResNet runs of 10 s at dt = 1e-3): big enough to amortise a task's
#: overhead, small enough that progress moves often and an interrupted run loses little.
MAX_AUTO_BATCH = 4 * DEFAULT_LANES

#: One core's work (seconds, :func:`estimated_work_s`) below which ``mc run`` without
#: ``--jobs`` runs its batches in its own process: worker processes cost about a CPU-second
#: each to start (spawn, imports, Numba's target and the cached kernels), spent on cores the
#: parent and the other worker want, so below this they lose more than they gain. On a
#: quiet 2-core host ``make bench``'s jobs table has the break-even near 0.7 s (``--jobs 1``
#: and ``--jobs 2`` within 2 % at 0.69 and 0.74 s estimated; at 3.0 s two workers take 0.8×
#: the time of one process), docs/speed.md.
SERIAL_WORK_S = 1.0
#: Seconds per flop of an Euler step of one run, batched: from the batched ResNet's 1.45 µs
#: per step on an AVX2 core (docs/speed.md).
STEP_S_PER_FLOP = 1.0e-10
#: The work of a step besides its flops (the lanes' bookkeeping), and a user's plant
#: function's call, in flops at that rate (0.1 µs each).
STEP_FIXED_FLOPS = 1000
USER_PLANT_FLOPS = 1000


@dataclass(frozen=True, eq=False)
class BatchTask:
    """One batch of runs that share every setting but the Monte Carlo seed.

    The settings are those of grid point ``point`` (an index into ``study.grid_points()``;
    0 for a study without a sweep), its reference and disturbance in ``scenario``.
    """

    architecture: Architecture
    plant_seed: int | None
    plant: Plant
    seeds: tuple[int, ...]
    simulation: Simulation
    cost: Cost
    weight_init: float
    point: int = 0
    scenario: ScenarioSpec = field(default_factory=ScenarioSpec)


def auto_batch_size(n_missing_per_cell: int, jobs: int) -> int:
    """Seeds per batch: at most :data:`MAX_AUTO_BATCH`, fewer so that every worker has work."""
    return max(1, min(MAX_AUTO_BATCH, math.ceil(n_missing_per_cell / jobs)))


def plan(study: Study, *, seeds: range, architectures: Sequence[str], done: set[RunKey],
         batch_size: int | None, jobs: int) -> list[BatchTask]:
    """The batches that run every missing (grid point, architecture, plant seed, seed) of the
    selection; ``done`` holds the stored runs' :func:`storage.key_columns` values.

    Batches are ordered seed-chunk first (chunk 0 of every grid point and architecture, then
    chunk 1, …), so that a partial run covers all grid points and architectures alike.
    """
    missing = missing_runs(study, seeds=seeds, architectures=architectures, done=done)
    cells = list(missing)
    largest = max((len(m) for m in missing.values()), default=0)
    size = batch_size or auto_batch_size(largest, jobs)
    plants: dict[tuple[Any, int | None], Plant] = {}  # a grid point may sweep a plant setting
    tasks = []
    for start in range(0, largest, size):
        for cell in cells:
            point, arch, plant_seed = cell
            chunk = tuple(missing[cell][start:start + size])
            if chunk:
                spec = point.study.plant
                if (spec, plant_seed) not in plants:
                    plants[spec, plant_seed] = spec.plant(plant_seed)
                tasks.append(BatchTask(
                    architecture=arch, plant_seed=plant_seed,
                    plant=plants[spec, plant_seed], seeds=chunk,
                    simulation=point.study.simulation, cost=point.study.cost,
                    weight_init=point.study.monte_carlo.weight_init, point=point.index,
                    scenario=point.study.scenario,
                ))
    return tasks


def missing_runs(study: Study, *, seeds: range, architectures: Sequence[str],
                 done: set[RunKey]) -> dict[tuple[Any, Architecture, int | None], list[int]]:
    """The seeds not in ``done`` of each (grid point, architecture, plant seed) selected."""
    cells = [(point, point.study.architecture(name), plant_seed)
             for point in study.grid_points()
             for plant_seed in study.plant.plant_seeds() for name in architectures]
    return {cell: [s for s in seeds
                   if (*dict(cell[0].values).values(), cell[1].name, cell[2], s) not in done]
            for cell in cells}


def completed_by(study: Study, tasks: Sequence[BatchTask], done: set[RunKey]) -> list[str]:
    """The architectures whose every run is stored once ``tasks`` are (``done``: stored)."""
    names = [a.name for a in study.architectures]
    missing = missing_runs(study, seeds=study.monte_carlo.seed_range(), architectures=names,
                           done=done)
    left = dict.fromkeys(names, 0)
    for (_, arch, _), seeds in missing.items():
        left[arch.name] += len(seeds)
    for task in tasks:
        left[task.architecture.name] -= len(task.seeds)
    return [name for name in names if left[name] == 0]


def run_flops(settings: Study, architecture: str) -> int:
    """The expected cost of one run of ``architecture`` in ``settings`` (one grid point's
    study), in flops: Euler steps × (6 per weight for the forward and reverse pass and the
    update, 12 n² for the plant's A·y(x), 30 n for the rest, :data:`STEP_FIXED_FLOPS`, and
    :data:`USER_PLANT_FLOPS` for a user's plant). An integer, so that a split by it
    (:mod:`~resnet_mc.pipeline.parts`) is the same on every host."""
    n = settings.plant.n
    arch = settings.architecture(architecture)
    weights = int(network_layout(arch.kind, n, **arch.layout_args()).n_weights)
    fixed = STEP_FIXED_FLOPS + (USER_PLANT_FLOPS if settings.plant.kind == "python" else 0)
    return settings.simulation.n_steps * (6 * weights + 12 * n * n + 30 * n + fixed)


def estimated_work_s(study: Study, *, seeds: range, architectures: Sequence[str]) -> float:
    """Seconds one core would take to run the selection, from each run's :func:`run_flops`
    (:data:`STEP_S_PER_FLOP`); an upper bound where runs diverge early or are stored
    already."""
    draws = study.plant.n_draws * len(seeds)
    flops = sum(run_flops(point.study, name)
                for point in study.grid_points() for name in architectures)
    return draws * flops * STEP_S_PER_FLOP


def runs_in_process(work_s: float) -> bool:
    """Whether ``mc run`` without ``--jobs`` runs the batches in its own process (no worker
    starts): below :data:`SERIAL_WORK_S` of estimated work."""
    return work_s < SERIAL_WORK_S


def default_jobs(work_s: float, cores: int) -> int:
    """Workers for ``mc run`` without ``--jobs``: 1 where :func:`runs_in_process`, else one
    per core."""
    return 1 if runs_in_process(work_s) else max(1, cores)
