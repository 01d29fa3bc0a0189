"""The page's style sheet and its one small script: sortable, filterable tables.

Both are inlined in the page (no CDN, no framework, no network), so it stays one file that
reads offline. The script only adds: a click on a column's header sorts the rows by it
(numbers as numbers, “diverged” after every number, “—” and empty cells last; again for
the reverse order), and a table of more than :data:`FILTER_ROWS` rows gets a box above it
that keeps the rows holding every word typed. With scripts off every row is in the HTML and
the table reads in full, unsorted and unfiltered.
"""

from __future__ import annotations

#: Tables with more body rows than this get a filter box.
FILTER_ROWS = 6

STYLE = """\
* { box-sizing: border-box; }
body { font: 15px/1.5 system-ui, -apple-system, "Segoe UI", sans-serif; color: #1f2328;
       margin: 0; background: #fff; }
.layout { display: grid; grid-template-columns: 12rem minmax(0, 1fr); }
nav.toc { position: sticky; top: 0; align-self: start; max-height: 100vh; overflow-y: auto;
          background: #f6f8fa; border-right: 1px solid #d0d7de; padding: 1em 1em 2em;
          font-size: 90%; }
nav.toc ol { list-style: none; margin: 0; padding: 0; }
nav.toc li { margin: .2em 0; }
nav.toc li.document { margin-top: .6em; }
nav.toc .documents { color: #59636e; margin-top: 1em; display: block; }
main { max-width: 1200px; padding: 0 1.5em 2em; min-width: 0; }
h1 { border-bottom: 1px solid #d0d7de; padding-bottom: .2em; }
h2 { border-bottom: 1px solid #eaeef2; padding-bottom: .15em; margin-top: 1.8em; }
h1, h2, h3, h4, section { scroll-margin-top: 1em; }
a { color: #0969da; }
code, pre { font: 13px/1.4 ui-monospace, "SFMono-Regular", Menlo, Consolas, monospace; }
code { background: #eff1f3; padding: .1em .3em; border-radius: 4px; }
pre { background: #f6f8fa; padding: .8em 1em; border-radius: 6px; overflow-x: auto;
      white-space: pre-wrap; overflow-wrap: anywhere; }
pre code { background: none; padding: 0; }
div.table { overflow-x: auto; margin: 1em 0; }
table { border-collapse: collapse; font-variant-numeric: tabular-nums; font-size: 14px; }
th, td { border: 1px solid #d0d7de; padding: .25em .5em; vertical-align: top; }
th { background: #f6f8fa; }
td.right { white-space: nowrap; }
tbody tr:nth-child(even) { background: #f9fafb; }
.right { text-align: right; }
.center { text-align: center; }
img { width: 900px; max-width: 100%; height: auto; border: 1px solid #eaeef2; }
section.document { border-top: 3px double #d0d7de; margin-top: 3em; }
p.source { color: #59636e; font-size: 90%; }
details { margin: .8em 0; padding: .3em .8em; border: 1px solid #eaeef2;
          border-radius: 6px; }
details > summary { cursor: pointer; font-weight: 600; }
#verdict + ul { background: #f6f8fa; border-left: 4px solid #0969da;
                padding: .5em 1em .5em 2.2em; }
.badge { display: inline-block; padding: .1em .6em; border-radius: 1em; font-weight: 600;
         margin-bottom: .8em; }
.badge.passed { background: #dafbe1; color: #1a7f37; }
.badge.failed { background: #ffebe9; color: #cf222e; }
li.mismatch { background: #ffebe9; color: #cf222e; }
th.sortable { cursor: pointer; user-select: none; }
th.sortable:hover::after { content: " \\2195"; color: #8c959f; font-weight: normal; }
th[aria-sort="ascending"]::after { content: " \\25B2"; color: #1f2328; }
th[aria-sort="descending"]::after { content: " \\25BC"; color: #1f2328; }
input.filter { font: inherit; padding: .2em .5em; margin: .5em 0 0; width: 22em;
               max-width: 100%; }
span.filtered { color: #59636e; font-size: 90%; margin-left: .6em; }
footer { color: #59636e; font-size: 90%; margin-top: 3em; }
@media (max-width: 900px) {
  /* a narrow screen: the contents above the text, in its flow, never over it */
  .layout { display: block; }
  nav.toc { position: static; max-height: none; border-right: none;
            border-bottom: 1px solid #d0d7de; }
  nav.toc ol { display: flex; flex-wrap: wrap; gap: .1em 1em; }
  nav.toc li.document { margin-top: .2em; }
  main { padding: 0 1em 2em; }
}
"""

SCRIPT = """\
(function () {
  "use strict";
  // A cell's sort key: [group, number, text]; group 0 a number (or text), 1 diverged, 2 empty.
  function key(cell) {
    var t = cell.textContent.trim().replace(/\\u2212/g, "-");
    if (t === "" || t === "\\u2014") return [2, 0, ""];
    if (/^diverged/.test(t)) {
      var at = /t \\u2248 ([0-9.eE+-]+)/.exec(t);
      return [1, at ? parseFloat(at[1]) : 0, t];
    }
    var n = /^[-+]?[0-9]+(\\.[0-9]*)?([eE][-+]?[0-9]+)?/.exec(t);
    return [0, n ? parseFloat(n[0]) : NaN, t.toLowerCase()];
  }
  function compare(a, b) {
    if (a[0] !== b[0]) return a[0] - b[0];
    if (!isNaN(a[1]) && !isNaN(b[1]) && a[1] !== b[1]) return a[1] - b[1];
    if (isNaN(a[1]) !== isNaN(b[1])) return isNaN(a[1]) ? 1 : -1;
    return a[2] < b[2] ? -1 : a[2] > b[2] ? 1 : 0;
  }
  function sortable(table) {
    var body = table.tBodies[0], heads = table.tHead ? table.tHead.rows[0].cells : [];
    Array.prototype.forEach.call(heads, function (th, column) {
      th.classList.add("sortable");
      th.tabIndex = 0;
      th.title = "sort by this column";
      function sort() {
        var down = th.getAttribute("aria-sort") === "ascending";
        Array.prototype.forEach.call(heads, function (h) { h.removeAttribute("aria-sort"); });
        th.setAttribute("aria-sort", down ? "descending" : "ascending");
        var rows = Array.prototype.slice.call(body.rows).map(function (row, i) {
          return [key(row.cells[column] || row.cells[0]), i, row];
        });
        rows.sort(function (a, b) {
          var c = compare(a[0], b[0]);
          if (down && a[0][0] === b[0][0]) c = -c;  // reversed: empty cells stay last
          return c || a[1] - b[1];
        });
        rows.forEach(function (r) { body.appendChild(r[2]); });
      }
      th.addEventListener("click", sort);
      th.addEventListener("keydown", function (e) {
        if (e.key === "Enter" || e.key === " ") { e.preventDefault(); sort(); }
      });
    });
  }
  function filterable(table) {
    var body = table.tBodies[0], total = body.rows.length;
    if (total <= FILTER_ROWS) return;
    var box = document.createElement("input"), count = document.createElement("span");
    box.type = "search"; box.className = "filter";
    box.placeholder = "filter " + total + " rows (words to match)";
    box.setAttribute("aria-label", "filter the rows of the table below");
    count.className = "filtered";
    box.addEventListener("input", function () {
      var words = box.value.toLowerCase().split(/\\s+/).filter(Boolean), shown = 0;
      Array.prototype.forEach.call(body.rows, function (row) {
        var text = row.textContent.toLowerCase();
        var keep = words.every(function (w) { return text.indexOf(w) >= 0; });
        row.hidden = !keep;
        shown += keep ? 1 : 0;
      });
      count.textContent = words.length ? shown + " of " + total + " rows" : "";
    });
    var wrap = table.parentNode;
    wrap.parentNode.insertBefore(box, wrap);
    wrap.parentNode.insertBefore(count, wrap);
  }
  Array.prototype.forEach.call(document.querySelectorAll("main table"), function (t) {
    if (!t.tBodies.length) return;
    sortable(t);
    filterable(t);
  });
})();
""".replace("FILTER_ROWS", str(FILTER_ROWS))
