"""How a number is written in a report's tables, a Markdown table, and a CSV at full precision.

:func:`fmt` writes “—” for NaN and “diverged” for +inf; a CSV keeps every float as stored
(:func:`write_csv`), so it reads back to the same numbers.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import pandas as pd


def fmt(value: float, digits: int = 3) -> str:
    """A number for a table: ``digits`` decimals, “—” for NaN, “diverged” for +inf."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "—"
    if math.isinf(value):
        return "diverged" if value > 0 else "−∞"
    return f"{value:.{digits}f}"


def fmt_ci(value: float, low: float, high: float, digits: int = 3) -> str:
    """A value and its interval, ``0.311 [0.309, 0.313]`` (:func:`fmt` each); the value alone
    where the interval is NaN, or where the value and the interval are all “diverged”."""
    if any(v is None or math.isnan(v) for v in (low, high)) or math.isinf(low) and low == value:
        return fmt(value, digits)
    return f"{fmt(value, digits)} [{fmt(low, digits)}, {fmt(high, digits)}]"


def md_table(header: Sequence[str], body: Sequence[Sequence[str]],
              right: Sequence[bool]) -> str:
    lines = ["| " + " | ".join(header) + " |",
             "|" + "|".join("---:" if r else "---" for r in right) + "|"]
    lines += ["| " + " | ".join(cells) + " |" for cells in body]
    return "\n".join(lines)


def write_csv(frame: pd.DataFrame, path: Path) -> Path:
    """A CSV with every float at full precision (it reads back to the same numbers)."""
    frame.to_csv(path, index=False, float_format=None)
    return path
