"""``mc compare A B``: two studies' shared architectures side by side (docs/compare.md).

:func:`build_comparison` (:mod:`~.build`) writes ``<results>/compare/<A>-vs-<B>/``: per
shared architecture, plant draw and metric the two medians with their intervals, the
difference B − A and the relative change with theirs, and P(B lower) (:mod:`~.numbers`);
which settings differ, from the canonical forms (:mod:`~.settings`); the sentences as
records (:mod:`~.claims`) and the page (:mod:`~.markdown`, then the reports' page writer).
"""

from resnet_mc.pipeline.report.compare.build import (
    CompareError,
    Comparison,
    build_comparison,
    default_folder,
)
from resnet_mc.pipeline.report.compare.numbers import comparison_frame, difference_ci
from resnet_mc.pipeline.report.compare.settings import SettingDiff, settings_diff

__all__ = ["CompareError", "Comparison", "SettingDiff", "build_comparison",
           "comparison_frame", "default_folder", "difference_ci", "settings_diff"]
