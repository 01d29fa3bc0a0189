"""The first-batch poller of ``make bench`` (benchmarks/suite/first_batch.py), on a real mc run.

The time it gives runs from the command's start to a finished batch file in the study's
``runs/`` folder, which is there when it returns, with the CPU the command's process tree had
used by then (mc, its workers, loky's helpers); a command that fails, or ends without a
batch, is an error with mc's output, never a time; with ``--baseline`` the poller runs the
baseline checkout's ``mc``. A few seconds: tiny studies.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

TINY = """\
name = "tiny"

[plant]
seed = 0
n = 2

[simulation]
t_final = 0.01
dt = 1e-3

[controller]
sigma_e = 2.0
sigma_s = 2.0
gamma = 1.0

[monte_carlo]
seeds = 2
weight_init = 0.05

[[architecture]]
name = "none"
kind = "none"
"""


@pytest.fixture(scope="module")
def first_batch(bench_import):
    return bench_import("suite.first_batch")


def test_time_to_the_first_batch_file_of_a_real_mc_run(first_batch, tmp_path):
    from resnet_mc.pipeline import storage

    study = tmp_path / "tiny.toml"
    study.write_text(TINY)
    results = tmp_path / "results"
    timed = first_batch.time_first_batch(study, results, jobs=1)
    files = storage.batch_files(storage.ResultsDir.of(results, "tiny"))
    assert files and files[0].parent.name == "architecture=none"
    assert 0 < timed.seconds < 120


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
def test_the_cpu_of_the_tree_at_the_first_batch_counts_mc_and_its_workers(first_batch,
                                                                            tmp_path):
    study = tmp_path / "tiny.toml"
    study.write_text(TINY.replace("seeds = 2", "seeds = 64"))
    timed = first_batch.time_first_batch(study, tmp_path / "results", jobs=2)
    cpu = timed.cpu_s
    assert set(cpu) == {"mc", "workers", "helpers"}
    # mc imports numpy and pyarrow before any batch (well over a tick), and a worker ran the
    # batch, after importing Numba; loky's resource trackers are Python processes too
    assert cpu["mc"] > 0.05 and cpu["workers"] > 0.05 and cpu["helpers"] > 0
    # no more CPU than the cores could give in the time (a tick of rounding per process)
    assert sum(cpu.values()) <= timed.seconds * first_batch.usable_cores() + 0.1
    result = first_batch.FirstBatchResult("tiny.toml", 2, seconds=[timed.seconds],
                                          cpu_s=[cpu], cores=2)
    assert result.cpu_over_cores_s() == pytest.approx(sum(cpu.values()) / 2)
    text = first_batch.markdown(result)
    assert f"{sum(cpu.values()):.2f} s, of which mc {cpu['mc']:.2f} s" in text
    assert f"resource trackers {cpu['helpers']:.2f} s, i.e. {sum(cpu.values()) / 2:.2f} s of " \
        "this machine's 2 cores" in text and "less than 2.0 CPU-s" in text


def test_medians_and_floor_of_repeats(first_batch):
    result = first_batch.FirstBatchResult(
        "s.toml", 2, seconds=[1.0, 2.0, 3.0], cores=2,
        cpu_s=[{"mc": 0.5, "workers": 1.0, "helpers": 0.1},
               {"mc": 0.7, "workers": 1.2, "helpers": 0.1},
               {"mc": 0.6, "workers": 0.9, "helpers": 0.3}])
    assert result.median_cpu_s() == pytest.approx(
        {"mc": 0.6, "workers": 1.0, "helpers": 0.1, "total": 1.8})
    assert result.cpu_over_cores_s() == pytest.approx(0.9)
    assert result.median_cpu_s(baseline=True) is None and result.cpu_over_cores_s(True) is None
    assert "CPU that the command" not in first_batch.markdown(
        first_batch.FirstBatchResult("s.toml", 2, seconds=[1.0]))  # nothing measured


def test_a_failing_mc_run_is_an_error_not_a_time(first_batch, tmp_path):
    study = tmp_path / "tiny.toml"
    study.write_text(TINY)
    results = tmp_path / "results"
    results.write_text("a file, not a folder: mc run refuses it at start (exit 2)")
    with pytest.raises(RuntimeError, match="wrote no batch file"):
        first_batch.time_first_batch(study, results, jobs=1)


def test_a_baselines_mc_runs_the_baselines_code(bench_import, first_batch, tmp_path):
    # --baseline CHECKOUT: the first-batch and mc sections run that checkout's mc.
    environment = bench_import("suite.environment")
    root = Path(__file__).resolve().parents[2]
    checkout = tmp_path / "old"
    checkout.mkdir()
    (checkout / "kernels").symlink_to(root / "kernels", target_is_directory=True)
    shutil.copytree(root / "pipeline", checkout / "pipeline",
                    ignore=shutil.ignore_patterns("__pycache__"))
    cli = checkout / "pipeline" / "cli.py"
    cli.write_text(cli.read_text().replace('help="Monte Carlo', 'help="THE BASELINE. Monte Carlo'))
    package = environment.package_of(checkout, tmp_path / "package")

    def helped(package):
        command, env = environment.mc_invocation(package)
        done = subprocess.run([*command, "--help"], env={**env, "COLUMNS": "200"},
                              capture_output=True, text=True, timeout=60, check=True)
        return done.stdout

    assert "THE BASELINE" in helped(package)
    assert "THE BASELINE" not in helped(None)
    study = tmp_path / "tiny.toml"
    study.write_text(TINY)
    assert 0 < first_batch.time_first_batch(study, tmp_path / "results", jobs=1,
                                            package=package).seconds < 120
