"""What changed between two versions of a study: :func:`describe_changes`.

It compares two canonical forms (:meth:`~resnet_mc.pipeline.study.model.Study.canonical`),
such as the one stored with a study's results and the one of its file now, and says what
differs, one line per setting.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any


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
