"""The reads section: how long readers take on a large study, before and after compaction.

:func:`measure_reads` synthesises the rows of a study of :data:`ROWS` runs (10⁶ in a full
pass: the paper's five architectures × 200,000 seeds) with the real writer
(``storage.make_table`` and ``storage.write_batch``, :data:`BATCH_ROWS` rows per batch file,
as ``mc run`` writes Table I), copies the folder and compacts the copy
(``storage.compact``), then times every reader on both folders, interleaved repeat by
repeat (medians): pandas ``read_parquet``, DuckDB reading every row and DuckDB's best-J
query, and ``storage.read_runs`` (mc's own reader, through the integrity pass). The runs are
not simulated: their metrics are random numbers, which changes nothing a reader does.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import duckdb
import numpy as np
import pandas as pd

from resnet_mc.pipeline import storage
from resnet_mc.pipeline.study import Study, load_study

from .config import FULL, QUICK, ROOT, Config, log, median
from .tables import fmt, md_table

#: Runs of the synthesised study, by pass.
ROWS = {"full": 1_000_000, "quick": 2_000}

#: Rows per batch file: what ``mc run`` writes for Table I (404 files of ≈ 125 rows).
BATCH_ROWS = 125

PAPER_STUDY = ROOT / "studies" / "paper-table1.toml"

READ_COLUMNS = ("reader", "before s", "after s", "before / after")

#: The readers timed, each given the study's results folder.
READERS: dict[str, Callable[[storage.ResultsDir], object]] = {
    "pandas read_parquet(runs/)": lambda folder: pd.read_parquet(folder.runs),
    "DuckDB read_parquet, every row": lambda folder: duckdb.connect().sql(
        f"SELECT * FROM read_parquet('{folder.runs}/**/*.parquet', hive_partitioning = true)"
    ).to_arrow_table(),
    "DuckDB best J per architecture": lambda folder: duckdb.connect().sql(
        "SELECT architecture, min(cost) FROM read_parquet("
        f"'{folder.runs}/**/*.parquet', hive_partitioning = true) GROUP BY architecture"
    ).fetchall(),
    "storage.read_runs (mc's reader)": storage.read_runs,
}


@dataclass
class ReadResult:
    """Read times of one synthesised study, before and after compaction."""

    rows: int
    files_before: int
    files_after: int
    mb_before: float
    mb_after: float
    compact_s: float
    #: reader -> seconds of each repeat, before and after compaction.
    before_s: dict[str, list[float]] = field(default_factory=dict)
    after_s: dict[str, list[float]] = field(default_factory=dict)


def measure_reads(config: Config) -> ReadResult:
    """Synthesise, compact a copy, and time every reader on both folders."""
    rows = ROWS[config.mode]
    with tempfile.TemporaryDirectory(prefix="resnet-mc-bench-reads-") as tmp:
        study = _study(Path(tmp), rows)
        before = storage.ResultsDir.of(Path(tmp) / "batches", study.name)
        log(f"reads: writing {rows:,} rows in files of {BATCH_ROWS}")
        _synthesise(before, study)
        after = storage.ResultsDir.of(Path(tmp) / "compacted", study.name)
        shutil.copytree(before.root, after.root)
        start = time.perf_counter()
        with storage.lock(after):
            storage.compact(after, study)
        compact_s = time.perf_counter() - start
        result = ReadResult(rows, len(storage.batch_files(before)),
                            len(storage.batch_files(after)), _mb(before), _mb(after), compact_s)
        for rep in range(config.repeats):
            log(f"reads: repeat {rep + 1}/{config.repeats}")
            for name, read in READERS.items():
                for folder, times in ((before, result.before_s), (after, result.after_s)):
                    start = time.perf_counter()
                    read(folder)
                    times.setdefault(name, []).append(time.perf_counter() - start)
    return result


def read_rows(result: ReadResult) -> list[list[str]]:
    """The cells of the read-time table (:data:`READ_COLUMNS`), medians."""
    cells = []
    for name in READERS:
        before, after = median(result.before_s[name]), median(result.after_s[name])
        cells.append([name, fmt(before, 3), fmt(after, 3), f"{fmt(before / after, 1)}×"])
    return cells


def markdown(result: ReadResult) -> str:
    """The section as markdown: what was read, then the table."""
    return (f"## Reads of a {result.rows:,}-run study, before and after compaction\n\n"
            f"{result.files_before:,} batch files ({fmt(result.mb_before, 1)} MB) before, "
            f"{result.files_after} compacted files ({fmt(result.mb_after, 1)} MB) after; "
            f"compaction took {fmt(result.compact_s, 1)} s. Medians, warm page cache.\n\n"
            + md_table(READ_COLUMNS, read_rows(result)) + "\n")


def _study(folder: Path, rows: int) -> Study:
    """The paper's Table I study with ``rows`` runs in all (its five architectures)."""
    text = PAPER_STUDY.read_text()
    architectures = text.count("[[architecture]]")
    seeds = rows // architectures
    path = folder / "reads.toml"
    path.write_text(text.replace('name = "paper-table1"', 'name = "bench-reads"')
                    .replace("seeds = 10000", f"seeds = {seeds}"))
    study = load_study(path)
    if len(study.monte_carlo.seed_range()) * len(study.architectures) != rows:
        raise RuntimeError(f"{PAPER_STUDY}: cannot make a study of {rows} runs from it")
    return study


def _synthesise(folder: storage.ResultsDir, study: Study) -> None:
    """Every run of ``study`` as a row of random metrics, written batch by batch."""
    storage.write_manifest(folder, study)
    rng = np.random.default_rng(0)
    point = study.grid_points()[0]
    created = storage.now_utc()
    all_seeds = study.monte_carlo.seed_range()
    for arch in study.architectures:
        controller = arch.controller
        for first in range(0, len(all_seeds), BATCH_ROWS):
            seeds = np.asarray(all_seeds[first:first + BATCH_ROWS], dtype=np.int64)
            size = len(seeds)
            diverged = rng.random(size) < 0.1
            columns = {
                "study": [study.name] * size, "architecture": [arch.name] * size,
                "plant_seed": [study.plant.plant_seeds()[0]] * size, "seed": seeds,
                "dt": np.full(size, study.simulation.dt),
                "t_final": np.full(size, study.simulation.t_final),
                "adaptation": [controller.adaptation] * size,
                **{k: np.full(size, getattr(controller, k), dtype=np.float64)
                   for k in ("sigma_e", "sigma_s", "gamma", "sigma_theta")},
                "gradient_layout": [controller.gradient_layout] * size,
                "weight_init": np.full(size, study.monte_carlo.weight_init),
                "q": np.full(size, study.cost.q), "r": np.full(size, study.cost.r),
                **{k: np.where(diverged, np.inf, rng.lognormal(size=size))
                   for k in ("cost", "e_rms", "f_tilde_rms", "u_rms")},
                **{k: rng.lognormal(size=size) for k in ("e_final", "e_tail_max")},
                "t_end": np.where(diverged, rng.random(size) * study.simulation.t_final,
                                  study.simulation.t_final),
                "status": np.where(diverged, "diverged", "ok").tolist(),
                "steps": np.full(size, 20_000, dtype=np.int64),
                "wall_s": rng.random(size), "study_hash": [point.hash] * size,
                "version": [storage.package_version()] * size, "created_at": [created] * size,
            }
            storage.write_batch(folder, arch.name, storage.make_table(columns, point.study))


def _mb(folder: storage.ResultsDir) -> float:
    return sum(p.stat().st_size for p in storage.batch_files(folder)) / 1e6


if __name__ == "__main__":  # cd benchmarks && ../.venv/bin/python -m suite.reads [--quick]
    print(markdown(measure_reads(QUICK if "--quick" in sys.argv else FULL)))
