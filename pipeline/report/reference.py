"""The paper's numbers (:class:`Reference`), from the data file beside this module.

A study's report quotes them only where the study declares which of them it reproduces,
``[report] reference = "paper-table1"`` (:attr:`Study.roles`; :func:`study_reference`), not
by its name: a renamed or cut-down copy with the reference keeps them, a user's study without
one gets none.

``paper_reference.toml`` (package data of ``resnet_mc.pipeline.report``) holds every number of
the paper that a report quotes: its Table I values per study and architecture, its decrease of
the norms (ResNet vs the fully-connected DNN), the e-modification run's ultimate bound, the
settings a sweep may vary and its runs per architecture. Nothing else in the code base holds
a number of the paper.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources

from resnet_mc.pipeline.report.metrics import PAPER_METRICS
from resnet_mc.pipeline.study import Study

#: Where the reference file is in a source tree (the reports say where their numbers are from).
REFERENCE_FILE = "pipeline/report/paper_reference.toml"


@dataclass(frozen=True)
class Reference:
    """The paper's numbers for one study (empty where the paper has none).

    Attributes
    ----------
    values : mapping
        architecture name → metric → the paper's value.
    improvement : mapping
        metric → the paper's decrease, ResNet vs fully-connected, in percent.
    ultimate_bound : float or None
        The paper's ultimate bound on ‖e(t)‖.
    weights_from : str or None
        The study whose best ResNet initial weights the paper re-simulates under this one.
    settings : mapping
        The paper's value of a setting a sweep may vary (``sigma_e`` -> 2.0, ...), to mark it
        in a sensitivity report.
    """

    values: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    improvement: Mapping[str, float] = field(default_factory=dict)
    ultimate_bound: float | None = None
    weights_from: str | None = None
    source: str = ""
    settings: Mapping[str, float] = field(default_factory=dict)

    @property
    def empty(self) -> bool:
        return not (self.values or self.improvement or self.ultimate_bound is not None)


def reference_text() -> str:
    """The text of the shipped reference file (:data:`REFERENCE_FILE`)."""
    path = resources.files("resnet_mc.pipeline.report") / "paper_reference.toml"
    return path.read_text("utf-8")


def paper_claim(text: str | None = None) -> dict[str, float]:
    """The paper's decrease of each norm, ResNet vs the fully-connected DNN, in percent
    (the reference file's ``[improvement]``), whatever the study: what a sweep tests."""
    data = tomllib.loads(reference_text() if text is None else text)
    claim = data.get("improvement", {})
    return {m: float(claim[m]) for m in PAPER_METRICS if m in claim}


def paper_runs(text: str | None = None) -> int:
    """The paper's Monte Carlo runs per architecture (the reference file's
    ``[monte_carlo] runs``): the N of its best of N."""
    data = tomllib.loads(reference_text() if text is None else text)
    return int(data["monte_carlo"]["runs"])


def load_reference(study_name: str, text: str | None = None) -> Reference:
    """The paper's numbers of the entry ``study_name`` of the reference file (from ``text``,
    or the file); a study's are :func:`study_reference`'s."""
    data = tomllib.loads(reference_text() if text is None else text)
    entry = data.get("studies", {}).get(study_name, {})
    values = {k: {m: float(v[m]) for m in PAPER_METRICS if m in v}
              for k, v in entry.items() if isinstance(v, dict)}
    claim = data.get("improvement", {})
    improvement = (paper_claim(text) if study_name in claim.get("studies", []) else {})
    bound = entry.get("ultimate_bound")
    return Reference(values=values, improvement=improvement,
                     ultimate_bound=None if bound is None else float(bound),
                     weights_from=entry.get("weights_from"), source=data.get("source", ""),
                     settings={k: float(v) for k, v in data.get("settings", {}).items()})


#: No paper numbers (the default of the functions that take a reference).
NO_REFERENCE = Reference()


def study_reference(study: Study, text: str | None = None) -> Reference:
    """The paper's numbers a study's report may quote: those of the entry it declares
    (``study.roles.reference``), :data:`NO_REFERENCE` for a study that declares none."""
    if study.roles.reference is None:
        return NO_REFERENCE
    return load_reference(study.roles.reference, text)
