"""A faulty tool on a ``virtual`` bus: wrong DLC, unknown IDs, counter gaps and repeats, checksum
errors, saturation, a stale sensor, the bus going away; and a fuzz of random frames."""

from __future__ import annotations

import threading
import time

import can
import numpy as np
import pytest
from hilkit import DB, WAIT_S, RunnerThread, drain, drain_queued, sample_frames, wait_for

from rssbench.hil.dbc import Codec, FrameError
from rssbench.hil.logs import read_log
from rssbench.hil.status import LIVE_ONLY, LinkFlag
from rssbench.sim.stream import Quality

DT = 0.01
CODEC = Codec()


def quality_by_counter(msgs: list[can.Message]) -> dict[int, int]:
    """Quality of each sample's attitude (held frames left out), decoded by cantools: an
    RSS_ATTITUDE frame is followed by the RSS_ATTITUDE_SIGMA frame carrying its counter."""
    att, sig = DB.get_message_by_name("RSS_ATTITUDE"), DB.get_message_by_name("RSS_ATTITUDE_SIGMA")
    out: dict[int, int] = {}
    pending = last = None
    for m in msgs:
        if m.arbitration_id == att.frame_id:
            pending = att.decode(bytes(m.data), scaling=False)["Quality"]
        elif m.arbitration_id == sig.frame_id and pending is not None:
            if not pending & LinkFlag.ACCEL_STALE:
                c = sig.decode(bytes(m.data), scaling=False)["Counter"]
                k = c if last is None else last + (c - last) % 256  # unwrap the 8-bit counter
                out.setdefault(k, pending)
                last = k
            pending = None
    return out


def test_faults_are_counted_flagged_and_the_runner_keeps_going(tmp_path) -> None:
    channel = "hil-faults"
    rt = RunnerThread(channel, tmp_path / "faults.log", "raw", DT)
    tool = can.Bus(interface="virtual", channel=channel)
    received: list[can.Message] = []
    sent = 0
    for k in range(300):
        frames = sample_frames(CODEC, k, DT)
        if k == 50:
            bad = frames[0]
            tool.send(can.Message(arbitration_id=bad.arbitration_id, is_extended_id=False, data=bad.data[:6]))
            sent += 1
        if k == 60:
            for _ in range(3):
                tool.send(can.Message(arbitration_id=0x555, is_extended_id=False, data=bytes(8)))
                sent += 1
        if k in (70, 71, 72):
            continue  # three samples lost
        if k == 80:
            frames.insert(1, frames[0])  # the accelerometer frame twice
        if k == 90:
            m = frames[1]
            frames[1] = can.Message(
                arbitration_id=m.arbitration_id,
                is_extended_id=False,
                data=bytes([m.data[0] ^ 0x10]) + m.data[1:],
            )
        if k == 100:
            frames[0] = CODEC.encode("accel", {"x": 1000.0, "y": 0.0, "z": 9.0}, counter=k)
        if k == 150:  # the tool goes quiet until the runner holds its attitude (accelerometer stale)
            assert wait_for(lambda n=sent: rt.runner.status.rx_frames == n)
            h = rt.runner.status.heartbeats
            assert wait_for(lambda h=h: rt.runner.status.heartbeats > h)
        for f in frames:
            tool.send(f)
            sent += 1
        time.sleep(0.001)
        received.extend(drain(tool, 1e-4))
    assert wait_for(lambda: rt.runner.status.rx_frames == sent)
    h = rt.runner.status.heartbeats  # ... and once more at the end
    assert wait_for(lambda: rt.runner.status.accel_stale_events >= 2 and rt.runner.status.heartbeats > h)
    rt.stop()
    received.extend(drain_queued(tool))  # all the runner sent (stopped: it sends no more)
    tool.shutdown()
    st = rt.runner.status
    assert rt.thread.is_alive() is False and st.internal_errors == 0, st.last_error
    assert (st.bad_dlc, st.unknown_id, st.checksum, st.repeats, st.saturated) == (1, 3, 1, 1, 1)
    assert st.counter_gaps == 4 * 3 + 1  # three samples of four channels, then the bad mag frame
    assert st.samples == 297 and st.missing_channel == 1
    assert st.accel_stale_events >= 2 and st.heartbeats >= 2  # the pause at 150 and the end
    q = quality_by_counter(received)
    assert len(q) == 297
    link = {k: v & 0xFF00 & ~int(LIVE_ONLY) for k, v in q.items()}  # frame-derived flags
    assert link[50] == LinkFlag.BAD_FRAME
    assert link[73] == LinkFlag.COUNTER_GAP
    assert link[80] == LinkFlag.REPEAT
    assert link[90] == LinkFlag.CHECKSUM | LinkFlag.CHANNEL_MISSING
    assert link[91] == LinkFlag.COUNTER_GAP  # the magnetometer's counter jumped 89 -> 91
    assert q[100] & Quality.SATURATED
    flagged = {50, 73, 80, 90, 91}
    assert all(v == 0 for k, v in link.items() if k not in flagged), {k: v for k, v in link.items() if v}
    held = [
        m
        for m in received
        if m.arbitration_id == 0x200 and DB.decode_message(0x200, bytes(m.data))["Quality"] & 256
    ]
    assert held, "no held attitude frame while the accelerometer was stale"
    # Every received frame, good or bad, is in the log.
    rx = [m for m in read_log(tmp_path / "faults.log") if m.is_rx]
    assert len(rx) == sent and sum(1 for m in rx if m.arbitration_id == 0x555) == 3


class Tool(threading.Thread):
    """Sends samples every 2 ms until stopped, then an end marker (an ID the runner does not know:
    once the runner has counted it in ``unknown_id`` it has had every frame before it, one bus
    being in order); remembers every frame it sent."""

    END = can.Message(arbitration_id=0x555, is_extended_id=False, data=bytes(8))

    def __init__(self, channel: str) -> None:
        super().__init__(daemon=True)
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.sent: list[tuple[int, bytes]] = []
        self.stop_event = threading.Event()
        self.received: list[can.Message] = []

    def run(self) -> None:
        k = 0
        while not self.stop_event.is_set():
            for f in sample_frames(CODEC, k, DT):
                self.bus.send(f)
                self.sent.append((f.arbitration_id, bytes(f.data)))
            k += 1
            self.received.extend(drain(self.bus, 1e-4))
            time.sleep(0.002)

    def stop(self) -> None:
        """Stop sending, then send the end marker (the bus stays open: see :meth:`close`)."""
        self.stop_event.set()
        self.join(timeout=WAIT_S)
        assert not self.is_alive()
        self.bus.send(self.END)
        self.sent.append((self.END.arbitration_id, bytes(self.END.data)))

    def close(self) -> None:
        """After the runner has stopped: everything it sent, then the bus closes."""
        self.received.extend(drain_queued(self.bus))
        self.bus.shutdown()


def test_bus_going_away_and_coming_back(tmp_path) -> None:
    channel = "hil-bus-away"
    rt = RunnerThread(channel, tmp_path / "away.blf", "raw", DT, backoff_s=0.05)
    tool = Tool(channel)
    tool.start()
    assert wait_for(lambda: rt.runner.status.samples > 50)
    rx_before = rt.runner.status.rx_frames  # the runner has every frame before this one ...
    rt.runner.bus.shutdown()  # the socket closes under the runner
    assert wait_for(lambda: rt.runner.status.reconnects == 1)
    # ... and will get every frame sent from here on (a bus is open): all after the one the tool
    # may be sending at this moment
    sent_reopened = len(tool.sent) + 1
    n_after = rt.runner.status.samples
    assert wait_for(lambda: rt.runner.status.samples > n_after + 50)
    tool.stop()
    assert wait_for(lambda: rt.runner.status.unknown_id == 1)  # the end marker: it has had them all
    rt.stop()
    tool.close()
    st = rt.runner.status
    assert st.bus_errors == 1 and st.reconnects == 1 and st.internal_errors == 0
    q = quality_by_counter(tool.received)
    recovered = [k for k, v in q.items() if v & LinkFlag.BUS_RECOVERED]
    assert 1 <= len(recovered) <= 2  # on the first attitude after the reconnect (and a failed send)
    assert max(q) > recovered[0] + 40  # and attitude keeps flowing after it
    # No received frame is missing from the log: the log's frames are the tool's, in order,
    # less one contiguous run (frames queued on the closed bus, then sent while none was open),
    # lying between the last frame received before the close and the first sent after the reopen.
    logged = [(m.arbitration_id, bytes(m.data)) for m in read_log(tmp_path / "away.blf") if m.is_rx]
    assert len(logged) == st.rx_frames
    i = 0
    while i < len(logged) and logged[i] == tool.sent[i]:
        i += 1
    gap = len(tool.sent) - len(logged)
    assert 0 <= gap and logged[i:] == tool.sent[i + gap :]
    # (none lost at all, if the tool sent nothing while no bus was open and none was queued)
    assert gap == 0 or (rx_before <= i and i + gap <= sent_reopened), (rx_before, i, gap, sent_reopened)


def _random_frames(rng: np.random.Generator, n: int) -> list[can.Message]:
    ids = np.array([0x100, 0x101, 0x102, 0x103, 0x200, 0x201, 0x210, 0x211, 0x7FF, 0x0])
    out = []
    counter = 0
    for _ in range(n):
        kind = rng.random()
        if kind < 0.35:  # garbage: random ID, DLC and bytes
            dlc = int(rng.integers(0, 9))
            out.append(
                can.Message(
                    arbitration_id=int(rng.choice(ids))
                    if rng.random() < 0.8
                    else int(rng.integers(0, 0x800)),
                    is_extended_id=False,
                    dlc=dlc,
                    data=rng.integers(0, 256, dlc, dtype=np.uint8).tobytes(),
                )
            )
            continue
        # a frame with a valid checksum and random raw values (extremes included)
        role = ("accel", "mag", "gyro", "status")[int(rng.integers(0, 4))]
        spec = CODEC.roles[role]
        if rng.random() < 0.7:
            counter = (counter + int(rng.integers(0, 3))) % 256  # mostly forward, some repeats/jumps
        else:
            counter = int(rng.integers(0, 256))
        raw = {}
        for s in spec.message.signals:
            lo, hi = (
                (-(1 << (s.length - 1)), (1 << (s.length - 1)) - 1)
                if s.is_signed
                else (0, (1 << s.length) - 1)
            )
            pick = rng.random()
            raw[s.name] = (
                lo
                if pick < 0.05
                else hi
                if pick < 0.1
                else 0
                if pick < 0.15
                else int(rng.integers(lo, hi + 1))
            )
        raw["Counter"] = counter
        data = bytearray(spec.message.encode(raw, scaling=False, strict=False))
        data[7] = CODEC._checksum(spec, data)
        out.append(can.Message(arbitration_id=spec.frame_id, is_extended_id=False, data=data))
    return out


def test_fuzz_decoder_only_raises_frame_errors() -> None:
    rng = np.random.default_rng(20261213)
    kinds: dict[str, int] = {}
    for msg in _random_frames(rng, 100_000):
        try:
            d = CODEC.decode(msg)
        except FrameError as e:
            kinds[e.kind] = kinds.get(e.kind, 0) + 1
            continue
        assert all(np.isfinite(v) for v in d.values.values())
    assert (
        kinds.get("checksum", 0) > 1000
        and kinds.get("bad_dlc", 0) > 1000
        and kinds.get("unknown_id", 0) > 100
    )


@pytest.mark.parametrize(("filter_name", "n"), [("raw", 100_000), ("rss-ukf", 8_000)])
def test_fuzz_runner_never_raises_never_sends_nan(tmp_path, filter_name: str, n: int) -> None:
    channel = f"hil-fuzz-{filter_name}"
    rt = RunnerThread(channel, None, filter_name, DT)
    tool = can.Bus(interface="virtual", channel=channel)
    rng = np.random.default_rng(7)
    frames = _random_frames(rng, n)
    received: list[can.Message] = []
    for i, f in enumerate(frames):
        tool.send(f)
        if i % 2000 == 0:
            received.extend(drain(tool, 1e-4))
    assert wait_for(lambda: rt.runner.status.rx_frames == n)
    rt.stop()
    received.extend(drain_queued(tool))  # all the runner sent (stopped: it sends no more)
    tool.shutdown()
    st = rt.runner.status
    assert st.internal_errors == 0, st.last_error
    assert st.samples > n // 20
    att = DB.get_message_by_name("RSS_ATTITUDE")
    sent = [
        att.decode(bytes(m.data), scaling=False, decode_choices=False)
        for m in received
        if m.arbitration_id == att.frame_id
    ]
    assert len(sent) >= st.samples
    for a in sent:
        for name, top in (("Inclination", 36000), ("Azimuth", 36000), ("Toolface", 36000)):
            # a value in range, or the not-available code with a flag saying why
            assert a[name] <= top or (a[name] == 0xFFFF and a["Quality"] != 0), a
    for e in (x[1] for x in rt.samples):
        finite = np.isfinite([e.inc_rad, e.azi_rad, e.tf_rad])
        assert finite.all() or e.quality != 0
