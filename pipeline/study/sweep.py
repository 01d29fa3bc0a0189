"""Sweeps: the settings a ``[sweep]`` may vary, :class:`Sweep` itself, and reading the table.

A ``[sweep]`` table gives some settings (:data:`SWEEPABLE`, the scenario's
:data:`SCENARIO_SWEEPABLE`, and a Python plant's parameters as ``params.<name>``) as lists of
values; the study is then the Cartesian product of the swept values (its grid points) ×
plant draws × architectures × seeds. ``_sweep`` checks the table as lists (known keys, not
empty, no value twice, a key swept and not also set), and swept plant seeds become the
study's plant draws; ``_at_point`` turns an error found at one grid point into an error of
the swept value behind it (``sweep.dt[2]``). :data:`PARAMETER_COLUMNS` are the settings every
result row carries; a swept scenario setting is a column of its study's rows only
(:func:`scenario_columns`), so that the rows of every other study keep their schema.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, fields
from itertools import product
from typing import Any

from resnet_mc.pipeline.study.errors import StudyError, _describe, _toml
from resnet_mc.pipeline.study.limits import MAX_SEED
from resnet_mc.pipeline.study.plants import UnreadParameter
from resnet_mc.pipeline.study.settings import _TABLE_KEYS, Controller
from resnet_mc.pipeline.study.toml_table import _Table

#: The settings a ``[sweep]`` may vary, by the name they have in ``[sweep]`` (which is also
#: their column in the result rows) -> (their table, their key in it).
SWEEPABLE: dict[str, tuple[str, str]] = {
    **{f.name: ("controller", f.name) for f in fields(Controller)
       if f.name not in ("robust", "robust_width", "theta_bar")},
    "q": ("cost", "q"),
    "r": ("cost", "r"),
    "dt": ("simulation", "dt"),
    "weight_init": ("monte_carlo", "weight_init"),
    "plant_seed": ("plant", "seed"),
}

#: The settings stored in a column of every result row, swept or not, so that rows can be
#: grouped by any of them (``plant_seed``, the other sweepable setting, is a column too).
PARAMETER_COLUMNS: tuple[str, ...] = (
    "dt", "adaptation", "sigma_e", "sigma_s", "gamma", "sigma_theta", "gradient_layout",
    "weight_init", "q", "r",
)

#: The scenario's settings a ``[sweep]`` may vary, by their name in ``[sweep]`` (and their
#: column) -> (their table, their key in it). Numbers, each a float64 column of the rows of
#: a study that sweeps it (:func:`scenario_columns`).
SCENARIO_SWEEPABLE: dict[str, tuple[str, str]] = {
    "plant_bound": ("plant", "bound"),
    "omega_max": ("reference", "omega_max"),
    "reference_offset": ("reference", "offset"),
    "reference_amplitude": ("reference", "amplitude"),
    "reference_phase": ("reference", "phase"),
    "disturbance_amplitude": ("disturbance", "amplitude"),
    "disturbance_frequency": ("disturbance", "frequency"),
    "disturbance_intensity": ("disturbance", "intensity"),
    "measurement_noise": ("disturbance", "measurement_noise"),
    "robust_width": ("controller", "robust_width"),
    "theta_bar": ("controller", "theta_bar"),
}
#: A Python plant's parameter ``rho`` is swept as ``params.rho`` (``[sweep.params] rho = …``).
PARAMS_PREFIX = "params."


def sweep_home(key: str) -> tuple[str, str]:
    """(table, key) of the setting that swept ``key`` varies (``params.rho``: ("plant",
    "params.rho")); KeyError for a key no sweep may hold."""
    if key in SWEEPABLE:
        return SWEEPABLE[key]
    if key in SCENARIO_SWEEPABLE:
        return SCENARIO_SWEEPABLE[key]
    if key.startswith(PARAMS_PREFIX):
        return "plant", key
    raise KeyError(key)


def scenario_columns(keys: tuple[str, ...]) -> tuple[str, ...]:
    """The swept ``keys`` that are not columns of every row: scenario settings, float64 each,
    sorted by name (the order of a study's columns, whatever the order of its [sweep])."""
    return tuple(sorted(k for k in keys if k not in SWEEPABLE))


@dataclass(frozen=True)
class Sweep:
    """The swept settings of a study: each key of ``[sweep]`` with its values, in file order.

    ``plant_seed`` is not an axis here: swept plant seeds are the study's plant draws
    (:attr:`PlantSpec.seed_list`), a dimension every study has. An empty sweep (no axes) is a
    study of one grid point.
    """

    axes: tuple[tuple[str, tuple[Any, ...]], ...] = ()

    @property
    def keys(self) -> tuple[str, ...]:
        """The swept keys, in file order (also the grid columns of the result rows)."""
        return tuple(key for key, _ in self.axes)

    def values(self, key: str) -> tuple[Any, ...]:
        """The values of swept ``key`` (KeyError if it is not swept)."""
        for name, values in self.axes:
            if name == key:
                return values
        raise KeyError(key)

    @property
    def n_points(self) -> int:
        """Number of grid points (1 without a sweep)."""
        return math.prod(len(values) for _, values in self.axes)

    def combinations(self) -> list[dict[str, Any]]:
        """Every grid point's values, first key slowest (``[{}]`` without a sweep)."""
        keys = self.keys
        return [dict(zip(keys, combo, strict=True))
                for combo in product(*(values for _, values in self.axes))]


_NETWORKS_ARE_LISTED = ("networks are swept by listing them: add one [[architecture]] table "
                        "per network")
#: Keys of a study file that [sweep] knows but refuses, with the reason.
_NOT_SWEEPABLE = {
    "t_final": "the horizon is what J and the RMS values are taken over; make one study per "
               "horizon",
    "n": "the state dimension fixes the plant and every network's size; make one study per n",
    "file": "a plant file holds one plant; sweep plant draws with plant_seed instead",
    "seeds": "the Monte Carlo seeds are a dimension of every study already (monte_carlo.seeds)",
    "seed": "write plant_seed for plant draws; the Monte Carlo seeds are a dimension of every "
            "study already (monte_carlo.seeds)",
    "architecture": _NETWORKS_ARE_LISTED,
    "kind": _NETWORKS_ARE_LISTED,
    "blocks": _NETWORKS_ARE_LISTED,
    "hidden_layers": _NETWORKS_ARE_LISTED,
    "width": _NETWORKS_ARE_LISTED,
    "name": "the study name is not a setting",
    "description": "the description is not a setting",
    "activation": _NETWORKS_ARE_LISTED,
    "module": "a module is one plant (or reference); make one study per module",
    "function": "a function is one plant (or reference); make one study per function",
    "x0": "the initial state is part of a given plant; make one study per initial state",
    "omega": "given frequencies are one reference; sweep omega_max (drawn frequencies) or "
             "make one study per set of frequencies",
    "robust": "a robust term is a kind of controller; give each its own [[architecture]] "
              "(robust = \"sat\" there) and sweep its width as robust_width",
    "input_gain": "an input gain is one plant; make one study per gain function",
}
#: The bare name of a setting that a [sweep] may vary by its table and key.
_BARE = {home: name for name, home in SCENARIO_SWEEPABLE.items()} | {("plant", "seed"):
                                                                      "plant_seed"}
_SWEEP_EXAMPLES = {"adaptation": '"gradient", "e-mod"',
                   "gradient_layout": '"consistent", "authors-code"',
                   "dt": "1e-3, 5e-4", "weight_init": "0.05, 0.5", "plant_seed": "0, 3, 7"}
_STRING_KEYS = ("adaptation", "gradient_layout")


def _sweep(top: _Table) -> tuple[list[tuple[str, list[Any]]],
                                 tuple[tuple[int, int] | None, tuple[int, ...] | None] | None]:
    """The axes of ``[sweep]`` (key, values) in file order, and the swept plant seeds.

    The values are checked here only as lists (not empty, no value twice, a key swept and
    not also set); each value is then validated at its grid points like a set value.
    """
    if not top.has("sweep"):
        return [], None
    raw = top.data["sweep"]
    file = top.file
    sweepable = ", ".join([*SWEEPABLE, *SCENARIO_SWEEPABLE, PARAMS_PREFIX + "<name>"])
    if not isinstance(raw, dict):
        raise StudyError(file, "sweep", f"must be a table of lists, e.g. [sweep] sigma_e = "
                                        f"[2.0, 5.0]; got {_describe(raw)}")
    if not raw:
        raise StudyError(file, "sweep", "is empty, which sweeps nothing; add a key (e.g. "
                                        "sigma_e = [2.0, 5.0]) or remove the [sweep] table")
    axes: list[tuple[str, list[Any]]] = []
    plant_seeds = None
    entries = list(raw.items())
    if isinstance(raw.get("params"), dict):  # [sweep.params] rho = [...]
        index = next(i for i, (key, _) in enumerate(entries) if key == "params")
        entries[index:index + 1] = [(PARAMS_PREFIX + name, values)
                                    for name, values in raw["params"].items()]
    for key, value in entries:
        where = f"sweep.{key}"
        if key.startswith(PARAMS_PREFIX):
            _swept_parameter(top, key, where)
        elif key not in SWEEPABLE and key not in SCENARIO_SWEEPABLE:
            if key in _TABLE_KEYS and isinstance(value, dict) and value:
                inner = next(iter(value))
                bare = _BARE.get((key, inner), inner)
                if bare in SWEEPABLE or bare in SCENARIO_SWEEPABLE:
                    message = (f"write a swept key by its bare name, e.g. [sweep] {bare} = "
                               f"[...] (not {key}.{inner}); sweepable: {sweepable}")
                else:
                    reason = _NOT_SWEEPABLE.get(inner, "it is not a setting of a study")
                    message = f"{key}.{inner} cannot be swept: {reason}. Sweepable: {sweepable}"
            elif key in _NOT_SWEEPABLE:
                message = f"cannot be swept: {_NOT_SWEEPABLE[key]}. Sweepable: {sweepable}"
            else:
                close = difflib.get_close_matches(key, list(SWEEPABLE), n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                message = f"unknown key{hint}; allowed in [sweep]: {sweepable}"
            raise StudyError(file, where, message)
        home_table, home_key = sweep_home(key)
        home = top.data.get(home_table)
        if isinstance(home, dict) and home_key.startswith(PARAMS_PREFIX):
            home = home.get("params")
            home_key = home_key[len(PARAMS_PREFIX):]
            home_table = "plant.params"
        if isinstance(home, dict) and home_key in home:
            raise StudyError(file, where, f"is also set as {home_table}.{home_key} = "
                                          f"{_toml(home[home_key])}; a setting is either set "
                                          "or swept: remove one of the two")
        if key == "plant_seed":
            plant_seeds = _swept_plant_seeds(value, where, file)
            continue
        example = _SWEEP_EXAMPLES.get(key, "2.0, 5.0")
        if not isinstance(value, list):
            raise StudyError(file, where, f"must be a list of values, e.g. {key} = [{example}]; "
                                          f"got {_describe(value)} (for one value, set "
                                          f"{home_table}.{home_key} instead)")
        if not value:
            raise StudyError(file, where, f"is an empty list, which sweeps nothing; give one or "
                                          f"more values (e.g. {key} = [{example}]) or remove "
                                          "the key")
        if key not in SWEEPABLE:  # a scenario setting: a float64 column of the rows
            for index, item in enumerate(value):
                if isinstance(item, bool) or not isinstance(item, (int, float)):
                    raise StudyError(file, f"{where}[{index}]",
                                     f"must be a number (a swept scenario setting is one "
                                     f"number per grid point, the same for every state); got "
                                     f"{_describe(item)}. For one vector per state, write one "
                                     "study per vector")
        values = [_as_float(v) if key not in _STRING_KEYS else v for v in value]
        for index, item in enumerate(values):
            for earlier in range(index):
                if type(values[earlier]) is type(item) and values[earlier] == item:
                    raise StudyError(file, f"{where}[{index}]",
                                     f"{_toml(item)} is listed twice (also {where}[{earlier}]);"
                                     " give each value once")
        axes.append((key, values))
    _no_swept_overrides(top, [key for key, _ in axes])
    return axes, plant_seeds


def _swept_parameter(top: _Table, key: str, where: str) -> None:
    """``params.<name>`` is swept only where the plant is a Python module's."""
    plant = top.data.get("plant")
    is_python = isinstance(plant, dict) and (plant.get("kind") == "python"
                                              or ("kind" not in plant and "module" in plant))
    if not is_python:
        raise StudyError(top.file, where, 'sweeps a parameter of a python plant (kind = '
                                          '"python", its params table); this study\'s plant '
                                          "has no params")


def _swept_plant_seeds(value: Any, where: str, file: str
                       ) -> tuple[tuple[int, int] | None, tuple[int, ...] | None]:
    """``sweep.plant_seed``: a list of seeds, or ``{first = A, last_exclusive = B}``.

    Returns ``(range, None)`` for a range or a list that is one contiguous range, else
    ``(None, sorted seeds)``; see :class:`PlantSpec`.
    """
    allowed = ("a list of plant seeds (e.g. plant_seed = [0, 3, 7]) or a range "
               "{first = 0, last_exclusive = 10}")
    if isinstance(value, dict):
        table = _Table(value, where, file, ("first", "last_exclusive"))
        why = " (2**63 - 1: seeds are stored as int64)"
        first = table.integer("first", minimum=0, maximum=MAX_SEED, why=why, example="0")
        last = table.integer("last_exclusive", minimum=1, maximum=MAX_SEED, why=why,
                             example="10")
        if first >= last:
            table.fail("", f"is an empty range: first = {first} must be < last_exclusive = "
                           f"{last}")
        return (first, last), None
    if not isinstance(value, list):
        raise StudyError(file, where, f"must be {allowed}; got {_describe(value)}")
    if not value:
        raise StudyError(file, where, f"is an empty list, which sweeps nothing; give {allowed}")
    seen: dict[int, int] = {}
    for index, seed in enumerate(value):
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise StudyError(file, f"{where}[{index}]", f"must be a plant seed (an integer >= 0);"
                                                         f" got {_describe(seed)}")
        if seed > MAX_SEED:
            raise StudyError(file, f"{where}[{index}]", f"must be a plant seed of at most "
                                                         f"{MAX_SEED} (2**63 - 1: seeds are "
                                                         f"stored as int64); got {seed}")
        if seed in seen:
            raise StudyError(file, f"{where}[{index}]", f"{seed} is listed twice (also "
                                                         f"{where}[{seen[seed]}]); give each "
                                                         "seed once")
        seen[seed] = index
    seeds = tuple(sorted(value))
    if seeds == tuple(range(seeds[0], seeds[-1] + 1)):
        return (seeds[0], seeds[-1] + 1), None
    return None, seeds


def _as_float(value: Any) -> Any:
    """A swept number as a float (``2`` and ``2.0`` are one value); anything else as it is.

    An integer beyond any float stays an integer, for validation to refuse by name.
    """
    if isinstance(value, int | float) and not isinstance(value, bool):
        try:
            return float(value)
        except OverflowError:
            return value
    return value


def _no_swept_overrides(top: _Table, swept: list[str]) -> None:
    """An architecture may not set a controller key that is swept."""
    entries = top.data.get("architecture")
    if not isinstance(entries, list):
        return
    for index, entry in enumerate(entries):
        if not isinstance(entry, dict):
            continue
        for key in swept:
            if sweep_home(key)[0] == "controller" and key in entry:
                label = f"architecture[{index}]"
                if isinstance(entry.get("name"), str):
                    label += f" ({entry['name']})"
                raise StudyError(top.file, f"{label}.{key}",
                                 f"is swept (sweep.{key}); an architecture cannot override a "
                                 "swept setting: remove it here, or give this architecture a "
                                 "study of its own")


def _at_point(exc: StudyError, values: Mapping[str, Any], sweep: Sweep) -> StudyError:
    """``exc``, raised at the grid point ``values``, as an error of the swept value behind it.

    A key of ``[sweep.params]`` that the drift never reads is an error of the key
    (``sweep.params.dleta``), not of one of its values.
    """
    if not values:
        return exc
    if isinstance(exc, UnreadParameter):  # the key is wrong, whatever its value
        swept = PARAMS_PREFIX + exc.name in values
        return StudyError(exc.file, f"sweep.{PARAMS_PREFIX}{exc.name}", exc.message) \
            if swept else exc
    where = ", ".join(f"{k} = {_toml(v)}" for k, v in values.items())
    for key, value in values.items():
        table, name = sweep_home(key)
        in_architecture = re.fullmatch(rf"(architecture\[\d+\].*)\.{re.escape(name)}", exc.key)
        if exc.key == f"{table}.{name}" or (table == "controller" and in_architecture):
            index = next(i for i, v in enumerate(sweep.values(key)) if v is value)
            others = ", ".join(f"{k} = {_toml(v)}" for k, v in values.items()
                               if k != key and sweep_home(k)[0] == table)
            message = exc.message + (f" (with {others})" if others else "")
            if in_architecture and exc.key != f"{table}.{name}":
                message = f"for {in_architecture.group(1)}: {message}"
            return StudyError(exc.file, f"sweep.{key}[{index}]", message)
    tables = {sweep_home(k)[0] for k in values}
    if exc.key.split(".")[0] in tables or (
            "controller" in tables and exc.key.startswith("architecture[")):
        return StudyError(exc.file, exc.key, exc.message + f" (at the grid point {where})")
    return exc
