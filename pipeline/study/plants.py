"""Reading a study's ``[plant]`` table: plant seeds, or a plant file (JSON of A, ω, x0).

``_plant`` validates the table (with the plant seeds of a ``[sweep]``, if any) and returns
the :class:`~resnet_mc.pipeline.study.settings.PlantSpec`; a plant file is read here, its
numbers checked and digested for the study's hash.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np

from resnet_mc.pipeline.randomness import Plant
from resnet_mc.pipeline.study.limits import MAX_N
from resnet_mc.pipeline.study.settings import PlantSpec
from resnet_mc.pipeline.study.toml_table import _REQUIRED, _Table


def _plant(table: _Table, base: Path,
           swept: tuple[tuple[int, int] | None, tuple[int, ...] | None] | None = None,
           ) -> PlantSpec:
    if swept is not None:
        if table.has("file"):
            table.fail("file", "sweep.plant_seed draws the plants, a plant file is one given "
                               "plant: remove one of the two")
        seeds, seed_list = swept
        return PlantSpec(n=_n(table), seeds=seeds, seed_list=seed_list)
    if table.has("seed") == table.has("file"):
        table.fail("", "give exactly one of seed (a plant seed or [first, last_exclusive]) "
                       'or file (e.g. file = "data/authors-plant.json")')
    if table.has("seed"):
        seeds = table.seed_range("seed", count_means_range=False, example="0")
        return PlantSpec(n=_n(table), seeds=seeds)
    file = table.string("file", example='"data/authors-plant.json"')
    plant, digest = _read_plant_file(table, base / file)
    n = _n(table, plant.n)
    if n != plant.n:
        table.fail("n", f"plant.n = {n} does not fit {file}, whose plant has n = {plant.n} "
                        f"(A is {plant.n}x{6 * plant.n}); remove plant.n or set it to {plant.n}")
    return PlantSpec(n=n, file=file, data=plant, sha256=digest)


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
