"""Parameter uncertainty of a Python plant: ``params`` entries and ``x0`` drawn per plant seed.

Any entry of a Python plant's ``params`` may be a distribution instead of a number,
``{ uniform = [lo, hi] }``, ``{ normal = [mean, sd] }`` or ``{ lognormal = [mu, sigma] }``
(:class:`Distribution`), and ``x0`` may be ``{ uniform = [[lo_1, …, lo_n], [hi_1, …, hi_n]] }``
(:class:`UniformBox`). Such a plant is one plant per plant seed (``[plant] seed = [0, 20]``
or ``[sweep] plant_seed``): :func:`drawn` gives the params and x0 of a seed, drawn by
:func:`resnet_mc.pipeline.randomness.draw_parameters` (the convention is documented there),
and :func:`drawn_columns` / :func:`drawn_values` the float64 columns of the rows that hold
them, ``param_<name>`` and ``x0_<i>``. Reading the entries from the study file, with one
message for each mistake, is :func:`parameter` and :func:`initial_state`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from resnet_mc.pipeline.randomness import DISTRIBUTIONS, draw_parameters
from resnet_mc.pipeline.study.errors import _describe, _toml
from resnet_mc.pipeline.study.toml_table import _Table

if TYPE_CHECKING:
    from resnet_mc.pipeline.randomness import Plant
    from resnet_mc.pipeline.study.settings import PlantSpec

#: What the two numbers of each distribution are, for messages (and their rule).
_ARGUMENTS = {"uniform": ("lo", "hi"), "normal": ("mean", "sd"), "lognormal": ("mu", "sigma")}
_ALLOWED = "{ uniform = [lo, hi] }, { normal = [mean, sd] } or { lognormal = [mu, sigma] }"
#: Prefixes of the columns of drawn values.
PARAM_COLUMN, X0_COLUMN = "param_", "x0_"


@dataclass(frozen=True)
class Distribution:
    """One drawn parameter: ``kind`` (uniform, normal, lognormal) with its two numbers.

    ``a, b`` are [lo, hi] (lo < hi), [mean, sd] (sd >= 0) or [mu, sigma] (sigma >= 0), the
    arguments of numpy's ``Generator.uniform``, ``normal`` and ``lognormal``.
    """

    kind: str
    a: float
    b: float

    def canonical(self) -> dict[str, list[float]]:
        """As written in the study file (and in its canonical form): ``{"uniform": [a, b]}``."""
        return {self.kind: [self.a, self.b]}


@dataclass(frozen=True)
class UniformBox:
    """A drawn initial state: x0_i ~ U(lo_i, hi_i), drawn as one ``rng.uniform(lo, hi)``."""

    lo: tuple[float, ...]
    hi: tuple[float, ...]

    def canonical(self) -> dict[str, list[list[float]]]:
        return {"uniform": [list(self.lo), list(self.hi)]}

    def __len__(self) -> int:
        return len(self.lo)


def is_drawn(plant: PlantSpec) -> bool:
    """Whether a plant has a distribution (in ``params`` or as ``x0``): one plant per seed."""
    return isinstance(plant.x0, UniformBox) or any(
        isinstance(value, Distribution) for _, value in plant.params)


def drawn(params: tuple[tuple[str, Any], ...], x0: tuple[float, ...] | UniformBox,
          plant_seed: int | None) -> tuple[tuple[tuple[str, float], ...], np.ndarray]:
    """``params`` and ``x0`` of the plant of ``plant_seed``: each distribution drawn.

    Without a distribution they are returned as they are (``plant_seed`` is then None).
    """
    entries = [(value.kind, value.a, value.b) for _, value in params
               if isinstance(value, Distribution)]
    box = (x0.lo, x0.hi) if isinstance(x0, UniformBox) else None
    if not entries and box is None:
        return params, np.array(x0, dtype=np.float64)
    assert plant_seed is not None, "a drawn plant needs its plant seed"
    values, drawn_x0 = draw_parameters(plant_seed, entries, box)
    draws = iter(values)
    fixed = tuple((name, next(draws) if isinstance(value, Distribution) else value)
                  for name, value in params)
    return fixed, np.array(x0, dtype=np.float64) if drawn_x0 is None else drawn_x0


def drawn_columns(plant: PlantSpec) -> tuple[str, ...]:
    """The columns of the drawn values: ``param_<name>`` per distribution, in the file's order,
    then ``x0_0 … x0_{n-1}`` for a drawn x0; none for a plant without distributions."""
    if plant.kind != "python":
        return ()
    names = [PARAM_COLUMN + name for name, value in plant.params
             if isinstance(value, Distribution)]
    if isinstance(plant.x0, UniformBox):
        names += [f"{X0_COLUMN}{i}" for i in range(len(plant.x0))]
    return tuple(names)


def drawn_values(spec: PlantSpec, plant: Plant) -> dict[str, float]:
    """The values of :func:`drawn_columns` of the plant instance ``plant`` of ``spec``."""
    if spec.kind != "python":
        return {}
    values = dict(plant.params)
    row = {PARAM_COLUMN + name: float(values[name]) for name, value in spec.params
           if isinstance(value, Distribution)}
    if isinstance(spec.x0, UniformBox):
        row.update({f"{X0_COLUMN}{i}": float(v) for i, v in enumerate(plant.x0)})
    return row


# -- reading the study file ------------------------------------------------------------------


def parameter(table: _Table, name: str, value: Any) -> float | Distribution:
    """Entry ``name`` of ``params`` (``table`` is the params table): a number or a
    distribution, checked."""
    if not isinstance(value, dict):
        return table.number(name)
    where = table.path(name)
    if len(value) != 1:
        table.fail(name, f"must be a number or one distribution, {_ALLOWED}; got a table with "
                         f"{len(value)} keys ({', '.join(value) or 'none'})")
    [(kind, numbers)] = value.items()
    if kind not in DISTRIBUTIONS:
        table.fail(name, f"unknown distribution {kind!r}; allowed: {_ALLOWED}")
    first, second = _ARGUMENTS[kind]
    inner = _Table(value, where, table.file, (kind,))
    if not isinstance(numbers, list) or len(numbers) != 2 \
            or any(isinstance(v, list | dict) for v in numbers):
        inner.fail(kind, f"must be [{first}, {second}], two numbers, e.g. "
                         f"{{ {kind} = {_example(kind)} }}; got {_shown(numbers)}")
    pair = _Table({first: numbers[0], second: numbers[1]}, f"{where}.{kind}", table.file,
                  (first, second))
    a, b = pair.number(first), pair.number(second)
    if kind == "uniform" and not a < b:
        inner.fail(kind, f"lo must be < hi; got [{a!r}, {b!r}]")
    if kind == "uniform" and not math.isfinite(b - a):
        inner.fail(kind, f"hi - lo must be a finite number (numpy draws lo + (hi - lo) u); "
                         f"got [{a!r}, {b!r}]")
    if kind != "uniform" and b < 0:
        inner.fail(kind, f"{second} must be >= 0; got [{a!r}, {b!r}]")
    return Distribution(kind, a, b)


def initial_state(table: _Table, value: Any) -> UniformBox:
    """``x0 = { uniform = [[lo_1, …], [hi_1, …]] }`` (``table`` is ``[plant]``), checked;
    ``max_n`` bounds n as for a fixed x0."""
    from resnet_mc.pipeline.study.limits import MAX_N

    allowed = "{ uniform = [[lo_1, ..., lo_n], [hi_1, ..., hi_n]] }"
    if list(value) != ["uniform"]:
        table.fail("x0", f"must be a list of numbers or {allowed}; got a table with keys "
                         f"{', '.join(value) or '(none)'}")
    bounds = value["uniform"]
    inner = _Table(value, table.path("x0"), table.file, ("uniform",))
    if not (isinstance(bounds, list) and len(bounds) == 2
            and all(isinstance(b, list) and b for b in bounds)
            and len(bounds[0]) == len(bounds[1])):
        inner.fail("uniform", f"must be [[lo_1, ..., lo_n], [hi_1, ..., hi_n]], two lists of "
                              f"n numbers each, e.g. x0 = {{ uniform = [[-1.0, -1.0], [1.0, "
                              f"1.0]] }}; got {_shown(bounds)}")
    if len(bounds[0]) > MAX_N:
        inner.fail("uniform", f"has {len(bounds[0])} entries per bound; at most {MAX_N} (the "
                              "largest n)")
    lo, hi = (tuple(_Table({str(i): v for i, v in enumerate(bound)},
                           f"{table.path('x0')}.uniform[{side}]", table.file,
                           tuple(str(i) for i in range(len(bound)))).number(str(i))
                    for i in range(len(bound)))
              for side, bound in enumerate(bounds))
    for i, (a, b) in enumerate(zip(lo, hi, strict=True)):
        if not (a < b and math.isfinite(b - a)):
            inner.fail("uniform", f"lo must be < hi, hi - lo finite, in every state; state {i} "
                                  f"has lo = {a!r}, hi = {b!r}")
    return UniformBox(lo, hi)


def _example(kind: str) -> str:
    return {"uniform": "[0.1, 0.3]", "normal": "[1.0, 0.1]", "lognormal": "[0.0, 0.1]"}[kind]


def _shown(value: Any) -> str:
    return _toml(value) if isinstance(value, list) else _describe(value)
