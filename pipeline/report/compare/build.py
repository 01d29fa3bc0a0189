"""``mc compare``'s entry point: :func:`build_comparison` checks two studies' stored runs,
sets the architectures they share side by side (:mod:`~.numbers`), says which settings
differ (:mod:`~.settings`) and writes the folder: ``index.md``, ``index.html``,
``comparison.csv``, ``settings.csv`` and ``claims.json``, whole (:mod:`~.swap`).

An architecture is shared where both study files name it and both have stored runs of it;
its settings (kind, layout, controller) may differ, and the settings table then shows how.
Its runs are compared per plant draw, on the plant seeds both studies have.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from resnet_mc.pipeline import storage
from resnet_mc.pipeline.report.claims import Claim, write_claims
from resnet_mc.pipeline.report.compare.claims import comparison_claims
from resnet_mc.pipeline.report.compare.markdown import (
    comparison_markdown,
    settings_table,
    side_by_side,
)
from resnet_mc.pipeline.report.compare.numbers import comparison_frame
from resnet_mc.pipeline.report.compare.settings import SettingDiff, settings_diff
from resnet_mc.pipeline.report.metrics import SUMMARY_METRICS
from resnet_mc.pipeline.report.page.cells import write_csv
from resnet_mc.pipeline.report.page.html import write_markdown_page
from resnet_mc.pipeline.report.selection import labels, plant_keys, read_frame
from resnet_mc.pipeline.report.swap import swapped_in
from resnet_mc.pipeline.storage import ResultsDir
from resnet_mc.pipeline.study import Study

#: The file that marks a folder as a comparison (``-o`` replaces only such a folder).
CSV = "comparison.csv"


class CompareError(ValueError):
    """A comparison that cannot be made as asked; ``str()`` is the user's message."""


@dataclass
class Comparison:
    """What :func:`build_comparison` wrote."""

    folder: Path
    frame: pd.DataFrame
    diff: list[SettingDiff]
    claims: list[Claim]
    not_compared: list[str] = field(default_factory=list)
    #: What the reader must know about the runs read (a study still being run).
    notes: list[str] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)

    @property
    def html(self) -> Path:
        return self.folder / "index.html"


def default_folder(results_root: Path, a: Study, b: Study) -> Path:
    """``<results>/compare/<A>-vs-<B>/``."""
    return results_root / "compare" / f"{a.name}-vs-{b.name}"


def _stored(study: Study, results_root: Path) -> pd.DataFrame:
    if study.grid_columns:
        raise CompareError(f"{study.path}: sweeps {', '.join(study.grid_columns)}; mc compare "
                           "takes studies without a [sweep] (compare one grid point's study)")
    results = ResultsDir.of(results_root, study.name)
    try:
        storage.check_study(results, study)
    except storage.StudyChanged as exc:
        raise CompareError(_one_line(str(exc))) from None
    frame = read_frame(results)
    if frame.empty:
        raise CompareError(f"{study.path}: no runs of {study.name} are stored in "
                           f"{results.runs}; run them first: mc run {study.path}")
    return frame


def _one_line(message: str) -> str:
    """A storage message of several lines (a head, indented changes, advice) as one."""
    lines = message.splitlines()
    changes = [line.strip() for line in lines[1:] if line.startswith(" ")]
    rest = [line.strip() for line in lines[1:] if line.strip() and not line.startswith(" ")]
    if not changes:
        return " ".join([lines[0], *rest])
    return " ".join([lines[0], "; ".join(changes) + ".", *rest])


def _check_output(folder: Path) -> None:
    """Refuse to replace anything but a missing or empty folder or an earlier comparison."""
    if folder.exists() and not folder.is_dir():
        raise CompareError(f"-o {folder}: is a file; expected a folder (made if missing)")
    if folder.is_dir() and any(folder.iterdir()) and not (folder / CSV).is_file():
        raise CompareError(f"-o {folder}: holds files but no {CSV}, so it is not a "
                           "comparison mc compare would replace; name a new or empty folder")


def build_comparison(a: Study, b: Study, results_root: Path,
                     folder: Path | None = None) -> Comparison:
    """Compare the stored runs of ``a`` and ``b`` (under ``results_root``) into ``folder``
    (default :func:`default_folder`), written whole.

    Raises
    ------
    CompareError
        The same study twice (one name: one results folder); a swept study; no runs stored,
        or runs of another version of a study; no architecture or no plant draw shared; an
        output folder that is a file or holds something else.
    """
    if a.name == b.name:
        raise CompareError(f"{a.path} and {b.path}: both are study {a.name!r}, so they name "
                           "the same stored runs; compare two studies of different names")
    folder = folder if folder is not None else default_folder(results_root, a, b)
    _check_output(folder)
    frames = (_stored(a, results_root), _stored(b, results_root))
    notes = [f"{s.name} is still running (mc run, {writer}); this comparison is of the "
             "batches finished so far" for s in (a, b)
             if (writer := storage.running_writer(ResultsDir.of(results_root, s.name)))]
    stored = [set(f["architecture"]) for f in frames]
    shared = [arch.name for arch in a.architectures
              if arch.name in {x.name for x in b.architectures}
              and all(arch.name in s for s in stored)]
    if not shared:
        raise CompareError(
            f"{a.path} and {b.path} share no architecture with stored runs (by name): "
            f"{a.name} has {', '.join(sorted(stored[0]))}; {b.name} has "
            f"{', '.join(sorted(stored[1]))}")
    plants = [set(plant_keys(f[f["architecture"].isin(shared)])) for f in frames]
    common = sorted(plants[0] & plants[1])
    if not common:
        def shown(keys: set[int]) -> str:
            return ", ".join("a plant from a file" if k < 0 else str(k) for k in sorted(keys))
        raise CompareError(f"{a.path} and {b.path} share no plant draw: {a.name} has plant "
                           f"seeds {shown(plants[0])}; {b.name} has {shown(plants[1])}")
    frame = comparison_frame(*frames, shared, common, SUMMARY_METRICS)
    diff = settings_diff(a.canonical(), b.canonical())
    names = (a.name, b.name)
    several = len(common) > 1 or len(plants[0] | plants[1]) > 1
    study_labels = (labels(a), labels(b))
    claims = comparison_claims(f"{a.name}-vs-{b.name}", names, frame, study_labels, several)
    not_compared = _not_compared(a, b, stored, shared, plants, common)
    with swapped_in(folder) as staging:
        files = [write_csv(frame, staging / CSV),
                 write_csv(pd.DataFrame([vars(d) for d in diff], columns=["key", "a", "b"]),
                           staging / "settings.csv"),
                 write_claims(claims, staging / "claims.json")]
        text = comparison_markdown(
            title=f"{a.name} vs {b.name}",
            studies=[{"name": s.name, "path": s.path, "hash": s.hash, "runs": len(f)}
                     for s, f in zip((a, b), frames, strict=True)],
            claims=claims, tables=side_by_side(frame, names, several),
            settings=settings_table(diff, names), not_compared=not_compared, notes=notes,
            files=[(CSV, "both tables at full precision, with every interval's "
                    "method, level and n (docs/compare.md)"),
                   ("settings.csv", "the settings that differ (key, A's value, B's, as JSON)"),
                   ("claims.json", "each sentence above as a record")],
            names=names)
        (staging / "index.md").write_text(text, encoding="utf-8")
        write_markdown_page(staging / "index.html", text, footer=(
            f"The tables are {CSV} at full precision, beside this page with settings.csv and "
            "claims.json; index.md holds the same page as Markdown."))
        files += [staging / "index.md", staging / "index.html"]
    return Comparison(folder, frame, diff, claims, not_compared, notes,
                      [folder / p.name for p in files])


def _not_compared(a: Study, b: Study, stored: list[set[str]], shared: list[str],
                  plants: list[set[int]], common: list[int]) -> list[str]:
    """What of either study is left out, and why, one line each."""
    lines = []
    names = [{x.name for x in s.architectures} for s in (a, b)]
    both = names[0] & names[1]
    for study, own in ((a, stored[0]), (b, stored[1])):
        alone = [x.name for x in study.architectures if x.name not in both]
        if alone:
            lines.append(f"Architectures of {study.name} only: {', '.join(alone)}.")
        unstored = [x.name for x in study.architectures if x.name in both and x.name not in own]
        if unstored:
            lines.append(f"Architectures of both with no runs of {study.name} stored: "
                         f"{', '.join(unstored)}.")
    for study, keys in ((a, plants[0]), (b, plants[1])):
        alone = sorted(keys - set(common))
        if alone:
            lines.append(f"Plant draws of {study.name} only: plant seeds "
                         f"{', '.join(map(str, alone))}.")
    return lines
