"""Link health: counters of everything that went wrong on the bus, and the flags sent with the attitude.

The attitude frame's 16-bit ``Quality`` signal carries the filter's own flags
(:class:`rssbench.sim.stream.Quality`, bits 0-7) and the link flags below (bits 8-15). A link
flag is set on the first attitude frame after the event and cleared after it: the tool sees
each event once, and :class:`HilStatus` keeps the totals.
"""

from __future__ import annotations

import enum
from dataclasses import asdict, dataclass, field


class LinkFlag(enum.IntFlag):
    """Bits 8-15 of the attitude frame's ``Quality`` signal."""

    OK = 0
    ACCEL_STALE = 1 << 8  #: no accelerometer frame for ``stale_periods`` samples: attitude held
    CHANNEL_MISSING = 1 << 9  #: magnetometer, gyro or status of this sample missing or stale (NaN passed)
    COUNTER_GAP = 1 << 10  #: samples lost (a sample counter skipped)
    REPEAT = 1 << 11  #: a repeated, late or out-of-order frame was dropped
    CHECKSUM = 1 << 12  #: a frame with a bad checksum was dropped
    BAD_FRAME = 1 << 13  #: a frame with the wrong DLC (or undecodable) was dropped
    BUS_RECOVERED = 1 << 14  #: the bus went away and was reopened (or a send failed)
    BACKLOG = 1 << 15  #: the runner is more than ``backlog_limit`` frames behind the bus


#: the filter's flags that fit bits 0-7 of the attitude frame's ``Quality`` (all but ``GAP``)
FILTER_BITS = 0xFF
_FILTER_GAP = 256  #: ``rssbench.sim.stream.Quality.GAP`` (bit 8 in output files)


def wire_quality(filter_quality: int, link: int = 0) -> int:
    """The attitude frame's 16-bit ``Quality``: the filter's flags in bits 0-7, the link's in
    8-15. The filter's ``GAP`` (time ran on beyond ``GAP_FACTOR`` intervals: in files, bit 8) goes
    out as ``COUNTER_GAP`` (bit 10: on a bus, samples lost), never as bit 8, which on the wire
    says "accelerometer stale, attitude held" (before, every sample after a gap said so)."""
    q = int(filter_quality)
    out = q & FILTER_BITS
    if q & _FILTER_GAP:
        out |= LinkFlag.COUNTER_GAP
    return (out | int(link)) & 0xFFFF


#: flags that depend on wall-clock events, not on the frames: ``hil replay`` cannot reproduce them
LIVE_ONLY = LinkFlag.ACCEL_STALE | LinkFlag.BUS_RECOVERED | LinkFlag.BACKLOG

#: which counter raises which flag
KIND_FLAGS = {
    "bad_dlc": LinkFlag.BAD_FRAME,
    "bad_frame": LinkFlag.BAD_FRAME,
    "checksum": LinkFlag.CHECKSUM,
    "unknown_id": LinkFlag.OK,  # other traffic on a shared bus is normal: counted only
}


@dataclass
class HilStatus:
    """Counters of a run (live or replay). Printed on stderr and returned by the runner."""

    rx_frames: int = 0
    sensor_frames: int = 0  #: received frames with a sensor ID of the DBC (good or bad)
    tx_frames: int = 0
    logged_frames: int = 0
    unknown_id: int = 0
    bad_dlc: int = 0
    bad_frame: int = 0
    checksum: int = 0
    saturated: int = 0  #: sensor frames with a raw value at a range limit
    counter_gaps: int = 0  #: sensor frames missing according to the counters (all channels)
    repeats: int = 0
    late: int = 0  #: frames of a sample already sent on
    samples: int = 0  #: SensorFrames assembled and stepped through the filter
    missing_channel: int = 0  #: samples sent to the filter with a NaN channel
    accel_stale_events: int = 0
    heartbeats: int = 0  #: held attitude frames sent while the accelerometer was stale
    commands: int = 0  #: rib / steering commands received (emulator)
    bus_errors: int = 0
    reconnects: int = 0
    send_errors: int = 0
    internal_errors: int = 0  #: exceptions caught in the receive path (should stay 0)
    non_finite: int = 0  #: estimates with a non-finite angle (sent as not available)
    backlog_max: int = 0
    rate_mismatch: int = 0  #: status frames whose SampleRate differs from the configured rate
    bad_log_lines: int = 0  #: malformed candump lines a replay skipped (replay only)
    last_error: str = ""
    per_channel_gaps: dict[str, int] = field(default_factory=dict)

    def count(self, kind: str, n: int = 1) -> None:
        setattr(self, kind, getattr(self, kind) + n)

    def as_dict(self) -> dict:
        return asdict(self)

    def summary(self) -> str:
        """One line of the counters that matter (``bad_log_lines``, a replay's, only when not 0)."""
        keys = (
            "rx_frames",
            "tx_frames",
            "samples",
            "counter_gaps",
            "repeats",
            "late",
            "checksum",
            "bad_dlc",
            "bad_frame",
            "unknown_id",
            "saturated",
            "missing_channel",
            "non_finite",
            "accel_stale_events",
            "heartbeats",
            "bus_errors",
            "reconnects",
            "send_errors",
            "internal_errors",
        )
        if self.bad_log_lines:
            keys += ("bad_log_lines",)
        return ", ".join(f"{k} {getattr(self, k)}" for k in keys)
