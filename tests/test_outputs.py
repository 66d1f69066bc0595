"""Filter outputs lose nothing: an output that is the input is refused, and a file appears under
its name only once complete (issue 16's first two defects), checked on real files and a real
``kill -9``."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from rssbench.filter.interface.output import AttitudeWriter, partial_path, write_attitude
from rssbench.filter.kernels.rows import O_SIZE, rows_to_stream
from rssbench.sim.stream import SensorStream
from rssbench.sim.streamio import write_stream


def _still_stream(n: int) -> SensorStream:
    """A still tool (inclination 30 deg) at 100 Hz with a little noise: ``n`` samples."""
    rng = np.random.default_rng(1)
    g = np.array([-9.81 * np.sin(np.deg2rad(30.0)), 0.0, 9.81 * np.cos(np.deg2rad(30.0))])
    accel = g + rng.normal(0.0, 0.05, (n, 3))
    mag = np.array([20000.0, 5000.0, 45000.0]) + rng.normal(0.0, 20.0, (n, 3))
    gyro = rng.normal(0.0, 1e-3, (n, 3))
    return SensorStream(t_s=np.arange(n) * 0.01, accel_mps2=accel, mag_nT=mag, gyro_rps=gyro)


def _run(*args: str, cwd: Path, timeout: float = 600.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "rssbench", *args], cwd=cwd, capture_output=True, text=True, timeout=timeout
    )


@pytest.mark.parametrize("how", ["itself", "symlink", "hardlink", "via-linked-folder"])
@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_an_output_that_is_the_input_is_refused_and_the_input_kept(tmp_path, how, suffix):
    src = write_stream(_still_stream(500), tmp_path / f"log{suffix}")
    before = src.read_bytes()
    out = {
        "itself": src,
        "symlink": tmp_path / f"link{suffix}",
        "hardlink": tmp_path / f"hard{suffix}",
        "via-linked-folder": tmp_path / "alias" / f"log{suffix}",
    }[how]
    if how == "symlink":
        out.symlink_to(src)
    elif how == "hardlink":
        os.link(src, out)
    elif how == "via-linked-folder":
        out.parent.symlink_to(tmp_path, target_is_directory=True)
    for name in ("raw", "rss-ukf"):
        result = _run("filter", str(src), "-f", name, "-o", str(out), cwd=tmp_path)
        assert result.returncode == 2, result.stderr
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in result.stderr
        assert "is the input" in lines[0] and str(out) in lines[0]
        assert src.read_bytes() == before


def test_an_output_beside_the_input_is_not_refused(tmp_path):
    """Only the input itself is refused: another name in the same folder is written."""
    src = write_stream(_still_stream(300), tmp_path / "log.csv")
    result = _run("filter", str(src), "-f", "raw", "-o", str(tmp_path / "log.out.csv"), cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "log.out.csv").is_file()


def _rows(n: int) -> np.ndarray:
    rows = np.zeros((n, O_SIZE))
    rows[:, 0] = np.arange(n) * 0.01
    return rows


def test_the_writer_moves_a_complete_file_onto_the_name_and_an_interrupted_one_nowhere(tmp_path):
    """A ``with AttitudeWriter`` block that ends normally leaves exactly the output; one that
    ends in an exception (a bad row, Ctrl-C) leaves the previous output as it was and no
    partial file."""
    path = tmp_path / "att.csv"
    path.write_text("the previous run's output\n")
    att = rows_to_stream(_rows(10), {"filter": "test"})
    with pytest.raises(KeyboardInterrupt), AttitudeWriter(path) as w:
        w.write(att)
        assert partial_path(path).is_file() and path.read_text() == "the previous run's output\n"
        raise KeyboardInterrupt
    assert path.read_text() == "the previous run's output\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["att.csv"]
    with AttitudeWriter(path) as w:
        w.write(att)
        w.write(att)
    assert len(path.read_text().splitlines()) == 1 + 20
    assert sorted(p.name for p in tmp_path.iterdir()) == ["att.csv"]
    write_attitude(att, tmp_path / "whole.parquet")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["att.csv", "whole.parquet"]


def test_a_bad_row_in_a_later_chunk_leaves_the_old_output(tmp_path, monkeypatch):
    """The chunked CLI path: the error comes after the first chunks were written; the output
    file of an earlier run is still the earlier run's, and nothing partial is left."""
    from rssbench.cli import main
    from rssbench.sim import streamio

    src = write_stream(_still_stream(400), tmp_path / "log.csv")
    lines = src.read_text().splitlines()
    cells = lines[301].split(",")
    cells[1] = "abc"
    lines[301] = ",".join(cells)
    src.write_text("\n".join(lines) + "\n")
    out = tmp_path / "att.csv"
    out.write_text("the previous run's output\n")
    monkeypatch.setattr(streamio, "CHUNK_ROWS", 100)
    assert main(["filter", str(src), "-f", "rss-ukf", "-o", str(out), "--gravity", "9.81"]) == 2
    assert out.read_text() == "the previous run's output\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["att.csv", "log.csv"]


def test_kill_9_mid_run_leaves_no_file_that_looks_complete(tmp_path):
    """A real ``kill -9`` while rss-ukf writes a long file chunk by chunk: the output's name
    never holds a partial file (only the hidden ``.partial`` one does), so no reader can take
    an interrupted run for a whole one."""
    src = write_stream(_still_stream(3_000_000), tmp_path / "long.parquet")
    out = tmp_path / "att.csv"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "rssbench", "filter", str(src), "-f", "rss-ukf", "-o", str(out)],
        cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env,
    )  # fmt: skip
    partial = tmp_path / f".att.csv.{proc.pid}.partial"
    deadline = time.monotonic() + 600.0  # a hang guard: the wait is on the partial file growing
    while time.monotonic() < deadline and proc.poll() is None:
        if partial.is_file() and partial.stat().st_size > 1_000_000:
            break
        time.sleep(0.05)
    assert proc.poll() is None, proc.stderr.read().decode()  # still running: killed mid-run
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    assert partial.is_file() and partial.stat().st_size > 1_000_000
    assert not out.exists()
