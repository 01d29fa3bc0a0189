"""Study files: loading (tomllib), validation, sweeps, the canonical form and its hash.

A study file declares one Monte Carlo study: a plant, a horizon, controller gains, a cost,
a range of seeds and one or more architectures. :func:`load_study` turns it into a frozen
:class:`Study` or raises :class:`StudyError`, whose message names the file, the key and
what is allowed. Every key is checked: an unknown key is an error, never ignored.

A ``[sweep]`` table gives some settings (:data:`SWEEPABLE`) as lists of values; the study
is then the Cartesian product of the swept values (its *grid points*,
:meth:`Study.grid_points`) × plant draws × architectures × seeds. Each grid point is a
complete study without a sweep (:attr:`GridPoint.study`), validated like one.

The canonical form (:meth:`Study.canonical`) is the study with every default filled in and
every architecture's controller resolved; two files that mean the same study have the same
canonical form and therefore the same :attr:`Study.hash`. ``description`` is documentation
and is left out of both. The hash of a grid point is the hash of its study, so a grid point
has the same hash as the same settings written without a sweep.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import MISSING, asdict, dataclass, field, fields, replace
from functools import cached_property
from itertools import product
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from resnet_mc.kernels import ADAPTATION_LAWS, GRADIENT_LAYOUTS, NETWORK_KINDS
from resnet_mc.pipeline.randomness import Plant, draw_plant

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")
_NAME_RULE = "letters, digits and _ . + - (not starting with a punctuation mark)"
_REQUIRED: Any = object()


class StudyError(ValueError):
    """A study that cannot be run. ``str()`` is the message for the user.

    Parameters
    ----------
    file : str
        The study file (as the user named it).
    key : str
        Dotted key, e.g. ``simulation.dt`` or ``architecture[1] (resnet).width``.
    message : str
        What is wrong and what is allowed.
    """

    def __init__(self, file: str, key: str, message: str) -> None:
        self.file, self.key, self.message = file, key, message
        super().__init__(f"{file}: {key}: {message}" if key else f"{file}: {message}")


# ------------------------------------------------------------------------------------------
# the study as data
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Controller:
    """Gains and adaptation law of the controller u = ẋ_d − Φ − σ_e e − σ_s sgn(e)."""

    sigma_e: float
    sigma_s: float
    gamma: float
    adaptation: str = "gradient"
    sigma_theta: float = 0.0
    gradient_layout: str = "consistent"


@dataclass(frozen=True)
class Architecture:
    """One network of a study, with the controller it runs under.

    ``blocks``, ``hidden_layers`` and ``width`` are ``None`` for ``kind = "none"``.
    """

    name: str
    kind: str
    blocks: int | None
    hidden_layers: int | None
    width: int | None
    controller: Controller

    def layout_args(self) -> dict[str, int]:
        """Keyword arguments of :func:`resnet_mc.kernels.network_layout` (besides kind, n)."""
        if self.kind == "none":
            return {}
        return {"blocks": self.blocks, "hidden_layers": self.hidden_layers, "width": self.width}


@dataclass(frozen=True)
class PlantSpec:
    """Where the plant(s) come from: seeds ``[first, last)``, a list of seeds, or a file.

    ``seed_list`` holds the plant seeds of ``sweep.plant_seed`` when they are not one
    contiguous range (a contiguous list is stored as ``seeds``, so that it means, and hashes,
    the same as ``plant.seed = [first, last_exclusive]``).
    """

    n: int
    seeds: tuple[int, int] | None = None
    file: str | None = None
    data: Plant | None = None
    sha256: str | None = None
    seed_list: tuple[int, ...] | None = None

    def plant_seeds(self) -> list[int | None]:
        """The plant seeds of the study (``[None]`` for a plant from a file)."""
        if self.seed_list is not None:
            return list(self.seed_list)
        return [None] if self.seeds is None else list(range(*self.seeds))

    def plant(self, plant_seed: int | None) -> Plant:
        """The plant of ``plant_seed`` (the file's plant for ``None``)."""
        if plant_seed is None:
            assert self.data is not None
            return self.data
        return draw_plant(plant_seed, self.n)


@dataclass(frozen=True)
class Simulation:
    """Explicit Euler on ``[0, t_final]`` with step ``dt``."""

    t_final: float
    dt: float

    @property
    def n_steps(self) -> int:
        """Number of Euler steps (``t_final / dt``, an integer by validation)."""
        return round(self.t_final / self.dt)


@dataclass(frozen=True)
class Cost:
    """J = ∫ (q eᵀe + r uᵀu) dt."""

    q: float = 1.0
    r: float = 0.01


@dataclass(frozen=True)
class MonteCarlo:
    """Monte Carlo seeds ``[first, last)`` and the initial-weight half-width."""

    seeds: tuple[int, int]
    weight_init: float

    def seed_range(self) -> range:
        """The Monte Carlo seeds."""
        return range(*self.seeds)


#: The settings a ``[sweep]`` may vary, by the name they have in ``[sweep]`` (which is also
#: their column in the result rows) -> (their table, their key in it).
SWEEPABLE: dict[str, tuple[str, str]] = {
    **{f.name: ("controller", f.name) for f in fields(Controller)},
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


@dataclass(frozen=True)
class Study:
    """A validated study file.

    Attributes
    ----------
    name : str
        Name of the study; its results live in ``<results>/<name>/``.
    description : str
    plant, simulation, cost, monte_carlo
        The study-wide settings.
    architectures : tuple of Architecture
        In file order; names are unique.
    path : str
        The study file as the user named it (for messages).
    text : str
        The file's TOML text, stored with every result file.
    sweep : Sweep
        The swept settings (none for a study without ``[sweep]``). In a swept study the
        fields above hold the *first* grid point's values; the settings of every grid point
        are in :meth:`grid_points` (``point.study``), which is what the runner uses.
    """

    name: str
    description: str
    plant: PlantSpec
    simulation: Simulation
    cost: Cost
    monte_carlo: MonteCarlo
    architectures: tuple[Architecture, ...]
    path: str = ""
    text: str = ""
    sweep: Sweep = field(default_factory=Sweep)

    def architecture(self, name: str) -> Architecture:
        """The architecture called ``name`` (KeyError if none)."""
        for arch in self.architectures:
            if arch.name == name:
                return arch
        raise KeyError(name)

    @property
    def n_runs(self) -> int:
        """Number of (grid point, architecture, plant seed, seed) of the whole study."""
        return (
            self.sweep.n_points
            * len(self.architectures)
            * len(self.plant.plant_seeds())
            * len(self.monte_carlo.seed_range())
        )

    # -- grid points ---------------------------------------------------------------------

    @property
    def grid_columns(self) -> tuple[str, ...]:
        """The result columns that tell the grid points apart: the swept keys, in file order.

        Empty for a study without a sweep. ``plant_seed`` is never one of them (plant draws
        are a dimension of their own); group rows by ``[*grid_columns, "architecture"]`` for
        one group per grid point and architecture.
        """
        return self.sweep.keys

    @cached_property
    def _grid_points(self) -> tuple[GridPoint, ...]:
        if not self.sweep.axes:
            return (GridPoint(0, (), self),)
        return tuple(GridPoint(index, tuple(values.items()), self._at(values))
                     for index, values in enumerate(self.sweep.combinations()))

    def grid_points(self) -> tuple[GridPoint, ...]:
        """The grid points of the study, first swept key slowest.

        A study without a sweep has one grid point (with no values) whose ``study`` is the
        study itself.
        """
        return self._grid_points

    def point(self, values: Mapping[str, Any]) -> GridPoint:
        """The grid point with these values of :attr:`grid_columns` (KeyError if none).

        ``values`` may hold other keys too (e.g. a whole result row as a dict); only the
        grid columns are looked at.
        """
        wanted = tuple((key, values[key]) for key in self.grid_columns)
        for point in self._grid_points:
            if point.values == wanted:
                return point
        raise KeyError(dict(wanted))

    def grid_records(self) -> list[dict[str, Any]]:
        """One plain dict per grid point: ``point`` (its index), ``label``, every grid column
        and ``study_hash`` (the hash its result rows carry).

        ``pandas.DataFrame(study.grid_records())`` is a table of the grid that merges with
        the result rows on :attr:`grid_columns` (or on ``study_hash``).
        """
        return [{"point": p.index, "label": p.label, **dict(p.values), "study_hash": p.hash}
                for p in self._grid_points]

    def _at(self, values: Mapping[str, Any]) -> Study:
        """This study with the swept ``values`` set and no sweep (values must be valid)."""
        by_table: dict[str, dict[str, Any]] = {}
        for key, value in values.items():
            table, name = SWEEPABLE[key]
            by_table.setdefault(table, {})[name] = value
        controller = by_table.get("controller", {})
        return replace(
            self,
            architectures=tuple(replace(a, controller=replace(a.controller, **controller))
                                for a in self.architectures),
            simulation=replace(self.simulation, **by_table.get("simulation", {})),
            cost=replace(self.cost, **by_table.get("cost", {})),
            monte_carlo=replace(self.monte_carlo, **by_table.get("monte_carlo", {})),
            sweep=Sweep(),
        )

    # -- canonical form and hash ---------------------------------------------------------

    def canonical(self) -> dict[str, Any]:
        """Every setting that determines the rows, defaults filled in, as plain JSON data.

        A swept study's canonical form has a ``sweep`` entry (each swept key's values) and
        leaves the swept keys out of their tables; a study without a sweep has none, so its
        form (and hash) is what it was before sweeps existed.
        """
        plant: dict[str, Any] = {"n": self.plant.n}
        if self.plant.seed_list is not None:
            plant["seed_list"] = list(self.plant.seed_list)
        elif self.plant.seeds is not None:
            plant["seeds"] = list(self.plant.seeds)
        else:
            plant["file"] = self.plant.file
            plant["sha256"] = self.plant.sha256
        architectures = []
        for arch in self.architectures:
            entry: dict[str, Any] = {"name": arch.name, "kind": arch.kind, **arch.layout_args()}
            entry["controller"] = asdict(arch.controller)
            architectures.append(entry)
        canonical = {
            "name": self.name,
            "plant": plant,
            "simulation": asdict(self.simulation),
            "cost": asdict(self.cost),
            "monte_carlo": {
                "seeds": list(self.monte_carlo.seeds),
                "weight_init": self.monte_carlo.weight_init,
            },
            "architectures": architectures,
        }
        if self.sweep.axes:
            for key, _ in self.sweep.axes:
                table, name = SWEEPABLE[key]
                if table == "controller":
                    for entry in architectures:
                        del entry["controller"][name]
                else:
                    del canonical[table][name]
            canonical["sweep"] = {key: list(values) for key, values in self.sweep.axes}
        return canonical

    @cached_property
    def hash(self) -> str:
        """First 16 hex digits of the SHA-256 of the canonical form (as sorted JSON)."""
        text = json.dumps(self.canonical(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class GridPoint:
    """One grid point of a study: a value for every swept key, and the study it makes.

    Attributes
    ----------
    index : int
        Position in :meth:`Study.grid_points` (first swept key slowest).
    values : tuple of (key, value)
        The swept keys in file order with this point's values; ``()`` without a sweep.
    study : Study
        The study with these values set and no sweep: the settings every run of this grid
        point uses (``study.architecture(name).controller``, ``study.simulation``, …).
    """

    index: int
    values: tuple[tuple[str, Any], ...]
    study: Study = field(compare=False, repr=False)

    def as_dict(self) -> dict[str, Any]:
        """The swept values as a dict (key -> value)."""
        return dict(self.values)

    @property
    def hash(self) -> str:
        """The hash of :attr:`study`, carried by this point's rows as ``study_hash``."""
        return self.study.hash

    @property
    def label(self) -> str:
        """E.g. ``sigma_e=5, dt=0.0005`` (``all runs`` for a study without a sweep)."""
        if not self.values:
            return "all runs"
        return ", ".join(f"{key}={value:g}" if isinstance(value, float) else f"{key}={value}"
                         for key, value in self.values)


def describe_changes(old: Mapping[str, Any], new: Mapping[str, Any]) -> list[str]:
    """Human-readable differences between two canonical forms, one line per setting.

    Architectures are matched by name, so a reordering is not a change.
    """

    def flatten(data: Mapping[str, Any]) -> dict[str, Any]:
        flat: dict[str, Any] = {}

        def walk(prefix: str, value: Any) -> None:
            if isinstance(value, Mapping):
                for key, item in value.items():
                    walk(f"{prefix}.{key}" if prefix else key, item)
            else:
                flat[prefix] = value

        rest = {k: v for k, v in data.items() if k != "architectures"}
        walk("", rest)
        for arch in data.get("architectures", []):
            walk(f"architecture {arch['name']}", {k: v for k, v in arch.items() if k != "name"})
        return flat

    before, after = flatten(old), flatten(new)
    names_before = {a["name"] for a in old.get("architectures", [])}
    names_after = {a["name"] for a in new.get("architectures", [])}
    lines = [f"architecture {name}: removed" for name in sorted(names_before - names_after)]
    lines += [f"architecture {name}: added" for name in sorted(names_after - names_before)]
    gone = {f"architecture {name}" for name in names_before ^ names_after}
    unset = object()
    for key in sorted(before.keys() | after.keys()):
        was, now = before.get(key, unset), after.get(key, unset)
        if key.split(".")[0] not in gone and was != now:
            lines.append(f"{key}: {_show(was)} -> {_show(now)}")
    return lines


def _show(value: Any) -> str:
    return json.dumps(value) if isinstance(value, str | int | float | list | None) else "(unset)"


# ------------------------------------------------------------------------------------------
# validation
# ------------------------------------------------------------------------------------------


def _describe(value: Any) -> str:
    """A TOML value and its type, for messages."""
    kind = {
        bool: "a boolean", int: "an integer", float: "a number", str: "a string",
        list: "an array", dict: "a table",
    }.get(type(value), type(value).__name__)
    text = json.dumps(value) if isinstance(value, str) else repr(value)
    if isinstance(value, bool):
        text = "true" if value else "false"
    return f"{kind} ({text})" if not isinstance(value, dict | list) else kind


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
        value = float(value)
        if not math.isfinite(value):
            self.fail(name, f"must be a finite number; got {value}")
        if positive and value <= 0:
            self.fail(name, f"must be > 0; got {value!r}")
        if minimum is not None and value < minimum:
            self.fail(name, f"must be >= {minimum:g}; got {value!r}")
        return value

    def integer(self, name: str, default: Any = _REQUIRED, *, minimum: int = 1,
                example: str = "10") -> int:
        value = self._get(name, default, f"an integer >= {minimum}", example)
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(name, f"must be an integer >= {minimum}; got {_describe(value)}")
        if value < minimum:
            self.fail(name, f"must be an integer >= {minimum}; got {value}")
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
        if isinstance(value, int) and not isinstance(value, bool):
            if count_means_range and value >= 1:
                return (0, value)
            if not count_means_range and value >= 0:
                return (value, value + 1)
        elif (
            isinstance(value, list) and len(value) == 2
            and all(isinstance(v, int) and not isinstance(v, bool) for v in value)
            and 0 <= value[0] < value[1]
        ):
            return (value[0], value[1])
        self.fail(name, f"must be {allowed}; got {_describe(value)}")

    def table(self, name: str, allowed: tuple[str, ...], *, required: bool = True) -> _Table:
        if name not in self.data:
            if required:
                self.fail(name, f"missing; required: a [{self.path(name)}] table "
                                f"with keys {', '.join(allowed)}")
            return _Table({}, self.path(name), self.file, allowed)
        return _Table(self.data[name], self.path(name), self.file, allowed)


_TOP_KEYS = ("name", "description", "plant", "simulation", "controller", "cost",
             "monte_carlo", "sweep", "architecture")
_CONTROLLER_KEYS = tuple(f.name for f in fields(Controller))
_ARCH_KEYS = ("name", "kind", "blocks", "hidden_layers", "width", *_CONTROLLER_KEYS)
_TABLE_KEYS = {
    "plant": ("seed", "file", "n"),
    "simulation": ("t_final", "dt"),
    "controller": _CONTROLLER_KEYS,
    "cost": ("q", "r"),
    "monte_carlo": ("seeds", "weight_init"),
}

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
}
_SWEEP_EXAMPLES = {"adaptation": '"gradient", "e-mod"',
                   "gradient_layout": '"consistent", "authors-code"',
                   "dt": "1e-3, 5e-4", "weight_init": "0.05, 0.5", "plant_seed": "0, 3, 7"}
_STRING_KEYS = ("adaptation", "gradient_layout")


def load_study(path: str | Path) -> Study:
    """Read and validate a study file.

    Parameters
    ----------
    path : str or Path
        A ``.toml`` study file. ``plant.file`` is relative to the file's folder.

    Returns
    -------
    Study

    Raises
    ------
    StudyError
        The file is missing, is not TOML, or breaks a rule; the message says which key and
        what is allowed.
    """
    file = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise StudyError(file, "", "no such study file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise StudyError(file, "", f"cannot read the study file ({exc})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(file, "", f"not valid TOML: {exc}") from None
    return parse_study(data, file=file, text=text, base=Path(path).parent)


def parse_study(data: Mapping[str, Any], *, file: str, text: str = "",
                base: Path = Path(".")) -> Study:
    """Validate the parsed TOML ``data`` of study ``file`` (see :func:`load_study`).

    A swept study is validated at every grid point, with the same rules as a study without
    a sweep; an error at a swept value names it (``sweep.dt[2]``).
    """
    top = _Table(dict(data), "", file, _TOP_KEYS)
    name = top.name("name")
    description = top.string("description", "")
    axes, plant_seeds = _sweep(top)
    plant = _plant(top.table("plant", _TABLE_KEYS["plant"]), base, plant_seeds)
    sweep = Sweep(tuple((key, tuple(values)) for key, values in axes))
    first: Study | None = None
    for values in sweep.combinations():
        try:
            point = _point(top, values, plant, name=name, description=description, path=file,
                           text=text)
        except StudyError as exc:
            raise _at_point(exc, values, sweep) from None
        if first is None:
            first = point
    assert first is not None
    return replace(first, sweep=sweep)


def _point(top: _Table, values: Mapping[str, Any], plant: PlantSpec, *, name: str,
           description: str, path: str, text: str) -> Study:
    """The study of one grid point: the tables with the swept ``values`` filled in."""

    def table(name: str, *, required: bool = True) -> _Table:
        found = top.table(name, _TABLE_KEYS[name], required=required)
        extra = {SWEEPABLE[k][1]: v for k, v in values.items() if SWEEPABLE[k][0] == name}
        return _Table({**found.data, **extra}, found.key, found.file, found.allowed)

    simulation = _simulation(table("simulation"))
    controller = _controller(table("controller"), None)
    cost_table = table("cost", required=False)
    cost = Cost(q=cost_table.number("q", Cost.q, minimum=0.0),
                r=cost_table.number("r", Cost.r, minimum=0.0))
    mc = table("monte_carlo")
    monte_carlo = MonteCarlo(
        seeds=mc.seed_range("seeds", count_means_range=True, example="10000"),
        weight_init=mc.number("weight_init", minimum=0.0, example="0.05"),
    )
    architectures = _architectures(top, controller, plant.n)
    return Study(name=name, description=description, plant=plant, simulation=simulation,
                 cost=cost, monte_carlo=monte_carlo, architectures=architectures, path=path,
                 text=text)


def _at_point(exc: StudyError, values: Mapping[str, Any], sweep: Sweep) -> StudyError:
    """``exc``, raised at the grid point ``values``, as an error of the swept value behind it."""
    if not values:
        return exc
    where = ", ".join(f"{k} = {_toml(v)}" for k, v in values.items())
    for key, value in values.items():
        table, name = SWEEPABLE[key]
        in_architecture = re.fullmatch(rf"(architecture\[\d+\].*)\.{re.escape(name)}", exc.key)
        if exc.key == f"{table}.{name}" or (table == "controller" and in_architecture):
            index = next(i for i, v in enumerate(sweep.values(key)) if v is value)
            others = ", ".join(f"{k} = {_toml(v)}" for k, v in values.items()
                               if k != key and SWEEPABLE[k][0] == table)
            message = exc.message + (f" (with {others})" if others else "")
            if in_architecture and exc.key != f"{table}.{name}":
                message = f"for {in_architecture.group(1)}: {message}"
            return StudyError(exc.file, f"sweep.{key}[{index}]", message)
    tables = {SWEEPABLE[k][0] for k in values}
    if exc.key.split(".")[0] in tables or (
            "controller" in tables and exc.key.startswith("architecture[")):
        return StudyError(exc.file, exc.key, exc.message + f" (at the grid point {where})")
    return exc


def _toml(value: Any) -> str:
    """``value`` as it would be written in TOML (for messages)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str | list | dict):
        return json.dumps(value)
    return repr(value)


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
    sweepable = ", ".join(SWEEPABLE)
    if not isinstance(raw, dict):
        raise StudyError(file, "sweep", f"must be a table of lists, e.g. [sweep] sigma_e = "
                                        f"[2.0, 5.0]; got {_describe(raw)}")
    if not raw:
        raise StudyError(file, "sweep", "is empty, which sweeps nothing; add a key (e.g. "
                                        "sigma_e = [2.0, 5.0]) or remove the [sweep] table")
    axes: list[tuple[str, list[Any]]] = []
    plant_seeds = None
    for key, value in raw.items():
        where = f"sweep.{key}"
        if key not in SWEEPABLE:
            if key in _TABLE_KEYS and isinstance(value, dict) and value:
                inner = next(iter(value))
                bare = "plant_seed" if (key, inner) == ("plant", "seed") else inner
                if bare in SWEEPABLE:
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
        home_table, home_key = SWEEPABLE[key]
        home = top.data.get(home_table)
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
        values = [float(v) if isinstance(v, int | float) and not isinstance(v, bool)
                  and key not in _STRING_KEYS else v for v in value]
        for index, item in enumerate(values):
            for earlier in range(index):
                if type(values[earlier]) is type(item) and values[earlier] == item:
                    raise StudyError(file, f"{where}[{index}]",
                                     f"{_toml(item)} is listed twice (also {where}[{earlier}]);"
                                     " give each value once")
        axes.append((key, values))
    _no_swept_overrides(top, [key for key, _ in axes])
    return axes, plant_seeds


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
        first = table.integer("first", minimum=0, example="0")
        last = table.integer("last_exclusive", minimum=1, example="10")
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
        if seed in seen:
            raise StudyError(file, f"{where}[{index}]", f"{seed} is listed twice (also "
                                                         f"{where}[{seen[seed]}]); give each "
                                                         "seed once")
        seen[seed] = index
    seeds = tuple(sorted(value))
    if seeds == tuple(range(seeds[0], seeds[-1] + 1)):
        return (seeds[0], seeds[-1] + 1), None
    return None, seeds


def _no_swept_overrides(top: _Table, swept: list[str]) -> None:
    """An architecture may not set a controller key that is swept."""
    entries = top.data.get("architecture")
    if not isinstance(entries, list):
        return
    for index, entry in enumerate(entries):
        if not isinstance(entry, dict):
            continue
        for key in swept:
            if SWEEPABLE[key][0] == "controller" and key in entry:
                label = f"architecture[{index}]"
                if isinstance(entry.get("name"), str):
                    label += f" ({entry['name']})"
                raise StudyError(top.file, f"{label}.{key}",
                                 f"is swept (sweep.{key}); an architecture cannot override a "
                                 "swept setting: remove it here, or give this architecture a "
                                 "study of its own")


def _plant(table: _Table, base: Path,
           swept: tuple[tuple[int, int] | None, tuple[int, ...] | None] | None = None,
           ) -> PlantSpec:
    if swept is not None:
        if table.has("file"):
            table.fail("file", "sweep.plant_seed draws the plants, a plant file is one given "
                               "plant: remove one of the two")
        seeds, seed_list = swept
        return PlantSpec(n=table.integer("n"), seeds=seeds, seed_list=seed_list)
    if table.has("seed") == table.has("file"):
        table.fail("", "give exactly one of seed (a plant seed or [first, last_exclusive]) "
                       'or file (e.g. file = "data/authors-plant.json")')
    if table.has("seed"):
        seeds = table.seed_range("seed", count_means_range=False, example="0")
        return PlantSpec(n=table.integer("n"), seeds=seeds)
    file = table.string("file", example='"data/authors-plant.json"')
    plant, digest = _read_plant_file(table, base / file)
    n = table.integer("n", plant.n)
    if n != plant.n:
        table.fail("n", f"plant.n = {n} does not fit {file}, whose plant has n = {plant.n} "
                        f"(A is {plant.n}x{6 * plant.n}); remove plant.n or set it to {plant.n}")
    return PlantSpec(n=n, file=file, data=plant, sha256=digest)


def _read_plant_file(table: _Table, path: Path) -> tuple[Plant, str]:
    """Load ``{"A": n x 6n, "omega": n, "xinit": n}`` from JSON; return it and its digest."""
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        table.fail("file", f"no such plant file: {path}")
    except (OSError, ValueError) as exc:
        table.fail("file", f"cannot read {path} as JSON ({exc})")
    if not isinstance(raw, dict) or not {"A", "omega", "xinit"} <= raw.keys():
        table.fail("file", f"{path} must be a JSON object with keys A (n x 6n), omega (n) and "
                           "xinit (n)")
    try:
        A = np.array(raw["A"], dtype=np.float64)
        omega = np.array(raw["omega"], dtype=np.float64).reshape(-1)
        x0 = np.array(raw["xinit"], dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        table.fail("file", f"{path}: A, omega and xinit must hold numbers only")
    n = x0.shape[0]
    if n < 1 or A.shape != (n, 6 * n) or omega.shape != (n,):
        table.fail("file", f"{path}: shapes do not fit: A {A.shape}, omega {omega.shape}, "
                           f"xinit {x0.shape}; need A (n, 6n), omega (n,), xinit (n,)")
    if not (np.isfinite(A).all() and np.isfinite(omega).all() and np.isfinite(x0).all()):
        table.fail("file", f"{path}: A, omega and xinit must be finite numbers")
    digest = hashlib.sha256(b"".join(np.ascontiguousarray(a).tobytes()
                                     for a in (A, x0, omega))).hexdigest()
    return Plant(A=A, x0=x0, omega=omega), digest


def _simulation(table: _Table) -> Simulation:
    t_final = table.number("t_final", positive=True, example="10.0")
    dt = table.number("dt", positive=True, example="1e-3")
    if dt > t_final:
        table.fail("dt", f"must not exceed simulation.t_final = {t_final!r}; got {dt!r}")
    steps = t_final / dt
    if abs(steps - round(steps)) > 1e-9 * steps:
        table.fail("dt", f"t_final / dt must be a whole number of steps; "
                         f"{t_final!r} / {dt!r} = {steps!r}")
    return Simulation(t_final=t_final, dt=dt)


def _controller(table: _Table, base: Controller | None) -> Controller:
    """Controller of ``table``; with ``base``, keys absent from ``table`` come from it."""

    def default(name: str) -> Any:
        if base is not None:
            return getattr(base, name)
        field_default = Controller.__dataclass_fields__[name].default
        return _REQUIRED if field_default is MISSING else field_default

    controller = Controller(
        sigma_e=table.number("sigma_e", default("sigma_e"), minimum=0.0, example="2.0"),
        sigma_s=table.number("sigma_s", default("sigma_s"), minimum=0.0, example="2.0"),
        gamma=table.number("gamma", default("gamma"), minimum=0.0, example="1.0"),
        adaptation=table.string("adaptation", default("adaptation"), choices=ADAPTATION_LAWS,
                                example='"gradient"'),
        sigma_theta=table.number("sigma_theta", default("sigma_theta"), minimum=0.0,
                                 example="1.0"),
        gradient_layout=table.string("gradient_layout", default("gradient_layout"),
                                     choices=GRADIENT_LAYOUTS, example='"consistent"'),
    )
    if controller.adaptation == "gradient" and controller.sigma_theta != 0.0:
        table.fail("sigma_theta", f"is {controller.sigma_theta!r} but adaptation = \"gradient\" "
                                  "does not use it; set adaptation = \"e-mod\" or "
                                  "\"sigma-mod\", or sigma_theta = 0.0")
    return controller


def _architectures(top: _Table, controller: Controller, n: int) -> tuple[Architecture, ...]:
    entries = top.data.get("architecture")
    if entries is None:
        top.fail("architecture", "missing; required: at least one [[architecture]] table "
                                 '(e.g. name = "resnet", kind = "resnet", blocks = 10, width = 10)')
    if not isinstance(entries, list) or not entries:
        top.fail("architecture", "must be one or more [[architecture]] tables; got "
                                 f"{_describe(entries)}")
    seen: set[str] = set()
    result = []
    for index, entry in enumerate(entries):
        label = f"architecture[{index}]"
        if isinstance(entry, dict) and isinstance(entry.get("name"), str):
            label += f" ({entry['name']})"
        arch = _architecture(_Table(entry, label, top.file, _ARCH_KEYS), controller, n)
        if arch.name in seen:
            raise StudyError(top.file, f"{label}.name",
                             f"duplicate architecture name {arch.name!r}; names must be unique")
        seen.add(arch.name)
        result.append(arch)
    return tuple(result)


def _architecture(table: _Table, controller: Controller, n: int) -> Architecture:
    name = table.name("name")
    kind = table.string("kind", choices=NETWORK_KINDS, example='"resnet"')
    controller = _controller(table, controller)
    if kind == "none":
        for key in ("blocks", "hidden_layers", "width"):
            if table.has(key):
                table.fail(key, 'kind = "none" has no network; remove this key')
        return Architecture(name, kind, None, None, None, controller)
    blocks = table.integer("blocks", 1)
    hidden_layers = table.integer("hidden_layers", 1)
    width = table.integer("width", n)
    if kind == "shallow" and (blocks != 1 or hidden_layers != 1):
        key = "blocks" if blocks != 1 else "hidden_layers"
        table.fail(key, 'kind = "shallow" has one block of one hidden layer; set only width '
                        '(the hidden neurons), or use kind = "fully-connected" for a deeper net')
    return Architecture(name, kind, blocks, hidden_layers, width, controller)
