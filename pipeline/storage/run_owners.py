"""Which batch files hold the same run: the vectorised first step of :mod:`.integrity`'s
check that no run is stored twice.

A run is (study hash, architecture, plant seed, seed) (:data:`.integrity.RUN_COLUMNS`);
:func:`shared_runs` numbers the columns file by file, sorts all rows once and reads off the
groups of equal keys, so that only the rare files in such a group are read whole.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pyarrow as pa


def shared_runs(tables: list[pa.Table]) -> tuple[dict[int, set[int]], set[int]]:
    """Which files share a run: file index -> the other files holding one of its runs, and
    the files that hold a run twice themselves."""
    counts = [t.num_rows for t in tables]
    if sum(counts) == 0:
        return {}, set()
    owner = np.repeat(np.arange(len(tables)), counts)
    ids: dict[str, int] = {}  # study hash or architecture -> a number, the same in all files

    def numbered(name: str) -> np.ndarray:
        """The column's strings as numbers, file by file (each file has one or a few)."""
        parts = []
        for table in tables:
            column = table.column(name).combine_chunks()
            if not pa.types.is_dictionary(column.type):
                column = column.dictionary_encode()
            mapping = np.array([ids.setdefault(v, len(ids)) for v in
                                column.dictionary.to_pylist()], dtype=np.int64)
            parts.append(mapping[np.from_dlpack(column.indices)])
        return np.concatenate(parts)

    plant = [t.column("plant_seed") for t in tables]
    codes = [
        numbered("study_hash"),
        numbered("architecture"),
        np.concatenate([_nulls(p) for p in plant]),
        np.concatenate([_filled(p) for p in plant]),
        np.concatenate([np.from_dlpack(t.column("seed").combine_chunks()) for t in tables]),
    ]
    order = np.lexsort(codes[::-1])
    keys = np.stack([c[order].astype(np.int64) for c in codes])
    starts = np.flatnonzero(np.r_[True, np.any(keys[:, 1:] != keys[:, :-1], axis=0)])
    sizes = np.diff(np.r_[starts, len(order)])
    shared: dict[int, set[int]] = defaultdict(set)
    twice: set[int] = set()
    for start, size in zip(starts[sizes > 1], sizes[sizes > 1], strict=True):
        holders = owner[order[start:start + size]].tolist()
        unique = set(holders)
        twice |= {i for i in unique if holders.count(i) > 1}
        for i in unique:
            shared[i] |= unique - {i}
    return {i: others for i, others in shared.items() if others}, twice


def _nulls(column: pa.ChunkedArray) -> np.ndarray:
    import pyarrow.compute as pc

    return np.from_dlpack(pc.cast(column.is_null().combine_chunks(), pa.uint8())).astype(bool)


def _filled(column: pa.ChunkedArray) -> np.ndarray:
    array = column.combine_chunks()
    values = np.frombuffer(array.buffers()[1], np.int64, len(array), array.offset * 8)
    return np.where(_nulls(column), 0, values)
