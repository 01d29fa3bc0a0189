"""The metrics ``mc report`` tabulates, and how each is written in a table.

One place for the column sets of Table I, of the paper's values, of the distribution summary
and of the comparisons; each metric's name in Markdown and LaTeX; and the caveat that every
table of best-of-N runs carries.
"""

from __future__ import annotations

#: The metrics of Table I, in its column order.
TABLE_METRICS: tuple[str, ...] = ("cost", "e_rms", "f_tilde_rms", "u_rms", "e_tail_max")
#: The metrics the paper gives per architecture.
PAPER_METRICS: tuple[str, ...] = ("e_rms", "f_tilde_rms", "u_rms")
#: The metrics of the distribution summary, and its percentiles.
SUMMARY_METRICS: tuple[str, ...] = ("cost", "e_rms", "f_tilde_rms", "u_rms")
PERCENTILES: tuple[int, ...] = (10, 50, 90)
#: The metrics whose decrease (ResNet vs fully-connected) is reported.
IMPROVEMENT_METRICS: tuple[str, ...] = ("e_rms", "f_tilde_rms", "u_rms", "cost")

#: How each metric is written in a table.
METRIC_NAMES = {"cost": "J", "e_rms": "‖e_rms‖", "f_tilde_rms": "‖f̃_rms‖",
                "u_rms": "‖u_rms‖", "e_tail_max": "max ‖e‖, t ≥ T/2"}
#: The same in LaTeX.
TEX_NAMES = {"cost": "$J$", "e_rms": r"$\|e_{\mathrm{rms}}\|$",
             "f_tilde_rms": r"$\|\tilde{f}_{\mathrm{rms}}\|$", "u_rms": r"$\|u_{\mathrm{rms}}\|$",
             "e_tail_max": r"$\max_{t\geq T/2}\|e\|$"}

#: The caveat on best-of-N statistics, under every table of best runs.
BEST_OF_N_NOTE = (
    "The best of N runs is an optimistic statistic: it is the luckiest draw of initial "
    "weights, and it improves as N grows. The median run is the typical one; both are shown "
    "in summary.md.")
