"""The report of a plain study: Table I, distributions, comparisons, figures, ``index.md``.

:func:`build_table1_report` computes Table I, the distributions and the comparisons (with
their intervals, :mod:`~.uncertainty`) and the best-of-N curve (:mod:`~.best_of_n`),
re-simulates the runs the figures show with recording on (checking that each reproduces its
stored J, :mod:`~.checks`), re-runs another study's best ResNet weights where the paper does
(:mod:`~.weights_from`), draws the figures (:mod:`~.table1_figures`) and writes everything,
with an ``index.md`` that links it all, into the folder it is given (the report folder's
replacement, :mod:`~.swap`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path

import pandas as pd

from resnet_mc.pipeline import storage
from resnet_mc.pipeline.report.checks import FigureRun, check_lines, figure_run
from resnet_mc.pipeline.report.claims import Claim
from resnet_mc.pipeline.report.claims.verdict import verdict
from resnet_mc.pipeline.report.metrics import BEST_OF_N_NOTE, SUMMARY_METRICS
from resnet_mc.pipeline.report.outcome import Report, stored_outcomes
from resnet_mc.pipeline.report.page.cells import write_csv
from resnet_mc.pipeline.report.page.markdown import folded
from resnet_mc.pipeline.report.reference import (
    NO_REFERENCE,
    REFERENCE_FILE,
    Reference,
    load_reference,
    paper_runs,
)
from resnet_mc.pipeline.report.runs.named import LONGEST, MEDIAN, named_runs
from resnet_mc.pipeline.report.selection import table1
from resnet_mc.pipeline.report.statistics import distribution_summary, improvements, robustness
from resnet_mc.pipeline.report.table1.best_of_n import best_of_n_claims, best_of_n_table
from resnet_mc.pipeline.report.table1.figures import table1_figures
from resnet_mc.pipeline.report.table1.sentences import comparison_claims, robustness_claims
from resnet_mc.pipeline.report.table1.tables import (
    has_paper,
    robustness_markdown,
    robustness_table,
    summary_markdown,
    table1_frame,
    table1_markdown,
    table1_section,
    table1_tex,
)
from resnet_mc.pipeline.report.table1.weights_from import rerun_best_weights
from resnet_mc.pipeline.report.uncertainty import (
    UNCERTAINTY_NOTE,
    comparison_intervals,
    median_intervals,
)
from resnet_mc.pipeline.study import Study


def build_table1_report(study: Study, frame: pd.DataFrame, folder: Path, results_root: Path,
                        weights_from: str | None, say: Callable[[str], None]) -> Report:
    """The report of a study without a ``[sweep]`` from its stored rows ``frame``, written
    into ``folder`` (which exists); see :func:`~.build.build_report` (``weights_from``,
    ``results_root`` for the other study).
    """
    # the paper's numbers only where the study says it reproduces the paper
    reference = (load_reference(study.roles.reference) if study.roles.reference is not None
                 else NO_REFERENCE)
    rows = table1(study, frame, reference)
    say("bootstrap intervals")
    summary = median_intervals(study, frame, distribution_summary(study, frame),
                               SUMMARY_METRICS)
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

    emod = rerun_best_weights(study, results_root, frame, rows, reference, weights_from,
                              report)
    if emod is not None:
        index = next(i for i, r in enumerate(rows) if r.architecture == emod.row.architecture
                     and r.plant_seed == plant) + 1
        rows.insert(index, emod.row)

    improvement = comparison_intervals(study, frame,
                                       improvements(study, rows, summary, reference), summary)
    # every sentence of "What the data support" is a claim (claims.json, :mod:`~.claims`)
    report.comparison = comparison_claims(study, rows, summary, frame, reference, plant,
                                          improvement)
    if len(study.plant.plant_seeds()) > 1:
        report.robustness = robustness(study, rows, summary, improvement)
        report.comparison = robustness_claims(study, *report.robustness,
                                              improvement) + report.comparison

    # the runs the tables name link to their pages (runs/, written by build.py from the
    # same selection): each median-J run from summary.md, a longest-lasting run from Table I
    named = named_runs(study, frame, rows)
    seeds = {r.page: r.seed for r in named}
    median_runs, longest = {}, {}
    for r in rows:
        page = named.role_page(r.architecture, MEDIAN, r.plant_seed)
        if page:
            median_runs[(r.architecture, r.plant_seed)] = (seeds[page], page)
        page = named.role_page(r.architecture, LONGEST, r.plant_seed)
        if page and r.seed is None:
            longest[(r.architecture, r.plant_seed)] = page

    say("writing tables")
    files = report.files
    (folder / "table1.md").write_text(
        table1_markdown(study, rows, reference, improvement, report.comparison, longest),
        encoding="utf-8")
    (folder / "table1.tex").write_text(table1_tex(study, rows), encoding="utf-8")
    files += [folder / "table1.md", write_csv(table1_frame(rows), folder / "table1.csv"),
              folder / "table1.tex"]
    (folder / "summary.md").write_text(summary_markdown(study, summary, improvement,
                                                        median_runs),
                                       encoding="utf-8")
    files += [folder / "summary.md", write_csv(summary, folder / "summary.csv")]
    if len(improvement):
        files.append(write_csv(improvement, folder / "improvement.csv"))
    if report.robustness is not None:
        archs, spread = report.robustness
        (folder / "robustness.md").write_text(
            robustness_markdown(study, archs, spread,
                                robustness_claims(study, archs, spread, improvement)),
            encoding="utf-8")
        files += [folder / "robustness.md", write_csv(archs, folder / "robustness.csv"),
                  write_csv(spread, folder / "robustness_spread.csv")]

    say("best of N")
    curve = best_of_n_table(study, frame)
    files.append(write_csv(curve, folder / "best_of_n.csv"))
    report.more_claims = best_of_n_claims(study, curve, paper_runs())
    best_lines = [str(c) for c in report.more_claims]

    say("drawing the figures")
    figure_list = table1_figures(study, rows, frame, traces, emod, reference, improvement,
                                 curve, plant, folder)
    files += [p for _, _, paths in figure_list for p in paths]
    report.index.write_text(_index(report, figure_list, frame, reference, best_lines,
                                    improvement, longest),
                            encoding="utf-8")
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


def _index(report: Report, figure_list: Sequence[tuple[str, str, list[Path]]],
           frame: pd.DataFrame, reference: Reference, best_lines: Sequence[str],
           improvement: pd.DataFrame, longest: Mapping[tuple[str, int], str]) -> str:
    """index.md: the verdict and the study's main table first (Table I; over several plant
    draws, the robustness table), then every other claim, best of N, the figures, the checks,
    the files, the method notes folded, the settings; each block once."""
    study = report.study
    multi = len(study.plant.plant_seeds()) > 1
    claims = [c for c in report.comparison if isinstance(c, Claim)]
    chosen = verdict(claims, study.roles)
    text = [f"# Report: {study.name}", "", study.description or "", ""]
    if report.notes:
        text += ["**Notes**", ""] + [f"- {n}" for n in report.notes] + [""]
    text += ["## Verdict", ""] + [f"- {c}" for c in chosen] + [""]
    if multi and report.robustness is not None:
        archs, spread = report.robustness
        n = len(study.plant.plant_seeds())
        text += [f"## Over {n} plant draws", "",
                 robustness_table(study, archs), "",
                 "Table I of every plant draw: [table1.md](table1.md); the decrease over the "
                 "plant draws: [robustness.md](robustness.md).", ""]
    elif not multi:
        text += ["## Table I", "", *table1_section(study, report.rows, improvement, longest),
                 "Every run's percentiles: [summary.md](summary.md).", ""]
    rest = [c for c in report.comparison if c not in chosen]
    if rest:
        text += ["## What the data support", ""] + [f"- {line}" for line in rest] + [""]
    text += ["## Best of N", "",
             "How optimistic the best-J run of N is, and how many runs a ranking needs"
             + (f" (plant seed {study.plant.plant_seeds()[0]})" if multi else "")
             + ": the exact expectation over every choice of N of the stored runs (where a "
             "bootstrap interval of a minimum would say nothing), from best_of_n.csv.", ""]
    text += [f"- {line}" for line in best_lines] + [""]
    text += ["## Figures", ""]
    for stem, caption, paths in figure_list:
        text += [f"### {stem}", "", caption, ""] + ([f"![{stem}]({stem}.png)", ""]
                                                   if paths else [])
    text += ["## Checks", "",
             "Each figure's run was re-simulated with recording on from its seeds; its J (for a "
             "diverged run: its time of divergence) must equal the stored one bit for bit "
             "(the batched kernel of mc run and the per-run kernel agree exactly).", ""]
    text += check_lines(report.checks)
    text += ["## Files", ""] + _about(study, frame) + [""]
    text += ["- [Table I](table1.md) ([CSV](table1.csv), [LaTeX](table1.tex)): "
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
    text.append("- [Best of N](best_of_n.csv): per architecture"
                + (" and plant" if multi else "") + ", the expected J of the best-J run of N "
                "runs drawn from the stored ones, that run's expected ‖e_rms‖ and the "
                "probability that all N diverged, N = 1 to all")
    text.append("- [Claims](claims.json): every sentence of the verdict and of “What the data "
                "support” as a record (what it compares, the values, the base of a "
                "percentage, the interval and the sample behind it)")
    text += ["", "## Notes", ""]
    text += folded("Best of N and the median run", BEST_OF_N_NOTE)
    text += folded("Intervals and P(lower)", UNCERTAINTY_NOTE)
    if not reference.empty:
        text += folded("The paper's numbers", f"From `{REFERENCE_FILE}` ({reference.source}).")
    text += ["## Study settings", "", f"From `{study.path}`:", "", "```toml",
             study.text.rstrip(), "```", ""]
    return "\n".join(text)


def _about(study: Study, frame: pd.DataFrame) -> list[str]:
    """What the report is of: the study's hash, its runs, the versions that made them."""
    versions = sorted(set(frame["version"]))
    created = pd.to_datetime(frame["created_at"])
    return [f"The study hash `{study.hash}`, {len(frame)} runs stored ({stored_outcomes(frame)}), "
            f"written {created.min():%Y-%m-%d %H:%M} to {created.max():%Y-%m-%d %H:%M} UTC by "
            f"resnet-mc {', '.join(versions)}; this report by resnet-mc "
            f"{storage.package_version()} on {datetime.now(UTC):%Y-%m-%d %H:%M} UTC."]
