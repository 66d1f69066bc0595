"""Traffic logs with python-can's own writers and readers: BLF (default), ASC, candump ``.log``.

Every frame a run receives is logged from the receive thread before it is decoded, and every
frame it sends right after sending, marked ``is_rx = False`` (BLF and ASC keep the direction as
``Rx``/``Tx``, candump as ``R``/``T``). ASC is written with absolute timestamps
(``relative_timestamp=False`` on reading) so that a replay sees the live run's bus times.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from pathlib import Path

import can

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

    def __init__(self, path: str | Path) -> None:
        self.path = check_log_path(path, reading=False)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"{self.path}: cannot create its folder: {exc}") from None
        self._writer = can.Logger(str(self.path))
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


def read_log(path: str | Path) -> Iterator[can.Message]:
    """The frames of a log in file order, bus timestamps as recorded."""
    p = check_log_path(path, reading=True)
    kwargs = {"relative_timestamp": False} if p.suffix.lower() == ".asc" else {}
    try:
        reader = can.LogReader(str(p), **kwargs)
    except Exception as exc:
        raise InputError(f"{p}: not a readable CAN log: {exc}") from None
    try:
        yield from reader
    except (ValueError, OSError, EOFError) as exc:
        raise InputError(f"{p}: not a readable CAN log: {exc}") from None
    finally:
        reader.stop()
