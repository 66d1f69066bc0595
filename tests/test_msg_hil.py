"""``hil``'s messages for logs that cannot be used and runs that got nothing.

- an empty or garbage ``.blf`` says which file and what a log should be (not struct's ``unpack
  requires a buffer of 72 bytes``);
- a BLF shorter than its header says, or a candump or ASC log whose last line has no line end,
  replays the frames before the cut with one ``rssbench: warning:`` line saying so (a text log cut
  at a line end cannot be told from a whole one: no warning there); an ASC cut in its header or
  before its first frame, or damaged, is one error line;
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


ASC_EXPECTED = "expected an ASC text log as python-can's ASCWriter or Vector tools write it"


def _asc_lines(tmp_path: Path) -> tuple[list[str], int]:
    """The lines of an ASC of ``_frames()`` (python-can's ASCWriter), and the index of the line of
    its first frame (the header before it, ``End TriggerBlock`` after the last)."""
    lines = _write(tmp_path / "whole.asc", _frames()).read_text().splitlines(keepends=True)
    first = len(lines) - 1 - 4 * N
    assert lines[first - 1].strip().endswith("Start of measurement")
    assert lines[-1].strip() == "End TriggerBlock"
    return lines, first


@pytest.mark.parametrize("k", [437, 4 * N - 1])  # frames before the cut: a middle one's line, the last's
@pytest.mark.parametrize("keep", [5, 22, -9])  # the cut: into the time, after the ID, into the data
def test_an_asc_cut_mid_line_replays_up_to_the_cut_and_warns_once(tmp_path, capsys, k, keep) -> None:
    """An ASC cut inside a frame's line (a logger that lost power): before, the cut frame was read
    with the bytes before the cut (``bad_dlc 1``) or dropped, without a word."""
    from rssbench.hil.logs import read_log

    lines, first = _asc_lines(tmp_path)
    cut = tmp_path / "cut.asc"
    cut.write_text("".join(lines[: first + k]) + lines[first + k][:keep])
    written = _frames()
    got = list(read_log(cut))
    assert len(got) == k
    assert [(m.arbitration_id, bytes(m.data)) for m in got] == [
        (m.arbitration_id, bytes(m.data)) for m in written[:k]
    ]
    (warning,) = _warnings(capsys.readouterr().err.splitlines())
    said = f"rssbench: warning: {cut}: the log ended mid-frame after {k} frames (its last line has no "
    said += f"line end: line {first + k + 1}: {lines[first + k][:keep]!r}); "
    said += "the frames before the cut are used"
    assert warning == said
    rc, out, err = _replay(capsys, cut)
    assert rc == 0, err
    assert "samples through raw" in out
    assert _warnings(err) == [said]
    status = next(line for line in err if "replayed" in line)
    assert f"rx_frames {k}," in status and "bad_dlc 0," in status, status
    assert "rssbench: error" not in "\n".join(err) and "Traceback" not in "\n".join(err)


def test_an_asc_cut_at_a_line_end_or_in_its_last_line_is_whole(tmp_path, capsys) -> None:
    """Cut at a line end, or in ``End TriggerBlock`` after the last frame: no frame lost, no warning."""
    lines, first = _asc_lines(tmp_path)
    cut = tmp_path / "cut.asc"
    for text, frames in [
        ("".join(lines[: first + 300]), 300),
        ("".join(lines[:-1]), 4 * N),
        ("".join(lines)[:-6], 4 * N),
        ("".join(lines).rstrip("\n"), 4 * N),
    ]:
        cut.write_text(text)
        rc, _, err = _replay(capsys, cut)
        assert rc == 0 and _warnings(err) == [], err
        status = next(line for line in err if "replayed" in line)
        assert f"rx_frames {frames}," in status, err


@pytest.mark.parametrize("where", ["date", "header", "first frame"])
def test_an_asc_cut_before_its_first_frame_is_one_error_line(tmp_path, capsys, where) -> None:
    lines, first = _asc_lines(tmp_path)
    text = {
        "date": lines[0][:10],
        "header": lines[0] + lines[1][:5],
        "first frame": "".join(lines[:first]) + lines[first][:-9],
    }[where]
    cut = tmp_path / "cut.asc"
    cut.write_text(text)
    rc, out, err = _replay(capsys, cut)
    assert rc == 2 and out == ""
    line = _one_error(err)
    said = f"{cut}: not a readable CAN log: cut before its first frame (its last line has no line end: line "
    assert line.startswith(said) and line.endswith(f"), {ASC_EXPECTED}"), line


@pytest.mark.parametrize("damage", ["bad byte", "binary"])
def test_a_damaged_asc_is_one_error_line_naming_the_file(tmp_path, capsys, damage) -> None:
    lines, first = _asc_lines(tmp_path)
    path = tmp_path / "damaged.asc"
    if damage == "bad byte":  # a frame's data byte that is no hex number
        lines[first + 10] = lines[first + 10][:-3] + "ZZ\n"
        path.write_text("".join(lines))
    else:
        path.write_bytes(bytes((i * 151 + 7) % 256 for i in range(3000)))
    rc, _, err = _replay(capsys, path)
    assert rc == 2
    line = _one_error(err)
    assert line.startswith(f"{path}: not a readable CAN log: ") and line.endswith(ASC_EXPECTED), line


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf"])
def test_a_log_cut_after_frames_none_a_sensors_is_one_error_line(tmp_path, capsys, suffix: str) -> None:
    """A log cut short after frames of another tool only: before, the cut's warning and then the
    error "no sensor sample" (two lines); now one error line that says both, and exit status 2."""
    other = [
        can.Message(timestamp=1.7e9 + 0.01 * k, arbitration_id=0x7E0, is_extended_id=False,
                    data=bytes([k % 256] * 8), is_rx=True)
        for k in range(4 * N)
    ]  # fmt: skip
    whole = _write(tmp_path / f"whole{suffix}", other)
    cut = tmp_path / f"cut{suffix}"
    if suffix == ".blf":
        data = whole.read_bytes()
        size = len(data) * 2 // 3
        cut.write_bytes(data[:size])
        with can.LogReader(str(cut)) as reader:
            n = sum(1 for _ in reader)  # what python-can reads of it
        at = f"cut at byte {size} ({size} of its header's {len(data)} bytes"
    else:
        lines = whole.read_text().splitlines(keepends=True)
        last = len(lines) - (2 if suffix == ".asc" else 1)  # the last frame's line (ASC: its footer after)
        cut.write_text("".join(lines[:last]) + lines[last][:-9])  # into its data
        n = 4 * N - 1
        at = f"cut at line {last + 1} (its last line has no line end: line {last + 1}: {lines[last][:-9]!r})"
    assert 0 < n < 4 * N
    rc, out, err = _replay(capsys, cut)
    assert rc == 2 and out == ""
    line = _one_error(err)  # (no warning line before it, no traceback)
    assert line.startswith(f"{cut}: {at}"), line
    assert f"none of the {n} received frames before the cut is a sensor's" in line, line
    assert "expected the mapping's sensor frames (IDs 0x100, 0x101, 0x102, 0x103;" in line, line
    # a whole log of the same frames: the error as it was, no cut in it
    rc, _, err = _replay(capsys, whole)
    assert rc == 2
    assert _one_error(err).startswith(f"{whole}: {4 * N} received frames, no sensor sample among them")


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
