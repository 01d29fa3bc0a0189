"""The report stage (``mc report``): from a study's stored runs to a shareable folder.

:func:`build_report` computes Table I, the distributions and the comparisons
(:mod:`~resnet_mc.pipeline.tables`), re-simulates the runs the figures show with recording
on (:mod:`~resnet_mc.pipeline.trace`), checking that each reproduces its stored J, draws the
figures (:mod:`~resnet_mc.pipeline.figures`) and writes everything, with an ``index.md``
that links it all, into ``<results>/<study>/report/``.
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
from resnet_mc.pipeline import figures, storage, trace
from resnet_mc.pipeline.storage import ResultsDir
from resnet_mc.pipeline.study import Architecture, Study, StudyError, load_study, parse_study
from resnet_mc.pipeline.tables import (
    BEST_OF_N_NOTE,
    METRIC_NAMES,
    PAPER_METRICS,
    TABLE_METRICS,
    BestRun,
    Reference,
    comparison_lines,
    comparison_pair,
    distribution_summary,
    fmt,
    has_paper,
    improvements,
    labels,
    load_reference,
    plant_keys,
    read_frame,
    robustness,
    robustness_lines,
    robustness_markdown,
    summary_markdown,
    table1,
    table1_frame,
    table1_markdown,
    table1_tex,
    write_csv,
)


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
    swept = study.grid_columns
    if swept:
        raise ReportError(f"{study.path or study.name} sweeps {', '.join(swept)}: mc report "
                          "does not report a study with a [sweep] yet (Table I would mix its "
                          "grid points); read its Parquet rows, which have a column per swept "
                          "setting (see the README's pandas and DuckDB examples)")
    results = ResultsDir.of(results_root, study.name)
    try:
        storage.check_study(results, study)
    except storage.StudyChanged as exc:
        raise ReportError(str(exc)) from None
    frame = read_frame(results)
    if frame.empty:
        raise ReportError(f"no runs of {study.name} are stored in {results.runs}; run them "
                          f"first: mc run {study.path or study.name}")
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
    text += [f"- {c.what}: stored {c.quantity} {c.stored!r}, re-simulated {c.resimulated!r}: "
             + ("same" if c.relative_difference == 0 else
                f"relative difference {c.relative_difference:.2e}")
             + ("" if c.passed else " **MISMATCH**") for c in report.checks] + [""]
    if not reference.empty:
        text += [f"The paper's numbers come from `resnet_mc/data/paper_reference.toml` "
                 f"({reference.source}).", ""]
    text += ["## Study settings", "", f"From `{study.path}`:", "", "```toml",
             study.text.rstrip(), "```", ""]
    return "\n".join(text)


def _md_table_only(report: Report) -> str:
    md = (report.folder / "table1.md").read_text(encoding="utf-8")
    return "\n".join(line for line in md.splitlines() if line.startswith("|"))


# ------------------------------------------------------------------------------------------
# the terminal
# ------------------------------------------------------------------------------------------


def rich_table1(report: Report) -> Table:
    """Table I for the terminal (the across-plants table for a study over many plants)."""
    study = report.study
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
