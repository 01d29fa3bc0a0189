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
loky workers start when :func:`use_backend` is entered, in the background: they spawn and
load Numba (:func:`start_worker`) while ``mc run`` checks the results folder and plans; they
are ended when it is left (one lost before the runner takes the pool is replaced). The
worker processes started here get one OpenMP/BLAS/Numba thread each (:data:`THREAD_ENV`),
so ``jobs`` processes use ``jobs`` cores; workers of a running cluster are configured where
they are started (see docs/clusters.md). A loky worker exits when ``mc run`` dies
(:func:`exit_with_parent`, from its start), and a lost helper process of loky's pool (its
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
import time
import warnings
from collections.abc import Callable, Iterator
from concurrent.futures import Future
from contextlib import contextmanager
from dataclasses import dataclass
from functools import cache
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
        up on it): the batches written before are kept, a rerun does the rest.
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


def _start_pool(count: int) -> Any:
    """Make loky spawn the ``count`` workers of the pool now, without waiting for them.

    One trivial task is sent through a ``joblib.Parallel`` whose generator is returned
    unread: loky spawns every worker for it, and they start (:func:`start_worker`) while
    ``mc run`` checks the results folder and plans; the runner's own ``joblib.Parallel``
    then reuses the pool (joblib reuses a pool started with equal settings). A worker lost
    before the runner takes the pool only breaks this one: the runner's gets a new pool.
    The caller closes the generator when it is done, in this thread.
    """
    import joblib

    # Spawned with Ctrl-C ignored, which they inherit: it is mc run's, and it ends the pool
    # (a worker interrupted in its start-up would print a traceback). Only where the handler
    # can be put back: in the main thread, a handler set from Python.
    main = threading.current_thread() is threading.main_thread()
    previous = signal.getsignal(signal.SIGINT) if main else None
    if previous is not None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        # A configuration of its own: joblib's Parallel calls share the backend object of
        # theirs, and the runner's would reset this one's under it.
        with joblib.parallel_config(**_loky_config()):
            return joblib.Parallel(n_jobs=count, return_as="generator_unordered")(
                [joblib.delayed(os.getpid)()])
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


def _stop_pool() -> None:
    """End the pool's workers at once, idle or still starting: the interpreter's exit would
    otherwise wait for a worker that is still loading Numba (≈ 1 s after a refusal, or a run
    of a study whose runs are all stored)."""
    from joblib.externals.loky import get_reusable_executor

    get_reusable_executor(reuse=True).shutdown(wait=False, kill_workers=True)


def _loky_count(jobs: int | None, work_s: float | None = None) -> int:
    if jobs:
        return jobs
    import joblib

    from resnet_mc.pipeline.planning import default_jobs

    cores = joblib.cpu_count()
    return cores if work_s is None else default_jobs(work_s, cores)


def _loky_description(count: int, jobs: int | None, work_s: float | None) -> str:
    if count > 1 or jobs:
        return f"{count} local worker process{'es' if count > 1 else ''} (loky)"
    why = "" if work_s is None else \
        (f" (about {work_s:.2g} s of work on one core: too little for worker processes to pay "
         "off; --jobs N starts N)")
    return f"this process{why}"


def _loky_config() -> dict[str, Any]:
    """The ``joblib.parallel_config`` of the local workers, equal in every thread (joblib
    reuses a pool whose settings compare equal)."""
    return {"backend": "loky", "inner_max_num_threads": 1, "initializer": start_worker,
            "initargs": (os.getpid(),)}


def start_worker(parent: int) -> None:
    """What each local worker process runs when it starts (loky's initializer).

    Leaves Ctrl-C to ``mc run`` (see :func:`_start_pool`), starts the watchdog of
    :func:`exit_with_parent`, then imports what a batch needs (:mod:`.work`) and loads
    Numba's CPU target (a worker's first kernel call would otherwise do it: ≈ 0.4 s, with
    the SciPy BLAS check of Numba's linear algebra), so that a worker started by
    :func:`use_backend` is ready when the first batch comes.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # also in a worker loky starts again later
    exit_with_parent(parent)
    try:  # a head start only: a batch that fails to import raises the real error itself
        from resnet_mc.kernels import elementary
        from resnet_mc.pipeline import work  # noqa: F401

        elementary.tanh(0.0)  # any cached kernel: loads the target, then its machine code
    except Exception:  # noqa: BLE001, S110
        pass


@contextmanager
def _loky(jobs: int | None, note: Callable[[str], None] | None,
          work_s: float | None = None) -> Iterator[Workers]:
    import joblib
    from joblib.externals.loky.process_executor import TerminatedWorkerError

    from resnet_mc.pipeline import loky_tracker

    loky_tracker.install()
    count = _loky_count(jobs, work_s)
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
        with joblib.parallel_config(**_loky_config()):
            if count > 1:
                started = _start_pool(count)
            yield Workers(count, _loky_description(count, jobs, work_s),
                          (TerminatedWorkerError,))
    finally:
        warnings.showwarning = shown
        if started is not None:  # nothing runs on the pool any more (the run ended, or
            with warnings.catch_warnings():  # was refused); joblib warns of the unread task
                warnings.simplefilter("ignore")
                started.close()
            _stop_pool()


@cache
def exit_with_parent(parent: int | None = None) -> None:
    """Start (once per process) a thread that ends this process when its parent is gone.

    Each loky worker runs it when it starts, with the pid of ``mc run`` (which may be gone
    already), and :func:`.work.run_batch` in a worker of any backend, without (the parent
    it has now), so that a killed ``mc run`` leaves no worker behind, busy or idle.
    """
    parent = os.getppid() if parent is None else parent

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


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

