"""Which settings two studies differ in: :func:`settings_diff` of their canonical forms.

The canonical form (:meth:`~resnet_mc.pipeline.study.model.Study.canonical`, the form the
study hash is computed from) holds every setting that determines the runs, defaults filled
in; ``description`` and the ``[report]`` roles are not in it, so they never count as a
difference. The forms are compared as the study guard compares them
(:mod:`~resnet_mc.pipeline.study.changes`): flattened to dotted keys (``simulation.dt``,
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

from resnet_mc.pipeline.study.changes import UNSET, architecture_names, differences

#: A key one of the two forms does not have.
ABSENT = "—"


@dataclass(frozen=True)
class SettingDiff:
    """One setting that differs: its dotted ``key`` and its value in study A and in B, as
    JSON text (:data:`ABSENT` where that study has no such setting)."""

    key: str
    a: str
    b: str


def _show(value: Any) -> str:
    return json.dumps(value, sort_keys=True, ensure_ascii=False)


def settings_diff(a: Mapping[str, Any], b: Mapping[str, Any]) -> list[SettingDiff]:
    """Every setting whose value differs between the canonical forms ``a`` and ``b``, sorted
    by key (:func:`~resnet_mc.pipeline.study.changes.differences`, the study guard's
    comparison, less the study's ``name``); an architecture of one study only is one line
    (its ``kind`` against ``—``)."""
    names_a, names_b = architecture_names(a), architecture_names(b)
    kinds = {arch["name"]: arch["kind"]
             for form in (a, b) for arch in form.get("architectures", [])}
    lines = [SettingDiff(f"architecture {name}",
                         _show(kinds[name]) if name in names_a else ABSENT,
                         _show(kinds[name]) if name in names_b else ABSENT)
             for name in names_a ^ names_b]
    lines += [SettingDiff(key, ABSENT if was is UNSET else _show(was),
                          ABSENT if now is UNSET else _show(now))
              for key, was, now in differences(a, b) if key != "name"]
    return sorted(lines, key=lambda d: d.key)
