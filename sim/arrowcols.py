"""Numeric columns between numpy and Arrow without pyarrow's pandas shim.

pyarrow's own conversions (``pa.array(ndarray)``, ``Array.to_numpy``) import pandas whenever it is
installed (about 0.2 s of ``rssbench filter``'s start-up, issue 18), although a numeric
column needs none of it. These two go through the column's buffer instead (DLPack one way, the
data buffer the other) and give the same arrays; anything else falls back to pyarrow's conversion.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa


def column_float64(col: pa.ChunkedArray | pa.Array) -> np.ndarray:
    """``col.to_numpy(zero_copy_only=False).astype(np.float64)``: a new float64 array, nulls NaN."""
    chunks = col.chunks if isinstance(col, pa.ChunkedArray) else [col]
    numeric = pa.types.is_integer(col.type) or pa.types.is_floating(col.type)
    if numeric and col.null_count == 0:
        try:
            parts = [np.from_dlpack(c) for c in chunks if len(c)]
        except (BufferError, TypeError, ValueError, pa.ArrowException):
            pass  # a type DLPack does not carry: pyarrow's conversion below
        else:
            if not parts:
                return np.empty(0)
            return np.concatenate(parts).astype(np.float64, copy=False)
    return col.to_numpy(zero_copy_only=False).astype(np.float64)


def arrow_array(values: np.ndarray) -> pa.Array:
    """``pa.array(values)`` for a 1-d numeric numpy column (NaN stays a value, as there)."""
    a = np.ascontiguousarray(values)
    if a.ndim != 1 or a.dtype.kind not in "fiu":
        return pa.array(values)
    return pa.Array.from_buffers(pa.from_numpy_dtype(a.dtype), len(a), [None, pa.py_buffer(a)])
