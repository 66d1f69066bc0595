"""A stream CSV's header, read once from its own bytes, and the readers closed.

Oracle: Arrow's streaming reader of the whole file (what the header was read with before: it
parsed the file's first block for the names), on files written here.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
import pytest

from rssbench.errors import InputError
from rssbench.sim import streamio
from rssbench.sim.stream import SensorStream

HEADER = "t_s,ax_mps2,ay_mps2,az_mps2"
BODY = "".join(f"{i * 0.01:.2f},0,0,9.8\n" for i in range(20))

HEADERS = {
    "plain": f"{HEADER}\n{BODY}",
    "crlf": f"{HEADER}\n{BODY}".replace("\n", "\r\n"),
    "cr": f"{HEADER}\n{BODY}".replace("\n", "\r"),
    "quoted": ",".join(f'"{n}"' for n in HEADER.split(",")) + f"\n{BODY}",
    "quoted comma and quote": f'{HEADER},"a,b","c""d"\n' + BODY.replace("\n", ",1,2\n"),
    "line break in a quoted name": f'{HEADER},"e\nf"\n' + BODY.replace("\n", ",1\n"),
    "empty lines first": f"\n\n\r\n{HEADER}\n{BODY}",
    "byte order mark": f"\ufeff{HEADER}\n{BODY}",
    "header only": f"{HEADER}\n",
    "header without a line end": HEADER,
    "blank first line": f"  \n{HEADER}\n{BODY}",
    "repeated and empty names": f"t_s,,ax_mps2,ax_mps2\n{BODY}",
    "unterminated quote": f't_s,"ax_mps2\n{BODY}',
    "only empty lines": "\n" * 40,
    "wide": ",".join(f"col_{i:05d}" for i in range(5000)) + "\n" + ",".join(["1"] * 5000) + "\n",
}


def _arrow_names(path: Path) -> list[str] | str:
    """The names Arrow's reader of the whole file gives (its first block's bad samples skipped:
    the names are the question here), or its error's first line."""
    skip = pacsv.ParseOptions(invalid_row_handler=lambda row: "skip")
    options = {"read_options": pacsv.ReadOptions(use_threads=False), "parse_options": skip}
    try:
        with pa.OSFile(str(path)) as source, pacsv.open_csv(source, **options) as reader:
            return reader.schema.names
    except (pa.ArrowException, UnicodeDecodeError) as exc:
        return str(exc).splitlines()[0]


def _names(path: Path) -> list[str] | str:
    try:
        return streamio._csv_names(path)
    except (pa.ArrowException, UnicodeDecodeError) as exc:
        return str(exc).splitlines()[0]


@pytest.mark.parametrize("name", list(HEADERS))
def test_csv_names_are_the_names_of_arrows_reader_of_the_file(tmp_path, name):
    path = tmp_path / "s.csv"
    path.write_bytes(HEADERS[name].encode())
    assert _names(path) == _arrow_names(path)


def test_csv_names_of_a_header_that_is_not_utf8(tmp_path):
    path = tmp_path / "s.csv"
    path.write_bytes(b"t_s,\xff\n0,1\n")
    assert _names(path) == _arrow_names(path)


def test_csv_names_parse_the_header_only(tmp_path):
    """A bad first sample does not stop the header read (it parsed no block), and the names
    come from one parse of the header's bytes, not of the file."""
    path = tmp_path / "s.csv"
    path.write_text(f"{HEADER}\n0,1,2\n" + BODY)
    assert streamio._csv_names(path) == HEADER.split(",")


def test_a_csv_is_opened_once_and_its_header_parsed_from_its_own_bytes(tmp_path, monkeypatch):
    """iter_stream: one Arrow reader of the file (the chunks') and one of the header's bytes;
    read_stream: the header's bytes, then the one full read."""
    path = streamio.write_stream(
        SensorStream(t_s=np.arange(3000) * 0.01, accel_mps2=np.tile([0.0, 0.0, 9.8], (3000, 1))),
        tmp_path / "s.csv",
    )
    header = path.read_bytes().split(b"\n", 1)[0] + b"\n"
    opened: list[object] = []

    def recording(real):
        def call(source, **kw):
            opened.append(source)
            return real(source, **kw)

        return call

    monkeypatch.setattr(pacsv, "open_csv", recording(pacsv.open_csv))
    monkeypatch.setattr(pacsv, "read_csv", recording(pacsv.read_csv))
    for columns in (None, streamio.SENSOR_COLUMNS):
        opened.clear()
        assert sum(len(c) for c in streamio.iter_stream(path, rows=500, columns=columns)) == 3000
        assert [type(s) for s in opened] == [pa.BufferReader, pa.OSFile]
        assert opened[0].size() == len(header)
    opened.clear()
    assert len(streamio.read_stream(path)) == 3000
    assert [type(s) for s in opened] == [pa.BufferReader, pa.OSFile]


def test_a_bad_sample_in_the_first_mib_is_worded_alike_by_both_readers(tmp_path):
    """The header no longer comes from Arrow's serial reader of the first MiB, whose message
    had "Row #N: " in it where the bad sample lay there: the one-shot reader words it as the
    chunked one does, and as it does past the first MiB."""
    lines = [HEADER] + [f"{i * 0.01:.2f},0,0,9.8" for i in range(2000)]
    lines[300] = "2.99,0,0"
    path = tmp_path / "bad.csv"
    path.write_text("\n".join(lines) + "\n")
    want = f"{path}: row 300: 3 fields, expected 4 (the header's columns): '2.99,0,0'"
    for read in (streamio.read_stream, lambda p: list(streamio.iter_stream(p))):
        with pytest.raises(InputError) as err:
            read(path)
        assert str(err.value) == want


# -- the readers closed -----------------------------------------------------------------------------


def _open_handles(path: Path) -> int:
    """This process's file descriptors open on ``path``."""
    real, n = os.path.realpath(path), 0
    for fd in os.listdir("/proc/self/fd"):
        try:
            n += os.readlink(f"/proc/self/fd/{fd}") == real
        except OSError:
            pass
    return n


needs_proc = pytest.mark.skipif(not os.path.isdir("/proc/self/fd"), reason="needs /proc/self/fd")


def _stream_file(tmp_path: Path, suffix: str, n: int = 5000, bad: int | None = None) -> Path:
    """A stream file of ``n`` samples; ``bad``: that sample's time the one before's (an error in
    a later chunk)."""
    t = np.arange(n) * 0.01
    if bad is not None:
        t[bad] = t[bad - 1]
    table = pa.table({"t_s": t, "ax_mps2": np.zeros(n), "ay_mps2": np.zeros(n), "az_mps2": np.full(n, 9.8)})
    path = tmp_path / f"s{suffix}"
    if suffix == ".csv":
        pacsv.write_csv(table, path)
    else:
        pq.write_table(table, path)
    return path


@needs_proc
@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
@pytest.mark.parametrize("columns", [None, streamio.SENSOR_COLUMNS])
def test_iter_stream_closes_its_file(tmp_path, suffix, columns):
    """Read to the end, stopped after the first chunk, or ended by an error that is kept (its
    traceback holds the generator's frame): no handle left open on the file."""
    path = _stream_file(tmp_path, suffix)
    assert sum(len(c) for c in streamio.iter_stream(path, rows=1000, columns=columns)) == 5000
    assert _open_handles(path) == 0
    chunks = streamio.iter_stream(path, rows=1000, columns=columns)
    next(chunks)
    assert _open_handles(path) == 1
    chunks.close()
    assert _open_handles(path) == 0
    path = _stream_file(tmp_path, suffix, bad=3500)
    with pytest.raises(InputError, match="expected strictly increasing time") as err:
        list(streamio.iter_stream(path, rows=1000, columns=columns))
    assert err.value.__traceback__ is not None and _open_handles(path) == 0


@needs_proc
def test_read_stream_and_count_rows_close_their_files(tmp_path):
    """CSV: closed when the call returns (read_csv of a path closed it on Arrow's I/O thread a
    moment later). Parquet: read_stream reads the path with ``pq.read_table`` (its errors name
    the file), which closes it that way: closed within a second."""
    for suffix in (".csv", ".parquet"):
        path = _stream_file(tmp_path, suffix)
        assert streamio.count_rows(path) == 5000
        assert _open_handles(path) == 0
        for _ in range(20):
            assert len(streamio.read_stream(path)) == 5000
            if suffix == ".csv":
                assert _open_handles(path) == 0
        deadline = time.monotonic() + 1.0
        while _open_handles(path) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert _open_handles(path) == 0
    path = tmp_path / "bad.csv"
    path.write_text(f"{HEADER}\n0,0,0,9.8\n0.01,0,x,9.8\n")
    with pytest.raises(InputError, match="'x' is not a number"):
        streamio.read_stream(path)
    assert _open_handles(path) == 0
