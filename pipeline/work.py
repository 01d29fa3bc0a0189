"""What a worker process runs: one batch of a study, simulated in one kernel call.

:func:`run_batch` is the unit of work that :mod:`.runner` hands to joblib. It lives apart
from the runner so that a worker imports what a batch needs (numpy, Numba, the kernels,
the study's settings) and nothing of the parent's (Parquet writing, the progress display,
the results folder's checks): a worker that starts sooner puts the first batch on disk
sooner (issue 18's start-up figure, ``make bench``'s first-batch section). What a local
worker does when it starts is :func:`.local_pool.start_worker`.

A user's function that raises in a batch (a Python plant's ``drift``, a Python reference's
``xd``) ends the batch with :class:`PlantFailed`, one line for the user (what it raised,
at which t and x, in which run), which ``mc run`` prints as it is: the plant is wrong, not
the machine.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass
from functools import cache, lru_cache
from typing import TYPE_CHECKING

import numpy as np

from resnet_mc import kernels
from resnet_mc.pipeline.randomness import initial_weights
from resnet_mc.pipeline.study.inputs import kernel_inputs
from resnet_mc.pipeline.study.user_code import UserCodeError

if TYPE_CHECKING:
    from resnet_mc.pipeline.planning import BatchTask
    from resnet_mc.pipeline.study import Architecture


class PlantFailed(ValueError):
    """A user's function raised in a batch; ``str()`` is the user's one line."""


@dataclass(frozen=True, eq=False)
class BatchResult:
    """A finished batch: the kernels' metrics (arrays of shape (B,)) and its wall time."""

    task: BatchTask
    metrics: dict[str, np.ndarray]
    wall_s: float


@cache
def exit_with_parent(parent: int | None = None) -> None:
    """Start (once per process) a thread that ends this process when its parent is gone.

    Each loky worker runs it when it starts, with the pid of ``mc run`` (which may be gone
    already), and :func:`run_batch` in a worker of any backend, without (the parent it has
    now), so that a killed ``mc run`` leaves no worker behind, busy or idle.
    """
    parent = os.getppid() if parent is None else parent

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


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
        (:func:`exit_with_parent`), so that a killed ``mc run`` leaves no workers
        behind.

    Returns
    -------
    BatchResult

    Raises
    ------
    PlantFailed
        The plant's ``drift`` raised in a run (the first one of the batch that did), or the
        reference's ``xd``.
    """
    if driver_pid is not None and driver_pid != os.getpid():
        exit_with_parent()
    arch, plant = task.architecture, task.plant
    layout = _layout(arch, plant.n)
    theta0 = initial_weights(task.seeds, layout.n_weights, task.weight_init)
    controller = arch.controller
    start = time.perf_counter()
    try:
        A, x0, omega, scenario = kernel_inputs(plant, task.scenario, task.simulation,
                                               task.seeds)
        metrics = kernels.simulate(
            layout, A, x0, omega, theta0,
            dt=task.simulation.dt, n_steps=task.simulation.n_steps,
            sigma_e=controller.sigma_e, sigma_s=controller.sigma_s, gamma=controller.gamma,
            adaptation=controller.adaptation, sigma_theta=controller.sigma_theta,
            gradient_layout=controller.gradient_layout,
            q=task.cost.q, r=task.cost.r, method="batched", scenario=scenario,
            robust=controller.robust, robust_width=controller.robust_width,
            theta_bar=controller.theta_bar,
        )
    except UserCodeError as exc:  # the reference's xd raised, or returned a bad value
        raise PlantFailed(f"{exc}; {_which_batch(task)}") from None
    except kernels.PlantRaised as exc:
        raise PlantFailed(plant_raised_line(task, exc)) from None
    wall_s = time.perf_counter() - start
    return BatchResult(task, {k: np.asarray(v) for k, v in metrics._asdict().items()}, wall_s)


def plant_raised_line(task: BatchTask, exc: kernels.PlantRaised) -> str:
    """``plant drift(x, params) of plants/p.py raised ValueError('…') at t = 3.141 s,
    x = […], run seed 7 (architecture resnet)``: the first run of ``task`` whose plant
    raised, for the user."""
    from resnet_mc.kernels.user_plant import format_state

    drift = task.plant.drift
    where = "" if drift is None else f"{drift.function}(x, params) of {drift.path} "
    plant_seed = "" if task.plant_seed is None else f", plant seed {task.plant_seed}"
    return (f"plant {where}raised {exc.what} at t = {exc.t:.6g} s, "
            f"x = {format_state(exc.x)}, run seed {task.seeds[exc.row]} (architecture "
            f"{task.architecture.name}{plant_seed})")


def _which_batch(task: BatchTask) -> str:
    seeds = f"{task.seeds[0]}" if len(task.seeds) == 1 else \
        f"{task.seeds[0]}…{task.seeds[-1]}"
    return f"in the batch of run seeds {seeds} (architecture {task.architecture.name})"
