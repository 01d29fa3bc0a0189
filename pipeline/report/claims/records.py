"""A report's statements as records (:class:`Claim`) and ``claims.json``
(:func:`write_claims`, :func:`read_claims`, :func:`from_record`).

Every sentence of a report's "What the data support" is a claim first: what it compares
(``subject`` vs ``other``, a metric at a statistic), the values, the number it states
(``value``: a decrease in percent against ``base``, a count, a bound, a probability) and the
sample behind it (``n``, an interval with its ``level`` and ``method``). The sentence is
:func:`render` of the record and nothing else, so it cannot say more than the record, word a
decrease against the wrong base or call a tie a decrease; ``tests/pipeline/report/
test_claims_committed.py`` re-derives every committed claim from its report's CSV files.

Kinds (``kind``) and what ``value`` is:

- ``decrease``: two architectures' ``metric`` at the best-J or median runs of a plant draw;
  ``value`` = 100 (b - s) / b, b the value of ``base`` (``other``), s the subject's.
- ``median-decrease``: the median over plant draws of the per-draw decrease; ``n`` the
  draws compared, ``interval`` over those draws.
- ``count``: ``value`` of ``n`` runs, plant draws or pairs; ``counts`` says what is counted
  (``lower`` beyond the tolerance, ``finished``, ``all-diverged``, ``below`` / ``tie`` the
  baseline's J, …), ``statistic`` at which runs, ``unit`` and ``over`` what ``n`` counts.
- ``bound``: ``subject_value`` is a run's max ‖e(t)‖ over the second half of the horizon,
  ``value`` the bound as printed, rounded up so that it is true of the value.
- ``divergence``: ``subject`` diverged in all ``n`` runs, ``value`` the median time.
- ``probability``: ``value`` the chance that a run of ``subject`` has the lower ``metric``.
- ``no-comparison``: why no decrease is defined (``reason``).
- ``design``: what the study is (grid points, plant draws, seeds), and the paper's claim.
- ``share``: the decomposition (:mod:`~.decomposition_sentences`): learning's share of the
  decrease, where the comparator diverged; ``extra`` holds the spread's rows it speaks of.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from resnet_mc.pipeline.report.statistics import REL_TOL

#: Two values are ``equal`` where they differ by at most this, relative to the larger.
TOLERANCE = REL_TOL
#: The kinds of claim, in the order :func:`render` knows them.
KINDS = ("decrease", "median-decrease", "count", "bound", "divergence", "probability",
         "no-comparison", "design", "share", "best-of-n")
#: Decimals of a bound as printed (``stays below 0.147``).
BOUND_DIGITS = 3


@dataclass(frozen=True)
class Claim:
    """One statement of a report; :attr:`text` is :func:`render` of the rest.

    ``point`` is a grid point's swept settings (``{"sigma_e": 5.0}``), ``where`` the same
    (or the plant draw) in words; ``run`` names a run that is not a best-J one (another
    study's best weights); ``extra`` holds what a kind needs beyond the common fields.
    """

    kind: str
    study: str
    counts: str | None = None
    metric: str | None = None
    statistic: str | None = None
    subject: str | None = None
    other: str | None = None
    subject_label: str | None = None
    other_label: str | None = None
    subject_value: float | None = None
    other_value: float | None = None
    value: float | None = None
    base: str | None = None
    direction: str | None = None
    interval: tuple[float, float] | None = None
    level: float | None = None
    method: str | None = None
    n: int | None = None
    unit: str | None = None
    over: str | None = None
    tolerance: float | None = None
    plant_seed: int | None = None
    point: Mapping[str, Any] | None = None
    where: str | None = None
    seed: int | None = None
    run: str | None = None
    paper_value: float | None = None
    reason: str | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)

    @property
    def id(self) -> str:
        """Stable across re-runs: from what the claim is about, never its position."""
        parts = [self.kind, self.counts, self.metric, self.statistic, self.subject,
                 self.other]
        if self.run:
            parts.append(_slug(self.run))
        if self.plant_seed is not None:
            parts.append(f"plant-{self.plant_seed}")
        for key, value in (self.point or {}).items():
            parts.append(f"{key}={_number(value)}")
        return f"{self.study}/" + "-".join(str(p) for p in parts if p is not None)

    @property
    def text(self) -> str:
        from resnet_mc.pipeline.report.claims.sentences import render

        return render(self)

    def __str__(self) -> str:
        return self.text

    def record(self) -> dict[str, Any]:
        """The claim as claims.json holds it: every field, ``id`` and ``text``."""
        out = {f.name: _plain(getattr(self, f.name)) for f in fields(self)}
        # an end where some resamples diverged is ±inf: "inf" / "-inf" (JSON has no inf)
        out["interval"] = (None if self.interval is None else
                           [_end(v) for v in self.interval])
        return out | {"id": self.id, "text": self.text}


def _end(value: float) -> float | str | None:
    value = float(value)
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return None if math.isnan(value) else value


def _slug(text: str) -> str:
    return "-".join("".join(c if c.isalnum() else " " for c in text.lower()).split())


def _number(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def _plain(value: Any) -> Any:
    """JSON's value: numpy scalars as Python ones, non-finite floats as null."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def claims_json(claims: Iterable[Claim]) -> str:
    """The records of ``claims``, in report order, keys sorted, floats as Python's repr."""
    records = [c.record() for c in claims]
    ids = [r["id"] for r in records]
    twice = sorted({i for i in ids if ids.count(i) > 1})
    if twice:  # a programming error: two statements about the same thing
        raise ValueError(f"claims with the same id: {', '.join(twice)}")
    return json.dumps(records, sort_keys=True, indent=1, ensure_ascii=False,
                      allow_nan=False) + "\n"


def write_claims(claims: Iterable[Claim], path: Path) -> Path:
    path.write_text(claims_json(claims), encoding="utf-8")
    return path


def read_claims(path: Path) -> list[dict[str, Any]]:
    return json.loads(path.read_text(encoding="utf-8"))


def from_record(record: Mapping[str, Any]) -> Claim:
    """The claim a claims.json record holds (its ``id`` and ``text`` are recomputed)."""
    names = {f.name for f in fields(Claim)}
    values = {k: v for k, v in record.items() if k in names}
    if values.get("interval") is not None:
        values["interval"] = tuple(math.nan if v is None else float(v)
                                   for v in values["interval"])
    return Claim(**values)


def bound_above(value: float, digits: int = BOUND_DIGITS) -> float:
    """The least number of ``digits`` decimals above ``value`` (strictly): the bound a
    sentence may print ("stays below 0.147" for 0.1461149)."""
    scale = 10 ** digits
    bound = math.ceil(value * scale) / scale
    while float(f"{bound:.{digits}f}") <= value:
        bound = (round(bound * scale) + 1) / scale
    return float(f"{bound:.{digits}f}")


__all__ = ["KINDS", "TOLERANCE", "Claim", "bound_above", "claims_json", "from_record",
           "read_claims", "write_claims"]
