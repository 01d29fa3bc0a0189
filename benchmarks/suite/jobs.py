"""The jobs section: ``mc run`` with ``--jobs 1``, ``--jobs 2`` and without ``--jobs``.

Issue 29's target: without ``--jobs``, ``mc run`` of a study of 32 to 4,096 runs is never
more than 10 % slower than the better of ``--jobs 1`` and ``--jobs 2``
(:func:`resnet_mc.pipeline.planning.default_jobs` picks by the study's estimated work). Two
families of studies, each at several sizes, every one into fresh results:

- *smoke*: ``studies/smoke.toml`` (n = 4, 1 s, its four small networks) at 8 to 1,024 seeds,
  i.e. 32 to 4,096 runs of a fraction of a millisecond each;
- *resnet*: the paper's ResNet alone (n = 10, 10 blocks of width 10) over 1 s at dt = 1e-3,
  32 to 4,096 seeds, about 1.5 ms of one core per run on an AVX2 core.

Each (study, mode) is the wall time of the whole command (interpreter start to exit),
repeated with the modes in an order that rotates from repeat to repeat; medians. With
``--baseline CHECKOUT`` the baseline's ``mc`` without ``--jobs`` runs in the same rounds
(before this work: every core).
"""

from __future__ import annotations

import re
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from .config import ROOT, Config, log, median
from .environment import mc_invocation, package_of
from .machine import git_revision, load_average
from .memory import run_tree
from .tables import fmt, md_table

SMOKE = ROOT / "studies" / "smoke.toml"
RESNET_STUDY = """\
name = "bench-jobs-resnet"

[plant]
seed = 0
n = 10

[simulation]
t_final = 1.0
dt = 1e-3

[controller]
sigma_e = 2.0
sigma_s = 2.0
gamma = 1.0

[monte_carlo]
seeds = {seeds}
weight_init = 0.05

[[architecture]]
name = "resnet"
kind = "resnet"
blocks = 10
width = 10
"""
#: Runs of each study size (smoke: four architectures, so a quarter of them are seeds).
RUNS: tuple[int, ...] = (32, 128, 512, 2048, 4096)
QUICK_RUNS: tuple[int, ...] = (32,)
MODES: tuple[str, ...] = ("1", "2", "default")
#: Issue 29: the default within 10 % of the better of --jobs 1 and --jobs 2.
TOLERANCE = 1.10
_MODE_LINE = re.compile(r"^\S+: (this process|\d+ local worker process)", re.M)


@dataclass
class JobsRow:
    """One study size: wall seconds of each mode's repeats, and what the default chose."""

    family: str
    runs: int
    wall_s: dict[str, list[float]] = field(default_factory=dict)
    chose: str = ""

    def median_s(self, mode: str) -> float | None:
        got = self.wall_s.get(mode)
        return median(got) if got else None

    def ratio(self) -> float | None:
        """The default's median over the better of --jobs 1 and --jobs 2."""
        best = [v for m in ("1", "2") if (v := self.median_s(m)) is not None]
        default = self.median_s("default")
        return None if not best or default is None else default / min(best)


@dataclass
class JobsResult:
    rows: list[JobsRow]
    repeats: int
    load_before: str
    load_after: str = ""
    baseline: str | None = None

    @property
    def worst(self) -> float | None:
        ratios = [r for row in self.rows if (r := row.ratio()) is not None]
        return max(ratios) if ratios else None


def _study_file(folder: Path, family: str, runs: int) -> Path:
    path = folder / f"{family}-{runs}.toml"
    if family == "smoke":
        text = re.sub(r"(?m)^seeds = \d+", f"seeds = {runs // 4}", SMOKE.read_text())
    else:
        text = RESNET_STUDY.format(seeds=runs)
    path.write_text(text)
    return path


def _run(study: Path, mode: str, results: Path, package: Path | None) -> tuple[float, str]:
    command, env = mc_invocation(package)
    jobs = [] if mode in ("default", "baseline") else ["--jobs", mode]
    cmd = [*command, "run", str(study), *jobs, "--results", str(results)]
    stats = run_tree(cmd, env, ROOT)
    if stats.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({stats.returncode}):\n{stats.stderr}")
    shutil.rmtree(results, ignore_errors=True)
    chose = _MODE_LINE.search(stats.stderr)
    return stats.wall_s, (chose[1] if chose else "")


def measure_jobs(config: Config, baseline: Path | None = None,
                 families: Sequence[str] = ("smoke", "resnet"),
                 sizes: Sequence[int] | None = None) -> JobsResult:
    """Every (family, size, mode), the modes interleaved and rotated, medians of repeats."""
    quick = config.mode == "quick"
    sizes = tuple(sizes or (QUICK_RUNS if quick else RUNS))
    families = tuple(families[:1] if quick else families)  # quick: smoke, 32 runs, once
    repeats = config.mc_repeats
    result = JobsResult([JobsRow(f, n) for f in families for n in sizes], repeats,
                        load_average())
    modes = list(MODES)
    with tempfile.TemporaryDirectory(prefix="resnet-mc-bench-jobs-") as tmp:
        folder = Path(tmp)
        package = None
        if baseline is not None:
            package = package_of(baseline, folder / "baseline")
            result.baseline = git_revision(baseline)
            modes.append("baseline")
        for family in families:  # an untimed run of each tree fills its Numba cache
            warm = _study_file(folder, family, 32)
            for tree in (None, package) if package is not None else (None,):
                _run(warm, "1", folder / "warm-up", tree)
        for rep in range(repeats):
            order = modes[rep % len(modes):] + modes[:rep % len(modes)]
            for row in result.rows:
                study = _study_file(folder, row.family, row.runs)
                log(f"jobs: {row.family}, {row.runs} runs, repeat {rep + 1}/{repeats}: "
                    f"{', '.join(order)}")
                for mode in order:
                    seconds, chose = _run(study, mode, folder / f"r-{mode}",
                                          package if mode == "baseline" else None)
                    row.wall_s.setdefault(mode, []).append(seconds)
                    if mode == "default":
                        row.chose = chose
    result.load_after = load_average()
    return result


def markdown(result: JobsResult) -> str:
    """The section: per study size, each mode's median and the default's ratio to the best."""
    headers = ["study", "runs", "--jobs 1 s", "--jobs 2 s", "default s", "default ran in",
               "default / best", "target"]
    if result.baseline:
        headers.insert(5, f"baseline default s ({result.baseline})")
    rows = []
    for row in result.rows:
        ratio = row.ratio()
        cells = [row.family, f"{row.runs:,}", fmt(row.median_s("1")), fmt(row.median_s("2")),
                 fmt(row.median_s("default")),
                 "mc's process" if row.chose == "this process" else
                 (row.chose.replace(" local worker process", " workers") or "?"),
                 f"{ratio:.2f}×" if ratio is not None else "",
                 f"≤ {TOLERANCE:.2f}×" + ("" if ratio is None else
                                          (" met" if ratio <= TOLERANCE else " not met"))]
        if result.baseline:
            cells.insert(5, fmt(row.median_s("baseline")))
        rows.append(cells)
    worst = result.worst
    return ("## Jobs: mc run with --jobs 1, --jobs 2 and without (the default)\n\n"
            f"The whole command's wall time, fresh results, medians of {result.repeats} "
            f"repeats with the modes interleaved (load average {result.load_before} before, "
            f"{result.load_after} after). smoke: studies/smoke.toml at runs / 4 seeds; resnet: "
            "the paper's ResNet alone, n = 10, 1 s at dt = 1e-3.\n\n"
            + md_table(headers, rows, left=2)
            + ("" if worst is None else
               f"\n\nWorst default / best: {worst:.2f}× (target ≤ {TOLERANCE:.2f}×).")
            + "\n")
