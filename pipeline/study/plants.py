"""Reading a study's ``[plant]`` table: the random basis, a plant file, or a Python module.

``_plant`` validates the table (with the plant seeds of a ``[sweep]``, if any) and returns
the :class:`~resnet_mc.pipeline.study.settings.PlantSpec` of its ``kind``:

- ``random-basis`` (the paper's; the default): ``seed``, ``n`` and the bound ``a`` of
  A ~ U(0, a) (``bound``, 0.1);
- ``file``: a JSON file of A, ω and x0, read here, its numbers checked and digested for the
  study's hash;
- ``python``: ``drift(x, params) -> ẋ`` of the module ``module`` (beside the study file),
  ``params`` a table of numbers, ``x0`` the initial state. The module's text is read here
  (it is part of the hash); :func:`check_drift` compiles the function with Numba and calls
  it once on x0, at each grid point (``params`` may be swept), and refuses a key of
  ``params`` the function never reads (:class:`UnreadParameter`). Entries of ``params``
  and ``x0`` may be distributions (:mod:`~resnet_mc.pipeline.study.distributions`), drawn
  per plant seed: such a plant takes ``seed`` (or ``sweep.plant_seed``) as a random-basis
  plant does, a plant without one takes none, and :func:`check_drift` calls the drift at
  every plant seed's draw.
"""

from __future__ import annotations

import hashlib
import json
import keyword
import math
import re
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from resnet_mc.pipeline.randomness import Plant
from resnet_mc.pipeline.study import distributions
from resnet_mc.pipeline.study.distributions import Distribution, UniformBox
from resnet_mc.pipeline.study.errors import StudyError, _describe
from resnet_mc.pipeline.study.limits import MAX_N
from resnet_mc.pipeline.study.settings import PLANT_KINDS, PlantSpec
from resnet_mc.pipeline.study.toml_table import _REQUIRED, _Table
from resnet_mc.pipeline.study.user_code import (
    UserCodeError,
    UserFunction,
    parameters,
    read_module,
)
from resnet_mc.pipeline.study.user_source import parameters_read

#: The keys of each plant kind (besides ``kind``).
_KIND_KEYS = {
    "random-basis": ("seed", "n", "bound"),
    "file": ("file", "n"),
    "python": ("module", "function", "params", "x0", "n", "input_gain", "seed"),
}
_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def _plant(table: _Table, base: Path,
           swept: tuple[tuple[int, int] | None, tuple[int, ...] | None] | None = None,
           ) -> PlantSpec:
    kind = _kind(table)
    if kind == "python":
        _only_keys_of(table, kind)
        return _python_plant(table, base, swept)
    if swept is not None:
        if table.has("file"):
            table.fail("file", "sweep.plant_seed draws the plants, a plant file is one given "
                               "plant: remove one of the two")
        _only_keys_of(table, kind)
        seeds, seed_list = swept
        return PlantSpec(n=_n(table), seeds=seeds, seed_list=seed_list, bound=_bound(table))
    if table.has("seed") == table.has("file"):
        table.fail("", "give exactly one of seed (a plant seed or [first, last_exclusive]) "
                       'or file (e.g. file = "data/authors-plant.json")')
    _only_keys_of(table, kind)
    if table.has("seed"):
        seeds = table.seed_range("seed", count_means_range=False, example="0")
        return PlantSpec(n=_n(table), seeds=seeds, bound=_bound(table))
    file = table.string("file", example='"data/authors-plant.json"')
    plant, digest = _read_plant_file(table, base / file)
    n = _n(table, plant.n)
    if n != plant.n:
        table.fail("n", f"plant.n = {n} does not fit {file}, whose plant has n = {plant.n} "
                        f"(A is {plant.n}x{6 * plant.n}); remove plant.n or set it to {plant.n}")
    return PlantSpec(n=n, file=file, data=plant, sha256=digest, kind="file")


def _only_keys_of(table: _Table, kind: str) -> None:
    for key in table.data:
        if key != "kind" and key not in _KIND_KEYS[kind]:
            table.fail(key, f'is not a setting of a {kind} plant (kind = "{kind}" takes '
                            f'{", ".join(_KIND_KEYS[kind])})')


def _bound(table: _Table) -> float:
    return table.number("bound", PlantSpec.bound, positive=True, example="0.1")


def _kind(table: _Table) -> str:
    """The plant's kind: as given, else ``python`` for a module, ``file`` for a file."""
    if table.has("kind"):
        return table.string("kind", choices=PLANT_KINDS, example='"python"')
    if table.has("module"):
        return "python"
    return "file" if table.has("file") and not table.has("seed") else "random-basis"


def _python_plant(table: _Table, base: Path, swept: Any) -> PlantSpec:
    """A plant of a Python module: its text read, x0 and params checked (not yet compiled);
    its plant seeds where it draws a parameter or x0."""
    module = table.string("module", example='"plants/lorenz.py"')
    function = table.string("function", "drift", example='"drift"')
    try:
        drift = read_module(base, module, function)
    except UserCodeError as exc:
        table.fail("module", str(exc))
    raw_x0 = table.data.get("x0")
    x0: tuple[float, ...] | UniformBox = (
        distributions.initial_state(table, raw_x0) if isinstance(raw_x0, dict)
        else _vector(table, "x0", example="[1.0, 1.0, 1.0]"))
    n = _n(table, len(x0))
    if n != len(x0):
        table.fail("n", f"plant.n = {n} does not fit x0, which has {len(x0)} entries; remove "
                        f"plant.n or set it to {len(x0)}")
    plant = PlantSpec(n=n, kind="python", drift=drift,
                      input_gain=_input_gain(table, base, module), params=_params(table), x0=x0)
    seeds, seed_list = _python_seeds(table, plant, swept)
    return replace(plant, seeds=seeds, seed_list=seed_list)


def _python_seeds(table: _Table, plant: PlantSpec, swept: Any
                  ) -> tuple[tuple[int, int] | None, tuple[int, ...] | None]:
    """The plant seeds of a Python plant: those of ``seed`` or ``sweep.plant_seed`` where it
    draws a parameter or x0 (required then), none where it draws nothing (refused then)."""
    if not distributions.is_drawn(plant):
        if swept is not None:
            table.fail("module", "sweep.plant_seed draws plants, and this python plant draws "
                                 "nothing (no params entry or x0 is a distribution): remove "
                                 "sweep.plant_seed, or make a parameter a distribution, e.g. "
                                 "params.k = { uniform = [0.5, 1.5] }")
        if table.has("seed"):
            table.fail("seed", "this python plant draws nothing (no params entry or x0 is a "
                               "distribution), so a plant seed would change no run: remove "
                               "plant.seed, or make a parameter a distribution, e.g. "
                               "params.k = { uniform = [0.5, 1.5] }")
        return None, None
    if swept is not None:
        return swept
    if not table.has("seed"):
        drawn = next((f"params.{name}" for name, value in plant.params
                      if isinstance(value, Distribution)), "x0")
        table.fail("seed", f"missing; required: plant.{drawn} is a distribution, drawn once per "
                           "plant seed: give the plant seeds, e.g. seed = [0, 20] (20 plants) "
                           "or seed = 0 (one)")
    return table.seed_range("seed", count_means_range=False, example="[0, 20]"), None


def _vector(table: _Table, name: str, *, example: str) -> tuple[float, ...]:
    """A list of 1 … MAX_N finite numbers."""
    value = table._get(name, _REQUIRED, "a list of numbers (the initial state, n of them)",
                       example)
    if not isinstance(value, list) or not value or not _numbers_only(value) \
            or any(isinstance(v, list) for v in value):
        table.fail(name, f"must be a list of numbers, e.g. {name} = {example}; got "
                         f"{_describe(value)}")
    if len(value) > MAX_N:
        table.fail(name, f"has {len(value)} entries; at most {MAX_N} (the largest n)")
    inner = _Table({str(i): v for i, v in enumerate(value)}, table.path(name), table.file,
                   tuple(str(i) for i in range(len(value))))
    return tuple(inner.number(str(i)) for i in range(len(value)))


def _params(table: _Table) -> tuple[tuple[str, float | Distribution], ...]:
    """``params``: a table of numbers (or distributions, :func:`.distributions.parameter`)
    whose keys are Python names (``params.rho``)."""
    raw = table.data.get("params", {})
    if not isinstance(raw, dict):
        table.fail("params", f"must be a table of numbers, e.g. params = {{rho = 28.0}}; got "
                             f"{_describe(raw)}")
    for name in raw:
        if not _IDENTIFIER.match(name) or keyword.iskeyword(name):
            table.fail(f"params.{name}", "is not a Python name; drift reads each parameter as "
                                         "params.<name>: use letters, digits and _")
    inner = _Table(raw, table.path("params"), table.file, tuple(raw))
    return tuple((name, distributions.parameter(inner, name, value))
                 for name, value in raw.items())


def _input_gain(table: _Table, base: Path, module: str) -> UserFunction | None:
    """``input_gain``: the name of a function of the plant's module, g(x, t, params) or
    g(x, params) (:func:`check_input_gain` calls it at x0)."""
    if not table.has("input_gain"):
        return None
    name = table.string("input_gain", example='"g"')
    try:
        return read_module(base, module, name)
    except UserCodeError as exc:
        table.fail("input_gain", str(exc))


def check_input_gain(table: _Table, plant: PlantSpec) -> None:
    """Compile a Python plant's input gain and call it at x0 (its first plant draw's), t = 0:
    a finite, invertible n × n array, so that no run stops at its first step."""
    gain = plant.input_gain
    if gain is None:
        return
    first = plant.plant(plant.plant_seeds()[0])
    try:
        timed = gain.takes_time()
        value = gain.call(np.array(first.x0), *((0.0,) if timed else ()),
                          parameters(first.params))
    except UserCodeError as exc:
        table.fail("input_gain", str(exc))
    except Exception as exc:  # noqa: BLE001 - whatever the user's function raises
        table.fail("input_gain", f"{gain.function}(x0, params) of {gain.path} raised "
                                 f"{type(exc).__name__}: {exc}")
    call = f"{gain.function}(x0{', t' if timed else ''}, params) of {gain.path}"
    n = plant.n
    if not isinstance(value, np.ndarray) or value.dtype.kind not in "fiu" \
            or value.shape != (n, n):
        got = f"shape {value.shape}" if isinstance(value, np.ndarray) else type(value).__name__
        table.fail("input_gain", f"{call} must return an n x n array of numbers (n = {n}, "
                                 f"one input per state); got {got}")
    if not np.isfinite(value).all():
        table.fail("input_gain", f"{call} must be finite; got {value.tolist()}")
    if np.linalg.matrix_rank(value) < n:
        table.fail("input_gain", f"{call} is singular at x0 ({value.tolist()}): u = g^-1 v "
                                 "needs a plant fully actuated along its runs")


def check_drift(table: _Table, plant: PlantSpec, readers: tuple[UserFunction, ...] = ()
                ) -> None:
    """Compile a Python plant's drift and call it on x0: a finite array of shape (n,).

    A plant that draws parameters or x0 is checked at each plant seed's draw; an error then
    names the seed and the drawn values (a key the drift never reads is an error of the key,
    whatever the draw). ``readers``: other functions given the plant's ``params`` as their
    last argument (a Python disturbance d(t, params)); a key one of them reads is read.
    """
    if not distributions.is_drawn(plant):
        _check_drift_at(table, plant, readers)
        return
    for plant_seed in plant.plant_seeds():
        instance = plant.plant(plant_seed)
        values = distributions.drawn_values(plant, instance)
        shown = ", ".join(f"{name} = {value!r}" for name, value in values.items())
        infinite = [name for name, value in values.items() if not math.isfinite(value)]
        if infinite:
            key = infinite[0].removeprefix(distributions.PARAM_COLUMN)
            table.fail("x0" if key.startswith(distributions.X0_COLUMN) else f"params.{key}",
                       f"plant seed {plant_seed} draws {shown}: a drawn value must be finite; "
                       "narrow the distribution")
        try:
            _check_drift_at(table, replace(plant, params=instance.params,
                                           x0=tuple(float(v) for v in instance.x0)), readers)
        except UnreadParameter:
            raise
        except StudyError as exc:
            raise StudyError(exc.file, exc.key, f"{exc.message} (plant seed {plant_seed}, "
                                                f"which draws {shown})") from None


def _check_drift_at(table: _Table, plant: PlantSpec,
                    readers: tuple[UserFunction, ...] = ()) -> None:
    """Compile a Python plant's drift and call it once on x0: a finite array of shape (n,)."""
    assert plant.drift is not None and plant.x0 is not None
    drift = plant.drift
    _every_parameter_read(table, plant, readers, misspelt_only=True)
    try:
        at_t0 = (0.0,) if drift.takes_time() else ()  # drift(x, t, params) at t = 0
        value = drift.call(np.array(plant.x0), *at_t0, parameters(plant.params))
    except UserCodeError as exc:
        table.fail("function", str(exc))
    except Exception as exc:  # noqa: BLE001 - whatever the user's function raises
        table.fail("function", f"{drift.function}(x0, params) of {drift.path} raised "
                               f"{type(exc).__name__}: {exc}")
    call = f"{drift.function}(x0, params) of {drift.path}"
    if not isinstance(value, np.ndarray) or value.dtype.kind not in "fiu":
        table.fail("function", f"{call} must return an array of {plant.n} numbers; got "
                               f"{type(value).__name__}")
    if value.shape != (plant.n,):
        table.fail("function", f"{call} must return an array of shape ({plant.n},), the "
                               f"shape of x0; got shape {value.shape}")
    if not np.isfinite(value).all():
        table.fail("function", f"{call} must be finite; got {value.tolist()}")
    _every_parameter_read(table, plant, readers, misspelt_only=False)


class UnreadParameter(StudyError):
    """A key of ``params`` that the drift never reads (``name``, without ``params.``).

    :func:`~.sweep._at_point` names such a key by its ``[sweep.params]`` entry where it is
    swept: the key is wrong, not one of its values.
    """

    def __init__(self, file: str, key: str, message: str, name: str) -> None:
        super().__init__(file, key, message)
        self.name = name


def _every_parameter_read(table: _Table, plant: PlantSpec, readers: tuple[UserFunction, ...],
                          *, misspelt_only: bool) -> None:
    """Refuse a key of ``params`` that the drift never reads (it would change no run).

    What counts as reading a key is :func:`~.user_source.parameters_read`'s; where it cannot
    tell, every key is read. With ``misspelt_only`` (before Numba compiles the drift), only
    where the drift also reads a key that ``params`` lacks: Numba's message would name the
    missing key, this one names both.
    """
    assert plant.drift is not None
    drift, names = plant.drift, tuple(name for name, _ in plant.params)
    read = parameters_read(drift.source, drift.function, names, argument=-1)  # the last
    # a key its input gain or its Python disturbance reads is read too
    for reader in (plant.input_gain, *readers):
        if read is not None and reader is not None:
            by_reader = parameters_read(reader.source, reader.function, names, argument=-1)
            read = None if by_reader is None else read | by_reader
    unread = [] if read is None else [name for name in names if name not in read]
    if not unread:
        return
    assert read is not None
    missing = sorted(read - {*names, ""})
    if misspelt_only and not missing:
        return
    shown = ", ".join(f"params.{name}" for name in names if name in read) or "no key"
    if missing:
        shown += (f", and {', '.join(f'params.{name}' for name in missing)}, not "
                  f"{'a key' if len(missing) == 1 else 'keys'} of params")
    name = unread[0]
    raise UnreadParameter(table.file, table.path(f"params.{name}"),
                          f"{drift.function}(x, params) of {drift.path} never reads "
                          f"params.{name} (it reads {shown}), so its value would change no "
                          f"run: remove the key, or read it in {drift.function}", name)


def _n(table: _Table, default: Any = _REQUIRED) -> int:
    return table.integer("n", default, maximum=MAX_N, why=" (the plant's A is n x 6n)")


def _read_plant_file(table: _Table, path: Path) -> tuple[Plant, str]:
    """Load ``{"A": n x 6n, "omega": n, "xinit": n}`` from JSON; return it and its digest."""
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        table.fail("file", f"no such plant file: {path}")
    except (OSError, ValueError, RecursionError) as exc:
        table.fail("file", f"cannot read {path} as JSON ({exc})")
    if not isinstance(raw, dict) or not {"A", "omega", "xinit"} <= raw.keys():
        table.fail("file", f"{path} must be a JSON object with keys A (n x 6n), omega (n) and "
                           "xinit (n)")
    try:
        if not all(_numbers_only(raw[key]) for key in ("A", "omega", "xinit")):
            raise TypeError  # numpy would read true as 1.0 and "0.5" as 0.5
        A = np.array(raw["A"], dtype=np.float64)
        omega = np.array(raw["omega"], dtype=np.float64).reshape(-1)
        x0 = np.array(raw["xinit"], dtype=np.float64).reshape(-1)
    except (TypeError, ValueError, OverflowError):
        table.fail("file", f"{path}: A, omega and xinit must hold numbers only")
    n = x0.shape[0]
    if n < 1 or A.shape != (n, 6 * n) or omega.shape != (n,):
        table.fail("file", f"{path}: shapes do not fit: A {A.shape}, omega {omega.shape}, "
                           f"xinit {x0.shape}; need A (n, 6n), omega (n,), xinit (n,)")
    if n > MAX_N:
        table.fail("file", f"{path}: n = {n} (the length of xinit) is more than {MAX_N}")
    if not (np.isfinite(A).all() and np.isfinite(omega).all() and np.isfinite(x0).all()):
        table.fail("file", f"{path}: A, omega and xinit must be finite numbers")
    digest = hashlib.sha256(b"".join(np.ascontiguousarray(a).tobytes()
                                     for a in (A, x0, omega))).hexdigest()
    return Plant(A=A, x0=x0, omega=omega), digest


def _numbers_only(value: Any) -> bool:
    """Whether ``value`` is a number or nested lists of numbers only (no booleans)."""
    stack = [value]
    while stack:
        item = stack.pop()
        if isinstance(item, list):
            stack.extend(item)
        elif isinstance(item, bool) or not isinstance(item, int | float):
            return False
    return True
