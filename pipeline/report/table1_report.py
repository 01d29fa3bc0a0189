"""The report stage (``mc report``): from a study's stored runs to a shareable folder.

:func:`build_report` computes Table I, the distributions and the comparisons
(:mod:`~resnet_mc.pipeline.tables`), re-simulates the runs the figures show with recording
on (:mod:`~resnet_mc.pipeline.trace`), checking that each reproduces its stored J, draws the
figures (:mod:`~resnet_mc.pipeline.figures`) and writes everything, with an ``index.md``
that links it all, into ``<results>/<study>/report/``. A study with a ``[sweep]`` gets the
sensitivity report instead (:mod:`~resnet_mc.pipeline.sensitivity`): the same statistics
per grid point and plant draw, and figures against each swept setting.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pandas as pd
from rich import box
from rich.table import Table

from resnet_mc.kernels import Trace
from resnet_mc.pipeline import storage, trace
from resnet_mc.pipeline.report import figures
from resnet_mc.pipeline.report import sweep as sensitivity
from resnet_mc.pipeline.report.metrics import (
    BEST_OF_N_NOTE,
    METRIC_NAMES,
    PAPER_METRICS,
    TABLE_METRICS,
)
from resnet_mc.pipeline.report.reference import Reference, load_reference, paper_claim
from resnet_mc.pipeline.report.render import (
    fmt,
    has_paper,
    robustness_markdown,
    summary_markdown,
    table1_frame,
    table1_markdown,
    table1_tex,
    write_csv,
)
from resnet_mc.pipeline.report.selection import BestRun, labels, plant_keys, read_frame, table1
from resnet_mc.pipeline.report.sentences import comparison_lines, robustness_lines
from resnet_mc.pipeline.report.statistics import (
    comparison_pair,
    distribution_summary,
    improvements,
    robustness,
    versus,
)
from resnet_mc.pipeline.report.sweep_claim import claim_lines
from resnet_mc.pipeline.report.sweep_figures import SweepLine, SweepPanel, sweep_figure
from resnet_mc.pipeline.report.sweep_markdown import sensitivity_markdown, spread_markdown
from resnet_mc.pipeline.storage import ResultsDir
from resnet_mc.pipeline.study import Architecture, Study, StudyError, load_study, parse_study


class ReportError(ValueError):
    """A report that cannot be made as asked; ``str()`` is the user's message."""


# ------------------------------------------------------------------------------------------
# the report
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Check:
    """A re-simulated run's J (or, for a diverged run, its time of divergence) against the
    stored value."""

    what: str
    stored: float
    resimulated: float
    quantity: str = "J"

    @property
    def relative_difference(self) -> float:
        return trace.relative_difference(self.stored, self.resimulated)

    @property
    def passed(self) -> bool:
        return trace.same_cost(self.stored, self.resimulated)


@dataclass(frozen=True)
class FigureRun:
    """A run re-simulated for the figures: an architecture's best-J run or, when every run
    diverged, its longest-lasting run (ties: lowest seed), with ``diverged_at`` set."""

    architecture: str
    seed: int
    trace: Trace
    diverged_at: float | None = None


def figure_run(study: Study, frame: pd.DataFrame, row: BestRun) -> tuple[FigureRun, Check] | None:
    """Re-simulate the run that represents ``row`` in the figures, and check it.

    None when the architecture has no stored run on that plant.
    """
    plant = row.plant_seed
    if row.seed is not None:
        tr = trace.resimulate(study, row.architecture, row.seed, plant)
        return (FigureRun(row.architecture, row.seed, tr),
                Check(_what(row.architecture, row.seed, plant), row.cost,
                      float(tr.metrics.cost[0])))
    runs = frame[(frame["architecture"] == row.architecture)
                 & (plant_keys(frame) == (-1 if plant is None else plant))]
    if not len(runs):
        return None
    longest = runs.sort_values(["t_end", "seed"], ascending=[False, True],
                               kind="mergesort").iloc[0]
    seed = int(longest["seed"])
    tr = trace.resimulate(study, row.architecture, seed, plant)
    t_end = float(tr.metrics.t_end[0])
    return (FigureRun(row.architecture, seed, tr, diverged_at=t_end if tr.metrics.diverged[0]
                      else None),
            Check(_what(row.architecture, seed, plant) + " (its longest-lasting run)",
                  float(longest["t_end"]), t_end, quantity="time of divergence"))


def _what(architecture: str, seed: int, plant: int | None) -> str:
    return f"{architecture}, seed {seed}" + ("" if plant is None else f", plant seed {plant}")


@dataclass
class Report:
    """What :func:`build_report` made."""

    study: Study
    folder: Path
    rows: list[BestRun]
    comparison: list[str]
    checks: list[Check] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)
    robustness: tuple[pd.DataFrame, pd.DataFrame] | None = None
    #: A swept study's (table, improvement spread, divergence spread); see
    #: :mod:`~resnet_mc.pipeline.sensitivity`.
    sensitivity: tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame] | None = None

    @property
    def index(self) -> Path:
        return self.folder / "index.md"

    @property
    def checks_passed(self) -> bool:
        return all(c.passed for c in self.checks)


def companion_study(name_or_file: str, results_root: Path) -> tuple[Study, ResultsDir]:
    """Another study: a study file, or the name of a study stored under ``results_root``.

    Raises
    ------
    ReportError
        Neither a readable study file nor a stored study of that name.
    """
    path = Path(name_or_file)
    if path.suffix == ".toml" or path.is_file():
        try:
            other = load_study(path)
        except StudyError as exc:
            raise ReportError(str(exc)) from None
        return other, ResultsDir.of(results_root, other.name)
    folder = ResultsDir.of(results_root, name_or_file)
    manifest = storage.read_manifest(folder)
    if manifest is None:
        raise ReportError(f"no study {name_or_file!r} is stored under {results_root} "
                          f"(no {folder.manifest}); run it first, e.g. mc run "
                          f"studies/{name_or_file}.toml")
    source = manifest.get("source", "")
    try:
        other = parse_study(tomllib.loads(manifest["toml"]), file=str(folder.manifest),
                            text=manifest["toml"], base=Path(source).parent)
    except (StudyError, KeyError, tomllib.TOMLDecodeError) as exc:
        raise ReportError(f"cannot read the study stored in {folder.manifest}: {exc}") from None
    return other, folder


def _resnet_of(study: Study) -> Architecture | None:
    return next((a for a in study.architectures if a.kind == "resnet"), None)


def build_report(study: Study, results_root: Path, *, weights_from: str | None = None,
                 status: Callable[[str], None] | None = None) -> Report:
    """Write the report of ``study`` from its stored runs into ``<results>/<study>/report/``.

    Parameters
    ----------
    study : Study
    results_root : Path
        The results root (``--results``).
    weights_from : str, optional
        A study (file or stored name) whose best ResNet initial weights are re-run under
        this study's settings (figure 4; the paper does so for its e-modification run).
        Default: the reference file's ``weights_from`` for this study, if it is stored.
    status : callable, optional
        Called with a short line before each slow step (for a spinner).

    Raises
    ------
    ReportError
        Nothing stored; the folder belongs to another version of the study; an explicit
        ``weights_from`` that is not stored or does not fit.
    """
    say = status or (lambda line: None)
    results = ResultsDir.of(results_root, study.name)
    try:
        storage.check_study(results, study)
    except storage.StudyChanged as exc:
        raise ReportError(str(exc)) from None
    frame = read_frame(results)
    if frame.empty:
        raise ReportError(f"no runs of {study.name} are stored in {results.runs}; run them "
                          f"first: mc run {study.path or study.name}")
    if study.grid_columns:
        if weights_from is not None:
            raise ReportError(f"--weights-from: {study.path or study.name} sweeps "
                              f"{', '.join(study.grid_columns)}; its report (sensitivity) "
                              "re-runs no other study's weights")
        return _sensitivity_report(study, results, frame, say)
    reference = load_reference(study.name)
    folder = results.root / "report"
    folder.mkdir(parents=True, exist_ok=True)
    rows = table1(study, frame, reference)
    summary = distribution_summary(study, frame)
    notes = _coverage_notes(study, frame)
    plant = study.plant.plant_seeds()[0]
    report = Report(study, folder, rows, [], notes=notes)

    say("re-simulating the best runs")
    traces: dict[str, FigureRun] = {}
    for r in rows:
        if r.plant_seed != plant:
            continue
        made = figure_run(study, frame, r)
        if made is not None:
            traces[r.architecture], check = made
            report.checks.append(check)

    emod = _weights_from(study, results_root, frame, rows, reference, weights_from, report)
    if emod is not None:
        index = next(i for i, r in enumerate(rows) if r.architecture == emod[0].architecture
                     and r.plant_seed == plant) + 1
        rows.insert(index, emod[0])

    improvement = improvements(study, rows, summary, reference)
    report.comparison = comparison_lines(study, rows, summary, frame, reference, plant,
                                         improvement)
    if len(study.plant.plant_seeds()) > 1:
        report.robustness = robustness(study, rows, summary, improvement)
        report.comparison = robustness_lines(study, *report.robustness) + [
            f"Plant seed {plant} alone: {line}" for line in report.comparison]

    say("writing tables")
    files = report.files
    (folder / "table1.md").write_text(
        table1_markdown(study, rows, reference, improvement, report.comparison),
        encoding="utf-8")
    (folder / "table1.tex").write_text(table1_tex(study, rows), encoding="utf-8")
    files += [folder / "table1.md", write_csv(table1_frame(rows), folder / "table1.csv"),
              folder / "table1.tex"]
    (folder / "summary.md").write_text(summary_markdown(study, summary, improvement),
                                       encoding="utf-8")
    files += [folder / "summary.md", write_csv(summary, folder / "summary.csv")]
    if len(improvement):
        files.append(write_csv(improvement, folder / "improvement.csv"))
    if report.robustness is not None:
        archs, spread = report.robustness
        (folder / "robustness.md").write_text(
            robustness_markdown(study, archs, spread, robustness_lines(study, archs, spread)),
            encoding="utf-8")
        files += [folder / "robustness.md", write_csv(archs, folder / "robustness.csv"),
                  write_csv(spread, folder / "robustness_spread.csv")]

    say("drawing the figures")
    figure_list = _figures(study, rows, frame, traces, emod, reference, improvement, plant,
                           folder)
    files += [p for _, _, paths in figure_list for p in paths]
    report.index.write_text(_index(report, figure_list, frame, reference), encoding="utf-8")
    files.append(report.index)
    return report


def _coverage_notes(study: Study, frame: pd.DataFrame) -> list[str]:
    expected = len(study.monte_carlo.seed_range()) * len(study.plant.plant_seeds())
    counts = frame.groupby("architecture").size()
    got = {a.name: int(counts.get(a.name, 0)) for a in study.architectures}
    short = {name: n for name, n in got.items() if n < expected}
    if not short:
        return []
    if len(set(got.values())) == 1:
        stored = f"{next(iter(got.values()))} of {expected} runs per architecture are stored"
    else:
        stored = "; ".join(f"{name}: {n} of {expected} runs stored" for name, n in short.items())
    return [f"Partial study: {stored}; this report is of those (mc run completes the study)."]


def _weights_from(study: Study, results_root: Path, frame: pd.DataFrame,
                  rows: list[BestRun], reference: Reference, explicit: str | None,
                  report: Report) -> tuple[BestRun, Trace, str, int] | None:
    """Another study's best ResNet initial weights re-run under this study's settings.

    Returns the row for Table I, its trace, the other study's name and seed; None (with a
    note) when it does not apply.
    """
    name = explicit or reference.weights_from
    arch = _resnet_of(study)
    if name is None or arch is None:
        return None
    try:
        other, other_results = companion_study(name, results_root)
    except ReportError as exc:
        if explicit:
            raise
        report.notes.append(f"Figure 4 lacks the re-run of {name}'s best ResNet weights: {exc}")
        return None
    other_arch = next((a for a in other.architectures if a.name == arch.name),
                      _resnet_of(other))
    problem = None
    if other_arch is None:
        problem = f"{other.name} has no ResNet"
    elif (other.plant.n, other_arch.layout_args()) != (study.plant.n, arch.layout_args()):
        problem = (f"{other.name}'s {other_arch.name} is not the same network as "
                   f"{study.name}'s {arch.name}")
    other_frame = read_frame(other_results) if problem is None else None
    if problem is None and other_frame is not None:
        other_rows = table1(other, other_frame)
        candidates = [r for r in other_rows if r.architecture == other_arch.name
                      and r.seed is not None]
        if not candidates:
            problem = f"{other.name} has no finished {other_arch.name} run stored"
    if problem is not None:
        if explicit:
            raise ReportError(f"--weights-from {name}: {problem}")
        report.notes.append(f"Figure 4 lacks the re-run of {name}'s best ResNet weights: "
                            f"{problem}.")
        return None
    source = candidates[0]  # the other study's first plant
    plant = study.plant.plant_seeds()[0]
    if source.plant_seed != plant:
        report.notes.append(f"{other.name}'s best {other_arch.name} run is on plant seed "
                            f"{source.plant_seed}; its initial weights are re-run on "
                            f"{study.name}'s plant ({plant}).")
    seed, weight_init = source.seed, other.monte_carlo.weight_init
    tr = trace.resimulate(study, arch.name, seed, plant, weight_init=weight_init)
    m = {k: float(v[0]) for k, v in tr.metrics._asdict().items()}
    selection = f"{other.name}'s best initial weights"
    labels_ = labels(study)
    row = BestRun(arch.name, labels_[arch.name], arch.kind, plant, runs=1,
                  diverged=int(m["diverged"]), selection=selection, source="re-simulated",
                  paper=dict(reference.values.get(arch.name, {})))
    stored = frame[(frame["architecture"] == arch.name) & (frame["seed"] == seed)
                   & (plant_keys(frame) == (-1 if plant is None else plant))]
    same_weights = weight_init == study.monte_carlo.weight_init
    if len(stored) and same_weights:
        hit = stored.iloc[0]
        report.checks.append(Check(f"{arch.name}, seed {seed} ({selection})",
                                   float(hit["cost"]), m["cost"]))
        metrics = {k: float(hit[k]) for k in TABLE_METRICS}
        row = replace(row, source="stored", diverged=int(hit["status"] != "ok"))
    else:
        metrics = {k: m[k] for k in TABLE_METRICS}
    if row.diverged:
        row = replace(row, t_diverged_median=m["t_end"])
    else:
        row = replace(row, seed=seed, **metrics)
    return row, tr, other.name, seed


def _figures(study: Study, rows: Sequence[BestRun], frame: pd.DataFrame,
             traces: Mapping[str, FigureRun], emod: tuple[BestRun, Trace, str, int] | None,
             reference: Reference, improvement: pd.DataFrame, plant: int | None,
             folder: Path) -> list[tuple[str, str, list[Path]]]:
    """Draw every figure that applies; returns (stem, caption, paths) per figure."""
    made: list[tuple[str, str, list[Path]]] = []
    names = labels(study)
    styles = _styles(study)
    where = "" if len(study.plant.plant_seeds()) == 1 else f", plant seed {plant}"
    best = {r.architecture: r for r in rows if r.plant_seed == plant and r.selection == "best J"}

    t_final = study.simulation.t_final

    def series(name: str) -> figures.Series:
        run = traces[name]
        if run.diverged_at is None:
            return figures.Series(f"{names[name]} (seed {run.seed})", styles[name], run.trace)
        return figures.Series(f"{names[name]} (seed {run.seed}, the longest of its "
                              f"{best[name].runs} runs, all diverged)", styles[name], run.trace,
                              diverged_at=run.diverged_at)

    def add(stem: str, caption: str, fig) -> None:
        made.append((stem, caption, figures.save(fig, folder, stem)))

    how = ("best-J runs; an architecture whose every run diverged is shown by its "
           "longest-lasting run, up to its divergence (the y-axis fits the finished runs)")
    pair = comparison_pair(study)
    if pair is not None and all(n in traces for n in pair):
        add("fig1-errors",
            f"‖e(t)‖ and ‖f̃(t)‖ of the ResNet and the fully-connected DNN, {how} "
            "(the paper's error plots).",
            figures.errors_figure([series(n) for n in pair],
                                  f"Tracking and approximation errors{where}", t_final=t_final))
        shown = traces[pair[0]].trace
        add("fig2-weights",
            "Ten weight estimates of each network over time, spread evenly over its weights "
            f"(flat indices {', '.join(map(str, shown.weight_indices))} of "
            f"{trace.layout_of(study, study.architecture(pair[0])).n_weights}); {how} "
            "(the paper's weight plot).",
            figures.weights_figure([series(n) for n in pair], f"Weight estimates{where}",
                                   t_final=t_final))
    resnet = _resnet_of(study)
    shallow = [a.name for a in study.architectures if a.kind == "shallow"]
    drawn = [n for n in ([resnet.name] if resnet else []) + shallow if n in traces]
    if resnet is not None and shallow and len(drawn) > 1:
        add("fig3-shallow",
            f"‖e(t)‖ and ‖f̃(t)‖ of the ResNet and the shallow networks, {how}.",
            figures.errors_figure([series(n) for n in drawn],
                                  f"ResNet vs shallow networks{where}", t_final=t_final))
    if resnet is not None and (emod is not None
                               or resnet.controller.adaptation != "gradient"):
        bound_series, bounds = [], []
        t_half = study.simulation.t_final / 2
        if emod is not None:
            row, tr, other, seed = emod
            bound_series.append(figures.Series(
                f"{names[resnet.name]}, {other}'s best weights (seed {seed})",
                styles[resnet.name], tr))
            if row.seed is not None:
                bounds.append((row.e_tail_max, t_half,
                               f"max ‖e‖ for t ≥ T/2: {row.e_tail_max:.3f}",
                               figures.Style(styles[resnet.name].color, ":")))
        own = best[resnet.name]
        if resnet.name in traces and own.seed is not None:
            bound_series.append(figures.Series(
                f"{names[resnet.name]}, best J of {study.name} (seed {own.seed})",
                figures.SECOND_RUN, traces[resnet.name].trace))
            if emod is None or emod[0].seed != own.seed:
                bounds.append((own.e_tail_max, t_half,
                               f"max ‖e‖ for t ≥ T/2: {own.e_tail_max:.3f}",
                               figures.Style(figures.SECOND_RUN.color, ":")))
        if reference.ultimate_bound is not None:
            bounds.append((reference.ultimate_bound, 0.0,
                           f"paper's ultimate bound {reference.ultimate_bound:g}",
                           figures.Style("#000000", "--")))
        law = resnet.controller.adaptation
        if bound_series:
            add("fig4-emod",
                f"‖e(t)‖ and ‖f̃(t)‖ of the ResNet under {law} (σ_s = "
                f"{resnet.controller.sigma_s:g}, σ_θ = {resnet.controller.sigma_theta:g}, σ_e = "
                f"{resnet.controller.sigma_e:g}), with the ultimate bound marked"
                + (f": the initial weights of {emod[2]}'s best ResNet run re-run under these "
                   "settings (as the paper does) and this study's own best-J run."
                   if emod is not None else "."),
                figures.errors_figure(bound_series, f"ResNet with {law}{where}", bounds=bounds,
                                      t_final=t_final))
    groups = []
    plants = plant_keys(frame)
    key = -1 if plant is None else plant
    for arch in study.architectures:
        runs = frame[(frame["architecture"] == arch.name) & (plants == key)]
        if not len(runs):
            continue
        ok = runs["status"] == "ok"
        r = best[arch.name]
        groups.append(figures.Distribution(
            names[arch.name], styles[arch.name],
            np.where(ok, runs["cost"].to_numpy(dtype=float), np.inf),
            np.where(ok, runs["e_rms"].to_numpy(dtype=float), np.inf),
            r.cost if r.seed is not None else math.nan,
            r.e_rms if r.seed is not None else math.nan))
    add("fig5-distributions",
        "Empirical CDF of J and of ‖e_rms‖ over all runs of each architecture (a diverged "
        "run counts as +inf, so a curve ends at the share of runs that finished); ★ the "
        "best-J run, dotted line the median.",
        figures.distribution_figure(groups, f"Distribution over seeds{where}"))
    if len(study.plant.plant_seeds()) > 1 and len(improvement):
        seeds = study.plant.plant_seeds()
        panels = []
        for metric in ("e_rms", "f_tilde_rms"):
            groups = []
            for other, sel in improvement[improvement["metric"] == metric].groupby(
                    "versus", sort=False):
                per = {k: sel[sel["statistic"] == k].set_index("plant_seed")["improvement_pct"]
                       for k in ("best", "median")}
                groups.append(figures.PerPlant(
                    names[other], styles[other],
                    [per["best"].get(p, math.nan) for p in seeds],
                    [per["median"].get(p, math.nan) for p in seeds]))
            panels.append((f"{METRIC_NAMES[metric]} decrease, %", groups,
                           reference.improvement.get(metric)))
        add("fig6-robustness",
            "Decrease of ‖e_rms‖ and ‖f̃_rms‖ from each other network to the ResNet on each "
            "plant draw, at the best-J runs (filled) and at the median runs (open); a cross: "
            "no comparison on that plant (one of the two diverged in every run).",
            figures.robustness_figure(seeds, panels, "Decrease from each network to the "
                                                     "ResNet, per plant draw"))
    return made


def _styles(study: Study) -> dict[str, figures.Style]:
    ranks: dict[str, int] = {}
    styles = {}
    for arch in study.architectures:
        styles[arch.name] = figures.style_for(arch.kind, ranks.get(arch.kind, 0))
        ranks[arch.kind] = ranks.get(arch.kind, 0) + 1
    return styles


def _index(report: Report, figure_list: Sequence[tuple[str, str, list[Path]]],
           frame: pd.DataFrame, reference: Reference) -> str:
    study = report.study
    versions = sorted(set(frame["version"]))
    created = pd.to_datetime(frame["created_at"])
    multi = len(study.plant.plant_seeds()) > 1
    text = [f"# Report: {study.name}", "",
            study.description or "", "",
            f"- study hash `{study.hash}`, {len(frame)} runs stored "
            f"({int((frame['status'] != 'ok').sum())} diverged), written "
            f"{created.min():%Y-%m-%d %H:%M} to {created.max():%Y-%m-%d %H:%M} UTC",
            f"- runs made by resnet-mc {', '.join(versions)}",
            f"- report made by resnet-mc {storage.package_version()} on "
            f"{datetime.now(UTC):%Y-%m-%d %H:%M} UTC",
            ""]
    if report.notes:
        text += ["**Notes**", ""] + [f"- {n}" for n in report.notes] + [""]
    text += ["## Tables", "",
             "- [Table I](table1.md) ([CSV](table1.csv), [LaTeX](table1.tex)): "
             + ("best-J run per architecture and plant" if multi
                else "best-J run per architecture") + (", the paper's values beside ours"
                                                       if has_paper(report.rows) else ""),
             "- [Distributions](summary.md) ([CSV](summary.csv)): runs, diverged runs and "
             "percentiles of J, ‖e_rms‖, ‖f̃_rms‖ per architecture"]
    if (report.folder / "improvement.csv").exists():
        text.append("- [ResNet vs the other networks](improvement.csv): decrease of each norm at "
                    "the best-J and the median runs")
    if report.robustness is not None:
        text.append("- [Robustness over plant draws](robustness.md) "
                    "([CSV](robustness.csv), [spread](robustness_spread.csv))")
    text += ["", "## What the data support", ""]
    text += [f"- {line}" for line in report.comparison] + ["", f"_{BEST_OF_N_NOTE}_", ""]
    if not multi:
        text += ["## Table I", "", _md_table_only(report), ""]
    text += ["## Figures", ""]
    for stem, caption, paths in figure_list:
        if paths:
            text += [f"### {stem}", "", caption, "", f"![{stem}]({stem}.png)", "",
                     f"[PNG]({stem}.png) · [PDF]({stem}.pdf)", ""]
        else:
            text += [f"### {stem}", "", caption, ""]
    text += ["## Checks", "",
             "Each figure's run was re-simulated with recording on from its seeds; its J (for a "
             "diverged run: its time of divergence) must equal the stored one (relative "
             f"difference ≤ {trace.COST_RTOL:g}).", ""]
    text += _check_lines(report.checks)
    if not reference.empty:
        text += [f"The paper's numbers come from `pipeline/report/paper_reference.toml` "
                 f"({reference.source}).", ""]
    text += ["## Study settings", "", f"From `{study.path}`:", "", "```toml",
             study.text.rstrip(), "```", ""]
    return "\n".join(text)


def _md_table_only(report: Report) -> str:
    md = (report.folder / "table1.md").read_text(encoding="utf-8")
    return "\n".join(line for line in md.splitlines() if line.startswith("|"))


# ------------------------------------------------------------------------------------------
# a swept study: the sensitivity report
# ------------------------------------------------------------------------------------------


def _sensitivity_report(study: Study, results: ResultsDir, frame: pd.DataFrame,
                        say: Callable[[str], None]) -> Report:
    """The report of a study with a ``[sweep]``: sensitivity.md / .csv, the spread over
    plant draws, figures against each swept setting, the re-simulation checks, index.md.

    The paper's claim (its decrease of the norms, ResNet vs the fully-connected DNN) is
    what a sweep tests, so it is quoted whatever the study's name.
    """
    reference = replace(load_reference(study.name), improvement=paper_claim())
    folder = results.root / "report"
    folder.mkdir(parents=True, exist_ok=True)
    say("tables per grid point")
    table = sensitivity.sensitivity_table(study, frame, reference)
    spread = sensitivity.improvement_spread(study, table, reference)
    divergence = sensitivity.divergence_spread(study, table)
    lines = claim_lines(study, spread, divergence, reference)
    report = Report(study, folder, [], lines, notes=_sweep_coverage_notes(study, table),
                    sensitivity=(table, spread, divergence))

    say("re-simulating the best ResNet run of each grid point")
    resnet = _resnet_of(study)
    if resnet is not None:
        for point in study.grid_points():
            mine = table[(table["architecture"] == resnet.name)
                         & table["best_seed"].notna().to_numpy()]
            for key, value in point.values:
                mine = mine[mine[key] == value]
            if not len(mine):
                continue
            rec = mine.iloc[0]  # its first plant draw with a finished run
            plant = None if pd.isna(rec["plant_seed"]) else int(rec["plant_seed"])
            seed = int(rec["best_seed"])
            tr = trace.resimulate(point.study, resnet.name, seed, plant, weights=0)
            report.checks.append(Check(f"{point.label}: {_what(resnet.name, seed, plant)}",
                                       float(rec["best_cost"]), float(tr.metrics.cost[0])))

    say("writing tables")
    files = report.files
    (folder / "sensitivity.md").write_text(
        sensitivity_markdown(study, table, spread, divergence, lines),
        encoding="utf-8")
    files += [folder / "sensitivity.md", write_csv(table, folder / "sensitivity.csv"),
              write_csv(spread, folder / "sensitivity_spread.csv"),
              write_csv(divergence, folder / "sensitivity_divergence.csv")]
    say("drawing the figures")
    figure_list = _sensitivity_figures(study, spread, divergence, reference, folder)
    files += [p for _, _, paths in figure_list for p in paths]
    report.index.write_text(_sensitivity_index(report, figure_list, frame, spread),
                            encoding="utf-8")
    files.append(report.index)
    return report


def _sweep_coverage_notes(study: Study, table: pd.DataFrame) -> list[str]:
    expected = len(study.monte_carlo.seed_range()) * len(study.plant.plant_seeds())
    points = study.grid_points()
    per_point = table.groupby([*study.grid_columns, "architecture"], sort=False)["runs"].sum()
    short = [(p, a.name, int(per_point.get((*p.as_dict().values(), a.name), 0)))
             for p in points for a in study.architectures]
    counts = {n for _, _, n in short}
    short = [(p, name, n) for p, name, n in short if n < expected]
    if not short:
        return []
    if len(counts) == 1:
        return [f"Partial study: {short[0][2]} of {expected} runs per grid point and "
                "architecture are stored; this report is of those (mc run completes the "
                "study)."]
    shown = "; ".join(f"{sensitivity.point_text(p)}, {name}: {n} of {expected}"
                      for p, name, n in short[:8])
    more = f" and {len(short) - 8} more" if len(short) > 8 else ""
    return [f"Partial study: runs stored per grid point and architecture: {shown}{more}; this "
            "report is of those (mc run completes the study)."]


def _sweep_slices(study: Study) -> list[tuple[str, list, list, str]]:
    """Per swept key and combination of the other swept keys' values: (key, its values in
    increasing order, the grid points at them, the combination's label ('' if none))."""
    slices = []
    points = study.grid_points()
    for key in study.grid_columns:
        others = [k for k in study.grid_columns if k != key]
        combos = list(dict.fromkeys(tuple((k, p.as_dict()[k]) for k in others)
                                    for p in points))
        for combo in combos:
            at = [p for p in points if all(p.as_dict()[k] == v for k, v in combo)]
            at.sort(key=lambda p: _sort_key(p.as_dict()[key]))
            label = ", ".join(f"{sensitivity.symbol(k)} = {sensitivity.show(v)}"
                              for k, v in combo)
            slices.append((key, [p.as_dict()[key] for p in at], at, label))
    return slices


def _sort_key(value) -> tuple:
    return (0, float(value), "") if isinstance(value, int | float) else (1, 0.0, str(value))


def _stem(kind: str, key: str, label: str) -> str:
    suffix = "".join(c if c.isalnum() or c in "._=" else "-" for c in
                     label.replace(" = ", "=").replace(", ", "-"))
    for greek, latin in (("σ", "sigma"), ("γ", "gamma"), ("θ", "theta")):
        suffix = suffix.replace(greek, latin)
    return f"sensitivity-{kind}-{key}" + (f"-{suffix}" if suffix else "")


def _sensitivity_figures(study: Study, spread: pd.DataFrame, divergence: pd.DataFrame,
                         reference: Reference, folder: Path
                         ) -> list[tuple[str, str, list[Path]]]:
    """The improvement and the divergence against each swept setting."""
    made: list[tuple[str, str, list[Path]]] = []
    names = labels(study)
    styles = _styles(study)
    pair = versus(study)
    n_plants = len(study.plant.plant_seeds())
    low, high = (f"p{b}_pct" for b in sensitivity.BAND)
    band = f"{sensitivity.BAND[0]}–{sensitivity.BAND[1]} %"
    for key, values, points, label in _sweep_slices(study):
        numeric = all(isinstance(v, int | float) for v in values)
        x = [float(v) for v in values] if numeric else list(range(len(values)))
        ticks = None if numeric else [str(v) for v in values]
        sym = sensitivity.symbol(key)
        at = f" at {label}" if label else ""
        paper = reference.settings.get(key)
        mark = ((paper, f"the paper's {sym} = {paper:g}")
                if numeric and paper is not None and min(x) <= paper <= max(x) else None)
        index = [p.index for p in points]

        def series(frame: pd.DataFrame, column: str, idx: list[int] = index) -> list[float]:
            by = frame.set_index("point")[column]
            return [float(by.get(i, math.nan)) for i in idx]

        def decrease(frame: pd.DataFrame, column: str) -> list[float]:
            """A decrease over plant draws, where both finished on at least half of them
            (a median of fewer would stand for the plant draws that were not compared)."""
            enough = [2 * c >= n_plants for c in series(frame, "plants_compared")]
            return [v if ok else math.nan
                    for v, ok in zip(series(frame, column), enough, strict=True)]

        if pair is not None:
            resnet, others = pair
            dense = next((o for o in others
                          if study.architecture(o).kind == "fully-connected"), None)
            panels = []
            notes = None
            for metric in sensitivity.METRICS:
                lines = []
                for other in others:
                    sel = spread[(spread["versus"] == other) & (spread["metric"] == metric)]
                    best = sel[sel["statistic"] == "best"]
                    median = sel[sel["statistic"] == "median"]
                    if other == dense:
                        lines.append(SweepLine(
                            f"vs {names[other]}, best-J (median, {band})", styles[other],
                            decrease(best, "median_pct"), decrease(best, low),
                            decrease(best, high), linestyle="-"))
                        lines.append(SweepLine(
                            f"vs {names[other]}, median runs (median, {band})",
                            styles[other], decrease(median, "median_pct"),
                            decrease(median, low), decrease(median, high), open_markers=True,
                            linestyle=(0, (1, 1.5))))
                        notes = [f"{int(c)}/{n_plants}"
                                 for c in series(best, "plants_compared")]
                    else:
                        lines.append(SweepLine(
                            f"vs {names[other]}, best-J (median)", styles[other],
                            decrease(best, "median_pct")))
                hlines = [(0.0, "_zero", figures.Style("#000000", "-"))]
                claim = reference.improvement.get(metric)
                if claim is not None and dense is not None:
                    hlines.append((claim, "the paper's decrease (one plant draw)",
                                   figures.Style("#555555", "--")))
                panels.append(SweepPanel(
                    "decrease, %", lines, hlines,
                    title=f"{METRIC_NAMES[metric]}: the ResNet's decrease"))
            stem = _stem("improvement", key, label)
            made.append((stem,
                         f"Decrease of ‖e_rms‖ and ‖f̃_rms‖ from each network to the ResNet "
                         f"against {sym}{at}: for each grid point the median over the plant "
                         f"draws where both runs compared finished, and (fully-connected) the "
                         f"{band} band over them, drawn where those are at least half the "
                         "plant draws (sensitivity.md has every one); filled markers: the "
                         "best-J runs, open: the "
                         "median runs; dashed: the paper's decrease (its one plant draw). "
                         "Under each value: the plant draws where both the ResNet and the "
                         "fully-connected DNN finished a run, of all (on the others one of "
                         "them diverged in every run; see the divergence figure).",
                         figures.save(sweep_figure(
                             x, sym if notes is None else f"{sym} (under it: plant draws "
                                                          "compared)", panels,
                             f"ResNet's decrease of the norms vs {sym}{at}", mark=mark,
                             ticklabels=ticks, ticknotes=notes), folder, stem)))
        runs_lines, plant_lines = [], []
        for arch in study.architectures:
            sel = divergence[divergence["architecture"] == arch.name]
            pct = [100 * v for v in series(sel, "diverged_share")]
            runs_lines.append(SweepLine(
                names[arch.name], styles[arch.name], pct,
                [100 * v for v in series(sel, "plant_share_p" + str(sensitivity.BAND[0]))],
                [100 * v for v in series(sel, "plant_share_p" + str(sensitivity.BAND[1]))],
                whiskers=True))
            plant_lines.append(SweepLine(
                names[arch.name], styles[arch.name],
                [100 * v for v in series(sel, "share_plants_all_diverged")]))
        stem = _stem("diverged", key, label)
        made.append((stem,
                     f"Divergence against {sym}{at}: above, the share of each architecture's "
                     f"runs that diverged (all plant draws together; whiskers: {band} of the "
                     "share on each plant draw, the curves set slightly apart); below, the "
                     "share of plant draws on which every run diverged.",
                     figures.save(sweep_figure(
                         x, sym, [SweepPanel("runs, %", runs_lines, ylim=(-3, 103),
                                                     title="runs diverged"),
                                  SweepPanel("plant draws, %", plant_lines,
                                                     ylim=(-3, 103),
                                                     title="plant draws on which every run "
                                                           "diverged")],
                         f"Divergence vs {sym}{at}", mark=mark, ticklabels=ticks),
                         folder, stem)))
    return made


def _sensitivity_index(report: Report, figure_list: Sequence[tuple[str, str, list[Path]]],
                       frame: pd.DataFrame, spread: pd.DataFrame) -> str:
    study = report.study
    versions = sorted(set(frame["version"]))
    created = pd.to_datetime(frame["created_at"])
    grid = "; ".join(f"{sensitivity.symbol(k)} ∈ {{"
                     f"{', '.join(sensitivity.show(v) for v in study.sweep.values(k))}}}"
                     for k in study.grid_columns)
    text = [f"# Report: {study.name}", "", study.description or "", "",
            f"- study hash `{study.hash}`, a sweep of {len(study.grid_points())} grid points "
            f"({grid}) × {len(study.plant.plant_seeds())} plant draws × "
            f"{len(study.monte_carlo.seed_range())} seeds × {len(study.architectures)} "
            f"architectures; {len(frame)} runs stored "
            f"({int((frame['status'] != 'ok').sum())} diverged), written "
            f"{created.min():%Y-%m-%d %H:%M} to {created.max():%Y-%m-%d %H:%M} UTC",
            f"- runs made by resnet-mc {', '.join(versions)}",
            f"- report made by resnet-mc {storage.package_version()} on "
            f"{datetime.now(UTC):%Y-%m-%d %H:%M} UTC", ""]
    if report.notes:
        text += ["**Notes**", ""] + [f"- {n}" for n in report.notes] + [""]
    text += ["## Tables", "",
             "- [Sensitivity](sensitivity.md) ([CSV](sensitivity.csv)): per grid point, plant "
             "draw and architecture: runs, diverged share, best-J and median ‖e_rms‖ and "
             "‖f̃_rms‖, the ResNet's decrease from each other network's",
             "- [Over plant draws](sensitivity_spread.csv): per grid point, the spread of the "
             "decrease over the plant draws; [divergence](sensitivity_divergence.csv) per grid "
             "point and architecture", "",
             "## What the sweep shows about the paper's claim", ""]
    text += [f"- {line}" for line in report.comparison] + ["", f"_{sensitivity.BEST_OF_N}_", ""]
    pair = versus(study)
    dense = next((a.name for a in study.architectures if a.kind == "fully-connected"), None)
    if pair is not None and dense is not None:
        rows = spread[(spread["versus"] == dense) & (spread["metric"] == "e_rms")]
        text += ["## ResNet vs the fully-connected DNN, ‖e_rms‖, over plant draws", "",
                 spread_markdown(study, rows, dense), ""]
    text += ["## Figures", ""]
    for stem, caption, _paths in figure_list:
        text += [f"### {stem}", "", caption, "", f"![{stem}]({stem}.png)", "",
                 f"[PNG]({stem}.png) · [PDF]({stem}.pdf)", ""]
    text += ["## Checks", "",
             "The ResNet's best-J run of each grid point (on its first plant draw with a "
             "finished run) was re-simulated from its seeds; its J must equal the stored one "
             f"(relative difference ≤ {trace.COST_RTOL:g}).", ""]
    text += _check_lines(report.checks)
    text += ["The paper's numbers come from `pipeline/report/paper_reference.toml`.", "",
             "## Study settings", "", f"From `{study.path}`:", "", "```toml",
             study.text.rstrip(), "```", ""]
    return "\n".join(text)


def _rich_sensitivity(report: Report) -> Table:
    """The ResNet vs the fully-connected DNN per grid point, for the terminal."""
    study = report.study
    _, spread, divergence = report.sensitivity
    keys = list(study.grid_columns)
    dense = next((a.name for a in study.architectures if a.kind == "fully-connected"), None)
    n = len(study.plant.plant_seeds())
    rows = spread[(spread["versus"] == dense) & (spread["metric"] == "e_rms")
                  & (spread["statistic"] == "best")] if dense is not None else spread.iloc[:0]
    if not len(rows):
        table = Table(title=f"{study.name}: runs diverged per grid point (sensitivity.md)")
        for column in [*map(sensitivity.symbol, keys), "architecture", "diverged"]:
            table.add_column(column)
        for rec in divergence.to_dict("records"):
            table.add_row(*[sensitivity.show(rec[k]) for k in keys], rec["label"],
                          f"{100 * rec['diverged_share']:.1f} %")
        return table
    table = Table(title=f"{study.name}: ResNet vs fully-connected, best-J ‖e_rms‖, over {n} "
                        "plant draws per grid point (all in sensitivity.md)",
                  box=box.SIMPLE_HEAD)
    lo, hi = sensitivity.BAND
    for column in [*map(sensitivity.symbol, keys), "FC all diverged", "both finished",
                   "ResNet lower", "median decrease", f"p{lo}", f"p{hi}", "advantage"]:
        table.add_column(column, justify="right")
    for rec in rows.to_dict("records"):
        fc = divergence[(divergence["point"] == rec["point"])
                        & (divergence["architecture"] == dense)].iloc[0]
        table.add_row(*[sensitivity.show(rec[k]) for k in keys],
                      f"{fc['plants_all_diverged']}/{n}", str(rec["plants_compared"]),
                      str(rec["plants_resnet_lower"]),
                      *[fmt(rec[c], 1) + (" %" if math.isfinite(rec[c]) else "")
                        for c in ("median_pct", f"p{lo}_pct", f"p{hi}_pct")],
                      f"{rec['plants_advantage']}/{rec['plants']}")
    return table


# ------------------------------------------------------------------------------------------
# the terminal
# ------------------------------------------------------------------------------------------


def rich_table1(report: Report) -> Table:
    """Table I for the terminal (the across-plants table for a study over many plants)."""
    study = report.study
    if report.sensitivity is not None:
        return _rich_sensitivity(report)
    if report.robustness is not None:
        archs, _ = report.robustness
        table = Table(title=f"{study.name}: over {len(study.plant.plant_seeds())} plant draws "
                            "(per-plant Table I in table1.md)")
        for column in ("architecture", "plants", "all diverged", "beat none", "median best J",
                       "median best ‖e_rms‖", "diverged runs"):
            table.add_column(column, justify="left" if column == "architecture" else "right")
        for rec in archs.to_dict("records"):
            table.add_row(rec["label"], str(rec["plants"]), str(rec["plants_all_diverged"]),
                          "—" if not math.isfinite(rec["plants_beating_none"])
                          else str(int(rec["plants_beating_none"])),
                          fmt(rec["best_cost_median"]), fmt(rec["best_e_rms_median"]),
                          f"{100 * rec['diverged_share']:.1f} %")
        return table
    paper = has_paper(report.rows)
    captions = ["tail ‖e‖: max ‖e(t)‖ over t ≥ T/2"]
    captions += [f"{r.architecture}*: {r.selection} (seed {r.seed}), {r.source}"
                 for r in report.rows if r.selection != "best J"]
    table = Table(title=f"Table I: {study.name}, best-J run per architecture"
                        + (" (dim: the paper's)" if paper else ""),
                  box=box.SIMPLE_HEAD, pad_edge=False, collapse_padding=True,
                  caption="; ".join(captions))
    short = {**METRIC_NAMES, "e_tail_max": "tail ‖e‖"}
    columns = ["architecture", "runs", "div.", "seed"] + [short[m] for m in TABLE_METRICS]
    for column in columns:
        table.add_column(column, justify="left" if column == "architecture" else "right",
                         no_wrap=True)
    for r in report.rows:
        name = r.architecture if r.selection == "best J" else f"{r.architecture}*"
        cells = [name, str(r.runs), str(r.diverged), "—" if r.seed is None else str(r.seed)]
        if r.seed is None:
            cells += ["diverged" if r.all_diverged else "no runs",
                      f"t={r.t_diverged_median:.3g}" if r.all_diverged else ""]
            cells += [""] * (len(TABLE_METRICS) - 2)
        else:
            cells += [fmt(r.value(m)) for m in TABLE_METRICS]
        table.add_row(*cells)
        if r.paper:
            table.add_row("  paper", "", "", "", "", *[fmt(r.paper.get(m, math.nan))
                                                       for m in PAPER_METRICS], "",
                          style="dim")
    return table


def _check_lines(checks: list[Check]) -> list[str]:
    """One markdown bullet per re-simulation check (stored vs re-simulated), then a blank."""
    return [f"- {c.what}: stored {c.quantity} {c.stored!r}, re-simulated {c.resimulated!r}: "
            + ("same" if c.relative_difference == 0 else
               f"relative difference {c.relative_difference:.2e}")
            + ("" if c.passed else " **MISMATCH**") for c in checks] + [""]
