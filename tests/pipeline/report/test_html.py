"""``index.html`` and the report folder swapped in whole.

The Markdown subset is converted on hand-written text; each report kind's page (the smoke
study, several plants, e-mod with --weights-from, a sweep) is parsed with the stdlib's
``html.parser`` and held to its ``index.md`` and the documents it links: every table cell
(each table once), every figure (embedded, byte for byte), the checks. A report that fails
midway (a figure writer made to raise, in this process) must leave the previous report as it
was.
"""

from __future__ import annotations

import base64
import re
import shutil
from html.parser import HTMLParser
from pathlib import Path

import pytest

from resnet_mc.pipeline.report import figure_files
from resnet_mc.pipeline.report.checks import Check, check_lines
from resnet_mc.pipeline.report.page.html import report_page
from resnet_mc.pipeline.report.page.markdown import markdown_html
from resnet_mc.pipeline.report.swap import swapped_in

from .conftest import invoke


class Page(HTMLParser):
    """What a page holds: its tables (rows of cell texts), images, links, ids, list items."""

    def __init__(self, text: str) -> None:
        super().__init__(convert_charrefs=True)
        self.tables: list[list[list[str]]] = []
        self.images: list[dict[str, str]] = []
        self.links: list[str] = []
        self.ids: set[str] = set()
        self.items: list[tuple[str | None, str]] = []
        self.tags: set[str] = set()
        self._text: list[str] | None = None
        self._item: tuple[str | None, list[str]] | None = None
        self.feed(text)
        self.close()

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.add(tag)
        if "id" in a:
            assert a["id"] not in self.ids, f"id {a['id']} twice"
            self.ids.add(a["id"])
        if tag == "table":
            self.tables.append([])
        elif tag == "tr":
            self.tables[-1].append([])
        elif tag in ("td", "th"):
            self._text = []
        elif tag == "img":
            self.images.append(a)
        elif tag == "a":
            self.links.append(a["href"])
        elif tag == "li":
            self._item = (a.get("class"), [])

    def handle_data(self, data):
        if self._text is not None:
            self._text.append(data)
        if self._item is not None:
            self._item[1].append(data)

    def handle_endtag(self, tag):
        if tag in ("td", "th"):
            self.tables[-1][-1].append("".join(self._text))
            self._text = None
        elif tag == "li":
            self.items.append((self._item[0], "".join(self._item[1])))
            self._item = None


def md_tables(text: str) -> list[list[list[str]]]:
    """The pipe tables of Markdown ``text``: runs of ``|`` lines, the alignment row left out."""
    tables, current = [], None
    for line in text.splitlines() + [""]:
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip()[1:-1].split("|")]
            if current is None:
                current = [cells]
            elif not all(re.fullmatch(r":?-+:?", c) for c in cells):
                current.append(cells)
        elif current is not None:
            tables.append(current)
            current = None
    return tables


# --- the Markdown subset ------------------------------------------------------------------


def test_blocks_of_the_subset():
    md = ("# Report: a < b\n\nOne paragraph\non two lines.\n\n- first `x <y>`\n- second\n\n"
          "## Table\n\n| name | n |\n|---|---:|\n| a & b | 1 |\n| short |\n\n"
          "```toml\nname = \"<x>\"\n\n[plant]\n```\n")
    out = markdown_html(md, shift=1)
    assert out.html.splitlines() == [
        '<h2 id="report-a-b">Report: a &lt; b</h2>',
        "<p>One paragraph on two lines.</p>",
        "<ul>", "<li>first <code>x &lt;y&gt;</code></li>", "<li>second</li>", "</ul>",
        '<h3 id="table">Table</h3>',
        '<div class="table"><table>',
        '<thead><tr><th>name</th><th class="right">n</th></tr></thead>',
        "<tbody>",
        '<tr><td>a &amp; b</td><td class="right">1</td></tr>',
        '<tr><td>short</td><td class="right"></td></tr>',  # as GFM: the header's width
        "</tbody></table></div>",
        '<pre><code class="language-toml">name = &quot;&lt;x&gt;&quot;', "",
        "[plant]</code></pre>"]
    assert [(h.level, h.id, h.text) for h in out.headings] == [
        (2, "report-a-b", "Report: a < b"), (3, "table", "Table")]


def test_inline_markup_and_words_with_underscores():
    def image(src):
        return f"data:{src}"

    def link(href):
        return "#" + href if href.endswith(".md") else href

    md = ("**Notes** _all of it_ ‖e_rms‖ and ‖f̃_rms‖, ‖f̃_rms‖ again; `a_b_` "
          "[Table **I**](table1.md) ([CSV](table1.csv)) ![fig](f.png) <script>")
    html = markdown_html(md, image=image, link=link).html
    assert html == (
        "<p><strong>Notes</strong> <em>all of it</em> ‖e_rms‖ and ‖f̃_rms‖, ‖f̃_rms‖ again; "
        '<code>a_b_</code> <a href="#table1.md">Table <strong>I</strong></a> '
        '(<a href="table1.csv">CSV</a>) <img src="data:f.png" alt="fig"> '
        "&lt;script&gt;</p>\n")


def test_heading_ids_are_unique_across_documents():
    ids: set[str] = set()
    first = markdown_html("## Checks\n\n## Checks\n", ids=ids)
    second = markdown_html("# Checks\n", shift=1, ids=ids)
    assert [h.id for h in first.headings + second.headings] == ["checks", "checks-2",
                                                                "checks-3"]
    assert markdown_html("### ‖e_rms‖\n").headings[0].id == "e_rms"


def test_two_tables_a_line_apart_are_two_tables():
    md = "| a | b |\n|---|---:|\n| 1 | 2 |\n\n| c |\n|---|\n| 3 |\n"
    assert md_tables(md) == [[["a", "b"], ["1", "2"]], [["c"], ["3"]]]
    assert Page(markdown_html(md).html).tables == md_tables(md)


# --- the page -------------------------------------------------------------------------------


def _png(path: Path) -> bytes:
    from PIL import Image

    Image.new("RGB", (4, 3), (200, 30, 30)).save(path)
    return path.read_bytes()


def test_a_page_embeds_its_figures_shows_its_documents_and_marks_a_mismatch(tmp_path):
    checks = [Check("resnet, seed 1", 2.0, 2.0), Check("none, seed 0", 2.0, 2.5)]
    png = _png(tmp_path / "fig1.png")
    (tmp_path / "table1.md").write_text("# Table I: x\n\n| a |\n|---|\n| 1 |\n")
    (tmp_path / "index.md").write_text(
        "# Report: x\n\n## Tables\n\n- [Table I](table1.md) ([CSV](table1.csv))\n\n"
        "## Figures\n\n![fig1](fig1.png)\n\n## Checks\n\n"
        + "\n".join(check_lines(checks)))
    page = Page(report_page(tmp_path, checks))
    [img] = page.images  # in the page, not beside it: the page reads the same copied alone
    assert img["alt"] == "fig1" and img["src"].startswith("data:image/png;base64,")
    assert base64.b64decode(img["src"].split(",", 1)[1]) == png
    assert page.tables == [[["a"], ["1"]]]
    assert "#table1.md" in page.links and "table1.md" in page.ids  # the document, on the page
    assert "table1.csv" in page.links and "script" in page.tags  # the sorting script
    [(cls, text)] = [i for i in page.items if "none, seed 0" in i[1]]
    assert cls == "mismatch" and text.endswith("MISMATCH")
    assert [i[0] for i in page.items if "resnet, seed 1" in i[1]] == [None]
    assert "1 of 2 checks MISMATCH" in report_page(tmp_path, checks)
    assert "all 1 checks reproduce" in report_page(tmp_path, checks[:1])


# --- every report kind's page ---------------------------------------------------------------


@pytest.fixture(scope="module")
def sweep_report(sweep) -> Path:
    """test_sensitivity's sweep, run and reported: its report folder."""
    _, results, _ = sweep
    return results / "tiny-sweep" / "report"


def _link_text(cell: str) -> str:
    """A Markdown cell as the page reads it: a link (to a run's page) by its text."""
    return re.sub(r"\[([^\]]+)\]\([^)\s]+\)", r"\1", cell)


def _check_page(folder: Path) -> Page:
    """``folder``'s index.html against its index.md and the documents that links: every
    table of them on the page once, whole."""
    index = (folder / "index.md").read_text()
    page = Page((folder / "index.html").read_text())
    documents = list(dict.fromkeys(re.findall(r"\]\(([\w.-]+\.md)\)", index)))
    expected: list[list[list[str]]] = []
    for text in [index, *((folder / name).read_text() for name in documents)]:
        for table in md_tables(text):
            table = [[_link_text(c) for c in row] for row in table]
            if table not in expected:  # shown once on the page
                expected.append(table)
    for name in documents:
        # the document is a section of the page, or every link to it points where its
        # content stands
        assert (f"#{name}" in page.links and name in page.ids) or f"#{name}" not in page.links
    assert len(page.tables) == len(expected) > 0
    assert sorted(map(str, page.tables)) == sorted(map(str, expected))  # each once, whole
    figures_md = re.findall(r"!\[([^\]]*)\]\(([\w.-]+\.png)\)", index)
    assert len(page.images) == len(figures_md) > 0
    for img, (alt, name) in zip(page.images, figures_md, strict=True):
        assert img["alt"] == alt
        assert base64.b64decode(img["src"].removeprefix("data:image/png;base64,")) == \
            (folder / name).read_bytes(), name
    checks = re.search(r"^## Checks\n(.*?)^## ", index, flags=re.M | re.S).group(1)
    lines = [line[2:] for line in checks.splitlines() if line.startswith("- ")]
    assert lines and all((None, line) in page.items for line in lines)
    assert "checks" in page.ids and "script" in page.tags
    for href in page.links:  # a section of the page or a file beside it
        assert (href[1:] in page.ids) if href.startswith("#") else (folder / href).is_file()
    return page


def _files(folder: Path) -> dict[str, bytes]:
    """Every file of a report folder (its run pages under runs/ too), by relative path."""
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("name", ["smoke", "plants", "emod"])
def test_every_table1_report_has_its_page(request, name):
    study, results, done = request.getfixturevalue(name)
    folder = results / study.stem / "report"
    _check_page(folder)
    assert done.stdout.splitlines()[-1] == (
        f"report: {folder / 'index.html'} (index.md beside it; "
        f"{len(_files(folder))} files in {folder})")


def test_the_sensitivity_report_has_its_page(sweep_report):
    page = _check_page(sweep_report)
    assert "sensitivity.md" in page.ids


# --- the report folder swapped in whole -----------------------------------------------------


def test_swapped_in_keeps_the_old_folder_on_a_failure(tmp_path):
    folder = tmp_path / "report"
    for error in (RuntimeError, KeyboardInterrupt):
        with pytest.raises(error), swapped_in(folder) as new:
            (new / "half.md").write_text("half")
            raise error
        assert list(tmp_path.iterdir()) == []
    with swapped_in(folder) as new:
        (new / "a.md").write_text("a")
    with pytest.raises(RuntimeError), swapped_in(folder) as new:
        raise RuntimeError
    with swapped_in(folder) as new:
        (new / "b.md").write_text("b")
    assert [p.name for p in tmp_path.iterdir()] == ["report"]
    assert [p.name for p in folder.iterdir()] == ["b.md"]


def test_a_failed_report_leaves_the_previous_one_and_a_new_one_replaces_it(smoke, tmp_path,
                                                                           monkeypatch):
    study, results, _ = smoke
    copy = tmp_path / "results"
    shutil.copytree(results / "smoke", copy / "smoke", ignore=shutil.ignore_patterns("traces"))
    report = copy / "smoke" / "report"
    (report / "stale.png").write_bytes(b"from an earlier report")
    before = _files(report)

    def broken(*args, **kwargs):
        raise RuntimeError("planted: a figure could not be written")

    with monkeypatch.context() as patch:
        patch.setattr(figure_files, "save", broken)
        with pytest.raises(RuntimeError, match="planted"):
            invoke("report", study, "--results", copy)
    assert _files(report) == before
    assert [p.name for p in report.parent.iterdir() if p.name.startswith("report")] == ["report"]

    done = invoke("report", study, "--results", copy)
    assert done.returncode == 0, done.stdout + done.stderr
    assert not (report / "stale.png").exists()
    assert sorted(_files(report)) == sorted(set(before) - {"stale.png"})
    assert [p.name for p in report.parent.iterdir() if p.name.startswith("report")] == ["report"]
