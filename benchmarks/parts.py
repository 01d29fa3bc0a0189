"""Parts of one study at once (``mc run --part K/N``, issue 30) beside one ``mc run --jobs 2``.

Run ``.venv/bin/python benchmarks/parts.py`` (about 3 minutes on two cores; ``--quick``: a
smoke pass whose numbers mean nothing). Two things are measured:

1. **Runs per second, end to end**, of the same study run four ways into a fresh results
   folder: 1 part (``--part 0/1 --jobs 1``), 2 parts and 4 parts (that many ``mc run
   --part K/N --jobs 1`` processes started at once, as a Slurm array's tasks start), and one
   ``mc run --jobs 2`` (a driver and two loky workers). The wall time runs from the first
   process's start to the last one's end (start-up, kernel loading and the closing
   compaction included); the four ways are interleaved round by round and the medians
   printed, with the load average, so that the ratios hold on a loaded machine.
2. **The driver's time per batch**: what one ``mc run`` spends in its own process on each
   finished batch (:func:`resnet_mc.pipeline.runner.batch_columns`, ``storage.make_table``
   and ``storage.write_batch``: the rows, the Parquet file, fsync and rename), timed
   in-process over many writes of one real batch. One ``mc run`` pays it for every batch of
   the study, one after the other, so it bounds the batches per second a single driver
   ingests however many workers feed it; N parts each pay it for their own batches only, at
   the same time.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MC = str(Path(sys.executable).parent / "mc")

#: The tiny study's shapes (those the pipeline tests compile), on a longer horizon.
STUDY = """\
name = "parts-bench"

[plant]
seed = 3
n = 3

[simulation]
t_final = {t_final}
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
blocks = 2
width = 3

[[architecture]]
name = "shallow-4"
kind = "shallow"
width = 4

[[architecture]]
name = "none"
kind = "none"
"""


def timed_run(study: Path, results: Path, way: str, batch_size: int) -> float:
    """Wall seconds of one way of running the whole study into ``results``."""
    if results.exists():
        shutil.rmtree(results)
    common = ["--results", str(results), "--quiet", "--batch-size", str(batch_size)]
    if way == "mc run --jobs 2":
        commands = [[MC, "run", str(study), "--jobs", "2", *common]]
    else:
        n = int(way.split()[0])
        commands = [[MC, "run", str(study), "--part", f"{k}/{n}", "--jobs", "1", *common]
                    for k in range(n)]
    start = time.perf_counter()
    procs = [subprocess.Popen(c, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for c in commands]
    for proc in procs:
        out, err = proc.communicate()
        if proc.returncode != 0:
            raise SystemExit(f"{' '.join(proc.args)} failed ({proc.returncode}): {err}")
    return time.perf_counter() - start


def driver_ms_per_batch(study_path: Path, folder: Path, writes: int,
                        batch_size: int) -> tuple[float, int]:
    """Milliseconds one mc run's own process spends on a finished batch, and its runs."""
    from resnet_mc.pipeline import runner, storage
    from resnet_mc.pipeline.planning import plan
    from resnet_mc.pipeline.study import load_study
    from resnet_mc.pipeline.work import run_batch

    study = load_study(study_path)
    task = plan(study, seeds=study.monte_carlo.seed_range(), architectures=["resnet"],
                done=set(), batch_size=batch_size, jobs=1)[0]
    result = run_batch(task)
    results = storage.ResultsDir(folder / "driver")
    point = study.grid_points()[task.point].study
    times = []
    for _ in range(writes):
        start = time.perf_counter()
        table = storage.make_table(runner.batch_columns(study, result), point,
                                   study_scenario(study))
        storage.write_batch(results, task.architecture.name, table)
        times.append(time.perf_counter() - start)
    return 1e3 * statistics.median(times), len(task.seeds)


def study_scenario(study) -> tuple[str, ...]:  # noqa: ANN001 - a Study
    """The extra columns of the study's rows (none for this one)."""
    return tuple(getattr(study, "extra_columns", ()))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--seeds", type=int, default=48)
    parser.add_argument("--t-final", type=float, default=2.0)
    parser.add_argument("--batch-size", type=int, default=4)
    parser.add_argument("--writes", type=int, default=200)
    parser.add_argument("--quick", action="store_true", help="one round of a small study")
    args = parser.parse_args(argv)
    if args.quick:
        args.rounds, args.seeds, args.t_final, args.writes = 1, 8, 0.3, 20
    ways = ["1 part", "2 parts", "4 parts", "mc run --jobs 2"]
    with tempfile.TemporaryDirectory(prefix="parts-bench-") as tmp:
        folder = Path(tmp)
        study = folder / "parts-bench.toml"
        study.write_text(STUDY.format(t_final=args.t_final, seeds=args.seeds))
        runs = 3 * args.seeds
        warm = subprocess.run([MC, "warm", str(study)], capture_output=True, text=True)
        if warm.returncode != 0:
            raise SystemExit(f"mc warm failed: {warm.stderr}")
        walls: dict[str, list[float]] = {way: [] for way in ways}
        loads = []
        for _ in range(args.rounds):
            for way in ways:
                walls[way].append(timed_run(study, folder / "results", way, args.batch_size))
            loads.append(os.getloadavg()[0])
        ms, batch = driver_ms_per_batch(study, folder, args.writes, args.batch_size)
    cpu = next((line.split(":", 1)[1].strip() for line in
                Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")), "unknown CPU")
    print(f"## Parts of one study (issue 30): {runs} runs ({args.seeds} seeds × 3 "
          f"architectures, t_final = {args.t_final} s, batches of {args.batch_size}), "
          f"medians of {args.rounds}, {os.cpu_count()} cores ({cpu}), load average "
          f"{statistics.median(loads):.1f}\n")
    print("| way | wall s (median) | runs/s | vs 1 part |")
    print("|---|---:|---:|---:|")
    base = statistics.median(walls["1 part"])
    for way in ways:
        wall = statistics.median(walls[way])
        print(f"| {way} | {wall:.2f} | {runs / wall:.1f} | {base / wall:.2f}× |")
    print(f"\nDriver-side time per batch (a batch of {batch} runs: rows, Parquet file, fsync, "
          f"rename; median of {args.writes} writes): {ms:.2f} ms, so one mc run ingests at "
          f"most {1e3 / ms:.0f} batches/s; N parts each pay it for 1/N of the batches, at the "
          "same time.")


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    main()
