"""The mc run section: the real ``mc run`` on a fixed ResNet study, for each ``--jobs``.

:func:`run_mc` runs ``mc run`` as a measured subprocess tree and checks its summary line (the
Table I section uses it too); :func:`measure_mc` runs the benchmark study :data:`MC_STUDY`
(the paper's settings, ResNet only) into fresh results, every ``--jobs`` in each repeat (with
``--baseline CHECKOUT``, the baseline's ``mc`` too, interleaved, its results marked
``tree = "baseline"``), and :func:`measure_mc_memory` runs it once more with ``--jobs 2`` at
more seeds, so that the peak memory can be compared across seed counts.
"""

from __future__ import annotations

import re
import shutil
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from .config import DT, ROOT, Config, log
from .environment import mc_invocation, package_of
from .machine import git_revision
from .memory import MEMORY_FIELDS, ProcessStats, run_tree

MC_STUDY = """\
# resnet-mc benchmark study: the paper's Table I settings, ResNet only.
name = "bench"
description = "make bench: mc run throughput"

[plant]
seed = 0
n = 10

[simulation]
t_final = {t_final!r}
dt = {dt!r}

[controller]
sigma_e = 2.0
sigma_s = 2.0
gamma = 1.0

[cost]
q = 1.0
r = 0.01

[monte_carlo]
seeds = {seeds}
weight_init = 0.05

[[architecture]]
name = "resnet"
kind = "resnet"
blocks = 10
hidden_layers = 1
width = 10
"""

SUMMARY = re.compile(r"(\d+) runs \((\d+) diverged\) in ([\d.]+) s, ([\d.]+) runs/s")


@dataclass
class McResult:
    """Repeated ``mc run`` of the benchmark study with one ``--jobs``."""

    jobs: int
    seeds: int
    t_final: float
    wall_s: list[float] = field(default_factory=list)
    cpu_s: list[float] = field(default_factory=list)
    cli_runs_per_s: list[float] = field(default_factory=list)
    peak_tree_rss_mb: list[float] = field(default_factory=list)
    peak_tree_pss_mb: list[float] = field(default_factory=list)
    sum_process_peak_rss_mb: list[float] = field(default_factory=list)
    diverged: int = 0
    #: Whose ``mc``: "this" checkout's, or the "baseline" of ``--baseline`` (its commit in
    #: ``commit``).
    tree: str = "this"
    commit: str | None = None


def mc_command() -> list[str]:
    """The ``mc`` script beside this interpreter, else the first on PATH."""
    script = Path(sys.executable).parent / "mc"
    if script.exists():
        return [str(script)]
    found = shutil.which("mc")
    if found is None:
        raise FileNotFoundError("the mc command is not installed (pip install -e .)")
    return [found]


def run_mc(args: list[str], expected_runs: int,
           package: Path | None = None) -> tuple[ProcessStats, re.Match[str]]:
    """``mc run ARGS`` as a measured subprocess tree: its stats and its summary line, checked
    to report ``expected_runs`` runs (``package``: the baseline's ``mc``, see
    :func:`.environment.mc_invocation`)."""
    command, env = mc_invocation(package)
    cmd = [*command, "run", *args]
    stats = run_tree(cmd, env, ROOT)
    if stats.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({stats.returncode}):\n"
                           f"{stats.stdout}\n{stats.stderr}")
    match = SUMMARY.search(stats.stdout)
    if match is None or int(match[1]) != expected_runs:
        raise RuntimeError(f"{' '.join(cmd)}: expected a summary of {expected_runs} runs, "
                           f"got:\n{stats.stdout}")
    return stats, match


def _run_into(res: McResult, study: Path, out_dir: Path, package: Path | None = None) -> None:
    """One ``mc run`` of ``study`` with ``res.jobs`` into fresh results, recorded in ``res``."""
    stats, match = run_mc([str(study), "--jobs", str(res.jobs), "--results", str(out_dir),
                           "--quiet"], res.seeds, package)
    res.wall_s.append(stats.wall_s)
    if stats.cpu_s is not None:
        res.cpu_s.append(stats.cpu_s)
    res.cli_runs_per_s.append(float(match[4]))
    res.diverged = int(match[2])
    for name in MEMORY_FIELDS:
        value = getattr(stats, name)
        if value is not None:
            getattr(res, name).append(value)
    shutil.rmtree(out_dir, ignore_errors=True)


def _write_study(folder: Path, seeds: int, t_final: float) -> Path:
    study = folder / f"bench-{seeds}.toml"
    study.write_text(MC_STUDY.format(t_final=t_final, dt=DT, seeds=seeds))
    return study


def measure_mc(config: Config, baseline: Path | None = None) -> list[McResult]:
    """``mc run`` of the benchmark study for every ``--jobs``, interleaved, fresh results;
    with ``baseline`` (a checkout), its ``mc`` too, in the same rounds (the trees' order
    alternating from round to round), after an untimed run of each tree that fills its
    Numba cache."""
    trees: list[tuple[str, Path | None]] = [("this", None)]
    results = [McResult(jobs, config.mc_seeds, config.mc_t_final) for jobs in config.mc_jobs]
    with tempfile.TemporaryDirectory(prefix="resnet-mc-bench-mc-") as tmp:
        study = _write_study(Path(tmp), config.mc_seeds, config.mc_t_final)
        if baseline is not None:
            trees.append(("baseline", package_of(baseline, Path(tmp) / "baseline")))
            commit = git_revision(baseline)
            results += [McResult(jobs, config.mc_seeds, config.mc_t_final, tree="baseline",
                                 commit=commit) for jobs in config.mc_jobs]
        (Path(tmp) / "warm-up").mkdir()
        warm_up = _write_study(Path(tmp) / "warm-up", 4, 0.02)
        for tree, package in trees:
            log(f"mc run: {tree}'s warm-up")
            _run_into(McResult(1, 4, 0.02), warm_up, Path(tmp) / f"warm-up-{tree}", package)
        packages = dict(trees)
        for rep in range(config.mc_repeats):
            for res in (results if rep % 2 == 0 else results[::-1]):
                log(f"mc run: {res.tree}, --jobs {res.jobs}, repeat {rep + 1}/"
                    f"{config.mc_repeats}")
                _run_into(res, study, Path(tmp) / f"results-{res.tree}-{res.jobs}-{rep}",
                          packages[res.tree])
    return results


def measure_mc_memory(config: Config, jobs: int = 2) -> McResult:
    """One ``mc run --jobs JOBS`` of the benchmark study at ``config.memory_seeds`` seeds."""
    res = McResult(jobs, config.memory_seeds, config.mc_t_final)
    with tempfile.TemporaryDirectory(prefix="resnet-mc-bench-mc-") as tmp:
        log(f"mc run: --jobs {jobs}, {config.memory_seeds:,} seeds (peak memory)")
        _run_into(res, _write_study(Path(tmp), config.memory_seeds, config.mc_t_final),
                  Path(tmp) / "results")
    return res
