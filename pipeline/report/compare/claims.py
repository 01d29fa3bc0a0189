"""The comparison's statements as records: for each shared architecture, plant draw and
headline metric (J and ‖e_rms‖), the decrease of B's median run from A's and P(B lower)
(:func:`comparison_claims`), rendered by the reports' one renderer.

Study B's architecture is the ``subject`` (``B:name``) and study A's the ``other`` and the
``base`` (``A:name``): a ``decrease`` claim's ``value`` is 100 (a − b) / a, so a negative
value reads “higher than”, and its interval is ``decrease_ci(b, a)`` (:mod:`~.uncertainty`);
a ``probability`` claim's ``value`` is ``p_b_lower``. Where a median run diverged there is
no decrease: a ``no-comparison`` claim says whose (``reason = "median-diverged"``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import pandas as pd

from resnet_mc.pipeline.report.claims import TOLERANCE, Claim, direction

#: The metrics the comparison's sentences are about (every metric is in its table).
HEADLINE_METRICS: tuple[str, ...] = ("cost", "e_rms")


def comparison_claims(name: str, studies: tuple[str, str], frame: pd.DataFrame,
                      labels: tuple[Mapping[str, str], Mapping[str, str]],
                      several_plants: bool) -> list[Claim]:
    """The claims of ``frame`` (:func:`~.numbers.comparison_frame`, whose numbers they
    state: the decrease is its ``relative_pct`` negated, with its interval) for the headline
    metrics; ``labels`` each study's architecture labels, ``name`` the comparison's."""
    a_name, b_name = studies
    claims: list[Claim] = []
    for rec in frame.to_dict("records"):
        if rec["metric"] not in HEADLINE_METRICS:
            continue
        arch, metric = rec["architecture"], rec["metric"]
        plant = None if pd.isna(rec["plant_seed"]) else int(rec["plant_seed"])
        common = dict(
            study=name, metric=metric, statistic="median",
            subject=f"{b_name}:{arch}", other=f"{a_name}:{arch}",
            subject_label=f"{labels[1][arch]} of {b_name}",
            other_label=f"{labels[0][arch]} of {a_name}",
            plant_seed=plant if several_plants else None,
            where=f"plant draw {plant}" if several_plants else None)
        ma, mb = rec["median_a"], rec["median_b"]
        if math.isfinite(ma) and math.isfinite(mb):
            # the decrease of B from A is the relative change negated (exactly, in floats)
            low, high = -rec["relative_pct_hi"], -rec["relative_pct_lo"]
            claims.append(Claim(
                kind="decrease", **common, subject_value=mb, other_value=ma,
                value=-rec["relative_pct"], base=f"{a_name}:{arch}",
                direction=direction(mb, ma),
                interval=None if math.isnan(low) else (low, high),
                level=_level(rec["relative_pct_level"]), method=rec["relative_pct_method"],
                n=int(rec["relative_pct_n"]), unit="run", over="of each study",
                tolerance=TOLERANCE))
        else:
            which = " and ".join(s for s, m in ((a_name, ma), (b_name, mb))
                                 if not math.isfinite(m))
            claims.append(Claim(
                kind="no-comparison", **common, reason="median-diverged",
                extra={"which": which, "subject_runs": rec["runs_b"],
                       "other_runs": rec["runs_a"], "subject_diverged": rec["diverged_b"],
                       "other_diverged": rec["diverged_a"]}))
        claims.append(Claim(
            kind="probability", **{**common, "statistic": "p-lower"}, value=rec["p_b_lower"],
            n=rec["runs_a"] * rec["runs_b"], unit="pair",
            extra={"subject_runs": rec["runs_b"], "other_runs": rec["runs_a"]}))
    return claims


def _level(value: object) -> float | None:
    return None if value is None or (isinstance(value, float) and math.isnan(value)) \
        else float(value)
