"""Study errors: :class:`StudyError`, and how a TOML value is written in its messages.

A study that cannot be run raises :class:`StudyError`, whose message names the file, the key
and what is allowed. ``_describe`` names a value and its TOML type (``an integer (3)``) and
``_toml`` writes a value as it would appear in the file (``"e-mod"``, ``true``).
"""

from __future__ import annotations

import json
from typing import Any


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


def _toml(value: Any) -> str:
    """``value`` as it would be written in TOML (for messages)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str | list | dict):
        return json.dumps(value)
    return repr(value)
