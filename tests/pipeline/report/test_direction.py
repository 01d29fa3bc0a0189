"""Ties are ties: one tolerance (statistics.REL_TOL) decides lower / higher / equal.

The smoke study's fully-connected J differs from ``none``'s by 2e-10 to 4e-9 (its output is
nearly zero): rounding, not control. A network is below the baseline only beyond a relative
1e-9 of the larger value.
"""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from resnet_mc.pipeline import report as tables
from resnet_mc.pipeline.report.statistics import REL_TOL, below, direction, robustness
from resnet_mc.pipeline.study import parse_study

from .test_tables import STUDY, _frame, _row

INF = math.inf


def test_the_tolerance_is_one_named_constant():
    assert REL_TOL == 1e-9


@pytest.mark.parametrize(("subject", "other", "expected"), [
    (1.0, 2.0, "lower"), (2.0, 1.0, "higher"), (1.0, 1.0, "equal"),
    (5.0, 5.0 + 2e-10, "equal"), (5.0, 5.0 - 4e-9, "equal"),       # within 1e-9 of 5
    (5.0, 5.0 + 6e-9, "lower"), (5.0 + 6e-9, 5.0, "higher"),       # beyond it
    (0.0, 0.0, "equal"), (0.0, 1e-300, "lower"),                   # no absolute tolerance
    (1.0, INF, "lower"), (INF, 1.0, "higher"), (INF, INF, "equal"),  # two diverged runs tie
])
def test_direction(subject, other, expected):
    assert direction(subject, other) == expected


def test_direction_of_nan_is_refused():
    with pytest.raises(ValueError, match="no direction"):
        direction(math.nan, 1.0)


def test_below_agrees_with_direction():
    rng = np.random.default_rng(0)
    bound = 3.0
    values = np.concatenate([bound * (1 + rng.uniform(-5e-9, 5e-9, 200)),
                             rng.uniform(0, 6, 50), [INF, math.nan]])
    expected = [not math.isnan(v) and direction(v, bound) == "lower" for v in values]
    assert below(values, bound).tolist() == expected
    assert below([1.0, INF], INF).tolist() == [True, False]


def test_robustness_counts_a_tie_with_the_baseline_as_no_win():
    """Two plant draws: the fully-connected DNN's best J is the baseline's plus 2e-10 on
    plant 0 and minus 4e-9 on plant 1 (within the tolerance: ties), the ResNet's clearly
    lower on both. Before, the DNN 'beat' the baseline on plant 1."""
    study = parse_study(tomllib.loads(STUDY), file="hand-made.toml", text=STUDY)
    records = []
    for plant in (0, 1):
        base = 10.0 + plant
        tie = base + (2e-10 if plant == 0 else -4e-9)
        for seed in range(10):
            records.append(_row("none", plant, seed, base))
            records.append(_row("fully-connected", plant, seed, tie + seed))
            records.append(_row("resnet", plant, seed, base / 2 + seed))
    frame = _frame(records)
    rows = tables.table1(study, frame)
    summary = tables.distribution_summary(study, frame)
    archs, _ = robustness(study, rows, summary, tables.improvements(study, rows, summary))
    beating = archs.set_index("architecture")["plants_beating_none"]
    assert beating["fully-connected"] == 0
    assert beating["resnet"] == 2
    assert math.isnan(beating["none"])
