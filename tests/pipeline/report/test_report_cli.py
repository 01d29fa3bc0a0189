"""``mc report`` and ``mc trace`` end to end: the real CLI, the real Parquet, the files.

The studies are run and reported by the installed ``mc`` in a subprocess (session
fixtures); the other calls go through the same CLI in this process, to save start-ups.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from resnet_mc.pipeline import trace
from resnet_mc.pipeline.report import SUMMARY_METRICS
from resnet_mc.pipeline.report.page.cells import num
from resnet_mc.pipeline.storage import ResultsDir, read_runs
from resnet_mc.pipeline.study import load_study

from .conftest import check_figures, invoke

TABLES = ["table1.md", "table1.csv", "table1.tex", "summary.md", "summary.csv",
          "improvement.csv", "claims.json", "index.md"]
SMOKE_FIGURES = ["fig1-errors", "fig2-weights", "fig3-shallow", "fig5-distributions"]


def _stored(results, name) -> pd.DataFrame:
    frame = read_runs(ResultsDir.of(results, name)).to_pandas()
    frame["architecture"] = frame["architecture"].astype(str)
    return frame


def test_smoke_report_writes_every_file(smoke):
    _, results, done = smoke
    folder = results / "smoke" / "report"
    for name in TABLES:
        assert (folder / name).stat().st_size > 0, name
    check_figures(folder, SMOKE_FIGURES)
    assert not (folder / "fig4-emod.png").exists()  # no e-mod architecture in smoke
    index = (folder / "index.md").read_text()
    for name in TABLES[:-1] + [f"{s}.png" for s in SMOKE_FIGURES]:
        assert f"({name})" in index, name
    assert "study hash" in index and "resnet-mc" in index and "[simulation]" in index
    assert "Table I: smoke" in done.stdout
    assert done.stdout.splitlines()[-1].startswith(f"report: {folder / 'index.html'} (index.md ")
    assert "none" in done.stdout and "Traceback" not in done.stderr


def test_written_tables_equal_the_stored_rows(smoke):
    study_file, results, _ = smoke
    stored = _stored(results, "smoke")
    folder = results / "smoke" / "report"
    written = pd.read_csv(folder / "table1.csv")
    study = load_study(study_file)
    assert list(written["architecture"]) == [a.name for a in study.architectures]
    for rec in written.to_dict("records"):
        runs = stored[stored["architecture"] == rec["architecture"]]
        ok = runs[runs["status"] == "ok"]
        least = ok[ok["cost"] == ok["cost"].min()].sort_values("seed").iloc[0]
        assert rec["seed"] == least["seed"] and rec["runs"] == len(runs)
        for metric in ("cost", "e_rms", "f_tilde_rms", "u_rms", "e_tail_max"):
            assert rec[metric] == least[metric], (rec["architecture"], metric)  # exactly
    markdown = (folder / "table1.md").read_text()
    resnet = written[written["architecture"] == "resnet"].iloc[0]
    assert f"| ResNet | 8 | 0 | {resnet['seed']} | {num(resnet['cost'])} | " \
           f"{num(resnet['e_rms'])} | {num(resnet['f_tilde_rms'])} |" in markdown  # 4 digits
    assert "| None (no network) |" in markdown  # the baseline row

    summary = pd.read_csv(folder / "summary.csv")
    for rec in summary.to_dict("records"):
        runs = stored[stored["architecture"] == rec["architecture"]]
        assert (rec["runs"], rec["diverged"]) == (len(runs), int((runs.status != "ok").sum()))
        for metric in SUMMARY_METRICS:
            values = np.where(runs["status"] == "ok", runs[metric], np.inf)
            assert rec[f"{metric}_min"] == values.min()
            for q in (10, 50, 90):
                assert rec[f"{metric}_p{q}"] == np.percentile(values, q, method="inverted_cdf")


def test_resimulated_best_run_has_the_stored_cost(smoke):
    study_file, results, _ = smoke
    study = load_study(study_file)
    written = pd.read_csv(results / "smoke" / "report" / "table1.csv")
    for rec in written.to_dict("records"):
        tr = trace.resimulate(study, rec["architecture"], int(rec["seed"]), 0)
        assert trace.relative_difference(rec["cost"], float(tr.metrics.cost[0])) <= 1e-12
    index = (results / "smoke" / "report" / "index.md").read_text()
    checks = re.findall(r"^- (\S+), seed \d+.*: (same|relative difference .*)$", index, re.M)
    assert len(checks) == 4 and "MISMATCH" not in index


def test_trace_writes_the_time_series(smoke, tmp_path):
    study_file, results, _ = smoke
    study = load_study(study_file)
    out = tmp_path / "resnet.parquet"
    done = invoke("trace", study_file, "--arch", "resnet", "--seed", "3", "-o", out,
                  "--results", results)
    assert done.returncode == 0 and "equals the stored run" in done.stdout
    table = pq.read_table(out)
    n = study.plant.n
    weights = trace.spread_weight_indices(
        trace.layout_of(study, study.architecture("resnet")).n_weights, 10)
    assert table.column_names == (
        ["t", "e_norm", "f_tilde_norm", "u_norm"] + [f"e_{i}" for i in range(n)]
        + [f"x_{i}" for i in range(n)] + [f"x_d_{i}" for i in range(n)]
        + [f"theta_{k}" for k in weights]
        + [f"u_{i}" for i in range(n)] + [f"v_{i}" for i in range(n)])
    # no input gain: the law's v is the plant's u, and u_norm its norm
    u = table.to_pandas()[[f"u_{i}" for i in range(n)]].to_numpy()
    assert np.array_equal(u, table.to_pandas()[[f"v_{i}" for i in range(n)]].to_numpy())
    assert np.allclose(table.column("u_norm").to_numpy(), np.linalg.norm(u, axis=1))
    assert table.num_rows == study.simulation.n_steps
    frame = table.to_pandas()
    assert frame["t"].iloc[1] == pytest.approx(study.simulation.dt) and frame["t"].iloc[0] == 0
    assert np.allclose(frame["e_norm"], np.linalg.norm(frame[[f"e_{i}" for i in range(n)]],
                                                       axis=1))
    assert np.allclose(frame[[f"e_{i}" for i in range(n)]].to_numpy(),
                       frame[[f"x_{i}" for i in range(n)]].to_numpy()
                       - frame[[f"x_d_{i}" for i in range(n)]].to_numpy())
    assert b"resnet_mc.trace" in pq.read_schema(out).metadata

    sparse = tmp_path / "none.parquet"
    assert invoke("trace", study_file, "--arch", "none", "--seed", "0", "-o", sparse,
                  "--every", "10", "--weights", "all", "--results", results).returncode == 0
    table = pq.read_table(sparse)
    assert table.num_rows == math.ceil(study.simulation.n_steps / 10)
    assert not [c for c in table.column_names if c.startswith("theta_")]
    default = invoke("trace", study_file, "--arch", "shallow-8", "--seed", "1",
                     "--results", results)
    assert (results / "smoke" / "traces" / "shallow-8-seed1.parquet").exists(), default.stdout


@pytest.mark.parametrize("args, message", [
    (["--arch", "resnet50", "--seed", "0"], "no such architecture"),
    (["--arch", "resnet", "--seed", "0", "--plant-seed", "5"], "plant seeds 0..0"),
    (["--arch", "resnet", "--seed", "0", "--weights", "some"], "--weights 'some'"),
])
def test_trace_user_errors(smoke, args, message):
    study_file, results, _ = smoke
    done = invoke("trace", study_file, *args, "--results", results)
    assert done.returncode == 2 and message in done.stderr and "Traceback" not in done.stderr


def test_report_user_errors(smoke, tmp_path):
    study_file, results, _ = smoke
    empty = invoke("report", study_file, "--results", tmp_path / "nothing")
    assert empty.returncode == 2 and "no runs of smoke are stored" in empty.stderr
    changed = tmp_path / "smoke.toml"
    changed.write_text(study_file.read_text().replace("sigma_e = 2.0", "sigma_e = 3.0"))
    refused = invoke("report", changed, "--results", results)
    assert refused.returncode == 2 and "sigma_e" in refused.stderr
    missing = invoke("report", study_file, "--results", results, "--weights-from", "nope")
    assert missing.returncode == 2 and "no study 'nope' is stored" in missing.stderr
    assert "Traceback" not in empty.stderr + refused.stderr + missing.stderr


def test_emod_report_reruns_the_other_studys_best_weights(smoke, emod):
    _, results, _ = smoke
    _, _, done = emod
    folder = results / "smoke-emod" / "report"
    check_figures(folder, ["fig4-emod", "fig5-distributions"])
    smoke_best = pd.read_csv(results / "smoke" / "report" / "table1.csv")
    smoke_seed = int(smoke_best.loc[smoke_best["architecture"] == "resnet", "seed"].iloc[0])
    written = pd.read_csv(folder / "table1.csv")
    assert list(written["selection"]) == ["best J", "smoke's best initial weights"]
    rerun = written.iloc[1]
    assert rerun["seed"] == smoke_seed and rerun["runs"] == 1
    # same weight_init, so that run is the e-mod study's own stored run of that seed
    stored = _stored(results, "smoke-emod").set_index("seed").loc[smoke_seed]
    assert rerun["source"] == "stored" and rerun["cost"] == stored["cost"]
    assert rerun["e_tail_max"] == stored["e_tail_max"]
    index = (folder / "index.md").read_text()
    assert "fig4-emod.png" in index and "MISMATCH" not in index
    assert "resnet*" in done.stdout


def test_report_over_plants_with_diverged_architectures(plants):
    study_file, results, done = plants
    folder = results / "plants" / "report"
    for name in TABLES + ["robustness.md", "robustness.csv", "robustness_spread.csv"]:
        assert (folder / name).stat().st_size > 0, name
    check_figures(folder, SMOKE_FIGURES + ["fig6-robustness"])
    written = pd.read_csv(folder / "table1.csv")
    assert len(written) == 3 * 4 and sorted(set(written["plant_seed"])) == [3, 4, 5]
    stored = _stored(results, "plants")
    for rec in written.to_dict("records"):
        runs = stored[(stored["architecture"] == rec["architecture"])
                      & (stored["plant_seed"] == rec["plant_seed"])]
        if (runs["status"] == "ok").any():
            assert rec["status"] == "best" and rec["cost"] == runs["cost"].min()
        else:  # diverged in every run: no numbers, the median time of divergence
            assert rec["status"] == "all diverged" and math.isnan(rec["cost"])
            assert rec["t_diverged_median"] == runs["t_end"].median()
    assert (written["status"] == "all diverged").sum() >= 4  # none and fully-connected, 3 and 4
    archs = pd.read_csv(folder / "robustness.csv").set_index("architecture")
    assert archs.loc["none", "plants"] == 3 and archs.loc["none", "plants_all_diverged"] == 2
    assert archs.loc["resnet", "plants_all_diverged"] == 0
    table1 = (folder / "table1.md").read_text()
    # the short cell, a link to the page of the longest-lasting run where it has one
    assert re.search(r"\| \[?diverged \(t ≈ [0-9.]+ s\)(\]\(runs/[^)]+\))? \|", table1)
    index = (folder / "index.md").read_text()
    assert "diverged in every run on" in index and "MISMATCH" not in index
    assert "over 3 plant draws" in done.stdout


def test_trace_refuses_a_swept_study(smoke, tmp_path):
    """mc trace of a swept study without --at names no grid point (--at: test_run_pages.py;
    mc report reports a sweep: test_sensitivity.py)."""
    study_file, results, _ = smoke
    swept = tmp_path / "swept.toml"
    text = study_file.read_text().replace('name = "smoke"', 'name = "swept"')
    swept.write_text(text.replace("sigma_e = 2.0\n", "") + "\n[sweep]\nsigma_e = [2.0, 4.0]\n")
    done = invoke("trace", swept, "--arch", "resnet", "--seed", "0", "--results", results)
    assert done.returncode == 2 and "sweeps sigma_e" in done.stderr, done.stderr
