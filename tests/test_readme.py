"""Every number the findings quote (the README's section and docs/findings.md) is in the
committed file that paragraph cites, and every sentence they quote from a report is that
report's claim, word for word.

The findings are read block by block (a paragraph, a table); each block names its
sources as links or code spans to files of the repository, and each number in its text
(outside those and outside quoted claims) must occur in one of them. A quoted claim is
``<!-- claim: STUDY/ID -->text<!-- /claim -->``: ``text`` (its line breaks as spaces) must
equal the ``text`` of the claim of that id in ``results/STUDY/report/claims.json``, so the
README and the reports cannot drift.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SECTION = "## What the reproduction finds"

_LINK = re.compile(r"\[([^\]]*)\]\(([^)\s]+)\)")
_CODE = re.compile(r"`([^`]+)`")
#: A quoted claim: its id and the text quoted.
_CLAIM = re.compile(r"<!-- claim: (\S+) -->(.*?)<!-- /claim -->", re.S)
#: A number as prose writes it: 10,000, 0.288, 1e-3, 39.08 (not a digit inside a word).
_NUMBER = re.compile(r"(?<![\w.-])\d+(?:,\d{3})*(?:\.\d+)?(?:e-?\d+)?(?![\w])")


def _plain(number: str) -> str:
    return number.replace(",", "")


def sources_and_numbers(block: str, root: Path = ROOT,
                        page: Path | None = None) -> tuple[list[Path], list[str]]:
    """The repository files ``block`` cites and the numbers of its text outside citations:
    links relative to the folder of ``page`` (the root's by default), code spans to the root."""
    folder = root if page is None else page.parent
    cited = [(folder / target.split("#")[0]).resolve() for _, target in _LINK.findall(block)
             if target.split("#")[0]]
    cited += [root / c for c in _CODE.findall(block) if c]
    sources = sorted({c for c in cited if c.is_file()})
    return sources, [_plain(n) for n in _NUMBER.findall(_without_citations(block))]


def _without_citations(block: str) -> str:
    """``block`` less its code spans and the labels of links that are paths."""
    def label(link: re.Match[str]) -> str:
        return " " if "`" in link.group(1) or "/" in link.group(1) else link.group(1)

    return _CODE.sub(" ", _LINK.sub(label, _CLAIM.sub(" ", block)))


def unsourced(block: str, root: Path = ROOT, page: Path | None = None) -> list[str]:
    """Numbers of ``block`` that none of its cited files holds (all of them if it cites none)."""
    sources, numbers = sources_and_numbers(block, root, page)
    haystack = _plain(" ".join(path.read_text("utf-8") for path in sources))
    return [n for n in numbers
            if not re.search(rf"(?<![\d.]){re.escape(n)}(?!\d)", haystack)]


#: The pages that quote findings: the README (its findings section) and docs/findings.md (whole).
PAGES = (ROOT / "README.md", ROOT / "docs" / "findings.md")


def findings_section(text: str) -> str:
    """The README's findings section, or the whole of a page without that heading."""
    if SECTION not in text:
        return text
    start = text.index(SECTION) + len(SECTION)
    end = text.find("\n## ", start)
    return text[start:end if end >= 0 else None]


def findings_blocks(readme: str) -> list[str]:
    section = findings_section(readme)
    blocks = [b.strip() for b in re.split(r"\n\s*\n", section) if b.strip()]
    # a table's caption paragraph ends with ':' and cites the table's sources
    merged: list[str] = []
    for block in blocks:
        if merged and block.startswith("|") and merged[-1].rstrip().endswith(":"):
            merged[-1] += "\n" + block
        else:
            merged.append(block)
    return merged


def test_the_check_finds_a_number_its_source_lacks(tmp_path):
    (tmp_path / "t.md").write_text("| ResNet | 0.288 | 10000 runs |\n")
    good = "From [`t.md`](t.md): ‖e_rms‖ 0.288 over 10,000 runs."
    assert sources_and_numbers(good, tmp_path) == ([tmp_path / "t.md"], ["0.288", "10000"])
    assert unsourced(good, tmp_path) == []
    assert unsourced("From `t.md`: 0.29 and 0.2881 and 88.", tmp_path) == ["0.29", "0.2881",
                                                                           "88"]
    assert unsourced("No source, 0.288.", tmp_path) == ["0.288"]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_the_findings_have_sources(page):
    blocks = findings_blocks(page.read_text("utf-8"))
    assert len(blocks) >= 3
    assert any("results/paper-table1/report/table1.md" in b for b in blocks)


def test_links_are_read_relative_to_their_page(tmp_path):
    (tmp_path / "t.md").write_text("0.288\n")
    (tmp_path / "docs").mkdir()
    page = tmp_path / "docs" / "f.md"
    assert unsourced("From [t](../t.md): 0.288.", tmp_path, page) == []
    assert unsourced("From [t](t.md): 0.288.", tmp_path, page) == ["0.288"]


_BLOCKS = [(page, block) for page in PAGES for block in findings_blocks(page.read_text("utf-8"))]


@pytest.mark.parametrize("page,block", _BLOCKS,
                         ids=[f"{p.name}:{b.splitlines()[0][:40]}" for p, b in _BLOCKS])
def test_every_number_of_the_findings_is_in_its_cited_file(page, block):
    assert unsourced(block, ROOT, page) == [], (block[:200], sources_and_numbers(block, ROOT,
                                                                                 page)[0])


def quoted_claims(readme: str) -> list[tuple[str, str]]:
    """(claim id, the text quoted, line breaks as spaces) of each quote in the findings."""
    section = findings_section(readme)
    return [(claim, " ".join(text.split())) for claim, text in _CLAIM.findall(section)]


def claim_text(claim: str, root: Path = ROOT) -> str | None:
    """The text of claim ``claim`` (``study/...``) of the committed report, or None."""
    path = root / "results" / claim.split("/")[0] / "report" / "claims.json"
    if not path.is_file():
        return None
    return next((r["text"] for r in json.loads(path.read_text("utf-8")) if r["id"] == claim),
                None)


def test_a_misquoted_claim_is_found(tmp_path):
    folder = tmp_path / "results" / "s" / "report"
    folder.mkdir(parents=True)
    (folder / "claims.json").write_text(json.dumps([{"id": "s/a", "text": "A is 3.60 % lower."}]))
    good = f"{SECTION}\n\n<!-- claim: s/a -->A is\n3.60 % lower.<!-- /claim -->\n"
    assert quoted_claims(good) == [("s/a", "A is 3.60 % lower.")]
    assert claim_text("s/a", tmp_path) == "A is 3.60 % lower."
    assert claim_text("s/b", tmp_path) is None
    bad = good.replace("3.60", "3.74")
    assert [claim_text(c, tmp_path) == t for c, t in quoted_claims(bad)] == [False]
    assert unsourced(bad.split("\n\n", 1)[1], tmp_path) == []  # a quote is checked whole


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_the_findings_quote_claims(page):
    text = page.read_text("utf-8")
    quotes = quoted_claims(text)
    assert len(quotes) >= 3
    # a marker the pattern does not read (broken across a line) would go unchecked
    assert len(quotes) == text.count("<!-- claim:") == text.count("<!-- /claim -->")


_QUOTES = sorted({q for page in PAGES for q in quoted_claims(page.read_text("utf-8"))})


@pytest.mark.parametrize("claim,text", _QUOTES, ids=lambda v: v if "/" in v else "")
def test_every_quoted_claim_is_the_reports(claim, text):
    assert claim_text(claim) == text, claim
