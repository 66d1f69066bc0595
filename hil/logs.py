"""Traffic logs with python-can's own writers and readers: BLF (default), ASC, candump ``.log``.

Every frame a run receives is logged from the receive thread before it is decoded, and every
frame it sends right after sending, marked ``is_rx = False`` (BLF and ASC keep the direction as
``Rx``/``Tx``, candump as ``R``/``T``). ASC is written with absolute timestamps
(``relative_timestamp=False`` on reading) so that a replay sees the live run's bus times.

A candump log names the bus's channel on every line: :class:`TrafficLog` writes the channel it was
made with for a frame without one (every frame this side sends, and those of an interface that
leaves it unset), not python-can's default ``vcan0``. A malformed candump line is skipped and counted
(:class:`SkippedLines`), the lines after it are read on; a damaged BLF or ASC is an error naming
the file. A log cut short (a logger that lost power: a BLF shorter than its header says, a candump
or ASC log whose last line has no line end) gives its frames up to the cut and one warning (a
caller that says more, ``hil replay`` of a log cut before any sensor frame, takes the cut in
:class:`LogCut` and says it in its own one line).
"""

from __future__ import annotations

import locale
import re
import struct
import sys
import threading
import zlib
from collections.abc import Generator, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import can
from can.io.blf import BLFParseError

from rssbench.errors import InputError

#: the log formats rssbench writes and reads (python-can's suffixes)
LOG_SUFFIXES = (".blf", ".asc", ".log")


def check_log_path(path: str | Path, *, reading: bool) -> Path:
    """A log path with a supported suffix (and, for reading, an existing file)."""
    p = Path(path)
    if p.suffix.lower() not in LOG_SUFFIXES:
        raise InputError(f"{p}: log suffix {p.suffix!r}, expected one of {list(LOG_SUFFIXES)}")
    if reading and not p.is_file():
        raise InputError(f"{p}: no such log file")
    return p


class TrafficLog(can.Listener):
    """A thread-safe ``can.Logger`` that outlives the Notifiers it is attached to.

    ``Notifier.stop()`` stops its listeners; this one ignores that (a reconnect makes a new
    Notifier), and closes the file only in :meth:`close`.
    """

    def __init__(self, path: str | Path, channel: str | int | None = None) -> None:
        """``channel``: the bus's channel, which a candump log names for the frames that carry none
        (None: python-can's default, ``vcan0``). BLF and ASC number their channels: python-can's
        defaults there."""
        self.path = check_log_path(path, reading=False)
        self.channel = _log_channel(channel)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"{self.path}: cannot create its folder: {exc}") from None
        candump = self.path.suffix.lower() == ".log"
        kwargs = {"channel": self.channel} if candump and self.channel is not None else {}
        self._writer = can.Logger(str(self.path), **kwargs)
        self._lock = threading.Lock()
        self.count = 0
        self._closed = False

    def on_message_received(self, msg: can.Message) -> None:
        with self._lock:
            if not self._closed:
                self._writer.on_message_received(msg)
                self.count += 1

    def log_sent(self, msg: can.Message) -> None:
        """Log a frame this side sent (python-can buses do not echo it back)."""
        msg.is_rx = False
        self.on_message_received(msg)

    def on_error(self, exc: Exception) -> None:  # the runner handles bus errors
        pass

    def stop(self) -> None:  # a Notifier stopping must not close the file
        pass

    def close(self) -> None:
        with self._lock:
            if not self._closed:
                self._closed = True
                self._writer.stop()


def _log_channel(channel: str | int | None) -> str | int | None:
    """A channel name a candump line can hold (one word: blanks become ``_``); None if empty."""
    if channel is None or isinstance(channel, int):
        return channel
    name = re.sub(r"\s+", "_", str(channel).strip())
    return name or None


#: the longest part of a skipped line a warning quotes
QUOTE_CHARS = 80


@dataclass
class SkippedLines:
    """The malformed lines of a candump log that :func:`read_log` skipped."""

    count: int = 0
    first_line: int = 0  #: number (1-based) of the first one
    first_text: str = ""  #: its text, cut to :data:`QUOTE_CHARS`

    def add(self, number: int, text: str) -> None:
        if not self.count:
            text = text.rstrip("\r\n")
            self.first_line = number
            self.first_text = text if len(text) <= QUOTE_CHARS else text[: QUOTE_CHARS - 3] + "..."
        self.count += 1

    def describe(self) -> str:
        """``N malformed line(s) skipped, the first at line L: 'text'``"""
        s = "s" if self.count != 1 else ""
        first = f"the first at line {self.first_line}: {self.first_text!r}"
        return f"{self.count} malformed line{s} skipped, {first}"

    def warning(self, path: str | Path) -> str:
        """The one warning line for ``path``."""
        return f"{path}: {self.describe()}, expected candump -L lines '(time) channel ID#DATA [R|T]'"


class _NumberedLines:
    """A text file's lines for python-can's candump and ASC readers, counted; the reader's ``stop``
    (which closes its file) leaves the file open, for a new reader after a malformed line. A last
    line without its line end (a file cut there: python-can, candump and Vector tools end every
    line) is held back in ``held``, not handed to the reader (its frame may be cut inside its
    data)."""

    def __init__(self, file) -> None:
        self.file = file
        self.number = 0
        self.text = ""
        self.held: str | None = None

    def __iter__(self) -> _NumberedLines:
        return self

    def __next__(self) -> str:
        self.text = next(self.file)
        self.number += 1
        if not self.text.endswith("\n"):
            self.held = self.text
            raise StopIteration
        return self.text

    def close(self) -> None:
        pass


class _CutLine(NamedTuple):
    """The last line of a text log, without its line end: where the file was cut."""

    number: int  #: its number (1-based)
    text: str
    frames: int  #: the frames read before it

    def why(self) -> str:
        """``its last line has no line end: line N: 'text'`` (the text cut to :data:`QUOTE_CHARS`)"""
        text = self.text if len(self.text) <= QUOTE_CHARS else self.text[: QUOTE_CHARS - 3] + "..."
        return f"its last line has no line end: line {self.number}: {text!r}"


@dataclass
class LogCut:
    """Where :func:`read_log` found a log cut short, for a caller that says it itself (the
    frames before the cut were read; ``found`` False: the log was whole)."""

    found: bool = False
    at: str = ""  #: where: ``line N`` (a text log), ``byte N`` (a BLF: its size)
    why: str = ""  #: how it shows (the warning's parenthesis)
    frames: int = 0  #: frames read before the cut

    def warning(self, path: str | Path) -> str:
        """The one warning line for ``path`` (without ``rssbench: warning:``)."""
        return (
            f"{path}: the log ended mid-frame after {self.frames} frames ({self.why}); "
            "the frames before the cut are used"
        )


def _read_candump(p: Path, skipped: SkippedLines) -> Generator[can.Message, None, _CutLine | None]:
    """python-can's candump reader line after line; a line it cannot parse is skipped and counted.
    A last line without its line end after frames is a cut: it is not read, and the reading
    returns it (None: not cut)."""
    frames = 0
    with p.open(encoding="utf-8", errors="replace") as f:
        lines = _NumberedLines(f)
        while True:
            try:
                for msg in can.CanutilsLogReader(lines):
                    frames += 1
                    yield msg
                break
            except (ValueError, IndexError):  # this line only: the next reader goes on after it
                skipped.add(lines.number, lines.text)
    if lines.held is None:
        return None
    if frames:
        return _CutLine(lines.number, lines.held, frames)
    try:  # a log of one line without its end: read as any line
        yield from can.CanutilsLogReader(_NumberedLines(iter([lines.held + "\n"])))
    except (ValueError, IndexError):
        skipped.add(lines.number, lines.held)
    return None


#: what a log of each suffix is expected to be (the error that refuses one says it)
_EXPECTED = {
    ".blf": "a BLF (binary logging format) file as python-can's BLFWriter or Vector tools write it",
    ".asc": "an ASC text log as python-can's ASCWriter or Vector tools write it",
    ".log": "a candump -L text log as python-can's CanutilsLogWriter or candump write it",
}


#: the line an ASC log ends with (python-can's ASCWriter and Vector tools write it), lower case
_ASC_FOOTER = "end triggerblock"


def _read_asc(p: Path) -> Generator[can.Message, None, _CutLine | None]:
    """python-can's ASC reader (absolute timestamps) over the file's lines. A last line without
    its line end is a cut: it is not read (a frame cut inside its data would be read with the
    bytes before the cut), and the reading returns it (None: not cut, or cut in the
    ``End TriggerBlock`` line after the last frame: no frame lost). A file with no frame before
    such a line is a cut only where its header begins (``date ...``); any other is read whole,
    as python-can reads it (a garbage file stays the error or the empty log it was)."""
    frames = 0
    with p.open(encoding=locale.getpreferredencoding(False)) as f:  # python-can's encoding
        lines = _NumberedLines(f)
        reader = can.ASCReader(lines, relative_timestamp=False)
        for msg in reader:
            frames += 1
            yield msg
    held = lines.held
    if held is None or _ASC_FOOTER.startswith(held.strip().lower()):  # "" too: nothing cut
        return None
    if frames or reader.date is not None or held.lstrip().lower().startswith("date"):
        return _CutLine(lines.number, held, frames)
    with can.ASCReader(str(p), relative_timestamp=False) as whole:
        yield from whole
    return None


def _unreadable(p: Path, exc: BaseException) -> InputError:
    """``FILE: not a readable CAN log: WHY, expected WHAT`` (an empty file says so)."""
    try:
        empty = p.stat().st_size == 0
    except OSError:
        empty = False
    why = "empty file (0 bytes)" if empty else (str(exc).splitlines() or [type(exc).__name__])[0]
    return InputError(f"{p}: not a readable CAN log: {why}, expected {_EXPECTED[p.suffix.lower()]}")


def _note_cut(p: Path, cut: LogCut | None, at: str, why: str, frames: int) -> None:
    """The cut into ``cut``; without one, the warning line on stderr."""
    if cut is None:
        print(f"rssbench: warning: {LogCut(True, at, why, frames).warning(p)}", file=sys.stderr, flush=True)
    else:
        cut.found, cut.at, cut.why, cut.frames = True, at, why, frames


def read_log(
    path: str | Path, skipped: SkippedLines | None = None, cut: LogCut | None = None
) -> Iterator[can.Message]:
    """The frames of a log in file order, bus timestamps as recorded.

    A malformed line of a candump ``.log`` is skipped and counted in ``skipped``; without
    ``skipped``, one warning line on stderr at the end says how many and which was the first.
    A log cut short (a BLF shorter than its header says, a candump or ASC log whose last line is
    cut before its line end) gives its frames up to the cut and, where it was cut is noted in
    ``cut``, or without ``cut`` one warning line on stderr says so; one cut before its first
    frame is an error."""
    p = check_log_path(path, reading=True)
    if p.suffix.lower() == ".log":
        own = skipped if skipped is not None else SkippedLines()
        try:
            line = yield from _read_candump(p, own)
        except OSError as exc:
            raise _unreadable(p, exc) from None
        if skipped is None and own.count:
            print(f"rssbench: warning: {own.warning(p)}", file=sys.stderr, flush=True)
        if line is not None:
            _note_cut(p, cut, f"line {line.number}", line.why(), line.frames)
        return
    if p.suffix.lower() == ".asc":
        try:
            line = yield from _read_asc(p)
        except (ValueError, IndexError, OverflowError, OSError) as exc:  # a damaged ASC, undecodable too
            raise _unreadable(p, exc) from None
        if line is not None and not line.frames:
            raise InputError(
                f"{p}: not a readable CAN log: cut before its first frame ({line.why()}), "
                f"expected {_EXPECTED['.asc']}"
            )
        if line is not None:
            _note_cut(p, cut, f"line {line.number}", line.why(), line.frames)
        return
    try:
        reader = can.LogReader(str(p))
    except Exception as exc:
        raise _unreadable(p, exc) from None
    frames = 0
    try:
        for msg in reader:
            frames += 1
            yield msg
    except (ValueError, OSError, EOFError, struct.error, zlib.error, BLFParseError) as exc:  # a damaged BLF
        if _blf_cut(p, reader, frames) is None:
            raise _unreadable(p, exc) from None
    finally:
        reader.stop()
    if (short := _blf_cut(p, reader, frames)) is not None:
        if not frames:
            raise InputError(
                f"{p}: not a readable CAN log: cut before its first frame ({short}), "
                f"expected {_EXPECTED['.blf']}"
            )
        _note_cut(p, cut, f"byte {p.stat().st_size}", short, frames)


def _blf_cut(p: Path, reader, frames: int) -> str | None:
    """How much of a BLF is there, where it is shorter than its header says and fewer than the
    objects it counts were read (``frames``) (None: it is not; a log whose writer never closed
    it says less than it holds)."""
    said = getattr(reader, "file_size", None)  # a BLF's header: the file's size when it was closed
    if p.suffix.lower() != ".blf" or not isinstance(said, int):
        return None
    size = p.stat().st_size
    if size >= said:
        return None
    count = getattr(reader, "object_count", None)
    if isinstance(count, int) and count > 0 and frames >= count:
        return None  # every object the header counts was read: only the padding after them is gone
    return f"{size} of its header's {said} bytes" + (f"; the header counts {count} objects" if count else "")
