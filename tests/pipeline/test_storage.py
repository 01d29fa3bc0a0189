"""Parquet storage: schema, metadata, atomic files, both readers, manifest and lock."""

from __future__ import annotations

import json
from datetime import UTC, datetime

import duckdb
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from resnet_mc.pipeline import storage
from resnet_mc.pipeline.storage import FILE_SCHEMA, SCHEMA, ResultsDir
from resnet_mc.pipeline.study import PARAMETER_COLUMNS, SWEEPABLE, load_study

EXPECTED_COLUMNS = [
    "study", "architecture", "plant_seed", "seed", "dt", "t_final", "adaptation",
    "sigma_e", "sigma_s", "gamma", "sigma_theta", "gradient_layout", "weight_init", "q", "r",
    "cost", "e_rms", "f_tilde_rms", "u_rms", "e_final", "e_tail_max", "t_end", "status",
    "steps", "wall_s", "study_hash", "version", "created_at",
]


def _columns(study, architecture: str, seeds: list[int]) -> dict:
    size = len(seeds)
    return {
        "study": [study.name] * size, "architecture": [architecture] * size,
        "plant_seed": [3] * size, "seed": seeds, "dt": [1e-3] * size, "t_final": [0.3] * size,
        "adaptation": ["gradient"] * size, "sigma_e": [2.0] * size, "sigma_s": [2.0] * size,
        "gamma": [1.0] * size, "sigma_theta": [0.0] * size,
        "gradient_layout": ["consistent"] * size, "weight_init": [0.05] * size,
        "q": [1.0] * size, "r": [0.01] * size,
        **{k: [float(s) for s in seeds] for k in ("cost", "e_rms", "f_tilde_rms", "u_rms",
                                                  "e_final", "e_tail_max", "t_end")},
        "status": ["ok"] * size, "steps": [300] * size, "wall_s": [0.1] * size,
        "study_hash": [study.hash] * size, "version": ["test"] * size,
        "created_at": [datetime(2024, 1, 1, tzinfo=UTC)] * size,
    }


@pytest.fixture
def folder(tmp_path, tiny):
    """A results folder with two batches of resnet and one of none."""
    study = load_study(tiny)
    results = ResultsDir.of(tmp_path / "results", study.name)
    storage.write_manifest(results, study)
    for arch, seeds in [("resnet", [0, 1, 2]), ("resnet", [3, 4, 5]), ("none", [0, 1])]:
        storage.write_batch(results, arch, storage.make_table(_columns(study, arch, seeds), study))
    return study, results


def test_schema_columns_are_the_issue_list():
    assert SCHEMA.names == EXPECTED_COLUMNS
    assert set(PARAMETER_COLUMNS) <= set(SCHEMA.names)
    assert set(SWEEPABLE) - {"plant_seed"} == set(PARAMETER_COLUMNS)


def test_batch_file_has_schema_and_study_toml(folder):
    study, results = folder
    files = storage.batch_files(results, "resnet")
    assert len(files) == 2 and all(f.parent.name == "architecture=resnet" for f in files)
    assert files[0].name.startswith("part-000000-000002-")
    table = pq.read_table(files[0])
    assert table.schema.equals(FILE_SCHEMA)  # types, ignoring metadata
    assert FILE_SCHEMA.names == [c for c in EXPECTED_COLUMNS if c != "architecture"]
    metadata = pq.read_schema(files[0]).metadata
    assert metadata[storage.META_STUDY_TOML].decode() == study.text
    assert metadata[storage.META_STUDY_HASH].decode() == study.hash
    assert metadata[storage.META_SCHEMA_VERSION].decode() == str(storage.SCHEMA_VERSION)
    assert metadata[storage.META_ARCHITECTURE].decode() == "resnet"


def test_a_batch_of_another_architecture_is_not_written(folder):
    study, results = folder
    table = storage.make_table(_columns(study, "none", [7]), study)
    with pytest.raises(ValueError, match=r"rows of architecture \['none'\] for the folder "
                                         "of resnet"):
        storage.write_batch(results, "resnet", table)


def test_make_table_rejects_wrong_columns(tiny):
    study = load_study(tiny)
    columns = _columns(study, "resnet", [0])
    del columns["e_rms"]
    with pytest.raises(ValueError, match="missing"):
        storage.make_table(columns, study)


def test_pandas_and_duckdb_read_the_dataset(folder):
    _, results = folder
    frame = pd.read_parquet(results.runs)
    assert len(frame) == 8 and set(frame.columns) == set(EXPECTED_COLUMNS)
    assert frame.groupby("architecture", observed=True).size().to_dict() == {"none": 2,
                                                                             "resnet": 6}
    glob = f"{results.runs}/**/*.parquet"
    con = duckdb.connect()
    counts = con.execute(
        f"SELECT architecture, count(*) FROM read_parquet('{glob}', hive_partitioning=true) "
        "GROUP BY architecture ORDER BY architecture").fetchall()
    assert counts == [("none", 2), ("resnet", 6)]
    names = [r[0] for r in con.execute(
        f"DESCRIBE SELECT * FROM read_parquet('{glob}', hive_partitioning=true)").fetchall()]
    # The partition column comes last, as in every hive reader.
    assert names == [*FILE_SCHEMA.names, "architecture"]


def test_half_written_file_is_never_read(folder):
    _, results = folder
    partial = results.partition("resnet") / ".part-000006-000008-deadbeef.tmp"
    partial.write_bytes(b"PAR1 half a file")
    assert len(storage.read_runs(results)) == 8
    assert len(pd.read_parquet(results.runs)) == 8
    glob = f"{results.runs}/**/*.parquet"
    query = f"SELECT count(*) FROM read_parquet('{glob}', hive_partitioning=true)"
    assert duckdb.connect().execute(query).fetchall() == [(8,)]
    assert storage.remove_temporary_files(results) == 1 and not partial.exists()


def test_stored_keys(folder):
    _, results = folder
    assert storage.stored_keys(results) == (
        {("resnet", 3, s) for s in range(6)} | {("none", 3, 0), ("none", 3, 1)})


def test_manifest_guard(tmp_path, folder, tiny):
    study, results = folder
    storage.check_study(results, study)  # same study: fine
    tiny.write_text(tiny.read_text().replace("t_final = 0.3", "t_final = 0.6"))
    changed = load_study(tiny)
    with pytest.raises(storage.StudyChanged, match=r"simulation.t_final: 0.3 -> 0.6"):
        storage.check_study(results, changed)
    moved = storage.move_aside(results)
    assert moved is not None and moved.parent == results.root / "superseded"
    assert (moved / "study.json").exists() and len(list((moved / "runs").rglob("*.parquet"))) == 3
    storage.check_study(results, changed)
    assert storage.read_runs(results).num_rows == 0


def test_runs_without_manifest_are_refused(folder):
    study, results = folder
    results.manifest.unlink()
    with pytest.raises(storage.StudyChanged, match="no study.json"):
        storage.check_study(results, study)


def test_lock_is_exclusive(folder):
    _, results = folder
    with storage.lock(results):
        with pytest.raises(storage.StorageError, match="another mc run"):
            with storage.lock(results):
                pass
    with storage.lock(results):
        pass


def test_read_runs_of_empty_folder(tmp_path):
    table = storage.read_runs(ResultsDir.of(tmp_path, "nothing"))
    assert table.num_rows == 0 and table.schema.names == EXPECTED_COLUMNS
    assert isinstance(table, pa.Table)


@pytest.mark.parametrize("old", [1, 2, 3])
def test_folder_of_another_schema_version_is_refused(folder, old):
    """A manifest without ``schema`` is version 1 (before the setting columns); version 2
    drew plant and weights from one stream per seed; version 3 stored the architecture in
    the files too."""
    study, results = folder
    manifest = json.loads(results.manifest.read_text())
    if old == 1:
        del manifest["schema"]
    else:
        manifest["schema"] = old
    results.manifest.write_text(json.dumps(manifest))
    with pytest.raises(storage.SchemaChanged, match=rf"results schema version {old}; .* writes "
                                                     r"version 4: .*the partition folder "
                                                     r"architecture=<name> only.*--force-new"):
        storage.check_study(results, study)


def test_batch_file_of_another_schema_version_is_not_read(folder):
    study, results = folder
    [path, *_] = storage.batch_files(results, "resnet")
    table = pq.read_table(path)
    old = table.drop_columns(["sigma_e", "weight_init"]).replace_schema_metadata(
        {k: v for k, v in table.schema.metadata.items() if k != storage.META_SCHEMA_VERSION})
    pq.write_table(old, path)
    with pytest.raises(storage.SchemaChanged, match=r"written with results schema version 1"):
        storage.read_runs(results)
