"""The ``mc`` command line: ``mc run``, ``mc status``, ``mc report`` and ``mc trace`` STUDY.

Errors a user can cause (a bad study file, a bad option, a results folder that belongs to
another version of the study) print one message and exit with status 2, writing nothing.
An interrupted run (Ctrl-C, SIGTERM) keeps every finished batch and exits with status 130.
A run stopped by a worker process lost under a batch keeps every finished batch and exits 1.
A report whose re-simulated runs do not reproduce the stored J is written but exits with 1;
``mc trace`` of a run whose stored J it does not reproduce writes the trace and exits with 1.
"""

from __future__ import annotations

import signal
from pathlib import Path
from typing import Annotated, NoReturn

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from resnet_mc.pipeline import backends, progress, runner, storage
from resnet_mc.pipeline import report as reporting
from resnet_mc.pipeline import trace as tracing
from resnet_mc.pipeline.storage import ResultsDir
from resnet_mc.pipeline.study import Study, StudyError, load_study

EXIT_CHECK_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
EXIT_WORKER_LOST = 1

app = typer.Typer(
    help="Monte Carlo studies of Lyapunov-based ResNet adaptive control.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_show_locals=False,
)
out = Console()
err = Console(stderr=True)

StudyArg = Annotated[Path, typer.Argument(help="Study file (TOML), e.g. studies/smoke.toml.",
                                          show_default=False)]
ResultsOpt = Annotated[Path, typer.Option("--results", help="Results root; the study's runs "
                                          "go to RESULTS/<study name>/runs.")]


def _fail(message: str) -> NoReturn:
    err.print(f"[bold red]error:[/] {escape(message)}", highlight=False, soft_wrap=True)
    raise typer.Exit(EXIT_USAGE)


def _load(path: Path) -> Study:
    try:
        return load_study(path)
    except StudyError as exc:
        _fail(str(exc))


def _parse_seeds(text: str) -> tuple[int, int]:
    first, sep, last = text.partition(":")
    try:
        if not sep:
            raise ValueError
        return int(first), int(last)
    except ValueError:
        _fail(f"--seeds {text!r}: expected A:B (seeds A to B-1), e.g. --seeds 0:100")


def _results_folder(results: Path, study: Study) -> ResultsDir:
    """The study's folder under ``--results``; refused where a file stands in its path."""
    folder = ResultsDir.of(results, study.name)
    for path in (folder.root, *folder.root.parents):
        if path.exists():
            if not path.is_dir():
                where = "" if path == results else f" {path}"
                _fail(f"--results {results}:{where} is a file; expected a folder (made if "
                      "missing)")
            break
    return folder


def _worker_lost(exc: BaseException) -> NoReturn:
    err.print(f"[bold red]error:[/] a worker process was lost under a batch "
              f"({type(exc).__name__}: {escape(str(exc))}). Every batch written before is "
              "kept; run the same command again to run the rest.",
              highlight=False, soft_wrap=True)
    raise typer.Exit(EXIT_WORKER_LOST)


def _interrupt_on_sigterm() -> None:
    def handler(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)


@app.command()
def run(
    study_file: StudyArg,
    jobs: Annotated[int | None, typer.Option("--jobs", "-j", min=1, max=4096,
                                             show_default="all cores",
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
    backend: Annotated[str, typer.Option("--backend", metavar="|".join(backends.BACKENDS),
                                         help="Where the batches run: local processes (loky), "
                                              "a Dask or a Ray cluster.")] = "loky",
    scheduler: Annotated[str | None, typer.Option(
        "--scheduler", metavar="ADDRESS", show_default="a local cluster",
        help="Running Dask scheduler to use, e.g. tcp://host:8786 (--backend dask).")] = None,
    ray_address: Annotated[str | None, typer.Option(
        "--ray-address", metavar="ADDRESS", show_default="a local instance",
        help="Running Ray cluster to use, e.g. host:6379 (--backend ray).")] = None,
) -> None:
    """Run every missing (architecture, seed) pair of a study; resumes where it stopped."""
    study = _load(study_file)
    first, last = _parse_seeds(seeds) if seeds is not None else (None, None)
    try:
        seed_range = runner.select_seeds(study, first, last)
    except ValueError as exc:
        _fail(str(exc))
    names = [a.name for a in study.architectures]
    for name in arch or []:
        if name not in names:
            _fail(f"--arch {name!r}: {study_file} has no such architecture; "
                  f"it has {', '.join(names)}")
    selected = list(dict.fromkeys(arch)) if arch else names
    folder = _results_folder(results, study)
    _interrupt_on_sigterm()
    reporter = None if quiet else progress.RichReporter(study.name, err)
    try:
        with backends.use_backend(backend, jobs=jobs, scheduler=scheduler,
                                  ray_address=ray_address) as workers:
            if not quiet:
                err.print(f"{study.name}: {workers.description}", highlight=False,
                          markup=False, soft_wrap=True)
            try:
                summary = runner.run_study(study, folder, jobs=workers.count, seeds=seed_range,
                                           architectures=selected, batch_size=batch_size,
                                           force_new=force_new, repair=repair,
                                           reporter=reporter)
            except workers.lost as exc:
                _worker_lost(exc)
    except (backends.BackendError, storage.StorageError) as exc:
        _fail(str(exc))
    except KeyboardInterrupt:  # while a cluster starts or stops: nothing was lost
        err.print("interrupted", highlight=False, markup=False)
        raise typer.Exit(EXIT_INTERRUPTED) from None
    if summary.moved_aside:
        out.print(f"moved the old runs aside to {summary.moved_aside}", markup=False)
    if summary.quarantined:
        moved = summary.quarantined
        out.print(f"moved {len(moved.damage)} damaged batch file(s) to {moved.folder} "
                  "(README.txt there says why):", highlight=False, markup=False, soft_wrap=True)
        for item in moved.damage:
            out.print(f"  {item.path.relative_to(folder.root)}: {item.what}", highlight=False,
                      markup=False, soft_wrap=True)
    if summary.new_grid_points:
        out.print(f"{study.path} has {summary.new_grid_points} grid point(s) more than the "
                  f"runs stored in {folder.root}; running them, resuming the others",
                  highlight=False, markup=False, soft_wrap=True)
    rate = summary.runs / summary.wall_s if summary.wall_s > 0 else 0.0
    line = (f"{study.name}: {summary.runs} runs ({summary.diverged} diverged) in "
            f"{summary.wall_s:.1f} s, {rate:.1f} runs/s; {summary.stored_before} of "
            f"{summary.selected} were already stored; results in {folder.runs}")
    if summary.interrupted:
        err.print(f"interrupted — {line}. Run the same command again to resume.",
                  highlight=False, markup=False, soft_wrap=True)
        raise typer.Exit(EXIT_INTERRUPTED)
    out.print(line, highlight=False, markup=False, soft_wrap=True)


@app.command()
def status(study_file: StudyArg, results: ResultsOpt = Path("results")) -> None:
    """Runs done / diverged / missing per grid point (of a sweep) and architecture."""
    study = _load(study_file)
    folder = _results_folder(results, study)
    writer = storage.running_writer(folder)
    try:
        storage.check_study(folder, study, batches=False)  # study_status reads them, checked
        counts = progress.study_status(study, folder)
    except storage.StorageError as exc:
        _fail(str(exc))
    table = Table(title=f"{study.name} ({study.hash}) in {folder.root}")
    for column in (*study.grid_columns, "architecture", "done", "diverged", "missing", "total"):
        table.add_column(column, justify="right" if column in ("done", "diverged", "missing",
                                                               "total") else "left")
    for row in counts:
        values = [f"{v:g}" if isinstance(v, float) else str(v) for _, v in row.grid_point]
        table.add_row(*values, row.architecture, str(row.done), str(row.diverged),
                      str(row.missing), str(row.total))
    out.print(table)
    if writer is not None:
        out.print(f"{study.name} is still running: mc run ({writer}) is writing to "
                  f"{folder.root}; these counts are of the batches finished so far",
                  highlight=False, markup=False, soft_wrap=True)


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
    study = _load(study_file)
    _results_folder(results, study)
    try:
        with err.status("report", spinner="dots") as spinner:
            made = reporting.build_report(
                study, results, weights_from=weights_from,
                status=lambda line: spinner.update(f"{study.name}: {line}"))
    except reporting.ReportError as exc:
        _fail(str(exc))
    # Table I needs about 85 columns; a pipe or a log gets them rather than 80.
    console = out if out.is_terminal else Console(width=max(out.width, 100))
    console.print(reporting.rich_table1(made))
    for line in made.comparison:
        out.print(f"- {line}", highlight=False, markup=False, soft_wrap=True)
    for note in made.notes:
        err.print(f"note: {note}", highlight=False, markup=False, soft_wrap=True)
    failed = [c for c in made.checks if not c.passed]
    for check in failed:
        err.print(f"[bold red]check failed:[/] {escape(check.what)}: stored {check.quantity} "
                  f"{check.stored!r}, re-simulated {check.resimulated!r}", highlight=False,
                  soft_wrap=True)
    out.print(f"report: {made.html} (index.md beside it; {len(made.files)} files in "
              f"{made.folder})",
              highlight=False, markup=False, soft_wrap=True)
    if failed:
        raise typer.Exit(EXIT_CHECK_FAILED)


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
    output: Annotated[Path | None, typer.Option(
        "--output", "-o", metavar="FILE.parquet",
        show_default="RESULTS/<study>/traces/<arch>-seed<S>.parquet",
        help="Where to write the time series.")] = None,
    results: ResultsOpt = Path("results"),
    record_every: Annotated[int, typer.Option("--every", metavar="K", min=1,
                                              help="Record every K-th step.")] = 1,
    weights: Annotated[str, typer.Option(
        "--weights", metavar="N|all",
        help="Weight estimates to record, spread evenly over the network.")] = str(
        tracing.DEFAULT_WEIGHTS),
) -> None:
    """Re-simulate one run with recording on; write its time series as Parquet."""
    study = _load(study_file)
    names = [a.name for a in study.architectures]
    if arch not in names:
        _fail(f"--arch {arch!r}: {study_file} has no such architecture; it has "
              f"{', '.join(names)}")
    seeds = study.monte_carlo.seed_range()
    if seed not in seeds:
        _fail(f"--seed {seed}: {study_file} has Monte Carlo seeds {seeds.start} to "
              f"{seeds.stop - 1}")
    if weights != "all" and not weights.isdecimal():
        _fail(f"--weights {weights!r}: expected a count of weights (e.g. 10) or all")
    if study.grid_columns:
        _fail(f"{study_file} sweeps {', '.join(study.grid_columns)}: mc trace does not "
              "re-simulate one grid point of a sweep yet; write that point as a study "
              "without [sweep] and trace it")
    steps = study.simulation.n_steps
    if record_every > steps:
        _fail(f"--every {record_every}: {study_file} runs {steps} steps; expected 1 to {steps}")
    if output is not None and output.is_dir():
        _fail(f"--output {output}: is a folder; expected a file, e.g. -o trace.parquet")
    _results_folder(results, study)
    try:
        plant = tracing.check_plant_seed(study, plant_seed)
    except tracing.TraceError as exc:
        _fail(str(exc))
    stored = _stored_cost(study, results, arch, plant, seed)  # refuses a damaged folder first
    recording = tracing.resimulate(study, arch, seed, plant, record_every=record_every,
                                   weights=None if weights == "all" else int(weights))
    if output is None:
        suffix = "" if plant_seed is None else f"-plant{plant}"
        output = ResultsDir.of(results, study.name).root / "traces" / \
            f"{arch}-seed{seed}{suffix}.parquet"
    table = tracing.trace_table(study, arch, seed, plant, recording)
    try:
        tracing.write_trace(table, output)
    except OSError as exc:
        _fail(f"cannot write {output}: {exc}")
    m = recording.metrics
    status = (f"diverged at t = {m.t_end[0]:.4g} s" if m.diverged[0]
              else f"J = {m.cost[0]:.6g}, ‖e_rms‖ = {m.e_rms[0]:.4g}")
    same = stored is None or tracing.same_cost(stored, float(m.cost[0]))
    if stored is not None:
        status += "; equals the stored run" if same else f"; stored J was {stored!r}"
    out.print(f"{study.name} {arch} seed {seed}: {status}; {table.num_rows} steps x "
              f"{table.num_columns} columns -> {output}", highlight=False, markup=False,
              soft_wrap=True)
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
        _fail(str(exc))
    if manifest is None or manifest.get("hash") != study.hash:
        return None
    try:
        rows = storage.read_runs(folder, ["architecture", "plant_seed", "seed",
                                          "cost"]).to_pylist()
    except storage.StorageError as exc:
        _fail(str(exc))
    for row in rows:
        if (row["architecture"], row["plant_seed"], row["seed"]) == (arch, plant, seed):
            return float(row["cost"])
    return None
