"""What a worker process runs (:mod:`resnet_mc.pipeline.work`): one batch, with nothing of the
parent's imports, and the local workers that ``use_backend`` starts at once.

A worker that imports less starts sooner, and the first batch of ``mc run`` waits for it
(issue 18). The import checks run in a fresh interpreter; the pool checks in this one, since
the pool belongs to the process that entered the backend.
"""

from __future__ import annotations

import json
import os
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path

import joblib
import pytest

from resnet_mc.pipeline import backends, runner, work
from resnet_mc.pipeline.planning import plan
from resnet_mc.pipeline.study import load_study

ROOT = Path(__file__).resolve().parents[2]
SMOKE = ROOT / "studies" / "smoke.toml"
#: What the parent needs to write and show the results, and a worker does not.
PARENT_ONLY = ("pyarrow", "pandas", "rich", "typer", "matplotlib", "scipy.stats", "joblib",
               "resnet_mc.pipeline.storage", "resnet_mc.pipeline.progress")

#: Unpickles a task (argv[1]), runs ``run_batch`` of module argv[2] on it, and prints the
#: metrics and which of argv[3] it loaded, as JSON.
PROBE = """\
import importlib, json, pickle, sys
task = pickle.load(open(sys.argv[1], "rb"))
result = importlib.import_module(sys.argv[2]).run_batch(task)
loaded = sorted(m for m in json.loads(sys.argv[3]) if m in sys.modules)
print(json.dumps({"cost": result.metrics["cost"].tolist(), "loaded": loaded}))
"""


@pytest.fixture(scope="module")
def task(tmp_path_factory):
    study = load_study(SMOKE)
    first = plan(study, seeds=range(4), architectures=["resnet"], done=set(), batch_size=4,
                 jobs=1)[0]
    path = tmp_path_factory.mktemp("task") / "task.pkl"
    path.write_bytes(pickle.dumps(first))
    return first, path


def probe(path: Path, module: str) -> dict:
    done = subprocess.run([sys.executable, "-c", PROBE, str(path), module,
                           json.dumps(PARENT_ONLY)], capture_output=True, text=True,
                          timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_a_batch_in_a_fresh_worker_loads_nothing_of_the_parents(task):
    first, path = task
    seen = probe(path, "resnet_mc.pipeline.work")
    assert seen["loaded"] == []
    assert seen["cost"] == work.run_batch(first).metrics["cost"].tolist()  # the same rows


def test_the_probe_sees_the_parents_modules(task):
    # The control: the runner (the parent's module) writes Parquet and shows progress.
    assert {"pyarrow", "rich"} <= set(probe(task[1], "resnet_mc.pipeline.runner")["loaded"])


def loky_workers(parent: int | None = None) -> set[int]:
    """The pids of the loky worker processes of ``parent`` (default: this process), from
    /proc (no psutil here)."""
    parent = os.getpid() if parent is None else parent
    found = set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            cmdline = (entry / "cmdline").read_bytes()
        except (OSError, IndexError, ValueError):
            continue
        if ppid == parent and b"LokyProcess" in cmdline:
            found.add(int(entry.name))
    return found


def wait_for(condition, timeout_s: float = 60.0):
    deadline = time.monotonic() + timeout_s
    while not (value := condition()):
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)
    return value


def worker_state() -> tuple[int, bool]:
    """A task: its worker's pid, and whether the worker had loaded Numba's CPU target (its
    linear algebra registry) before any kernel call of its own."""
    return os.getpid(), "numba.np.linalg" in sys.modules


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux's /proc")
def test_loky_workers_start_on_entry_ready_and_run_the_batches(task):
    _stop_any_pool()
    first, _ = task
    with backends.use_backend("loky", jobs=2) as workers:
        assert workers.count == 2
        started = wait_for(lambda: len(loky_workers()) == 2 and loky_workers())  # nothing sent
        states = joblib.Parallel(n_jobs=2)(joblib.delayed(worker_state)() for _ in range(6))
        results = list(runner.execute([first, first, first], jobs=2))
        after = loky_workers()
        # The control: a pool with other settings is another pool, with other processes.
        with joblib.parallel_config(backend="loky", inner_max_num_threads=1):
            other = joblib.Parallel(n_jobs=2)(joblib.delayed(worker_state)() for _ in range(2))
    assert {pid for pid, _ in states} <= started and all(ready for _, ready in states)
    assert after == started  # the runner's Parallel ran the batches on the started pool
    assert [r.metrics["cost"].tolist() for r in results] == \
        [work.run_batch(first).metrics["cost"].tolist()] * 3
    assert not {pid for pid, _ in other} & started and not any(ready for _, ready in other)
    wait_for(lambda: not loky_workers(), timeout_s=10.0)  # ended with the backend


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux's /proc")
def test_leaving_the_backend_ends_the_workers_at_once():
    # After a refusal (here an error of the block's), or a run that found everything stored,
    # the workers may still be loading Numba: the interpreter's exit would wait for them.
    _stop_any_pool()
    with pytest.raises(RuntimeError, match="refused"):
        with backends.use_backend("loky", jobs=2):
            raise RuntimeError("refused")  # e.g. the folder holds another study's runs
    time.sleep(0.5)  # were they still to be spawned, they would be by now
    wait_for(lambda: not loky_workers(), timeout_s=10.0)
    with backends.use_backend("loky", jobs=2):
        wait_for(lambda: len(loky_workers()) == 2)
    wait_for(lambda: not loky_workers(), timeout_s=10.0)


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux's /proc")
def test_a_worker_lost_while_the_pool_starts_is_replaced(task):
    # Before mc run takes the pool (it has sent no batch): the runner gets a new pool and
    # every batch runs. (One lost later ends the run: test_kill_campaign.)
    _stop_any_pool()
    first, _ = task
    with backends.use_backend("loky", jobs=2):
        started = wait_for(lambda: len(loky_workers()) == 2 and loky_workers())
        victim = min(started)
        os.kill(victim, signal.SIGKILL)
        wait_for(lambda: victim not in loky_workers())
        time.sleep(0.5)  # loky sees its pool broken
        results = list(runner.execute([first, first], jobs=2))
    assert [r.metrics["cost"].tolist() for r in results] == \
        [work.run_batch(first).metrics["cost"].tolist()] * 2


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux's /proc")
@pytest.mark.parametrize("after_s", [0.0, 0.3])
def test_ctrl_c_while_the_workers_start_is_one_line(tmp_path, after_s):
    # Ctrl-C reaches the whole process group; the workers, still importing, leave it to mc
    # run (they are spawned with it ignored), which ends them and says so in one line.
    process = subprocess.Popen([sys.executable, "-c", "from resnet_mc.pipeline.cli import app; "
                                "app(prog_name='mc')", "run", str(SMOKE), "--jobs", "2",
                                "--results", str(tmp_path)], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, start_new_session=True)
    wait_for(lambda: len(loky_workers(process.pid)) == 2)
    time.sleep(after_s)
    os.killpg(process.pid, signal.SIGINT)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    assert err.strip().splitlines()[-1].startswith("interrupted")


def _stop_any_pool() -> None:
    from joblib.externals.loky import get_reusable_executor

    get_reusable_executor(reuse=True).shutdown(wait=True, kill_workers=True)
    wait_for(lambda: not loky_workers(), timeout_s=10.0)
