"""The committed reports stand on their own: whatever a committed ``index.md`` links is in git.

A report folder holds more than is committed (the PDFs, ``index.html``; the runs beside it
stay out of git), so a link that works where ``mc report`` ran can be broken on a fresh
clone or on the repository's web page. Every relative link and image of every committed
``results/*/report/index.md``, and of the Markdown documents it links, must name a file
that ``git ls-files`` lists, and every committed PNG is at most :data:`MAX_PNG` bytes.
Reports are re-made by hand, so the same is checked on reports made here and now (the
report tests' Table I report over three plant draws and their sweep with the ablation's
steps): committed under the project's ``.gitignore`` in a scratch repository, each reads
whole, as the committed ones must once they are re-made.
"""

from __future__ import annotations

import posixpath
import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]
#: The most bytes a committed figure may have.
MAX_PNG = 150 * 1024
_LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
_SCHEME = re.compile(r"^[a-zA-Z][a-zA-Z0-9+.-]*:")


def _git(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=120)


def _tracked(repo: Path = ROOT) -> set[str]:
    done = _git("ls-files", "-z", cwd=repo)
    if done.returncode != 0:
        pytest.skip(f"not a git checkout: {done.stderr.strip()}")
    return set(filter(None, done.stdout.split("\0")))


def links(markdown: str) -> list[str]:
    """The relative targets of the links and images of ``markdown``, outside code blocks
    (no URL with a scheme, no anchor on the same page; a target's own anchor dropped)."""
    found, fenced = [], False
    for line in markdown.splitlines():
        if line.startswith("```"):
            fenced = not fenced
            continue
        if fenced:
            continue
        for target in _LINK.findall(re.sub(r"`[^`]*`", "", line)):
            target = target.split("#", 1)[0]
            if target and not _SCHEME.match(target):
                found.append(target)
    return found


def linked_files(index: str, read) -> dict[str, list[str]]:
    """Each Markdown document reached from ``index`` (a repository path) through its links,
    with the repository paths its links name; ``read(path)`` gives a document's text or
    None where there is no such file."""
    seen: dict[str, list[str]] = {}
    todo = [index]
    while todo:
        doc = todo.pop()
        if doc in seen:
            continue
        text = read(doc)
        seen[doc] = [] if text is None else [
            posixpath.normpath(posixpath.join(posixpath.dirname(doc), t)) for t in links(text)]
        todo += [t for t in seen[doc] if t.endswith(".md")]
    return seen


def _broken(repo: Path, tracked: set[str], index: str) -> list[str]:
    def read(path: str) -> str | None:
        file = repo / path
        return file.read_text(encoding="utf-8") if path in tracked and file.is_file() else None

    return sorted({f"{doc} links {target}"
            for doc, targets in linked_files(index, read).items()
            for target in targets if target not in tracked})


def test_links_are_read_as_a_reader_follows_them():
    text = ("# R\n\n- [Table I](table1.md) ([CSV](table1.csv)), [web](https://x.org/a.md)\n"
            "![fig](fig1.png)\n[here](#checks) `[no](code.md)` [sub](../other/report/x.md#a)\n"
            "```toml\n[a](inside.md)\n```\n")
    assert links(text) == ["table1.md", "table1.csv", "fig1.png", "../other/report/x.md"]
    docs = {"r/index.md": "[t](t.md) ![f](f.png)", "r/t.md": "[back](index.md) [c](t.csv)"}
    assert linked_files("r/index.md", docs.get) == {
        "r/index.md": ["r/t.md", "r/f.png"], "r/t.md": ["r/index.md", "r/t.csv"]}


COMMITTED = sorted(p for p in _tracked()
                   if re.fullmatch(r"results/[^/]+/report/index\.md", p)) if (
    ROOT / ".git").exists() else []


@pytest.mark.parametrize("index", COMMITTED)
def test_every_link_of_a_committed_report_is_committed(index):
    broken = _broken(ROOT, _tracked(), index)
    assert not broken, (f"{len(broken)} links of {index} name files not in git (re-make the "
                        "report and commit its folder, or stop linking them): "
                        + "; ".join(broken[:8]))


def test_every_committed_figure_is_small():
    pngs = sorted(p for p in _tracked() if re.fullmatch(r"results/[^/]+/report/[^/]+\.png", p))
    for path in pngs:
        data = (ROOT / path).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n", path
        assert len(data) <= MAX_PNG, f"{path}: {len(data):,} bytes, more than {MAX_PNG:,}"


def test_a_dense_figure_is_saved_small(tmp_path):
    """Four 4,000-point random walks on each of two panels, as a long run's error plot is
    drawn (matplotlib's own PNG of it: about 300 KB): saved at most MAX_PNG, the house
    size, its colours a palette, the same bytes when saved again."""
    import matplotlib.pyplot as plt
    import numpy as np
    from PIL import Image

    from resnet_mc.pipeline.report import figure_files, figures

    rng = np.random.default_rng(0)
    fig, axes = figures.new_figure(2, 1, sharex=True)
    t = np.linspace(0.0, 10.0, figures.MAX_POINTS)
    with plt.rc_context(figures.RC):
        for ax in axes[:, 0]:
            for k, kind in enumerate(("resnet", "fully-connected", "shallow", "none")):
                style = figures.style_for(kind)
                ax.plot(t, (1 + k) * np.abs(np.cumsum(rng.normal(0.0, 1.0, len(t)))),
                        color=style.color, linestyle=style.linestyle, label=kind)
        axes[0, 0].legend()
    png, pdf, svg = figure_files.save(fig, tmp_path, "dense")
    assert png.stat().st_size <= MAX_PNG, f"{png.stat().st_size:,} bytes"
    with Image.open(png) as image:
        assert image.mode == "P" and image.size == figures.pixel_size()
        assert image.info.get("Software") == "resnet-mc"
    assert pdf.read_bytes()[:5] == b"%PDF-" and svg.stat().st_size <= figure_files.SVG_LIMIT
    again, _, _ = figure_files.save(fig, tmp_path / "again", "dense")
    assert again.read_bytes() == png.read_bytes()  # no date, no random palette


# --- reports made here ------------------------------------------------------------------

@pytest.fixture(scope="module", params=["plants", "ablation"], ids=["table1", "sweep"])
def fresh(request, plants, ablation, tmp_path_factory) -> tuple[Path, str]:
    """A report made in this session (the ``plants`` or ``ablation`` fixture), its study's
    results folder laid out in a scratch git repository under the project's ``.gitignore``
    and added whole: (the repository, the study's name). The traces other tests wrote
    beside it are left out: a fresh ``mc run`` and ``mc report`` write none."""
    study, results, _ = {"plants": plants, "ablation": ablation}[request.param]
    name = study.stem
    repo = tmp_path_factory.mktemp(name) / "repo"
    shutil.copytree(results / name, repo / "results" / name,
                    ignore=shutil.ignore_patterns("traces"))
    shutil.copy(ROOT / ".gitignore", repo / ".gitignore")
    assert _git("init", "-q", cwd=repo).returncode == 0
    done = _git("add", "-A", cwd=repo)
    assert done.returncode == 0, done.stderr
    return repo, name


def test_a_fresh_report_links_only_what_would_be_committed(fresh):
    repo, name = fresh
    tracked = _tracked(repo)
    report = f"results/{name}/report"
    index = f"{report}/index.md"
    assert index in tracked
    docs = linked_files(index, lambda p: (repo / p).read_text(encoding="utf-8")
                        if (repo / p).is_file() else None)
    targets = sorted({t for ts in docs.values() for t in ts})
    assert any(t.endswith(".png") for t in targets)
    if name == "plants":
        assert f"{report}/table1.tex" in targets
    missing = [t for t in targets if not (repo / t).is_file()]
    assert not missing, f"links to files the report did not write: {missing}"
    # git check-ignore answers 1 where no rule ignores a path
    ignored = _git("check-ignore", "--verbose", *targets, cwd=repo)
    assert ignored.returncode == 1, f"ignored by .gitignore, yet linked:\n{ignored.stdout}"
    assert not _broken(repo, tracked, index)
    written = {p.relative_to(repo).as_posix() for p in (repo / report).iterdir()}
    # what stays out: the PDFs and index.html (linked from no committed page), the runs
    assert {t for t in written if t.endswith((".pdf", ".html"))}.isdisjoint(tracked)
    assert any(t.endswith(".pdf") for t in written)
    assert not any(t.startswith(f"results/{name}/runs/") for t in tracked)
    for path in sorted(t for t in tracked if t.endswith(".png")):
        size = (repo / path).stat().st_size
        assert size <= MAX_PNG, f"{path}: {size:,} bytes, more than {MAX_PNG:,}"
