"""The Table I end-to-end section: ``mc run`` of ``studies/paper-table1.toml`` itself.

Every architecture and seed of the paper's study (or, in a quick pass, its first few seeds
over a short horizon) into fresh results: at dt = 1e-3 with ``--jobs 2`` and ``--jobs 1``
(issue 5's time and speed-up targets, :data:`TABLE1_TARGET_S` and
:data:`TABLE1_TARGET_SPEEDUP`) and, in a full pass, at the study's own dt with ``--jobs 2``.
"""

from __future__ import annotations

import re
import tempfile
import tomllib
from dataclasses import dataclass
from pathlib import Path

from resnet_mc.pipeline.study import Study, load_study

from .config import DT, ROOT, Config, log
from .mc import run_mc
from .memory import MEMORY_FIELDS

PAPER_STUDY = ROOT / "studies" / "paper-table1.toml"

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


def paper_study_dt() -> float | None:
    """The default dt of studies/paper-table1.toml (None if it cannot be read)."""
    try:
        with PAPER_STUDY.open("rb") as fh:
            return float(tomllib.load(fh)["simulation"]["dt"])
    except (OSError, KeyError, TypeError, ValueError, tomllib.TOMLDecodeError):
        return None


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
