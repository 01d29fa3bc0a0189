"""The report of a pass: everything measured, as markdown (printed, ``latest.md``) and JSON.

:class:`Report` holds the results of every section that ran, with the configuration, the
machine, the peak and the L2 rate behind them; :meth:`Report.markdown` lays out the header,
the notes, the Targets table (:mod:`suite.targets`) and each section's tables
(:mod:`suite.tables`, and the scenarios and first-batch sections' own), and
:meth:`Report.to_json` the same data for ``latest.json``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from . import anatomy as anatomy_section
from . import first_batch as first_batch_section
from . import scenarios as scenarios_section
from . import targets as targets_section
from .anatomy import Anatomy
from .compilation import CompileResult
from .config import DT, N_STATE, PAPER_STEPS, PAPER_T_FINAL, ROOT, Config, Controller, median
from .first_batch import FirstBatchResult
from .kernels import KernelResult
from .machine import Bandwidth, Peak
from .mc import McResult
from .scenarios import ScenariosResult
from .table1 import PAPER_STUDY, TABLE1_TARGET_S, TABLE1_TARGET_SPEEDUP, Table1Result
from .tables import (
    COMPILE_COLUMNS,
    KERNEL_COLUMNS,
    MC_COLUMNS,
    MEMORY_COLUMNS,
    TABLE1_COLUMNS,
    compile_rows,
    kernel_rows,
    lane_rows,
    mc_rows,
    md_table,
    memory_rows,
    table1_rows,
    table1_speedup,
)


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
    l2: Bandwidth | None = None
    mc_memory: list[McResult] = field(default_factory=list)
    first_batch: FirstBatchResult | None = None
    scenarios: ScenariosResult | None = None
    anatomy: Anatomy | None = None

    def targets(self) -> list[targets_section.Target]:
        """The Targets table's rows, from the sections that ran."""
        return targets_section.target_rows(targets_section.Figures.collect(
            kernels=self.kernels, peak=self.peak, compiled=self.compile,
            scenarios=self.scenarios, first_batch=self.first_batch, mc=self.mc,
            mc_memory=self.mc_memory, l2=self.l2,
            lanes=targets_section.theta_lanes(self.kernels), anatomy=self.anatomy))

    def markdown(self) -> str:
        c, m = self.config, self.machine
        notes = [
            f"# resnet-mc benchmark ({c.mode})",
            "",
            f"{m['date']} · commit {m['git']} · {m['cpu']}, {m['cores']} cores · "
            f"load average {m['load_before']} before, {m['load_after']} after · "
            f"Python {m['python']}, numpy {m['numpy']}, numba {m['numba']}",
            "",
            f"- f64 peak assumed: {self.peak.description}; measured one-thread numpy DGEMM "
            f"({c.dgemm_size}²): {self.dgemm_gflops:.1f} GFLOP/s"
            + ("." if self.l2 is None else
               f"; one core streams a {self.l2.buffer_bytes // 1000:,} KB buffer (read + "
               f"write, L2) at {self.l2.gbytes_per_s:.1f} GB/s."),
        ]
        parts: list[str] = []  # the sections' tables, after the notes and the Targets
        if self.kernels:
            ct = self.controller
            notes += [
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
                notes.append(f"- Runs that escaped (counted by steps taken): "
                             f"{', '.join(diverged)}.")
            parts += ["", "## Kernels", "", md_table(KERNEL_COLUMNS,
                                                     kernel_rows(self.kernels, self.peak))]
            parts += ["", "## Batched kernel: µs per step by lane count L", "",
                      md_table(["architecture", *(f"L={lanes}" for lanes in c.lanes), "best L"],
                               lane_rows(self.kernels, c.lanes))]
        if self.anatomy is not None:
            parts += ["", anatomy_section.markdown(
                self.anatomy, targets_section.MS_PER_RUN_TARGET).rstrip("\n")]
        if self.compile:
            parts += ["", f"## First call in a fresh process (median of {c.compile_repeats}; "
                          "a call is 2 steps of 2 runs)", "",
                      md_table(COMPILE_COLUMNS, compile_rows(self.compile))]
            parts += _install_notes(self.compile)
        if self.mc:
            parts += ["", f"## mc run (paper settings, ResNet only, dt = {DT:g}; median of "
                          f"{c.mc_repeats})", "", md_table(MC_COLUMNS, mc_rows(self.mc)), "",
                      "- runs/s (mc) is mc's own summary line (without the interpreter start, "
                      "the imports and the workers' start, which begins before its clock); "
                      "vs --jobs 1 (wall): the whole command's, issue 18's figure; "
                      "10,000 runs: the time for 10,000 ResNet runs at that rate; CPU s: mc "
                      "and its workers; memory: see TreeMemory in benchmarks/bench.py."]
            if self.paper_study_dt is not None and self.paper_study_dt != DT:
                ratio = DT / self.paper_study_dt
                parts.append(f"- {PAPER_STUDY.relative_to(ROOT)} runs at its default dt = "
                             f"{self.paper_study_dt:g}: {ratio:g}× the steps of dt = {DT:g}, "
                             f"so about {ratio:g}× these times.")
        if self.mc_memory:
            parts += ["", "## Peak memory against the number of seeds (mc run --jobs 2, "
                          "the study above)", "",
                      md_table(MEMORY_COLUMNS, memory_rows([*self.mc, *self.mc_memory]))]
        if self.first_batch is not None:
            parts += ["", first_batch_section.markdown(self.first_batch).rstrip("\n")]
        if self.scenarios is not None:
            parts += ["", scenarios_section.markdown(self.scenarios).rstrip("\n")]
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
                speedup = table1_speedup(r, self.table1)
                if speedup is not None:
                    verdict = "meets" if speedup >= TABLE1_TARGET_SPEEDUP else "misses"
                    line += (f"; {speedup:.2f}× the throughput of --jobs 1, {verdict} the "
                             f"≥ {TABLE1_TARGET_SPEEDUP:g}× target")
                parts.append(line + scope + ".")
        targets = ["", targets_section.markdown(self.targets()).rstrip("\n")]
        return "\n".join([*notes, *targets, *parts]) + "\n"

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
                "l2": None if self.l2 is None else asdict(self.l2),
                "mc_memory": [asdict(r) for r in self.mc_memory],
                "first_batch": None if self.first_batch is None else asdict(self.first_batch),
                "anatomy": None if self.anatomy is None else asdict(self.anatomy),
                "scenarios": None if self.scenarios is None else asdict(self.scenarios),
                "targets": [asdict(r) for r in self.targets()],
                "table1": [asdict(r) for r in self.table1]}


def _install_notes(compiled: list[CompileResult]) -> list[str]:
    """What the ``mc warm`` row of the compile table means, and the first calls after it."""
    install = next((r for r in compiled if r.label.startswith("mc warm")), None)
    if install is None:
        return []
    after = "; ".join(f"{r.label} {median(r.installed_s):.3f} s" for r in compiled
                      if r.installed_s)
    return ["", f"- {install.label}: cold s is its wall time on an empty cache, what an install "
            "pays once; warm s, again on the cache it filled (every kernel loads). First call "
            f"in a fresh process on that cache (what mc run pays after make venv): {after}."]
