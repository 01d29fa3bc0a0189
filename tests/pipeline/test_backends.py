"""``mc run --backend dask|ray``: the rows of local processes, lost workers, missing extras.

Through the real CLI in a subprocess and the real Parquet, as in ``test_run.py``. The Dask
cluster is a ``distributed.LocalCluster`` of two worker processes started by the tests and
handed to ``mc run --scheduler``, as a user would hand it a running cluster.
"""

from __future__ import annotations

import logging
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from .conftest import SLOW_STUDY, rows, run_mc, start_mc

ROOT = Path(__file__).resolve().parents[2]
SMOKE = ROOT / "studies" / "smoke.toml"


@pytest.fixture(scope="module")
def smoke_reference(tmp_path_factory):
    """The smoke study's rows from local processes (``--backend loky``, the default)."""
    results = tmp_path_factory.mktemp("loky")
    done = run_mc("run", SMOKE, "--jobs", "2", "--results", results, "--quiet")
    assert done.returncode == 0, done.stderr
    return rows(results, "smoke")


@pytest.fixture(scope="module")
def dask_cluster():
    """A local Dask cluster: two worker processes of one thread, and a client to inspect it.

    ``allowed-failures = 0``: a batch whose worker dies is not retried on another worker but
    fails the run, so the kill test sees the batch lost (with the default, Dask reruns it).
    """
    distributed = pytest.importorskip("distributed", reason="the dask extra is not installed")
    import dask

    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        cluster = distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
            dashboard_address=None, scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
            silence_logs=logging.CRITICAL)
    client = distributed.Client(cluster)
    yield cluster, client
    client.close()
    cluster.close()


def test_dask_gives_the_rows_of_local_processes(dask_cluster, smoke_reference, tmp_path):
    cluster, _ = dask_cluster
    results = tmp_path / "dask"
    dask = ("--backend", "dask", "--scheduler", cluster.scheduler_address, "--results", results)
    part = run_mc("run", SMOKE, *dask, "--seeds", "0:3", "--arch", "resnet", "--quiet")
    assert part.returncode == 0, part.stderr
    rest = run_mc("run", SMOKE, *dask)  # resumes, with the progress bar
    assert rest.returncode == 0, rest.stderr
    assert f"2 worker threads of the Dask scheduler at {cluster.scheduler_address}" in rest.stderr
    assert "smoke: 29 runs" in rest.stdout and "3 of 32 were already stored" in rest.stdout
    pd.testing.assert_frame_equal(rows(results, "smoke"), smoke_reference, check_exact=True)


def test_ray_gives_the_rows_of_local_processes(smoke_reference, tmp_path):
    pytest.importorskip("ray", reason="ray is not installed (pip install 'resnet-mc[ray]')")
    done = run_mc("run", SMOKE, "--backend", "ray", "--jobs", "2", "--results", tmp_path,
                  "--quiet")
    assert done.returncode == 0, done.stderr
    pd.testing.assert_frame_equal(rows(tmp_path, "smoke"), smoke_reference, check_exact=True)


def test_a_killed_dask_worker_loses_only_its_batches(dask_cluster, tmp_path):
    cluster, client = dask_cluster
    study = tmp_path / "slow.toml"
    study.write_text(SLOW_STUDY)
    done = run_mc("run", study, "--jobs", "2", "--results", tmp_path / "loky", "--quiet")
    assert done.returncode == 0, done.stderr
    reference = rows(tmp_path / "loky", "slow")

    results = tmp_path / "dask"
    dask = ("--backend", "dask", "--scheduler", cluster.scheduler_address, "--results", results)
    process = start_mc("run", study, *dask, "--batch-size", "2", "--quiet")
    deadline = time.monotonic() + 60
    busy: list[str] = []
    while not busy:
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "no batch written within 60 s"
        if list(results.rglob("*.parquet")):
            busy = [worker for worker, keys in client.processing().items() if keys]
        time.sleep(0.005)
    os.kill(client.run(os.getpid, workers=busy[:1])[busy[0]], signal.SIGKILL)
    stdout, stderr = process.communicate(timeout=60)
    message = " ".join(stderr.split())
    assert process.returncode == 1, stderr
    assert "a worker process was lost under a batch (KilledWorker" in message
    assert "run the same command again" in message and "Traceback" not in stderr
    partial = rows(results, "slow")
    assert 0 < len(partial) < len(reference), "the run was not stopped mid-way"
    assert not partial.duplicated(["architecture", "seed"]).any()

    client.wait_for_workers(2, timeout=30)  # the nanny restarts the killed worker
    resumed = run_mc("run", study, *dask, "--quiet")
    assert resumed.returncode == 0, resumed.stderr
    assert f"{len(partial)} of {len(reference)} were already stored" in resumed.stdout
    assert not list(results.rglob(".*.tmp"))
    pd.testing.assert_frame_equal(rows(results, "slow"), reference, check_exact=True)


@pytest.mark.parametrize(("backend", "module"), [("dask", "distributed"), ("ray", "ray")])
def test_a_missing_extra_is_named(backend, module, tmp_path):
    hide = (f"import sys; sys.modules[{module!r}] = None; "
            "from resnet_mc.pipeline.cli import app; sys.exit(app())")
    done = subprocess.run(
        [sys.executable, "-c", hide, "run", str(SMOKE), "--backend", backend,
         "--results", str(tmp_path / "results")],
        capture_output=True, text=True, timeout=120, env={**os.environ, "COLUMNS": "200"})
    assert done.returncode == 2, done.stderr
    message = " ".join(done.stderr.split())
    assert f"--backend {backend} needs the '{module}' package" in message
    assert f"pip install 'resnet-mc[{backend}]'" in message and "Traceback" not in message
    assert not (tmp_path / "results").exists()


def test_an_address_needs_its_backend(tmp_path):
    done = run_mc("run", SMOKE, "--scheduler", "tcp://127.0.0.1:8786", "--results", tmp_path)
    assert done.returncode == 2
    assert "--scheduler is the address of a Dask scheduler; it needs --backend dask" in \
        " ".join(done.stderr.split())
    assert not list(tmp_path.iterdir())


def _read_only_mounts(*folders: Path) -> str:
    return "".join(f"mount --bind {f} {f} && mount -o remount,bind,ro {f} && "
                   for f in folders)


@pytest.mark.parametrize("home", ["writable", "read-only"])
def test_kernels_import_and_cache_from_a_read_only_install(tmp_path, home):
    """A read-only package: Numba caches in ~/.cache/numba, or in a private temporary folder."""
    if shutil.which("unshare") is None or subprocess.run(
            ["unshare", "--mount", "true"], capture_output=True).returncode != 0:
        pytest.skip("needs unshare --mount (root) to mount the package read-only")
    site, user, tmp = tmp_path / "site", tmp_path / "home", tmp_path / "tmp"
    shutil.copytree(ROOT / "kernels", site / "resnet_mc" / "kernels",
                    ignore=shutil.ignore_patterns("__pycache__"))
    user.mkdir()
    tmp.mkdir()
    read_only = [site] + ([user] if home == "read-only" else [])
    code = "import resnet_mc.kernels.elementary as e; print(e.tanh(0.5))"
    env = {"PATH": os.environ["PATH"], "HOME": str(user), "TMPDIR": str(tmp),
           "PYTHONPATH": str(site)}
    done = subprocess.run(
        ["unshare", "--mount", "sh", "-c", _read_only_mounts(*read_only) + 'exec "$0" -c "$1"',
         sys.executable, code], capture_output=True, text=True, timeout=120, env=env)
    assert done.returncode == 0, done.stderr
    assert float(done.stdout) == pytest.approx(0.46211715726000974)
    private = tmp / f"resnet-mc-numba-{os.getuid()}"
    expected = user / ".cache" / "numba" if home == "writable" else private
    assert list(expected.rglob("elementary.tanh-*.nbi")), list(tmp_path.rglob("*.nbi"))
    assert not list(site.rglob("*.nbi"))
