"""The first-batch section: how soon ``mc run`` puts its first result on disk.

Issue 18's start-up figure: ``mc run studies/smoke.toml --jobs 2 --results TMP`` from the
moment the command starts to the moment its first batch file exists, i.e. imports, study
load, worker start and the first batch's simulation and write. :func:`time_first_batch`
starts the command and polls the study's ``runs/`` folder (``storage.batch_files``: finished
files only, not the hidden temporary ones) every :data:`POLL_S`; when the file is there it
reads the CPU the command's process tree has used so far (:func:`.memory.tree_cpu_s`), then
lets the command finish and checks that it succeeded. That CPU over the machine's cores is
how long the cores were busy with the command by then: a first batch within a bound needs
the command to do less work than the bound times the cores before it.
:func:`measure_first_batch` runs it once untimed (the Numba cache is then warm for every
kernel the study needs; a quick pass skips it) and then ``first_batch_repeats`` times, each
into fresh results; with ``--baseline CHECKOUT``, the baseline's ``mc`` too, repeat by
repeat.
"""

from __future__ import annotations

import os
import subprocess
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from resnet_mc.pipeline import storage
from resnet_mc.pipeline.study import load_study

from .config import ROOT, Config, log, median
from .environment import mc_invocation, package_of
from .machine import git_revision
from .memory import CPU_ROLES, tree_cpu_s

SMOKE_STUDY = ROOT / "studies" / "smoke.toml"
JOBS = 2
#: The polling interval: the figure's resolution.
POLL_S = 0.01
#: Issue 18: the first batch file on disk within 1.0 s of the command's start.
FIRST_BATCH_TARGET_S = 1.0


@dataclass
class FirstBatch:
    """One timed command: seconds to its first batch file, and the CPU seconds its process
    tree had used by then, by role (:func:`.memory.tree_cpu_s`; None without /proc)."""

    seconds: float
    cpu_s: dict[str, float] | None
    total_s: float = 0.0


def time_first_batch(study: Path, results: Path, jobs: int | None, timeout_s: float = 300.0,
                     package: Path | None = None, extra: Sequence[str] = (),
                     env_extra: dict[str, str] | None = None) -> FirstBatch:
    """Seconds from the start of ``mc run STUDY --jobs JOBS --results RESULTS`` to its first
    finished batch file, and its tree's CPU then; the command then runs to its end.
    ``package``: the baseline's ``mc`` (:func:`.environment.mc_invocation`); ``jobs`` None:
    no ``--jobs`` (mc's default); ``extra``: more options (``--seeds 0:1``); ``env_extra``:
    variables set for the command (``NUMBA_CACHE_DIR``). ``total_s`` is the whole command's
    wall time.

    Raises
    ------
    RuntimeError
        The command failed, or ended (or ran ``timeout_s``) without writing a batch file.
    """
    runs = storage.ResultsDir.of(results, load_study(study).name)
    before = len(storage.batch_files(runs))  # a resumed run's files are not its first
    command, env = mc_invocation(package)
    env = {**env, **(env_extra or {})}
    cmd = [*command, "run", str(study), *([] if jobs is None else ["--jobs", str(jobs)]),
           "--results", str(results), *extra]
    with tempfile.TemporaryFile("w+") as out:
        start = time.perf_counter()
        proc = subprocess.Popen(cmd, env=env, cwd=ROOT, stdout=out,
                                stderr=subprocess.STDOUT, text=True)
        seen = cpu = None
        try:
            while seen is None:
                finished = proc.poll() is not None  # before the look: a last look after exit
                if len(storage.batch_files(runs)) > before:
                    seen = time.perf_counter() - start
                    cpu = None if finished else tree_cpu_s(proc.pid)
                elif finished or time.perf_counter() - start > timeout_s:
                    break
                else:
                    time.sleep(POLL_S)
        finally:
            if seen is None and proc.poll() is None:
                proc.kill()
            proc.wait()
            total = time.perf_counter() - start
        out.seek(0)
        output = out.read()
    if proc.returncode != 0 or seen is None:
        what = "wrote no batch file" if seen is None else f"failed ({proc.returncode})"
        raise RuntimeError(f"{' '.join(cmd)} {what}:\n{output}")
    return FirstBatch(seen, cpu, total)


def usable_cores() -> int:
    """The cores this process may run on (its affinity mask), else the machine's."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


@dataclass
class FirstBatchResult:
    """Repeated first-batch times of ``mc run`` of one study with one ``--jobs``."""

    study: str
    jobs: int
    warmup_s: float | None = None
    seconds: list[float] = field(default_factory=list)
    #: With ``--baseline``: its commit and its repeats, taken beside these.
    baseline: str | None = None
    baseline_seconds: list[float] = field(default_factory=list)
    #: Each repeat's tree CPU at its first batch, by role (where /proc could tell).
    cpu_s: list[dict[str, float]] = field(default_factory=list)
    baseline_cpu_s: list[dict[str, float]] = field(default_factory=list)
    cores: int = field(default_factory=usable_cores)

    @property
    def median_s(self) -> float:
        return median(self.seconds)

    def median_cpu_s(self, baseline: bool = False) -> dict[str, float] | None:
        """Median CPU seconds per role and in all (``total``, the median of the repeats'
        sums) at the first batch; None if none was measured."""
        samples = self.baseline_cpu_s if baseline else self.cpu_s
        if not samples:
            return None
        found = {role: median([c[role] for c in samples]) for role in CPU_ROLES}
        return {**found, "total": median([sum(c.values()) for c in samples])}

    def cpu_over_cores_s(self, baseline: bool = False) -> float | None:
        """The median tree CPU at the first batch over the cores: how long the work the
        command had done by then keeps every core busy (not a floor of the figure: some of
        that work, a second worker's start, the first batch does not wait for)."""
        cpu = self.median_cpu_s(baseline)
        return None if cpu is None else cpu["total"] / self.cores


def measure_first_batch(config: Config, baseline: Path | None = None) -> FirstBatchResult:
    """An untimed run that warms the Numba cache, then the timed ones, into fresh results;
    with ``baseline`` (a checkout), its ``mc`` too, warmed up and timed in the same rounds."""
    result = FirstBatchResult(str(SMOKE_STUDY.relative_to(ROOT)), JOBS)
    with tempfile.TemporaryDirectory(prefix="resnet-mc-bench-first-") as tmp:
        package = None
        if baseline is not None:
            package = package_of(baseline, Path(tmp) / "baseline")
            result.baseline = git_revision(baseline)
            if config.first_batch_warmup:
                log(f"first batch: the baseline's warm-up ({result.baseline})")
                time_first_batch(SMOKE_STUDY, Path(tmp) / "baseline-warm-up", JOBS,
                                 package=package)
        if config.first_batch_warmup:
            log(f"first batch: mc run {result.study} --jobs {JOBS}, warm-up")
            result.warmup_s = time_first_batch(SMOKE_STUDY, Path(tmp) / "warm-up",
                                               JOBS).seconds
        for rep in range(config.first_batch_repeats):
            log(f"first batch: repeat {rep + 1}/{config.first_batch_repeats}")
            rounds = [((result.seconds, result.cpu_s), None, "r")]
            if package is not None:  # the trees' order alternates from round to round
                rounds.insert(rep % 2, ((result.baseline_seconds, result.baseline_cpu_s),
                                        package, "b"))
            for (seconds, cpu), tree, prefix in rounds:
                timed = time_first_batch(SMOKE_STUDY, Path(tmp) / f"{prefix}{rep}", JOBS,
                                         package=tree)
                seconds.append(timed.seconds)
                if timed.cpu_s is not None:
                    cpu.append(timed.cpu_s)
    return result


def markdown(result: FirstBatchResult) -> str:
    """The section: the median and every repeat."""
    repeats = ", ".join(f"{s:.2f}" for s in result.seconds)
    warm = ("no warm-up run before them" if result.warmup_s is None else
            f"after an untimed run that warmed the Numba cache, its own {result.warmup_s:.2f} s")
    return (f"## First batch on disk (mc run {result.study} --jobs {result.jobs} --results "
            f"TMP)\n\nFrom the command's start to its first batch file (polled every "
            f"{POLL_S * 1e3:.0f} ms): median {result.median_s:.2f} s of "
            f"{len(result.seconds)} ({repeats} s; {warm}). Target ≤ "
            f"{FIRST_BATCH_TARGET_S:.1f} s.\n{_cpu_line(result)}{_baseline_line(result)}")


def _cpu_line(result: FirstBatchResult) -> str:
    cpu, busy = result.median_cpu_s(), result.cpu_over_cores_s()
    if cpu is None or busy is None:
        return ""
    return (f"\nCPU that the command's process tree had used when the file appeared (user + "
            f"system, /proc; medians of the {len(result.cpu_s)} repeats read while it ran): "
            f"{cpu['total']:.2f} s, of which mc {cpu['mc']:.2f} s, its {result.jobs} workers "
            f"{cpu['workers']:.2f} s and the pool's resource trackers {cpu['helpers']:.2f} s, "
            f"i.e. {busy:.2f} s of this machine's {result.cores} cores. A first batch within "
            f"{FIRST_BATCH_TARGET_S:.1f} s needs the work done before it to be less than "
            f"{FIRST_BATCH_TARGET_S * result.cores:.1f} CPU-s.\n")


def _baseline_line(result: FirstBatchResult) -> str:
    if not result.baseline_seconds:
        return ""
    before = median(result.baseline_seconds)
    repeats = ", ".join(f"{s:.2f}" for s in result.baseline_seconds)
    cpu = result.median_cpu_s(baseline=True)
    used = "" if cpu is None else f", its tree's CPU by then {cpu['total']:.2f} s"
    return (f"\nThe baseline (commit {result.baseline}), in the same rounds: median "
            f"{before:.2f} s ({repeats} s{used}); after / before "
            f"{result.median_s / before:.2f}.\n")
