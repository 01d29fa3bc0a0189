"""The page people read (issue 27): each report's ``index.html`` parsed with ``html.parser``.

A fresh page of each report kind (a study on one plant, over several plant draws, a sweep
with the ablation's steps) must open with at most five lines of verdict (claims of its
``claims.json``, chosen by :func:`~resnet_mc.pipeline.report.claims.verdict.verdict`) and its
main table; show each section title, table and sentence once; fold its method notes; hold
the sorting script, and every table whole without it (every row of its Markdown in the
HTML); resolve every link and image relative to the page; and write a cell whose
architecture diverged in every run as ``diverged (t ≈ 0.379 s)``. The pages made from the
committed reports' Markdown are held to the same, less what only a re-made report can have
(the verdict and the short cells). :func:`page_problems` is shown to find each fault planted.
"""

from __future__ import annotations

import json
import re
from collections import Counter
from dataclasses import dataclass, field
from html.parser import HTMLParser
from pathlib import Path

import pytest

from resnet_mc.pipeline.report.claims.verdict import VERDICT_LINES
from resnet_mc.pipeline.report.page.html import report_page

from .test_html import md_tables

ROOT = Path(__file__).resolve().parents[3]
COMMITTED = sorted(p.parent for p in (ROOT / "results").glob("*/report/index.md"))
#: The one form of a cell whose architecture diverged in every run.
DIVERGED_CELL = re.compile(r"diverged \(t ≈ [0-9.]+(e[-+]?[0-9]+)? s\)")


@dataclass
class Parsed:
    """What a page holds, in order: headings (level, text), tables (rows of cell texts),
    paragraphs and list items, links, images, ids, the script, the fold count."""

    headings: list[tuple[int, str]] = field(default_factory=list)
    tables: list[list[list[str]]] = field(default_factory=list)
    texts: list[str] = field(default_factory=list)
    links: list[str] = field(default_factory=list)
    images: list[str] = field(default_factory=list)
    ids: list[str] = field(default_factory=list)
    script: str = ""
    details: int = 0
    # (heading index, what came after it): "list" items of the verdict, "table"
    blocks: list[tuple[int, str, str]] = field(default_factory=list)


class _Parser(HTMLParser):
    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.out = Parsed()
        self._text: list[str] | None = None
        self._cell: list[str] | None = None
        self._tag = ""
        self._in_nav = False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if "id" in a:
            self.out.ids.append(a["id"])
        if tag == "nav":
            self._in_nav = True
        elif tag == "a" and "href" in a:
            self.out.links.append(a["href"])
        elif tag == "img":
            self.out.images.append(a.get("src", ""))
        elif tag == "details":
            self.out.details += 1
        elif tag == "table":
            self.out.tables.append([])
            self.out.blocks.append((len(self.out.headings), "table", ""))
        elif tag == "tr":
            self.out.tables[-1].append([])
        elif tag in ("td", "th"):
            self._cell = []
        elif tag in ("p", "li", "script") or re.fullmatch(r"h[1-6]", tag):
            self._text, self._tag = [], tag

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)
        elif self._text is not None:
            self._text.append(data)

    def handle_endtag(self, tag):
        if tag == "nav":
            self._in_nav = False
        elif tag in ("td", "th") and self._cell is not None:
            self.out.tables[-1][-1].append("".join(self._cell).strip())
            self._cell = None
        elif tag == self._tag and self._text is not None:
            text = "".join(self._text).strip()
            if tag == "script":
                self.out.script = text
            elif tag.startswith("h"):
                self.out.headings.append((int(tag[1]), text))
            elif not self._in_nav:
                self.out.texts.append(text)
                self.out.blocks.append((len(self.out.headings), tag, text))
            self._text = None


def parse(html: str) -> Parsed:
    parser = _Parser()
    parser.feed(html)
    parser.close()
    return parser.out


def _markdown_tables(folder: Path) -> list[list[list[str]]]:
    """Every table of index.md and of each document beside it, once."""
    found: list[list[list[str]]] = []
    for path in [folder / "index.md", *sorted(folder.glob("*.md"))]:
        for table in md_tables(path.read_text(encoding="utf-8")):
            if table not in found:  # the same table twice in a document: shown once
                found.append(table)
    return found


def _plain(cell: str) -> str:
    """A Markdown cell's text as the page shows it (code, bold and links unwrapped)."""
    cell = re.sub(r"\[([^\]]+)\]\([^)]+\)", r"\1", cell)
    return re.sub(r"`([^`]*)`|\*\*([^*]*)\*\*", lambda m: m.group(1) or m.group(2) or "", cell)


def page_problems(folder: Path, html: str, *, made_now: bool = True) -> list[str]:
    """What is wrong with the page ``html`` of the report in ``folder`` (empty: nothing).
    ``made_now``: the report was made by this code (its verdict and short cells too)."""
    page = parse(html)
    problems = []
    for (level, text), n in Counter(page.headings).items():
        if n > 1:
            problems.append(f"heading {text!r} (h{level}) {n} times")
    for text, n in Counter(t for t in page.texts if t).items():
        if n > 1:
            problems.append(f"{text[:60]!r} {n} times")
    for i in {i for i in page.ids if page.ids.count(i) > 1}:
        problems.append(f"id {i} twice")
    for href in page.links:
        if href.startswith("#"):
            if href[1:] not in page.ids:
                problems.append(f"link {href}: no such section")
        elif not re.match(r"^[a-z]+:", href) and not (folder / href.split("#")[0]).is_file():
            problems.append(f"link {href}: no such file beside the page")
    for src in page.images:
        if not src.startswith("data:image/png;base64,") and not (folder / src).is_file():
            problems.append(f"image {src[:40]}: not embedded, no such file")
    if "sortable" not in page.script or "filter" not in page.script:
        problems.append("no sorting script")
    if "<script src" in html or re.search(r"""(src|href)=["']https?://""", html):
        problems.append("the page reaches out to the network")
    expected = [[[_plain(c) for c in row] for row in t] for t in _markdown_tables(folder)]
    for table in page.tables:
        if table not in expected:
            problems.append(f"table {table[0]} is not whole (or not a table of the report)")
    for table, n in Counter(map(str, page.tables)).items():
        if n > 1:
            problems.append(f"table {table[:80]} {n} times")
    if not made_now:
        return problems
    if page.details < 1:
        problems.append("no method note folded in <details>")
    cells = [c for t in page.tables for row in t[1:] for c in row]
    for cell in cells:
        if cell.startswith("diverged (") and not DIVERGED_CELL.fullmatch(cell) \
                or "diverged in all" in cell or "median time of divergence" in cell:
            problems.append(f"a diverged cell in the long form: {cell!r}")
    h2 = [(i, text) for i, (level, text) in enumerate(page.headings) if level == 2]
    if not h2 or h2[0][1] != "Verdict":
        problems.append("the page does not open with its verdict")
        return problems
    at = h2[0][0] + 1  # heading index: blocks after the verdict's heading
    verdict = [text for i, kind, text in page.blocks if i == at and kind == "li"]
    claims = {r["text"] for r in json.loads((folder / "claims.json").read_text("utf-8"))}
    if not 0 < len(verdict) <= VERDICT_LINES or not set(verdict) <= claims:
        problems.append(f"verdict of {len(verdict)} lines, not all claims: {verdict}")
    if not any(kind == "table" for i, kind, _ in page.blocks if i == at + 1):
        problems.append("the verdict is not followed by the study's main table")
    return problems


def _fresh(request, name: str) -> Path:
    study, results, _ = request.getfixturevalue(name)
    return results / study.stem / "report"


@pytest.mark.parametrize("name", ["plants", "smoke", "ablation"])
def test_a_fresh_page_reads_as_the_issue_says(request, name):
    folder = _fresh(request, name)
    html = (folder / "index.html").read_text(encoding="utf-8")
    assert page_problems(folder, html) == []
    page = parse(html)
    if name == "plants":  # the fully-connected net diverged in every run on two plants
        assert any(DIVERGED_CELL.fullmatch(c) for t in page.tables for r in t for c in r)
    # every row of every table is in the HTML: the page reads whole with scripts off
    rows = sum(len(t) for t in page.tables)
    plain = [[[_plain(c) for c in row] for row in t] for t in _markdown_tables(folder)]
    assert rows == sum(len(t) for t in plain if t in page.tables)
    runs = [h for h in page.links if h.startswith("runs/")]
    assert all((folder / h).is_file() for h in runs)


@pytest.mark.parametrize("folder", COMMITTED, ids=lambda p: p.parent.name)
def test_the_page_of_each_committed_report(folder):
    # the committed Markdown and figures, made into a page by this code
    assert page_problems(folder, report_page(folder), made_now=False) == []


def test_the_checker_finds_each_fault(plants):
    study, results, _ = plants
    folder = results / study.stem / "report"
    html = (folder / "index.html").read_text(encoding="utf-8")
    table = html[html.index('<div class="table">'):html.index("</table></div>") + 14]
    long_cell = next(c for t in parse(html).tables for r in t for c in r
                     if DIVERGED_CELL.fullmatch(c))
    faults = {
        "table": html.replace(table, table + "\n" + table, 1),
        "script": re.sub(r"<script>.*?</script>", "", html, flags=re.S),
        "cell": html.replace(long_cell, "diverged in all 4 runs (median time of divergence "
                             "0.2 s)", 1),
        "link": html.replace('href="#checks"', 'href="#nowhere"', 1),
        "sentence": html.replace("</main>", "<p>" + next(t for t in parse(html).texts
                                                          if len(t) > 20) + "</p></main>"),
        "verdict": html.replace('id="verdict"', 'id="other"', 1).replace(">Verdict<", ">V<"),
        "notes": html.replace("<details>", "<div>").replace("</details>", "</div>"),
    }
    for fault, broken in faults.items():
        assert page_problems(folder, broken) != [], fault
