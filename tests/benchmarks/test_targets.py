"""The Targets table of ``make bench`` (benchmarks/suite/targets.py) on made-up figures.

Each figure meets its target, misses it, or is not measured (its section did not run, or no
``--baseline``), and the table says which; the θ̂ streaming floor is the documented
arithmetic; the figures are collected from the sections' results as they come.
"""

from __future__ import annotations

import pytest


@pytest.fixture(scope="module")
def targets(bench_import):
    return bench_import("suite.targets")


@pytest.fixture(scope="module")
def machine(bench_import):
    return bench_import("suite.machine")


def verdicts(targets, figures) -> dict[str, str]:
    return {row.figure: row.verdict for row in targets.target_rows(figures)}


def good_figures(targets, machine, **changes):
    """Figures that meet every target (each test changes some)."""
    values = dict(
        batched_ms_per_run={"resnet": 6.5, "fully-connected": 7.0, "shallow-100": 6.9,
                            "shallow-10": 1.0, "none": 0.5},
        resnet_percent_peak=26.0,
        baseline_ratios={"resnet/batched": 0.7, "resnet/per-run": 1.01,
                         "shallow-10/batched": 0.99, "none/batched": 1.0},
        l2=machine.Bandwidth(512_000, 100.0),
        cold_compile_s={"batched kernel n=10 w=10": 4.0, "batched kernel n=10 w=100": 5.0},
        user_first_call_s={"resnet": 3.0}, user_warm_call_s={"resnet": 0.0004},
        user_ratios={"resnet": 1.2}, first_batch_s=0.9, jobs_speedup=1.85, speedup_runs=1024,
        peak_pss_mb={1024: 420.0, 4096: 450.0},
        resnet_parts_ms={"base": 0.9, "forward": 2.6, "reverse": 3.0, "total": 6.5, "tanh": 1.6},
        resnet_tanh_per_step=100)
    values.update(changes)
    return targets.Figures(**values)


def test_every_target_met(targets, machine):
    rows = targets.target_rows(good_figures(targets, machine))
    assert {row.verdict for row in rows} == {"met", "stated"}
    assert [row.verdict for row in rows].count("stated") == 2  # the L2 floor, the split
    figures = [row.figure for row in rows]
    assert "cold compile: batched kernel n=10 w=100" in figures
    assert "peak PSS of the mc run --jobs 2 tree, 4,096 runs" in figures
    assert "mc run --jobs 2 / --jobs 1, whole command, 1,024 ResNet runs" in figures
    assert {row.issue for row in rows} == {16, 18}


def test_each_target_missed(targets, machine):
    found = verdicts(targets, good_figures(
        targets, machine,
        batched_ms_per_run={"resnet": 7.01, "fully-connected": 9.0, "shallow-100": 9.5},
        resnet_percent_peak=24.9,
        baseline_ratios={"resnet/batched": 1.06, "shallow-10/batched": 1.001,
                         "none/batched": 1.2},
        cold_compile_s={"batched kernel n=10 w=10": 5.01}, user_first_call_s={"resnet": 8.0},
        user_ratios={"resnet": 1.51}, first_batch_s=1.2, jobs_speedup=1.79,
        peak_pss_mb={1024: 400.0, 4096: 501.0}))
    met = [figure for figure, verdict in found.items() if verdict not in ("not met", "stated")]
    assert met == ["peak PSS of the mc run --jobs 2 tree, 1,024 runs"]
    assert found["peak PSS, 4,096 runs / 1,024 runs"] == "not met"  # 1.25×: grows with seeds


def test_figures_not_measured_are_not_invented(targets):
    rows = targets.target_rows(targets.Figures())  # no section ran
    assert all(row.measured == "n/a" and row.verdict.startswith("n/a: needs ") for row in rows)
    by_figure = {row.figure: row.verdict for row in rows}
    assert by_figure["batched kernel, resnet: ms per 10 s run, one core"] == \
        "n/a: needs the kernels section"
    assert by_figure["batched kernel, none: after / before"] == "n/a: needs the scenarios section"
    assert by_figure["mc run studies/smoke.toml --jobs 2: first batch file on disk"] == \
        "n/a: needs the first-batch section"
    # the scenarios section ran without a baseline: the before/after rows ask for one
    found = verdicts(targets, targets.Figures(baseline_ratios=None, user_ratios={"r": 1.0},
                                              user_first_call_s={"r": 1.0},
                                              user_warm_call_s={"r": 0.1}))
    for arch in ("shallow-10", "none"):
        assert found[f"batched kernel, {arch}: after / before"] == "n/a: needs --baseline"
    assert found["the paper's kernels, batched and per-run: worst after / before"] == \
        "n/a: needs --baseline"
    assert found["Lorenz / random basis cost, n = 3, r"] == "met"


def test_streaming_floor_is_two_passes_of_theta_at_the_l2_rate(targets, machine):
    """2 passes × 32 lanes × 2,000 weights × 8 B = 1.024 MB per step; at 100 GB/s that is
    10.24 µs per step of 32 runs, 0.32 µs per run-step, 3.2 ms per 10,000-step run."""
    figures = good_figures(targets, machine, batched_ms_per_run={"resnet": 6.4})
    row = targets.ceiling_row(figures)
    assert row.verdict == "stated"
    assert "= 1.02 MB per step at 100 GB/s" in row.measured
    assert "→ 3.20 ms/run" in row.measured
    assert row.measured.endswith("the kernel 6.40 ms/run = 2.0× the floor")
    assert targets.theta_bytes(32) == 512_000
    without_kernel = targets.ceiling_row(good_figures(targets, machine, batched_ms_per_run={}))
    assert without_kernel.measured.endswith("→ 3.20 ms/run")
    assert targets.ceiling_row(targets.Figures()).verdict == "n/a: needs the L2 measurement"


def test_worst_baseline_ratio_names_its_kernel(targets, machine):
    row = next(r for r in targets.target_rows(good_figures(targets, machine))
               if r.figure.startswith("the paper's kernels"))
    assert row.measured == "1.010× (resnet/per-run, of 4)" and row.verdict == "met"


def test_collect_reads_the_sections_results(targets, machine, bench_import):
    mc, scenarios = bench_import("suite.mc"), bench_import("suite.scenarios")
    first_batch = bench_import("suite.first_batch")
    # The speedup is the whole command's: --jobs 1 wall over --jobs 2 wall, medians.
    one = mc.McResult(1, 1024, 10.0, wall_s=[10.0, 11.0, 9.0], cli_runs_per_s=[100.0],
                      peak_tree_pss_mb=[250.0])
    two = mc.McResult(2, 1024, 10.0, wall_s=[5.2, 5.0, 5.4], cli_runs_per_s=[300.0],
                      peak_tree_pss_mb=[410.0, 430.0, 420.0])
    more = mc.McResult(2, 4096, 10.0, cli_runs_per_s=[200.0], peak_tree_pss_mb=[440.0])
    # A baseline's runs count for its own speedup only, never for this tree's figures.
    old_one = mc.McResult(1, 1024, 10.0, wall_s=[12.0], peak_tree_pss_mb=[999.0],
                          tree="baseline", commit="abc1234")
    old_two = mc.McResult(2, 1024, 10.0, wall_s=[8.0], peak_tree_pss_mb=[999.0],
                          tree="baseline", commit="abc1234")
    scen = scenarios.ScenariosResult(
        20, 1, "1 1 1", baseline="abc1234", before={"none/batched": 2.0},
        after={"none/batched": 1.0},
        user={"first_call_s": {"resnet/user": 13.0, "resnet/basis": 9.0},
              "cached_first_call_s": {"resnet/user": 0.9, "resnet/basis": 0.05},
              "warm_call_s": {"resnet/user": 0.001, "resnet/basis": 0.001},
              "us_per_step": {"resnet/user": 0.6, "resnet/basis": 0.5}})
    first = first_batch.FirstBatchResult("studies/smoke.toml", 2, seconds=[1.3, 1.2, 1.4],
                                         baseline="abc1234", baseline_seconds=[1.9, 2.0])
    figures = targets.Figures.collect(
        kernels=[], peak=machine.Peak("", None, ""), compiled=[], scenarios=scen,
        first_batch=first, mc=[one, two, old_one, old_two], mc_memory=[more], l2=None,
        lanes=32)
    assert figures.jobs_speedup == pytest.approx(10.0 / 5.2) and figures.speedup_runs == 1024
    assert figures.jobs_speedup_baseline == pytest.approx(1.5)
    assert figures.peak_pss_mb == {1024: 430.0, 4096: 440.0}
    assert figures.baseline_ratios == {"none/batched": 0.5}
    assert figures.user_ratios == {"resnet": pytest.approx(1.2)}
    assert figures.user_first_call_s == {"resnet": 13.0}
    assert figures.user_cached_call_s == {"resnet": 0.9}
    assert figures.first_batch_s == 1.3 and figures.first_batch_baseline_s == pytest.approx(1.95)
    assert figures.batched_ms_per_run == {}
    rows = {r.figure: r for r in targets.target_rows(figures)}
    user = rows["a user plant's kernel (resnet, Lorenz): first call in a process after the "
                "first (compile beside)"]
    assert user.verdict == "met" and "13.00 s" in user.measured  # judged by the cached call
    speedup = rows["mc run --jobs 2 / --jobs 1, whole command, 1,024 ResNet runs"]
    assert speedup.measured == "1.92× (baseline 1.50×)" and speedup.verdict == "met"
    first_row = rows["mc run studies/smoke.toml --jobs 2: first batch file on disk"]
    assert first_row.measured == "1.30 s (baseline 1.95 s)" and first_row.verdict == "not met"
    # with the tree's CPU at the first batch, the row gives the floor it sets on these cores
    first.cpu_s = [{"mc": 0.6, "workers": 1.2, "helpers": 0.2}]
    first.cores = 2
    figures = targets.Figures.collect(
        kernels=[], peak=machine.Peak("", None, ""), compiled=[], scenarios=scen,
        first_batch=first, mc=[], mc_memory=[], l2=None, lanes=32)
    assert figures.first_batch_cpu_s == pytest.approx(2.0) and figures.cores == 2
    first_row = {r.figure: r for r in targets.target_rows(figures)}[
        "mc run studies/smoke.toml --jobs 2: first batch file on disk"]
    assert first_row.measured == ("1.30 s (baseline 1.95 s); the tree's CPU by then 2.00 s, "
                                  "1.00 s of 2 cores")


def test_markdown_counts_the_verdicts(targets, machine):
    text = targets.markdown(targets.target_rows(good_figures(
        targets, machine, first_batch_s=None, jobs_speedup=0.5)))
    assert text.startswith("## Targets (issues 16 and 18)")
    assert "| issue | figure" in text
    assert "- 14 met, 1 not met, 1 not measured in this pass." in text  # and 2 stated


def test_compile_is_judged_by_the_first_call_after_mc_warm(targets, machine):
    """Issue 18's "or compiled once per install": the cold compile over 5 s is stated beside
    the first call on the install's cache, which the verdict reads."""
    install = ("mc warm --jobs 2 as make venv runs it (3 kernels of 7 studies)", 31.6)
    rows = {row.figure: row for row in targets.target_rows(good_figures(
        targets, machine, cold_compile_s={"batched kernel n=10 w=10": 9.0,
                                          "batched kernel n=10 w=100": 18.6},
        installed_call_s={"batched kernel n=10 w=10": 0.31,
                          "batched kernel n=10 w=100": 5.2}, install=install))}
    loaded = rows["batched kernel n=10 w=10: first call after mc warm (cold compile beside)"]
    assert loaded.verdict == "met" and loaded.target == "≤ 5 s (or once per install)"
    assert loaded.measured == ("0.31 s (cold compile 9.00 s; mc warm --jobs 2 as make venv "
                               "runs it (3 kernels of 7 studies): 31.6 s once per install)")
    slow = rows["batched kernel n=10 w=100: first call after mc warm (cold compile beside)"]
    assert slow.verdict == "not met"
    assert not any(figure.startswith("cold compile:") for figure in rows)
    # without the install's figures, the cold compile is what is judged
    cold = verdicts(targets, good_figures(targets, machine,
                                          cold_compile_s={"batched kernel n=10 w=10": 9.0}))
    assert cold["cold compile: batched kernel n=10 w=10"] == "not met"


def test_collect_reads_the_compile_section(targets, machine, bench_import):
    compilation = bench_import("suite.compilation")
    result = compilation.CompileResult
    compiled = [result("import resnet_mc.kernels (numba included)", [1.0], [1.0]),
                result("batched kernel n=10 w=10 L=32 (resnet)", [9.0, 8.0, 8.5], [0.4],
                       installed_s=[0.3, 0.5, 0.2]),
                result("per-run kernel (every layout)", [3.0], [0.1], installed_s=[0.1]),
                result("mc warm --jobs 2 as make venv runs it (3 kernels of 7 studies)",
                       [31.6], [1.9]),
                result("whole probe process (interpreter start to exit)", [40.0], [2.0])]
    figures = targets.Figures.collect(
        kernels=[], peak=machine.Peak("", None, ""), compiled=compiled, scenarios=None,
        first_batch=None, mc=[], mc_memory=[], l2=None, lanes=32)
    assert figures.cold_compile_s == {"batched kernel n=10 w=10 L=32 (resnet)": 8.5}
    assert figures.installed_call_s == {"batched kernel n=10 w=10 L=32 (resnet)": 0.3}
    assert figures.install == ("mc warm --jobs 2 as make venv runs it (3 kernels of 7 studies)",
                               31.6)
