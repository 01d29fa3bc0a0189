"""What a worker process runs: one batch of a study, simulated in one kernel call.

:func:`run_batch` is the unit of work that :mod:`.runner` hands to joblib. It lives apart
from the runner so that a worker imports what a batch needs (numpy, Numba, the kernels,
the study's settings) and nothing of the parent's (Parquet writing, the progress display,
the results folder's checks): a worker that starts sooner puts the first batch on disk
sooner (issue 18's start-up figure, ``make bench``'s first-batch section). What a local
worker does when it starts is :func:`.backends.start_worker`.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from resnet_mc import kernels
from resnet_mc.pipeline.backends import exit_with_parent
from resnet_mc.pipeline.randomness import initial_weights
from resnet_mc.pipeline.study.inputs import kernel_inputs

if TYPE_CHECKING:
    from resnet_mc.pipeline.planning import BatchTask
    from resnet_mc.pipeline.study import Architecture


@dataclass(frozen=True, eq=False)
class BatchResult:
    """A finished batch: the kernels' metrics (arrays of shape (B,)) and its wall time."""

    task: BatchTask
    metrics: dict[str, np.ndarray]
    wall_s: float


@lru_cache(maxsize=64)
def _layout(arch: Architecture, n: int) -> kernels.NetworkLayout:
    return kernels.network_layout(arch.kind, n, **arch.layout_args())


def run_batch(task: BatchTask, *, driver_pid: int | None = None) -> BatchResult:
    """Simulate the runs of ``task`` in one batched kernel call (runs in a worker).

    Parameters
    ----------
    task : BatchTask
    driver_pid : int, optional
        Process id of the ``mc run`` that sent the task. In any other process (a worker),
        a watchdog is started once that ends the worker when its parent dies
        (:func:`.backends.exit_with_parent`), so that a killed ``mc run`` leaves no workers
        behind.

    Returns
    -------
    BatchResult
    """
    if driver_pid is not None and driver_pid != os.getpid():
        exit_with_parent()
    arch, plant = task.architecture, task.plant
    layout = _layout(arch, plant.n)
    theta0 = initial_weights(task.seeds, layout.n_weights, task.weight_init)
    controller = arch.controller
    start = time.perf_counter()
    A, x0, omega, scenario = kernel_inputs(plant, task.scenario, task.simulation, task.seeds)
    metrics = kernels.simulate(
        layout, A, x0, omega, theta0,
        dt=task.simulation.dt, n_steps=task.simulation.n_steps,
        sigma_e=controller.sigma_e, sigma_s=controller.sigma_s, gamma=controller.gamma,
        adaptation=controller.adaptation, sigma_theta=controller.sigma_theta,
        gradient_layout=controller.gradient_layout,
        q=task.cost.q, r=task.cost.r, method="batched", scenario=scenario,
    )
    wall_s = time.perf_counter() - start
    return BatchResult(task, {k: np.asarray(v) for k, v in metrics._asdict().items()}, wall_s)
