"""``mc trace STUDY --arch NAME --seed S``: re-simulate one run, write its time series.

Checks the run is one of the study's (of a swept study, at the grid point ``--at KEY=VALUE``
names: :func:`grid_point`), re-simulates it with recording on
(:func:`resnet_mc.pipeline.trace.resimulate`, in that grid point's study), writes the
Parquet file and says whether it reproduced the stored J, if the run is stored (exit 1 if
not).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import typer
from rich.markup import escape

from resnet_mc.kernels.vocabulary import GAIN_SINGULAR
from resnet_mc.pipeline import storage
from resnet_mc.pipeline import trace as tracing
from resnet_mc.pipeline.commands.common import (
    EXIT_CHECK_FAILED,
    check_architecture,
    err,
    fail,
    load,
    results_folder,
    say,
)
from resnet_mc.pipeline.storage import ResultsDir
from resnet_mc.pipeline.study import GridPoint, Study


def trace(study_file: Path, *, arch: str, seed: int, plant_seed: int | None,
          output: Path | None, results: Path, record_every: int, weights: str,
          at: Sequence[str] = ()) -> None:
    """The body of ``mc trace``; the options are those of :func:`resnet_mc.pipeline.cli.trace`."""
    whole = load(study_file)
    point = grid_point(whole, study_file, at)
    study = point.study
    check_architecture(arch, study, study_file)
    seeds = study.monte_carlo.seed_range()
    if seed not in seeds:
        fail(f"--seed {seed}: {study_file} has Monte Carlo seeds {seeds.start} to "
             f"{seeds.stop - 1}")
    if weights != "all" and not weights.isdecimal():
        fail(f"--weights {weights!r}: expected a count of weights (e.g. 10) or all")
    steps = study.simulation.n_steps
    if record_every > steps:
        fail(f"--every {record_every}: {study_file} runs {steps} steps; expected 1 to {steps}")
    if output is not None and output.is_dir():
        fail(f"--output {output}: is a folder; expected a file, e.g. -o trace.parquet")
    results_folder(results, whole)
    try:
        plant = tracing.check_plant_seed(study, plant_seed)
    except tracing.TraceError as exc:
        fail(str(exc))
    # refuses a damaged folder first
    stored = _stored_cost(whole, point, results, arch, plant, seed)
    try:
        recording = tracing.resimulate(study, arch, seed, plant, record_every=record_every,
                                       weights=None if weights == "all" else int(weights))
    except ValueError as exc:
        from resnet_mc import kernels

        if not isinstance(exc, kernels.PlantRaised):
            raise
        from resnet_mc.kernels.user_plant import format_state

        fail(f"plant drift(x, params) raised {exc.what} at t = {exc.t:.6g} s, "
             f"x = {format_state(exc.x)}, run seed {seed} (architecture {arch}); fix the plant")
    if output is None:
        suffix = "" if plant_seed is None else f"-plant{plant}"
        suffix += "".join(f"-{key}={value_text(value)}" for key, value in point.values)
        output = ResultsDir.of(results, study.name).root / "traces" / \
            f"{arch}-seed{seed}{suffix}.parquet"
    table = tracing.trace_table(study, arch, seed, plant, recording)
    try:
        tracing.write_trace(table, output)
    except OSError as exc:
        fail(f"cannot write {output}: {exc}")
    m = recording.metrics
    status = (f"diverged at t = {m.t_end[0]:.4g} s" if m.diverged[0]
              else f"stopped at t = {m.t_end[0]:.4g} s: the input gain g(x, t) was singular "
                   "or not finite (gain_singular)" if m.plant_fault[0] == GAIN_SINGULAR
              else f"stopped at t = {m.t_end[0]:.4g} s: the plant returned a non-finite f(x) "
                   "(plant_nonfinite)" if m.plant_fault[0]
              else f"J = {m.cost[0]:.6g}, ‖e_rms‖ = {m.e_rms[0]:.4g}")
    same = stored is None or tracing.same_cost(stored, float(m.cost[0]))
    if stored is not None:
        status += "; equals the stored run" if same else f"; stored J was {stored!r}"
    where = "".join(f" {key}={value_text(value)}" for key, value in point.values)
    say(f"{study.name}{where} {arch} seed {seed}: {status}; {table.num_rows} steps x "
        f"{table.num_columns} columns -> {output}")
    if not same:
        err.print(f"[bold red]check failed:[/] {escape(arch)} seed {seed}: the stored J "
                  f"{stored!r} is not reproduced (re-simulated {float(m.cost[0])!r}); the "
                  "stored rows were changed, or come from other kernels", highlight=False,
                  soft_wrap=True)
        raise typer.Exit(EXIT_CHECK_FAILED)


def grid_point(study: Study, study_file: Path, at: Sequence[str]) -> GridPoint:
    """The grid point ``--at KEY=VALUE`` (repeatable) names: every swept key, with one of its
    values (a key swept over one value may be left out); the study's only point without a
    sweep. Refuses (exit 2) what names no grid point, in one line."""
    keys = study.grid_columns
    if not keys:
        if at:
            fail(f"--at {at[0]}: {study_file} has no [sweep]; drop --at")
        return study.grid_points()[0]
    chosen: dict[str, Any] = {}
    for item in at:
        key, sep, text = item.partition("=")
        key, text = key.strip(), text.strip()
        if not sep or not key or not text:
            fail(f"--at {item!r}: expected KEY=VALUE, e.g. --at {keys[0]}="
                 f"{value_text(study.sweep.values(keys[0])[0])}")
        if key == "plant_seed":
            fail(f"--at {item}: plant draws are not grid points; name one with --plant-seed "
                 f"{text}")
        if key not in keys:
            fail(f"--at {item}: {study_file} sweeps {', '.join(keys)}, not {key}")
        if key in chosen:
            fail(f"--at {item}: {key} is named twice; give each swept key once")
        values = study.sweep.values(key)
        match = [v for v in values if _same_value(v, text)]
        if not match:
            fail(f"--at {item}: {study_file} sweeps {key} over "
                 f"{', '.join(value_text(v) for v in values)}")
        chosen[key] = match[0]
    missing = [k for k in keys if k not in chosen and len(study.sweep.values(k)) > 1]
    if missing:
        fail(f"{study_file} sweeps {', '.join(keys)}: name the grid point with "
             + " ".join(f"--at {k}=VALUE" for k in missing) + " (e.g. "
             + " ".join(f"--at {k}={value_text(study.sweep.values(k)[0])}" for k in missing)
             + ")")
    chosen.update({k: study.sweep.values(k)[0] for k in keys if k not in chosen})
    return study.point(chosen)


def value_text(value: Any) -> str:
    """A swept value as ``--at`` reads it back (``5``, ``0.0005``; ``repr`` where ``g``
    would round it)."""
    if isinstance(value, float):
        short = f"{value:g}"
        return short if float(short) == value else repr(value)
    return str(value)


def _same_value(value: Any, text: str) -> bool:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return str(value) == text
    try:
        return float(text) == value
    except ValueError:
        return False


def _stored_cost(study: Study, point: GridPoint, results: Path, arch: str,
                 plant: int | None, seed: int) -> float | None:
    """The stored J of a run at ``point``, if its study's results hold it (and are of this
    study)."""
    folder = ResultsDir.of(results, study.name)
    try:
        manifest = storage.read_manifest(folder)
    except storage.DamagedManifest as exc:
        fail(str(exc))
    if manifest is None or manifest.get("hash") != study.hash:
        return None
    try:
        rows = storage.read_runs(folder, ["architecture", "plant_seed", "seed", "cost",
                                          *study.grid_columns]).to_pylist()
    except storage.StorageError as exc:
        fail(str(exc))
    for row in rows:
        if ((row["architecture"], row["plant_seed"], row["seed"]) == (arch, plant, seed)
                and all(row[key] == value for key, value in point.values)):
            return float(row["cost"])
    return None
