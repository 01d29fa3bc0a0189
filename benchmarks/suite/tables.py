"""The report's tables: number formatting, markdown tables, and each section's rows.

:func:`fmt` and :func:`md_table` are the formatting every table shares; ``*_COLUMNS`` are
the headers and ``*_rows`` the cells of the kernel, lane-sweep, compile, mc run, peak memory
and Table I tables, derived (medians, ratios, GFLOP/s, % of peak) from the measured results.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .compilation import CompileResult
from .config import PAPER_STEPS, median
from .kernels import KernelResult
from .machine import Peak
from .mc import McResult
from .table1 import Table1Result

KERNEL_COLUMNS = (
    "architecture", "P", "flop/step", "per-run µs/step", "per-run ms/run", "batched L",
    "batched µs/step", "batched ms/run", "numpy µs/step", "numpy ms/run",
    "per-run/batched", "numpy/per-run", "numpy/batched", "per-run GFLOP/s",
    "per-run % peak", "batched GFLOP/s", "batched % peak",
)
COMPILE_COLUMNS = ("first call", "cold s (empty cache)", "warm s (cached)")
MC_COLUMNS = ("mc run", "seeds × T", "wall s", "CPU s", "runs/s (wall)", "runs/s (mc)",
              "vs --jobs 1 (wall)", "vs --jobs 1 (mc)", "10,000 runs", "peak RSS MB (tree)",
              "peak PSS MB (tree)", "Σ process peak RSS MB")
MEMORY_COLUMNS = ("runs", "repeats", "peak PSS MB (tree)", "peak RSS MB (tree)",
                  "Σ process peak RSS MB")
TABLE1_COLUMNS = ("dt", "mc run", "steps per run", "runs", "diverged", "wall s", "CPU s",
                  "runs/s (mc)", "vs --jobs 1", "peak RSS MB (tree)", "peak PSS MB (tree)",
                  "Σ process peak RSS MB")


def fmt(value: float | None, digits: int = 2) -> str:
    """``digits`` decimals, thousands without decimals, "n/a" for None, NaN or inf."""
    if value is None or not np.isfinite(value):
        return "n/a"
    if abs(value) >= 1000:
        return f"{value:,.0f}"
    return f"{value:.{digits}f}"


def md_table(headers: Sequence[str], rows: Sequence[Sequence[str]], left: int = 1) -> str:
    """A markdown table, padded so that it also reads as plain text: the first ``left``
    columns (labels) aligned left, the others (numbers) right."""
    widths = [max(len(h), *(len(r[c]) for r in rows)) for c, h in enumerate(headers)]

    def line(cells: Sequence[str]) -> str:
        return "| " + " | ".join(
            cell.ljust(w) if c < left else cell.rjust(w)
            for c, (cell, w) in enumerate(zip(cells, widths, strict=True))) + " |"

    sep = "|" + "|".join((":" + "-" * (w + 1)) if c < left else ("-" * (w + 1) + ":")
                         for c, w in enumerate(widths)) + "|"
    return "\n".join([line(headers), sep, *(line(r) for r in rows)])


def gflops(flops: int, us_per_step: float) -> float:
    return flops / (us_per_step * 1e3)


def percent_of_peak(gflops_: float, peak: Peak) -> str:
    return fmt(100 * gflops_ / peak.gflops, 1) if peak.gflops else "n/a"


def _max_or_na(values: Sequence[float]) -> str:
    return fmt(max(values), 0) if values else "n/a"


def _mb(value: float | None) -> str:
    return "n/a" if value is None else fmt(value, 0)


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
    """One row per tree and ``--jobs``; the speedups are each tree's over its ``--jobs 1``
    (a baseline's rows, from ``--baseline``, name its commit)."""
    rows = []
    for r in results:
        base = next((b for b in results if b.jobs == 1 and b.tree == r.tree), None)
        rate_mc = median(r.cli_runs_per_s)
        speedup = rate_mc / median(base.cli_runs_per_s) if base else None
        wall_speedup = median(base.wall_s) / median(r.wall_s) if base else None
        who = f"--jobs {r.jobs}" if r.tree == "this" else f"baseline {r.commit}, --jobs {r.jobs}"
        rows.append([
            who, f"{r.seeds} × {r.t_final:g} s", fmt(median(r.wall_s), 2),
            fmt(median(r.cpu_s), 2) if r.cpu_s else "n/a",
            fmt(r.seeds / median(r.wall_s), 1), fmt(rate_mc, 1),
            f"{wall_speedup:.2f}×" if wall_speedup else "n/a",
            f"{speedup:.2f}×" if speedup else "n/a", f"{10_000 / rate_mc:.0f} s",
            _max_or_na(r.peak_tree_rss_mb), _max_or_na(r.peak_tree_pss_mb),
            _max_or_na(r.sum_process_peak_rss_mb),
        ])
    return rows


def memory_rows(results: Sequence[McResult], jobs: int = 2) -> list[list[str]]:
    """The largest peak of the ``--jobs JOBS`` runs at each seed count, fewest seeds first."""
    rows = []
    for r in sorted((r for r in results if r.jobs == jobs and r.tree == "this"),
                    key=lambda r: r.seeds):
        rows.append([f"{r.seeds:,}", str(len(r.wall_s)), _max_or_na(r.peak_tree_pss_mb),
                     _max_or_na(r.peak_tree_rss_mb), _max_or_na(r.sum_process_peak_rss_mb)])
    return rows


def table1_speedup(r: Table1Result, results: Sequence[Table1Result]) -> float | None:
    """Throughput (mc's runs/s) over that of --jobs 1 at the same dt, if measured."""
    base = next((b for b in results if b.dt == r.dt and b.jobs == 1), None)
    return None if base is None else r.cli_runs_per_s / base.cli_runs_per_s


def table1_rows(results: Sequence[Table1Result]) -> list[list[str]]:
    rows = []
    for r in results:
        speedup = table1_speedup(r, results)
        rows.append([f"{r.dt:g}", f"--jobs {r.jobs}", f"{round(r.t_final / r.dt):,}",
                     f"{r.runs:,}", f"{r.diverged:,}", fmt(r.wall_s, 1),
                     "n/a" if r.cpu_s is None else fmt(r.cpu_s, 1), fmt(r.cli_runs_per_s, 1),
                     "n/a" if speedup is None else f"{speedup:.2f}×",
                     _mb(r.peak_tree_rss_mb), _mb(r.peak_tree_pss_mb),
                     _mb(r.sum_process_peak_rss_mb)])
    return rows
