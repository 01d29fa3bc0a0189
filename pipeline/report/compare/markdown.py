"""The comparison's ``index.md``: what the data support (the claims), the two studies side
by side, the settings that differ, what is not compared, how the numbers are made, and the
files (:func:`comparison_markdown`).

Numbers are written with at most 4 significant digits (:func:`sig`); the CSV beside the page
holds them at full precision.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import pandas as pd

from resnet_mc.pipeline.report.claims import Claim
from resnet_mc.pipeline.report.compare.settings import SettingDiff
from resnet_mc.pipeline.report.metrics import METRIC_NAMES
from resnet_mc.pipeline.report.page.cells import md_table
from resnet_mc.pipeline.report.uncertainty import N_RESAMPLES, SEED


def sig(value: float | None, digits: int = 4, signed: bool = False) -> str:
    """``value`` to ``digits`` significant digits; “—” for NaN, “diverged” for +inf."""
    if value is None or math.isnan(value):
        return "—"
    if math.isinf(value):
        return ("+∞" if signed else "diverged") if value > 0 else "−∞"
    # "#": keep trailing zeros (3.900, not 3.9), so every cell shows its 4 digits
    text = f"{value:+#.{digits}g}" if signed else f"{value:#.{digits}g}"
    text = text.rstrip(".") if "e" not in text else text
    return text.replace("-", "−")


def _with_interval(rec: dict, prefix: str, signed: bool = False) -> str:
    value, low, high = rec[prefix], rec[f"{prefix}_lo"], rec[f"{prefix}_hi"]
    if math.isnan(low) or math.isnan(high):
        return sig(value, signed=signed)
    if rec[f"{prefix}_level"] is None or (isinstance(rec[f"{prefix}_level"], float)
                                          and math.isnan(rec[f"{prefix}_level"])):
        mark = "†"  # no level: a range, or a bootstrap of fewer than 6 runs on a side
    else:
        mark = ""
    return (f"{sig(value, signed=signed)} [{sig(low, signed=signed)}, "
            f"{sig(high, signed=signed)}]{mark}")


def _lead(rec: dict, several_plants: bool) -> list[str]:
    return [rec["architecture"], *([str(rec["plant_seed"])] if several_plants else []),
            METRIC_NAMES[rec["metric"]]]


def side_by_side(frame: pd.DataFrame, names: tuple[str, str], several_plants: bool
                 ) -> tuple[str, str]:
    """The two tables of :func:`~.numbers.comparison_frame`, one row per architecture,
    plant draw and metric: the medians of A and B (with their runs), and B against A."""
    a, b = names
    lead = ["architecture", *(["plant"] if several_plants else []), "metric"]
    left = [False, *([True] if several_plants else []), False]
    records = frame.to_dict("records")
    medians = md_table(
        [*lead, "runs A", f"median A ({a})", "runs B", f"median B ({b})"],
        [[*_lead(r, several_plants), str(r["runs_a"]), _with_interval(r, "median_a"),
          str(r["runs_b"]), _with_interval(r, "median_b")] for r in records],
        [*left, True, True, True, True])
    versus = md_table(
        [*lead, "B − A", "B vs A (% of A)", "P(B lower)"],
        [[*_lead(r, several_plants), _with_interval(r, "difference", signed=True),
          _with_interval(r, "relative_pct", signed=True), f"{r['p_b_lower']:.3f}"]
         for r in records],
        [*left, True, True, True])
    return medians, versus


def settings_table(diff: Sequence[SettingDiff], names: tuple[str, str]) -> str:
    """The settings that differ, one row each (values as JSON), or a line that none do."""
    if not diff:
        return "No setting differs: the two studies' canonical forms are the same but for " \
               "their names."
    return md_table(["setting", f"A ({names[0]})", f"B ({names[1]})"],
                    [[f"`{d.key}`", f"`{d.a}`", f"`{d.b}`"] for d in diff],
                    [False, False, False])


def method_note(names: tuple[str, str]) -> str:
    a, b = names
    return (
        f"A is {a}, B is {b}. Every number is over the runs of one plant draw, the two "
        "studies' runs matched by plant seed (never pooled over plant draws); a diverged "
        "run counts as +inf. The median is the median run (rank ⌈n/2⌉), with the reports' "
        "interval: the 95 % percentile bootstrap of scipy.stats.bootstrap over the seeds "
        f"({N_RESAMPLES} resamples, a generator seeded {SEED}; below 6 runs the range, "
        "marked †). B − A is the difference of the two medians in the metric's units, and "
        "“% of A” the same relative to A's median, 100 (B − A) / A; their intervals resample "
        "each study's runs on their own (the studies are independent draws), 2,000 times from "
        f"a generator seeded {SEED} (the same resamples for both), 95 % percentile; † marks "
        "one with fewer than 6 runs on a side (no level). A resample whose median run "
        "diverged in one study only is ±∞; where both diverged it is taken at either end. "
        "P(B lower): the chance that a run of B has a lower value than a run of A, "
        "Mann–Whitney U / (n_A n_B), ties counting ½, a diverged run worse than every "
        "finished one (two diverged runs tie). The settings that differ are from the two "
        "studies' canonical forms (the form their hashes are of): description and the "
        "[report] roles are not in it.")


def comparison_markdown(*, title: str, studies: Sequence[dict], claims: Sequence[Claim],
                        tables: tuple[str, str], settings: str, not_compared: Sequence[str],
                        files: Sequence[tuple[str, str]], names: tuple[str, str],
                        notes: Sequence[str] = ()) -> str:
    """``index.md``; ``studies`` (A, B) each with ``path``, ``name``, ``hash``, ``runs``."""
    lines = [f"# {title}", ""]
    for side, s in zip("AB", studies, strict=True):
        lines.append(f"- **{side}**: {s['name']} (`{s['path']}`, hash `{s['hash']}`, "
                     f"{s['runs']} runs stored)")
    lines += [f"- **Note**: {note}." for note in notes]
    lines += ["", "B − A throughout; a relative change is of A's value (base A).", "",
              "## What the data support", ""]
    lines += [f"- {c.text}" for c in claims] or ["- Nothing to state."]
    lines += ["", "## Side by side", "", "The median run of each study, with its interval:", "",
              tables[0], "", "## B against A", "",
              "The difference of the medians, the same in % of A's, and the chance that a run "
              "of B has the lower value than a run of A:", "", tables[1], "",
              "## Settings that differ", "", settings, ""]
    if not_compared:
        lines += ["## Not compared", "", *[f"- {line}" for line in not_compared], ""]
    # folded: the definitions are docs/compare.md's; the page shows them on a click
    lines += ["## How the numbers are made", "", "<details>",
              "<summary>Medians, intervals, B − A, % of A, P(B lower), settings</summary>", "",
              method_note(names), "", "</details>", "", "## Files", ""]
    lines += [f"- [{name}]({name}): {what}" for name, what in files]
    return "\n".join(lines) + "\n"
