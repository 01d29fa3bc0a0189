"""``index.html``: a report's one static, self-contained page, beside ``index.md``.

:func:`report_page` turns ``index.md`` into HTML (:mod:`~.md_html`) and appends every
Markdown document it links (``table1.md``, ``summary.md``, ``robustness.md``,
``sensitivity.md``) as a section of the page, its links pointing there; every PNG is
embedded as a ``data:`` URI, so the page reads the same copied alone, offline, with no
server and no JavaScript. A bar on top links the sections and says whether the re-simulation
checks passed; a check that failed is marked on its line. The CSV and LaTeX links point at
the files beside the page (each figure's PDF is beside it too, linked from neither page).
"""

from __future__ import annotations

import base64
import re
from collections.abc import Sequence
from html import escape
from pathlib import Path

from resnet_mc.pipeline.report.checks import Check
from resnet_mc.pipeline.report.outcome import Report
from resnet_mc.pipeline.report.page.markdown import Heading, markdown_html

_CSS = """\
body { font: 15px/1.5 system-ui, -apple-system, "Segoe UI", sans-serif; color: #1f2328;
       margin: 0; background: #fff; }
header { background: #f6f8fa; border-bottom: 1px solid #d0d7de; padding: .5em 1.5em; }
header a { margin-right: 1em; white-space: nowrap; }
header .documents { color: #59636e; margin-right: .5em; }
main { max-width: 1200px; margin: 0 auto; padding: 0 1.5em 2em; }
h1 { border-bottom: 1px solid #d0d7de; padding-bottom: .2em; }
h2 { border-bottom: 1px solid #eaeef2; padding-bottom: .15em; margin-top: 1.8em; }
a { color: #0969da; }
code, pre { font: 13px/1.4 ui-monospace, "SFMono-Regular", Menlo, Consolas, monospace; }
code { background: #eff1f3; padding: .1em .3em; border-radius: 4px; }
pre { background: #f6f8fa; padding: .8em 1em; overflow-x: auto; border-radius: 6px; }
pre code { background: none; padding: 0; }
div.table { overflow-x: auto; margin: 1em 0; }
table { border-collapse: collapse; font-variant-numeric: tabular-nums; }
th, td { border: 1px solid #d0d7de; padding: .25em .6em; }
th { background: #f6f8fa; }
tbody tr:nth-child(even) { background: #f9fafb; }
.right { text-align: right; }
.center { text-align: center; }
img { width: 900px; max-width: 100%; height: auto; border: 1px solid #eaeef2; }
section.document { border-top: 3px double #d0d7de; margin-top: 3em; }
p.source { color: #59636e; font-size: 90%; }
.badge { padding: .1em .6em; border-radius: 1em; font-weight: 600; margin-right: 1em; }
.badge.passed { background: #dafbe1; color: #1a7f37; }
.badge.failed { background: #ffebe9; color: #cf222e; }
li.mismatch { background: #ffebe9; color: #cf222e; }
footer { color: #59636e; font-size: 90%; margin-top: 3em; }
"""

_MISMATCH_ITEM = re.compile(r"<li>(?=[^\n]*<strong>MISMATCH</strong>)")


def write_page(report: Report) -> Path:
    """Write ``index.html`` of ``report`` (its ``index.md`` and the tables it links must be
    written) into its folder; return its path."""
    path = report.html
    path.write_text(report_page(report.folder, report.checks), encoding="utf-8")
    return path


def report_page(folder: Path, checks: Sequence[Check] = ()) -> str:
    """The page of the report in ``folder`` (its ``index.md``, the ``.md`` documents that
    links and its PNG figures), with ``checks`` summed up in the bar on top."""
    linked: list[str] = []

    def image(src: str) -> str:
        path = folder / src
        if src.endswith(".png") and path.is_file():
            return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode()
        return src

    def link(href: str) -> str:
        # A document beside index.md is shown on the page; its file name is its section's id
        # (no heading's id holds a dot).
        if href.endswith(".md") and "/" not in href and (folder / href).is_file():
            if href not in linked:
                linked.append(href)
            return f"#{href}"
        return href

    ids: set[str] = set()
    index = markdown_html((folder / "index.md").read_text(encoding="utf-8"), image=image,
                          link=link, ids=ids)
    body = [index.html]
    for name in linked:  # grows while the documents are converted, if one links another
        doc = markdown_html((folder / name).read_text(encoding="utf-8"), shift=1,
                            image=image, link=link, ids=ids)
        body.append(f'<section class="document" id="{escape(name)}">\n<p class="source">From '
                    f'<a href="{escape(name)}">{escape(name)}</a></p>\n{doc.html}</section>')
    html = _MISMATCH_ITEM.sub('<li class="mismatch">', "\n".join(body))
    title = next((h.text for h in index.headings if h.level == 1), folder.name)
    return "\n".join([
        "<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{escape(title)}</title>", f"<style>\n{_CSS}</style>", "</head>", "<body>",
        _bar(index.headings, linked, checks), "<main>", html,
        "<footer>Tables and figures are in this page; the CSV and LaTeX files it links are "
        "beside it in the report folder, with each figure as a PDF too, and index.md holds "
        "the same report as Markdown.</footer>", "</main>", "</body>", "</html>", ""])


def _bar(headings: Sequence[Heading], documents: Sequence[str],
         checks: Sequence[Check]) -> str:
    """The bar on top: whether the checks passed, a link to each section of index.md and
    to each document shown below it."""
    parts = []
    if checks:
        failed = sum(not c.passed for c in checks)
        target = next((h.id for h in headings if h.text == "Checks"), "")
        text = (f"{failed} of {len(checks)} checks MISMATCH" if failed
                else f"all {len(checks)} checks reproduce the stored runs")
        parts.append(f'<a class="badge {"failed" if failed else "passed"}" '
                     f'href="#{escape(target)}">{escape(text)}</a>')
    parts += [f'<a href="#{escape(h.id)}">{escape(h.text)}</a>'
              for h in headings if h.level == 2]
    if documents:
        parts.append('<span class="documents">Tables in full:</span>')
        parts += [f'<a href="#{escape(name)}">{escape(name)}</a>' for name in documents]
    return "<header><nav>\n" + "\n".join(parts) + "\n</nav></header>"
