"""Where the batches run: joblib's loky processes, a Dask cluster or a Ray cluster.

``mc run --backend NAME`` enters :func:`use_backend` around the whole run. The runner
itself only ever calls ``joblib.Parallel`` without naming a backend, so the one code path
of :func:`resnet_mc.pipeline.runner.execute` serves every backend: joblib takes the backend
from the surrounding ``joblib.parallel_config`` entered here. Workers only simulate and
return a batch's metrics; the driver (``mc run``) alone writes Parquet, so workers need no
access to the results folder.

- ``loky`` (default): local worker processes, reused from batch to batch. Without
  ``--jobs``, one per core, or none where the study's estimated work is too small for them
  to pay off (:func:`~.planning.default_jobs`): the batches then run in ``mc run`` itself,
  which starts computing at once.
- ``dask``: joblib's Dask backend on a ``distributed.Client``, connected to a running
  scheduler (``--scheduler tcp://host:8786``) or to a ``distributed.LocalCluster`` of worker
  *processes*, one thread each, started for the run. A subclass lets a batch that the
  scheduler gave up on (``KilledWorker``) end the run instead of hanging it.
- ``ray``: Ray's joblib backend (``ray.util.joblib``), on a running cluster
  (``--ray-address``) or on a local Ray instance started for the run; a subclass allows the
  runner's ``return_as="generator_unordered"``.

With one worker (``jobs = 1``, or a cluster of one thread) joblib runs the batches in the
driver, whatever the backend.

Every worker process is a long-lived Python process that loads the compiled kernels (from
Numba's cache) the first time it runs a batch and reuses them for every later batch. The
loky workers start when :func:`use_backend` is entered, in the background
(:mod:`.local_pool`, which also says what Ctrl-C does to them): they spawn and load Numba
while ``mc run`` checks the results folder and plans; they are ended when it is left (one
lost before the runner takes the pool is replaced). The
worker processes started here get one OpenMP/BLAS/Numba thread each (:data:`THREAD_ENV`),
so ``jobs`` processes use ``jobs`` cores; workers of a running cluster are configured where
they are started (see docs/clusters.md). A loky worker exits when ``mc run`` dies
(:func:`.work.exit_with_parent`, from its start), and a lost helper process of loky's pool (its
resource tracker) is reported as one note (:mod:`~resnet_mc.pipeline.loky_tracker`).

joblib is imported when a backend is entered, so that the command line names the backends
without loading it.
"""

from __future__ import annotations

import importlib
import logging
import os
import signal
import threading
import warnings
from collections.abc import Callable, Iterator
from concurrent.futures import Future
from contextlib import contextmanager
from dataclasses import dataclass
from types import ModuleType
from typing import Any

#: ``--backend`` choices.
BACKENDS: tuple[str, ...] = ("loky", "dask", "ray")

#: The module each optional backend needs, and the extra of resnet-mc that installs it.
_REQUIRES: dict[str, tuple[str, str]] = {"dask": ("distributed", "dask"), "ray": ("ray", "ray")}

#: Environment of the worker processes started here: one thread per library (joblib's list
#: of thread-count variables, Numba's included), so that parallelism comes from processes only.
THREAD_ENV: dict[str, str] = {
    var: "1" for var in (
        "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS",
        "VECLIB_MAXIMUM_THREADS", "NUMBA_NUM_THREADS", "NUMEXPR_NUM_THREADS",
    )
}

#: Seconds to wait for a running Dask cluster to have a worker.
WAIT_FOR_WORKERS_S = 30.0


class BackendError(RuntimeError):
    """A backend that cannot be used as asked; ``str()`` is the user's message."""


@dataclass(frozen=True)
class Workers:
    """The workers of one ``mc run``, as :func:`use_backend` set them up.

    Attributes
    ----------
    count : int
        Worker processes (joblib's ``n_jobs``, and what the automatic batch size divides by).
    description : str
        For the user: which backend, where, how many workers.
    lost : tuple of exception types
        What joblib raises when a worker process dies under a batch (and the backend gave
        up on it): the batches written before are kept, a rerun does the rest. None where
        the batches run in ``mc run``'s own process.
    """

    count: int
    description: str
    lost: tuple[type[BaseException], ...]


def require(backend: str) -> ModuleType:
    """Import the package ``backend`` needs, or say which extra of resnet-mc installs it."""
    module, extra = _REQUIRES[backend]
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise BackendError(
            f"--backend {backend} needs the {module!r} package, which is not installed: "
            f"pip install 'resnet-mc[{extra}]'") from exc


@contextmanager
def use_backend(backend: str, *, jobs: int | None = None, scheduler: str | None = None,
                ray_address: str | None = None,
                note: Callable[[str], None] | None = None,
                work_s: float | None = None) -> Iterator[Workers]:
    """Make ``backend`` the joblib backend of the block; start a local cluster if needed.

    Parameters
    ----------
    backend : {"loky", "dask", "ray"}
    jobs : int, optional
        Worker processes of a local cluster (default: all cores). With ``scheduler`` the
        Dask cluster's worker threads decide; with ``ray_address``, at most ``jobs`` Ray
        workers are used (default: the cluster's CPUs).
    scheduler : str, optional
        Address of a running Dask scheduler (``backend="dask"`` only).
    ray_address : str, optional
        Address of a running Ray cluster (``backend="ray"`` only).
    note : callable, optional
        Told, in a sentence for the user, of a helper process of the pool that was lost and
        replaced while the run went on (``backend="loky"``).
    work_s : float, optional
        The run's estimated work on one core (:func:`~.planning.estimated_work_s`): without
        ``jobs``, the loky backend then starts :func:`~.planning.default_jobs` workers (none
        below :data:`~.planning.SERIAL_WORK_S`) instead of one per core.

    Yields
    ------
    Workers

    Raises
    ------
    BackendError
        The backend's package is missing, an address was given to another backend, or the
        cluster cannot be reached. A local cluster started here is shut down on exit.
    """
    if backend not in BACKENDS:
        raise BackendError(f"--backend {backend!r}: expected one of {', '.join(BACKENDS)}")
    if scheduler is not None and backend != "dask":
        raise BackendError(f"--scheduler is the address of a Dask scheduler; it needs "
                           f"--backend dask, not --backend {backend}")
    if ray_address is not None and backend != "ray":
        raise BackendError(f"--ray-address is the address of a Ray cluster; it needs "
                           f"--backend ray, not --backend {backend}")
    if backend == "loky":
        with _loky(jobs, note, work_s) as workers:
            yield workers
    elif backend == "dask":
        with _dask(jobs, scheduler) as workers:
            yield workers
    else:
        with _ray(jobs, ray_address) as workers:
            yield workers


#: How loky's pool says its resource tracker died and was started again.
_TRACKER_RELAUNCHED = "resource_tracker: process died unexpectedly"


@contextmanager
def _loky(jobs: int | None, note: Callable[[str], None] | None,
          work_s: float | None = None) -> Iterator[Workers]:
    from resnet_mc.pipeline import local_pool

    count = local_pool.worker_count(jobs, work_s)
    if count == 1:  # the batches run in this process (runner.execute): no pool, no joblib
        yield Workers(1, local_pool.describe(1, jobs, work_s), ())
        return
    import joblib
    from joblib.externals.loky.process_executor import TerminatedWorkerError

    from resnet_mc.pipeline import loky_tracker

    loky_tracker.install()
    shown = warnings.showwarning

    def show(message: Warning | str, category: type[Warning], filename: str, lineno: int,
             file: Any = None, line: str | None = None) -> None:
        if not str(message).startswith(_TRACKER_RELAUNCHED):
            shown(message, category, filename, lineno, file, line)
        elif note is not None:
            note("a helper process of the worker pool (loky's resource tracker) was lost and "
                 "replaced; no batch was affected")

    warnings.showwarning = show
    started = None
    try:
        with joblib.parallel_config(**local_pool.pool_config()):
            if count > 1:
                started = local_pool.start_pool(count)
            yield Workers(count, local_pool.describe(count, jobs, work_s),
                          (TerminatedWorkerError,))
    finally:
        warnings.showwarning = shown
        if started is not None:  # nothing runs on the pool any more (the run ended, or
            with warnings.catch_warnings():  # was refused); joblib warns of the unread task
                warnings.simplefilter("ignore")
                started.close()
            local_pool.stop_pool()


@contextmanager
def _dask(jobs: int | None, scheduler: str | None) -> Iterator[Workers]:
    import joblib

    distributed = require("dask")
    from joblib._dask import DaskDistributedBackend

    class LostWorkerAwareDaskBackend(DaskDistributedBackend):
        """joblib's Dask backend (``backend="dask"``), raising when the cluster gives up.

        joblib hands a batch's outcome to ``Parallel`` through the callback of
        :meth:`submit`, which its Dask backend calls only for a finished task: a task that the
        scheduler failed (``KilledWorker``, its workers died under it) would leave
        ``Parallel`` waiting for ever. Here that error reaches the callback too.
        """

        def submit(self, func: Any, callback: Callable[[Any], None] | None = None) -> Future:
            future = super().submit(func, callback)

            def on_error(done: Future) -> None:
                if callback is not None and not done.cancelled() and done.exception():
                    callback(done.exception())

            future.add_done_callback(on_error)
            return future

    cluster = None
    try:
        if scheduler is None:
            # Worker processes (not threads), one thread each, on the loopback interface; no
            # dashboard, and the scheduler's HTTP endpoints on a free port.
            cluster = distributed.LocalCluster(
                n_workers=jobs or joblib.cpu_count(), threads_per_worker=1, processes=True,
                host="127.0.0.1", dashboard_address=None, env=THREAD_ENV,
                scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                silence_logs=logging.ERROR)
            client = distributed.Client(cluster, set_as_default=False)
            where = "a local Dask cluster"
        else:
            client = distributed.Client(scheduler, set_as_default=False)
            where = f"the Dask scheduler at {scheduler}"
    except (OSError, ValueError) as exc:  # unreachable or malformed address, no free port
        if cluster is not None:
            cluster.close()
        what = "cannot start a local Dask cluster" if scheduler is None else \
            f"--scheduler {scheduler}: cannot connect"
        raise BackendError(f"{what}: {exc}") from exc
    try:
        try:
            client.wait_for_workers(1, timeout=WAIT_FOR_WORKERS_S)
        except TimeoutError as exc:
            raise BackendError(f"{where} has no worker after {WAIT_FOR_WORKERS_S:.0f} s") \
                from exc
        count = sum(client.ncores().values())
        with joblib.parallel_config(backend=LostWorkerAwareDaskBackend(client=client)):
            yield Workers(count, f"{count} worker threads of {where}",
                          (distributed.KilledWorker,))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


@contextmanager
def _ray(jobs: int | None, address: str | None) -> Iterator[Workers]:
    import joblib

    ray = require("ray")
    from ray.exceptions import RayActorError, WorkerCrashedError
    from ray.util.joblib.ray_backend import RayBackend

    class GeneratorRayBackend(RayBackend):
        """Ray's joblib backend (``ray.util.joblib``), handing each batch over when done.

        joblib refuses ``return_as="generator_unordered"`` for every backend built on a
        ``multiprocessing.Pool``, Ray's included, because the pipes of multiprocessing can
        deadlock when a generator is dropped unfinished. Ray's pool is a set of actors whose
        results come through Ray's object store, and ``terminate()`` kills the actors.
        """

        supports_return_generator = True

    options = {"include_dashboard": False, "log_to_driver": False,
               "logging_level": logging.WARNING, "runtime_env": {"env_vars": THREAD_ENV}}
    address = address or os.environ.get("RAY_ADDRESS") or None  # as ray.init reads it
    sigterm = signal.getsignal(signal.SIGTERM)
    try:
        if address is None:
            ray.init(num_cpus=jobs or joblib.cpu_count(), **options)
            where = "a local Ray instance"
        else:
            ray.init(address=address, **options)
            where = f"the Ray cluster at {address}"
    except (ConnectionError, ValueError) as exc:
        raise BackendError(f"--ray-address {address}: cannot connect: {exc}") from exc
    finally:  # ray.init sets a SIGTERM handler that exits at once; keep the caller's
        if sigterm is not None and threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGTERM, sigterm)
    # Ray's pool logs a warning for joblib's (unused) multiprocessing context argument.
    logging.getLogger("ray.util.multiprocessing.pool").setLevel(logging.ERROR)
    try:
        count = jobs or int(ray.cluster_resources().get("CPU", 1))
        with joblib.parallel_config(backend=GeneratorRayBackend()):
            yield Workers(count, f"{count} workers of {where}",
                          (RayActorError, WorkerCrashedError))
    finally:
        ray.shutdown()

