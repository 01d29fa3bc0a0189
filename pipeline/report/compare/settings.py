"""Which settings two studies differ in: :func:`settings_diff` of their canonical forms.

The canonical form (:meth:`~resnet_mc.pipeline.study.model.Study.canonical`, the form the
study hash is computed from) holds every setting that determines the runs, defaults filled
in; ``description`` and the ``[report]`` roles are not in it, so they never count as a
difference. The forms are flattened to dotted keys (``simulation.dt``,
``plant.seeds``); each architecture's entries are keyed by its name (``architecture
resnet.controller.sigma_e``), so the order of the ``[[architecture]]`` tables is no
difference, and an architecture of one study only is one line (``architecture shallow-10``,
its kind on its side, ``—`` on the other). The study's ``name`` is left out: it is what the
comparison is titled by, and it always differs.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

#: A key one of the two forms does not have.
ABSENT = "—"


@dataclass(frozen=True)
class SettingDiff:
    """One setting that differs: its dotted ``key`` and its value in study A and in B, as
    JSON text (:data:`ABSENT` where that study has no such setting)."""

    key: str
    a: str
    b: str


def flatten(canonical: Mapping[str, Any]) -> dict[str, Any]:
    """``canonical`` as ``{dotted key: value}``, architectures keyed by name, ``name`` out.

    A list (the seeds ``[0, 10000]``) is one value, not one key per item.
    """
    flat: dict[str, Any] = {}

    def walk(prefix: str, value: Any) -> None:
        if isinstance(value, Mapping):
            for key, item in value.items():
                walk(f"{prefix}.{key}" if prefix else str(key), item)
        else:
            flat[prefix] = value

    walk("", {k: v for k, v in canonical.items() if k not in ("name", "architectures")})
    for arch in canonical.get("architectures", []):
        walk(f"architecture {arch['name']}", {k: v for k, v in arch.items() if k != "name"})
    return flat


def _show(value: Any) -> str:
    return json.dumps(value, sort_keys=True, ensure_ascii=False)


def settings_diff(a: Mapping[str, Any], b: Mapping[str, Any]) -> list[SettingDiff]:
    """Every setting whose value differs between the canonical forms ``a`` and ``b``, sorted
    by key; an architecture of one study only is one line (its ``kind`` against ``—``)."""
    flat_a, flat_b = flatten(a), flatten(b)
    names_a = {arch["name"] for arch in a.get("architectures", [])}
    names_b = {arch["name"] for arch in b.get("architectures", [])}
    alone = {f"architecture {name}" for name in names_a ^ names_b}
    kinds = {f"architecture {arch['name']}": arch["kind"]
             for form in (a, b) for arch in form.get("architectures", [])}
    lines = [SettingDiff(key, _show(kinds[key]) if key.split(" ", 1)[1] in names_a else ABSENT,
                         _show(kinds[key]) if key.split(" ", 1)[1] in names_b else ABSENT)
             for key in alone]
    missing = object()
    for key in flat_a.keys() | flat_b.keys():
        if key.split(".")[0] in alone:
            continue
        was, now = flat_a.get(key, missing), flat_b.get(key, missing)
        if was != now:
            lines.append(SettingDiff(key, ABSENT if was is missing else _show(was),
                                     ABSENT if now is missing else _show(now)))
    return sorted(lines, key=lambda d: d.key)
