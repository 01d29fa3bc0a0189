"""Batch columns from buffers (:mod:`resnet_mc.pipeline.storage.arrays`): equal to what
``pa.array`` makes of the same values, and ``mc run`` of a new study without pandas."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from resnet_mc.pipeline.storage import SCHEMA
from resnet_mc.pipeline.storage.arrays import column

from .conftest import loaded_by_mc

ROOT = Path(__file__).resolve().parents[2]
WHEN = datetime(2026, 12, 22, 11, 59, 58, 123456, tzinfo=UTC)

CASES = {
    "float64 array": (np.array([0.5, -0.0, np.nan, np.inf, 1e-310]), pa.float64()),
    "float64 list with a null": ([1.5, None, 2.0], pa.float64()),
    "int64 array": (np.array([0, -3, 2**62], dtype=np.int64), pa.int64()),
    "int64 list of nulls": ([None, None], pa.int64()),
    "int64 list": ([7, 7, 7], pa.int64()),
    "strings": (["ok", "diverged", "", "ok"], pa.string()),
    "strings, not ASCII, a null": (["σ_e → ∞", None, "θ̂"], pa.string()),
    "no strings": ([], pa.string()),
    "dictionary": (["resnet", "none", "resnet", "shallow-8", "none"],
                   pa.dictionary(pa.int32(), pa.string())),
    "dictionary, one name": (["ResNet θ̂"] * 3, pa.dictionary(pa.int32(), pa.string())),
    "timestamps": ([WHEN, WHEN + timedelta(microseconds=1), WHEN - timedelta(days=20000)],
                   pa.timestamp("us", tz="UTC")),
}


def _expected(values, type_: pa.DataType) -> pa.Array:
    """What the batch table held before: pa.array, dictionary-encoded for a dictionary."""
    if pa.types.is_dictionary(type_):
        return pa.array(values, type=pa.string()).dictionary_encode()
    return pa.array(values, type=type_)


@pytest.mark.parametrize("name", list(CASES))
def test_a_column_is_what_pa_array_makes_of_it(name):
    values, type_ = CASES[name]
    built = column(values, type_)
    expected = _expected(values, type_)
    built.validate(full=True)
    assert built.type == expected.type and built.null_count == expected.null_count
    if isinstance(values, np.ndarray):  # no nulls; NaN is a value (and NaN != NaN): bits
        width = values.dtype.itemsize * len(values)
        assert built.buffers()[1].to_pybytes()[:width] == \
            expected.buffers()[1].to_pybytes()[:width]
    else:
        assert built.equals(expected), (built, expected)
    if pa.types.is_dictionary(type_):  # codes in order of first appearance, like Arrow's
        assert built.indices.equals(expected.indices)
        assert built.dictionary.equals(expected.dictionary)


def test_every_column_type_of_the_schema_has_a_layout():
    for field in SCHEMA:
        empty = column([], field.type)
        assert len(empty) == 0 and empty.type == field.type
    with pytest.raises(TypeError, match="no buffer layout"):
        column([1], pa.int32())


def test_mc_run_of_a_new_study_never_imports_pandas(tmp_path):
    # pa.array and an empty table's construction import pandas: ≈ 0.2 s of the first batch
    assert loaded_by_mc(["pandas"], "run", ROOT / "studies" / "smoke.toml",
                        "--results", tmp_path, "--quiet") == (0, [])
