"""How a number is written in a report's tables, a Markdown table, and a CSV at full precision.

:func:`num` writes a value to at most :data:`SIGNIFICANT` significant digits (the tables'),
:func:`fmt` to a fixed number of decimals (the terminal's); both write “—” for NaN and
“diverged” for +inf, and :func:`diverged_cell` is the cell of an architecture whose every run
diverged, ``diverged (t ≈ 0.379 s)``, explained once in a note under its table
(:data:`DIVERGED_NOTE`). A CSV keeps every float as stored (:func:`write_csv`), so it reads
back to the same numbers.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

#: The most significant digits of a number in a report's table.
SIGNIFICANT = 4

#: What a ``diverged (t ≈ …)`` cell means, once under its table.
DIVERGED_NOTE = ("diverged (t ≈ x s): every run of that architecture diverged, x the median "
                 "time of divergence over its runs; it has no best-J run, and its figures show "
                 "its longest-lasting run.")


def _missing(value: float | None) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))


def num(value: float | None, significant: int = SIGNIFICANT) -> str:
    """A number for a table to at most ``significant`` significant digits (``63.46``,
    ``0.2875``, ``25.03``; ``1235`` for 1234.6, an integer part is never cut), “—” for NaN,
    “diverged” for +inf."""
    if _missing(value):
        return "—"
    value = float(value)
    if math.isinf(value):
        return "diverged" if value > 0 else "−∞"
    if value == 0:
        return "0"
    magnitude = math.floor(math.log10(abs(value)))
    decimals = max(0, significant - 1 - magnitude)
    text = f"{value:.{decimals}f}"
    if decimals and len(text.lstrip("-").replace(".", "").lstrip("0")) > significant:
        text = f"{value:.{decimals - 1}f}"  # rounded up a power of ten: 9.9996 -> 10.00
    return text


def num_ci(value: float, low: float, high: float, significant: int = SIGNIFICANT) -> str:
    """:func:`fmt_ci` to at most ``significant`` significant digits each (:func:`num`)."""
    if any(_missing(v) for v in (low, high)) or math.isinf(low) and low == value:
        return num(value, significant)
    return f"{num(value, significant)} [{num(low, significant)}, {num(high, significant)}]"


def pct(value: float, decimals: int = 2) -> str:
    """A percentage's number to ``decimals`` decimals but at most :data:`SIGNIFICANT`
    significant digits (``39.08``, ``1.29``, ``123.5``), “—” where it is not finite."""
    if _missing(value) or math.isinf(value):
        return "—"
    magnitude = math.floor(math.log10(abs(value))) if value else 0
    return f"{value:.{max(0, min(decimals, SIGNIFICANT - 1 - magnitude))}f}"


def paper_num(value: float) -> str:
    """A value of the paper's as it prints it: three decimals, but at most
    :data:`SIGNIFICANT` significant digits (``0.329``, ``0.560``, ``24.33`` of 24.332)."""
    return "—" if _missing(value) else pct(value, 3)


def diverged_cell(t_median: float) -> str:
    """The cell of an architecture whose every run diverged: ``diverged (t ≈ 0.379 s)``."""
    return f"diverged (t ≈ {t_median:.3g} s)"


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
