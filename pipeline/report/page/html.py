"""``index.html``: a report's one static, self-contained page, beside ``index.md``.

:func:`report_page` turns ``index.md`` into HTML (:mod:`~.markdown`) and appends every
Markdown document it links (``table1.md``, ``summary.md``, ``robustness.md``,
``sensitivity.md``, ``decomposition.md``) as a section of the page, its links pointing
there. Each table, sentence and note is on the page once: a block an earlier part of the
page shows is left out of a later one, and a document with nothing left is not appended (its
links point to where its content stands). Every PNG is embedded as a ``data:`` URI; the style
sheet and the small script that sorts and filters the tables (:mod:`~.script`) are inline,
so the page reads the same copied alone, offline, with no server; with scripts off every
table reads in full. A table of contents beside the text (above it on a narrow screen) links
the sections and says whether the re-simulation checks passed; a check that failed is marked
on its line. A cell that names a run with a page of its own links to it (:mod:`~.run_links`).
The CSV and LaTeX links point at the files beside the page.

:func:`markdown_page` / :func:`write_markdown_page` make such a page from any Markdown (e.g.
``mc compare``'s); :func:`report_page` / :func:`write_page` are a report's.
"""

from __future__ import annotations

import base64
import re
from collections.abc import Sequence
from html import escape
from pathlib import Path

from resnet_mc.pipeline.report.checks import Check
from resnet_mc.pipeline.report.outcome import Report
from resnet_mc.pipeline.report.page.markdown import CellLink, Heading, markdown_html
from resnet_mc.pipeline.report.page.run_links import run_cell_links
from resnet_mc.pipeline.report.page.script import SCRIPT, STYLE

#: The footer of a report's page.
REPORT_FOOTER = ("Tables and figures are in this page; the CSV and LaTeX files it links are "
                 "beside it in the report folder, with each figure as a PDF too, and index.md "
                 "holds the same report as Markdown.")

_MISMATCH_ITEM = re.compile(r"<li>(?=[^\n]*<strong>MISMATCH</strong>)")


def write_page(report: Report) -> Path:
    """Write ``index.html`` of ``report`` (its ``index.md`` and the tables it links must be
    written) into its folder; return its path."""
    path = report.html
    path.write_text(report_page(report.folder, report.checks), encoding="utf-8")
    return path


def report_page(folder: Path, checks: Sequence[Check] = ()) -> str:
    """The page of the report in ``folder`` (its ``index.md``, the ``.md`` documents that
    links and its PNG figures), with ``checks`` summed up beside the text."""
    return markdown_page((folder / "index.md").read_text(encoding="utf-8"), folder,
                         checks=checks, cell_link=run_cell_links(folder),
                         footer=REPORT_FOOTER)


def write_markdown_page(path: Path, markdown: str, *, folder: Path | None = None,
                        checks: Sequence[Check] = (), title: str | None = None,
                        footer: str = "") -> Path:
    """Write :func:`markdown_page` of ``markdown`` to ``path`` (its images and documents read
    from ``folder``, default ``path``'s folder); return ``path``."""
    page = markdown_page(markdown, path.parent if folder is None else folder, checks=checks,
                         title=title, footer=footer)
    path.write_text(page, encoding="utf-8")
    return path


def markdown_page(markdown: str, folder: Path, *, checks: Sequence[Check] = (),
                  title: str | None = None, footer: str = "",
                  cell_link: CellLink | None = None) -> str:
    """One self-contained HTML page of ``markdown`` (the reports' subset, :mod:`~.markdown`).

    Parameters
    ----------
    markdown : str
        The page's text; its ``# `` heading is the page's title unless ``title`` is given.
    folder : Path
        Where its relative images and links are: a PNG is embedded, a ``.md`` document
        beside it (no ``/`` in the link) is appended as a section of the page (each block
        once: what the page already shows is left out), any other link is kept as written.
    checks : sequence of Check
        Summed up at the top of the contents (whether they reproduce the stored runs).
    footer : str
        A line at the end of the page (none if empty).
    cell_link : callable, optional
        ``(header, row) -> href or None``: table cells that link somewhere (a run's page).
    """
    linked: list[str] = []

    def image(src: str) -> str:
        path = folder / src
        if src.endswith(".png") and path.is_file():
            return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode()
        return src

    def link(href: str) -> str:
        # A document beside the page is shown on it; its file name is its section's id
        # (no heading's id holds a dot).
        if href.endswith(".md") and "/" not in href and (folder / href).is_file():
            if href not in linked:
                linked.append(href)
            return f"#{href}"
        return href

    ids: set[str] = set()
    seen: dict[str, str] = {}
    index = markdown_html(markdown, image=image, link=link, ids=ids, seen=seen,
                          cell_link=cell_link)
    body = [index.html]
    documents: list[tuple[str, str]] = []  # (name, its title) of those appended
    moved: dict[str, str] = {}  # a document with nothing new: where its content is
    for name in linked:  # grows while the documents are converted, if one links another
        doc = markdown_html((folder / name).read_text(encoding="utf-8"), shift=1,
                            image=image, link=link, ids=ids, seen=seen, cell_link=cell_link)
        if not doc.shown:
            moved[name] = doc.seen_at or ""
            continue
        heading = next((h.text for h in doc.headings), name)
        documents.append((name, heading))
        body.append(f'<section class="document" id="{escape(name)}">\n<p class="source">From '
                    f'<a href="{escape(name)}">{escape(name)}</a></p>\n{doc.html}</section>')
    html = _MISMATCH_ITEM.sub('<li class="mismatch">', "\n".join(body))
    for name, anchor in moved.items():
        html = html.replace(f'href="#{escape(name)}"', f'href="#{escape(anchor)}"')
    title = title or next((h.text for h in index.headings if h.level == 1), folder.name)
    return "\n".join([
        "<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{escape(title)}</title>", f"<style>\n{STYLE}</style>", "</head>", "<body>",
        '<div class="layout">', _contents(index.headings, documents, checks), "<main>", html,
        *([f"<footer>{escape(footer)}</footer>"] if footer else []), "</main>", "</div>",
        f"<script>\n{SCRIPT}</script>", "</body>", "</html>", ""])


def _contents(headings: Sequence[Heading], documents: Sequence[tuple[str, str]],
              checks: Sequence[Check]) -> str:
    """The table of contents: whether the checks passed, a link to each section of the
    page's own text and to each document shown below it."""
    parts = []
    if checks:
        failed = sum(not c.passed for c in checks)
        target = next((h.id for h in headings if h.text == "Checks"), "")
        text = (f"{failed} of {len(checks)} checks MISMATCH" if failed
                else f"all {len(checks)} checks reproduce the stored runs")
        parts.append(f'<a class="badge {"failed" if failed else "passed"}" '
                     f'href="#{escape(target)}">{escape(text)}</a>')
    items = [f'<li><a href="#{escape(h.id)}">{escape(h.text)}</a></li>'
             for h in headings if h.level == 2]
    items += [f'<li class="document"><a href="#{escape(name)}">{escape(text)}</a></li>'
              for name, text in documents]
    return ('<nav class="toc" aria-label="contents">\n' + "\n".join(parts)
            + "\n<ol>\n" + "\n".join(items) + "\n</ol>\n</nav>")
