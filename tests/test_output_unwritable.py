"""An output that cannot be written (a read-only folder, a full disk) is one line naming the output
and the system's reason, status 2, no traceback and no partial file left: before, a read-only
folder gave two tracebacks, the removal of a partial file that was never made (``EROFS`` even for
a missing file) raising inside the handling of the first error.

A read-only mount needs root and ``mount``; these tests make the same system calls fail instead
(``errno.EROFS``, ``errno.ENOSPC``), which a chmod cannot do for root."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import pyarrow.csv as pacsv
import pytest

from rssbench.cli import main
from rssbench.errors import InputError
from rssbench.filter.interface import output
from rssbench.filter.interface.output import AttitudeWriter, write_attitude
from rssbench.filter.kernels.rows import O_SIZE, O_T, rows_to_stream

HEADER = "t_s,ax_mps2,ay_mps2,az_mps2"
BODY = "".join(f"{i * 0.01:.2f},0.1,0.2,9.8\n" for i in range(20))
EROFS = os.strerror(errno.EROFS)  # "Read-only file system"


def _stream(tmp_path: Path) -> Path:
    folder = tmp_path / "in"
    folder.mkdir()
    path = folder / "s.csv"
    path.write_text(f"{HEADER}\n{BODY}")
    return path


def _errors(stderr: str) -> list[str]:
    """The error lines; every other stderr line is the command's one description line."""
    assert "Traceback" not in stderr, stderr
    lines = stderr.splitlines()
    assert all(line.startswith(("rssbench: error:", "rssbench filter: site:")) for line in lines), stderr
    return [line for line in lines if line.startswith("rssbench: error:")]


def _read_only(monkeypatch: pytest.MonkeyPatch, folder: Path) -> None:
    """``folder`` as on a read-only mount: opening a file there for writing, and removing one
    (even one that does not exist), fail with EROFS; ``os.access`` still says writable (as it
    would where the check is fooled, e.g. a mount turned read-only after it)."""

    def refuse(where: object) -> None:
        if Path(os.fspath(where)).parent == folder:
            raise OSError(errno.EROFS, f"Failed to open local file '{where}'. Detail: [errno 30] {EROFS}")

    real_writer, real_unlink = pacsv.CSVWriter, Path.unlink

    def writer(sink, *args, **kwargs):
        refuse(sink)
        return real_writer(sink, *args, **kwargs)

    def unlink(self: Path, missing_ok: bool = False) -> None:
        if self.parent == folder:
            raise OSError(errno.EROFS, EROFS, str(self))
        real_unlink(self, missing_ok=missing_ok)

    monkeypatch.setattr(pacsv, "CSVWriter", writer)
    monkeypatch.setattr(Path, "unlink", unlink)


def test_a_partial_file_that_cannot_be_made_is_one_line_not_two_tracebacks(tmp_path, monkeypatch, capsys):
    src = _stream(tmp_path)
    folder = tmp_path / "ro"
    folder.mkdir()
    _read_only(monkeypatch, folder)
    out = folder / "x.csv"
    assert main(["filter", str(src), "-f", "raw", "-o", str(out)]) == 2
    assert _errors(capsys.readouterr().err) == [
        f"rssbench: error: {out}: cannot write: {EROFS}, expected a writable file in {folder}"
    ]
    assert list(folder.iterdir()) == []


def test_abort_never_raises_while_cleaning_up(tmp_path, monkeypatch):
    folder = tmp_path / "ro"
    folder.mkdir()
    _read_only(monkeypatch, folder)
    for background in (False, True):
        w = AttitudeWriter(folder / "x.csv", background=background)
        w.abort()  # nothing made: the removal fails with EROFS, and is ignored
        with pytest.raises(InputError, match=f"x.csv: cannot write: {EROFS}"), w:
            w.write_rows(_rows(5), {"filter": "raw", "north": "magnetic"})
        assert w._thread is None
    assert list(folder.iterdir()) == []


def test_the_one_shot_writer_says_so_in_one_line_too(tmp_path, monkeypatch):
    folder = tmp_path / "ro"
    folder.mkdir()
    _read_only(monkeypatch, folder)

    def write_csv(table, where, *args, **kwargs):
        raise OSError(errno.EROFS, f"Failed to open local file '{where}'. Detail: [errno 30] {EROFS}")

    monkeypatch.setattr(pacsv, "write_csv", write_csv)
    att = rows_to_stream(_rows(5), {"filter": "raw", "north": "magnetic"})
    with pytest.raises(InputError) as err:
        write_attitude(att, folder / "x.csv")
    out = folder / "x.csv"
    assert str(err.value) == f"{out}: cannot write: {EROFS}, expected a writable file in {folder}"


def test_a_write_that_fails_midway_leaves_the_old_output_and_no_partial_file(tmp_path, monkeypatch, capsys):
    """The partial file is made, then the disk is full: it is removed, the old output stays."""
    src = _stream(tmp_path)
    folder = tmp_path / "out"
    folder.mkdir()
    out = folder / "x.csv"
    out.write_text("the previous run's output\n")
    real_writer = pacsv.CSVWriter
    made = []

    class FullDisk:
        def __init__(self, sink, schema, *args, **kwargs):
            self._real = real_writer(sink, schema, *args, **kwargs)  # the partial file: made
            made.append(Path(os.fspath(sink)))

        def write_table(self, table):
            raise OSError(errno.ENOSPC, "No space left on device")

        def close(self):
            self._real.close()

    monkeypatch.setattr(pacsv, "CSVWriter", FullDisk)
    assert main(["filter", str(src), "-f", "raw", "-o", str(out)]) == 2
    reason = os.strerror(errno.ENOSPC)
    assert _errors(capsys.readouterr().err) == [
        f"rssbench: error: {out}: cannot write: {reason}, expected a writable file in {folder}"
    ]
    assert made and made[0].parent == folder and not made[0].exists()
    assert sorted(p.name for p in folder.iterdir()) == ["x.csv"]
    assert out.read_text() == "the previous run's output\n"


def test_an_unwritable_folder_is_refused_before_the_filter_runs(tmp_path, monkeypatch, capsys):
    """Where ``os.access`` knows (a read-only mount refuses even root), the output is refused
    before the input is read: one line and nothing else on stderr (no description line)."""
    src = _stream(tmp_path)
    folder = tmp_path / "ro"
    folder.mkdir()
    real_access = os.access
    monkeypatch.setattr(os, "access", lambda p, mode, **kw: Path(p) != folder and real_access(p, mode, **kw))
    read = []
    monkeypatch.setattr(output, "partial_path", lambda p: read.append(p) or p)  # never reached
    out = folder / "x.csv"
    assert main(["filter", str(src), "-f", "raw", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    reason = os.strerror(errno.EACCES)  # not a read-only mount: the folder's permissions
    want = f"rssbench: error: {out}: cannot write: {reason}, expected a writable file in {folder}"
    assert err.splitlines() == [want]
    assert read == [] and list(folder.iterdir()) == []


def _rows(n: int):
    import numpy as np

    rows = np.zeros((n, O_SIZE))
    rows[:, O_T] = np.arange(n) * 0.01
    return rows
