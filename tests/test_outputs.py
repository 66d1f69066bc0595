"""Filter outputs lose nothing: an output that is the input is refused, and a file appears under
its name only once complete (issue 16's first two defects), checked on real files and a real
``kill -9``."""

from __future__ import annotations

import dataclasses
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


# -- memory: every filter chunked but the smoother, which states its limit (issue 16, defect 10) --


@pytest.mark.parametrize("suffix", ["csv", "parquet"])
def test_count_rows_reads_no_samples_and_agrees_with_the_reader(tmp_path, suffix):
    from rssbench.sim.streamio import count_rows, read_stream

    path = write_stream(_still_stream(137), tmp_path / f"log.{suffix}")
    assert count_rows(path) == len(read_stream(path)) == 137
    if suffix == "csv":  # no newline after the last row: still 137
        path.write_text(path.read_text().rstrip("\n"))
        assert count_rows(path) == 137


def test_the_smoother_refuses_a_file_beyond_its_stated_size_with_one_line(tmp_path, monkeypatch, capsys):
    """rss-rts holds both passes of the whole stream (about 1 KB a sample): --list says so, and
    a longer file than its limit is refused before it is read, naming the file, the count and
    the limit. The limit lowered to 100 here (it is 4,000,000)."""
    from rssbench.cli import main
    from rssbench.filter import registry

    assert main(["filter", "--list"]) == 0
    listed = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()}
    assert "at most 4,000,000 samples" in listed["rss-rts"]
    assert [n for n, line in listed.items() if "whole file in memory" in line] == ["rss-rts"]
    src = write_stream(_still_stream(101), tmp_path / "log.csv")
    entry = registry.FILTERS.entry("rss-rts")
    monkeypatch.setitem(registry.FILTERS._entries, "rss-rts", dataclasses.replace(entry, max_rows=100))
    assert main(["filter", str(src), "-f", "rss-rts", "-o", str(tmp_path / "att.csv")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "log.csv: 101 samples, expected at most 100 for rss-rts" in err
    assert not (tmp_path / "att.csv").exists()


@pytest.mark.parametrize("name", ["lowpass", "filterpy-ukf", "vqf", "imufusion"])
def test_the_python_filters_stream_the_file_chunk_by_chunk(tmp_path, monkeypatch, name):
    """lowpass, filterpy-ukf and the peers now go through run_into chunk by chunk (memory
    constant in the file's length, like the compiled ones): the file written in chunks of 64
    equals one run of the whole stream."""
    from rssbench.cli import main
    from rssbench.filter.interface.base import FilterConfig
    from rssbench.filter.registry import FILTERS, make_filter
    from rssbench.sim import streamio

    assert FILTERS.entry(name).chunked
    s = _still_stream(300)
    src = write_stream(s, tmp_path / "log.parquet")
    monkeypatch.setattr(streamio, "CHUNK_ROWS", 64)
    out = tmp_path / "att.parquet"
    assert main(["filter", str(src), "-f", name, "-o", str(out), "--gravity", "9.81"]) == 0
    import pyarrow.parquet as pq

    got = pq.read_table(out).to_pydict()
    whole = make_filter(name, FilterConfig.from_stream(streamio.read_stream(src), g_mps2=9.81)).run(s)
    np.testing.assert_allclose(got["inc_deg"], np.rad2deg(whole.inc_rad), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(got["quality"], whole.quality)


def test_a_stream_writer_that_fails_leaves_the_older_file_and_no_partial(tmp_path):
    """StreamWriter (rssbench sim, the benchmarks) writes a hidden partial file and moves it into
    place only on a clean close: before, a failure midway left a stream that parsed cleanly."""
    from rssbench.sim.streamio import StreamWriter, read_stream

    for suffix in ("csv", "parquet"):
        path = tmp_path / f"stream.{suffix}"
        write_stream(_still_stream(5), path)
        with pytest.raises(RuntimeError), StreamWriter(path) as w:
            w.write(_still_stream(50))
            raise RuntimeError("the simulation failed midway")
        assert len(read_stream(path)) == 5  # the older file, untouched
        whole = _still_stream(100)
        with StreamWriter(path) as w:
            w.write(SensorStream(t_s=whole.t_s[:50], accel_mps2=whole.accel_mps2[:50]))
            w.write(SensorStream(t_s=whole.t_s[50:], accel_mps2=whole.accel_mps2[50:]))
        assert len(read_stream(path)) == 100
    assert sorted(p.name for p in tmp_path.iterdir()) == ["stream.csv", "stream.parquet"]


def test_a_diverging_simulation_leaves_an_empty_output_folder(tmp_path, capsys):
    """``rssbench sim`` on a scenario whose physics diverges: one line, exit 2, and neither a
    stream nor the resolved scenario.toml (it used to be written first, and stayed)."""
    import tomli_w

    from rssbench.cli import main
    from rssbench.sim.scenario import load_scenario, scenario_to_dict

    data = scenario_to_dict(load_scenario("paper"))
    data["duration_s"] = 1.0
    data["bha"] = {**data["bha"], "axial_stiffness_Npm": 1.0e10, "axial_damping_Nspm": 0.0}
    src = tmp_path / "stiff.toml"
    src.write_text(tomli_w.dumps(data))
    out = tmp_path / "out"
    assert main(["sim", str(src), "-o", str(out)]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("rssbench: error:")]
    assert len(err) == 1 and "diverged" in err[0]
    assert not out.exists() or sorted(p.name for p in out.iterdir()) == []


def test_reports_and_figures_are_written_atomically(tmp_path):
    """compare.md/.csv, results.md, report.md and every figure go through sim/atomic.py: an
    error midway leaves the older file and no partial; a figure is a real PNG at its name."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rssbench.sim.atomic import atomic_file, save_figure, write_text

    out = write_text(tmp_path / "compare.md", "old table\n")
    with pytest.raises(OSError), atomic_file(out) as tmp:
        tmp.write_text("half a new tab")
        raise OSError(28, "No space left on device")
    assert out.read_text() == "old table\n"
    write_text(out, "new table\n")
    assert out.read_text() == "new table\n"
    fig, ax = plt.subplots()
    ax.plot([0, 1], [1, 0])
    png = save_figure(fig, tmp_path / "fig.png", dpi=50)
    plt.close(fig)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["compare.md", "fig.png"]
