"""Writing the run pages: :func:`write_run_pages` re-simulates each run a report names
(:func:`~.named.named_runs`) with recording on, as ``mc trace`` does
(:func:`resnet_mc.pipeline.trace.resimulate`, in its grid point's study), checks it against
the stored row and writes ``runs/<name>.html`` (the figure embedded) and ``runs/<name>.svg``,
and ``runs.csv``, the table of the runs with a page (:func:`runs_frame`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path

import pandas as pd

from resnet_mc.kernels.vocabulary import GAIN_SINGULAR
from resnet_mc.pipeline import trace
from resnet_mc.pipeline.report.page.cells import write_csv
from resnet_mc.pipeline.report.runs.figure import run_figure, save_run_figure
from resnet_mc.pipeline.report.runs.named import NamedRun, NamedRuns, named_runs
from resnet_mc.pipeline.report.runs.page import (
    Resimulated,
    run_html,
    trace_command,
    value_text,
)
from resnet_mc.pipeline.report.selection import BestRun, labels
from resnet_mc.pipeline.study import Study

#: At most about this many samples a re-simulation records (every k-th step).
SAMPLES = 2000


def write_run_pages(study: Study, frame: pd.DataFrame, folder: Path, *,
                    rows: Sequence[BestRun] = (), results_root: Path | None = None,
                    status: Callable[[str], None] | None = None) -> list[Path]:
    """Write the page of every run the report of ``study`` names into ``folder/runs/``;
    return the paths written (pages and SVGs)."""
    named = named_runs(study, frame, rows)
    if not len(named):
        return []
    if status is not None:
        status(f"re-simulating the {len(named)} named runs for their pages")
    pages = [path for run in named
             for path in write_run_page(study, run, folder, results_root=results_root)]
    return [write_csv(runs_frame(study, named), folder / RUNS_CSV), *pages]


#: The table of the runs with a page, beside ``index.md``.
RUNS_CSV = "runs.csv"


def runs_frame(study: Study, named: NamedRuns) -> pd.DataFrame:
    """One row per run with a page: the grid columns, ``plant_seed``, ``architecture``,
    ``seed``, ``roles`` (``;``-joined), ``rank`` (by J, 1 the best), ``runs`` and ``page``
    (relative to the report folder): what a table's link can look up by role."""
    return pd.DataFrame([{**dict(r.point), "plant_seed": r.plant_seed,
                          "architecture": r.architecture, "seed": r.seed,
                          "roles": ";".join(r.roles), "rank": r.ranks[0], "runs": r.runs,
                          "page": r.page} for r in named],
                        columns=[*study.grid_columns, "plant_seed", "architecture", "seed",
                                 "roles", "rank", "runs", "page"]).astype(
                                     {"plant_seed": "Int64"})


def write_run_page(study: Study, run: NamedRun, folder: Path, *,
                   results_root: Path | None = None) -> list[Path]:
    """Re-simulate ``run`` and write its page and SVG under ``folder``."""
    point = study.point(dict(run.point)) if run.point else study.grid_points()[0]
    here = point.study
    steps = int(run.row.get("steps") or here.simulation.n_steps)
    recording = trace.resimulate(here, run.architecture, run.seed, run.plant_seed,
                                 record_every=max(1, steps // SAMPLES), weights=None)
    m = recording.metrics
    metrics = {k: v[0].item() for k, v in m._asdict().items()}
    metrics["status"] = ("diverged" if m.diverged[0]
                         else "gain_singular" if m.plant_fault[0] == GAIN_SINGULAR
                         else "plant_nonfinite" if m.plant_fault[0] else "ok")
    stored_cost, stored_end = float(run.row["cost"]), float(run.row["t_end"])
    reproduced = (trace.same_cost(stored_cost, metrics["cost"])
                  and trace.same_cost(stored_end, metrics["t_end"])
                  and metrics["status"] == run.row["status"])
    label = labels(study)[run.architecture]
    where = ", ".join(([f"plant seed {run.plant_seed}"]
                       if len(study.plant.plant_seeds()) > 1 else [])
                      + [f"{k} = {value_text(v)}" for k, v in run.point])
    diverged_at = None if metrics["status"] == "ok" else float(metrics["t_end"])
    fig = run_figure(recording, f"{label}, seed {run.seed}" + (f", {where}" if where else ""),
                     here.simulation.t_final, diverged_at)
    page = folder / run.page
    svg = page.with_suffix(".svg")
    png = save_run_figure(fig, svg)
    page.write_text(run_html(
        study, run, label, command=trace_command(study, run, results_root), png=png,
        svg_name=svg.name, resimulated=Resimulated(metrics, reproduced),
        seeds=_seeds(here, run), settings=_settings(here, run), where=where),
        encoding="utf-8")
    return [page, svg]


def _seeds(study: Study, run: NamedRun) -> list[tuple[str, str]]:
    plant = study.plant
    if run.plant_seed is None:
        source = plant.file or (plant.drift.path if plant.drift else "the study file")
        plant_line = f"none: the plant is {source}, fixed by the study file"
    else:
        plant_line = (f"{run.plant_seed}: SeedSequence({run.plant_seed}, spawn_key=(0,)) "
                      "draws the plant")
    d = study.disturbance
    noisy = d.kind == "white" or d.measurement_noise > 0
    return [
        ("initial weights", f"{run.seed}: SeedSequence({run.seed}, spawn_key=(1,)).uniform("
                            f"-{study.monte_carlo.weight_init:g}, "
                            f"{study.monte_carlo.weight_init:g}, P)"),
        ("plant", plant_line),
        ("disturbance and measurement noise",
         f"{run.seed}: SeedSequence({run.seed}, spawn_key=(2,))" if noisy
         else "none: the study has no disturbance noise or measurement noise"),
    ]


def _settings(study: Study, run: NamedRun) -> list[tuple[str, str]]:
    arch = study.architecture(run.architecture)
    out = [("architecture", f"{arch.name} (kind {arch.kind})")]
    out += [(f"network {k}", str(v)) for k, v in arch.layout_args().items()]
    out += [(f"controller {k}", _text(v)) for k, v in asdict(arch.controller).items()]
    out += [(f"swept {k}", value_text(v)) for k, v in run.point]
    sim, cost = study.simulation, study.cost
    out += [("simulation dt", _text(sim.dt)), ("simulation t_final", _text(sim.t_final)),
            ("cost q", _text(cost.q)), ("cost r", _text(cost.r)),
            ("monte_carlo weight_init", _text(study.monte_carlo.weight_init)),
            ("plant n", str(study.plant.n))]
    return out


def _text(value: object) -> str:
    if isinstance(value, float):
        return "+inf" if value == math.inf else f"{value:g}"
    return str(value)


__all__ = ["RUNS_CSV", "NamedRuns", "named_runs", "runs_frame", "write_run_page",
           "write_run_pages"]
