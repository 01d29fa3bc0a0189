"""Arrow arrays of a batch's columns, built from numpy buffers.

``pa.array`` consults pyarrow's pandas shim on every call, and that imports pandas: about
0.2 s of ``mc run``'s first batch, which needs no pandas. :func:`column` builds the same
arrays (equal values, types and nulls: tests/pipeline/test_storage_arrays.py) from buffers,
for the column types of :data:`~.schema.SCHEMA`: 64-bit integers and floats, strings,
dictionary-encoded strings (codes in order of first appearance, as ``dictionary_encode``
gives them) and UTC timestamps in microseconds.
"""

from __future__ import annotations

from collections.abc import Sequence
from datetime import UTC, datetime, timedelta
from typing import Any

import numpy as np
import pyarrow as pa

_EPOCH = datetime(1970, 1, 1, tzinfo=UTC)
_MICROSECOND = timedelta(microseconds=1)


def column(values: Any, type_: pa.DataType) -> pa.Array:
    """``values`` (a numpy array or a sequence; None is a null) as an Arrow array of
    ``type_``, as ``pa.array(values, type=type_)`` makes it (and ``.dictionary_encode()``
    of the strings for a dictionary type).

    Raises
    ------
    TypeError
        A type the schema does not use.
    """
    if pa.types.is_dictionary(type_):
        return _dictionary(values, type_)
    if pa.types.is_string(type_):
        return _strings(values)
    if pa.types.is_timestamp(type_):
        return _numbers([None if v is None else (v - _EPOCH) // _MICROSECOND for v in values],
                        type_, np.int64)
    if pa.types.is_int64(type_):
        return _numbers(values, type_, np.int64)
    if pa.types.is_float64(type_):
        return _numbers(values, type_, np.float64)
    raise TypeError(f"column: no buffer layout for {type_}")


def _numbers(values: Any, type_: pa.DataType, dtype: type) -> pa.Array:
    if isinstance(values, np.ndarray):
        data = np.ascontiguousarray(values, dtype=dtype)
        return pa.Array.from_buffers(type_, len(data), [None, pa.py_buffer(data)])
    valid = np.array([v is not None for v in values], dtype=bool)
    data = np.array([0 if v is None else v for v in values], dtype=dtype)
    return pa.Array.from_buffers(type_, len(data), [_validity(valid), pa.py_buffer(data)],
                                 null_count=int(len(valid) - np.count_nonzero(valid)))


def _strings(values: Sequence[str | None]) -> pa.Array:
    valid = np.array([v is not None for v in values], dtype=bool)
    encoded = [b"" if v is None else v.encode() for v in values]
    offsets = np.zeros(len(encoded) + 1, dtype=np.int32)
    np.cumsum([len(e) for e in encoded], out=offsets[1:])
    return pa.Array.from_buffers(pa.string(), len(encoded),
                                 [_validity(valid), pa.py_buffer(offsets),
                                  pa.py_buffer(b"".join(encoded))],
                                 null_count=int(len(valid) - np.count_nonzero(valid)))


def _dictionary(values: Sequence[str], type_: pa.DictionaryType) -> pa.Array:
    if any(v is None for v in values):
        raise TypeError("column: a dictionary column of this schema holds no nulls")
    names = list(dict.fromkeys(values))  # in order of first appearance
    code = {name: i for i, name in enumerate(names)}
    indices = np.array([code[v] for v in values], dtype=np.int32)
    return pa.DictionaryArray.from_arrays(
        pa.Array.from_buffers(type_.index_type, len(indices), [None, pa.py_buffer(indices)]),
        _strings(names))


def _validity(valid: np.ndarray) -> pa.Buffer | None:
    """Arrow's validity bitmap (least significant bit first), or None where all are valid."""
    if valid.all():
        return None
    return pa.py_buffer(np.packbits(valid, bitorder="little"))
