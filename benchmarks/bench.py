"""Kernel and pipeline benchmarks of resnet-mc (``make bench``; issue 5).

Run ``make bench`` (or ``.venv/bin/python benchmarks/bench.py``; about 15 minutes on two
cores); ``--quick`` (``make bench BENCH_ARGS=--quick``) is a smoke pass of about 20 s whose
numbers mean nothing. It prints a report of markdown tables and writes it to
``benchmarks/results/latest.md`` and ``latest.json`` (``--out`` for another folder).
``--only kernels|compile|mc|table1`` and ``--arch NAME`` narrow it down while tuning a
kernel.
Everything is measured in one run, interleaved repeat by repeat, and medians are reported,
so that the ratios hold on a noisy shared machine (the load average is printed with them).

What is measured
----------------
*Kernels*, for each paper architecture (resnet, fully-connected, shallow-10, shallow-100,
none) on the paper plant (seed 0, n = 10), dt = 1e-3:

- the per-run kernel ``simulate(..., method="per-run")``;
- the batched kernel ``simulate(..., method="batched", lanes=L)`` for every L of the lane
  sweep (each L is a separately compiled kernel, warmed up before timing), and its best L;
- the plain-numpy reference of the tests, ``tests/kernels/naive.py`` (builds Φ′ explicitly),
  on a short horizon.

Each is timed as µs per simulated step of one run (wall time / Euler steps actually taken,
summed over the runs) and scaled to ms per run of the paper's T = 10 s (10,000 steps).
σ_e = 5 instead of the paper's 2, because the fully-connected net, shallow-10 and ``none``
escape within about 0.4 s at σ_e = 2 on this plant; the gains do not change the work per
step, and the per-step cost counts only steps actually taken either way.

*Compilation*: the first call of each kernel in a fresh process with an empty
``NUMBA_CACHE_DIR`` (cold: compiles) and again with that cache populated (warm: loads).

*Pipeline*: the real ``mc run STUDY --jobs N --results TMP --quiet`` in a subprocess on a
fixed study (the paper's settings, ResNet only), for each N: wall time, runs/s (from the
process wall time and from mc's own summary line, which excludes the interpreter start) and
peak memory of the process tree (:class:`TreeMemory`: sums of RSS and of PSS over mc and its
workers, sampled every 0.1 s from /proc, and the sum of each process's own peak RSS).

*Table I end to end*: ``mc run`` of ``studies/paper-table1.toml`` itself (every architecture,
all 10,000 seeds, T = 10 s) into fresh results, at dt = 1e-3 with ``--jobs 2`` and with
``--jobs 1`` (the issue's ≤ 3 minute and ≥ 1.8× targets) and at the study's own dt with
``--jobs 2``; the same time and memory figures. Each runs once (minutes each: most of a full
pass's time). ``--quick`` runs 4 seeds of each architecture for 0.02 s at dt = 1e-3 only.

Flop count per Euler step and run (:func:`flop_count`)
------------------------------------------------------
Arithmetic of the contract's equations (docs/kernel-api.md), a fused multiply-add counted as
two flops. Not counted: transcendental functions (reported separately: one tanh per hidden
neuron, plus tanh, sin and sech of each state, i.e. 3n; the reference x_d, ẋ_d is
tabulated once for all runs), and the divergence bookkeeping (‖x‖², ‖θ̂‖²).

- forward pass Φ(x; θ̂): 2·fan_in·fan_out per matrix (= 2P), plus n per block for the
  shortcut η + Φ_p (ResNet);
- reverse pass and update (gradient law): backward signal V·g, 2P; tanh′ g·(1 − h²), 3 per
  hidden neuron; shortcut g_out += g_h, n per block (ResNet); scaled inputs dt·γ·h,
  fan_in per matrix; update θ̂ += (dt·γ·h) ⊗ g, 2P (e-mod and σ-mod: one more per weight);
- plant and control: regressor x², x³, 3n; f = A·y(x), 2·n·6n; e = x − x_d, n;
  u = ẋ_d − Φ − σ_e·e − σ_s·sgn e, 5n; f̃ = f − Φ, n; ‖e‖², ‖u‖², ‖f̃‖², 6n;
  x + dt·(f + u), 3n; the cost and RMS sums, 7.

Paper ResNet (P = 2,000, 100 hidden neurons, 10 blocks): 4,100 + 8,600 + 1,397 = 14,097
flop and 130 transcendentals per step, i.e. 1.41·10⁸ flop per 10 s run (issue 5: ≈ 14,100).

Peak assumption (:func:`peak_assumption`)
-----------------------------------------
f64 peak of one core = FMA units × f64 lanes per vector × 2 flop per FMA × clock. Lanes
come from the CPU flags (avx512f: 8, avx/avx2: 4, else 2), the clock from ``cpu MHz`` in
/proc/cpuinfo (under a hypervisor that is the nominal clock; turbo is not visible), the
FMA units are assumed to be 2 (Xeon Scalable; ``--fma-units``). Sapphire Rapids at 2.6 GHz:
2 × 8 × 2 × 2.6 = 83.2 GFLOP/s. ``--ghz`` or ``--peak-gflops`` override it; a one-thread
numpy DGEMM is measured beside it as the rate tuned code reaches in practice.
"""

from __future__ import annotations

# First, before numpy and numba load: the suite's __init__.py sets BLAS to one thread.
import suite  # noqa: F401

# isort: split

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from suite.compilation import CompileBench, CompileResult, compile_targets
from suite.config import (
    DT,
    FULL,
    N_STATE,
    PAPER_ARCHITECTURES,
    PAPER_STEPS,
    PAPER_T_FINAL,
    QUICK,
    ROOT,
    Config,
    Controller,
    log,
    median,
)
from suite.environment import CALLER_ENV
from suite.kernels import KernelResult, measure_kernels
from suite.machine import Peak, load_average, machine_info, measure_dgemm, peak_assumption

from resnet_mc.pipeline.study import Study, load_study

DEFAULT_OUT = Path(__file__).resolve().parent / "results"
PAPER_STUDY = ROOT / "studies" / "paper-table1.toml"


# ------------------------------------------------------------------------------------------
# mc run
# ------------------------------------------------------------------------------------------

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
class ProcessStats:
    """One finished subprocess tree: wall time, output and peak memory (MB; None: no /proc)."""

    returncode: int
    wall_s: float
    cpu_s: float | None
    stdout: str
    stderr: str
    peak_tree_rss_mb: float | None
    peak_tree_pss_mb: float | None
    sum_process_peak_rss_mb: float | None


def _proc_children() -> dict[int, list[int]]:
    children: dict[int, list[int]] = {}
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            stat = Path(entry.path, "stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rpartition(")")[2].split()[1])
        children.setdefault(ppid, []).append(int(entry.name))
    return children


def _proc_fields_kb(path: str, keys: tuple[str, ...]) -> dict[str, int]:
    """The ``key: N kB`` lines of a /proc file ({} if the process is gone)."""
    found: dict[str, int] = {}
    try:
        for line in Path(path).read_text().splitlines():
            key, _, value = line.partition(":")
            if key in keys:
                found[key] = int(value.split()[0])
    except (OSError, ValueError, IndexError):
        return {}
    return found


class TreeMemory:
    """Peak memory of a process and its descendants, from samples of /proc.

    ``rss`` / ``pss``: the largest sum over the tree seen in one sample (PSS splits shared
    pages, e.g. the numba and pyarrow libraries, among the processes that map them).
    ``hwm``: each process's own peak RSS (VmHWM, exact); their sum bounds the tree's peak
    RSS from above, spikes shorter than the sampling interval included.
    """

    available = Path("/proc/self/smaps_rollup").exists()

    def __init__(self, root: int):
        self.root = root
        self.rss = self.pss = 0
        self.hwm: dict[int, int] = {}

    def sample(self) -> None:
        children = _proc_children()
        stack, rss, pss = [self.root], 0, 0
        while stack:
            pid = stack.pop()
            stack.extend(children.get(pid, ()))
            rollup = _proc_fields_kb(f"/proc/{pid}/smaps_rollup", ("Rss", "Pss"))
            rss, pss = rss + rollup.get("Rss", 0), pss + rollup.get("Pss", 0)
            hwm = _proc_fields_kb(f"/proc/{pid}/status", ("VmHWM",)).get("VmHWM", 0)
            self.hwm[pid] = max(self.hwm.get(pid, 0), hwm)
        self.rss, self.pss = max(self.rss, rss), max(self.pss, pss)


def _children_cpu_s() -> float | None:
    """User + system CPU seconds of every reaped descendant of this process so far."""
    try:
        import resource
    except ImportError:
        return None
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_tree(cmd: list[str], env: dict[str, str], cwd: Path,
             interval: float = 0.1) -> ProcessStats:
    """Run ``cmd`` and sample its process tree's memory until it exits.

    ``cpu_s`` is the CPU time of the tree: every process that mc reaps (its workers) is
    counted in mc's, which is counted in ours when we reap it.
    """
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        cpu_before = _children_cpu_s()
        start = time.perf_counter()
        proc = subprocess.Popen(cmd, env=env, cwd=cwd, stdout=out, stderr=err, text=True)
        memory = TreeMemory(proc.pid)
        while TreeMemory.available and proc.poll() is None:
            memory.sample()
            time.sleep(interval)
        proc.wait()
        wall = time.perf_counter() - start
        cpu_after = _children_cpu_s()
        cpu = None if cpu_before is None or cpu_after is None else cpu_after - cpu_before
        out.seek(0)
        err.seek(0)

        def mb(kb: int) -> float | None:
            return kb / 1024.0 if TreeMemory.available else None

        return ProcessStats(proc.returncode, wall, cpu, out.read(), err.read(), mb(memory.rss),
                            mb(memory.pss), mb(sum(memory.hwm.values())))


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


def mc_command() -> list[str]:
    script = Path(sys.executable).parent / "mc"
    if script.exists():
        return [str(script)]
    found = shutil.which("mc")
    if found is None:
        raise FileNotFoundError("the mc command is not installed (pip install -e .)")
    return [found]


#: The peak-memory figures of :class:`ProcessStats` that the mc results keep.
MEMORY_FIELDS = ("peak_tree_rss_mb", "peak_tree_pss_mb", "sum_process_peak_rss_mb")


def run_mc(args: list[str], expected_runs: int) -> tuple[ProcessStats, re.Match[str]]:
    """``mc run ARGS`` as a measured subprocess tree: its stats and its summary line, checked
    to report ``expected_runs`` runs."""
    cmd = mc_command() + ["run", *args]
    stats = run_tree(cmd, CALLER_ENV, ROOT)
    if stats.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({stats.returncode}):\n"
                           f"{stats.stdout}\n{stats.stderr}")
    match = SUMMARY.search(stats.stdout)
    if match is None or int(match[1]) != expected_runs:
        raise RuntimeError(f"{' '.join(cmd)}: expected a summary of {expected_runs} runs, "
                           f"got:\n{stats.stdout}")
    return stats, match


def measure_mc(config: Config) -> list[McResult]:
    """``mc run`` of the benchmark study for every ``--jobs``, interleaved, fresh results."""
    results = [McResult(jobs, config.mc_seeds, config.mc_t_final) for jobs in config.mc_jobs]
    with tempfile.TemporaryDirectory(prefix="resnet-mc-bench-mc-") as tmp:
        study = Path(tmp) / "bench.toml"
        study.write_text(MC_STUDY.format(t_final=config.mc_t_final, dt=DT,
                                         seeds=config.mc_seeds))
        for rep in range(config.mc_repeats):
            for res in results:
                log(f"mc run: --jobs {res.jobs}, repeat {rep + 1}/{config.mc_repeats}")
                out_dir = Path(tmp) / f"results-{res.jobs}-{rep}"
                stats, match = run_mc([str(study), "--jobs", str(res.jobs), "--results",
                                       str(out_dir), "--quiet"], config.mc_seeds)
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
    return results


# ------------------------------------------------------------------------------------------
# Table I end to end
# ------------------------------------------------------------------------------------------

#: Issue 5: Table I in ≤ 3 minutes with --jobs 2 at dt = 1e-3, ≥ 1.8× the throughput of
#: --jobs 1.
TABLE1_TARGET_S = 180.0
TABLE1_TARGET_SPEEDUP = 1.8


@dataclass
class Table1Result:
    """One ``mc run`` of the paper's Table I study (every architecture) at one dt."""

    dt: float
    t_final: float
    seeds: int                 # per architecture
    architectures: int
    jobs: int
    wall_s: float = float("nan")
    cpu_s: float | None = None
    runs: int = 0
    diverged: int = 0
    cli_runs_per_s: float = float("nan")
    peak_tree_rss_mb: float | None = None
    peak_tree_pss_mb: float | None = None
    sum_process_peak_rss_mb: float | None = None


def paper_study_at(dt: float, t_final: float | None) -> str:
    """The text of studies/paper-table1.toml with its ``dt`` (and ``t_final``) replaced."""
    text = PAPER_STUDY.read_text()
    for key, value in (("dt", dt), ("t_final", t_final)):
        if value is None:
            continue
        text, count = re.subn(rf"^{key}\s*=[^#\n]*", f"{key} = {value!r}  ", text,
                              flags=re.MULTILINE)
        if count != 1:
            raise RuntimeError(f"{PAPER_STUDY}: expected one line '{key} = …', found {count}")
    return text


def table1_seeds(study: Study, limit: int | None) -> range:
    """The study's seeds, or its first ``limit`` of them."""
    seeds = study.monte_carlo.seed_range()
    return seeds if limit is None else seeds[:limit]


def measure_table1(config: Config, study_dt: float | None) -> list[Table1Result]:
    """``mc run`` of studies/paper-table1.toml into fresh results: at dt = DT with ``--jobs 2``
    and ``--jobs 1`` (the issue's targets) and, in a full pass, at the study's own dt with
    ``--jobs 2``."""
    passes = [(DT, 2), (DT, 1)]
    if config.table1_study_dt and study_dt is not None and study_dt != DT:
        passes.append((study_dt, 2))
    results = []
    with tempfile.TemporaryDirectory(prefix="resnet-mc-bench-table1-") as tmp:
        for dt, jobs in passes:
            path = Path(tmp) / f"paper-table1-dt{dt:g}.toml"
            path.write_text(paper_study_at(dt, config.table1_t_final))
            study = load_study(path)
            if study.simulation.dt != dt:
                raise RuntimeError(f"{path}: dt is {study.simulation.dt}, not {dt}")
            seeds = table1_seeds(study, config.table1_seeds)
            res = Table1Result(dt, study.simulation.t_final, len(seeds),
                               len(study.architectures), jobs)
            log(f"Table I: mc run {PAPER_STUDY.relative_to(ROOT)} at dt = {dt:g}, "
                f"{res.architectures} architectures × {len(seeds):,} seeds, --jobs {jobs}")
            stats, match = run_mc([str(path), "--jobs", str(jobs), "--results",
                                   str(Path(tmp) / f"results-{dt:g}-{jobs}"), "--quiet",
                                   "--seeds", f"{seeds.start}:{seeds.stop}"],
                                  len(seeds) * res.architectures)
            res.runs, res.diverged = int(match[1]), int(match[2])
            res.wall_s, res.cpu_s, res.cli_runs_per_s = stats.wall_s, stats.cpu_s, float(match[4])
            for name in MEMORY_FIELDS:
                setattr(res, name, getattr(stats, name))
            log(f"Table I: {res.runs} runs in {res.wall_s:.1f} s")
            results.append(res)
    return results


# ------------------------------------------------------------------------------------------
# report
# ------------------------------------------------------------------------------------------


def fmt(value: float | None, digits: int = 2) -> str:
    if value is None or not np.isfinite(value):
        return "n/a"
    if abs(value) >= 1000:
        return f"{value:,.0f}"
    return f"{value:.{digits}f}"


def md_table(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A markdown table, padded so that it also reads as plain text."""
    widths = [max(len(h), *(len(r[c]) for r in rows)) for c, h in enumerate(headers)]

    def line(cells: Sequence[str]) -> str:
        return "| " + " | ".join(
            cell.ljust(w) if c == 0 else cell.rjust(w)
            for c, (cell, w) in enumerate(zip(cells, widths, strict=True))) + " |"

    sep = "|" + "|".join(("-" * (w + 1) + ":") if c else (":" + "-" * (w + 1))
                         for c, w in enumerate(widths)) + "|"
    return "\n".join([line(headers), sep, *(line(r) for r in rows)])


KERNEL_COLUMNS = (
    "architecture", "P", "flop/step", "per-run µs/step", "per-run ms/run", "batched L",
    "batched µs/step", "batched ms/run", "numpy µs/step", "numpy ms/run",
    "per-run/batched", "numpy/per-run", "numpy/batched", "per-run GFLOP/s",
    "per-run % peak", "batched GFLOP/s", "batched % peak",
)
COMPILE_COLUMNS = ("first call", "cold s (empty cache)", "warm s (cached)")
MC_COLUMNS = ("mc run", "seeds × T", "wall s", "CPU s", "runs/s (wall)", "runs/s (mc)",
              "vs --jobs 1", "10,000 runs", "peak RSS MB (tree)", "peak PSS MB (tree)",
              "Σ process peak RSS MB")
TABLE1_COLUMNS = ("dt", "mc run", "steps per run", "runs", "diverged", "wall s", "CPU s",
                  "runs/s (mc)", "vs --jobs 1", "peak RSS MB (tree)", "peak PSS MB (tree)",
                  "Σ process peak RSS MB")


def gflops(flops: int, us_per_step: float) -> float:
    return flops / (us_per_step * 1e3)


def percent_of_peak(gflops_: float, peak: Peak) -> str:
    return fmt(100 * gflops_ / peak.gflops, 1) if peak.gflops else "n/a"


def _max_or_na(values: Sequence[float]) -> str:
    return fmt(max(values), 0) if values else "n/a"


def kernel_rows(results: Sequence[KernelResult], peak: Peak) -> list[list[str]]:
    rows = []
    for r in results:
        per, bat, nv = r.per_run.us_per_step, r.best_batched.us_per_step, r.naive.us_per_step
        g_per, g_bat = gflops(r.flops.total, per), gflops(r.flops.total, bat)
        rows.append([
            r.arch, str(r.n_weights), f"{r.flops.total:,}",
            fmt(per, 3), fmt(per * PAPER_STEPS / 1e3, 1), str(r.best_lanes),
            fmt(bat, 3), fmt(bat * PAPER_STEPS / 1e3, 1),
            fmt(nv, 0), fmt(nv * PAPER_STEPS / 1e3, 0),
            fmt(per / bat, 1), fmt(nv / per, 0), fmt(nv / bat, 0),
            fmt(g_per, 2), percent_of_peak(g_per, peak), fmt(g_bat, 2),
            percent_of_peak(g_bat, peak),
        ])
    return rows


def lane_rows(results: Sequence[KernelResult], lanes: Sequence[int]) -> list[list[str]]:
    return [[r.arch, *(fmt(r.batched[lanes_].us_per_step, 3) for lanes_ in lanes),
             str(r.best_lanes)] for r in results]


def compile_rows(results: Sequence[CompileResult]) -> list[list[str]]:
    return [[r.label, fmt(median(r.cold_s), 2), fmt(median(r.warm_s), 3)] for r in results]


def mc_rows(results: Sequence[McResult]) -> list[list[str]]:
    base = next((r for r in results if r.jobs == 1), None)
    rows = []
    for r in results:
        rate_mc = median(r.cli_runs_per_s)
        speedup = rate_mc / median(base.cli_runs_per_s) if base else None
        rows.append([
            f"--jobs {r.jobs}", f"{r.seeds} × {r.t_final:g} s", fmt(median(r.wall_s), 2),
            fmt(median(r.cpu_s), 2) if r.cpu_s else "n/a",
            fmt(r.seeds / median(r.wall_s), 1), fmt(rate_mc, 1),
            f"{speedup:.2f}×" if speedup else "n/a", f"{10_000 / rate_mc:.0f} s",
            _max_or_na(r.peak_tree_rss_mb), _max_or_na(r.peak_tree_pss_mb),
            _max_or_na(r.sum_process_peak_rss_mb),
        ])
    return rows


def _mb(value: float | None) -> str:
    return "n/a" if value is None else fmt(value, 0)


def _table1_speedup(r: Table1Result, results: Sequence[Table1Result]) -> float | None:
    """Throughput (mc's runs/s) over that of --jobs 1 at the same dt, if measured."""
    base = next((b for b in results if b.dt == r.dt and b.jobs == 1), None)
    return None if base is None else r.cli_runs_per_s / base.cli_runs_per_s


def table1_rows(results: Sequence[Table1Result]) -> list[list[str]]:
    rows = []
    for r in results:
        speedup = _table1_speedup(r, results)
        rows.append([f"{r.dt:g}", f"--jobs {r.jobs}", f"{round(r.t_final / r.dt):,}",
                     f"{r.runs:,}", f"{r.diverged:,}", fmt(r.wall_s, 1),
                     "n/a" if r.cpu_s is None else fmt(r.cpu_s, 1), fmt(r.cli_runs_per_s, 1),
                     "n/a" if speedup is None else f"{speedup:.2f}×",
                     _mb(r.peak_tree_rss_mb), _mb(r.peak_tree_pss_mb),
                     _mb(r.sum_process_peak_rss_mb)])
    return rows


@dataclass
class Report:
    """Everything one ``make bench`` measured."""

    config: Config
    controller: Controller
    peak: Peak
    dgemm_gflops: float
    machine: dict[str, Any]
    kernels: list[KernelResult]
    compile: list[CompileResult]
    mc: list[McResult]
    paper_study_dt: float | None = None
    table1: list[Table1Result] = field(default_factory=list)

    def markdown(self) -> str:
        c, m = self.config, self.machine
        parts = [
            f"# resnet-mc benchmark ({c.mode})",
            "",
            f"{m['date']} · commit {m['git']} · {m['cpu']}, {m['cores']} cores · "
            f"load average {m['load_before']} before, {m['load_after']} after · "
            f"Python {m['python']}, numpy {m['numpy']}, numba {m['numba']}",
            "",
            f"- f64 peak assumed: {self.peak.description}; measured one-thread numpy DGEMM "
            f"({c.dgemm_size}²): {self.dgemm_gflops:.1f} GFLOP/s.",
        ]
        if self.kernels:
            ct = self.controller
            parts += [
                f"- Kernels: paper plant (seed {ct.plant_seed}, n = {N_STATE}), dt = {ct.dt:g},"
                f" σ_e = {ct.sigma_e:g}, σ_s = {ct.sigma_s:g}, γ = {ct.gamma:g}, weights "
                f"U(±{ct.weight_init:g}); {c.kernel_steps} steps of {c.per_run_runs} runs "
                f"(per-run) and of {c.batched_runs} runs (batched), numpy reference "
                f"{c.naive_steps} steps of one run; µs per Euler step of one run, ms per "
                f"run scaled to T = {PAPER_T_FINAL:g} s ({PAPER_STEPS:,} steps); medians of "
                f"{c.repeats}, one core.",
                "- flop/step as documented in benchmarks/bench.py (forward 2P + shortcuts, "
                "reverse + update 4P + tanh′ + inputs + shortcuts, plant and control "
                "12n² + 19n + 7; transcendentals not counted).",
            ]
            diverged = [f"{r.arch} ({r.per_run.diverged + r.best_batched.diverged})"
                        for r in self.kernels if r.per_run.diverged or r.best_batched.diverged]
            if diverged:
                parts.append(f"- Runs that escaped (counted by steps taken): "
                             f"{', '.join(diverged)}.")
            parts += ["", "## Kernels", "", md_table(KERNEL_COLUMNS,
                                                     kernel_rows(self.kernels, self.peak))]
            parts += ["", "## Batched kernel: µs per step by lane count L", "",
                      md_table(["architecture", *(f"L={lanes}" for lanes in c.lanes), "best L"],
                               lane_rows(self.kernels, c.lanes))]
        if self.compile:
            parts += ["", f"## First call in a fresh process (median of {c.compile_repeats}; "
                          "a call is 2 steps of 2 runs)", "",
                      md_table(COMPILE_COLUMNS, compile_rows(self.compile))]
        if self.mc:
            parts += ["", f"## mc run (paper settings, ResNet only, dt = {DT:g}; median of "
                          f"{c.mc_repeats})", "", md_table(MC_COLUMNS, mc_rows(self.mc)), "",
                      "- runs/s (mc) is mc's own summary line (without the interpreter start);"
                      " 10,000 runs: the time for 10,000 ResNet runs at that rate; CPU s: mc "
                      "and its workers; memory: see TreeMemory in benchmarks/bench.py."]
            if self.paper_study_dt is not None and self.paper_study_dt != DT:
                ratio = DT / self.paper_study_dt
                parts.append(f"- {PAPER_STUDY.relative_to(ROOT)} runs at its default dt = "
                             f"{self.paper_study_dt:g}: {ratio:g}× the steps of dt = {DT:g}, "
                             f"so about {ratio:g}× these times.")
        if self.table1:
            first = self.table1[0]
            parts += ["", f"## Table I end to end (mc run {PAPER_STUDY.relative_to(ROOT)}, "
                          f"{first.architectures} architectures × {first.seeds:,} seeds × "
                          f"{first.t_final:g} s, fresh results)", "",
                      md_table(TABLE1_COLUMNS, table1_rows(self.table1)), ""]
            scope = "" if c.table1_seeds is None else " (targets are for the full study)"
            for r in self.table1:
                if r.jobs != 2:
                    continue
                verdict = "within" if r.wall_s <= TABLE1_TARGET_S else "over"
                line = (f"- dt = {r.dt:g}, --jobs 2: {r.wall_s:.1f} s, {verdict} the "
                        f"{TABLE1_TARGET_S:.0f} s target")
                if r.dt != DT:
                    line += f" (set at dt = {DT:g})"
                speedup = _table1_speedup(r, self.table1)
                if speedup is not None:
                    verdict = "meets" if speedup >= TABLE1_TARGET_SPEEDUP else "misses"
                    line += (f"; {speedup:.2f}× the throughput of --jobs 1, {verdict} the "
                             f"≥ {TABLE1_TARGET_SPEEDUP:g}× target")
                parts.append(line + scope + ".")
        return "\n".join(parts) + "\n"

    def to_json(self) -> dict[str, Any]:
        def kernel(r: KernelResult) -> dict[str, Any]:
            return {"arch": r.arch, "n_weights": r.n_weights,
                    "flops": {**asdict(r.flops), "total": r.flops.total},
                    "per_run": {**asdict(r.per_run), "us_per_step": r.per_run.us_per_step},
                    "batched": {str(lanes): {**asdict(t), "us_per_step": t.us_per_step}
                                for lanes, t in r.batched.items()},
                    "best_lanes": r.best_lanes,
                    "naive": {**asdict(r.naive), "us_per_step": r.naive.us_per_step}}

        return {"config": asdict(self.config), "controller": asdict(self.controller),
                "peak": asdict(self.peak), "dgemm_gflops": self.dgemm_gflops,
                "machine": self.machine, "paper_steps": PAPER_STEPS,
                "kernels": [kernel(r) for r in self.kernels],
                "compile": [asdict(r) for r in self.compile],
                "mc": [asdict(r) for r in self.mc], "paper_study_dt": self.paper_study_dt,
                "table1": [asdict(r) for r in self.table1]}


def _paper_study_dt() -> float | None:
    """The default dt of studies/paper-table1.toml (None if it cannot be read)."""
    try:
        with PAPER_STUDY.open("rb") as fh:
            return float(tomllib.load(fh)["simulation"]["dt"])
    except (OSError, KeyError, TypeError, ValueError, tomllib.TOMLDecodeError):
        return None


# ------------------------------------------------------------------------------------------
# command line
# ------------------------------------------------------------------------------------------

SECTIONS = ("kernels", "compile", "mc", "table1")


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="tiny sizes, one repeat: a smoke pass")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT,
                   help="folder for latest.md and latest.json (default: benchmarks/results)")
    p.add_argument("--only", action="append", choices=SECTIONS,
                   help="run only this section (repeatable)")
    p.add_argument("--arch", action="append", choices=[a.name for a in PAPER_ARCHITECTURES],
                   help="kernel timings of this architecture only (repeatable)")
    p.add_argument("--repeats", type=int, help="repeats of every timing (default: 3; quick 1)")
    p.add_argument("--lanes", type=int, nargs="+", help="lane sweep of the batched kernel")
    p.add_argument("--sigma-e", type=float, default=Controller.sigma_e,
                   help="σ_e of the kernel timings (default 5; the paper's 2 lets some "
                        "architectures escape early)")
    p.add_argument("--fma-units", type=int, default=2, help="FMA units per core (default 2)")
    p.add_argument("--ghz", type=float, help="core clock for the peak (default: /proc/cpuinfo)")
    p.add_argument("--peak-gflops", type=float, help="f64 peak per core, overrides the rest")
    return p.parse_args(argv)


def build_config(args: argparse.Namespace) -> Config:
    config = QUICK if args.quick else FULL
    changes: dict[str, Any] = {}
    if args.repeats is not None:
        changes.update(repeats=args.repeats, compile_repeats=args.repeats,
                       mc_repeats=args.repeats)
    if args.lanes:
        lanes = tuple(sorted(set(args.lanes)))
        changes.update(lanes=lanes, batched_runs=max(config.batched_runs, *lanes))
    if changes:
        config = Config(**{**asdict(config), **changes})
    return config


def run(argv: Sequence[str] | None = None,
        emit: Callable[[str], None] = print) -> Report:
    """Run the benchmark, print the report and write ``latest.md`` / ``latest.json``."""
    args = parse_args(argv)
    config = build_config(args)
    sections = set(args.only or SECTIONS)
    archs = [a for a in PAPER_ARCHITECTURES if not args.arch or a.name in args.arch]
    controller = Controller(sigma_e=args.sigma_e)
    machine = machine_info()
    peak = peak_assumption(args.fma_units, args.ghz, args.peak_gflops)
    log(f"{config.mode} pass; peak assumed: {peak.description}")

    compile_bench = None
    if "compile" in sections:
        compile_bench = CompileBench(compile_targets(archs, config.compile_all),
                                     config.compile_repeats)
        if config.overlap_compile:
            compile_bench.start()
    dgemm = measure_dgemm(config.dgemm_size, config.repeats)
    kernels = measure_kernels(archs, config, controller) if "kernels" in sections else []
    compiled: list[CompileResult] = []
    if compile_bench is not None and not config.overlap_compile:
        compiled = compile_bench.finish()  # alone, so that the timings stay clean
    mc = measure_mc(config) if "mc" in sections else []
    if compile_bench is not None and config.overlap_compile:
        compiled = compile_bench.finish()
    study_dt = _paper_study_dt()
    table1 = measure_table1(config, study_dt) if "table1" in sections else []
    machine["load_after"] = load_average()

    report = Report(config, controller, peak, dgemm, machine, kernels, compiled, mc, study_dt,
                    table1)
    text = report.markdown()
    emit(text)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "latest.md").write_text(text)
    (args.out / "latest.json").write_text(json.dumps(report.to_json(), indent=1) + "\n")
    log(f"wrote {args.out / 'latest.md'} and {args.out / 'latest.json'}")
    return report


if __name__ == "__main__":
    run()
