"""Stream files: the CSV interchange format of ARCHITECTURE.md, and Parquet with the same columns.

Columns: ``t_s`` and ``ax_mps2, ay_mps2, az_mps2`` (required); ``mx_nT, my_nT, mz_nT``,
``wx_rps, wy_rps, wz_rps``, ``rpm`` (optional, all or none of each triple); truth where known:
``true_inc_deg, true_azi_deg, true_tf_deg`` and optionally ``true_q0 .. true_q3``. Empty cells and
NaN in sensor columns are dropouts (the filters predict through them and flag them); infinite
values, non-numeric text, missing required columns and non-increasing time are errors naming
the file, the column, the row and the value.

Empty lines before a CSV header are skipped (as Arrow does); a line of blanks only there (spaces,
tabs) is no header: ``FILE: line 1: '   ' is whitespace only, expected a header row (t_s, ...)``.

In a CSV or Parquet file every ``true_*`` column is truth and is read as numbers (float64, whatever
its first block looks like; a Parquet column of integers converted). Text in one (a truth angle
or an extra such as ``true_md_m``) is an error, worded as for a sensor column: ``FILE: column
true_inc_deg, row 3: 'high' is not a number`` (the file, the column, the row, the value, and that
a number was expected; a Parquet column of another type, ``FILE: column true_md_m: type bool,
expected numbers``); the column is not dropped without a word. Any other column outside the
interchange format is a truth extra (beside the truth angles) where Arrow reads it as floats, and
is otherwise left out. A read of the sensor columns only (``iter_stream(...,
columns=SENSOR_COLUMNS)``, what ``rssbench filter`` reads) neither parses nor checks the truth.
"""

from __future__ import annotations

import contextlib
import csv
import itertools
import math
import os
import queue
import re
import threading
from collections.abc import Collection, Iterator
from pathlib import Path
from typing import Generic, TypeVar

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from rssbench.errors import InputError
from rssbench.sim.arrowcols import column_float64
from rssbench.sim.atomic import partial_path
from rssbench.sim.site import GRAVITY_RANGE_MPS2
from rssbench.sim.stream import RANGE_KEYS, SensorStream, Truth, first_non_increasing, range_expected

ACCEL = ("ax_mps2", "ay_mps2", "az_mps2")
MAG = ("mx_nT", "my_nT", "mz_nT")
GYRO = ("wx_rps", "wy_rps", "wz_rps")
TRUTH_ANGLES = ("true_inc_deg", "true_azi_deg", "true_tf_deg")
TRUTH_Q = ("true_q0", "true_q1", "true_q2", "true_q3")
#: the columns of the interchange format itself (every other column is a truth extra)
INTERCHANGE = frozenset({"t_s", "rpm", *ACCEL, *MAG, *GYRO, *TRUTH_ANGLES, *TRUTH_Q})

T = TypeVar("T")


def _format(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix in (".csv", ".txt"):
        return "csv"
    if suffix in (".parquet", ".pq"):
        return "parquet"
    raise InputError(f"{path}: unknown stream file type {suffix!r}, expected .csv or .parquet")


def _check_stream_file(path: Path) -> None:
    """An existing, non-empty file, or the one-line error that says which it is not."""
    if not path.exists():
        raise InputError(f"{path}: no such file")
    if not path.is_file():
        raise InputError(f"{path}: not a file, expected a stream file")
    if path.stat().st_size == 0:
        raise InputError(f"{path}: empty file, expected a header row and samples")


def count_rows(path: str | Path) -> int:
    """Samples in a stream file without reading them: a Parquet file's footer, or a CSV file's
    line count (read in 16 MiB blocks) less its header. What a command checks against a filter's
    ``max_rows`` before it loads the whole file."""
    path = Path(path)
    _check_stream_file(path)
    if _format(path) == "parquet":
        try:
            with pq.ParquetFile(path) as pf:
                return int(pf.metadata.num_rows)
        except (pa.ArrowException, OSError) as exc:
            raise InputError(f"{path}: cannot parse: {_first_line(exc)}") from None
    lines, last = 0, b"\n"
    with path.open("rb") as f:
        while block := f.read(1 << 24):
            lines += block.count(b"\n")
            last = block[-1:]
    return max(lines + (last != b"\n") - 1, 0)


_BAD_CELL = re.compile(r"In CSV column #(\d+): CSV conversion error to double: invalid value '(.*)'")
#: the line number Arrow's serial CSV reader puts in its messages (the threaded one gives none)
_ARROW_ROW = re.compile(r"\bRow #(\d+): ")


def _first_line(exc: BaseException) -> str:
    """An error's first line (its type's name where it says nothing)."""
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0]


def _arrow_message(exc: BaseException) -> str:
    """The first line of an Arrow error, as the threaded CSV reader words it (no "Row #N: ";
    the errors name the row themselves)."""
    return _ARROW_ROW.sub("", _first_line(exc), count=1)


def _is_number(cell: str) -> bool:
    """Whether Python reads ``cell`` as a float."""
    try:
        float(cell)
    except ValueError:
        return False
    return True


def _raise_bad_cell(path: Path, exc: Exception) -> None:
    """Arrow's "In CSV column #K: ... invalid value 'X'" as the one-line error the one-shot
    reader gives (``column NAME, row N: 'X' is not a number``): the column from its index, the
    row by scanning the file for the first cell of that column that is not a number, or is the
    value Arrow names (Python reads some that Arrow does not: ``1_000``) (the error path only).
    Returns (does nothing) for any other error."""
    m = _BAD_CELL.search(_arrow_message(exc))
    if m is None or path.suffix.lower() not in (".csv", ".txt"):
        return
    col, value = int(m.group(1)), m.group(2)
    nulls = set(pacsv.ConvertOptions().null_values)  # what Arrow reads as missing, not as bad
    with open(path, newline="", encoding="utf-8", errors="replace") as f:
        reader = csv.reader(f)
        names = next(reader, [])
        for row, cells in enumerate(reader, start=1):
            if col >= len(cells) or cells[col] in nulls:
                continue
            if cells[col] == value or not _is_number(cells[col]):
                name = names[col] if col < len(names) else f"#{col}"
                bad = cells[col][:40]
                raise InputError(f"{path}: column {name}, row {row}: {bad!r} is not a number") from None


_BAD_WIDTH = re.compile(r"Expected (\d+) columns, got (\d+): ?(.*)")


def _serial_width_error(path: Path) -> str | None:
    """The message of Arrow's serial CSV reader for the file's first row of the wrong width
    (``Row #N: Expected K columns, got M: TEXT``), found by parsing the file again in constant
    memory without converting its cells (so no other error comes first); None if it finds none.
    The error path only: the threaded reader's message carries no row number."""
    try:
        names = _csv_names(path)
        first = names[0]
        convert = pacsv.ConvertOptions(
            include_columns=[first], column_types={first: pa.string()}, check_utf8=False
        )
        serial = pacsv.ReadOptions(use_threads=False)
        with (
            pa.OSFile(os.fspath(path)) as source,
            pacsv.open_csv(source, read_options=serial, convert_options=convert) as reader,
        ):
            for _ in reader:
                pass
    except pa.ArrowInvalid as exc:
        message = _first_line(exc)
        if _BAD_WIDTH.search(message) and _ARROW_ROW.search(message):
            return message
    except (pa.ArrowException, OSError, IndexError):
        pass
    return None


def _raise_bad_width(path: Path, exc: Exception) -> None:
    """Arrow's "Expected K columns, got M: TEXT" (a row cut short, or with extra fields) as a
    one-line error naming the row (counted as the other row errors count it: the first sample
    is row 1), its number of fields and the header's: ``FILE: row N: M fields, expected K (the
    header's columns): 'TEXT'``. The row is Arrow's own count (its serial reader's ``Row #``:
    the header is record 1, empty lines are not counted, a quoted line break stays in its row),
    taken from the message, else by parsing the file again (the error path only). Returns (does
    nothing) for any other error."""
    message = _first_line(exc)
    if _BAD_WIDTH.search(message) is None or path.suffix.lower() not in (".csv", ".txt"):
        return
    if _ARROW_ROW.search(message) is None:
        message = _serial_width_error(path) or message
    row, width = _ARROW_ROW.search(message), _BAD_WIDTH.search(message)
    if row is None or width is None:
        return
    expected, got, text = width.group(1), width.group(2), width.group(3).removesuffix(" ...")
    shown = repr(text[:40]) + ("..." if len(text) > 40 or width.group(3).endswith(" ...") else "")
    number = int(row.group(1)) - 1  # Arrow's record 1 is the header
    raise InputError(
        f"{path}: row {number}: {got} fields, expected {expected} (the header's columns): {shown}"
    ) from None


#: how far into a CSV file :func:`_csv_names` looks for the end of the header, and the most line
#: ends it tries there (a quoted name with a line break, empty lines before the header)
HEADER_BYTES = 1 << 20
HEADER_TRIES = 16


def _csv_names(path: Path) -> list[str]:
    """The column names of a CSV file as Arrow's reader of the file gives them, parsed from the
    header's own bytes: the file up to its first line end, or up to a later one where Arrow finds
    no complete row before it (empty lines first, a line break in a quoted name). Where none of
    the first :data:`HEADER_TRIES` line ends in the first :data:`HEADER_BYTES` closes the header,
    the names of Arrow's reader of the file itself (which parses its first block for them).

    Raises what Arrow raises for a header it cannot read (the errors of :func:`_read_table`).
    """
    serial = pacsv.ReadOptions(use_threads=False)
    with pa.OSFile(os.fspath(path)) as source:  # Arrow's open: its errors, as the reader's were
        head = source.read(HEADER_BYTES)
    ends = (m.end() for m in re.finditer(rb"\r\n?|\n", head))
    for end in itertools.islice(ends, HEADER_TRIES):
        try:
            with pacsv.open_csv(pa.BufferReader(head[:end]), read_options=serial) as reader:
                return reader.schema.names
        except pa.ArrowInvalid as exc:
            if "Empty CSV file or block" not in str(exc):  # no complete row yet: the next line end
                raise
    with pa.OSFile(os.fspath(path)) as source, pacsv.open_csv(source, read_options=serial) as reader:
        return reader.schema.names


def _check_header(path: Path, names: list[str]) -> None:
    """Refuse a CSV header line of blanks only (spaces, tabs; commas between them): Arrow skips
    empty lines before the header but takes such a line for a header of blank names, and the
    real header then fails as a row of the wrong width. The one-line error names the line (empty
    lines before it counted) and that a header row was expected."""
    if any(name.strip() for name in names):
        return
    with path.open("rb") as f:
        head = f.read(HEADER_BYTES)
    head = head.removeprefix(b"\xef\xbb\xbf")  # a byte order mark (Arrow drops it)
    for number, line in enumerate(re.split(rb"\r\n?|\n", head), start=1):
        if line:
            text = line.decode("utf-8", errors="replace")[:40]
            what = "is whitespace only" if not line.strip() else "has only blank names"
            raise InputError(
                f"{path}: line {number}: {text!r} {what}, expected a header row (t_s, ax_mps2, ...)"
            )


def _number_columns(names: Collection[str]) -> dict[str, pa.DataType]:
    """The CSV columns read as float64 whatever their first block looks like: the interchange
    columns and every truth column (``true_*``). Arrow guesses a column's type from the file's
    first block, so a truth column whose first block holds only whole numbers (a hole azimuth of
    exactly 84, a weight on bit of 1000 N) became int64: a later fraction was then a parse error,
    and a whole-number truth column was dropped from the stream. A ``true_*`` column of text is
    therefore refused (the one-line error of :func:`_raise_bad_cell`), as a text truth angle
    always was: a truth column is numbers, and one that is not is a mistake worth hearing of."""
    return {n: pa.float64() for n in names if n in INTERCHANGE or n.startswith("true_")}


def _read_table(path: Path) -> pa.Table:
    _check_stream_file(path)
    try:
        if _format(path) == "csv":
            names = _csv_names(path)
            _check_header(path, names)
            options = pacsv.ConvertOptions(column_types=_number_columns(names))
            # a file of ours: read_csv of a path closes it on Arrow's I/O thread, after it returns
            with pa.OSFile(os.fspath(path)) as source:
                table = pacsv.read_csv(source, convert_options=options)
        else:
            table = pq.read_table(path)  # of the path: its errors name the file
    except (pa.ArrowException, OSError, UnicodeDecodeError) as exc:
        _raise_bad_cell(path, exc)  # a text cell in a number column: its column and row
        _raise_bad_width(path, exc)  # a row of the wrong width: its row
        raise InputError(f"{path}: cannot parse: {_first_line(exc)}") from None
    names = table.column_names
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError(f"{path}: column {dup[0]} appears {names.count(dup[0])} times, expected once")
    return table


def _column(path: Path, table: pa.Table, name: str, row0: int = 0) -> np.ndarray:
    """Column ``name`` as float64; ``row0`` is the file row of the table's first row (chunks)."""
    col = _numeric(path, table, name, row0)
    arr = column_float64(col)  # col.to_numpy(zero_copy_only=False).astype(np.float64), without pandas
    inf = np.flatnonzero(np.isinf(arr))
    if inf.size:
        raise InputError(
            f"{path}: column {name}, row {row0 + inf[0] + 1}: {float(arr[inf[0]])!r}, "
            "expected a finite number"
        )
    return arr


def _numeric(path: Path, table: pa.Table, name: str, row0: int = 0) -> pa.ChunkedArray:
    """Column ``name``, refused in one line unless numbers (floats, integers, or all null): the
    first cell that is not a number (its row and value), else its type."""
    col = table.column(name)
    if not (pa.types.is_floating(col.type) or pa.types.is_integer(col.type) or pa.types.is_null(col.type)):
        values = col.to_pylist()
        for row, v in enumerate(values):
            try:
                float(v)
            except (TypeError, ValueError):
                if v not in (None, ""):
                    raise InputError(
                        f"{path}: column {name}, row {row0 + row + 1}: {v!r} is not a number"
                    ) from None
        raise InputError(f"{path}: column {name}: type {col.type}, expected numbers")
    return col


def _header_hint(names: list[str], missing: str) -> str:
    """Why a column the header seems to hold is missing, for the error (``""``: no clue): names
    with blanks around them (``t_s, ax_mps2``: a ``", "`` separator), or a header that is one
    field holding ``;`` or a tab (a file separated by those, not by commas)."""
    spaced = [n for n in names if n != n.strip()]
    if spaced:
        shown = next((n for n in spaced if n.strip() == missing), spaced[0])
        return f" (the header's names have spaces around them: {shown!r})"
    if len(names) == 1:
        for sep, what in ((";", "';'"), ("\t", "tab")):
            if sep in names[0]:
                return f" (the header is one field: a {what}-separated file? expected ',')"
    return ""


def _triple(
    path: Path,
    table: pa.Table,
    names: tuple[str, ...],
    required: bool,
    row0: int = 0,
    header: list[str] | None = None,
) -> np.ndarray | None:
    """Three columns as rows of floats, None where the file has none of them (and they are not
    ``required``). ``header``: the file's column names where ``table`` holds only some of them
    (for the hint of :func:`_header_hint`)."""
    present = [n for n in names if n in table.column_names]
    if not present and not required:
        return None
    missing = [n for n in names if n not in table.column_names]
    if missing:
        raise InputError(
            f"{path}: missing column {missing[0]}, expected {', '.join(names)}"
            + (" (required)" if required else " (all or none)")
            + _header_hint(table.column_names if header is None else header, missing[0])
        )
    return np.column_stack([_column(path, table, n, row0) for n in names])


#: what a stream file without a sample is, by its format (a Parquet file has no header row)
_NO_SAMPLES = {
    "csv": "no samples after the header row",
    "parquet": "no samples (0 rows), expected at least one row",
}


def read_stream(path: str | Path) -> SensorStream:
    """Read a CSV or Parquet stream file into a :class:`SensorStream`."""
    path = Path(path)
    table = _read_table(path)
    if table.num_rows == 0:
        raise InputError(f"{path}: {_NO_SAMPLES[_format(path)]}")
    return _stream_from_table(path, table, _file_meta(path, table.schema))


def _stream_from_table(
    path: Path,
    table: pa.Table,
    meta: dict,
    row0: int = 0,
    t_before: float | None = None,
    header: list[str] | None = None,
) -> SensorStream:
    """The stream of rows ``row0 ...`` of ``path`` (``t_before``: the time of the row before;
    ``header``: the file's column names, where ``table`` holds only those read)."""
    if "t_s" not in table.column_names:
        raise InputError(
            f"{path}: missing column t_s, expected t_s, {', '.join(ACCEL)} (required)"
            + _header_hint(table.column_names if header is None else header, "t_s")
        )
    t = _column(path, table, "t_s", row0)
    nan_t = np.flatnonzero(np.isnan(t))
    if nan_t.size:
        raise InputError(f"{path}: column t_s, row {row0 + nan_t[0] + 1}: empty or NaN, expected a time")
    i = first_non_increasing(t if t_before is None else np.concatenate([[t_before], t]))
    if i is not None:
        k = i if t_before is None else i - 1  # index in t of the offending row
        before = float(t[k - 1]) if k > 0 else float(t_before)
        raise InputError(
            f"{path}: column t_s, row {row0 + k + 1}: {float(t[k])!r} after {before!r}, "
            "expected strictly increasing time"
        )
    accel = _triple(path, table, ACCEL, required=True, row0=row0, header=header)
    mag = _triple(path, table, MAG, required=False, row0=row0)
    gyro = _triple(path, table, GYRO, required=False, row0=row0)
    rpm = _column(path, table, "rpm", row0) if "rpm" in table.column_names else None
    truth = None
    # Every true_* column is truth and numbers, as the CSV reader's column types make it: a
    # Parquet one of integers is read as floats, one of text refused (not left out without a word)
    truth_extras = [n for n in table.column_names if n.startswith("true_") and n not in INTERCHANGE]
    angles = _triple(path, table, TRUTH_ANGLES, required=False, row0=row0)
    if angles is None:
        for name in truth_extras:  # no truth to keep them in: only the type is checked (as in CSV)
            _numeric(path, table, name, row0)
    else:
        q = _triple(path, table, TRUTH_Q, required=False, row0=row0)
        if q is None:
            from scipy.spatial.transform import Rotation

            q = Rotation.from_euler("ZYZ", np.deg2rad(angles[:, [1, 0, 2]])).as_quat(scalar_first=True)
        rad = np.deg2rad(angles)
        extra = {
            name: _column(path, table, name, row0)
            for name in table.column_names
            if name in truth_extras
            or (name not in INTERCHANGE and pa.types.is_floating(table.schema.field(name).type))
        }
        truth = Truth(q_nb=q, inc_rad=rad[:, 0], azi_rad=rad[:, 1], tf_rad=rad[:, 2], extra=extra)
    return SensorStream(t_s=t, accel_mps2=accel, mag_nT=mag, gyro_rps=gyro, rpm=rpm, truth=truth, meta=meta)


#: the numbers of a stream's metadata that the filters read, and the range a real one lies in
#: (gravity: the one range of ``--gravity`` and a sidecar's ``[site] g_mps2``); a full scale
#: (``*_range_*``) may also be three numbers, the x, y and z axes' (tool axes), each above 0
META_LIMITS: dict[str, tuple[float, float]] = {
    "dt_s": (1e-6, 3600.0),
    "sample_rate_hz": (1e-3, 1e6),
    "g_mps2": GRAVITY_RANGE_MPS2,
    "latitude_deg": (-90.0, 90.0),
    "longitude_deg": (-180.0, 360.0),
    "declination_deg": (-180.0, 180.0),
    "total_field_nT": (1000.0, 100000.0),
    "dip_deg": (-90.0, 90.0),
    "radial_offset_m": (-1.0, 1.0),
    "sensor_delay_s": (-1.0, 1.0),
    "mag_delay_s": (-1.0, 1.0),
    "gyro_delay_s": (-1.0, 1.0),
    "accel_range_mps2": (0.0, 1e6),
    "mag_range_nT": (0.0, 1e9),
    "gyro_range_rps": (0.0, 1e5),
    "accel_bias_mps2": (0.0, 10.0),
    "mag_bias_nT": (0.0, 1.0e5),
    "mag_noise_nT": (0.0, 1.0e5),
}


#: the metadata keys that are a sensor's full scale
RANGE_META_KEYS = frozenset(RANGE_KEYS.values())


def _file_meta(path: Path, schema: pa.Schema) -> dict:
    """The stream meta of a file: its source, and the ``rssbench`` schema metadata of Parquet."""
    meta = {"source": str(path)}
    if schema.metadata and b"rssbench" in schema.metadata:
        import json

        try:
            extra = json.loads(schema.metadata[b"rssbench"])
        except ValueError:
            raise InputError(f"{path}: schema metadata 'rssbench' is not JSON") from None
        if not isinstance(extra, dict):
            kind = type(extra).__name__
            raise InputError(f"{path}: schema metadata 'rssbench' is a JSON {kind}, expected an object")
        for key, (lo, hi) in META_LIMITS.items():
            value = extra.get(key)
            if value is None:
                continue
            if key in RANGE_META_KEYS:  # a full scale: one number (every axis) or x, y, z
                expected = range_expected(value, hi)
                if expected is not None:
                    raise InputError(f"{path}: metadata {key}: {value!r}, {expected}")
                continue
            number = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not (number and lo <= value <= hi):  # NaN and infinities fail the range test
                raise InputError(f"{path}: metadata {key}: {value!r}, expected a number {lo:g} to {hi:g}")
        meta.update(extra)
        meta["source"] = str(path)
    return meta


#: rows per chunk of :func:`iter_stream` (about 6 MB of sensor columns)
CHUNK_ROWS = 65536
#: the columns a filter reads (``iter_stream(..., columns=SENSOR_COLUMNS)``): no truth
SENSOR_COLUMNS = ("t_s", *ACCEL, *MAG, *GYRO, "rpm")


def _selected(names: list[str], columns: Collection[str] | None) -> list[str] | None:
    """The file's ``names`` among ``columns``, in file order (None: every column). A file with
    a repeated name, or with none of ``columns``, is read whole (its one-line error is then the
    full read's)."""
    if columns is None or len(set(names)) != len(names):
        return None
    return [n for n in names if n in columns] or None


#: the block the CSV reader parses at a time where the chunks need not follow its blocks
READ_BLOCK = 1 << 21


def _first_block_rows(path: Path, block_size: int) -> float | None:
    """The samples in the first batch of Arrow's CSV reader with blocks of ``block_size`` bytes:
    the complete lines in the file's first ``block_size`` bytes less the header (inf where the
    whole file is one block), counted in pieces of 1 MiB. None where that count could be wrong:
    a carriage return, an empty line or a quote after the header."""
    if path.stat().st_size <= block_size:
        return math.inf
    newlines, left, header, quoted = 0, block_size, True, False  # quoted: in the unfinished line
    last = b"\n"  # the byte before the piece (a first line that is empty is an empty line)
    with path.open("rb") as f:
        while left > 0 and (piece := f.read(min(1 << 20, left))):
            left -= len(piece)
            at = np.flatnonzero(np.frombuffer(piece, np.uint8) == 10)  # the newlines
            if b"\r" in piece or np.any(np.diff(at) == 1) or (last == b"\n" and piece[:1] == b"\n"):
                return None
            start = 0
            if header and at.size:
                header, start = False, int(at[0]) + 1
            if at.size and not header:
                end = int(at[-1]) + 1
                if quoted or piece.find(b'"', start, end) >= 0:
                    return None
                quoted = piece.find(b'"', end) >= 0
            elif not header:
                quoted = quoted or piece.find(b'"') >= 0
            newlines += at.size
            last = piece[-1:]
    return newlines - 1 if not header and newlines > 1 else None


def _sliced(batches: Iterator[pa.RecordBatch], rows: int) -> Iterator[pa.Table]:
    """Each batch in tables of at most ``rows`` rows."""
    for batch in batches:
        for start in range(0, batch.num_rows, rows):
            yield pa.Table.from_batches([batch.slice(start, rows)])


def _regrouped(batches: Iterator[pa.RecordBatch], first: int, rows: int) -> Iterator[pa.Table]:
    """The batches' rows in tables of ``first`` rows, then ``rows`` each, then what is left."""
    pending: list[pa.RecordBatch] = []
    have, want = 0, first
    for batch in batches:
        pending.append(batch)
        have += batch.num_rows
        while have >= want:
            table = pa.Table.from_batches(pending)
            yield table.slice(0, want)
            rest = table.slice(want)
            pending, have, want = rest.to_batches(), rest.num_rows, rows
    if have:
        yield pa.Table.from_batches(pending)


def iter_stream(
    path: str | Path, rows: int = CHUNK_ROWS, columns: Collection[str] | None = None
) -> Iterator[SensorStream]:
    """Read a stream file chunk by chunk (at most ``rows`` samples each, memory constant in the
    file's length), with the checks and error messages of :func:`read_stream` (rows counted from
    the file's first sample; time must increase across chunks too). Parquet is read by record
    batches; CSV by blocks, the interchange columns read as numbers (a text cell is an error).

    ``columns``: read only these (where the file has them; e.g. :data:`SENSOR_COLUMNS`, what a
    filter reads: the truth columns are then neither parsed nor checked and the chunks have no
    truth). The first chunk (what a filter takes its sample interval and gravity from) is that of
    a full read; the others may be cut elsewhere (CSV: parsed in blocks of :data:`READ_BLOCK`).
    """
    path = Path(path)
    _check_stream_file(path)
    kind = _format(path)
    first = None  # the rows of the first chunk, where the chunks are regrouped
    counted = math.inf  # the rows of a full read's first block (its errors came out of open_csv)
    # the file's reader, closed when the chunks end: read to the end, on an error, or when the
    # caller closes the generator (ReadAhead does) or drops it
    with contextlib.ExitStack() as opened:
        try:
            if kind == "parquet":
                pf = opened.enter_context(pq.ParquetFile(path))
                schema = pf.schema_arrow
                batches = pf.iter_batches(batch_size=rows, columns=_selected(schema.names, columns))
            else:
                names = _csv_names(path)
                _check_header(path, names)
                include = _selected(names, columns)
                types = _number_columns(names if include is None else include)
                # The blocks of a full read: the first block's batch is the first chunk (and every
                # inferred column's type comes from it). Where every column read has its type and
                # that batch's rows can be counted, smaller blocks give the same first chunk.
                block = max(1 << 16, rows * 16 * len(names))
                if include is not None and all(n in types for n in include):
                    if (n_first := _first_block_rows(path, block)) is not None:
                        counted, first, block = n_first, int(min(rows, n_first)), min(block, READ_BLOCK)
                # the reader of a path closes its file only when it is freed: a file of ours
                source = opened.enter_context(pa.OSFile(os.fspath(path)))
                reader = opened.enter_context(
                    pacsv.open_csv(
                        source,
                        # serial: one block parsed per chunk asked for (ReadAhead overlaps it with
                        # the filter), not the whole file read ahead into memory on the first chunk
                        read_options=pacsv.ReadOptions(block_size=block, use_threads=False),
                        convert_options=pacsv.ConvertOptions(column_types=types, include_columns=include),
                    )
                )
                schema, batches = reader.schema, reader
        except (pa.ArrowException, OSError, UnicodeDecodeError) as exc:
            _raise_bad_cell(path, exc)
            _raise_bad_width(path, exc)
            raise InputError(f"{path}: cannot parse: {_arrow_message(exc)}") from None
        dup = sorted({n for n in schema.names if schema.names.count(n) > 1})
        if dup:
            count = schema.names.count(dup[0])
            raise InputError(f"{path}: column {dup[0]} appears {count} times, expected once")
        meta = _file_meta(path, schema)
        schema_names = schema.names if kind == "parquet" else names  # all of them, read or not
        row0, t_last = 0, None
        tables = _sliced(batches, rows) if first is None else _regrouped(batches, first, rows)
        while True:
            try:
                table = next(tables)
            except StopIteration:
                break
            except (pa.ArrowException, OSError, UnicodeDecodeError) as exc:
                _raise_bad_cell(path, exc)
                _raise_bad_width(path, exc)
                row = row0 + 1  # the chunk's first row; regrouped, the row itself (line N: row N - 1)
                if first is not None and (m := _ARROW_ROW.search(str(exc))):
                    row = int(m.group(1)) - 1
                    if row <= counted:  # in a full read's first block: the error of its open_csv
                        raise InputError(f"{path}: cannot parse: {_arrow_message(exc)}") from None
                raise InputError(f"{path}: cannot parse near row {row}: {_arrow_message(exc)}") from None
            stream = _stream_from_table(path, table, meta, row0, t_last, header=schema_names)
            row0 += len(stream)
            t_last = float(stream.t_s[-1])
            yield stream
    if row0 == 0:
        raise InputError(f"{path}: {_NO_SAMPLES[kind]}")


class ReadAhead(Generic[T]):
    """``chunks`` as they come, produced by a thread of their own (started at once) at most
    ``depth`` ahead: Arrow parses with the interpreter lock released, so the next chunk is read
    while the caller works on this one. An error of ``chunks`` comes out where it came, after the
    chunks before it. :meth:`close` (or leaving a ``with`` block) stops the thread."""

    def __init__(self, chunks: Iterator[T], depth: int = 1) -> None:
        self._chunks = chunks
        self._slots: queue.Queue = queue.Queue(maxsize=depth)
        self._stop = threading.Event()
        self._done = False
        self._thread = threading.Thread(target=self._produce, name="rssbench-reader", daemon=True)
        self._thread.start()

    def _put(self, item: tuple) -> bool:
        while not self._stop.is_set():
            try:
                self._slots.put(item, timeout=0.05)
                return True
            except queue.Full:
                pass
        return False

    def _produce(self) -> None:
        try:
            for chunk in self._chunks:
                if not self._put((chunk, None)):
                    return
            self._put((_END, None))
        except BaseException as exc:
            self._put((_END, exc))
        finally:
            close = getattr(self._chunks, "close", None)
            if close is not None:
                with contextlib.suppress(Exception):
                    close()

    def __iter__(self) -> ReadAhead[T]:
        return self

    def __next__(self) -> T:
        if self._done:
            raise StopIteration
        item, exc = self._slots.get()
        if item is _END:
            self.close()
            if exc is not None:
                raise exc
            raise StopIteration
        return item

    def close(self) -> None:
        """Stop the thread (what it had read ahead is dropped)."""
        self._done = True
        self._stop.set()
        self._thread.join()

    def __enter__(self) -> ReadAhead[T]:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_END = object()  # the end of ReadAhead's chunks


def stream_table(stream: SensorStream) -> pa.Table:
    """The stream as an Arrow table with the interchange column names."""
    cols: dict[str, np.ndarray] = {"t_s": stream.t_s}
    cols.update(zip(ACCEL, stream.accel_mps2.T, strict=True))
    if stream.mag_nT is not None:
        cols.update(zip(MAG, stream.mag_nT.T, strict=True))
    if stream.gyro_rps is not None:
        cols.update(zip(GYRO, stream.gyro_rps.T, strict=True))
    if stream.rpm is not None:
        cols["rpm"] = stream.rpm
    if stream.truth is not None:
        tr = stream.truth
        cols.update(zip(TRUTH_ANGLES, np.rad2deg([tr.inc_rad, tr.azi_rad, tr.tf_rad]), strict=True))
        cols.update(zip(TRUTH_Q, tr.q_nb.T, strict=True))
        # Further truth channels (rpm, rib extensions, wall force...): one column each.
        cols.update({name: v for name, v in tr.extra.items() if np.ndim(v) == 1})
    return pa.table(cols)


class StreamWriter:
    """Append stream chunks to one CSV or Parquet file: memory stays constant in the run length.

    Use as a context manager; the first chunk fixes the columns. The chunks go to a hidden
    partial file (:func:`partial_path`) that replaces ``path`` only when the writer closes
    without an error: a run that fails or is killed midway leaves no stream that looks complete
    (and an older file at ``path`` as it was).
    """

    def __init__(self, path: str | Path, meta: dict | None = None) -> None:
        self.path = Path(path)
        self.kind = _format(self.path)
        self.meta = meta or {}
        self._writer = None
        self._tmp = partial_path(self.path)
        self.rows = 0

    def write(self, stream: SensorStream) -> None:
        table = stream_table(stream)
        if self._writer is None:
            if self.kind == "parquet":
                import json

                table = table.replace_schema_metadata({"rssbench": json.dumps(_json_meta(self.meta))})
                self._writer = pq.ParquetWriter(self._tmp, table.schema)
            else:
                self._writer = pacsv.CSVWriter(self._tmp, table.schema)
            self._schema = table.schema
        self._writer.write_table(table.cast(self._schema) if self.kind == "parquet" else table)
        self.rows += table.num_rows

    def close(self) -> None:
        """Finish the file and move it onto ``path``."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None
            os.replace(self._tmp, self.path)

    def abort(self) -> None:
        """Drop what was written: ``path`` is left as it was."""
        if self._writer is not None:
            with contextlib.suppress(Exception):
                self._writer.close()
            self._writer = None
        self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> StreamWriter:
        return self

    def __exit__(self, *exc) -> None:
        if exc[0] is None:
            self.close()
        else:
            self.abort()


def _json_meta(meta: dict) -> dict:
    """The meta a Parquet file keeps: its scalars, and a full scale given per axis (three
    numbers, :data:`RANGE_META_KEYS`) as a list."""
    out = {}
    for k, v in meta.items():
        if isinstance(v, (int, float, str, bool)):
            out[k] = v
        elif k in RANGE_META_KEYS and isinstance(v, (list, tuple, np.ndarray)) and len(v) == 3:
            out[k] = [float(x) for x in v]
    return out


def write_stream(stream: SensorStream, path: str | Path) -> Path:
    """Write ``stream`` as CSV or Parquet (by suffix), atomically (a partial file, then
    ``os.replace``). Parquet also keeps the stream's meta."""
    path = Path(path)
    table = stream_table(stream)
    tmp = partial_path(path)
    try:
        if _format(path) == "csv":
            pacsv.write_csv(table, tmp)
        else:
            import json

            meta = _json_meta({k: v for k, v in stream.meta.items() if k != "source"})
            table = table.replace_schema_metadata({"rssbench": json.dumps(meta)})
            pq.write_table(table, tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def csv_view(stream: SensorStream, source: str = "plain log") -> SensorStream:
    """The stream as its CSV file would read back (:func:`write_stream` then :func:`read_stream`),
    without writing one: the same sensor columns and truth, and of the meta only ``source``.

    A CSV keeps the interchange columns and the truth, nothing of the meta (sample interval, site,
    sensor radius, delays, ranges): a reader takes the interval from ``t_s`` and everything else
    from a site and tool description. (The truth's further channels are kept whole here; a CSV
    keeps those its reader infers as floats. No filter reads the truth.)

    Parameters
    ----------
    stream : SensorStream
        Any stream (the simulator's, with its full meta).
    source : str
        What the view's ``meta["source"]`` says (a CSV's is its path).

    Returns
    -------
    SensorStream
        The same arrays, ``meta == {"source": source}``.
    """
    import dataclasses

    return dataclasses.replace(stream, meta={"source": source})
