"""Kernel and pipeline benchmarks of resnet-mc and the targets of issues 16 and 18 (``make bench``).

Run ``make bench`` (or ``.venv/bin/python benchmarks/bench.py``; about 17 minutes on two
cores); ``--quick`` (``make bench BENCH_ARGS=--quick``) is a smoke pass of about a minute
whose numbers mean nothing. It prints a report of markdown tables and writes it to
``benchmarks/results/latest.md`` and ``latest.json`` (``--out`` for another folder).
``--only kernels|compile|mc|first-batch|scenarios|table1|reads|first-result|jobs|lanes`` and
``--arch NAME`` narrow it down while tuning a kernel; the last three are issue 29's
(``suite.first_result``, ``suite.jobs``, ``suite.lanes``: a first result cold and warm, the
default ``--jobs`` against 1 and 2, the lane sweep of the batched ResNet beside the host's
vector width and DGEMM rate), each figure beside its target in its own table.

To compare with an earlier commit, give a checkout of it::

    git worktree add ../old <commit>
    make bench BENCH_ARGS="--baseline ../old"      # or --only scenarios --baseline ../old

The scenarios section then times the paper's kernels of both trees in interleaved processes
and prints after / before, and the first-batch and mc sections run the baseline's ``mc`` in
the same rounds as this one's; without ``--baseline`` the scenarios table says how to get
it, and the targets that need it read "n/a: needs --baseline".
Everything is measured in one run, interleaved repeat by repeat, and medians are reported,
so that the ratios hold on a noisy shared machine (the load average is printed with them).
This file is the documentation and the command line; the sections live in
``benchmarks/suite/``, one module each, whose ``__init__.py`` sets the BLAS thread counts
before numpy loads.

Targets
-------
The report opens with a table of every figure issues 16 and 18 set a target for, its
measured value, the target and the verdict (met, not met, stated, or n/a and what it needs:
a section that did not run, or ``--baseline``); :mod:`suite.targets` holds the bounds:

- the batched kernel's ms per 10 s run (best L) of resnet, fully-connected and shallow-100
  ≤ 7.0, the ResNet's % of the f64 peak ≥ 25 %; shallow-10 and ``none`` no slower than the
  baseline (after / before ≤ 1.00) and every paper kernel within 5 % of it (issue 16);
- the ceiling of the scheme: θ̂ streamed twice per step (the forward pass, the reverse and
  update pass), 2 × L × P × 8 B (1.02 MB for the ResNet at L = 32), against the rate one
  core streams a buffer of θ̂'s size, L × P × 8 B (512 KB: in L2, not in L1), with a
  read-modify-write sweep (:func:`suite.machine.measure_l2_bandwidth`, read + write bytes per
  second): the ms per run floor and the kernel's multiple of it. It is a lower bound: the
  update pass also writes θ̂ back;
- where a batched ResNet run's time goes, stated (:mod:`suite.anatomy`): ``none``'s kernel
  (the plant and control law), the network at γ = 0 less it (the forward pass, its tanh
  share from one ``elementary.tanh``'s ns), γ = 1 less γ = 0 (the reverse pass and update);
- each batched specialisation's first call ≤ 5 s after ``mc warm`` (what ``make venv``
  compiles once per install), its cold compile and the install's cost beside it (the
  compile section); a user plant's kernel's first call in a process after the first (its
  kernel cached) ≤ 5 s, with the first process's compile beside it, and the Lorenz /
  random-basis cost at n = 3 ≤ 1.5× (the scenarios section);
- ``mc run studies/smoke.toml --jobs 2``: its first batch file on disk ≤ 1.0 s after the
  command starts, with the CPU its process tree had used by then over the cores beside it
  (the first-batch section); ``--jobs 2`` / ``--jobs 1`` on 1,024 ResNet
  runs, the whole command's wall time, ≥ 1.8× and the peak PSS of the ``--jobs 2`` tree
  ≤ 500 MB at 1,024 and 4,096 runs, within 10 % of each other (independent of the seeds;
  the mc section).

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
``NUMBA_CACHE_DIR`` (cold: compiles) and again with that cache populated (warm: loads);
``mc warm --jobs 2`` on an empty cache (the install's cost) and the first calls on the cache
it filled.

*Pipeline*: the real ``mc run STUDY --jobs N --results TMP --quiet`` in a subprocess on a
fixed study (the paper's settings, ResNet only, 1,024 seeds), for each N: wall time, runs/s
(from the process wall time and from mc's own summary line, which excludes the interpreter
start) and peak memory of the process tree (:class:`suite.memory.TreeMemory`: sums of RSS
and of PSS over mc and its workers, sampled every 0.1 s from /proc, and the sum of each
process's own peak RSS); then once more with ``--jobs 2`` at 4,096 seeds, for the peak
memory against the number of seeds.

*First batch*: ``mc run studies/smoke.toml --jobs 2 --results TMP``, the time from the
command's start to its first batch file under ``runs/`` (polled every 10 ms), after an
untimed run that warms the Numba cache; median of 5.

*Scenarios* (:mod:`suite.scenarios`): with ``--baseline``, the paper's kernels (batched at
the default L and per-run) of this checkout and of the baseline's, one process per tree and
repeat, interleaved, 2,000 steps, medians of 5; and a user's plant (Lorenz, n = 3) against
the random basis with the same networks, with the user kernel's first (compiling) and warm
calls.

*Table I end to end*: ``mc run`` of ``studies/paper-table1.toml`` itself (every architecture,
all 10,000 seeds, T = 10 s) into fresh results, at dt = 1e-3 with ``--jobs 2`` and with
``--jobs 1`` (the issue's ≤ 3 minute and ≥ 1.8× targets) and at the study's own dt with
``--jobs 2``; the same time and memory figures. Each runs once (minutes each: most of a full
pass's time). ``--quick`` runs 4 seeds of each architecture for 0.02 s at dt = 1e-3 only.

Flop count per Euler step and run (:func:`suite.kernels.flop_count`)
--------------------------------------------------------------------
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

Peak assumption (:func:`suite.machine.peak_assumption`)
-------------------------------------------------------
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
from dataclasses import asdict
from pathlib import Path
from typing import Any

from suite.anatomy import measure_anatomy
from suite.compilation import CompileBench, CompileResult, compile_targets
from suite.config import FULL, PAPER_ARCHITECTURES, QUICK, Config, Controller, log
from suite.first_batch import measure_first_batch
from suite.first_result import markdown as first_result_markdown
from suite.first_result import measure_first_result
from suite.jobs import markdown as jobs_markdown
from suite.jobs import measure_jobs
from suite.kernels import measure_kernels
from suite.lanes import markdown as lanes_markdown
from suite.lanes import measure_lanes
from suite.machine import (
    load_average,
    machine_info,
    measure_dgemm,
    measure_l2_bandwidth,
    peak_assumption,
)
from suite.mc import measure_mc, measure_mc_memory
from suite.reads import markdown as reads_markdown
from suite.reads import measure_reads
from suite.report import Report
from suite.scenarios import measure_scenarios
from suite.table1 import measure_table1, paper_study_dt
from suite.targets import theta_bytes, theta_lanes

DEFAULT_OUT = Path(__file__).resolve().parent / "results"
SECTIONS = ("kernels", "compile", "mc", "first-batch", "scenarios", "table1", "reads",
            "first-result", "jobs", "lanes")
#: The sections that time a ``--baseline`` checkout beside this one.
BASELINE_SECTIONS = ("scenarios", "first-batch", "mc", "first-result", "jobs", "lanes")


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """The command line (``--help`` prints it)."""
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
    p.add_argument("--baseline", type=Path, metavar="CHECKOUT",
                   help="a checkout of an earlier commit (git worktree add ../old COMMIT): "
                        "the scenarios, first-batch and mc sections time it beside this one")
    args = p.parse_args(argv)
    if args.baseline is not None:
        args.baseline = args.baseline.resolve()
        if args.only and not set(args.only) & set(BASELINE_SECTIONS):
            p.error("--baseline is used by the " + ", ".join(BASELINE_SECTIONS) + " sections: "
                    "add one of them to --only")
        missing = [part for part in ("kernels", "pipeline")
                   if not (args.baseline / part).is_dir()]
        if missing:
            p.error(f"--baseline {args.baseline}: not a checkout of resnet-mc "
                    f"(no {' or '.join(missing)} folder)")
    return args


def build_config(args: argparse.Namespace) -> Config:
    """The full or quick sizes, with the repeats and lane sweep the command line asks."""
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
                                     config.compile_repeats, config.cold_caches)
        if config.overlap_compile:
            compile_bench.start()
    dgemm = measure_dgemm(config.dgemm_size, config.repeats)
    kernels = measure_kernels(archs, config, controller) if "kernels" in sections else []
    anatomy = measure_anatomy(archs, config, controller) if "kernels" in sections else None
    compiled: list[CompileResult] = []
    if compile_bench is not None and not config.overlap_compile:
        compiled = compile_bench.finish()  # alone, so that the timings stay clean
    l2 = measure_l2_bandwidth(theta_bytes(theta_lanes(kernels)), config.l2_passes,
                              config.repeats)
    mc = measure_mc(config, args.baseline) if "mc" in sections else []
    mc_memory = [measure_mc_memory(config)] if "mc" in sections else []
    first_batch = (measure_first_batch(config, args.baseline) if "first-batch" in sections
                   else None)
    scenarios = (measure_scenarios(config, args.baseline) if "scenarios" in sections
                 else None)
    if compile_bench is not None and config.overlap_compile:
        compiled = compile_bench.finish()
    study_dt = paper_study_dt()
    table1 = measure_table1(config, study_dt) if "table1" in sections else []
    reads = measure_reads(config) if "reads" in sections else None
    # Issue 29's sections, each a table of its own with its targets.
    extra: list[tuple[str, Any, Callable[[Any], str]]] = []
    if "lanes" in sections:
        extra.append(("lanes", measure_lanes(config, dgemm, args.baseline), lanes_markdown))
    if "first-result" in sections:
        extra.append(("first_result", measure_first_result(config, args.baseline),
                      first_result_markdown))
    if "jobs" in sections:
        extra.append(("jobs", measure_jobs(config, args.baseline), jobs_markdown))
    machine["load_after"] = load_average()

    report = Report(config, controller, peak, dgemm, machine, kernels, compiled, mc, study_dt,
                    table1, l2=l2, mc_memory=mc_memory, first_batch=first_batch,
                    scenarios=scenarios, anatomy=anatomy)
    text = report.markdown()
    as_json = report.to_json()
    if reads is not None:
        text = text.rstrip("\n") + "\n\n" + reads_markdown(reads)
        as_json["reads"] = asdict(reads)
    for key, found, render in extra:
        text = text.rstrip("\n") + "\n\n" + render(found)
        as_json[key] = asdict(found)
    emit(text)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "latest.md").write_text(text)
    (args.out / "latest.json").write_text(json.dumps(as_json, indent=1) + "\n")
    log(f"wrote {args.out / 'latest.md'} and {args.out / 'latest.json'}")
    return report


if __name__ == "__main__":
    run()
