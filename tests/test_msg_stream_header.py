"""A CSV whose header is not comma-separated names, and an empty Parquet file, say what is wrong.

- ``t_s, ax_mps2, ...`` (a ``", "`` separator) or a ``;``/tab-separated file gave ``missing column
  t_s`` with ``t_s`` plainly in the header: the error now adds what is odd about the header;
- a Parquet file of zero rows said ``no samples after the header row``: it has no header row.

A good file reads as before, and a column really missing has no hint.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from rssbench.cli import main
from rssbench.errors import InputError
from rssbench.sim.streamio import SENSOR_COLUMNS, iter_stream, read_stream

NAMES = ["t_s", "ax_mps2", "ay_mps2", "az_mps2", "mx_nT", "my_nT", "mz_nT"]
ROWS = [[0.01 * k, 0.1, 0.2, 9.8, 20000.0, -2000.0, 42000.0] for k in range(5)]


def _csv(path: Path, sep: str) -> Path:
    path.write_text(sep.join(NAMES) + "\n" + "".join(sep.join(f"{v:g}" for v in r) + "\n" for r in ROWS))
    return path


def _errors(path: Path) -> list[str]:
    """The error of a whole read, of a chunked read (all columns, and the filter's), and of
    ``rssbench filter``."""
    out = []
    readers = (
        read_stream,
        lambda p: list(iter_stream(p)),
        lambda p: list(iter_stream(p, columns=SENSOR_COLUMNS)),
    )
    for read in readers:
        with pytest.raises(InputError) as err:
            read(path)
        out.append(str(err.value))
    return out


def _cli_error(capsys, path: Path) -> str:
    assert main(["filter", str(path), "-f", "raw", "-o", str(path.parent / "o.csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rssbench: error: "), err
    return err[0].removeprefix("rssbench: error: ")


def test_a_header_with_spaces_after_its_commas_says_so(tmp_path, capsys) -> None:
    path = _csv(tmp_path / "spaced.csv", ", ")
    expected = (
        f"{path}: missing column ax_mps2, expected ax_mps2, ay_mps2, az_mps2 (required) "
        "(the header's names have spaces around them: ' ax_mps2')"
    )
    assert _errors(path) == [expected] * 3
    assert _cli_error(capsys, path) == expected


@pytest.mark.parametrize(("sep", "what"), [(";", "';'"), ("\t", "tab")])
def test_a_header_of_one_field_with_another_separator_says_so(tmp_path, capsys, sep, what) -> None:
    path = _csv(tmp_path / "other.csv", sep)
    expected = (
        f"{path}: missing column t_s, expected t_s, ax_mps2, ay_mps2, az_mps2 (required) "
        f"(the header is one field: a {what}-separated file? expected ',')"
    )
    assert _errors(path) == [expected] * 3
    assert _cli_error(capsys, path) == expected


def test_a_column_really_missing_has_no_hint(tmp_path) -> None:
    path = tmp_path / "noaz.csv"
    path.write_text("t_s,ax_mps2,ay_mps2\n0,1,2\n0.01,1,2\n")
    expected = f"{path}: missing column az_mps2, expected ax_mps2, ay_mps2, az_mps2 (required)"
    assert _errors(path) == [expected] * 3


def test_a_good_file_reads_as_before(tmp_path) -> None:
    path = _csv(tmp_path / "good.csv", ",")
    s = read_stream(path)
    np.testing.assert_array_equal(s.accel_mps2, np.array(ROWS)[:, 1:4])
    assert sum(len(c) for c in iter_stream(path)) == len(ROWS)


def _empty_parquet(path: Path) -> Path:
    pq.write_table(pa.table({n: pa.array([], pa.float64()) for n in NAMES}), path)
    return path


def test_an_empty_parquet_file_says_it_has_no_rows_not_no_header(tmp_path, capsys) -> None:
    path = _empty_parquet(tmp_path / "empty.parquet")
    expected = f"{path}: no samples (0 rows), expected at least one row"
    assert _errors(path) == [expected] * 3
    assert _cli_error(capsys, path) == expected


def test_an_empty_csv_still_speaks_of_its_header_row(tmp_path) -> None:
    path = tmp_path / "empty.csv"
    path.write_text(",".join(NAMES) + "\n")
    assert _errors(path) == [f"{path}: no samples after the header row"] * 3
