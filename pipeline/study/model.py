"""The study as data: :class:`Study`, its grid points, its canonical form and its hash.

A :class:`Study` is a validated study file (:func:`~resnet_mc.pipeline.study.load_study`).
A swept study has grid points (:meth:`Study.grid_points`), each a complete study without a
sweep (:attr:`GridPoint.study`). The canonical form (:meth:`Study.canonical`) is the study
with every default filled in and every architecture's controller resolved; two files that
mean the same study have the same canonical form and therefore the same :attr:`Study.hash`.
``description`` is documentation and the ``[report]`` table (:attr:`Study.roles`) says how
results are read, not what is run: both are left out of the canonical form and the hash.
The hash of a grid point is the hash of its study, so a grid point has the same hash as the
same settings written without a sweep. A scenario setting (a plant kind, a reference, a
disturbance, an activation) enters the canonical form only where it is not the paper's, so
that every study written before scenarios keeps its hash; a Python module enters it by the
SHA-256 of its text.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace
from functools import cached_property
from typing import Any

from resnet_mc.pipeline.study.distributions import Distribution, UniformBox, drawn_columns
from resnet_mc.pipeline.study.roles import Roles
from resnet_mc.pipeline.study.settings import (
    Architecture,
    Controller,
    Cost,
    Disturbance,
    MonteCarlo,
    PlantSpec,
    Reference,
    ScenarioSpec,
    Simulation,
)
from resnet_mc.pipeline.study.sweep import PARAMS_PREFIX, Sweep, scenario_columns, sweep_home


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
    reference, disturbance
        The scenario's reference x_d and input disturbance and measurement noise (the
        paper's: 0.5 + sin(ω t), none).
    roles : Roles
        Which architecture is the report's subject, comparator, baseline, … and which paper
        numbers it may quote (the ``[report]`` table, :mod:`~resnet_mc.pipeline.study.roles`);
        not part of the canonical form or the hash.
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
    reference: Reference = field(default_factory=Reference)
    disturbance: Disturbance = field(default_factory=Disturbance)
    roles: Roles = field(default_factory=Roles)

    @property
    def scenario(self) -> ScenarioSpec:
        """The reference and the disturbance, as a batch of runs needs them."""
        return ScenarioSpec(self.reference, self.disturbance)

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
            * self.plant.n_draws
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
    def extra_columns(self) -> tuple[str, ...]:
        """The float64 columns its rows have beyond :data:`~.storage.SCHEMA`, sorted by name:
        each swept scenario setting (:func:`~.sweep.scenario_columns`) and each drawn value
        of a Python plant, ``param_<name>`` and ``x0_<i>``
        (:func:`~.distributions.drawn_columns`). Empty for every other study, whose rows keep
        the schema they always had."""
        return tuple(sorted((*scenario_columns(self.grid_columns), *drawn_columns(self.plant))))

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
            table, name = sweep_home(key)
            by_table.setdefault(table, {})[name] = value
        controller = by_table.get("controller", {})
        plant = dict(by_table.get("plant", {}))
        params = {name[len(PARAMS_PREFIX):]: plant.pop(name) for name in list(plant)
                  if name.startswith(PARAMS_PREFIX)}
        reference = replace(self.reference, **by_table.get("reference", {}))
        return replace(
            self,
            architectures=tuple(replace(a, controller=replace(a.controller, **controller))
                                for a in self.architectures),
            plant=replace(self.plant, **plant, omega_max=reference.omega_max,
                          params=tuple((k, params.get(k, v)) for k, v in self.plant.params)),
            simulation=replace(self.simulation, **by_table.get("simulation", {})),
            cost=replace(self.cost, **by_table.get("cost", {})),
            monte_carlo=replace(self.monte_carlo, **by_table.get("monte_carlo", {})),
            reference=reference,
            disturbance=replace(self.disturbance, **by_table.get("disturbance", {})),
            sweep=Sweep(),
        )

    # -- canonical form and hash ---------------------------------------------------------

    def canonical(self) -> dict[str, Any]:
        """Every setting that determines the rows, defaults filled in, as plain JSON data.

        A swept study's canonical form has a ``sweep`` entry (each swept key's values) and
        leaves the swept keys out of their tables; a study without a sweep has none, so its
        form (and hash) is what it was before sweeps existed.
        """
        plant = _plant_canonical(self.plant)
        if self.plant.input_gain is not None:  # ẋ = f + g u: the gain function by name
            plant["input_gain"] = self.plant.input_gain.function
        architectures = []
        for arch in self.architectures:
            entry: dict[str, Any] = {"name": arch.name, "kind": arch.kind, **arch.layout_args()}
            entry["controller"] = _controller_canonical(arch.controller)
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
        swept_tables = {sweep_home(key)[0] for key, _ in self.sweep.axes}
        for table, settings, default in (("reference", self.reference, Reference()),
                                         ("disturbance", self.disturbance, Disturbance())):
            if settings != default or table in swept_tables:
                canonical[table] = _scenario_canonical(settings)
        if self.sweep.axes:
            for key, _ in self.sweep.axes:
                table, name = sweep_home(key)
                if table == "controller":
                    for entry in architectures:
                        entry["controller"].pop(name, None)
                elif name.startswith(PARAMS_PREFIX):
                    del canonical["plant"]["params"][name[len(PARAMS_PREFIX):]]
                else:  # a setting left at its default (plant.bound) is not written
                    canonical[table].pop(name, None)
            canonical["sweep"] = {key: list(values) for key, values in self.sweep.axes}
        return canonical

    @cached_property
    def hash(self) -> str:
        """First 16 hex digits of the SHA-256 of the canonical form (as sorted JSON)."""
        text = json.dumps(self.canonical(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def _plant_canonical(plant: PlantSpec) -> dict[str, Any]:
    """The plant's entry of the canonical form (as before scenarios for the paper's kinds)."""
    entry: dict[str, Any] = {"n": plant.n}
    if plant.kind == "python":
        assert plant.drift is not None and plant.x0 is not None
        entry = {**entry, "kind": "python", "module": plant.drift.path,
                 "function": plant.drift.function, "sha256": plant.drift.sha256,
                 "params": {name: _drawn_canonical(value) for name, value in plant.params},
                 "x0": _drawn_canonical(plant.x0)}
        if plant.seed_list is not None:  # a plant that draws: its plant seeds
            entry["seed_list"] = list(plant.seed_list)
        elif plant.seeds is not None:
            entry["seeds"] = list(plant.seeds)
        return entry
    if plant.seed_list is not None:
        entry["seed_list"] = list(plant.seed_list)
    elif plant.seeds is not None:
        entry["seeds"] = list(plant.seeds)
    else:
        entry["file"] = plant.file
        entry["sha256"] = plant.sha256
    if plant.kind == "random-basis" and plant.bound != PlantSpec.bound:
        entry["bound"] = plant.bound
    return entry


def _drawn_canonical(value: Any) -> Any:
    """A number, an x0 as a list, a distribution as written (``{"uniform": [lo, hi]}``)."""
    if isinstance(value, Distribution | UniformBox):
        return value.canonical()
    return list(value) if isinstance(value, tuple) else value


def _controller_canonical(controller: Controller) -> dict[str, Any]:
    """A controller's entry: every field, but the robust term and the projection radius only
    where they are not the paper's (sgn, 0.0), so that older studies keep their hash."""
    entry = asdict(controller)
    for name in ("robust", "robust_width", "theta_bar"):
        if entry[name] == Controller.__dataclass_fields__[name].default:
            del entry[name]
    return entry


def _scenario_canonical(settings: Reference | Disturbance) -> dict[str, Any]:
    """A reference's or disturbance's entry: every field, a module by its path, function and
    the SHA-256 of its text."""
    entry: dict[str, Any] = {}
    for name, value in vars(settings).items():
        if isinstance(settings, Disturbance) and name == "phase" and value == 0.0:
            continue  # no phase, as before phases: older studies keep their hash
        if name == "function":
            if value is not None:
                entry.update(module=value.path, function=value.function, sha256=value.sha256)
        else:
            entry[name] = list(value) if isinstance(value, tuple) else value
    return entry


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
