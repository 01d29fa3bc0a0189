"""The ``mc`` command line: ``mc run``, ``status``, ``report``, ``trace``, ``compact``, ``query``,
``warm``.

This module declares the commands and their options only; each command's body lives in
:mod:`resnet_mc.pipeline.commands` and is imported when that command runs, so that
``mc --help`` (and shell completion) answers at once, without Numba, pandas or matplotlib.

Errors a user can cause (a bad study file, a bad option, a results folder that belongs to
another version of the study or cannot be written) print one message and exit with status 2,
writing nothing. An interrupted run (Ctrl-C, SIGTERM) keeps every finished batch and exits
with status 130. A run stopped by a worker process lost under a batch, or by a batch file it
could not write (a full disk), keeps every finished batch and exits 1. A report whose
re-simulated runs do not reproduce the stored J is written but exits with 1; ``mc trace`` of
a run whose stored J it does not reproduce writes the trace and exits with 1.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated

import typer

from resnet_mc.pipeline.backends import BACKENDS

#: The variable ``mc run`` sets to 1 for itself (and what it starts) unless the user set it.
PARENT_BLAS_THREADS = "OPENBLAS_NUM_THREADS"

#: ``mc trace --weights`` by default: :data:`resnet_mc.pipeline.trace.DEFAULT_WEIGHTS` (a
#: test checks they agree; that module loads the kernels, so it is not imported here).
TRACE_WEIGHTS = "10"

app = typer.Typer(
    help="Monte Carlo studies of Lyapunov-based ResNet adaptive control.",
    no_args_is_help=True,
    add_completion=True,
    pretty_exceptions_show_locals=False,
)

StudyArg = Annotated[Path, typer.Argument(help="Study file (TOML), e.g. studies/smoke.toml.",
                                          show_default=False)]
ResultsOpt = Annotated[Path, typer.Option("--results", help="Results root; the study's runs "
                                          "go to RESULTS/<study name>/runs.")]


@app.command()
def run(
    study_file: StudyArg,
    jobs: Annotated[int | None, typer.Option("--jobs", "-j", min=1, max=4096,
                                             show_default="all cores; none for a small study",
                                             help="Worker processes.")] = None,
    seeds: Annotated[str | None, typer.Option("--seeds", metavar="A:B",
                                              help="Run only seeds A..B-1 of the study.")] = None,
    arch: Annotated[list[str] | None, typer.Option("--arch", metavar="NAME",
                                                   help="Run only this architecture "
                                                        "(repeatable).")] = None,
    results: ResultsOpt = Path("results"),
    batch_size: Annotated[int | None, typer.Option("--batch-size", min=1,
                                                   show_default="automatic",
                                                   help="Seeds per batch (per file).")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
    force_new: Annotated[bool, typer.Option("--force-new", help="If the results folder holds "
                                            "runs of a changed study, move them aside to "
                                            "RESULTS/<study>/superseded/ and start afresh.")]
    = False,
    repair: Annotated[bool, typer.Option("--repair", help="Move damaged batch files "
                                         "(unreadable, foreign, a run stored twice) to "
                                         "RESULTS/<study>/quarantine/ and run the seeds they "
                                         "leave missing.")] = False,
    compact: Annotated[bool, typer.Option("--compact/--no-compact", help="Once every run of "
                                          "an architecture is stored, rewrite its batch files "
                                          "into a few large ones (as mc compact does).")]
    = True,
    backend: Annotated[str, typer.Option("--backend", metavar="|".join(BACKENDS),
                                         help="Where the batches run: local processes (loky), "
                                              "a Dask or a Ray cluster.")] = "loky",
    scheduler: Annotated[str | None, typer.Option(
        "--scheduler", metavar="ADDRESS", show_default="a local cluster",
        help="Running Dask scheduler to use, e.g. tcp://host:8786 (--backend dask).")] = None,
    ray_address: Annotated[str | None, typer.Option(
        "--ray-address", metavar="ADDRESS", show_default="a local instance",
        help="Running Ray cluster to use, e.g. host:6379 (--backend ray).")] = None,
    part: Annotated[str | None, typer.Option(
        "--part", metavar="K/N", show_default=False,
        help="Run only part K of N (0 <= K < N) of the study's runs, beside the other parts "
             "on the same --results folder (a Slurm array: docs/clusters.md).")] = None,
) -> None:
    """Run every missing (architecture, seed) pair of a study; resumes where it stopped."""
    # Before numpy's import: OpenBLAS starts a thread per core there, each spinning ≈ 0.1 CPU-s
    # on the cores the starting workers need, and this process does no linear algebra. A
    # count the user set is kept.
    os.environ.setdefault(PARENT_BLAS_THREADS, "1")
    from resnet_mc.pipeline.commands.run import run as command

    command(study_file, jobs=jobs, seeds=seeds, arch=arch, results=results,
            batch_size=batch_size, quiet=quiet, force_new=force_new, repair=repair,
            compact=compact, backend=backend, scheduler=scheduler, ray_address=ray_address,
            part=part)


@app.command()
def status(study_file: StudyArg, results: ResultsOpt = Path("results")) -> None:
    """Runs done / diverged / missing per grid point (of a sweep) and architecture."""
    from resnet_mc.pipeline.commands.status import status as command

    command(study_file, results=results)


@app.command()
def report(
    study_file: StudyArg,
    results: ResultsOpt = Path("results"),
    weights_from: Annotated[str | None, typer.Option(
        "--weights-from", metavar="STUDY",
        help="Re-run the best ResNet initial weights of this study (a file, or the name of a "
             "study stored under --results) under STUDY's settings, for figure 4 (default: "
             "as the paper does, from the reference data, e.g. paper-table1 for paper-emod)."
    )] = None,
) -> None:
    """Table I, figures, index.md and index.html from a study's stored runs.

    For a swept study, the sensitivity report (per grid point and plant draw).
    """
    from resnet_mc.pipeline.commands.report import report as command

    command(study_file, results=results, weights_from=weights_from)


@app.command()
def compare(
    study_a: Annotated[Path, typer.Argument(metavar="A", show_default=False,
                                            help="Study file (TOML) of study A, the base.")],
    study_b: Annotated[Path, typer.Argument(metavar="B", show_default=False,
                                            help="Study file (TOML) of study B, compared "
                                                 "with A (B − A).")],
    output: Annotated[Path | None, typer.Option(
        "--output", "-o", metavar="FOLDER", show_default="RESULTS/compare/<A>-vs-<B>",
        help="Where to write the comparison (a new or empty folder, or an earlier "
             "comparison, which it replaces).")] = None,
    results: ResultsOpt = Path("results"),
) -> None:
    """Two studies' shared architectures side by side: medians, differences, P(lower).

    Writes index.md, index.html, comparison.csv, settings.csv and claims.json.
    """
    from resnet_mc.pipeline.commands.compare import compare as command

    command(study_a, study_b, output=output, results=results)


@app.command()
def trace(
    study_file: StudyArg,
    arch: Annotated[str, typer.Option("--arch", metavar="NAME", show_default=False,
                                      help="Architecture of the study.")],
    seed: Annotated[int, typer.Option("--seed", metavar="S", min=0, show_default=False,
                                      help="Monte Carlo seed (initial weights).")],
    plant_seed: Annotated[int | None, typer.Option(
        "--plant-seed", metavar="P", min=0, show_default="the study's plant",
        help="Plant seed (needed when the study has several).")] = None,
    at: Annotated[list[str] | None, typer.Option(
        "--at", metavar="KEY=VALUE", show_default=False,
        help="Grid point of a swept study: each swept setting's value (repeatable).")] = None,
    output: Annotated[Path | None, typer.Option(
        "--output", "-o", metavar="FILE.parquet",
        show_default="RESULTS/<study>/traces/<arch>-seed<S>.parquet",
        help="Where to write the time series.")] = None,
    results: ResultsOpt = Path("results"),
    record_every: Annotated[int, typer.Option("--every", metavar="K", min=1,
                                              help="Record every K-th step.")] = 1,
    weights: Annotated[str, typer.Option(
        "--weights", metavar="N|all",
        help="Weight estimates to record, spread evenly over the network.")] = TRACE_WEIGHTS,
) -> None:
    """Re-simulate one run with recording on; write its time series as Parquet."""
    from resnet_mc.pipeline.commands.trace import trace as command

    command(study_file, arch=arch, seed=seed, plant_seed=plant_seed, output=output,
            results=results, record_every=record_every, weights=weights, at=at or ())


@app.command()
def compact(study_file: StudyArg, results: ResultsOpt = Path("results")) -> None:
    """Rewrite a study's batch files into few large ones (rows unchanged; safe to kill)."""
    from resnet_mc.pipeline.commands.compact import compact as command

    command(study_file, results=results)


@app.command()
def query(
    study_file: StudyArg,
    sql: Annotated[str, typer.Argument(metavar="SQL", show_default=False,
                                       help="One read-only DuckDB query on the tables runs "
                                            "and study, e.g. \"SELECT architecture, "
                                            "median(cost) FROM runs GROUP BY 1\".")],
    output: Annotated[Path | None, typer.Option(
        "--output", "-o", metavar="FILE.csv|FILE.parquet", show_default="print a table",
        help="Write the whole result to this file.")] = None,
    results: ResultsOpt = Path("results"),
) -> None:
    """SQL over a study's stored runs (DuckDB), printed as a table or written to a file."""
    from resnet_mc.pipeline.commands.query import query as command

    command(study_file, sql, output=output, results=results)


@app.command()
def warm(
    study_files: Annotated[list[Path] | None, typer.Argument(
        metavar="STUDY", show_default=False,
        help="Study files (TOML); default: the paper's studies (studies/paper-table1.toml, "
             "sensitivity, paper-emod, robustness, ablation, init-scale, authors-code) "
             "and the README's first look, studies/smoke.toml.")]
    = None,
    jobs: Annotated[int | None, typer.Option("--jobs", "-j", min=1, max=4096,
                                             show_default="all cores",
                                             help="Processes compiling distinct kernels.")]
    = None,
) -> None:
    """Compile the kernels the studies' mc run, report and trace call, into Numba's cache.

    Kernels already in the cache are loaded, not compiled; make venv runs it.
    """
    from resnet_mc.pipeline.commands.warm import warm as command

    command(study_files, jobs=jobs)
