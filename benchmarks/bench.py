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
from suite.kernels import KernelResult, measure_kernels
from suite.machine import Peak, load_average, machine_info, measure_dgemm, peak_assumption
from suite.mc import McResult, measure_mc
from suite.table1 import (
    PAPER_STUDY,
    TABLE1_TARGET_S,
    TABLE1_TARGET_SPEEDUP,
    Table1Result,
    measure_table1,
    paper_study_dt,
)

DEFAULT_OUT = Path(__file__).resolve().parent / "results"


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
    study_dt = paper_study_dt()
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
