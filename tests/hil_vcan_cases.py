"""SocketCAN cases on a real ``vcan`` interface, run by ``test_hil_socketcan.py``: inside a
virtme-ng VM (this kernel has no CAN), or directly where the host has vcan. Not collected on its
own (no ``test_`` prefix); needs ``RSSBENCH_VCAN`` (the interface name) and root for ip link."""

from __future__ import annotations

import errno
import os
import subprocess
import threading
import time

import can
import numpy as np
import pytest
from hilkit import (
    BUS_ERRORS,
    WAIT_S,
    RunnerThread,
    assert_counter_gaps,
    drain,
    late_samples,
    sample_frames,
    wait_for,
)

from rssbench.filter.interface.base import FilterConfig
from rssbench.filter.raw import RawSurvey
from rssbench.hil.dbc import Codec
from rssbench.hil.logs import read_log
from rssbench.hil.replay import replay
from rssbench.hil.status import LinkFlag

IFACE = os.environ.get("RSSBENCH_VCAN", "")
DT = 0.01
CODEC = Codec()
SENSOR_IDS = CODEC.sensor_ids

pytestmark = pytest.mark.skipif(not IFACE, reason="run by test_hil_socketcan.py (RSSBENCH_VCAN unset)")


def raw_filter() -> RawSurvey:
    """The ``raw`` filter (what ``make_filter("raw", ...)`` returns; the registry is not imported
    here: it compiles numba filters, which takes a minute under QEMU's emulated CPU)."""
    return RawSurvey(FilterConfig(dt_s=DT, g_mps2=9.78))


def bus() -> can.BusABC:
    return can.Bus(interface="socketcan", channel=IFACE)


def _errno(exc: BaseException) -> int | None:
    """The OS error number behind a python-can error (``error_code``) or an ``OSError``."""
    return getattr(exc, "error_code", None) or getattr(exc, "errno", None)


class Tool(threading.Thread):
    """The tool's side on its own socket, driven by the test: :meth:`go` ``n`` sends ``n`` more
    samples (one every ``period_s``), then the tool holds (:attr:`held` set) and only receives,
    until :meth:`close`. So the test knows exactly what was sent in each phase, whatever the
    machine's speed.

    It never gets more than ``window`` samples ahead of what the runner has received: a slow
    runner (a loaded machine, QEMU's emulated CPU) then makes the tool wait instead of
    overflowing the runner's socket buffer (about 270 frames), which would lose frames for a
    reason that is not the code under test.

    A failed send or receive (the interface is down) is recorded with its errno and the tool goes
    on: the kernel keeps the socket bound through a down and up of the link, so it needs no reopen
    (the runner, which cannot know, reopens with back-off). The tests assert on these records."""

    def __init__(self, rt: RunnerThread, period_s: float, window: int = 16) -> None:
        super().__init__(daemon=True)
        self.rt = rt
        self.bus = bus()
        self.period_s, self.window = period_s, window
        self.k = 0  # the next sample's counter
        self.sent: list[tuple[int, bytes]] = []
        self.samples_sent = 0  # samples whose four frames all went out
        self.send_spans: list[tuple[float, float]] = []  # time.time() around each sample's sends
        self.received: list[can.Message] = []
        self.send_errors: list[int | None] = []  # errno of each failed send
        self.recv_errors: list[BaseException] = []
        self.held = threading.Event()
        self._budget = 0
        self._lock = threading.Lock()
        self._closing = threading.Event()

    def go(self, n: int) -> None:
        """Send ``n`` more samples, then hold (without waiting: see :attr:`held`)."""
        with self._lock:
            self._budget = n
            self.held.clear()

    def run_samples(self, n: int) -> None:
        """:meth:`go` ``n`` and wait until they are sent (a bounded wait: a hang guard)."""
        self.go(n)
        assert self.held.wait(WAIT_S), f"the tool sent {n - self._budget} of {n} samples"

    def _runner_keeps_up(self) -> bool:
        return self.rt.runner.status.rx_frames >= len(self.sent) - 4 * self.window

    def run(self) -> None:
        while not self._closing.is_set():
            with self._lock:
                send = self._budget > 0 and self._runner_keeps_up()
                if self._budget == 0:
                    self.held.set()
            if send:
                self._send_sample()
                with self._lock:
                    self._budget -= 1
            self.received.extend(drain(self.bus, 1e-4, 0.01, errors=self.recv_errors))
            time.sleep(self.period_s)

    def _send_sample(self) -> None:
        ok = 0
        t_first = time.time()  # the clock SocketCAN stamps received frames with
        for f in sample_frames(CODEC, self.k, DT):
            try:
                self.bus.send(f, timeout=0.1)
            except BUS_ERRORS as exc:
                self.send_errors.append(_errno(exc))
                continue
            self.sent.append((f.arbitration_id, bytes(f.data)))
            ok += 1
        self.send_spans.append((t_first, time.time()))
        self.samples_sent += ok == 4
        self.k += 1

    def attitude(self) -> list[can.Message]:
        return [m for m in list(self.received) if m.arbitration_id == 0x200]

    def close(self) -> None:
        self._closing.set()
        self.join(timeout=WAIT_S)
        assert not self.is_alive()
        self.received.extend(drain(self.bus, 1e-3, 1.0, errors=self.recv_errors))
        self.bus.shutdown()


def test_socketcan_runner_zero_loss_and_replay_equal(tmp_path) -> None:
    rt = RunnerThread(IFACE, tmp_path / "vcan.blf", filt=raw_filter(), dt=DT, factory=bus)
    tool = Tool(rt, 0.002)
    tool.start()
    tool.run_samples(200)
    assert wait_for(lambda: rt.runner.status.rx_frames >= len(tool.sent))
    assert wait_for(lambda: len(tool.attitude()) >= 200)  # every sample's attitude reached the tool
    tool.close()
    rt.stop()
    st = rt.runner.status
    assert tool.send_errors == [] and tool.recv_errors == []
    assert st.rx_frames == len(tool.sent) == 800 and st.samples == 200
    # No gap: this tool pauses whenever the runner falls behind (QEMU under load: seconds), and
    # the runner reads its late frames right up to a whole cycle of the 8-bit counter behind
    # (hil/assembler.py; 2.56 s of DT). Beyond that a pause cannot be told from a cycle lost:
    # whole cycles of gaps, all channels alike, and nothing else.
    late = late_samples(range(len(tool.send_spans)), tool.send_spans, DT, 256)
    assert_counter_gaps(st.counter_gaps, 0, 4, 256, late)
    assert st.internal_errors == 0 and st.bus_errors == 0
    assert len(tool.attitude()) >= 200
    logged = [(m.arbitration_id, bytes(m.data)) for m in read_log(tmp_path / "vcan.blf") if m.is_rx]
    assert logged == tool.sent
    res = replay(tmp_path / "vcan.blf", Codec(), raw_filter(), DT)
    live = np.array([e.inc_rad for _, e in rt.samples])
    np.testing.assert_array_equal(res.attitude.inc_rad, live)
    assert res.matched == res.logged_attitude == 400


def _ip(*args: str) -> None:
    subprocess.run(["ip", "link", "set", IFACE, *args], check=True, timeout=WAIT_S)


#: a frame of an ID the runner does not know (it counts it in ``unknown_id`` and logs it)
PROBE = can.Message(arbitration_id=0x555, is_extended_id=False, data=bytes(8))


def _runner_settled(rt: RunnerThread, probe_bus: can.BusABC) -> bool:
    """One probe round after the link came back: True once the runner holds a bus it will keep,
    that receives every frame sent from now on.

    A socket that the runner bound while the link was down carries one pending "Network is
    down"; the first receive or send on it consumes it. A receive that gets it makes the runner
    reconnect (``bus_errors`` and then ``reconnects`` go up), a send that gets it is one failed
    send, after which the socket works. So the round: no failure waiting for its reconnect
    (``bus_errors == reconnects``), then a probe sent; it holds if the runner received the probe
    (so its receive path had no error left, or had counted it already) and sent something after
    (so its sends too, and a run of failed sends that reconnects would already be counted), both
    with no failure and no reconnect counted meanwhile. Otherwise the runner is still changing
    buses and the caller tries again."""
    st = rt.runner.status
    before = (st.bus_errors, st.reconnects)
    if before[0] != before[1]:
        return False
    probes, tx = st.unknown_id, st.tx_frames
    probe_bus.send(PROBE)

    def answered() -> bool:
        return st.unknown_id > probes and st.tx_frames > tx

    # the probe arrives on the runner's bus, or the runner finds that bus failed (nothing else
    # can become of it: a bus is closed only after a failure)
    assert wait_for(lambda: answered() or (st.bus_errors, st.reconnects) != before), st.summary()
    return answered() and (st.bus_errors, st.reconnects) == before


def test_interface_down_and_up_the_runner_reconnects(tmp_path) -> None:
    log = tmp_path / "down.blf"
    rt = RunnerThread(IFACE, log, filt=raw_filter(), dt=DT, factory=bus, backoff_s=0.05, backoff_max_s=0.4)
    tool = Tool(rt, 0.004)
    tool.start()
    # The link goes down with no frame in flight: the tool holds and the runner has read them all.
    tool.run_samples(60)
    assert wait_for(lambda: rt.runner.status.sensor_frames == len(tool.sent) == 4 * 60)
    _ip("down")
    # Five samples while the link is down: every send fails; the runner sees the bus go away.
    tool.run_samples(5)
    assert len(tool.sent) == 4 * 60 and tool.send_errors == [errno.ENETDOWN] * 20
    assert wait_for(lambda: rt.runner.status.bus_errors >= 1)
    _ip("up")
    # The runner reopens on its own (how often, and whether before or after the link is back,
    # depends on the machine's speed); once it has settled on a bus, every frame sent reaches it.
    probe_bus = bus()  # bound after the link came back: no error pending
    try:
        st = rt.runner.status
        assert wait_for(lambda: _runner_settled(rt, probe_bus)), (st.summary(), st.last_error)
    finally:
        probe_bus.shutdown()
    tool.run_samples(150)
    assert wait_for(lambda: rt.runner.status.sensor_frames == len(tool.sent)), rt.runner.status.summary()

    def recovered_then_flowing() -> bool:
        q = [int(m.data[6] | (m.data[7] << 8)) for m in tool.attitude()]
        first = next((i for i, v in enumerate(q) if v & LinkFlag.BUS_RECOVERED), None)
        return first is not None and len(q) - first > 50

    assert wait_for(recovered_then_flowing)  # attitude flows again, and says that something happened
    tool.close()
    rt.stop()
    st = rt.runner.status
    print("status after down/up:", st.summary(), st.last_error)
    assert st.internal_errors == 0
    assert st.bus_errors >= 1 and st.reconnects >= 1  # the runner saw it go away, and reopened
    # the tool only ever saw the link down, and came through it on the same socket
    assert all(_errno(e) == errno.ENETDOWN for e in tool.recv_errors), tool.recv_errors
    assert tool.send_errors == [errno.ENETDOWN] * 20
    # nothing sent was lost: every sample before the link went down and after the runner was back
    assert tool.samples_sent == 210 and len(tool.sent) == 4 * 210
    assert st.sensor_frames == len(tool.sent) and st.samples == 210
    # every frame the runner received is in its log: the tool's, in the order sent, the probes it
    # counted, and maybe one it sent itself before a reconnect (to vcan its old socket and its new
    # one are two sockets)
    frames = [(m.is_rx, m.arbitration_id, bytes(m.data)) for m in read_log(log)]
    rx = [f[1:] for f in frames if f[0]]
    assert len(rx) == st.rx_frames
    assert [f for f in rx if f[0] in SENSOR_IDS] == tool.sent
    probe = (PROBE.arbitration_id, bytes(PROBE.data))
    assert 1 <= rx.count(probe) == st.unknown_id
    own = {f[1:] for f in frames if not f[0]}
    others = [f for f in rx if f[0] not in SENSOR_IDS and f != probe]
    assert all(f in own for f in others), others
