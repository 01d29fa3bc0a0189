"""The roles of a study's architectures in its report: the ``[report]`` table, :class:`Roles`.

A report compares networks: *the* ResNet (``subject``) against *the* fully-connected DNN
(``comparator``) and the no-network ``baseline``; the decomposition steps from the comparator
through ``identity`` (Φ(x) = x) and the ``frozen`` ResNet (γ = 0) to the subject. Which
architecture plays which role is declared, never taken from the order of the
``[[architecture]]`` tables::

    [report]
    subject = "resnet"              # the network the report is about
    comparator = "fully-connected"  # what it is compared with first (the paper's pair)
    baseline = "none"               # the no-network baseline
    frozen = "resnet-frozen"        # the decomposition's frozen ResNet (γ = 0)
    identity = "identity"           # the decomposition's Φ(x) = x
    reference = "paper-table1"      # the paper's numbers the report may quote

A role left out takes its default only where that is unambiguous (:func:`resolve_roles`):
``subject`` the study's one adaptive (γ > 0) ResNet, ``comparator`` its one adaptive
fully-connected DNN, ``baseline`` its one ``kind = "none"``, ``identity`` its one
``kind = "identity"``, ``frozen`` its one ResNet with γ = 0 (of those, the one with the
subject's layout). None where the study has no such network; two or more candidates are an
error that names them and the fix. ``reference`` has no default: a study without it is a
user's study, and its report quotes no number of the paper.

The ``[report]`` table says how results are read, not what is run: it is not part of the
study's canonical form, so declaring or changing roles keeps the study's hash and its
stored results.
"""

from __future__ import annotations

import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from importlib import resources

from resnet_mc.pipeline.study.settings import Architecture
from resnet_mc.pipeline.study.toml_table import _Table


@dataclass(frozen=True)
class Roles:
    """Which architecture (by name) plays which part in the study's report.

    Attributes
    ----------
    subject : str or None
        The network the report is about (the adaptive ResNet); None only when the study has
        no adaptive ResNet and declares no subject.
    comparator : str or None
        The network the subject is compared with first (the adaptive fully-connected DNN):
        the pair the paper compared, and the only pair its decrease (63.93 %) attaches to.
    baseline : str or None
        The no-network baseline (``kind = "none"``).
    frozen : str or None
        The decomposition's frozen ResNet (γ = 0).
    identity : str or None
        The decomposition's Φ(x) = x (``kind = "identity"``).
    reference : str or None
        The entry of ``pipeline/report/paper_reference.toml`` whose numbers the report may
        quote; None for a user's study (no paper numbers).
    """

    subject: str | None = None
    comparator: str | None = None
    baseline: str | None = None
    frozen: str | None = None
    identity: str | None = None
    reference: str | None = None


#: The architecture roles (every field of :class:`Roles` but ``reference``).
ARCHITECTURE_ROLES: tuple[str, ...] = tuple(f.name for f in fields(Roles)
                                            if f.name != "reference")
#: The keys of a study's ``[report]`` table.
REPORT_KEYS: tuple[str, ...] = (*ARCHITECTURE_ROLES, "reference")

#: What each role's default is chosen among, in words (for the ambiguity message).
_CANDIDATES: dict[str, tuple[str, Callable[[Architecture], bool]]] = {
    "subject": ("adaptive (gamma > 0) ResNets",
                lambda a: a.kind == "resnet" and a.controller.gamma > 0),
    "comparator": ("adaptive (gamma > 0) fully-connected DNNs",
                   lambda a: a.kind == "fully-connected" and a.controller.gamma > 0),
    "baseline": ('kind = "none" networks', lambda a: a.kind == "none"),
    "frozen": ("frozen (gamma = 0) ResNets",
               lambda a: a.kind == "resnet" and a.controller.gamma == 0),
    "identity": ('kind = "identity" networks', lambda a: a.kind == "identity"),
}


def reference_names() -> tuple[str, ...]:
    """The entries of the shipped ``paper_reference.toml`` a study may name as ``reference``:
    its ``[studies.<name>]`` and the studies its ``[improvement]`` is quoted for."""
    path = resources.files("resnet_mc.pipeline") / "report" / "paper_reference.toml"
    data = tomllib.loads(path.read_text("utf-8"))
    names = [*data.get("studies", {}), *data.get("improvement", {}).get("studies", [])]
    return tuple(dict.fromkeys(names))


def resolve_roles(table: _Table, architectures: Sequence[Architecture]) -> Roles:
    """The roles of ``[report]`` (``table``, empty where the file has none), defaults filled in.

    Raises StudyError (one line, naming the key and the fix) for a name that is not an
    architecture of the study, one architecture in two roles, an unknown ``reference``, or a
    role left out whose default is ambiguous.
    """
    names = [a.name for a in architectures]
    chosen: dict[str, str | None] = {}
    for role in ARCHITECTURE_ROLES:
        if table.has(role):
            name = table.string(role, example='"resnet"')
            if name not in names:
                table.fail(role, f"{name!r} is not an architecture of the study; its "
                                 f"architectures: {', '.join(names)}")
            chosen[role] = name
        else:
            chosen[role] = _default(table, role, architectures, chosen)
    taken: dict[str, str] = {}
    for role in ARCHITECTURE_ROLES:
        name = chosen[role]
        if name is None:
            continue
        if name in taken:
            table.fail(role, f"{name!r} is already the {taken[name]}; give each role its own "
                             "architecture")
        taken[name] = role
    reference = None
    if table.has("reference"):
        known = reference_names()
        reference = table.string("reference", example='"paper-table1"')
        if reference not in known:
            table.fail("reference", f"unknown reference {reference!r}; allowed: "
                                    f"{', '.join(known)} (entries of "
                                    "pipeline/report/paper_reference.toml), or leave it out "
                                    "for a study that quotes no number of the paper")
    return Roles(**chosen, reference=reference)


def _default(table: _Table, role: str, architectures: Sequence[Architecture],
             chosen: dict[str, str | None]) -> str | None:
    """The one candidate for ``role`` (None if none); an error naming them if several."""
    what, fits = _CANDIDATES[role]
    found = [a for a in architectures if fits(a)]
    if role == "frozen" and len(found) > 1 and chosen.get("subject") is not None:
        subject = next(a for a in architectures if a.name == chosen["subject"])
        same = [a for a in found if a.layout_args() == subject.layout_args()]
        found = same if len(same) == 1 else found
    if len(found) <= 1:
        return found[0].name if found else None
    listed = ", ".join(repr(a.name) for a in found)
    table.fail(role, f"ambiguous: the study has {len(found)} {what} ({listed}); say which "
                     f'one its report is about: [report] {role} = "{found[0].name}"')
