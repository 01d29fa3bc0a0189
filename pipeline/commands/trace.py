"""``mc trace STUDY --arch NAME --seed S``: re-simulate one run, write its time series.

Checks the run is one of the study's, re-simulates it with recording on
(:func:`resnet_mc.pipeline.trace.resimulate`), writes the Parquet file and says whether it
reproduced the stored J, if the run is stored (exit 1 if not).
"""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape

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
from resnet_mc.pipeline.study import Study


def trace(study_file: Path, *, arch: str, seed: int, plant_seed: int | None,
          output: Path | None, results: Path, record_every: int, weights: str) -> None:
    """The body of ``mc trace``; the options are those of :func:`resnet_mc.pipeline.cli.trace`."""
    study = load(study_file)
    check_architecture(arch, study, study_file)
    seeds = study.monte_carlo.seed_range()
    if seed not in seeds:
        fail(f"--seed {seed}: {study_file} has Monte Carlo seeds {seeds.start} to "
             f"{seeds.stop - 1}")
    if weights != "all" and not weights.isdecimal():
        fail(f"--weights {weights!r}: expected a count of weights (e.g. 10) or all")
    if study.grid_columns:
        fail(f"{study_file} sweeps {', '.join(study.grid_columns)}: mc trace does not "
             "re-simulate one grid point of a sweep yet; write that point as a study "
             "without [sweep] and trace it")
    steps = study.simulation.n_steps
    if record_every > steps:
        fail(f"--every {record_every}: {study_file} runs {steps} steps; expected 1 to {steps}")
    if output is not None and output.is_dir():
        fail(f"--output {output}: is a folder; expected a file, e.g. -o trace.parquet")
    results_folder(results, study)
    try:
        plant = tracing.check_plant_seed(study, plant_seed)
    except tracing.TraceError as exc:
        fail(str(exc))
    stored = _stored_cost(study, results, arch, plant, seed)  # refuses a damaged folder first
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
        output = ResultsDir.of(results, study.name).root / "traces" / \
            f"{arch}-seed{seed}{suffix}.parquet"
    table = tracing.trace_table(study, arch, seed, plant, recording)
    try:
        tracing.write_trace(table, output)
    except OSError as exc:
        fail(f"cannot write {output}: {exc}")
    m = recording.metrics
    status = (f"diverged at t = {m.t_end[0]:.4g} s" if m.diverged[0]
              else f"stopped at t = {m.t_end[0]:.4g} s: the plant returned a non-finite f(x) "
                   "(plant_nonfinite)" if m.plant_fault[0]
              else f"J = {m.cost[0]:.6g}, ‖e_rms‖ = {m.e_rms[0]:.4g}")
    same = stored is None or tracing.same_cost(stored, float(m.cost[0]))
    if stored is not None:
        status += "; equals the stored run" if same else f"; stored J was {stored!r}"
    say(f"{study.name} {arch} seed {seed}: {status}; {table.num_rows} steps x "
        f"{table.num_columns} columns -> {output}")
    if not same:
        err.print(f"[bold red]check failed:[/] {escape(arch)} seed {seed}: the stored J "
                  f"{stored!r} is not reproduced (re-simulated {float(m.cost[0])!r}); the "
                  "stored rows were changed, or come from other kernels", highlight=False,
                  soft_wrap=True)
        raise typer.Exit(EXIT_CHECK_FAILED)


def _stored_cost(study: Study, results: Path, arch: str, plant: int | None,
                 seed: int) -> float | None:
    """The stored J of a run, if its study's results hold it (and are of this study)."""
    folder = ResultsDir.of(results, study.name)
    try:
        manifest = storage.read_manifest(folder)
    except storage.DamagedManifest as exc:
        fail(str(exc))
    if manifest is None or manifest.get("hash") != study.hash:
        return None
    try:
        rows = storage.read_runs(folder, ["architecture", "plant_seed", "seed",
                                          "cost"]).to_pylist()
    except storage.StorageError as exc:
        fail(str(exc))
    for row in rows:
        if (row["architecture"], row["plant_seed"], row["seed"]) == (arch, plant, seed):
            return float(row["cost"])
    return None
