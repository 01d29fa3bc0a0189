"""The local worker processes of ``mc run`` (the loky backend): how many, started at once,
and what Ctrl-C does while they start.

:mod:`.backends` enters loky through :func:`pool_config`; with more than one worker it
starts them with :func:`start_pool` when the run begins, so that they import and load
Numba (:func:`start_worker`) while ``mc run`` checks the results folder and plans, and ends
them with :func:`stop_pool`.

Ctrl-C reaches the whole process group, workers included. A worker still importing would
print a traceback, so the workers never take it: they are spawned with SIGINT blocked
(:func:`_ctrl_c_held`; a process inherits its signal mask across fork and exec) and ignore
it from their initializer on; ``mc run`` takes it and ends them. A Ctrl-C pressed while the
workers spawn is held in ``mc run`` and raised once the spawning is done, neither lost nor
raised inside loky's half-made pool. (Ignoring SIGINT in ``mc run`` for that moment, as
before, lost such a Ctrl-C: the run went on to its end.)
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any


def worker_count(jobs: int | None, work_s: float | None = None) -> int:
    """Worker processes for ``--jobs`` (None: not given) and the run's estimated work on one
    core: ``jobs``, else :func:`~.planning.default_jobs` of the work, else one per core."""
    from resnet_mc.pipeline.planning import default_jobs, runs_in_process

    if jobs:
        return jobs
    if work_s is not None and runs_in_process(work_s):
        return 1  # on any number of cores: joblib, which counts them, stays unloaded
    import joblib

    cores = joblib.cpu_count()
    return cores if work_s is None else default_jobs(work_s, cores)


def describe(count: int, jobs: int | None, work_s: float | None) -> str:
    """Where the batches run, for the user."""
    if count > 1 or jobs:
        return f"{count} local worker process{'es' if count > 1 else ''} (loky)"
    why = "" if work_s is None else \
        (f" (about {work_s:.2g} s of work on one core: too little for worker processes to pay "
         "off; --jobs N starts N)")
    return f"this process{why}"


def pool_config() -> dict[str, Any]:
    """The ``joblib.parallel_config`` of the local workers, equal in every thread (joblib
    reuses a pool whose settings compare equal)."""
    return {"backend": "loky", "inner_max_num_threads": 1, "initializer": start_worker,
            "initargs": (os.getpid(),)}


def start_pool(count: int) -> Any:
    """Make loky spawn the ``count`` workers of the pool now, without waiting for them.

    One trivial task is sent through a ``joblib.Parallel`` whose generator is returned
    unread: loky spawns every worker for it, and they start (:func:`start_worker`) while
    ``mc run`` checks the results folder and plans; the runner's own ``joblib.Parallel``
    then reuses the pool (joblib reuses a pool started with equal settings). A worker lost
    before the runner takes the pool only breaks this one: the runner's gets a new pool.
    The caller closes the generator when it is done, in this thread.
    """
    from multiprocessing import resource_tracker

    import joblib

    # loky's first spawn starts multiprocessing's resource tracker, which unblocks SIGINT
    # after its own spawn (CPython's ensure_running): started first, it is not started
    # inside the hold.
    resource_tracker.ensure_running()
    with _ctrl_c_held():
        # A configuration of its own: joblib's Parallel calls share the backend object of
        # theirs, and the runner's would reset this one's under it.
        with joblib.parallel_config(**pool_config()):
            return joblib.Parallel(n_jobs=count, return_as="generator_unordered")(
                [joblib.delayed(os.getpid)()])


def stop_pool() -> None:
    """End the pool's workers at once, idle or still starting: the interpreter's exit would
    otherwise wait for a worker that is still loading Numba (≈ 1 s after a refusal, or a run
    of a study whose runs are all stored)."""
    from joblib.externals.loky import get_reusable_executor

    get_reusable_executor(reuse=True).shutdown(wait=False, kill_workers=True)


def start_worker(parent: int) -> None:
    """What each local worker process runs when it starts (loky's initializer).

    Leaves Ctrl-C to ``mc run`` (see the module docstring; also in a worker that loky starts
    again later, outside :func:`start_pool`), starts the watchdog of
    :func:`.work.exit_with_parent`, then imports what a batch needs (:mod:`.work`) and loads
    Numba's CPU target (a worker's first kernel call would otherwise do it: ≈ 0.4 s, with
    the SciPy BLAS check of Numba's linear algebra), so that a worker started by
    :func:`start_pool` is ready when the first batch comes.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:  # a head start only: a batch that fails to import raises the real error itself
        from resnet_mc.pipeline import work

        work.exit_with_parent(parent)
        from resnet_mc.kernels import elementary

        elementary.tanh(0.0)  # any cached kernel: loads the target, then its machine code
    except Exception:  # noqa: BLE001, S110
        pass


@contextmanager
def _ctrl_c_held() -> Iterator[None]:
    """Hold Ctrl-C while the block spawns processes: SIGINT is blocked in this thread, so
    that the children start with it blocked, and a SIGINT that arrives meanwhile (in this
    thread once unblocked, or in another thread of the process at once) is recorded, then
    raised with the caller's handler after the block."""
    if not hasattr(signal, "pthread_sigmask"):  # Windows: no signal masks
        yield
        return
    main = threading.current_thread() is threading.main_thread()
    previous = signal.getsignal(signal.SIGINT) if main else None
    pressed: list[int] = []
    if previous is not None:  # only a handler set from Python can be put back
        signal.signal(signal.SIGINT, lambda signum, frame: pressed.append(signum))
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)  # a pending SIGINT is recorded now
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
            if pressed:
                signal.raise_signal(signal.SIGINT)
