"""Filter output files: ``t_s, inc_deg, azi_deg, tf_deg``, their sigmas, ``quality`` and the
filtered accelerometer ``fax_mps2, fay_mps2, faz_mps2`` (CSV or Parquet, by suffix).

Every output is written to a hidden partial file beside it (``.NAME.PID.partial``) and moved
onto its name only once complete (``os.replace``, atomic on one file system): an interrupted
run, a full disk or a bad row leaves no file that looks complete, and an existing output stays
as it was until the new one is whole. A path that is one of the run's inputs (itself, a
symbolic or a hard link to it) is refused before anything is read.

A filter without an error model (``raw``, ``lowpass``: stream meta ``sigma: 'none'``) has no
sigma: its files leave the three sigma columns out (:data:`NO_SIGMA_COLUMNS`) rather than write
columns of NaN. The schema metadata says which filter wrote the file and which north its
azimuth refers to (``none`` where no sample had a magnetometer: the azimuth is unknown).

``quality`` is always a flag word, a whole number 0 to 65535: a row with anything else (NaN, a
fault of the filter that wrote it) is refused in one line naming the file, the row, its time and
the value (:func:`~rssbench.filter.kernels.rows.quality_words`), and no file is left.
"""

from __future__ import annotations

import contextlib
import errno
import os
import queue
import threading
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from rssbench.errors import InputError
from rssbench.filter.interface.base import AttitudeStream
from rssbench.sim.arrowcols import arrow_array
from rssbench.sim.atomic import partial_path

COLUMNS = (
    "t_s",
    "inc_deg",
    "azi_deg",
    "tf_deg",
    "inc_sigma_deg",
    "azi_sigma_deg",
    "tf_sigma_deg",
    "quality",
    "fax_mps2",
    "fay_mps2",
    "faz_mps2",
)
SIGMA_COLUMNS = ("inc_sigma_deg", "azi_sigma_deg", "tf_sigma_deg")
#: how output Parquet files are written: no dictionary pages (filter output is almost all
#: distinct floats, where a dictionary is pure cost: 8x the write time and a bigger file)
PARQUET_OPTIONS: dict = {"use_dictionary": False}
#: the columns of a filter without an error model (``raw``, ``lowpass``)
NO_SIGMA_COLUMNS = tuple(c for c in COLUMNS if c not in SIGMA_COLUMNS)


def _reports_sigma(meta: Mapping[str, object]) -> bool:
    """Whether a stream meta's filter reports sigmas (False: ``meta['sigma'] == 'none'``)."""
    return meta.get("sigma") != "none"


def has_sigma(att: AttitudeStream) -> bool:
    """Whether the stream's filter reports sigmas (False: ``meta['sigma'] == 'none'``)."""
    return _reports_sigma(att.meta)


def _output_table(columns: Mapping[str, Callable[[], np.ndarray]], meta: Mapping[str, object]) -> pa.Table:
    """The table an output file holds, for :func:`attitude_table` and :func:`rows_table`.

    Parameters
    ----------
    columns : mapping of str to callable
        For each name of :data:`COLUMNS`, what makes its values (called only for the columns the
        file has: nothing is computed for the sigmas of a filter without them).
    meta : mapping
        The stream meta: ``sigma`` (``'none'``: the columns are :data:`NO_SIGMA_COLUMNS`),
        ``filter`` and ``north`` (the schema metadata).

    Returns
    -------
    pyarrow.Table
        The columns in file order, with the schema metadata ``filter`` and ``north``.
    """
    names = COLUMNS if _reports_sigma(meta) else NO_SIGMA_COLUMNS
    schema_meta = {"filter": str(meta.get("filter", "")), "north": str(meta.get("north", ""))}
    # arrow_array: pa.array without pyarrow's pandas import (issue 18)
    table = pa.table({name: arrow_array(columns[name]()) for name in names})
    return table.replace_schema_metadata(schema_meta)


def _where(meta: Mapping[str, object], where: str | None) -> str:
    """What a quality error names: the output file, else the filter's output."""
    return where if where is not None else f"{meta.get('filter', 'filter')} output"


def attitude_table(att: AttitudeStream, where: str | None = None, row0: int = 0) -> pa.Table:
    """The output table of an attitude stream (see the module for its columns). A quality that
    is not a flag word is refused naming ``where`` (the file; default: the filter's output) and
    the row, counted from ``row0`` rows before the stream's first (:func:`quality_words`)."""
    from rssbench.filter.kernels.rows import quality_words

    deg = np.rad2deg
    acc = att.accel_filt_mps2
    return _output_table(
        {
            "t_s": lambda: att.t_s,
            "inc_deg": lambda: deg(att.inc_rad),
            "azi_deg": lambda: deg(att.azi_rad),
            "tf_deg": lambda: deg(att.tf_rad),
            "inc_sigma_deg": lambda: deg(att.inc_sigma_rad),
            "azi_sigma_deg": lambda: deg(att.azi_sigma_rad),
            "tf_sigma_deg": lambda: deg(att.tf_sigma_rad),
            "quality": lambda: quality_words(att.quality, _where(att.meta, where), row0, att.t_s).astype(
                np.int64
            ),
            "fax_mps2": lambda: acc[:, 0],
            "fay_mps2": lambda: acc[:, 1],
            "faz_mps2": lambda: acc[:, 2],
        },
        att.meta,
    )


def rows_table(rows: np.ndarray, meta: dict, where: str | None = None, row0: int = 0) -> pa.Table:
    """:func:`attitude_table` of ``rows_to_stream(rows, meta)`` (the compiled filters' output rows
    ``(N, 15)``, :mod:`rssbench.filter.kernels.rows`), straight from the rows: the same table,
    without the stream's copies (and nothing computed for columns the file leaves out); ``where``
    and ``row0`` as for :func:`attitude_table`."""
    from rssbench.filter.kernels import rows as r

    deg = np.rad2deg
    # every column its own copy (rows_to_stream's .copy()): arrow_array wraps a contiguous array
    # without copying, and a one-row column of the caller's buffer is contiguous, so a table
    # queued for the background writer would read the next chunk the buffer is reused for.
    # quality: the guard's uint16 flags, whole numbers 0 to 65535 held as floats, checked and
    # converted once (quality_words: anything else, NaN too, is refused naming the row), as
    # rows_to_stream's then attitude_table's conversions give them
    return _output_table(
        {
            "t_s": lambda: rows[:, r.O_T].copy(),
            "inc_deg": lambda: deg(rows[:, r.O_INC]),
            "azi_deg": lambda: deg(rows[:, r.O_AZI]),
            "tf_deg": lambda: deg(rows[:, r.O_TF]),
            "inc_sigma_deg": lambda: deg(rows[:, r.O_SINC]),
            "azi_sigma_deg": lambda: deg(rows[:, r.O_SAZI]),
            "tf_sigma_deg": lambda: deg(rows[:, r.O_STF]),
            "quality": lambda: r.quality_words(
                rows[:, r.O_QUAL], _where(meta, where), row0, rows[:, r.O_T]
            ).astype(np.int64),
            "fax_mps2": lambda: rows[:, r.O_ACC].copy(),
            "fay_mps2": lambda: rows[:, r.O_ACC + 1].copy(),
            "faz_mps2": lambda: rows[:, r.O_ACC + 2].copy(),
        },
        meta,
    )


def is_same_file(a: str | Path, b: str | Path) -> bool:
    """Whether ``a`` and ``b`` name one file: the same path, a symbolic link to it (either way,
    through any folder links) or a hard link (the same device and inode)."""
    a, b = Path(a), Path(b)
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return a.resolve() == b.resolve()


def check_output_path(path: str | Path, inputs: Sequence[str | Path] = ()) -> Path:
    """Fail early (before any filtering) on an output path that cannot be written, or that is
    one of ``inputs`` (writing it would destroy the data being read)."""
    path = Path(path)
    for src in inputs:
        if src is not None and is_same_file(path, src):
            raise InputError(
                f"{path}: is the input {src} (the same file or a link to it): writing it would "
                "destroy the input; expected another output file"
            )
    if path.suffix.lower() not in (".csv", ".parquet", ".pq"):
        raise InputError(f"{path}: unknown output type {path.suffix.lower()!r}, expected .csv or .parquet")
    if path.is_dir():
        raise InputError(f"{path}: is a folder, expected an output file name")
    if not path.parent.is_dir():
        raise InputError(f"{path}: folder {path.parent} does not exist")
    if not os.access(path.parent, os.W_OK | os.X_OK):  # root too is refused on a read-only mount
        raise InputError(
            f"{path}: cannot write: {_folder_reason(path.parent)}, expected a writable file in {path.parent}"
        )
    return path


def _folder_reason(folder: Path) -> str:
    """Why a folder ``os.access`` calls unwritable is: its file system is mounted read-only, or
    the folder's permissions."""
    with contextlib.suppress(OSError, AttributeError):
        if os.statvfs(folder).f_flag & os.ST_RDONLY:
            return os.strerror(errno.EROFS)
    return os.strerror(errno.EACCES)


def check_output_folder(path: str | Path) -> Path:
    """Fail early (before any simulation or filtering) on an output folder that cannot be made
    or written: an existing file, or a nearest existing parent that is not a writable folder.
    Creates nothing."""
    path = Path(path)
    if path.exists():
        if not path.is_dir():
            raise InputError(f"{path}: is a file, expected an output folder")
        if not os.access(path, os.W_OK | os.X_OK):
            raise InputError(f"{path}: folder not writable, expected a folder to write into")
        return path
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise InputError(f"{path}: cannot make the folder: {parent} is a file")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"{path}: cannot make the folder: {parent} is not writable")
    return path


def _remove_partial(tmp: Path) -> None:
    """Remove a partial file, never raising: cleaning up after an error must not hide it (a
    read-only folder refuses even the removal of a file that was never made: ``EROFS``)."""
    with contextlib.suppress(OSError):
        tmp.unlink(missing_ok=True)


def _cannot_write(path: Path, exc: BaseException) -> InputError:
    """The one-line error of an output that could not be written: the file and the reason (the
    system's words for an OS error, e.g. ``Read-only file system``, not Arrow's wrapping)."""
    errno_ = getattr(exc, "errno", None)
    reason = os.strerror(errno_) if isinstance(exc, OSError) and errno_ else _first_line(exc)
    return InputError(f"{path}: cannot write: {reason}, expected a writable file in {path.parent}")


def _first_line(exc: BaseException) -> str:
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0]


def write_attitude(att: AttitudeStream, path: str | Path) -> Path:
    """The whole attitude stream to ``path`` (CSV or Parquet), atomically (see the module)."""
    path = check_output_path(path)
    table = attitude_table(att, str(path))
    tmp = partial_path(path)
    try:
        if path.suffix.lower() == ".csv":
            pacsv.write_csv(table, tmp)
        else:
            pq.write_table(table, tmp, **PARQUET_OPTIONS)
        os.replace(tmp, path)
    except (pa.ArrowException, OSError) as exc:
        _remove_partial(tmp)
        raise _cannot_write(path, exc) from None
    except BaseException:
        _remove_partial(tmp)
        raise
    return path


class AttitudeWriter:
    """Append filter output chunk by chunk to one CSV or Parquet file (memory constant in the
    run length); the file is the one :func:`write_attitude` writes for the whole stream. The
    chunks go to a partial file that becomes ``path`` on :meth:`close` (a ``with`` block that
    ends normally); a block left by an exception, or :meth:`abort`, removes it.

    ``background=True``: the tables are encoded and written by a thread of the writer's own (Arrow
    releases the interpreter lock there), at most two waiting, so that the file's formatting runs
    beside the filter; a write error comes out of the next :meth:`write` or :meth:`close`."""

    def __init__(self, path: str | Path, background: bool = False) -> None:
        self.path = check_output_path(path)
        self._tmp = partial_path(self.path)
        self._writer: pq.ParquetWriter | pacsv.CSVWriter | None = None
        self.rows = 0
        self._background = background
        self._queue: queue.Queue | None = None
        self._thread: threading.Thread | None = None
        self._error: InputError | None = None

    def write(self, att: AttitudeStream) -> None:
        """Append the stream's rows."""
        self.write_table(attitude_table(att, str(self.path), self.rows))

    def write_rows(self, rows: np.ndarray, meta: dict) -> None:
        """Append output rows ``(N, 15)`` (copied out here: ``rows`` may be reused at once)."""
        self.write_table(rows_table(rows, meta, str(self.path), self.rows))

    def write_table(self, table: pa.Table) -> None:
        """Append an :func:`attitude_table` (in the background writer: queued)."""
        if not self._background:
            self._write_now(table)
        else:
            self._raise_pending()
            if self._thread is None:
                self._queue = queue.Queue(maxsize=2)
                self._thread = threading.Thread(target=self._work, name="rssbench-writer", daemon=True)
                self._thread.start()
            self._queue.put(table)
        self.rows += table.num_rows

    def _write_now(self, table: pa.Table) -> None:
        try:
            if self._writer is None:
                if self.path.suffix.lower() == ".csv":
                    self._writer = pacsv.CSVWriter(self._tmp, table.schema)
                else:
                    self._writer = pq.ParquetWriter(self._tmp, table.schema, **PARQUET_OPTIONS)
            self._writer.write_table(table)
        except (pa.ArrowException, OSError) as exc:
            raise _cannot_write(self.path, exc) from None

    def _work(self) -> None:
        """The background thread: write what comes, until ``None`` (after an error: drop it)."""
        assert self._queue is not None
        while (table := self._queue.get()) is not None:
            if self._error is None:
                try:
                    self._write_now(table)
                except InputError as exc:
                    self._error = exc
                except BaseException as exc:  # not expected: still a one-line error
                    self._error = InputError(f"{self.path}: cannot write: {exc!r}")

    def _raise_pending(self) -> None:
        if self._error is not None:
            raise self._error

    def _stop(self) -> None:
        """Let the background thread finish what is queued, and end it."""
        if self._thread is not None:
            assert self._queue is not None
            self._queue.put(None)
            self._thread.join()
            self._thread = None

    def close(self) -> None:
        """Finish the file and move it onto ``path`` (nothing written: no file)."""
        self._stop()
        if self._error is not None:
            self.abort()
            raise self._error
        if self._writer is None:
            return
        try:
            self._writer.close()
            self._writer = None
            os.replace(self._tmp, self.path)
        except (pa.ArrowException, OSError) as exc:
            self.abort()
            raise _cannot_write(self.path, exc) from None

    def abort(self) -> None:
        """Drop what was written: the partial file is removed, ``path`` is left as it was. Never
        raises an OS error (it runs while another error is on its way out)."""
        if self._thread is not None:
            assert self._queue is not None
            self._error = self._error or InputError(f"{self.path}: aborted")  # the rest: dropped
            with contextlib.suppress(queue.Empty):
                while True:
                    self._queue.get_nowait()
            self._stop()
        if self._writer is not None:
            try:
                self._writer.close()
            except (pa.ArrowException, OSError):
                pass
            self._writer = None
        _remove_partial(self._tmp)

    def __enter__(self) -> AttitudeWriter:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is None:
            try:
                self.close()
            except BaseException:  # Ctrl-C while the last tables are written: still no partial file
                self.abort()
                raise
        else:
            self.abort()
