"""A CSV row with too few or too many fields is one line naming the file, the row (counted as the
other row errors count it: the first sample is row 1) and the fields expected, from the one-shot
reader and the chunked one alike, in the first block or a later one (before: ``cannot parse: CSV
parse error: Expected 11 columns, got 5: 0.15,-3.76...``, no row)."""

from __future__ import annotations

import pytest

from rssbench.cli import main
from rssbench.errors import InputError
from rssbench.sim import streamio
from rssbench.sim.streamio import SENSOR_COLUMNS, iter_stream, read_stream

HEADER = "t_s,ax_mps2,ay_mps2,az_mps2,mx_nT,my_nT,mz_nT,wx_rps,wy_rps,wz_rps,rpm"  # 11 columns


def _lines(n: int) -> list[str]:
    return [HEADER] + [f"{i * 0.01:.2f},0.1,0.2,9.8,20000,0,40000,0,0,1.5,60" for i in range(n)]


def _all_readers(path):
    """Each reader's error for ``path``: one-shot, chunked (small chunks, default, sensor columns)."""
    readers = (
        read_stream,
        lambda p: list(iter_stream(p, rows=8)),
        lambda p: list(iter_stream(p)),
        lambda p: list(iter_stream(p, rows=1000, columns=SENSOR_COLUMNS)),
    )
    messages = []
    for read in readers:
        with pytest.raises(InputError) as err:
            read(path)
        messages.append(str(err.value))
    return messages


@pytest.mark.parametrize(
    ("fields", "got"),
    [(5, 5), (13, 13)],  # cut short; two fields too many
)
def test_a_row_of_the_wrong_width_names_its_row(tmp_path, fields, got):
    lines = _lines(40)
    cells = lines[16].split(",")
    lines[16] = ",".join([*cells, "1", "2"][:fields])  # data row 16 (file line 17)
    path = tmp_path / "bad.csv"
    path.write_text("\n".join(lines) + "\n")
    text = lines[16]
    shown = repr(text[:40]) + ("..." if len(text) > 40 else "")  # a long row: its first 40 characters
    assert (len(text) > 40) == (fields == 13)
    want = f"{path}: row 16: {got} fields, expected 11 (the header's columns): {shown}"
    assert _all_readers(path) == [want] * 4


def test_a_short_row_text_is_shown_whole_and_empty_lines_are_not_rows(tmp_path):
    """Rows are counted as Arrow counts samples (an empty line is none), so the number is that of
    every other row error: the table's row."""
    lines = _lines(40)
    lines[30] = "0.29,1"
    lines.insert(5, "")  # an empty line before it: skipped, not counted (row 30 on line 32)
    path = tmp_path / "bad.csv"
    path.write_text("\n".join(lines) + "\n")
    want = f"{path}: row 30: 2 fields, expected 11 (the header's columns): '0.29,1'"
    assert _all_readers(path) == [want] * 4


@pytest.mark.parametrize("bad_row", [300, 70_001, 90_000])
def test_a_bad_row_in_a_later_block_or_chunk_names_its_row(tmp_path, monkeypatch, bad_row):
    """Past the first chunk (and the reader's first block): the row itself, not the first row
    of the chunk it lay in; the chunks before it were read."""
    lines = _lines(100_000)
    lines[bad_row] = ",".join(lines[bad_row].split(",")[:3])
    path = tmp_path / "bad.csv"
    path.write_text("\n".join(lines) + "\n")
    monkeypatch.setattr(streamio, "READ_BLOCK", 1 << 12)  # many blocks
    want = f"{path}: row {bad_row}: 3 fields, expected 11 (the header's columns): {lines[bad_row]!r}"
    assert _all_readers(path) == [want] * 4
    chunks = iter_stream(path, rows=1000, columns=SENSOR_COLUMNS)
    read = 0
    with pytest.raises(InputError, match=f"row {bad_row}: 3 fields"):
        for chunk in chunks:
            read += len(chunk)
    assert read % 1000 == 0 and read < bad_row  # chunks before the bad row (not one past it)
    assert bad_row < 20_000 or read > 0  # past the first block: the chunks before it came out


def test_the_command_line_says_so_in_one_line_and_writes_nothing(tmp_path, capsys):
    lines = _lines(70_000)
    lines[65_536 + 10] = "1,2,3,4,5"  # in the filter's second chunk (65,536 rows each)
    path = tmp_path / "bad.csv"
    path.write_text("\n".join(lines) + "\n")
    out = tmp_path / "out.csv"
    assert main(["filter", str(path), "-f", "raw", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    errors = [line for line in err.splitlines() if line.startswith("rssbench: error:")]
    assert errors == [
        f"rssbench: error: {path}: row 65546: 5 fields, expected 11 (the header's columns): '1,2,3,4,5'"
    ]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv"]


def test_a_good_file_reads_as_before(tmp_path):
    path = tmp_path / "good.csv"
    path.write_text("\n".join(_lines(3000)) + "\n")
    assert len(read_stream(path)) == 3000
    assert sum(len(c) for c in iter_stream(path, rows=500, columns=SENSOR_COLUMNS)) == 3000
