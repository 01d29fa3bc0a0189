"""Another study's best ResNet initial weights re-run under this study's settings (figure 4:
the paper re-runs its Table I study's best weights under e-modification).

:func:`companion_study` finds the other study (a study file, or a study stored under the
results root); :func:`rerun_best_weights` re-runs its best ResNet run's initial weights here
and makes the Table I row of that run (:class:`Rerun`).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, replace
from pathlib import Path

import pandas as pd

from resnet_mc.kernels import Trace
from resnet_mc.pipeline import storage, trace
from resnet_mc.pipeline.report.checks import Check
from resnet_mc.pipeline.report.metrics import TABLE_METRICS
from resnet_mc.pipeline.report.outcome import Report, ReportError
from resnet_mc.pipeline.report.reference import Reference
from resnet_mc.pipeline.report.selection import (
    BestRun,
    labels,
    plant_keys,
    read_frame,
    resnet_of,
    table1,
)
from resnet_mc.pipeline.storage import ResultsDir
from resnet_mc.pipeline.study import Study, StudyError, load_study, parse_study


@dataclass(frozen=True)
class Rerun:
    """Another study's best ResNet initial weights re-run under this study's settings: the
    Table I row of the run, its trace, the other study's name and the seed of the weights."""

    row: BestRun
    trace: Trace
    study: str
    seed: int


def companion_study(name_or_file: str, results_root: Path) -> tuple[Study, ResultsDir]:
    """Another study: a study file, or the name of a study stored under ``results_root``.

    Raises
    ------
    ReportError
        Neither a readable study file nor a stored study of that name.
    """
    path = Path(name_or_file)
    if path.suffix == ".toml" or path.is_file():
        try:
            other = load_study(path)
        except StudyError as exc:
            raise ReportError(str(exc)) from None
        return other, ResultsDir.of(results_root, other.name)
    folder = ResultsDir.of(results_root, name_or_file)
    manifest = storage.read_manifest(folder)
    if manifest is None:
        raise ReportError(f"no study {name_or_file!r} is stored under {results_root} "
                          f"(no {folder.manifest}); run it first, e.g. mc run "
                          f"studies/{name_or_file}.toml")
    source = manifest.get("source", "")
    try:
        other = parse_study(tomllib.loads(manifest["toml"]), file=str(folder.manifest),
                            text=manifest["toml"], base=Path(source).parent)
    except (StudyError, KeyError, tomllib.TOMLDecodeError) as exc:
        raise ReportError(f"cannot read the study stored in {folder.manifest}: {exc}") from None
    return other, folder


def rerun_best_weights(study: Study, results_root: Path, frame: pd.DataFrame,
                       rows: list[BestRun], reference: Reference, explicit: str | None,
                       report: Report) -> Rerun | None:
    """Another study's best ResNet initial weights re-run under this study's settings.

    The other study is ``explicit`` (``--weights-from``) or the reference's ``weights_from``.
    A check joins ``report.checks`` where this study stored the same run. Returns None (with
    a note in ``report.notes``) when it does not apply.

    Raises
    ------
    ReportError
        An explicit study that is not stored or does not fit.
    """
    name = explicit or reference.weights_from
    arch = resnet_of(study)
    if name is None or arch is None:
        return None
    try:
        other, other_results = companion_study(name, results_root)
    except ReportError as exc:
        if explicit:
            raise
        report.notes.append(f"Figure 4 lacks the re-run of {name}'s best ResNet weights: {exc}")
        return None
    other_arch = next((a for a in other.architectures if a.name == arch.name),
                      resnet_of(other))
    problem = None
    if other_arch is None:
        problem = f"{other.name} has no ResNet"
    elif (other.plant.n, other_arch.layout_args()) != (study.plant.n, arch.layout_args()):
        problem = (f"{other.name}'s {other_arch.name} is not the same network as "
                   f"{study.name}'s {arch.name}")
    other_frame = None
    if problem is None:
        try:
            other_frame = read_frame(other_results)
        except storage.StorageError as exc:  # a damaged folder of the other study
            problem = str(exc).rstrip(".")
    if problem is None and other_frame is not None:
        other_rows = table1(other, other_frame)
        candidates = [r for r in other_rows if r.architecture == other_arch.name
                      and r.seed is not None]
        if not candidates:
            problem = f"{other.name} has no finished {other_arch.name} run stored"
    if problem is not None:
        if explicit:
            raise ReportError(f"--weights-from {name}: {problem}")
        report.notes.append(f"Figure 4 lacks the re-run of {name}'s best ResNet weights: "
                            f"{problem}.")
        return None
    source = candidates[0]  # the other study's first plant
    plant = study.plant.plant_seeds()[0]
    if source.plant_seed != plant:
        report.notes.append(f"{other.name}'s best {other_arch.name} run is on plant seed "
                            f"{source.plant_seed}; its initial weights are re-run on "
                            f"{study.name}'s plant ({plant}).")
    seed, weight_init = source.seed, other.monte_carlo.weight_init
    tr = trace.resimulate(study, arch.name, seed, plant, weight_init=weight_init)
    m = {k: float(v[0]) for k, v in tr.metrics._asdict().items()}
    selection = f"{other.name}'s best initial weights"
    labels_ = labels(study)
    row = BestRun(arch.name, labels_[arch.name], arch.kind, plant, runs=1,
                  diverged=int(m["diverged"]), selection=selection, source="re-simulated",
                  paper=dict(reference.values.get(arch.name, {})))
    stored = frame[(frame["architecture"] == arch.name) & (frame["seed"] == seed)
                   & (plant_keys(frame) == (-1 if plant is None else plant))]
    same_weights = weight_init == study.monte_carlo.weight_init
    if len(stored) and same_weights:
        hit = stored.iloc[0]
        report.checks.append(Check(f"{arch.name}, seed {seed} ({selection})",
                                   float(hit["cost"]), m["cost"]))
        metrics = {k: float(hit[k]) for k in TABLE_METRICS}
        row = replace(row, source="stored", diverged=int(hit["status"] != "ok"))
    else:
        metrics = {k: m[k] for k in TABLE_METRICS}
    if row.diverged:
        row = replace(row, t_diverged_median=m["t_end"])
    else:
        row = replace(row, seed=seed, **metrics)
    return Rerun(row, tr, other.name, seed)
