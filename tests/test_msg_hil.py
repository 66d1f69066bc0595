"""``hil``'s messages for logs that cannot be used and runs that got nothing.

- an empty or garbage ``.blf`` says which file and what a log should be (not struct's ``unpack
  requires a buffer of 72 bytes``);
- a BLF shorter than its header says, or a candump log whose last line has no line end, replays
  the frames before the cut with one ``rssbench: warning:`` line saying so (a candump log cut at a
  line end cannot be told from a whole one: no warning there);
- ``hil run`` with no interface given nor configured names ``-i/--interface``;
- ``hil run`` that got no sensor sample warns in one line and exits 1;
- ``hil replay`` of a sender's log (its sensor frames all Tx) says it is one.

Every log is written by python-can's own writers; every bus is python-can's ``virtual`` one.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import can
import pytest
from test_hil_logs_replay import _tool_frames, _write

from rssbench.cli import main
from rssbench.hil.dbc import Codec
from rssbench.hil.logs import TrafficLog

DT = 0.01
CODEC = Codec()
N = 200  #: samples in a test log (4 frames each)


def _frames(n: int = N, rx: bool = True) -> list[can.Message]:
    """``n`` samples of the tool's four frames (test_hil_logs_replay's), received or sent."""
    out = _tool_frames(n)
    for m in out:
        m.is_rx = rx
    return out


def _replay(capsys, path: Path) -> tuple[int, str, list[str]]:
    rc = main(["hil", "replay", str(path), "-f", "raw"])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err.strip().splitlines()


def _one_error(err: list[str]) -> str:
    assert len(err) == 1 and err[0].startswith("rssbench: error: "), err
    return err[0].removeprefix("rssbench: error: ")


def _warnings(err: list[str]) -> list[str]:
    return [line for line in err if "warning" in line]


# -- (a) a .blf that is no log ---------------------------------------------------------------------

BLF_EXPECTED = (
    "expected a BLF (binary logging format) file as python-can's BLFWriter or Vector tools write it"
)


def test_an_empty_blf_names_the_file_and_what_a_log_is(tmp_path, capsys) -> None:
    path = tmp_path / "empty.blf"
    path.write_bytes(b"")
    rc, out, err = _replay(capsys, path)
    assert rc == 2 and out == ""
    assert _one_error(err) == f"{path}: not a readable CAN log: empty file (0 bytes), {BLF_EXPECTED}"


@pytest.mark.parametrize("content", [b"\x17" * 300, b"LOGG"])
def test_a_garbage_blf_names_the_file_and_what_a_log_is(tmp_path, capsys, content) -> None:
    path = tmp_path / "garbage.blf"
    path.write_bytes(content)
    rc, _, err = _replay(capsys, path)
    line = _one_error(err)
    assert rc == 2
    assert line.startswith(f"{path}: not a readable CAN log: ") and line.endswith(BLF_EXPECTED), line


def test_a_blf_with_a_damaged_object_is_one_error_line_not_a_traceback(tmp_path, capsys) -> None:
    """python-can's BLFParseError (an object without its ``LOBJ`` signature) was not caught."""
    path = _write(tmp_path / "damaged.blf", _frames())
    data = bytearray(path.read_bytes())
    data[144:148] = b"XXXX"  # the first object's signature, right after the 144-byte file header
    path.write_bytes(bytes(data))
    rc, _, err = _replay(capsys, path)
    assert rc == 2
    assert _one_error(err).startswith(f"{path}: not a readable CAN log: BLFParseError, expected a BLF")


# -- (b) a log cut short ---------------------------------------------------------------------------


def test_a_cut_blf_replays_up_to_the_cut_and_warns_once(tmp_path, capsys) -> None:
    whole = _write(tmp_path / "whole.blf", _frames())
    data = whole.read_bytes()
    cut = tmp_path / "cut.blf"
    cut.write_bytes(data[: len(data) * 2 // 3])
    with can.LogReader(str(cut)) as reader:
        n = sum(1 for _ in reader)  # what python-can reads of it
    assert 0 < n < 4 * N
    rc, out, err = _replay(capsys, cut)
    assert rc == 0, err
    assert "samples through raw" in out
    (warning,) = _warnings(err)
    said = f"rssbench: warning: {cut}: the log ended mid-frame after {n} frames ("
    assert warning.startswith(said), warning
    assert f"{len(data) * 2 // 3} of its header's {len(data)} bytes" in warning
    assert "rssbench: error" not in "\n".join(err)
    # the whole file: no warning
    rc, _, err = _replay(capsys, whole)
    assert rc == 0 and _warnings(err) == [], err


def test_a_blf_that_lost_only_its_padding_is_whole(tmp_path, capsys) -> None:
    """A BLF shorter than its header says by a few bytes after its last object (the padding):
    every object the header counts is read, so it is no cut and no warning."""
    whole = _write(tmp_path / "whole.blf", _frames())
    with can.LogReader(str(whole)) as reader:
        n, count = sum(1 for _ in reader), reader.object_count
    data = whole.read_bytes()
    trimmed = tmp_path / "trimmed.blf"
    for cut in range(1, 16):  # as many bytes as python-can still reads every object from
        trimmed.write_bytes(data[:-cut])
        with can.LogReader(str(trimmed)) as reader:
            if sum(1 for _ in reader) < n:
                break
            kept = cut
    assert n >= count > 0 and kept >= 1
    trimmed.write_bytes(data[:-kept])
    rc, _, err = _replay(capsys, trimmed)
    assert rc == 0 and _warnings(err) == [], err


def test_a_blf_cut_before_its_first_frame_is_one_error_line(tmp_path, capsys) -> None:
    whole = _write(tmp_path / "whole.blf", _frames())
    cut = tmp_path / "stub.blf"
    cut.write_bytes(whole.read_bytes()[:150])
    rc, _, err = _replay(capsys, cut)
    assert rc == 2
    said = f"{cut}: not a readable CAN log: cut before its first frame (150 of its"
    assert _one_error(err).startswith(said)


def test_a_candump_log_cut_mid_line_replays_up_to_the_cut_and_warns_once(tmp_path, capsys) -> None:
    whole = _write(tmp_path / "whole.log", _frames())
    text = whole.read_text()
    cut = tmp_path / "cut.log"
    cut.write_text(text[:-9])  # into the last frame's data
    rc, out, err = _replay(capsys, cut)
    assert rc == 0, err
    assert "samples through raw" in out
    (warning,) = _warnings(err)
    said = f"rssbench: warning: {cut}: the log ended mid-frame after {4 * N - 1} frames (its last line "
    assert warning.startswith(said + "has no line end: "), warning
    assert "bad_log_lines" not in "\n".join(err)  # a cut, not a malformed line
    # cut at a line end: nothing tells it from a whole log (no footer, no count)
    at_line = tmp_path / "at_line.log"
    at_line.write_text("".join(text.splitlines(keepends=True)[:-1]))
    rc, _, err = _replay(capsys, at_line)
    assert rc == 0 and _warnings(err) == [], err


# -- (c), (d) hil run ------------------------------------------------------------------------------


def test_hil_run_without_an_interface_names_the_flag(tmp_path, capsys, monkeypatch) -> None:
    if Path("/etc/can.conf").exists():
        pytest.skip("this machine has a python-can configuration file")
    for key in list(os.environ):
        if key.startswith("CAN_"):
            monkeypatch.delenv(key)
    monkeypatch.setenv("HOME", str(tmp_path))  # no ~/.canrc
    monkeypatch.chdir(tmp_path)
    rc = main(["hil", "run", "-f", "raw", "--duration", "1", "--log", str(tmp_path / "run.blf")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert _one_error(err).startswith(
        "hil run: no CAN interface given: expected -i/--interface (e.g. socketcan, virtual)"
    )


def test_hil_run_that_receives_no_sensor_frame_warns_and_exits_1(tmp_path, capsys) -> None:
    channel = f"msg-lonely-{os.getpid()}"
    out = tmp_path / "att.csv"
    argv = ["hil", "run", "-i", "virtual", "-c", channel, "--duration", "0.3", "-f", "raw"]
    rc = main([*argv, "--log", str(tmp_path / "run.blf"), "-o", str(out)])
    cap = capsys.readouterr()
    assert rc == 1, cap.err
    (warning,) = _warnings(cap.err.splitlines())
    said = r"rssbench: warning: hil run: no sensor frame received in \d+\.\d s on virtual "
    said += re.escape(channel) + ", "
    assert re.match(said, warning), warning
    assert "0x100, 0x101, 0x102, 0x103" in warning and "exit status 1" in warning
    assert "rssbench: error" not in cap.err and "Traceback" not in cap.err


# -- (e) a sender's log ----------------------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".blf", ".log", ".asc"])
def test_replaying_a_senders_log_says_it_is_one(tmp_path, capsys, suffix) -> None:
    """The emulator logs what it sends as Tx (TrafficLog.log_sent): a replay receives nothing."""
    path = tmp_path / f"emulate{suffix}"
    log = TrafficLog(path, channel="vcan0")
    for m in _frames(20, rx=True):
        log.log_sent(m)
    log.close()
    rc, out, err = _replay(capsys, path)
    assert rc == 2 and out == ""
    line = _one_error(err)
    assert line.startswith(f"{path}: 0 received frames, no sensor sample among them"), line
    assert "its 80 sensor frames are all sent ones, Tx: a sender's log" in line
    assert "`hil run --log`" in line and "`hil emulate --playback`" in line


def test_a_log_of_other_frames_gets_no_senders_hint(tmp_path, capsys) -> None:
    path = tmp_path / "other.log"
    other = [
        can.Message(timestamp=1.0 + 0.01 * k, arbitration_id=0x7E0, is_extended_id=False, data=bytes(8))
        for k in range(10)
    ]
    for m in other:
        m.is_rx = False
    _write(path, other)
    rc, _, err = _replay(capsys, path)
    assert rc == 2
    line = _one_error(err)
    assert "sender's log" not in line and "another tool's log needs its --mapping" in line
