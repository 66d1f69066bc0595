"""HIL speed: end-to-end latency (sensor frame sent -> attitude frame on the bus) and the highest
frame rate the runner sustains with zero loss.

    python benchmarks/bench_hil.py                                  # python-can virtual, in-process
    python benchmarks/bench_hil.py -i socketcan -c vcan0 --tool-process   # a real SocketCAN (vcan) bus
    unshare -n sh -c 'ip link set lo up; ip link set lo multicast on; ip route add 224.0.0.0/4 dev lo;
        python benchmarks/bench_hil.py -i udp_multicast -c 239.74.163.2 --tool-process'

The tool side runs on its own thread with its own bus: each sample is the four sensor frames of
rss_tool.dbc (accelerometer, magnetometer, gyro, status), paced on the wall clock. Latency is the
attitude frame's bus timestamp (set when the runner sends it) minus the time the sample's last
sensor frame was sent; the attitude frame carries the sample counter (in RSS_ATTITUDE_SIGMA).
Ratios are to an anchor printed with the table: the time of one 8-byte frame on a
full 1 Mbit/s CAN bus (1 / 7,000 s, about 143 us).
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import os
import platform
import sys
import threading
import time

import can
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))

from hilkit import tool_values

from rssbench.filter.interface.base import FilterConfig
from rssbench.filter.registry import make_filter
from rssbench.hil.dbc import Codec
from rssbench.hil.runner import Runner

FULL_BUS_FPS = 7000.0  #: eight-byte frames per second on a fully loaded 1 Mbit/s bus
ANCHOR_S = 1.0 / FULL_BUS_FPS


class Tool:
    """Sends samples at ``rate_hz`` for ``seconds``; collects the attitude frames."""

    def __init__(self, bus_config: dict, codec: Codec) -> None:
        self.bus = can.Bus(**bus_config)
        self.codec = codec
        self.t_sent: dict[int, float] = {}
        self.att: list[tuple[int, float]] = []  # (counter, bus timestamp of the attitude frame)
        self.rx_att = 0
        self._stop = threading.Event()
        self._rx = threading.Thread(target=self._receive, daemon=True)
        self._rx.start()

    def _receive(self) -> None:
        sigma_id = self.codec.roles["attitude_sigma"].frame_id
        while not self._stop.is_set():
            m = self.bus.recv(0.05)
            if m is not None and m.arbitration_id == sigma_id:
                self.att.append((m.data[6], m.timestamp))

    def send(self, rate_hz: float, seconds: float) -> tuple[int, int]:
        """Send ``rate_hz * seconds`` samples; returns (frames sent, send errors)."""
        n = max(1, round(rate_hz * seconds))
        dt = 1.0 / rate_hz
        frames = [
            [self.codec.encode(r, v, counter=k) for r, v in tool_values(k, 0.01).items()] for k in range(256)
        ]
        sent = errors = 0
        t0 = time.perf_counter()
        for k in range(n):
            due = t0 + k * dt
            while (delay := due - time.perf_counter()) > 0:
                time.sleep(delay if delay > 2e-4 else 0)
            for f in frames[k % 256]:
                try:
                    self.bus.send(f)
                    sent += 1
                except can.CanError:
                    errors += 1
            self.t_sent[k] = time.time()
        return sent, errors

    def close(self) -> None:
        self._stop.set()
        self._rx.join(timeout=2)
        self.bus.shutdown()


def latencies(tool: Tool, n: int) -> np.ndarray:
    """Per sample: attitude timestamp - last sensor frame sent (counter unwrapped in order)."""
    out = []
    last = None
    for c, ts in tool.att:
        k = c if last is None else last + (c - last) % 256
        last = k
        if k in tool.t_sent and k < n:
            out.append(ts - tool.t_sent[k])
    return np.array(out)


def _tool_process(bus_config: dict, rate_hz: float, seconds: float, go, conn) -> None:
    """The tool in its own process (no GIL shared with the runner)."""
    tool = Tool(bus_config, Codec())
    go.wait(30)
    t0 = time.perf_counter()
    sent, errors = tool.send(rate_hz, seconds)
    t_send = time.perf_counter() - t0
    time.sleep(0.5)
    tool.close()
    conn.send((tool.t_sent, tool.att, sent, errors, t_send))
    conn.close()


class _Remote:
    """What the tool process reported, shaped like :class:`Tool` for :func:`latencies`."""

    def __init__(self, t_sent: dict, att: list) -> None:
        self.t_sent, self.att = t_sent, att


def run_case(bus_config: dict, filter_name: str, rate_hz: float, seconds: float, tool_process: bool) -> dict:
    codec = Codec()
    dt = 1.0 / rate_hz
    n = max(1, round(rate_hz * seconds))
    if tool_process:  # fork before the runner's threads exist
        ctx = mp.get_context("fork")
        go = ctx.Event()
        parent, child = ctx.Pipe(duplex=False)
        proc = ctx.Process(target=_tool_process, args=(bus_config, rate_hz, seconds, go, child), daemon=True)
        proc.start()
    filt = make_filter(filter_name, FilterConfig(dt_s=dt, g_mps2=9.78))
    runner = Runner(lambda: can.Bus(**bus_config), codec, filt, dt, report=lambda m: None, stale_periods=1e6)
    runner.open()
    th = threading.Thread(target=runner.run, daemon=True)
    th.start()
    time.sleep(0.3)
    t0 = time.perf_counter()
    if tool_process:
        go.set()
        t_sent, att, sent, errors, t_send = parent.recv()
        proc.join(timeout=10)
        tool = _Remote(t_sent, att)
    else:
        tool = Tool(bus_config, codec)
        time.sleep(0.2)
        t0 = time.perf_counter()
        sent, errors = tool.send(rate_hz, seconds)
        t_send = time.perf_counter() - t0
    # wait until the runner has handled every sensor frame (or give up)
    t_end = time.monotonic() + 30
    while time.monotonic() < t_end and runner.status.sensor_frames < sent:
        time.sleep(0.01)
    time.sleep(0.2)
    runner.stop()
    th.join(timeout=10)
    if not tool_process:
        tool.close()
    lat = latencies(tool, n)
    st = runner.status
    return {
        "filter": filter_name,
        "rate_hz": rate_hz,
        "fps": sent / t_send,
        "sent": sent,
        "rx": st.sensor_frames,
        "lost": sent - st.sensor_frames,
        "send_errors": errors,
        "samples": st.samples,
        "att": len(lat),
        "p50": float(np.percentile(lat, 50)) if lat.size else math.nan,
        "p99": float(np.percentile(lat, 99)) if lat.size else math.nan,
        "max": float(lat.max()) if lat.size else math.nan,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("-i", "--interface", default="virtual")
    p.add_argument("-c", "--channel", default="rssbench-bench")
    p.add_argument("--seconds", type=float, default=2.0, help="seconds per case (default 2)")
    p.add_argument("--filters", default="raw,rss-ukf")
    p.add_argument(
        "--tool-process", action="store_true", help="the tool in its own process (not for virtual)"
    )
    args = p.parse_args()
    if args.tool_process and args.interface == "virtual":
        p.error("--tool-process needs a bus between processes (socketcan, udp_multicast)")
    bus_config = {"interface": args.interface, "channel": args.channel}
    filters = args.filters.split(",")
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, "
        f"python {platform.python_version()}, python-can {can.__version__}; bus: {args.interface} "
        f"{args.channel}; tool {'in its own process' if args.tool_process else 'on a thread'}; "
        f"anchor: one 8-byte frame on a full 1 Mbit/s bus = {ANCHOR_S * 1e6:.0f} us\n"
    )
    run_case(bus_config, filters[0], 1000.0, 0.5, args.tool_process)  # warm-up, not reported
    print("Latency (sensor frame sent -> attitude frame on the bus), 4 sensor frames per sample:\n")
    print("| filter | sample rate | samples | attitude frames | p50 | p99 | max | p99 / anchor |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for f in filters:
        for rate in (100.0, 1000.0):
            r = run_case(bus_config, f, rate, args.seconds, args.tool_process)
            print(
                f"| {f} | {rate:g} Hz | {r['samples']} | {r['att']} | {r['p50'] * 1e3:.3f} ms | "
                f"{r['p99'] * 1e3:.3f} ms | {r['max'] * 1e3:.3f} ms | {r['p99'] / ANCHOR_S:.1f} |",
                flush=True,
            )
    print("\nThroughput (sensor frames/s offered; zero loss = every frame received and handled):\n")
    print(
        "| filter | offered frames/s | achieved | / full bus | sensor frames sent | lost | samples filtered "
        "| p99 latency |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for f in filters:
        for fps in (1000.0, 2000.0, 4000.0, FULL_BUS_FPS):
            r = run_case(bus_config, f, fps / 4.0, args.seconds, args.tool_process)
            print(
                f"| {f} | {fps:,.0f} | {r['fps']:,.0f} | {r['fps'] / FULL_BUS_FPS:.2f} | {r['sent']} | "
                f"{r['lost']} | "
                f"{r['samples']} | {r['p99'] * 1e3:.2f} ms |",
                flush=True,
            )


if __name__ == "__main__":
    main()
