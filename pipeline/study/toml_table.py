"""One TOML table under validation: typed getters whose errors name the key.

``_Table`` checks a table's keys against the allowed ones (an unknown key is an error, never
ignored, and a close match is suggested) and reads each value as a number, an integer, a
string, a name, a seed range or a sub-table, raising
:class:`~resnet_mc.pipeline.study.errors.StudyError` with the dotted key and what is
allowed. A boolean is never a number (in Python ``True`` is an ``int``), and a number is
finite. ``_REQUIRED`` is the default of a key that must be given.
"""

from __future__ import annotations

import difflib
import math
import re
from typing import Any, NoReturn

from resnet_mc.pipeline.study.errors import StudyError, _describe, _toml
from resnet_mc.pipeline.study.limits import MAX_SEED

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")
_NAME_RULE = "letters, digits and _ . + - (not starting with a punctuation mark)"
_REQUIRED: Any = object()


class _Table:
    """One TOML table under validation: typed getters that raise :class:`StudyError`."""

    def __init__(self, data: Any, key: str, file: str, allowed: tuple[str, ...]) -> None:
        self.key, self.file, self.allowed = key, file, allowed
        if not isinstance(data, dict):
            self.fail("", f"must be a table; got {_describe(data)}")
        self.data: dict[str, Any] = data
        for name in data:
            if name not in allowed:
                close = difflib.get_close_matches(name, allowed, n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                where = f"[{key}]" if key else "the top level"
                self.fail(name, f"unknown key{hint}; allowed in {where}: {', '.join(allowed)}")

    def path(self, name: str) -> str:
        return f"{self.key}.{name}" if self.key and name else (self.key or name)

    def fail(self, name: str, message: str) -> NoReturn:
        raise StudyError(self.file, self.path(name), message)

    def has(self, name: str) -> bool:
        return name in self.data

    def _get(self, name: str, default: Any, what: str, example: str) -> Any:
        if name in self.data:
            return self.data[name]
        if default is _REQUIRED:
            self.fail(name, f"missing; required: {what} (e.g. {name} = {example})")
        return default

    def number(self, name: str, default: Any = _REQUIRED, *, minimum: float | None = None,
               positive: bool = False, example: str = "1.0") -> float:
        value = self._get(name, default, "a number", example)
        if isinstance(value, bool) or not isinstance(value, int | float):
            self.fail(name, f"must be a number; got {_describe(value)}")
        try:
            value = float(value)
        except OverflowError:  # an integer beyond any float
            self.fail(name, f"must be a finite number; got an integer of {len(str(value))} "
                            "digits")
        if not math.isfinite(value):
            self.fail(name, f"must be a finite number; got {value}")
        if positive and value <= 0:
            self.fail(name, f"must be > 0; got {value!r}")
        if minimum is not None and value < minimum:
            self.fail(name, f"must be >= {minimum:g}; got {value!r}")
        return value

    def integer(self, name: str, default: Any = _REQUIRED, *, minimum: int = 1,
                maximum: int | None = None, why: str = "", example: str = "10") -> int:
        """An integer in ``[minimum, maximum]``; ``why`` (e.g. ``" (the plant's A is n x
        6n)"``) follows the maximum in the message."""
        value = self._get(name, default, f"an integer >= {minimum}", example)
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(name, f"must be an integer >= {minimum}; got {_describe(value)}")
        if value < minimum:
            self.fail(name, f"must be an integer >= {minimum}; got {value}")
        if maximum is not None and value > maximum:
            self.fail(name, f"must be an integer <= {maximum}{why}; got {value}")
        return value

    def string(self, name: str, default: Any = _REQUIRED, *,
               choices: tuple[str, ...] | None = None, example: str = '"text"') -> str:
        allowed = f"one of {', '.join(choices)}" if choices else "a string"
        value = self._get(name, default, allowed, example)
        if not isinstance(value, str):
            self.fail(name, f"must be {allowed}; got {_describe(value)}")
        if choices and value not in choices:
            self.fail(name, f"unknown value {value!r}; allowed: {', '.join(choices)}")
        return value

    def name(self, name: str) -> str:
        value = self.string(name, example='"resnet"')
        if not _NAME.match(value):
            self.fail(name, f"{value!r} is not a valid name; use {_NAME_RULE}")
        return value

    def seed_range(self, name: str, *, count_means_range: bool, example: str) -> tuple[int, int]:
        """``N`` (→ ``[0, N)`` or ``[N, N+1)``) or ``[first, last_exclusive]``."""
        value = self._get(name, _REQUIRED, "an integer or [first, last_exclusive]", example)
        single = "a count of seeds N (runs 0..N-1)" if count_means_range else "a seed"
        allowed = f"{single} or [first, last_exclusive] with 0 <= first < last"
        seeds: tuple[int, int] | None = None
        if isinstance(value, int) and not isinstance(value, bool):
            if count_means_range and value >= 1:
                seeds = (0, value)
            if not count_means_range and value >= 0:
                seeds = (value, value + 1)
        elif (
            isinstance(value, list) and len(value) == 2
            and all(isinstance(v, int) and not isinstance(v, bool) for v in value)
            and 0 <= value[0] < value[1]
        ):
            seeds = (value[0], value[1])
        if seeds is None:
            self.fail(name, f"must be {allowed}; got {_describe(value)}")
        if (value[1] if isinstance(value, list) else value) > MAX_SEED:
            self.fail(name, f"must be {allowed}, each at most {MAX_SEED} (2**63 - 1: seeds are "
                            f"stored as int64); got {_toml(value)}")
        return seeds

    def table(self, name: str, allowed: tuple[str, ...], *, required: bool = True) -> _Table:
        if name not in self.data:
            if required:
                self.fail(name, f"missing; required: a [{self.path(name)}] table "
                                f"with keys {', '.join(allowed)}")
            return _Table({}, self.path(name), self.file, allowed)
        return _Table(self.data[name], self.path(name), self.file, allowed)
