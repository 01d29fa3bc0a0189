"""The Targets table: every figure issues 16 and 18 set a target for, measured, with a verdict.

:class:`Figures` gathers the figures from the sections that ran (:meth:`Figures.collect`);
:func:`target_rows` checks each against its target (the constants below, as the issues set
them) and gives one :class:`Target` per figure, with the verdict *met*, *not met*, *stated*
(a figure the issues ask to state, with no bound) or *n/a* and what it needs (a section that
did not run, or ``--baseline``): a figure that was not measured is never invented.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from resnet_mc.kernels import DEFAULT_LANES

from .anatomy import Anatomy
from .compilation import CompileResult
from .config import PAPER_STEPS, median
from .first_batch import FIRST_BATCH_TARGET_S, FirstBatchResult
from .kernels import KernelResult
from .machine import Bandwidth, Peak
from .mc import McResult
from .scenarios import ScenariosResult
from .tables import md_table

#: Issue 18: ms per 10 s run of these architectures' batched kernel, on one core.
MS_PER_RUN_TARGET = 7.0
MS_PER_RUN_ARCHS = ("resnet", "fully-connected", "shallow-100")
#: … the ResNet's share of the f64 peak, in %.
PEAK_TARGET_PERCENT = 25.0
#: … these are to be no slower than the baseline (after / before of the batched kernel).
NO_SLOWER_ARCHS = ("shallow-10", "none")
NO_SLOWER_RATIO = 1.0
#: Issue 16: the paper's kernels within 5 % of the baseline.
PAPER_SCENARIO_RATIO = 1.05
#: Issue 18: a cold batched specialisation, and a user plant's kernel, compile in ≤ 5 s, or
#: compile once per install into the cache: judged by the first call after ``mc warm``.
COMPILE_TARGET_S = 5.0
#: Issue 16: a user's plant within 1.5× the cost of the built-in plant of the same n.
USER_PLANT_RATIO = 1.5
#: Issue 18: --jobs 2 over --jobs 1 (the whole command's wall time), and the tree's peak PSS
#: (MB), to be independent of the number of seeds: read as within 10 % from fewest to most.
JOBS_SPEEDUP_TARGET = 1.8
PSS_TARGET_MB = 500.0
PSS_GROWTH_RATIO = 1.10
#: The batched kernel streams θ̂ twice per step: the forward pass and the reverse/update one.
THETA_PASSES = 2
#: P of the paper's ResNet (10 blocks of width 10, n = 10).
RESNET_WEIGHTS = 2000

MET, NOT_MET, STATED = "met", "not met", "stated"


def theta_lanes(kernels: Sequence[KernelResult]) -> int:
    """L of the ResNet's θ̂ buffer: its best lane count, else the pipeline's default."""
    resnet = next((r for r in kernels if r.arch == "resnet"), None)
    return DEFAULT_LANES if resnet is None else resnet.best_lanes


def theta_bytes(lanes: int, weights: int = RESNET_WEIGHTS) -> int:
    """Bytes of θ̂ the batched kernel holds: L lanes × P weights × 8 B."""
    return lanes * weights * 8


def needs(what: str) -> str:
    """The verdict of a figure that was not measured."""
    return f"n/a: needs {what}"


def at_most(value: float, limit: float) -> str:
    return MET if value <= limit else NOT_MET


def at_least(value: float, limit: float) -> str:
    return MET if value >= limit else NOT_MET


@dataclass(frozen=True)
class Target:
    """One row of the table."""

    figure: str
    issue: int
    measured: str
    target: str
    verdict: str


@dataclass(frozen=True)
class Figures:
    """The measured figures; an empty mapping or None: its section did not run.

    ``baseline_ratios`` is None without ``--baseline`` (and {} if the scenarios section did
    not run); ``lanes`` is the L of the ResNet's θ̂ buffer (its best L, or the default).
    ``cold_compile_s`` and ``installed_call_s`` are a batched kernel's first call on an empty
    cache and on the one ``mc warm`` filled, ``install`` that ``mc warm``'s label and wall
    time on an empty cache (what an install pays once).
    """

    batched_ms_per_run: Mapping[str, float] = field(default_factory=dict)
    resnet_percent_peak: float | None = None
    baseline_ratios: Mapping[str, float] | None = field(default_factory=dict)
    lanes: int = DEFAULT_LANES
    resnet_weights: int = RESNET_WEIGHTS
    l2: Bandwidth | None = None
    cold_compile_s: Mapping[str, float] = field(default_factory=dict)
    installed_call_s: Mapping[str, float] = field(default_factory=dict)
    install: tuple[str, float] | None = None
    user_first_call_s: Mapping[str, float] = field(default_factory=dict)
    user_cached_call_s: Mapping[str, float] = field(default_factory=dict)
    user_warm_call_s: Mapping[str, float] = field(default_factory=dict)
    user_ratios: Mapping[str, float] = field(default_factory=dict)
    first_batch_s: float | None = None
    first_batch_baseline_s: float | None = None
    #: The tree's CPU seconds at the first batch (median) and the cores it ran on.
    first_batch_cpu_s: float | None = None
    cores: int = 1
    jobs_speedup: float | None = None
    jobs_speedup_baseline: float | None = None
    speedup_runs: int = 0
    peak_pss_mb: Mapping[int, float] = field(default_factory=dict)
    #: The batched ResNet's run split (:meth:`.anatomy.Anatomy.parts_ms`), its lanes and its
    #: hidden tanh per step.
    resnet_parts_ms: Mapping[str, float] = field(default_factory=dict)
    anatomy_lanes: int = DEFAULT_LANES
    resnet_tanh_per_step: int = 0

    @classmethod
    def collect(cls, *, kernels: Sequence[KernelResult], peak: Peak,
                compiled: Sequence[CompileResult], scenarios: ScenariosResult | None,
                first_batch: FirstBatchResult | None, mc: Sequence[McResult],
                mc_memory: Sequence[McResult], l2: Bandwidth | None,
                lanes: int, anatomy: Anatomy | None = None) -> Figures:
        """The figures of the sections that ran."""
        ms = {r.arch: r.best_batched.us_per_step * PAPER_STEPS / 1e3 for r in kernels}
        resnet = next((r for r in kernels if r.arch == "resnet"), None)
        percent = None
        if resnet is not None and peak.gflops:
            gflops = resnet.flops.total / (resnet.best_batched.us_per_step * 1e3)
            percent = 100 * gflops / peak.gflops
        ratios: Mapping[str, float] | None = {}
        user_first: dict[str, float] = {}
        user_cached: dict[str, float] = {}
        user_warm: dict[str, float] = {}
        user_ratios: dict[str, float] = {}
        if scenarios is not None:
            ratios = scenarios.ratios() if scenarios.baseline is not None else None
            for name in scenarios.networks():
                user_first[name] = scenarios.user["first_call_s"][f"{name}/user"]
                cached = scenarios.user.get("cached_first_call_s", {}).get(f"{name}/user")
                if cached is not None:
                    user_cached[name] = cached
                user_warm[name] = scenarios.user["warm_call_s"][f"{name}/user"]
                user_ratios[name] = scenarios.user_ratio(name)
        pss = {r.seeds: max(r.peak_tree_pss_mb) for r in (*mc, *mc_memory)
               if r.jobs == 2 and r.peak_tree_pss_mb and r.tree == "this"}
        baseline_first = first_cpu = None
        if first_batch is not None and first_batch.baseline_seconds:
            baseline_first = median(first_batch.baseline_seconds)
        if first_batch is not None and (cpu := first_batch.median_cpu_s()) is not None:
            first_cpu = cpu["total"]
        batched = [r for r in compiled if r.label.startswith("batched kernel")]
        install = next(((r.label, median(r.cold_s)) for r in compiled
                        if r.label.startswith("mc warm") and r.cold_s), None)
        return cls(
            batched_ms_per_run=ms, resnet_percent_peak=percent, baseline_ratios=ratios,
            lanes=lanes, resnet_weights=resnet.n_weights if resnet else RESNET_WEIGHTS, l2=l2,
            cold_compile_s={r.label: median(r.cold_s) for r in batched if r.cold_s},
            installed_call_s={r.label: median(r.installed_s) for r in batched
                              if r.installed_s},
            install=install,
            user_first_call_s=user_first, user_cached_call_s=user_cached,
            user_warm_call_s=user_warm, user_ratios=user_ratios,
            first_batch_s=None if first_batch is None else first_batch.median_s,
            first_batch_baseline_s=baseline_first, first_batch_cpu_s=first_cpu,
            cores=first_batch.cores if first_batch is not None else 1,
            jobs_speedup=jobs_speedup(mc, "this"),
            jobs_speedup_baseline=jobs_speedup(mc, "baseline"),
            speedup_runs=mc[0].seeds if mc else 0, peak_pss_mb=pss,
            **_resnet_anatomy(anatomy))


def _resnet_anatomy(anatomy: Anatomy | None) -> dict[str, Any]:
    found = None if anatomy is None else next(
        (a for a in anatomy.archs if a.arch == "resnet"), None)
    if anatomy is None or found is None:
        return {}
    return {"resnet_parts_ms": anatomy.parts_ms(found), "anatomy_lanes": anatomy.lanes,
            "resnet_tanh_per_step": found.tanh_per_step}


def jobs_speedup(mc: Sequence[McResult], tree: str) -> float | None:
    """``--jobs 1`` over ``--jobs 2`` wall time of one tree's ``mc run`` (the whole command:
    its workers start before its own summary's clock does), or None."""
    walls = {r.jobs: median(r.wall_s) for r in mc if r.tree == tree and r.wall_s}
    return walls[1] / walls[2] if {1, 2} <= walls.keys() else None


def _kernel_rows(f: Figures) -> list[Target]:
    rows = []
    for arch in MS_PER_RUN_ARCHS:
        value = f.batched_ms_per_run.get(arch)
        rows.append(Target(f"batched kernel, {arch}: ms per 10 s run, one core", 18,
                           "n/a" if value is None else f"{value:.2f} ms",
                           f"≤ {MS_PER_RUN_TARGET:.1f} ms", needs("the kernels section")
                           if value is None else at_most(value, MS_PER_RUN_TARGET)))
    value = f.resnet_percent_peak
    rows.append(Target("batched kernel, resnet: % of the f64 peak", 18,
                       "n/a" if value is None else f"{value:.1f} %",
                       f"≥ {PEAK_TARGET_PERCENT:.0f} %", needs("the kernels section")
                       if value is None else at_least(value, PEAK_TARGET_PERCENT)))
    return rows


def _baseline_rows(f: Figures) -> list[Target]:
    missing = (needs("--baseline") if f.baseline_ratios is None
               else needs("the scenarios section") if not f.baseline_ratios else None)
    ratios = f.baseline_ratios or {}
    rows = []
    for arch in NO_SLOWER_ARCHS:
        value = ratios.get(f"{arch}/batched")
        rows.append(Target(f"batched kernel, {arch}: after / before", 18,
                           "n/a" if value is None else f"{value:.3f}×",
                           f"≤ {NO_SLOWER_RATIO:.2f}× (no slower)",
                           missing or (needs(f"the scenarios section's {arch}")
                                       if value is None else at_most(value, NO_SLOWER_RATIO))))
    worst = max(ratios, key=ratios.__getitem__) if ratios else None
    rows.append(Target("the paper's kernels, batched and per-run: worst after / before", 16,
                       "n/a" if worst is None else
                       f"{ratios[worst]:.3f}× ({worst}, of {len(ratios)})",
                       f"≤ {PAPER_SCENARIO_RATIO:.2f}×",
                       missing or at_most(ratios[worst], PAPER_SCENARIO_RATIO)))
    return rows


def ceiling_row(f: Figures) -> Target:
    """The ResNet's θ̂ streaming floor (the scheme's ceiling) and the kernel's distance."""
    streamed = THETA_PASSES * theta_bytes(f.lanes, f.resnet_weights)
    figure = "batched kernel, resnet: the L2 floor of streaming θ̂"
    target = "stated (the scheme's ceiling)"
    if f.l2 is None:
        return Target(figure, 18, "n/a", target, needs("the L2 measurement"))
    floor_ms = streamed / (f.l2.gbytes_per_s * 1e9) / f.lanes * PAPER_STEPS * 1e3
    measured = (f"{THETA_PASSES} × {f.lanes} lanes × {f.resnet_weights:,} weights × 8 B = "
                f"{streamed / 1e6:.2f} MB per step at {f.l2.gbytes_per_s:.0f} GB/s (L2, "
                f"{f.l2.buffer_bytes // 1000:,} KB read + write) → {floor_ms:.2f} ms/run")
    kernel = f.batched_ms_per_run.get("resnet")
    if kernel is not None:
        measured += f"; the kernel {kernel:.2f} ms/run = {kernel / floor_ms:.1f}× the floor"
    return Target(figure, 18, measured, target, STATED)


def anatomy_row(f: Figures) -> Target:
    """Where the batched ResNet's run goes: what a ≤ 7 ms kernel has to cut from."""
    figure = "batched kernel, resnet: where a run's time goes"
    target = "stated (what ≤ 7 ms has to cut)"
    p = f.resnet_parts_ms
    if not p:
        return Target(figure, 18, "n/a", target, needs("the kernels section with none"))
    tanh = "" if "tanh" not in p else f", of which {f.resnet_tanh_per_step} tanh {p['tanh']:.2f}"
    return Target(figure, 18, f"plant and control law {p['base']:.2f}, forward pass "
                              f"{p['forward']:.2f}{tanh}, reverse pass and update "
                              f"{p['reverse']:.2f} ms (L = {f.anatomy_lanes})", target, STATED)


def _compile_rows(f: Figures) -> list[Target]:
    """Per batched specialisation: its first call after ``mc warm`` (the install's cache),
    judged, with its cold compile and the install's cost beside it."""
    target = f"≤ {COMPILE_TARGET_S:.0f} s (or once per install)"
    if not f.cold_compile_s:
        return [Target("cold compile of a batched specialisation; first call after mc warm",
                       18, "n/a", target, needs("the compile section"))]
    rows = []
    for label, cold in f.cold_compile_s.items():
        installed = f.installed_call_s.get(label)
        if installed is None or f.install is None:
            rows.append(Target(f"cold compile: {label}", 18, f"{cold:.2f} s", target,
                               at_most(cold, COMPILE_TARGET_S)))
            continue
        what, seconds = f.install
        rows.append(Target(f"{label}: first call after mc warm (cold compile beside)", 18,
                           f"{installed:.2f} s (cold compile {cold:.2f} s; {what}: "
                           f"{seconds:.1f} s once per install)", target,
                           at_most(installed, COMPILE_TARGET_S)))
    return rows


def _user_rows(f: Figures) -> list[Target]:
    if not f.user_ratios:
        return [Target("a user plant's kernel: first call (compile), warm call", 18, "n/a",
                       f"≤ {COMPILE_TARGET_S:.0f} s", needs("the scenarios section")),
                Target("Lorenz / random basis cost, n = 3", 16, "n/a",
                       f"≤ {USER_PLANT_RATIO:.1f}×", needs("the scenarios section"))]
    rows = []
    for name, first in f.user_first_call_s.items():
        cached = f.user_cached_call_s.get(name)
        if cached is None:  # a scenarios section from before the kernels were cached
            rows.append(Target(f"a user plant's kernel ({name}, Lorenz): first call (compile)",
                               18, f"{first:.2f} s (warm call {f.user_warm_call_s[name]:.4f} s)",
                               f"≤ {COMPILE_TARGET_S:.0f} s",
                               at_most(first, COMPILE_TARGET_S)))
            continue
        rows.append(Target(f"a user plant's kernel ({name}, Lorenz): first call in a process "
                           "after the first (compile beside)", 18,
                           f"{cached:.2f} s (the first process compiles, once per install and "
                           f"plant size: {first:.2f} s)",
                           f"≤ {COMPILE_TARGET_S:.0f} s (or once per install)",
                           at_most(cached, COMPILE_TARGET_S)))
    for name, ratio in f.user_ratios.items():
        rows.append(Target(f"Lorenz / random basis cost, n = 3, {name}", 16, f"{ratio:.3f}×",
                           f"≤ {USER_PLANT_RATIO:.1f}×", at_most(ratio, USER_PLANT_RATIO)))
    return rows


def _pipeline_rows(f: Figures) -> list[Target]:
    first = f.first_batch_s
    before = ("" if f.first_batch_baseline_s is None else
              f" (baseline {f.first_batch_baseline_s:.2f} s)")
    if f.first_batch_cpu_s is not None:  # the cores' time the work done by then took
        before += (f"; the tree's CPU by then {f.first_batch_cpu_s:.2f} s, "
                   f"{f.first_batch_cpu_s / f.cores:.2f} s of {f.cores} cores")
    rows = [Target("mc run studies/smoke.toml --jobs 2: first batch file on disk", 18,
                   "n/a" if first is None else f"{first:.2f} s{before}",
                   f"≤ {FIRST_BATCH_TARGET_S:.1f} s", needs("the first-batch section")
                   if first is None else at_most(first, FIRST_BATCH_TARGET_S))]
    speedup = f.jobs_speedup
    before = ("" if f.jobs_speedup_baseline is None else
              f" (baseline {f.jobs_speedup_baseline:.2f}×)")
    rows.append(Target(f"mc run --jobs 2 / --jobs 1, whole command, {f.speedup_runs:,} ResNet "
                       "runs" if speedup is not None else "mc run --jobs 2 / --jobs 1", 18,
                       "n/a" if speedup is None else f"{speedup:.2f}×{before}",
                       f"≥ {JOBS_SPEEDUP_TARGET:.1f}×", needs("the mc section")
                       if speedup is None else at_least(speedup, JOBS_SPEEDUP_TARGET)))
    if not f.peak_pss_mb:
        return rows + [Target("peak PSS of the mc run --jobs 2 tree", 18, "n/a",
                              f"≤ {PSS_TARGET_MB:.0f} MB", needs("the mc section"))]
    for seeds, mb in sorted(f.peak_pss_mb.items()):
        rows.append(Target(f"peak PSS of the mc run --jobs 2 tree, {seeds:,} runs", 18,
                           f"{mb:.0f} MB", f"≤ {PSS_TARGET_MB:.0f} MB",
                           at_most(mb, PSS_TARGET_MB)))
    if len(f.peak_pss_mb) > 1:
        low, high = min(f.peak_pss_mb), max(f.peak_pss_mb)
        growth = f.peak_pss_mb[high] / f.peak_pss_mb[low]
        rows.append(Target(f"peak PSS, {high:,} runs / {low:,} runs", 18, f"{growth:.2f}×",
                           f"≤ {PSS_GROWTH_RATIO:.2f}× (independent of the seeds)",
                           at_most(growth, PSS_GROWTH_RATIO)))
    return rows


def target_rows(f: Figures) -> list[Target]:
    """Every target of issues 16 and 18, in the order of issue 18's list."""
    return [*_kernel_rows(f), *_baseline_rows(f), ceiling_row(f), anatomy_row(f),
            *_compile_rows(f),
            *_user_rows(f), *_pipeline_rows(f)]


def markdown(rows: Sequence[Target]) -> str:
    """The section: the table and a count of the verdicts."""
    met = sum(r.verdict == MET for r in rows)
    missed = sum(r.verdict == NOT_MET for r in rows)
    open_ = sum(r.verdict.startswith("n/a") for r in rows)
    table = md_table(("issue", "figure", "target", "verdict", "measured"),
                     [[str(r.issue), r.figure, r.target, r.verdict, r.measured] for r in rows],
                     left=5)
    return (f"## Targets (issues 16 and 18)\n\n{table}\n\n- {met} met, {missed} not met, "
            f"{open_} not measured in this pass. Each figure is a median of the section below "
            "that measured it; after / before: the scenarios section's interleaved processes "
            "of this checkout and the baseline's.\n")

