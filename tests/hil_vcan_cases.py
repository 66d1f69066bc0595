"""SocketCAN cases on a real ``vcan`` interface, run by ``test_hil_socketcan.py``: inside a
virtme-ng VM (this kernel has no CAN), or directly where the host has vcan. Not collected on its
own (no ``test_`` prefix); needs ``RSSBENCH_VCAN`` (the interface name) and root for ip link."""

from __future__ import annotations

import os
import subprocess
import threading
import time

import can
import numpy as np
import pytest
from hilkit import RunnerThread, drain, sample_frames, wait_for

from rssbench.filter.base import FilterConfig
from rssbench.filter.raw import RawSurvey
from rssbench.hil.dbc import Codec
from rssbench.hil.logs import read_log
from rssbench.hil.replay import replay
from rssbench.hil.status import LinkFlag

IFACE = os.environ.get("RSSBENCH_VCAN", "")
DT = 0.01
CODEC = Codec()

pytestmark = pytest.mark.skipif(not IFACE, reason="run by test_hil_socketcan.py (RSSBENCH_VCAN unset)")


def raw_filter() -> RawSurvey:
    """The ``raw`` filter (what ``make_filter("raw", ...)`` returns; the registry is not imported
    here: it compiles numba filters, which takes a minute under QEMU's emulated CPU)."""
    return RawSurvey(FilterConfig(dt_s=DT, g_mps2=9.78))


def bus() -> can.BusABC:
    return can.Bus(interface="socketcan", channel=IFACE)


class Tool(threading.Thread):
    """The tool's side on its own socket: ``n`` samples every ``period_s``, then stop."""

    def __init__(self, n: int, period_s: float) -> None:
        super().__init__(daemon=True)
        self.bus = bus()
        self.n, self.period_s = n, period_s
        self.sent: list[tuple[int, bytes]] = []
        self.received: list[can.Message] = []
        self.send_errors = 0

    def run(self) -> None:
        for k in range(self.n):
            for f in sample_frames(CODEC, k, DT):
                try:
                    self.bus.send(f, timeout=0.1)
                    self.sent.append((f.arbitration_id, bytes(f.data)))
                except can.CanError:
                    self.send_errors += 1
            self.received.extend(drain(self.bus, 1e-4, 0.01))
            time.sleep(self.period_s)

    def finish(self) -> None:
        self.join(timeout=120)
        self.received.extend(drain(self.bus, 0.2, 1.0))
        self.bus.shutdown()


def test_socketcan_runner_zero_loss_and_replay_equal(tmp_path) -> None:
    rt = RunnerThread(IFACE, tmp_path / "vcan.blf", filt=raw_filter(), dt=DT, factory=bus)
    tool = Tool(200, 0.002)
    tool.start()
    tool.finish()
    assert wait_for(lambda: rt.runner.status.rx_frames >= len(tool.sent), 20)
    rt.stop()
    st = rt.runner.status
    assert tool.send_errors == 0
    assert st.rx_frames == len(tool.sent) == 800 and st.samples == 200 and st.counter_gaps == 0
    assert st.internal_errors == 0 and st.bus_errors == 0
    att = [m for m in tool.received if m.arbitration_id == 0x200]
    assert len(att) >= 200
    logged = [(m.arbitration_id, bytes(m.data)) for m in read_log(tmp_path / "vcan.blf") if m.is_rx]
    assert logged == tool.sent
    res = replay(tmp_path / "vcan.blf", Codec(), raw_filter(), DT)
    live = np.array([e.inc_rad for _, e in rt.samples])
    np.testing.assert_array_equal(res.attitude.inc_rad, live)
    assert res.matched == res.logged_attitude == 400


def _ip(*args: str) -> None:
    subprocess.run(["ip", "link", "set", IFACE, *args], check=True, timeout=10)


def test_interface_down_and_up_the_runner_reconnects(tmp_path) -> None:
    rt = RunnerThread(
        IFACE, tmp_path / "down.blf", filt=raw_filter(), dt=DT, factory=bus, backoff_s=0.05, backoff_max_s=0.4
    )
    tool = Tool(400, 0.004)
    tool.start()
    assert wait_for(lambda: rt.runner.status.samples > 50, 20)
    _ip("down")
    time.sleep(0.5)
    _ip("up")
    tool.finish()
    n_sent = len(tool.sent)
    # frames the tool sent while the link was down failed at the tool (not in tool.sent); a few
    # queued at the moment it went down may be dropped by the kernel
    assert wait_for(lambda: rt.runner.status.rx_frames >= n_sent - 40, 20)
    rt.stop()
    st = rt.runner.status
    print("status after down/up:", st.summary(), st.last_error)
    assert st.internal_errors == 0
    assert tool.send_errors > 0  # the link really was down for a while
    assert st.bus_errors >= 1 and st.reconnects >= 1  # the runner saw it go away, and reopened
    # attitude flows again after the interface came back, and says that something happened
    q = [int(m.data[6] | (m.data[7] << 8)) for m in tool.received if m.arbitration_id == 0x200]
    first = next(i for i, v in enumerate(q) if v & LinkFlag.BUS_RECOVERED)
    assert len(q) - first > 50  # attitude frames keep coming after the reconnect
    assert st.samples > 300
    # every frame the runner received is in its log
    rx = [m for m in read_log(tmp_path / "down.blf") if m.is_rx]
    assert len(rx) == st.rx_frames
