"""``mc compare A B``: the architectures two studies share, side by side, into a folder.

Builds the comparison from both studies' stored runs
(:func:`resnet_mc.pipeline.report.compare.build_comparison`), prints its sentences and the
page to open; a comparison that cannot be made is one line and exit 2, nothing written.
"""

from __future__ import annotations

from pathlib import Path

from resnet_mc.pipeline.commands.common import err, fail, load, results_folder, say
from resnet_mc.pipeline.report.compare import CompareError, build_comparison


def compare(study_a: Path, study_b: Path, *, output: Path | None, results: Path) -> None:
    """The body of ``mc compare``; the options are those of
    :func:`resnet_mc.pipeline.cli.compare`."""
    a, b = load(study_a), load(study_b)
    for study in (a, b):
        results_folder(results, study)
    try:
        with err.status("compare", spinner="dots"):
            made = build_comparison(a, b, results, output)
    except CompareError as exc:
        fail(str(exc))
    for note in made.notes:
        say(f"note: {note}", error=True)
    for claim in made.claims:
        say(f"- {claim.text}")
    if made.diff:
        say(f"settings that differ: {', '.join(d.key for d in made.diff)}")
    say(f"compare: {made.html} (index.md beside it; {len(made.files)} files in "
        f"{made.folder})")
