"""Issue 15, defect 10: traffic logs, ``hil replay`` and the status line.

Every log here is written by python-can's own writers (``can.Logger``, ``CanutilsLogWriter``) and
every command runs in-process through ``rssbench.cli.main``: the status line names every counter
that matters, ``--check`` refuses a log with nothing to check, a candump log names the bus's
channel, a malformed candump line is skipped (counted, one warning line) instead of ending the
replay, and an empty log is refused."""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from pathlib import Path

import can
import pytest
from hilkit import DB, sample_frames

from rssbench.cli import main
from rssbench.filter.interface.base import FilterConfig
from rssbench.filter.raw import RawSurvey
from rssbench.hil.dbc import Codec
from rssbench.hil.logs import TrafficLog, read_log
from rssbench.hil.replay import replay
from rssbench.hil.status import HilStatus

DT = 0.01
CODEC = Codec()
N = 100  #: samples in each test log
T0 = 1.7e9  #: bus time of the first frame (BLF keeps a wall-clock date)


def _tool_frames(n: int = N) -> list[can.Message]:
    """``n`` samples of the tool's four frames, received (``is_rx``), with bus times."""
    out = []
    for k in range(n):
        for i, m in enumerate(sample_frames(CODEC, k, DT)):
            m.timestamp = T0 + k * DT + i * 1e-4
            m.is_rx = True
            out.append(m)
    return out


def _write(path: Path, msgs: list[can.Message]) -> Path:
    with can.Logger(str(path)) as log:
        for m in msgs:
            log.on_message_received(m)
    return path


def _replay(capsys, *argv: str) -> tuple[int, str, str]:
    rc = main(["hil", "replay", *argv, "-f", "raw"])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def _one_error_line(err: str, *names: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rssbench: error:"), err
    assert "Traceback" not in err
    for n in names:
        assert n in lines[0], (n, lines[0])
    return lines[0]


# -- defect 10.1: the status line ---------------------------------------------------------------


def test_status_line_names_bad_frames_heartbeats_and_non_finite() -> None:
    st = HilStatus(rx_frames=12, bad_frame=3, heartbeats=4, non_finite=5, bad_dlc=1)
    line = st.summary()
    assert "bad_frame 3" in line and "heartbeats 4" in line and "non_finite 5" in line
    assert "bad_dlc 1" in line and line.startswith("rx_frames 12, ")
    # every counter always, as the others: a clean run says 0
    zero = HilStatus().summary()
    assert "bad_frame 0" in zero and "heartbeats 0" in zero and "non_finite 0" in zero
    assert "bad_log_lines" not in zero  # a replay-only counter: shown when a log had bad lines
    assert "bad_log_lines 2" in HilStatus(bad_log_lines=2).summary()


class _NanEveryTenth(RawSurvey):
    """``raw`` with a NaN inclination on every tenth sample (after the filter's own guard)."""

    def step(self, frame):
        est = super().step(frame)
        k = round(frame.t_s / DT)
        return dataclasses.replace(est, inc_rad=math.nan) if k % 10 == 0 else est


def test_replay_counts_non_finite_estimates_as_the_runner_does(tmp_path) -> None:
    res = replay(_write(tmp_path / "t.blf", _tool_frames()), CODEC, _NanEveryTenth(FilterConfig(dt_s=DT)), DT)
    assert res.status.samples == N and res.status.non_finite == N // 10
    assert f"non_finite {N // 10}," in res.status.summary()


# -- defect 10.2: --check with nothing to check -------------------------------------------------


def test_check_refuses_a_log_without_attitude_frames(tmp_path, capsys) -> None:
    """An emulator's log holds the tool's frames only: ``--check`` has nothing to compare."""
    path = _write(tmp_path / "tool-only.blf", _tool_frames())
    rc, out, err = _replay(capsys, str(path), "--check")
    assert rc != 0
    line = _one_error_line(err, "tool-only.blf", "no attitude frames")
    assert "--check" in line
    # without --check the same log replays fine
    rc, out, err = _replay(capsys, str(path))
    assert rc == 0 and f"{N} samples through" in out, (out, err)


def test_check_passes_on_a_log_with_the_live_attitude(tmp_path, capsys) -> None:
    """The same tool frames with the attitude frames a run sent for them (Tx): ``--check`` passes."""
    tool = _tool_frames()
    res = replay(_write(tmp_path / "tool.blf", tool), CODEC, RawSurvey(FilterConfig(dt_s=DT)), DT)
    sent = []
    for m in res.sent:
        m.is_rx = False
        m.timestamp = tool[-1].timestamp
        sent.append(m)
    path = _write(tmp_path / "live.blf", tool + sent)
    rc, out, err = _replay(capsys, str(path), "--check")
    assert rc == 0, (out, err)
    assert f"identical to the live run's: {len(sent)} of {len(sent)}" in out


# -- defect 10.3: the channel a candump log names ------------------------------------------------


def test_traffic_log_names_the_bus_channel_in_candump_files(tmp_path) -> None:
    path = tmp_path / "t.log"
    log = TrafficLog(path, channel="vcan7")
    bus = can.Bus(interface="virtual", channel="vcan7-test")
    other = can.Bus(interface="virtual", channel="vcan7-test")
    try:
        for m in sample_frames(CODEC, 0, DT):
            m.channel = None  # as an interface that leaves it unset gives it
            m.is_rx = True
            log.on_message_received(m)
        tx = CODEC.encode("accel", {"x": 0.0, "y": 0.0, "z": 9.8}, counter=1)
        bus.send(tx)
        log.log_sent(tx)  # a frame this side sent: python-can leaves its channel None
        echoed = other.recv(1.0)  # a frame received on a real bus keeps the channel it has
        assert echoed is not None and echoed.channel == "vcan7-test"
        log.on_message_received(echoed)
    finally:
        bus.shutdown()
        other.shutdown()
        log.close()
    lines = path.read_text().splitlines()
    assert len(lines) == 6
    assert all(ln.split()[1] == "vcan7" for ln in lines[:5]), lines
    assert lines[5].split()[1] == "vcan7-test"
    assert "vcan0" not in path.read_text() and "can0" not in path.read_text()
    msgs = list(read_log(path))
    assert [m.channel for m in msgs] == ["vcan7"] * 5 + ["vcan7-test"]
    assert [m.is_rx for m in msgs] == [True] * 4 + [False, True]
    assert [bytes(m.data) for m in msgs[:4]] == [bytes(m.data) for m in sample_frames(CODEC, 0, DT)]


def test_traffic_log_without_a_channel_keeps_python_cans_default(tmp_path) -> None:
    path = tmp_path / "d.log"
    log = TrafficLog(path)
    m = sample_frames(CODEC, 0, DT)[0]
    log.log_sent(m)
    log.close()
    assert path.read_text().split()[1] == "vcan0"
    assert m.channel is None  # the frame itself is left as it was


def test_traffic_log_channel_with_spaces_stays_readable(tmp_path) -> None:
    path = tmp_path / "s.log"
    log = TrafficLog(path, channel="my bus")
    log.log_sent(sample_frames(CODEC, 0, DT)[0])
    log.close()
    (m,) = list(read_log(path))
    assert m.channel == "my_bus" and not m.is_rx


def test_hil_run_logs_its_channel_in_a_candump_log(tmp_path, capsys) -> None:
    """``hil run -c vcan7 --log x.log``: the attitude frames it sent name vcan7, not vcan0."""
    channel = "vcan7"
    stop = threading.Event()

    def tool() -> None:
        bus = can.Bus(interface="virtual", channel=channel)
        k = 0
        while not stop.is_set():
            for f in sample_frames(CODEC, k, DT):
                bus.send(f)
            k += 1
            time.sleep(0.002)
        bus.shutdown()

    t = threading.Thread(target=tool, daemon=True)
    t.start()
    path = tmp_path / "run.log"
    try:
        rc = main(
            ["hil", "run", "-i", "virtual", "-c", channel, "--duration", "1", "--log", str(path), "-f", "raw"]
        )
    finally:
        stop.set()
        t.join(timeout=60)
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    lines = path.read_text().splitlines()
    tx = [ln for ln in lines if ln.endswith(" T")]
    assert tx, cap.err
    assert all(ln.split()[1] == channel for ln in lines), [ln for ln in lines if channel not in ln][:3]
    assert any(DB.get_message_by_name("RSS_ATTITUDE").frame_id == m.arbitration_id for m in read_log(path))


# -- defect 10.4: a malformed candump line -------------------------------------------------------


def _damaged_candump(tmp_path: Path, bad: dict[int, str]) -> tuple[Path, Path]:
    """A candump log written by python-can, and a copy with the lines ``bad`` (1-based) replaced."""
    good = tmp_path / "good.log"
    with can.io.CanutilsLogWriter(str(good), channel="can1") as w:
        for m in _tool_frames():
            w.on_message_received(m)
    lines = good.read_text().splitlines(keepends=True)
    for n, text in bad.items():
        lines[n - 1] = text + "\n"
    damaged = tmp_path / "damaged.log"
    damaged.write_text("".join(lines))
    return good, damaged


def test_replay_skips_malformed_candump_lines_and_warns_once(tmp_path, capsys) -> None:
    garbage = "this is no candump line " + "x" * 200
    good, damaged = _damaged_candump(
        tmp_path, {42: garbage, 43: "(1700000000.1) can1 102#ZZZZ R", 250: "(oops)"}
    )
    rc, out, err = _replay(capsys, str(damaged))
    assert rc == 0, err
    assert "samples through raw" in out
    warnings = [ln for ln in err.splitlines() if "warning" in ln]
    assert len(warnings) == 1, err
    w = warnings[0]
    assert str(damaged) in w and "line 42" in w and "3 malformed lines" in w, w
    assert "this is no candump line" in w and "x" * 81 not in w  # the text, cut
    assert "Traceback" not in err and "rssbench: error" not in err
    assert "bad_log_lines 3" in err  # the status line counts them
    res = replay(damaged, CODEC, RawSurvey(FilterConfig(dt_s=DT)), DT)
    intact = replay(good, CODEC, RawSurvey(FilterConfig(dt_s=DT)), DT)
    assert res.status.bad_log_lines == 3 and intact.status.bad_log_lines == 0
    assert res.skipped.count == 3 and res.skipped.first_line == 42
    assert res.status.rx_frames == intact.status.rx_frames - 3
    # the samples go on: sample 10 without its magnetometer and gyro, sample 62 without its magnetometer
    assert len(res.attitude) == len(intact.attitude) == N
    assert res.status.missing_channel == 2


def test_read_log_counts_skipped_lines(tmp_path, capsys) -> None:
    from rssbench.hil.logs import SkippedLines

    _, damaged = _damaged_candump(tmp_path, {1: "", 3: "garbage", 7: "(1.0) can1 1#"})
    skipped = SkippedLines()
    msgs = list(read_log(damaged, skipped=skipped))
    # an empty line is no frame and no error (as candump's reader has it); the frame "1#" is valid
    assert len(msgs) == 4 * N - 2 and skipped.count == 1 and skipped.first_line == 3
    assert skipped.first_text == "garbage"
    assert capsys.readouterr().err == ""  # the caller that counts them says so
    # without a counter (``hil emulate --playback``): the frames, and one warning line on stderr
    assert len(list(read_log(damaged))) == 4 * N - 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("rssbench: warning:") and "line 3: 'garbage'" in err[0], err


def test_a_candump_log_of_garbage_only_is_refused(tmp_path, capsys) -> None:
    path = tmp_path / "junk.log"
    path.write_bytes(b"\x00\xff\xfe binary junk\nmore junk\n")
    rc, _, err = _replay(capsys, str(path))
    assert rc != 0
    _one_error_line(err, "junk.log", "no frames", "2 malformed lines", "line 1")


def test_a_damaged_blf_is_one_error_line_naming_the_file(tmp_path, capsys) -> None:
    """BLF is as it was: a damaged file is an error naming it (no traceback; zlib's error too)."""
    path = _write(tmp_path / "d.blf", _tool_frames(400))
    data = bytearray(path.read_bytes())
    for i in range(300, min(len(data), 2300)):
        data[i] = (i * 151 + 7) % 256
    path.write_bytes(bytes(data))
    rc, _, err = _replay(capsys, str(path))
    assert rc == 2
    _one_error_line(err, "d.blf", "not a readable CAN log")


# -- defect 10.5: an empty log --------------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".log", ".blf", ".asc"])
def test_replay_refuses_an_empty_log(tmp_path, capsys, suffix: str) -> None:
    path = _write(tmp_path / f"empty{suffix}", [])
    assert path.is_file()
    rc, out, err = _replay(capsys, str(path))
    assert rc != 0 and out == ""
    _one_error_line(err, f"empty{suffix}", "no frames")


def test_a_log_of_frames_that_are_not_the_mappings_is_refused(tmp_path, capsys):
    """A log whose frames are all of other IDs (another tool's, without its --mapping) gave
    exit 0 with 0 samples; it is refused with one line naming the file and the expected IDs."""
    from rssbench.cli import main

    path = tmp_path / "other.log"
    with can.Logger(str(path)) as log:
        for k in range(20):
            log.on_message_received(can.Message(timestamp=1000.0 + 0.01 * k, arbitration_id=0x7E0,
                                                is_extended_id=False, data=bytes(8), is_rx=True))  # fmt: skip
    assert main(["hil", "replay", str(path)]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if "error" in line]
    assert len(err) == 1 and "other.log: 20 received frames, no sensor sample" in err[0] and "0x100" in err[0]
