"""The Markdown the reports write, as HTML: :func:`markdown_html` converts exactly the subset
of GitHub-flavoured Markdown that ``index.md`` and its tables use (ATX headings, paragraphs,
``-`` bullet lists, pipe tables with an alignment row, fenced code blocks; inline code,
images, links, ``**bold**`` and ``_italic_``; and, as GitHub shows them, a note folded in
``<details>`` / ``<summary>…</summary>`` / ``</details>`` lines), escaping every piece of
text. Any other line reads as text of a paragraph. Images and links go through functions the
caller may give, so that a page can embed its figures and point its links at its own
sections; a table cell may become a link (``cell_link``, a run's own page).

A page made of several documents shows each block once: with ``seen``, a table, paragraph,
list item or code block whose Markdown an earlier document already showed is left out, and
a heading (or a fold) left with nothing under it goes too.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field
from html import escape

_FENCE = re.compile(r"^```\s*([\w-]*)\s*$")
_HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*$")
_BULLET = re.compile(r"^- (.*)$")
_DELIMITER = re.compile(r"^\|?\s*:?-+:?\s*(\|\s*:?-+:?\s*)*\|?\s*$")
_CELL_SPLIT = re.compile(r"(?<!\\)\|")
_DETAILS = re.compile(r"^</?details>$")
_SUMMARY = re.compile(r"^<summary>(.*)</summary>$")
#: A paragraph of bold text alone labels what follows it, as a heading below ``######``.
_LABEL = re.compile(r"^\*\*[^*]+\*\*:?$")
_LABEL_LEVEL = 7
_INLINE = re.compile(
    r"`(?P<code>[^`]+)`"
    r"|!\[(?P<alt>[^\]]*)\]\((?P<src>[^)\s]+)\)"
    r"|\[(?P<text>[^\]]+)\]\((?P<href>[^)\s]+)\)"
    r"|\*\*(?P<strong>\S(?:.*?\S)?)\*\*"
    # As in GFM, an ``_`` inside a word (e_rms, f̃_rms: a combining mark counts) is no emphasis.
    r"|(?<![\w\u0300-\u036f])_(?P<em>\S(?:[^_]*?\S)?)_(?!\w)")

#: ``src -> src``: where an image comes from (its path, or the file as a ``data:`` URI).
ImageSource = Callable[[str], str]
#: ``href -> href``: where a link points on the page.
LinkTarget = Callable[[str], str]
#: ``(column header, row as header -> cell) -> href or None``: a cell that links somewhere.
CellLink = Callable[[str, dict[str, str]], str | None]


@dataclass(frozen=True)
class Heading:
    """A heading of the page: its level (after the shift), its ``id`` and its plain text."""

    level: int
    id: str
    text: str


@dataclass
class Converted:
    """HTML of one Markdown document and its headings, in order."""

    html: str
    headings: list[Heading] = field(default_factory=list)
    #: Blocks shown (not headings, not left out as already seen).
    shown: int = 0
    #: The id of the section where the first block left out (as seen before) stands.
    seen_at: str | None = None


def markdown_html(text: str, *, shift: int = 0, image: ImageSource = str,
                  link: LinkTarget = str, ids: set[str] | None = None,
                  seen: dict[str, str] | None = None,
                  cell_link: CellLink | None = None) -> Converted:
    """Convert Markdown ``text`` (the reports' subset) to HTML.

    Parameters
    ----------
    text : str
    shift : int
        Added to every heading's level (a document shown inside a page: ``# `` is ``<h2>``
        for 1), at most ``<h6>``.
    image : callable
        ``src -> src`` of every image (e.g. the file as a ``data:`` URI).
    link : callable
        ``href -> href`` of every link (e.g. a linked document to its section's anchor).
    ids : set of str, optional
        Heading ids already taken on the page; the new ones are added, each made unique.
    seen : dict, optional
        The blocks earlier documents of the page showed (their Markdown, to the id of the
        section each stands in); a block found there is left out, the new ones are added.
    cell_link : callable, optional
        ``(header, row) -> href or None`` of every table body cell: the cell as a link.
    """
    taken = set() if ids is None else ids
    shown = {} if seen is None else seen
    lines = text.splitlines()
    blocks: list[tuple[int, str]] = []  # (heading level or 0, html)
    headings: list[tuple[int, Heading]] = []  # (index in blocks, heading)
    inline = _Inline(image, link)
    section = ""

    first_seen: list[str] = []

    def new(key: str) -> bool:  # a block not shown before on the page
        if seen is not None and key in shown:
            first_seen.append(shown[key])
            return False
        shown.setdefault(key, section)
        return True

    i = 0
    while i < len(lines):
        line = lines[i]
        if not line.strip():
            i += 1
        elif fence := _FENCE.match(line):
            end = next((j for j in range(i + 1, len(lines)) if lines[j].startswith("```")),
                       len(lines))
            lang = f' class="language-{escape(fence.group(1))}"' if fence.group(1) else ""
            code = chr(10).join(lines[i + 1:end])
            if new("```" + code):
                blocks.append((0, f"<pre><code{lang}>{escape(code)}</code></pre>"))
            i = end + 1
        elif _DETAILS.match(line.strip()):
            blocks.append((-1, line.strip()))  # raw, kept only around something shown
            i += 1
        elif summary := _SUMMARY.match(line.strip()):
            blocks.append((-1, f"<summary>{inline(summary.group(1))}</summary>"))
            i += 1
        elif heading := _HEADING.match(line):
            level = min(len(heading.group(1)) + shift, 6)
            plain = _plain(heading.group(2))
            anchor = _unique(_slug(plain), taken)
            section = anchor
            headings.append((len(blocks), Heading(level, anchor, plain)))
            blocks.append((level, f'<h{level} id="{anchor}">{inline(heading.group(2))}'
                                  f"</h{level}>"))
            i += 1
        elif _starts_table(lines, i):
            end = _block_end(lines, i + 2, lambda j: lines[j].lstrip().startswith("|"))
            if new("\n".join(s.strip() for s in lines[i:end])):
                blocks.append((0, _table(lines[i], lines[i + 1], lines[i + 2:end], inline,
                                         cell_link)))
            i = end
        elif _BULLET.match(line):
            end = _block_end(lines, i, lambda j: _BULLET.match(lines[j]) is not None)
            items = [f"<li>{inline(_BULLET.match(s).group(1))}</li>" for s in lines[i:end]
                     if new("- " + _BULLET.match(s).group(1))]
            if items:
                blocks.append((0, "<ul>\n" + "\n".join(items) + "\n</ul>"))
            i = end
        else:
            end = _block_end(lines, i + 1, lambda j: bool(lines[j].strip())
                             and not _interrupts(lines, j))
            paragraph = " ".join(s.strip() for s in lines[i:end])
            if _LABEL.match(paragraph):  # "**Notes**": a heading of what follows it
                blocks.append((_LABEL_LEVEL, f"<p>{inline(paragraph)}</p>"))
            elif new(paragraph):
                blocks.append((0, f"<p>{inline(paragraph)}</p>"))
            i = end
    # alone, a document is shown whole; on a page, what it adds
    keep = _kept(blocks) if seen is not None else [True] * len(blocks)
    return Converted("\n".join(h for k, (_, h) in zip(keep, blocks, strict=True) if k) + "\n",
                     [h for at, h in headings if keep[at]],
                     sum(k and level == 0 for k, (level, _) in zip(keep, blocks, strict=True)),
                     first_seen[0] if first_seen else None)


def _kept(blocks: list[tuple[int, str]]) -> list[bool]:
    """Which blocks stay: all but a heading (or a bold label) with nothing shown under it
    (before the next heading of its level or above) and a ``<details>`` fold with nothing
    shown inside."""
    keep = [True] * len(blocks)
    for at in range(len(blocks) - 1, -1, -1):  # deeper headings after it are decided first
        level = blocks[at][0]
        if level <= 0:
            continue
        j, shown = at + 1, False
        while j < len(blocks) and not 0 < blocks[j][0] <= level and not shown:
            shown = keep[j] and blocks[j][0] >= 0
            j += 1
        keep[at] = shown
    # a fold: <details>, <summary>, …, </details>; dropped whole where it holds nothing
    stack: list[int] = []
    for at, (_, html) in enumerate(blocks):
        if html == "<details>":
            stack.append(at)
        elif html == "</details>" and stack:
            start = stack.pop()
            if not any(keep[j] and blocks[j][0] >= 0 for j in range(start + 1, at)):
                for j in range(start, at + 1):
                    keep[j] = False
    return keep


def folded(summary: str, *paragraphs: str) -> list[str]:
    """Markdown lines of a note folded under ``summary`` (``<details>``, as GitHub and the
    page show it: closed until clicked), each paragraph in italics."""
    lines = ["<details>", f"<summary>{summary}</summary>", ""]
    for paragraph in paragraphs:
        lines += [f"_{paragraph}_", ""]
    return lines + ["</details>", ""]


class _Inline:
    """Inline Markdown of one line to HTML (code, images, links, bold, italic, text)."""

    def __init__(self, image: ImageSource, link: LinkTarget) -> None:
        self.image, self.link = image, link

    def __call__(self, text: str) -> str:
        out, pos = [], 0
        for m in _INLINE.finditer(text):
            out.append(escape(text[pos:m.start()]))
            if m["code"] is not None:
                out.append(f"<code>{escape(m['code'])}</code>")
            elif m["src"] is not None:
                out.append(f'<img src="{escape(self.image(m["src"]))}" alt="{escape(m["alt"])}">')
            elif m["href"] is not None:
                out.append(f'<a href="{escape(self.link(m["href"]))}">{self(m["text"])}</a>')
            elif m["strong"] is not None:
                out.append(f"<strong>{self(m['strong'])}</strong>")
            else:
                out.append(f"<em>{self(m['em'])}</em>")
            pos = m.end()
        out.append(escape(text[pos:]))
        return "".join(out)


def _table(header: str, delimiter: str, body: list[str], inline: _Inline,
           cell_link: CellLink | None = None) -> str:
    names = _cells(header)
    align = []
    for spec in _cells(delimiter):
        right, left = spec.endswith(":"), spec.startswith(":")
        align.append("center" if left and right else "right" if right else "")
    attrs = [f' class="{a}"' if a else "" for a in align]
    head = "".join(f"<th{a}>{inline(c)}</th>" for a, c in zip(attrs, names, strict=False))
    rows = []
    for line in body:
        cells = (_cells(line) + [""] * len(names))[:len(names)]  # as GFM: header's width
        row = dict(zip(names, cells, strict=True))
        shown = []
        for a, name, c in zip(attrs, names, cells, strict=False):
            href = cell_link(name, row) if cell_link is not None and c else None
            content = inline(c) if href is None else f'<a href="{escape(href)}">{inline(c)}</a>'
            shown.append(f"<td{a}>{content}</td>")
        rows.append("<tr>" + "".join(shown) + "</tr>")
    return ('<div class="table"><table>\n<thead><tr>' + head + "</tr></thead>\n<tbody>\n"
            + "\n".join(rows) + "\n</tbody></table></div>")


def _cells(line: str) -> list[str]:
    s = line.strip()
    s = s[1:] if s.startswith("|") else s
    s = s[:-1] if s.endswith("|") and not s.endswith("\\|") else s
    return [c.strip().replace("\\|", "|") for c in _CELL_SPLIT.split(s)]


def _starts_table(lines: list[str], i: int) -> bool:
    return (lines[i].lstrip().startswith("|") and i + 1 < len(lines)
            and _DELIMITER.match(lines[i + 1]) is not None
            and len(_cells(lines[i + 1])) == len(_cells(lines[i])))


def _interrupts(lines: list[str], i: int) -> bool:
    """Whether line ``i`` starts a block other than a paragraph (so it ends one)."""
    line = lines[i]
    return bool(_FENCE.match(line) or _HEADING.match(line) or _BULLET.match(line)
                or _starts_table(lines, i))


def _block_end(lines: list[str], start: int, inside: Callable[[int], bool]) -> int:
    """The first line from ``start`` on that is not ``inside`` the block."""
    end = start
    while end < len(lines) and inside(end):
        end += 1
    return end


def _plain(text: str) -> str:
    """Inline Markdown's text alone (a heading's, for its id and a table of contents)."""
    return _INLINE.sub(lambda m: next(g for g in (m["code"], m["alt"], m["text"], m["strong"],
                                                  m["em"]) if g is not None), text)


def _slug(text: str) -> str:
    return re.sub(r"[^\w]+", "-", text.lower()).strip("-") or "section"


def _unique(anchor: str, taken: set[str]) -> str:
    candidate, n = anchor, 1
    while candidate in taken:
        n += 1
        candidate = f"{anchor}-{n}"
    taken.add(candidate)
    return candidate
