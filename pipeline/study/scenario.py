"""Reading a study's scenario tables: ``[reference]``, ``[disturbance]``, an activation.

The paper's world is the default of each: x_d = 0.5 + sin(ω t) with ω_i ~ U(0, 20) drawn with
the plant, no disturbance, the exact state measured, tanh. ``_reference`` and
``_disturbance`` validate the tables of one grid point (swept values filled in) against the
plant (its kind and n) and return a
:class:`~resnet_mc.pipeline.study.settings.Reference` and a
:class:`~resnet_mc.pipeline.study.settings.Disturbance`; ``check_reference`` compiles a
Python reference and checks its table over the horizon (finite, of shape (n,)).
"""

from __future__ import annotations

from pathlib import Path

from resnet_mc.pipeline.study.limits import MAX_NOISE_VALUES
from resnet_mc.pipeline.study.settings import (
    DISTURBANCE_KINDS,
    REFERENCE_KINDS,
    Disturbance,
    PlantSpec,
    Reference,
    Simulation,
)
from resnet_mc.pipeline.study.toml_table import _REQUIRED, _Table
from resnet_mc.pipeline.study.user_code import UserCodeError, read_module

_SINUSOID_KEYS = ("offset", "amplitude", "phase", "omega_max", "omega")
#: The keys of each disturbance kind (besides kind and measurement_noise).
_DISTURBANCE_KEYS = {"none": (), "sinusoid": ("amplitude", "frequency", "phase"),
                     "white": ("intensity",), "python": ("module", "function")}


def _reference(table: _Table, plant: PlantSpec, base: Path) -> Reference:
    kind = table.string("kind", "sinusoid", choices=REFERENCE_KINDS, example='"sinusoid"')
    if kind == "python":
        for key in _SINUSOID_KEYS:
            if table.has(key):
                table.fail(key, 'is a setting of the sinusoid; kind = "python" takes module '
                                "and function (xd(t) -> (x_d, xd_dot))")
        module = table.string("module", example='"references/ramp.py"')
        try:
            function = read_module(base, module, table.string("function", "xd",
                                                              example='"xd"'))
        except UserCodeError as exc:
            table.fail("module", str(exc))
        return Reference(kind="python", function=function)
    for key in ("module", "function"):
        if table.has(key):
            table.fail(key, 'a sinusoid reference has no module; set kind = "python" for a '
                            "function xd(t) -> (x_d, xd_dot)")
    n = plant.n
    offset = _number_or_vector(table, "offset", Reference.offset, n)
    amplitude = _number_or_vector(table, "amplitude", Reference.amplitude, n, minimum=0.0)
    phase = _number_or_vector(table, "phase", Reference.phase, n)
    omega = None
    if table.has("omega"):
        given = _number_or_vector(table, "omega", 0.0, n, minimum=0.0)
        omega = given if isinstance(given, tuple) else (given,) * n
        if table.has("omega_max"):
            table.fail("omega_max", "omega is given, so no frequency is drawn: remove "
                                    "omega_max (or omega)")
    elif plant.kind == "python":
        table.fail("omega", 'missing; a python plant draws no frequencies: give omega, one '
                            "number or n of them (e.g. omega = [1.0, 2.0, 3.0])")
    omega_max = table.number("omega_max", Reference.omega_max, positive=True, example="20.0")
    if plant.kind == "file" and table.has("omega_max"):
        table.fail("omega_max", f"the plant file {plant.file} gives the frequencies; nothing "
                                "is drawn: remove omega_max (or set omega)")
    return Reference(offset=offset, amplitude=amplitude, phase=phase, omega_max=omega_max,
                     omega=omega)


def _number_or_vector(table: _Table, name: str, default: float, n: int,
                      minimum: float | None = None) -> float | tuple[float, ...]:
    """A number (every state) or a list of n numbers (one per state)."""
    value = table.data.get(name, default)
    if not isinstance(value, list):
        return table.number(name, default, minimum=minimum)
    if len(value) != n:
        table.fail(name, f"must be one number or a list of n = {n} numbers; got a list of "
                         f"{len(value)}")
    inner = _Table({f"{name}[{i}]": v for i, v in enumerate(value)}, table.key, table.file,
                   tuple(f"{name}[{i}]" for i in range(n)))
    return tuple(inner.number(f"{name}[{i}]", minimum=minimum) for i in range(n))


def check_reference(table: _Table, reference: Reference, n: int,
                    simulation: Simulation) -> None:
    """A Python reference compiles, and x_d, ẋ_d are finite arrays (n,) at every step."""
    if reference.kind != "python":
        return
    from resnet_mc.pipeline.study.inputs import reference_tables

    try:
        reference_tables(reference, None, n, simulation.dt, simulation.n_steps)
    except UserCodeError as exc:
        table.fail("function", str(exc))


def _disturbance(table: _Table, n: int, simulation: Simulation,
                 base: Path | None = None) -> Disturbance:
    kind = table.string("kind", "none", choices=DISTURBANCE_KINDS, example='"white"')
    for key in ("amplitude", "frequency", "intensity", "phase", "module", "function"):
        if table.has(key) and key not in _DISTURBANCE_KEYS[kind]:
            takes = ", ".join(_DISTURBANCE_KEYS[kind]) or "no settings but measurement_noise"
            table.fail(key, f'is not a setting of kind = "{kind}" (it takes {takes})')
    sinusoid, white = kind == "sinusoid", kind == "white"
    function = None
    if kind == "python":
        module = table.string("module", example='"plants/forcing.py"')
        try:
            function = read_module(base or Path("."), module,
                                   table.string("function", "d", example='"d"'))
        except UserCodeError as exc:
            table.fail("module", str(exc))
    disturbance = Disturbance(
        kind=kind,
        amplitude=(_number_or_vector(table, "amplitude", _REQUIRED, n, minimum=0.0)
                   if sinusoid else 0.0),
        frequency=(_number_or_vector(table, "frequency", _REQUIRED, n, minimum=0.0)
                   if sinusoid else 0.0),
        intensity=table.number("intensity", minimum=0.0, example="0.1") if white else 0.0,
        measurement_noise=table.number("measurement_noise", 0.0, minimum=0.0, example="0.01"),
        phase=_number_or_vector(table, "phase", 0.0, n) if sinusoid else 0.0,
        function=function,
    )
    values = n * simulation.n_steps
    for key, drawn in (("intensity", white), ("measurement_noise",
                                              disturbance.measurement_noise > 0.0)):
        if drawn and values > MAX_NOISE_VALUES:
            table.fail(key, f"draws n x t_final / dt = {n} x {simulation.n_steps} = {values} "
                            f"numbers per run; at most {MAX_NOISE_VALUES} (each batch holds "
                            "its runs' draws): use a larger dt or a shorter t_final")
    return disturbance


def check_disturbance(table: _Table, disturbance: Disturbance, plant: PlantSpec,
                      simulation: Simulation) -> None:
    """A Python disturbance compiles, and d(t, params) is a finite array (n,) at every step
    (params those of the plant's first draw)."""
    if disturbance.kind != "python":
        return
    from resnet_mc.pipeline.study.inputs import disturbance_table

    first = plant.plant(plant.plant_seeds()[0])
    try:
        disturbance_table(disturbance.function, first.params, plant.n, simulation.dt,
                          simulation.n_steps)
    except UserCodeError as exc:
        table.fail("function", str(exc))


def _activation(table: _Table, kind: str, weightless: bool, choices: tuple[str, ...]) -> str:
    """An architecture's ``activation`` (tanh by default); none for a weightless kind."""
    if weightless and table.has("activation"):
        table.fail("activation", f'kind = "{kind}" has no hidden layer, so no activation; '
                                 "remove this key")
    return table.string("activation", "tanh", choices=choices, example='"swish"')

