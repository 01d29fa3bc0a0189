"""The report of a study with a ``[sweep]``: ``sensitivity.md`` / ``.csv``, the spread over
plant draws, figures against each swept setting, the re-simulation checks and ``index.md``.

The numbers come from :mod:`~.sweep`, their sentences from :mod:`~.sweep_claim`, the
Markdown from :mod:`~.sweep_markdown` and the figures from :mod:`~.sweep_figures`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from datetime import UTC, datetime
from pathlib import Path

import pandas as pd

from resnet_mc.pipeline import storage
from resnet_mc.pipeline.report.checks import check_lines, sweep_checks
from resnet_mc.pipeline.report.claims import Claim
from resnet_mc.pipeline.report.claims.verdict import verdict
from resnet_mc.pipeline.report.decomposition.report import decomposition_report
from resnet_mc.pipeline.report.outcome import Report, stored_outcomes
from resnet_mc.pipeline.report.page.cells import write_csv
from resnet_mc.pipeline.report.page.markdown import folded
from resnet_mc.pipeline.report.reference import REFERENCE_FILE, study_reference
from resnet_mc.pipeline.report.selection import labels
from resnet_mc.pipeline.report.statistics import versus
from resnet_mc.pipeline.report.sweep.claim import claim_lines
from resnet_mc.pipeline.report.sweep.figures import sensitivity_figures
from resnet_mc.pipeline.report.sweep.grid import (
    BEST_OF_N,
    counted,
    divergence_spread,
    improvement_spread,
    point_text,
    sensitivity_table,
    show,
    symbol,
)
from resnet_mc.pipeline.report.sweep.markdown import (
    claim_heading,
    sensitivity_markdown,
    spread_markdown,
)
from resnet_mc.pipeline.report.uncertainty import UNCERTAINTY_NOTE
from resnet_mc.pipeline.study import Study


def build_sweep_report(study: Study, frame: pd.DataFrame, folder: Path,
                       say: Callable[[str], None]) -> Report:
    """The report of a study with a ``[sweep]``: sensitivity.md / .csv, the spread over
    plant draws, figures against each swept setting, the re-simulation checks, index.md,
    written into ``folder`` (which exists).

    The paper's claim (its decrease of the norms, the subject vs the comparator) is quoted
    where the study declares the paper as its reference (``[report] reference``); a user's
    study gets sentences about its own architectures only.
    """
    reference = study_reference(study)
    say("tables per grid point")
    table = sensitivity_table(study, frame, reference)
    spread = improvement_spread(study, table, reference)
    divergence = divergence_spread(study, table)
    lines = claim_lines(study, spread, divergence, reference)
    report = Report(study, folder, [], lines, notes=_sweep_coverage_notes(study, table),
                    sensitivity=(table, spread, divergence))

    say("re-simulating the best ResNet run of each grid point")
    report.checks += sweep_checks(study, table)

    say("writing tables")
    files = report.files
    (folder / "sensitivity.md").write_text(
        sensitivity_markdown(study, table, spread, divergence, lines),
        encoding="utf-8")
    files += [folder / "sensitivity.md", write_csv(table, folder / "sensitivity.csv"),
              write_csv(spread, folder / "sensitivity_spread.csv"),
              write_csv(divergence, folder / "sensitivity_divergence.csv")]
    say("drawing the figures")
    figure_list = sensitivity_figures(study, spread, divergence, reference, folder)
    files += [p for _, _, paths in figure_list for p in paths]
    say("decomposing the ResNet's advantage")
    decomposition = decomposition_report(study, frame, folder)  # None without the ablation's
    section = decomposition.lines if decomposition is not None else []
    if decomposition is not None:
        files += decomposition.files
    report.index.write_text(_index(report, figure_list, frame, spread, section),
                            encoding="utf-8")
    files.append(report.index)
    if decomposition is not None:  # the terminal's summary; index.md has them in its section
        report.comparison += decomposition.sentences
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
    shown = "; ".join(f"{point_text(p)}, {name}: {n} of {expected}"
                      for p, name, n in short[:8])
    more = f" and {len(short) - 8} more" if len(short) > 8 else ""
    return [f"Partial study: runs stored per grid point and architecture: {shown}{more}; this "
            "report is of those (mc run completes the study)."]


def _index(report: Report, figure_list: Sequence[tuple[str, str, list[Path]]],
           frame: pd.DataFrame, spread: pd.DataFrame, decomposition: Sequence[str] = ()) -> str:
    """index.md of a sweep: the verdict and the main table (the subject vs the comparator,
    ‖e_rms‖, over the plant draws) first, then every other claim, the decomposition, the
    figures, the checks, the files, the method notes folded, the settings; each block once."""
    study = report.study
    names = labels(study)
    subject_name = names.get(study.roles.subject or "", "ResNet")
    versions = sorted(set(frame["version"]))
    created = pd.to_datetime(frame["created_at"])
    grid = "; ".join(f"{symbol(k)} ∈ {{"
                     f"{', '.join(show(v) for v in study.sweep.values(k))}}}"
                     for k in study.grid_columns)
    claims = [c for c in report.comparison if isinstance(c, Claim)]
    chosen = verdict(claims, study.roles)
    text = [f"# Report: {study.name}", "", study.description or "", ""]
    if report.notes:
        text += ["**Notes**", ""] + [f"- {n}" for n in report.notes] + [""]
    text += ["## Verdict", ""] + [f"- {c}" for c in chosen] + [""]
    pair = versus(study)
    dense = study.roles.comparator
    if pair is not None and dense is not None and not spread.empty:
        rows = spread[(spread["versus"] == dense) & (spread["metric"] == "e_rms")]
        text += [f"## {names[pair[0]]} vs {names[dense]}, ‖e_rms‖, over plant draws", "",
                 spread_markdown(study, rows, dense), "",
                 "Every grid point, plant draw and network, and the other norms: "
                 "[sensitivity.md](sensitivity.md).", ""]
    rest = [c for c in report.comparison if c not in chosen]
    if rest:
        text += [f"## {claim_heading(study)}", ""] + [f"- {line}" for line in rest] + [""]
    text += list(decomposition)
    text += ["## Figures", ""]
    for stem, caption, _paths in figure_list:
        text += [f"### {stem}", "", caption, "", f"![{stem}]({stem}.png)", ""]
    text += ["## Checks", "",
             "The ResNet's best-J run of each grid point (on its first plant draw with a "
             "finished run) was re-simulated from its seeds; its J must equal the stored one "
             "bit for bit (the batched kernel of mc run and the per-run kernel agree "
             "exactly).", ""]
    text += check_lines(report.checks)
    text += ["## Files", "",
             f"The study hash `{study.hash}`, a sweep of "
             f"{counted(len(study.grid_points()), 'grid point')} ({grid}) × "
             f"{counted(study.plant.n_draws, 'plant draw')} × "
             f"{counted(len(study.monte_carlo.seed_range()), 'seed')} × "
             f"{counted(len(study.architectures), 'architecture')}; "
             f"{counted(len(frame), 'run')} stored ({stored_outcomes(frame)}), written "
             f"{created.min():%Y-%m-%d %H:%M} to {created.max():%Y-%m-%d %H:%M} UTC by "
             f"resnet-mc {', '.join(versions)}; this report by resnet-mc "
             f"{storage.package_version()} on {datetime.now(UTC):%Y-%m-%d %H:%M} UTC.", "",
             "- [Sensitivity](sensitivity.md) ([CSV](sensitivity.csv)): per grid point, plant "
             f"draw and architecture: runs, diverged share, best-J and median ‖e_rms‖ and "
             f"‖f̃_rms‖, the {subject_name}'s decrease from each other network's (medians with "
             f"their intervals over the seeds) and the chance that a run of the "
             f"{subject_name} is lower",
             "- [Over plant draws](sensitivity_spread.csv): per grid point, the spread of the "
             "decrease over the plant draws (its median with an interval over them); "
             "[divergence](sensitivity_divergence.csv) per grid point and architecture",
             "- [Claims](claims.json): every sentence of the verdict and below it as a record",
             "", "## Notes", ""]
    text += folded("Best of N and the median run", BEST_OF_N)
    text += folded("Intervals and P(lower)", UNCERTAINTY_NOTE)
    if study.roles.reference is not None:
        text += folded("The paper's numbers", f"From `{REFERENCE_FILE}` (entry "
                       f"`{study.roles.reference}`, the study's `[report] reference`).")
    text += ["## Study settings", "", f"From `{study.path}`:", "", "```toml",
             study.text.rstrip(), "```", ""]
    return "\n".join(text)
