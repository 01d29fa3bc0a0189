"""What changed between two versions of a study: :func:`describe_changes`.

It compares two canonical forms (:meth:`~resnet_mc.pipeline.study.model.Study.canonical`),
such as the one stored with a study's results and the one of its file now, and says what
differs, one line per setting. :func:`differences` is the same comparison as data, for
``mc compare``'s table of the settings two studies differ in.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

#: The value of a setting that one of two forms does not have.
UNSET: Any = object()


def flatten(canonical: Mapping[str, Any]) -> dict[str, Any]:
    """``canonical`` as ``{dotted key: value}`` (``simulation.dt``); each architecture's
    entries under ``architecture <name>`` (``architecture resnet.controller.sigma_e``), so
    that architectures are matched by name. A list is one value, not one key per item."""
    flat: dict[str, Any] = {}

    def walk(prefix: str, value: Any) -> None:
        if isinstance(value, Mapping):
            for key, item in value.items():
                walk(f"{prefix}.{key}" if prefix else str(key), item)
        else:
            flat[prefix] = value

    walk("", {k: v for k, v in canonical.items() if k != "architectures"})
    for arch in canonical.get("architectures", []):
        walk(f"architecture {arch['name']}", {k: v for k, v in arch.items() if k != "name"})
    return flat


def architecture_names(canonical: Mapping[str, Any]) -> set[str]:
    return {arch["name"] for arch in canonical.get("architectures", [])}


def differences(old: Mapping[str, Any], new: Mapping[str, Any]) -> list[tuple[str, Any, Any]]:
    """``(key, old value, new value)`` of each setting that differs, sorted by key
    (:data:`UNSET` where a form lacks it); the settings of an architecture that only one of
    the forms has are left out (:func:`architecture_names` tells them)."""
    before, after = flatten(old), flatten(new)
    alone = {f"architecture {name}"
             for name in architecture_names(old) ^ architecture_names(new)}
    return [(key, before.get(key, UNSET), after.get(key, UNSET))
            for key in sorted(before.keys() | after.keys())
            if key.split(".")[0] not in alone
            and before.get(key, UNSET) != after.get(key, UNSET)]


def describe_changes(old: Mapping[str, Any], new: Mapping[str, Any]) -> list[str]:
    """Human-readable differences between two canonical forms, one line per setting.

    Architectures are matched by name, so a reordering is not a change.
    """
    names_before, names_after = architecture_names(old), architecture_names(new)
    lines = [f"architecture {name}: removed" for name in sorted(names_before - names_after)]
    lines += [f"architecture {name}: added" for name in sorted(names_after - names_before)]
    lines += [f"{key}: {_show(was)} -> {_show(now)}" for key, was, now in differences(old, new)]
    return lines


def _show(value: Any) -> str:
    return json.dumps(value) if isinstance(value, str | int | float | list | None) else "(unset)"
