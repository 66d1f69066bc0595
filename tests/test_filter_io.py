"""The I/O path of ``rssbench filter`` (issue 18): only the sensor columns read, CSV parsed in
small blocks and regrouped into chunks, the next chunk read and the last one written by threads
beside the filter. Each fast path against the slow one it replaces, on files written here.

The first chunk is what a filter takes its sample interval and (without site data) gravity from:
it must stay the first batch of a full read, also where that batch has fewer than ``CHUNK_ROWS``
rows (wide CSV rows), so the tests below use full-precision cells on purpose.
"""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
import pytest

from rssbench.errors import InputError
from rssbench.filter.interface.base import FilterConfig
from rssbench.filter.interface.output import AttitudeWriter, attitude_table, rows_table, write_attitude
from rssbench.filter.kernels.rows import O_QUAL, O_SIZE, rows_to_stream
from rssbench.filter.registry import make_filter
from rssbench.sim import streamio
from rssbench.sim.stream import SensorStream, Truth


def _spinning(n: int, seed: int = 0) -> SensorStream:
    """A tool at 30 deg inclination spinning at 120 r/min, 100 Hz, noisy full-precision readings
    and a truth with one extra channel: about 20 columns of about 19 characters a row."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.01 + 0.003
    tf = 2 * np.pi * 2.0 * t
    inc = np.deg2rad(30.0)
    g = 9.81 * np.stack([-np.sin(inc) * np.cos(tf), np.sin(inc) * np.sin(tf), np.full(n, np.cos(inc))], 1)
    mag = 48000.0 * np.stack([np.cos(tf + 1.0), -np.sin(tf + 1.0), np.full(n, 0.8)], 1)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    truth = Truth(
        q_nb=q, inc_rad=np.full(n, inc), azi_rad=np.full(n, 1.2), tf_rad=np.mod(tf, 2 * np.pi),
        extra={"true_rpm": np.full(n, 120.0) + rng.normal(0, 0.1, n)},
    )  # fmt: skip
    return SensorStream(
        t_s=t, accel_mps2=g + rng.normal(0, 0.05, (n, 3)), mag_nT=mag + rng.normal(0, 30.0, (n, 3)),
        gyro_rps=rng.normal(0, 1e-3, (n, 3)) + np.array([0, 0, 4 * np.pi]), rpm=np.full(n, 120.0),
        truth=truth,
    )  # fmt: skip


def _same_table(a: pa.Table, b: pa.Table) -> bool:
    """The same schema (and its metadata) and the same column values bit for bit, NaN too."""
    if a.schema != b.schema or a.schema.metadata != b.schema.metadata:
        return False
    return all(a[n].to_numpy().tobytes() == b[n].to_numpy().tobytes() for n in a.column_names)


def _old_first_batch(path: Path, rows: int) -> int:
    """The first chunk's length as before issue 18: Arrow's first batch with the full read's
    block size (every column), cut at ``rows``."""
    names = pacsv.open_csv(path).schema.names
    block = max(1 << 16, rows * 16 * len(names))
    reader = pacsv.open_csv(path, read_options=pacsv.ReadOptions(block_size=block))
    return min(rows, reader.read_next_batch().num_rows)


# -- the first block's rows, counted without parsing ---------------------------------------------


@pytest.mark.parametrize("seed", range(40))
def test_first_block_rows_is_arrows_first_batch(tmp_path, seed):
    rng = np.random.default_rng(seed)
    n, ncol = int(rng.integers(1, 1500)), int(rng.integers(1, 6))
    digits = rng.integers(1, 19, size=(n, ncol))
    values = rng.normal(size=(n, ncol)) * 10.0 ** rng.integers(-5, 6, size=(n, ncol))
    header = ",".join(f'"c{j}"' if seed % 2 else f"c{j}" for j in range(ncol))
    body = [",".join(f"{values[i, j]:.{digits[i, j]}g}" for j in range(ncol)) for i in range(n)]
    text = "\n".join([header, *body]) + ("\n" if seed % 3 else "")
    path = tmp_path / "s.csv"
    path.write_text(text)
    size = len(text)
    for block in {max(256, size // 7), max(256, size // 2), size, size + 1, size + 100}:
        got = streamio._first_block_rows(path, block)
        for threads in (True, False):  # the reader before issue 18, and the one now
            options = pacsv.ReadOptions(block_size=block, use_threads=threads)
            want = pacsv.open_csv(path, read_options=options).read_next_batch().num_rows
            if got == math.inf:
                assert size <= block and want == n
            else:
                assert got == want, (block, size, threads)


@pytest.mark.parametrize(
    "text", ["t_s,a\r\n0,1\r\n1,2\r\n", "t_s,a\n0,1\n\n1,2\n", 't_s,a\n0,"1"\n1,2\n', "\nt_s,a\n0,1\n"]
)
def test_first_block_rows_declines_what_it_cannot_count(tmp_path, text):
    """A carriage return, an empty line, a quote or no header: no count (the reader then keeps
    the full read's blocks)."""
    path = tmp_path / "s.csv"
    path.write_bytes(text.encode() * 50)
    assert streamio._first_block_rows(path, 64) is None


# -- the chunks ------------------------------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_sensor_columns_read_in_small_blocks_give_the_full_reads_data(tmp_path, monkeypatch, suffix):
    """Sensor columns only, CSV parsed in 4 KiB blocks: the same sensor arrays as the full read,
    the same first chunk (fewer rows than ``rows`` here: wide rows), then chunks of ``rows``."""
    path = streamio.write_stream(_spinning(3000), tmp_path / f"s{suffix}")
    monkeypatch.setattr(streamio, "READ_BLOCK", 4096)
    full = list(streamio.iter_stream(path, rows=1000))
    fast = list(streamio.iter_stream(path, rows=1000, columns=streamio.SENSOR_COLUMNS))
    if suffix == ".csv":
        assert len(full[0]) == _old_first_batch(path, 1000) < 1000  # the case the test is for
        assert [len(c) for c in fast[1:-1]] == [1000] * (len(fast) - 2)
    assert len(fast[0]) == len(full[0])
    assert all(c.truth is None for c in fast) and full[0].truth is not None
    for name in ("t_s", "accel_mps2", "mag_nT", "gyro_rps", "rpm"):
        a = np.concatenate([getattr(c, name) for c in fast])
        np.testing.assert_array_equal(a, np.concatenate([getattr(c, name) for c in full]), err_msg=name)
    assert fast[0].meta == full[0].meta


@pytest.mark.parametrize("bad_row", [300, 70_001, 90_000])
def test_a_parse_error_is_worded_as_before(tmp_path, monkeypatch, bad_row):
    """A row with a cell missing: in the first MiB (the block the header was once read from), in
    a full read's first block (1.28 MB here) or past it. One line that names the row itself, its
    width and the header's, the same wherever the row lies and from either reader."""
    lines = ["t_s,ax_mps2,ay_mps2,az_mps2"] + [f"{i * 0.01!r},0,0,9.8" for i in range(100_000)]
    lines[bad_row] = ",".join(lines[bad_row].split(",")[:3])
    path = tmp_path / "bad.csv"
    path.write_text("\n".join(lines) + "\n")
    monkeypatch.setattr(streamio, "READ_BLOCK", 1 << 12)
    rows = 20_000
    first_block = streamio._first_block_rows(path, rows * 16 * 4)  # the full read's first block
    header_block = len("\n".join(lines[:64_000]).encode()) < 1 << 20  # row 64,000 is in the first MiB
    assert header_block and 70_001 < first_block < 90_000
    with pytest.raises(InputError) as err:
        list(streamio.iter_stream(path, rows=rows, columns=streamio.SENSOR_COLUMNS))
    want = f"{path}: row {bad_row}: 3 fields, expected 4 (the header's columns): {lines[bad_row]!r}"
    assert str(err.value) == want
    if bad_row <= first_block:  # the very error of a full read
        with pytest.raises(InputError) as full:
            list(streamio.iter_stream(path, rows=rows))
        assert str(full.value) == str(err.value)


def test_filter_reads_no_truth_column(tmp_path, capsys):
    """No filter reads the truth, and ``rssbench filter`` no longer parses it: a text cell in a
    truth column stops the one-shot reader, not the filter (its output is that of the clean file)."""
    from rssbench.cli import main

    src = streamio.write_stream(_spinning(400), tmp_path / "s.csv")
    assert main(["filter", str(src), "-f", "raw", "-o", str(tmp_path / "clean.csv")]) == 0
    lines = src.read_text().splitlines()
    names = lines[0].replace('"', "").split(",")
    cells = lines[200].split(",")
    cells[names.index("true_inc_deg")] = "abc"
    lines[200] = ",".join(cells)
    src.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match="column true_inc_deg, row 200: 'abc' is not a number"):
        streamio.read_stream(src)
    assert main(["filter", str(src), "-f", "raw", "-o", str(tmp_path / "spoilt.csv")]) == 0
    assert (tmp_path / "spoilt.csv").read_bytes() == (tmp_path / "clean.csv").read_bytes()


@pytest.mark.parametrize(
    "name, suffix", [("paper-ukf", ".csv"), ("rss-ukf", ".csv"), ("rss-ukf", ".parquet"), ("raw", ".parquet")]
)
def test_cli_filter_equals_the_one_shot_run_configured_by_the_full_reads_first_chunk(
    tmp_path, monkeypatch, name, suffix
):
    """The whole path (sensor columns, small blocks regrouped, the reader and writer threads):
    the file is the one-shot run's, configured (gravity: no site data in a CSV) from the first
    chunk a full read gives, byte for byte (Parquet: the same table). paper-ukf's output moves
    with that gravity (rss-ukf estimates its own)."""
    from rssbench.cli import main

    src = streamio.write_stream(_spinning(3000, seed=4), tmp_path / f"in{suffix}")
    monkeypatch.setattr(streamio, "CHUNK_ROWS", 1000)
    monkeypatch.setattr(streamio, "READ_BLOCK", 8192)
    first = next(streamio.iter_stream(src, rows=1000))
    if suffix == ".csv":
        assert len(first) == _old_first_batch(src, 1000) < 1000
    out = tmp_path / f"chunked{suffix}"
    assert main(["filter", str(src), "-f", name, "-o", str(out)]) == 0
    whole = make_filter(name, FilterConfig.from_stream(first)).run(streamio.read_stream(src))
    write_attitude(whole, tmp_path / f"whole{suffix}")
    if suffix == ".csv":
        assert out.read_bytes() == (tmp_path / "whole.csv").read_bytes()
    else:
        assert _same_table(pq.read_table(out), pq.read_table(tmp_path / "whole.parquet"))


# -- the reader thread -------------------------------------------------------------------------------


def test_read_ahead_gives_the_items_in_order_then_the_error_where_it_came():
    def items():
        yield from range(5)
        raise InputError("bad row 6")

    got = []
    with pytest.raises(InputError, match="bad row 6"):
        for item in streamio.ReadAhead(items(), depth=2):
            got.append(item)
    assert got == [0, 1, 2, 3, 4]


def test_read_ahead_closed_early_stops_its_thread_and_closes_the_source():
    closed = threading.Event()

    def items():
        try:
            yield from range(10**9)
        finally:
            closed.set()

    ahead = streamio.ReadAhead(items())
    assert next(ahead) == 0 and next(ahead) == 1
    time.sleep(0.1)  # the thread blocked on a full queue
    ahead.close()
    assert not ahead._thread.is_alive() and closed.is_set()
    with pytest.raises(StopIteration):
        next(ahead)


# -- the writer ----------------------------------------------------------------------------------------


def _rows(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    rows = rng.normal(size=(n, O_SIZE))
    rows[:, 0] = np.arange(n) * 0.01
    rows[::7, 5] = np.nan
    rows[:, O_QUAL] = rng.integers(0, 512, n)
    return rows


@pytest.mark.parametrize("sigma", [True, False])
def test_rows_table_is_attitude_table_of_rows_to_stream(sigma):
    meta = {"filter": "x", "north": "magnetic", **({} if sigma else {"sigma": "none"})}
    rows = _rows(300)
    assert _same_table(rows_table(rows, meta), attitude_table(rows_to_stream(rows, meta)))


def test_rows_table_quality_is_the_streams_for_every_flag_word():
    """rows_table converts the quality once (float to int64): every word of flags the guard
    writes (a uint16, 0 to 65535) comes out as rows_to_stream's uint16 then attitude_table's
    int64 give it."""
    rows = _rows(1 << 16)
    rows[:, O_QUAL] = np.arange(1 << 16)
    meta = {"filter": "x", "north": "magnetic"}
    table = rows_table(rows, meta)
    assert _same_table(table, attitude_table(rows_to_stream(rows, meta)))
    assert table["quality"].type == pa.int64()


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_the_background_writer_writes_the_file_the_plain_one_does(tmp_path, suffix):
    meta = {"filter": "rss-ukf", "north": "magnetic"}
    buffer = np.empty((100, O_SIZE))
    paths = {}
    for background in (False, True):
        paths[background] = tmp_path / f"{background}{suffix}"
        with AttitudeWriter(paths[background], background=background) as w:
            for k in range(7):
                buffer[:] = _rows(100, seed=k)  # one buffer, reused at once: write_rows copied it
                # a one-row chunk too (its columns are contiguous views of the buffer)
                w.write_rows(buffer[:1] if k == 3 else buffer, meta)
        assert w.rows == 601
    if suffix == ".csv":
        assert paths[True].read_bytes() == paths[False].read_bytes()
    else:
        assert _same_table(pq.read_table(paths[True]), pq.read_table(paths[False]))


def test_a_background_write_error_comes_out_with_no_partial_file(tmp_path, monkeypatch):
    out = tmp_path / "att.csv"
    out.write_text("the previous run's output\n")
    w = AttitudeWriter(out, background=True)
    calls = []
    real = w._write_now

    def failing_second(table: pa.Table) -> None:  # the first chunk written for real: a partial file
        calls.append(table.num_rows)
        if len(calls) == 1:
            real(table)
            assert [p.name for p in tmp_path.iterdir()] != ["att.csv"]  # the partial file is there
            return
        raise InputError(f"{out}: cannot write: disk full")

    monkeypatch.setattr(w, "_write_now", failing_second)
    with pytest.raises(InputError, match="disk full"), w:
        for _ in range(20):
            w.write_rows(_rows(10), {"filter": "x", "north": "magnetic"})
    assert calls == [10, 10]  # the rest dropped after the first error
    assert w._thread is None
    assert out.read_text() == "the previous run's output\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["att.csv"]


def test_an_aborted_background_writer_leaves_nothing(tmp_path):
    out = tmp_path / "att.parquet"
    with pytest.raises(KeyboardInterrupt), AttitudeWriter(out, background=True) as w:
        for _ in range(5):
            w.write_rows(_rows(1000), {"filter": "x", "north": "magnetic"})
        raise KeyboardInterrupt
    assert w._thread is None and list(tmp_path.iterdir()) == []
