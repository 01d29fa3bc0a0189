"""Table I, the distributions and robustness over plants as Markdown and LaTeX.

Plain functions of the rows (:class:`~resnet_mc.pipeline.report.selection.BestRun`) and of the
frames of :mod:`~resnet_mc.pipeline.report.statistics`; each number of a Markdown table is
written by :func:`~resnet_mc.pipeline.report.page.cells.num` (at most four significant
digits), a row whose every run diverged as ``diverged (t ≈ 0.379 s)`` with one note under the
table. :func:`table1_section` is Table I as ``index.md`` shows it, the same blocks as
``table1.md``'s, so that the page shows them once.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import pandas as pd

from resnet_mc.pipeline import storage
from resnet_mc.pipeline.report.metrics import (
    BEST_OF_N_NOTE,
    METRIC_NAMES,
    PAPER_METRICS,
    PERCENTILES,
    SUMMARY_METRICS,
    TABLE_METRICS,
    TEX_NAMES,
)
from resnet_mc.pipeline.report.page.cells import (
    DIVERGED_NOTE,
    diverged_cell,
    fmt,
    md_table,
    num,
    num_ci,
    paper_num,
    pct,
)
from resnet_mc.pipeline.report.reference import Reference
from resnet_mc.pipeline.report.selection import BestRun, labels
from resnet_mc.pipeline.report.uncertainty import UNCERTAINTY_NOTE
from resnet_mc.pipeline.study import Study


def has_paper(rows: Sequence[BestRun]) -> bool:
    return any(r.paper for r in rows)


def row_title(r: BestRun) -> str:
    return r.label if r.selection == "best J" else f"{r.label}, {r.selection}"


def row_cells(r: BestRun, page: str | None = None) -> list[str]:
    """A Table I row's metric cells: its numbers, or why it has none (every run diverged:
    ``diverged (t ≈ 0.379 s)`` in the J column, a link to the page of its longest-lasting
    run where ``page``)."""
    if r.seed is not None:
        return [num(r.value(m)) for m in TABLE_METRICS]
    first = diverged_cell(r.t_diverged_median) if r.every_run_diverged else r.verdict()
    if page:
        first = f"[{first}]({page})"
    return [first] + ["—"] * (len(TABLE_METRICS) - 1)


def table1_section(study: Study, rows: Sequence[BestRun], improvement: pd.DataFrame,
                   longest: Mapping[tuple[str, int], str] | None = None) -> list[str]:
    """Table I's blocks, as both ``table1.md`` and ``index.md`` show them: what its columns
    are, the table, the decrease at the best-J runs (one plant draw), the note on a
    ``diverged`` cell where a row has one (``longest``: (architecture, plant seed) -> the
    page of the longest-lasting run of a row whose every run diverged, its cell's link)."""
    longest = longest or {}
    multi = len(study.plant.plant_seeds()) > 1
    paper = has_paper(rows)
    header = (["plant"] if multi else []) + ["Architecture", "runs", "diverged", "seed"] + \
        [METRIC_NAMES[m] for m in TABLE_METRICS] + \
        ([f"paper {METRIC_NAMES[m]}" for m in PAPER_METRICS] if paper else [])
    body = []
    for r in rows:
        cells = ([str(r.plant_seed)] if multi else []) + [
            row_title(r), str(r.runs), str(r.diverged),
            "—" if r.seed is None else str(r.seed)] + row_cells(
                r, longest.get((r.architecture, r.plant_seed)))
        if paper:
            cells += [paper_num(r.paper.get(m, math.nan)) for m in PAPER_METRICS]
        body.append(cells)
    right = [True] * len(header)
    right[1 if multi else 0] = False
    text = ["Each architecture's run of least J = Σ (q eᵀe + r uᵀu) dt over the "
            f"{study.simulation.t_final:g} s horizon, among its finished runs (diverged runs "
            "excluded; ties in J go to the lowest seed). ‖·_rms‖: norm of the RMS over the "
            "horizon; max ‖e‖, t ≥ T/2: the largest tracking error over the second half."
            + (" Paper: the values of the paper's Table I (it gives no J)." if paper else ""),
            "", md_table(header, body, right), ""]
    if len(improvement) and not multi:
        text += ["**ResNet vs the other networks**: decrease of each norm from theirs to the "
                 "ResNet's at the best-J runs (the paper's, where it has both runs, in "
                 "parentheses):", "", _improvement_markdown(study, improvement, "best"), ""]
    if any(r.seed is None and r.every_run_diverged for r in rows):
        text += [f"_{DIVERGED_NOTE}_", ""]
    return text


def table1_markdown(study: Study, rows: Sequence[BestRun], reference: Reference,
                    improvement: pd.DataFrame, comparison: Sequence[str] = (),
                    longest: Mapping[tuple[str, int], str] | None = None) -> str:
    """Table I as Markdown (:func:`table1_section`), with ``comparison`` below."""
    text = [f"# Table I: {study.name}", "", *table1_section(study, rows, improvement, longest)]
    if comparison:
        text += ["**What the data support**", ""] + [f"- {line}" for line in comparison] + [""]
    text += [f"_{BEST_OF_N_NOTE}_", "", f"_{UNCERTAINTY_NOTE}_", ""]
    return "\n".join(text)


def table1_frame(rows: Sequence[BestRun]) -> pd.DataFrame:
    """Table I as a frame (the CSV): every field of each row, the paper's values last."""
    records = []
    for r in rows:
        records.append({
            "plant_seed": r.plant_seed, "architecture": r.architecture, "label": r.label,
            "kind": r.kind, "selection": r.selection, "status": r.status(), "source": r.source,
            "runs": r.runs, "diverged": r.diverged, "seed": r.seed,
            **{m: r.value(m) for m in TABLE_METRICS},
            "t_diverged_median": r.t_diverged_median,
            **{f"paper_{m}": r.paper.get(m, math.nan) for m in PAPER_METRICS},
        })
    frame = pd.DataFrame.from_records(records)
    for column in ("plant_seed", "seed"):
        frame[column] = frame[column].astype("Int64")
    if any(r.plant_nonfinite for r in rows):  # a Python plant's fault: counted apart
        at = frame.columns.get_loc("diverged") + 1
        frame.insert(at, "plant_nonfinite", [r.plant_nonfinite for r in rows])
        frame.insert(frame.columns.get_loc("t_diverged_median") + 1,
                     "t_plant_nonfinite_median", [r.t_plant_nonfinite_median for r in rows])
    if any(r.gain_singular for r in rows):  # a singular input gain: counted apart too
        at = frame.columns.get_loc("diverged") + 1 + ("plant_nonfinite" in frame.columns)
        frame.insert(at, "gain_singular", [r.gain_singular for r in rows])
        frame.insert(frame.columns.get_loc("t_diverged_median") + 1
                     + ("t_plant_nonfinite_median" in frame.columns),
                     "t_gain_singular_median", [r.t_gain_singular_median for r in rows])
    return frame


def _pct1(value: float) -> str:
    """A decrease over plant draws to one decimal; “diverged” where its run diverged."""
    return fmt(value, 1) if not math.isfinite(value) else pct(value, 1)


def _pct_ci(value: float, low: float, high: float) -> str:
    if any(math.isnan(v) for v in (low, high)) or math.isinf(low) and low == value:
        return _pct1(value)
    return f"{_pct1(value)} [{_pct1(low)}, {_pct1(high)}]"


def _tex_escape(text: str) -> str:
    for a, b in (("\\", r"\textbackslash{}"), ("&", r"\&"), ("%", r"\%"), ("_", r"\_"),
                 ("#", r"\#"), ("$", r"\$"), ("{", r"\{"), ("}", r"\}")):
        text = text.replace(a, b)
    return text


def table1_tex(study: Study, rows: Sequence[BestRun]) -> str:
    """Table I as a LaTeX ``tabular`` (for ``\\input``; needs no package)."""
    multi = len(study.plant.plant_seeds()) > 1
    paper = has_paper(rows)
    cols = (["Plant"] if multi else []) + ["Architecture", "Seed"] + \
        [TEX_NAMES[m] for m in TABLE_METRICS] + ([f"paper {TEX_NAMES[m]}" for m in PAPER_METRICS]
                                            if paper else [])
    spec = ("r" if multi else "") + "lr" + "r" * len(TABLE_METRICS) + \
        ("r" * len(PAPER_METRICS) if paper else "")
    lines = [f"% Table I of study {study.name} (resnet-mc {storage.package_version()}): "
             "best-J run per architecture",
             f"\\begin{{tabular}}{{{spec}}}", r"\hline", " & ".join(cols) + r" \\", r"\hline"]
    for r in rows:
        cells = ([str(r.plant_seed)] if multi else []) + [_tex_escape(row_title(r))]
        if r.seed is None:
            text = (f"diverged in all {r.runs} runs (median at $t = "
                    f"{r.t_diverged_median:.3g}$\\,s)" if r.every_run_diverged
                    else _tex_escape(r.verdict()))
            cells += ["--", f"\\multicolumn{{{len(TABLE_METRICS)}}}{{c}}{{{text}}}"]
        else:
            cells += [str(r.seed)] + [fmt(r.value(m)) for m in TABLE_METRICS]
        if paper:
            cells += [fmt(r.paper.get(m, math.nan)).replace("—", "--") for m in PAPER_METRICS]
        lines.append(" & ".join(cells) + r" \\")
    lines += [r"\hline", r"\end{tabular}", ""]
    return "\n".join(lines)


def summary_markdown(study: Study, summary: pd.DataFrame, improvement: pd.DataFrame,
                     median_runs: Mapping[tuple[str, int], tuple[int, str]] | None = None
                     ) -> str:
    """The distribution summary as Markdown; ``median_runs``: (architecture, plant seed) ->
    (seed, page) of the median-J run, the J table's last column links to it."""
    median_runs = median_runs or {}
    multi = len(study.plant.plant_seeds()) > 1
    text = [f"# Distributions over seeds: {study.name}", "",
            "Per architecture: all stored runs; percentiles are over all runs with a diverged "
            "run counting as +inf (shown as “diverged”), so p50 is the median run, diverged "
            "or not. Values are observed runs (inverted CDF); each column is its own "
            "percentile (the p10 of J and the p10 of ‖e_rms‖ may be different runs).", ""]
    for metric in SUMMARY_METRICS:
        linked = metric == "cost" and bool(median_runs)  # p50 of J: the median-J run
        header = (["plant"] if multi else []) + ["Architecture", "runs", "diverged", "min"] + \
            [f"p{q} [95 % CI]" if q == 50 else f"p{q}" for q in PERCENTILES] + \
            (["median-J run"] if linked else [])
        body = []
        for rec in summary.to_dict("records"):
            body.append(([str(rec["plant_seed"])] if multi else []) + [
                rec["label"], str(rec["runs"]), str(rec["diverged"]),
                num(rec[f"{metric}_min"])] + [_percentile_cell(rec, metric, q)
                                              for q in PERCENTILES])
            if linked:
                run = median_runs.get((rec["architecture"], rec["plant_seed"]))
                body[-1].append("—" if run is None else f"[seed {run[0]}]({run[1]})")
        right = [True] * len(header)
        right[1 if multi else 0] = False
        text += [f"## {METRIC_NAMES[metric]}", "", md_table(header, body, right), ""]
    if len(improvement) and not multi:
        text += ["## ResNet vs the other networks", "",
                 "Decrease of each norm from the other network's to the ResNet's, in percent "
                 "(negative: the ResNet's is larger), at the median runs, with its 95 % "
                 "interval over the seeds in brackets (at the best-J runs: under Table I, "
                 "[table1.md](table1.md)). “—”: the median run of one of the two "
                 "diverged.", "",
                 "### Median runs", "",
                 _improvement_markdown(study, improvement, "median"), "",
                 "### A run of the ResNet vs a run of the other", "",
                 "The probability that a run of the ResNet has the lower norm (from the ranks "
                 "of all runs of the two; a diverged run is worse than every finished run), "
                 "and the runs compared.", "", _p_lower_markdown(study, improvement), ""]
    text += [f"_{BEST_OF_N_NOTE}_", "", f"_{UNCERTAINTY_NOTE}_", ""]
    return "\n".join(text)


def _p_lower_markdown(study: Study, improvement: pd.DataFrame) -> str:
    """One row per other network, one column per metric: P(the ResNet's run is lower)."""
    names = labels(study)
    rows = improvement[improvement["statistic"] == "median"]
    metrics = list(dict.fromkeys(rows["metric"]))
    body = []
    for other, group in rows.groupby("versus", sort=False):
        by_metric = {rec["metric"]: rec for rec in group.to_dict("records")}
        cells = [f"vs {names.get(other, other)}"]
        cells += [num(by_metric[m]["p_resnet_lower"]) for m in metrics]
        rec = group.iloc[0]
        cells.append(f"{rec['runs_resnet']} × {rec['runs_other']}")
        body.append(cells)
    return md_table(["ResNet", *[f"P(lower {METRIC_NAMES[m]})" for m in metrics],
                     "runs compared"], body, [False] + [True] * (len(metrics) + 1))


def _percentile_cell(rec: dict, metric: str, q: int) -> str:
    """A percentile of the summary; the median with its interval."""
    if q != 50:
        return num(rec[f"{metric}_p{q}"])
    return num_ci(rec[f"{metric}_p50"], rec[f"{metric}_p50_lo"], rec[f"{metric}_p50_hi"])


def _improvement_markdown(study: Study, improvement: pd.DataFrame, statistic: str) -> str:
    """One row per other network, one column per metric: "decrease % (paper %)"."""
    names = labels(study)
    rows = improvement[improvement["statistic"] == statistic]
    metrics = list(dict.fromkeys(rows["metric"]))
    body = []
    for other, group in rows.groupby("versus", sort=False):
        by_metric = {rec["metric"]: rec for rec in group.to_dict("records")}
        cells = [f"vs {names.get(other, other)}"]
        for metric in metrics:
            rec = by_metric[metric]
            ours = ("—" if not math.isfinite(rec["improvement_pct"])
                    else f"{pct(rec['improvement_pct'])} %")
            if math.isfinite(rec["improvement_pct"]) and not math.isnan(rec["improvement_lo"]):
                ours += f" [{_end(rec['improvement_lo'])}, {_end(rec['improvement_hi'])}]"
            paper = ("" if not math.isfinite(rec["paper_pct"])
                     else f" ({pct(rec['paper_pct'])} %)")
            cells.append(ours + paper)
        body.append(cells)
    return md_table(["ResNet", *[METRIC_NAMES[m] for m in metrics]], body,
                     [False] + [True] * len(metrics))


def _end(value: float) -> str:
    """An end of a decrease's interval: ``39.51``, ``diverged``-free ``−∞`` / ``100``."""
    if math.isinf(value):
        return "−∞" if value < 0 else "∞"
    return pct(value)


def robustness_table(study: Study, architectures: pd.DataFrame) -> str:
    """Per architecture over the plant draws: where it diverged in every run, where it beats
    ``none``, its medians over the plant draws with their intervals (a Markdown table)."""
    header = ["Architecture", "plants", "all diverged", "beat none", "median best J",
              "median best ‖e_rms‖", "median of median ‖e_rms‖", "diverged runs"]
    body = [[rec["label"], str(rec["plants"]),
             f"{rec['plants_all_diverged']} ({100 * rec['share_all_diverged']:.0f} %)",
             "—" if not math.isfinite(rec["plants_beating_none"])
             else str(int(rec["plants_beating_none"])),
             *[num_ci(rec[c], rec[f"{c}_lo"], rec[f"{c}_hi"])
               for c in ("best_cost_median", "best_e_rms_median", "median_e_rms_median")],
             f"{100 * rec['diverged_share']:.1f} %"]
            for rec in architectures.to_dict("records")]
    return md_table(header, body, [False] + [True] * 7)


def robustness_markdown(study: Study, architectures: pd.DataFrame, spread: pd.DataFrame,
                        lines: Sequence[str]) -> str:
    """Robustness over plant draws as Markdown."""
    n = len(study.plant.plant_seeds())
    text = [f"# Robustness over {n} plant draws: {study.name}", "",
            f"The paper's conclusion rests on one random plant (A, x0, ω). This study draws {n} "
            f"(plant seeds {study.plant.plant_seeds()[0]}..{study.plant.plant_seeds()[-1]}), "
            f"{len(study.monte_carlo.seed_range())} seeds each. Per architecture: on how many "
            "plants it diverged in every run, on how many its best J is below the robust "
            "controller alone (or it finished a run where that diverged), and medians over "
            "the plants (of the best J and ‖e_rms‖: over the plants where it finished a run), "
            "each with its 95 % interval over the plant draws in brackets.",
            "", robustness_table(study, architectures), ""]
    if len(spread):
        names = labels(study)
        header = ["vs", "statistic", "metric", "plants compared", "ResNet better",
                  "median [95 % CI]", "q25", "q75", "min", "max", "paper (one plant)"]
        body = [[names.get(rec["versus"], rec["versus"]), rec["statistic"],
                 METRIC_NAMES[rec["metric"]], f"{rec['plants_defined']} of {rec['plants']}",
                 str(rec["plants_resnet_better"]),
                 _pct_ci(rec["median"], rec["median_lo"], rec["median_hi"])]
                + [_pct1(rec[k]) for k in ("q25", "q75", "min", "max")]
                + ["—" if not math.isfinite(rec["paper_pct"]) else pct(rec["paper_pct"])]
                for rec in spread.to_dict("records")
                if rec["metric"] in ("e_rms", "f_tilde_rms", "cost")]
        text += ["## Decrease of the norms from each network to the ResNet over plants, %", "",
                 "Per plant, the decrease (ResNet vs the other network) at the best-J runs and "
                 "at the median runs; here its spread over the plants where both have the "
                 "run compared, the median with its 95 % interval over those plant draws "
                 "(robustness_spread.csv has ‖u_rms‖ too).", "",
                 md_table(header, body, [False, False, False] + [True] * 8), ""]
    text += [f"- {line}" for line in lines] + ["", f"_{UNCERTAINTY_NOTE}_", ""]
    return "\n".join(text)
