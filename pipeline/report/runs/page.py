"""A run page's HTML (:func:`run_html`) and the ``mc trace`` command it gives
(:func:`trace_command`): static, one file (the figure embedded as a ``data:`` URI), no
script, readable offline; a link back to ``../index.html``.
"""

from __future__ import annotations

import base64
import math
import shlex
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from html import escape
from pathlib import Path
from typing import Any

from resnet_mc.pipeline.commands.trace import value_text
from resnet_mc.pipeline.report.runs.named import BEST, LONGEST, MEDIAN, NamedRun
from resnet_mc.pipeline.study import Study

_CSS = """\
body { font: 15px/1.5 system-ui, -apple-system, "Segoe UI", sans-serif; color: #1f2328;
       margin: 0; background: #fff; }
header { background: #f6f8fa; border-bottom: 1px solid #d0d7de; padding: .5em 1.5em; }
main { max-width: 1000px; margin: 0 auto; padding: 0 1.5em 2em; }
h1 { border-bottom: 1px solid #d0d7de; padding-bottom: .2em; font-size: 1.6em; }
h2 { border-bottom: 1px solid #eaeef2; padding-bottom: .15em; margin-top: 1.6em; }
a { color: #0969da; }
code, pre { font: 13px/1.4 ui-monospace, "SFMono-Regular", Menlo, Consolas, monospace; }
pre { background: #f6f8fa; padding: .8em 1em; border-radius: 6px; white-space: pre-wrap;
      overflow-wrap: anywhere; }
div.table { overflow-x: auto; margin: 1em 0; }
table { border-collapse: collapse; font-variant-numeric: tabular-nums; }
th, td { border: 1px solid #d0d7de; padding: .25em .6em; text-align: left; }
th { background: #f6f8fa; }
td.num { text-align: right; }
img { width: 640px; max-width: 100%; height: auto; border: 1px solid #eaeef2; }
.badge { padding: .1em .6em; border-radius: 1em; font-weight: 600; }
.passed { background: #dafbe1; color: #1a7f37; }
.failed { background: #ffebe9; color: #cf222e; }
footer { color: #59636e; font-size: 90%; margin-top: 3em; }
@media (max-width: 600px) {
  body { font-size: 14px; } main { padding: 0 .8em 2em; }
  th, td { padding: .2em .35em; overflow-wrap: anywhere; }
}
"""

#: The stored metrics a page shows first, with their names.
METRICS = (("cost", "J"), ("e_rms", "‖e_rms‖"), ("f_tilde_rms", "‖f̃_rms‖"),
           ("u_rms", "‖u_rms‖"), ("e_final", "‖e(T)‖"), ("e_tail_max", "max ‖e‖, t ≥ T/2"),
           ("t_end", "t_end (s)"), ("steps", "steps"), ("status", "status"))


@dataclass(frozen=True)
class Resimulated:
    """What re-simulating a named run gave: its metrics, as the stored row names them."""

    metrics: Mapping[str, Any]
    reproduced: bool


def trace_command(study: Study, run: NamedRun, results_root: Path | None) -> str:
    """The ``mc trace`` command that re-simulates ``run`` (``--plant-seed`` for a study with
    several plant draws, ``--at KEY=VALUE`` per swept setting, ``--results`` where the
    results are not in ``results``), quoted for a POSIX shell."""
    words = ["mc", "trace", study.path or f"{study.name}.toml", "--arch", run.architecture,
             "--seed", str(run.seed)]
    if len(study.plant.plant_seeds()) > 1 and run.plant_seed is not None:
        words += ["--plant-seed", str(run.plant_seed)]
    for key, value in run.point:
        words += ["--at", f"{key}={value_text(value)}"]
    if results_root is not None and Path(results_root) != Path("results"):
        words += ["--results", str(results_root)]
    return " ".join(shlex.quote(w) for w in words)


def role_text(run: NamedRun, label: str) -> str:
    """Why the report names the run: ``the best-J run of ResNet (Table I); rank 1 of 200
    runs by J (…)``."""
    words = {BEST: f"the best-J run of {label}" + ("" if run.point else " (Table I)"),
             LONGEST: f"the longest-lasting run of {label}, every run of which diverged"
                      + ("" if run.point else " (Table I)"),
             MEDIAN: f"the median-J run of {label} (the median J of summary.md)"}
    parts = [words.get(role, f"{label}, {role} (Table I)") for role in run.roles]
    ranks = " and ".join(str(r) for r in run.ranks)
    return (f"{' and '.join(parts)}; rank {ranks} of its {run.runs} runs by J (a run that did "
            "not finish counts as +inf, the longest-lasting of those first; ties to the "
            "lowest seed)")


def run_html(study: Study, run: NamedRun, label: str, *, command: str, png: bytes,
             svg_name: str, resimulated: Resimulated, seeds: Sequence[tuple[str, str]],
             settings: Sequence[tuple[str, str]], where: str) -> str:
    """The page of one named run."""
    row = run.row
    title = f"{label}, seed {run.seed}" + (f", {where}" if where else "")
    verdict = ("the re-simulation reproduces the stored J, t_end and status bit for bit"
               if resimulated.reproduced else
               "MISMATCH: the re-simulation does not reproduce the stored run")
    compare = [("quantity", "stored", "re-simulated")] + [
        (name, _cell(row.get(key)), _cell(resimulated.metrics.get(key)))
        for key, name in METRICS if key in row]
    shown = {key for key, _ in METRICS}
    rest = [("column", "value")] + [(k, _cell(v)) for k, v in row.items() if k not in shown]
    body = [
        f"<h1>{escape(study.name)}: {escape(title)}</h1>",
        f"<p>Named in the report as {escape(role_text(run, label))}.</p>",
        "<h2>Reproduce it</h2>",
        f"<pre><code>{escape(command)}</code></pre>",
        "<p>Re-simulates this run with recording on, writes its time series as Parquet "
        f"under <code>{escape(study.name)}/traces/</code> of the results folder and says "
        "whether it reproduced the stored J (run from the folder <code>mc report</code> ran "
        "in).</p>",
        "<h2>Stored and re-simulated</h2>",
        f'<p><span class="badge {"passed" if resimulated.reproduced else "failed"}">'
        f"{escape(verdict)}</span></p>",
        _table(compare),
        "<h2>Time series</h2>",
        f'<p><img src="data:image/png;base64,{base64.b64encode(png).decode()}" '
        f'alt="{escape(f"‖e‖, ‖f̃‖, ‖u‖ and ‖θ̂‖ against t, {title}")}"></p>',
        "<p>From the re-simulation; log y-axes"
        + (f", drawn up to the divergence at t = {_cell(row.get('t_end'))} s"
           if row.get("status") != "ok" else "")
        + f". The same figure as SVG, for papers: <code>{escape(svg_name)}</code> beside this "
        "page where <code>mc report</code> ran (not committed, linked from no page).</p>",
        "<h2>Seeds</h2>", _table([("stream", "seed and draws")] + list(seeds)),
        "<h2>Settings</h2>", _table([("setting", "value")] + list(settings)),
        "<h2>Stored row</h2>", _table(rest),
    ]
    return "\n".join([
        "<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{escape(study.name)}: {escape(title)}</title>",
        f"<style>\n{_CSS}</style>", "</head>", "<body>",
        f'<header><nav><a href="../index.html">← the report of {escape(study.name)}'
        "</a></nav></header>", "<main>", *body,
        f'<footer>A page of the report of {escape(study.name)} (study hash '
        f"<code>{escape(study.hash)}</code>); <a href=\"../index.html\">back to the report"
        "</a>.</footer>", "</main>", "</body>", "</html>", ""])


def _cell(value: Any) -> str:
    if value is None:
        return "—"
    if isinstance(value, float):  # numpy's too: the value as Python writes it
        return "+inf" if value == math.inf else repr(float(value))
    if hasattr(value, "item") and not isinstance(value, str):
        return _cell(value.item())
    return str(value)


_NUM = '<td class="num">'


def _table(rows: Sequence[Sequence[str]]) -> str:
    head, *body = rows
    html = ["<div class=\"table\"><table>", "<thead><tr>"
            + "".join(f"<th>{escape(h)}</th>" for h in head) + "</tr></thead>", "<tbody>"]
    for cells in body:
        html.append("<tr>" + "".join(
            (_NUM if i and _numeric(c) else "<td>") + f"{escape(c)}</td>"
            for i, c in enumerate(cells)) + "</tr>")
    return "\n".join(html + ["</tbody></table></div>"])


def _numeric(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
