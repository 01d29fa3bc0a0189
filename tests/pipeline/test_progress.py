"""``progress.study_status`` (what ``mc status`` prints) against a plain count of the stored
rows, on runs written with the real writer (no simulation, so it takes well under a second).
"""

from __future__ import annotations

from collections import Counter
from datetime import UTC, datetime
from itertools import product
from pathlib import Path

from resnet_mc.pipeline import progress, storage
from resnet_mc.pipeline.storage import ResultsDir
from resnet_mc.pipeline.study import load_study

from .conftest import TINY_STUDY

#: The tiny study (6 seeds, 3 architectures) at two values of sigma_e.
SWEPT_TINY = TINY_STUDY.replace("sigma_e = 2.0\n", "").replace(
    "[monte_carlo]", "[sweep]\nsigma_e = [2.0, 4.0]\n\n[monte_carlo]")

#: The stored batch files: (sigma_e, architecture, seeds, status of each run). Files of one
#: architecture and grid point hold different seeds; shallow-4 at 4.0 has no runs.
BATCHES = [
    (2.0, "resnet", [0, 1, 2], ["ok", "diverged", "ok"]),
    (2.0, "resnet", [3, 4, 5], ["ok", "ok", "ok"]),
    (2.0, "none", [0, 1], ["diverged", "diverged"]),
    (2.0, "shallow-4", [1], ["ok"]),
    (4.0, "resnet", [4], ["ok"]),
    (4.0, "none", [0, 5], ["diverged", "ok"]),
]


def store_swept_tiny(folder: Path) -> tuple[Path, Path]:
    """Write the swept tiny study to ``folder`` and store :data:`BATCHES` under
    ``folder/results``; returns the study file and the results root."""
    path = folder / "swept-tiny.toml"
    path.write_text(SWEPT_TINY)
    study = load_study(path)
    results = ResultsDir.of(folder / "results", study.name)
    storage.write_manifest(results, study)
    for sigma_e, arch, seeds, statuses in BATCHES:
        point = study.point({"sigma_e": sigma_e}).study
        size = len(seeds)
        columns = {
            "study": [study.name] * size, "architecture": [arch] * size,
            "plant_seed": [3] * size, "seed": seeds, "dt": [1e-3] * size,
            "t_final": [0.3] * size, "adaptation": ["gradient"] * size,
            "sigma_e": [sigma_e] * size, "sigma_s": [2.0] * size, "gamma": [1.0] * size,
            "sigma_theta": [0.0] * size, "gradient_layout": ["consistent"] * size,
            "weight_init": [0.05] * size, "q": [1.0] * size, "r": [0.01] * size,
            **{k: [float(s) for s in seeds] for k in ("cost", "e_rms", "f_tilde_rms", "u_rms",
                                                      "e_final", "e_tail_max", "t_end")},
            "status": statuses, "steps": [300] * size, "wall_s": [0.1] * size,
            "study_hash": [point.hash] * size, "version": ["test"] * size,
            "created_at": [datetime(2024, 1, 1, tzinfo=UTC)] * size,
        }
        storage.write_batch(results, arch, storage.make_table(columns, point))
    return path, folder / "results"


def test_counts_are_those_of_the_stored_rows(tmp_path):
    path, results = store_swept_tiny(tmp_path)
    study = load_study(path)
    folder = ResultsDir.of(results, study.name)
    rows = storage.read_runs(folder).to_pylist()
    done = Counter((r["sigma_e"], r["architecture"]) for r in rows)
    diverged = Counter((r["sigma_e"], r["architecture"]) for r in rows
                       if r["status"] == "diverged")
    counts = progress.study_status(study, folder)
    cells = [(dict(c.grid_point)["sigma_e"], c.architecture) for c in counts]
    assert cells == list(product([2.0, 4.0], ["resnet", "shallow-4", "none"]))
    assert [(c.done, c.diverged, c.missing, c.total) for c in counts] == [
        (done[cell], diverged[cell], 6 - done[cell], 6) for cell in cells]
    assert [(c.done, c.diverged) for c in counts] == [(6, 1), (1, 0), (2, 2),
                                                      (1, 0), (0, 0), (2, 1)]


def test_a_study_never_run_has_every_run_missing(tmp_path):
    path = tmp_path / "swept-tiny.toml"
    path.write_text(SWEPT_TINY)
    study = load_study(path)
    counts = progress.study_status(study, ResultsDir.of(tmp_path / "results", study.name))
    assert [(c.done, c.diverged, c.missing, c.total) for c in counts] == [(0, 0, 6, 6)] * 6
