"""`make bench` in its --quick smoke mode: every table, row and column is there.

The numbers of a quick pass mean nothing; this only checks that the benchmark runs end to
end (kernels, numpy reference, compile probes, the real ``mc run``, its first batch, the
scenarios' user plant) and reports all of it, the Targets table first. About a minute on a
warm Numba cache (62 s on a quiet two-core machine): a quick pass compiles one kernel on an
empty cache (the compile section's first probe), and its other "cold" steps reuse a filled
one (``Config.cold_caches``).
"""

from __future__ import annotations

import importlib
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BENCH = ROOT / "benchmarks" / "bench.py"

ARCHITECTURES = ("resnet", "fully-connected", "shallow-10", "shallow-100", "none")
KERNEL_COLUMNS = (
    "architecture", "P", "flop/step", "per-run µs/step", "per-run ms/run", "batched L",
    "batched µs/step", "batched ms/run", "numpy µs/step", "numpy ms/run",
    "per-run/batched", "numpy/per-run", "numpy/batched", "per-run GFLOP/s",
    "per-run % peak", "batched GFLOP/s", "batched % peak",
)
MC_COLUMNS = ("mc run", "wall s", "runs/s (wall)", "runs/s (mc)", "vs --jobs 1 (wall)",
              "peak RSS MB (tree)", "peak PSS MB (tree)", "Σ process peak RSS MB")
TABLE1_COLUMNS = ("dt", "mc run", "steps per run", "runs", "diverged", "wall s", "CPU s",
                  "runs/s (mc)", "vs --jobs 1", "peak RSS MB (tree)", "peak PSS MB (tree)",
                  "Σ process peak RSS MB")
NUMBER = re.compile(r"^[\d,]+(\.\d+)?(×| s)?$")


def tables(markdown: str) -> dict[str, list[list[str]]]:
    """Each markdown table of the report under its section title: header row, then rows."""
    out: dict[str, list[list[str]]] = {}
    title = ""
    for line in markdown.splitlines():
        if line.startswith("## "):
            title = line[3:]
        elif line.startswith("|") and not line.startswith("|:") and not line.startswith("|-"):
            out.setdefault(title, []).append([c.strip() for c in line.strip("|").split("|")])
    return out


def section(found: dict[str, list[list[str]]], prefix: str) -> list[list[str]]:
    matches = [rows for title, rows in found.items() if title.startswith(prefix)]
    assert len(matches) == 1, f"no single section {prefix!r} in {list(found)}"
    return matches[0]


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory) -> tuple[str, str, dict]:
    out = tmp_path_factory.mktemp("bench")
    # The time-out only ends a hung pass: under load a quick pass's cold compile alone can
    # take minutes.
    proc = subprocess.run([sys.executable, str(BENCH), "--quick", "--out", str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=1800)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout, (out / "latest.md").read_text(), \
        json.loads((out / "latest.json").read_text())


def test_quick_report_has_every_row_and_column(quick_run):
    stdout, markdown, _ = quick_run
    assert stdout.strip() == markdown.strip()
    assert "GFLOP/s per core" in markdown  # the peak assumption is stated
    found = tables(markdown)

    kernels = section(found, "Kernels")
    assert tuple(kernels[0]) == KERNEL_COLUMNS
    assert [row[0] for row in kernels[1:]] == list(ARCHITECTURES)
    for row in kernels[1:]:
        assert len(row) == len(KERNEL_COLUMNS)
        for cell in row[1:]:
            assert NUMBER.match(cell), (row[0], cell)

    lanes = section(found, "Batched kernel: µs per step")
    assert lanes[0][0] == "architecture" and lanes[0][-1] == "best L"
    assert [row[0] for row in lanes[1:]] == list(ARCHITECTURES)

    # where a run's time goes: every architecture with weights, none's kernel as the base
    anatomy = section(found, "Batched kernel: where a run's time goes")
    assert anatomy[0][0] == "architecture" and anatomy[0][-1] == "run (γ = 1)"
    assert [row[0] for row in anatomy[1:]] == [a for a in ARCHITECTURES if a != "none"]
    for row in anatomy[1:]:
        assert row[1] in ("100", "10") and all(NUMBER.match(c.lstrip("-")) for c in row[2:]), row

    compiled = section(found, "First call")
    assert compiled[0] == ["first call", "cold s (empty cache)", "warm s (cached)"]
    labels = [row[0] for row in compiled[1:]]
    assert labels[0].startswith("import resnet_mc.kernels")
    assert labels[1].startswith("batched kernel n=10 w=10")  # quick: the ResNet's only
    assert labels[-1].startswith("whole probe process")
    for row in compiled[1:]:
        assert all(NUMBER.match(cell) for cell in row[1:]), row

    mc = section(found, "mc run")
    assert all(column in mc[0] for column in MC_COLUMNS)
    assert [row[0] for row in mc[1:]] == ["--jobs 1", "--jobs 2"]
    for row in mc[1:]:
        assert len(row) == len(mc[0])
        assert all(NUMBER.match(cell) for cell in row[2:]), row

    table1 = section(found, "Table I end to end")
    assert tuple(table1[0]) == TABLE1_COLUMNS
    # quick: dt = 1e-3 only, --jobs 2 then --jobs 1 (the throughput ratio's base)
    assert [row[:2] for row in table1[1:]] == [["0.001", "--jobs 2"], ["0.001", "--jobs 1"]]
    assert table1[2][8] == "1.00×"
    for row in table1[1:]:
        assert all(NUMBER.match(cell) for cell in row[2:]), row


def test_quick_table1_runs_the_paper_study_itself(quick_run):
    """Every architecture of studies/paper-table1.toml, the quick pass's 4 seeds each, at
    dt = 1e-3 over the quick horizon; the counts are mc's own summary."""
    report = quick_run[2]
    runs = report["table1"]
    assert [run["jobs"] for run in runs] == [2, 1]
    for run in runs:
        assert (run["dt"], run["t_final"], run["seeds"]) == (1e-3, 0.02, 4)
        assert run["architectures"] == len(ARCHITECTURES)
        assert run["runs"] == 4 * len(ARCHITECTURES)
        assert 0 <= run["diverged"] <= run["runs"]
        assert run["wall_s"] > 0 and run["cli_runs_per_s"] > 0
    # the runs are the same whatever the worker count
    assert runs[0]["diverged"] == runs[1]["diverged"]


def test_flop_count_is_the_documented_one(quick_run):
    """Issue 5: ≈ 14,100 flop (forward ≈ 4,100, reverse + update ≈ 8,600) and ≈ 130
    transcendentals per step for the paper ResNet."""
    report = quick_run[2]
    flops = {k["arch"]: k["flops"] for k in report["kernels"]}
    assert flops["resnet"]["forward"] == 4100
    assert flops["resnet"]["reverse_update"] == 8600
    assert flops["resnet"]["total"] == 14097
    assert flops["resnet"]["transcendental"] == 130
    assert flops["none"]["total"] == flops["none"]["plant_control"]
    assert {k["arch"]: k["n_weights"] for k in report["kernels"]} == {
        "resnet": 2000, "fully-connected": 2000, "shallow-10": 200, "shallow-100": 2000,
        "none": 0}
    for kernel in report["kernels"]:
        assert kernel["per_run"]["diverged"] == 0, kernel["arch"]
        assert kernel["per_run"]["steps"] == report["config"]["kernel_steps"] * \
            report["config"]["per_run_runs"]


@pytest.fixture(scope="module")
def table1_module():
    """benchmarks/suite/table1.py, imported as bench.py imports it (its folder first on
    sys.path; the suite's BLAS thread settings undone afterwards)."""
    saved, saved_path = dict(os.environ), list(sys.path)
    sys.path.insert(0, str(BENCH.parent))
    try:
        return importlib.import_module("suite.table1")
    finally:
        os.environ.clear()
        os.environ.update(saved)
        sys.path[:] = saved_path


def test_table1_runs_the_paper_study_at_the_asked_dt(table1_module, tmp_path):
    from resnet_mc.pipeline.study import load_study

    original = load_study(table1_module.PAPER_STUDY)
    path = tmp_path / "table1.toml"
    path.write_text(table1_module.paper_study_at(1e-3, None))
    study = load_study(path)
    assert study.simulation.dt == 1e-3 and original.simulation.dt != 1e-3
    assert study.simulation.t_final == original.simulation.t_final
    assert study.architectures == original.architectures
    # a full pass: every seed of the study; --quick: its first few
    assert table1_module.table1_seeds(study, None) == range(0, 10_000)
    assert table1_module.table1_seeds(study, 4) == range(0, 4)
    path.write_text(table1_module.paper_study_at(1e-3, 0.02))
    assert load_study(path).simulation.t_final == 0.02


def test_runs_as_a_script_from_any_folder(tmp_path):
    """``python benchmarks/bench.py`` finds its ``suite`` package wherever it starts."""
    proc = subprocess.run([sys.executable, str(BENCH), "--help"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert ("--only {kernels,compile,mc,first-batch,scenarios,table1,reads,first-result,jobs,"
            "lanes}") in proc.stdout
    assert "--baseline CHECKOUT" in proc.stdout


def test_baseline_must_be_a_checkout_and_needs_a_section_that_uses_it(bench_import, tmp_path,
                                                                      capsys):
    bench = bench_import("bench")
    assert 'make bench BENCH_ARGS="--baseline ../old"' in bench.__doc__
    with pytest.raises(SystemExit):
        bench.parse_args(["--baseline", str(tmp_path)])
    assert "not a checkout of resnet-mc (no kernels or pipeline folder)" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        bench.parse_args(["--only", "kernels", "--baseline", str(ROOT)])
    assert ("used by the scenarios, first-batch, mc, first-result, jobs, lanes sections: add "
            "one of them to --only" in capsys.readouterr().err)
    args = bench.parse_args(["--only", "scenarios", "--baseline", str(ROOT / "benchmarks" / "..")])
    assert args.baseline == ROOT
    for section in ("first-batch", "mc", "first-result", "jobs", "lanes"):
        assert bench.parse_args(["--only", section, "--baseline", str(ROOT)]).baseline == ROOT


def test_quick_report_opens_with_the_targets(quick_run):
    """Issues 16 and 18: one row per figure with its target and verdict, before any section;
    no baseline in a quick pass, so the before/after rows say what they need."""
    _, markdown, report = quick_run
    found = tables(markdown)
    assert list(found)[0] == "Targets (issues 16 and 18)"
    rows = found["Targets (issues 16 and 18)"]
    assert rows[0] == ["issue", "figure", "target", "verdict", "measured"]
    verdicts = {row[1]: row[3] for row in rows[1:]}
    assert len(verdicts) == len(report["targets"]) == len(rows) - 1
    for figure, verdict in verdicts.items():
        assert verdict in ("met", "not met", "stated") or verdict.startswith("n/a: needs "), \
            (figure, verdict)
    for arch in ("shallow-10", "none"):
        assert verdicts[f"batched kernel, {arch}: after / before"] == "n/a: needs --baseline"
    measured = [v for v in verdicts.values() if not v.startswith("n/a")]
    assert len(measured) == len(verdicts) - 3  # every section ran: only --baseline is missing
    figures = " ".join(verdicts)
    for expected in ("resnet: ms per 10 s run", "% of the f64 peak", "L2 floor",
                     "where a run's time goes", "cold compile",
                     "first call in a process after the first", "Lorenz / random basis",
                     "first batch file", "--jobs 2 / --jobs 1, whole command",
                     "peak PSS, 32 runs / 8 runs"):
        assert expected in figures, expected


def test_quick_report_has_the_scenarios_first_batch_and_memory(quick_run):
    _, markdown, report = quick_run
    found = tables(markdown)
    before_after = markdown.split("## Scenarios: the paper's kernels, before and after")[1]
    assert before_after.split("##")[0].count("needs a checkout of an earlier commit") == 1
    user = section(found, "Scenarios: a user's plant")
    assert user[0][:4] == ["network", "basis µs/step", "Lorenz µs/step", "Lorenz / basis"]
    assert [row[0] for row in user[1:]] == ["resnet"]  # quick: the ResNet only
    assert report["scenarios"]["baseline"] is None and report["scenarios"]["before"] == {}
    first = report["first_batch"]
    assert first["study"] == "studies/smoke.toml" and first["jobs"] == 2
    assert len(first["seconds"]) == 1 and first["seconds"][0] > 0
    assert "## First batch on disk (mc run studies/smoke.toml --jobs 2" in markdown
    memory = section(found, "Peak memory against the number of seeds")
    assert [row[0] for row in memory[1:]] == ["8", "32"]
    assert report["l2"]["buffer_bytes"] == 512_000 and report["l2"]["gbytes_per_s"] > 0


def test_quick_reads_section_times_every_reader_before_and_after_compaction(quick_run):
    """Issue 17: the read times of a synthesised study, before and after compaction."""
    _, markdown, report = quick_run
    reads = report["reads"]
    assert reads["files_after"] < reads["files_before"]
    assert set(reads["before_s"]) == set(reads["after_s"]) and reads["before_s"]
    rows = section(tables(markdown), "Reads of a")
    assert len(rows) == 1 + len(reads["before_s"])
    for row in rows[1:]:
        assert row[0] in reads["before_s"] and row[3].endswith("×"), row


def test_quick_report_has_issue_29s_first_result_jobs_and_lanes(quick_run):
    """Issue 29's sections: the first result's steps, the jobs table (quick: smoke at 32
    runs, which the default runs in mc's own process), the lanes table with the host."""
    _, markdown, report = quick_run
    found = tables(markdown)
    first = section(found, "First result")
    assert first[0] == ["step", "first batch s", "command s", "new cache entries", "target"]
    assert [row[0] for row in first[1:]] == [
        "cold, `--seeds 0:1` (empty cache)", "… then the whole study (63 seeds more)",
        "warm, `--seeds 0:1`, fresh results",
        "a new plant (Lorenz) of cached shapes, `--seeds 0:1`", "… the same batch again",
        "smoke without `--jobs`, warm (median of the repeats)"]
    assert first[2][4] == "0 new entries"  # seeds 0:1 then the rest compile nothing
    assert all(NUMBER.match(cell) for row in first[1:] for cell in row[1:4]), first
    assert set(report["first_result"]["steps"]) == {"cold", "whole", "warm", "new-plant",
                                                    "new-plant-again", "smoke"}
    jobs = section(found, "Jobs")
    assert jobs[0][:5] == ["study", "runs", "--jobs 1 s", "--jobs 2 s", "default s"]
    assert jobs[1][:2] == ["smoke", "32"] and jobs[1][5] == "mc's process"
    assert all(NUMBER.match(cell) for cell in jobs[1][2:5]), jobs[1]
    lanes = section(found, "Lanes")
    assert lanes[0][:2] == ["batched ResNet", "ms/run"]
    assert [row[0] for row in lanes[1:]] == ["L = 32"]  # quick: the default L only
    assert NUMBER.match(lanes[1][1]) and lanes[1][4].endswith(" %")
    assert report["lanes"]["width_bits"] in (128, 256, 512)
    assert "one-thread DGEMM" in markdown and "widest f64 vector" in markdown
