"""Reading a study file: :func:`load_study` (tomllib) and :func:`parse_study` (validation).

A study file declares one Monte Carlo study: a plant, a horizon, controller gains, a cost,
a range of seeds, one or more architectures and, where it is not the paper's, a scenario (a
reference, a disturbance: :mod:`~resnet_mc.pipeline.study.scenario`). :func:`load_study`
turns it into a frozen :class:`~resnet_mc.pipeline.study.model.Study` or raises
:class:`~resnet_mc.pipeline.study.errors.StudyError`, whose message names the file, the key
and what is allowed. Every key is checked: an unknown key is an error, never ignored. A
swept study is validated at each of its grid points, with the rules of a study without a
sweep. Sizes are bounded (:mod:`~resnet_mc.pipeline.study.limits`).
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import MISSING, replace
from pathlib import Path
from typing import Any

from resnet_mc.kernels.layout import network_layout
from resnet_mc.kernels.vocabulary import (
    ACTIVATIONS,
    ADAPTATION_LAWS,
    GRADIENT_LAYOUTS,
    NETWORK_KINDS,
    ROBUST_TERMS,
    WEIGHTLESS_KINDS,
)
from resnet_mc.pipeline.study.errors import StudyError, _describe
from resnet_mc.pipeline.study.limits import (
    MAX_GRID_POINTS,
    MAX_RUNS,
    MAX_STEPS,
    MAX_WEIGHTS,
)
from resnet_mc.pipeline.study.model import Study
from resnet_mc.pipeline.study.plants import _plant, check_drift, check_input_gain
from resnet_mc.pipeline.study.roles import REPORT_KEYS, resolve_roles
from resnet_mc.pipeline.study.scenario import (
    _activation,
    _disturbance,
    _reference,
    check_disturbance,
    check_reference,
)
from resnet_mc.pipeline.study.settings import (
    _ARCH_KEYS,
    _TABLE_KEYS,
    _TOP_KEYS,
    Architecture,
    Controller,
    Cost,
    MonteCarlo,
    PlantSpec,
    Simulation,
)
from resnet_mc.pipeline.study.sweep import PARAMS_PREFIX, Sweep, _at_point, _sweep, sweep_home
from resnet_mc.pipeline.study.toml_table import _REQUIRED, _Table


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
    except IsADirectoryError:
        raise StudyError(file, "", "is a folder; expected a study file (TOML)") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise StudyError(file, "", f"cannot read the study file ({exc})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(file, "", f"not valid TOML: {exc}") from None
    except ValueError:  # tomllib's int() of more than 4300 digits, its only other error
        raise StudyError(file, "", "not valid TOML: an integer of more than 4300 digits") \
            from None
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
    if sweep.n_points > MAX_GRID_POINTS:
        sizes = " x ".join(str(len(values)) for _, values in axes)
        raise StudyError(file, "sweep", f"has {sweep.n_points} grid points ({sizes}); at most "
                                        f"{MAX_GRID_POINTS} per study: sweep fewer values, or "
                                        "split it into several studies")
    first: Study | None = None
    first_values: Mapping[str, Any] = {}
    for values in sweep.combinations():
        try:
            point = _point(top, values, plant, name=name, description=description, path=file,
                           text=text, base=base, plant_seeds=plant_seeds)
        except StudyError as exc:
            raise _at_point(exc, values, sweep) from None
        if first is None:
            first, first_values = point, values
            _not_too_many_runs(point, sweep.n_points)
        elif point.roles != first.roles:  # a swept gamma makes a network frozen at one point
            changed = next(f for f in REPORT_KEYS
                           if getattr(point.roles, f) != getattr(first.roles, f))
            raise StudyError(file, f"report.{changed}", "the default differs between grid "
                                                        f"points ({_values(first_values)} vs "
                                                        f"{_values(values)}); declare it: "
                                                        f"[report] {changed} = \"...\"")
    assert first is not None
    return replace(first, sweep=sweep)


def _values(values: Mapping[str, Any]) -> str:
    return ", ".join(f"{key} = {value!r}" for key, value in values.items())


def _not_too_many_runs(point: Study, n_points: int) -> None:
    """Refuse a study of more than :data:`MAX_RUNS` runs (before its other grid points)."""
    runs = n_points * point.n_runs
    if runs > MAX_RUNS:
        raise StudyError(point.path, "", f"the study has {runs} runs ({n_points} grid point(s) "
                                         f"x {len(point.architectures)} architecture(s) x "
                                         f"{point.plant.n_draws} plant draw(s) x "
                                         f"{len(point.monte_carlo.seed_range())} seeds of "
                                         f"monte_carlo.seeds); at most {MAX_RUNS} runs per "
                                         "study: run fewer seeds or plants, or split it into "
                                         "several studies")


def _point(top: _Table, values: Mapping[str, Any], plant: PlantSpec, *, name: str,
           description: str, path: str, text: str, base: Path, plant_seeds: Any) -> Study:
    """The study of one grid point: the tables with the swept ``values`` filled in.

    ``plant`` is the study's; a grid point that sweeps a plant setting reads its own.
    """

    def table(name: str, *, required: bool = True) -> _Table:
        found = top.table(name, _TABLE_KEYS[name], required=required)
        extra = {key: v for k, v in values.items() for home, key in [sweep_home(k)]
                 if home == name}
        data = {**found.data, **{k: v for k, v in extra.items()
                                 if not k.startswith(PARAMS_PREFIX)}}
        params = {k[len(PARAMS_PREFIX):]: v for k, v in extra.items()
                  if k.startswith(PARAMS_PREFIX)}
        if params:
            data["params"] = {**data.get("params", {}), **params}
        return _Table(data, found.key, found.file, found.allowed)

    plant_table = table("plant")
    if any(sweep_home(key)[0] == "plant" for key in values):
        plant = _plant(plant_table, base, plant_seeds)
    simulation = _simulation(table("simulation"))
    disturbance_table = table("disturbance", required=False)
    disturbance = _disturbance(disturbance_table, plant.n, simulation, base)
    if plant.kind == "python":  # a key of params its Python disturbance reads is read
        readers = (disturbance.function,) if disturbance.function is not None else ()
        check_drift(plant_table, plant, readers)
        check_input_gain(plant_table, plant)
    reference_table = table("reference", required=False)
    reference = _reference(reference_table, plant, base)
    check_reference(reference_table, reference, plant.n, simulation)
    plant = replace(plant, omega_max=reference.omega_max, omega=reference.omega)
    check_disturbance(disturbance_table, disturbance, plant, simulation)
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
    roles = resolve_roles(top.table("report", REPORT_KEYS, required=False), architectures)
    return Study(name=name, description=description, plant=plant, simulation=simulation,
                 cost=cost, monte_carlo=monte_carlo, architectures=architectures, path=path,
                 text=text, reference=reference, disturbance=disturbance, roles=roles)


def _simulation(table: _Table) -> Simulation:
    t_final = table.number("t_final", positive=True, example="10.0")
    dt = table.number("dt", positive=True, example="1e-3")
    if dt > t_final:
        table.fail("dt", f"must not exceed simulation.t_final = {t_final!r}; got {dt!r}")
    steps = t_final / dt
    if steps > MAX_STEPS:
        table.fail("dt", f"t_final / dt = {t_final!r} / {dt!r} = {steps:.4g} steps; at most "
                         f"{MAX_STEPS} steps per run: use a larger dt or a shorter t_final")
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
        **_robust_and_projection(table, default),
    )
    if controller.adaptation in ("gradient", "projection") and controller.sigma_theta != 0.0:
        table.fail("sigma_theta", f"is {controller.sigma_theta!r} but adaptation = "
                                  f"\"{controller.adaptation}\" does not use it; set "
                                  "adaptation = \"e-mod\" or \"sigma-mod\", or "
                                  "sigma_theta = 0.0")
    if controller.gamma == 0.0 and controller.adaptation != "gradient":
        table.fail("gamma", f"is 0.0 (a frozen network) but adaptation = "
                            f"\"{controller.adaptation}\" would still shrink the weights "
                            "every step; a frozen network has adaptation = \"gradient\" "
                            "(or set gamma > 0)")
    return controller


def _robust_and_projection(table: _Table, default: Any) -> dict[str, Any]:
    """``robust`` and its ``robust_width`` ε, and the ``theta_bar`` θ̄ of the projection law.

    Each number is required (> 0) where its setting uses it and refused where none does; one
    inherited from ``[controller]`` by an architecture that does not use it is dropped.
    """
    robust = table.string("robust", default("robust"), choices=ROBUST_TERMS, example='"sat"')
    adaptation = table.string("adaptation", default("adaptation"), choices=ADAPTATION_LAWS)
    values: dict[str, Any] = {"robust": robust}
    for key, used, example in (("robust_width", robust != "sgn", "0.05"),
                               ("theta_bar", adaptation == "projection", "10.0")):
        if used:
            values[key] = table.number(key, default(key) or _REQUIRED, positive=True,
                                       example=example)
        elif table.has(key):
            whose = ('robust = "sgn" has no boundary layer: set robust = "sat" or "tanh", or '
                     if key == "robust_width" else
                     f'adaptation = "{adaptation}" does not use it: set adaptation = '
                     '"projection", or ')
            table.fail(key, f"is {table.data[key]!r} but {whose}remove {key}")
        else:
            values[key] = 0.0
    return values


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
    activation = _activation(table, kind, kind in WEIGHTLESS_KINDS, ACTIVATIONS)
    if kind in WEIGHTLESS_KINDS:
        what = "Φ(x) = x, no weights" if kind == "identity" else "no network"
        for key in ("blocks", "hidden_layers", "width"):
            if table.has(key):
                table.fail(key, f'kind = "{kind}" has {what}; remove this key')
        return Architecture(name, kind, None, None, None, controller)
    why = " (at most that many weights per network)"
    blocks = table.integer("blocks", 1, maximum=MAX_WEIGHTS, why=why)
    hidden_layers = table.integer("hidden_layers", 1, maximum=MAX_WEIGHTS, why=why)
    width = table.integer("width", n, maximum=MAX_WEIGHTS, why=why)
    if kind == "shallow" and (blocks != 1 or hidden_layers != 1):
        key = "blocks" if blocks != 1 else "hidden_layers"
        table.fail(key, 'kind = "shallow" has one block of one hidden layer; set only width '
                        '(the hidden neurons), or use kind = "fully-connected" for a deeper net')
    # Every matrix has a weight or more: past MAX_WEIGHTS matrices, no layout is built.
    weights = (network_layout(kind, n, blocks=blocks, hidden_layers=hidden_layers,
                              width=width).n_weights
               if blocks * (hidden_layers + 1) <= MAX_WEIGHTS else None)
    if weights is None or weights > MAX_WEIGHTS:
        count = f"more than {MAX_WEIGHTS}" if weights is None else str(weights)
        table.fail("", f"the network has {count} weights (blocks = {blocks}, hidden_layers = "
                       f"{hidden_layers}, width = {width}, n = {n}); at most {MAX_WEIGHTS} "
                       "weights per network")
    return Architecture(name, kind, blocks, hidden_layers, width, controller, activation)
