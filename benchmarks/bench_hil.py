"""HIL speed: end-to-end latency (sensor frame sent -> attitude frame on the bus) and the highest
frame rate the runner sustains with zero loss.

    python benchmarks/bench_hil.py                                  # python-can virtual, in-process
    python benchmarks/bench_hil.py --filters rss-ukf --rates 1000 --repeat 5 --cases latency
    python benchmarks/bench_hil.py -i socketcan -c vcan0 --tool-process   # a real SocketCAN (vcan) bus
    unshare -n sh -c 'ip link set lo up; ip link set lo multicast on; ip route add 224.0.0.0/4 dev lo;
        python benchmarks/bench_hil.py -i udp_multicast -c 239.74.163.2 --tool-process'

The tool side runs on its own thread with its own bus: each sample is the four sensor frames of
rss_tool.dbc (accelerometer, magnetometer, gyro, status), paced on the wall clock. Latency is the
attitude frame's bus timestamp (set when the runner sends it) minus the time the sample's last
sensor frame was sent; the attitude frame carries the sample counter (in RSS_ATTITUDE_SIGMA).
Ratios are to an anchor printed with the table: the time of one 8-byte frame on a
full 1 Mbit/s CAN bus (1 / 7,000 s, about 143 us).

``--repeat N`` runs each latency case N times, one row per run (p50, p99, p99.9, max) and one
row of all runs pooled. Beside each run, the garbage collector's collections during it (count
and the longest, from ``gc.callbacks``) and two controls measured right after it, for telling
the runner's own slow samples from the machine's:

- **echo**: the same tool and bus, answered by a bare responder on a python-can Notifier thread
  (as the runner's): each sample's last sensor frame is answered at once with two ready-made
  attitude frames, nothing decoded or filtered. What the bus, its queues, the threads and the
  interpreter lock cost: the floor under the runner's latency.
- **bare loop**: the tool's pacing loop alone, the same rate and duration, no frames: how late
  the operating system wakes one thread of this process (the scheduler and the virtual machine).
"""

from __future__ import annotations

import argparse
import gc
import math
import multiprocessing as mp
import os
import platform
import sys
import threading
import time
from types import SimpleNamespace

import can
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))

from hilkit import tool_values

from rssbench.filter.interface.base import FilterConfig
from rssbench.filter.registry import make_filter
from rssbench.hil.dbc import Codec
from rssbench.hil.runner import Runner, collect_young, frozen_heap

FULL_BUS_FPS = 7000.0  #: eight-byte frames per second on a fully loaded 1 Mbit/s bus
ANCHOR_S = 1.0 / FULL_BUS_FPS
GOAL_P99_S = 1e-3  #: the goal of issue 18: p99 <= 1 ms at 1 kHz, in every run


def latency_stats(lat) -> dict[str, float]:
    """p50, p99, p99.9 (numpy's default: linear between the order statistics) and the max of
    ``lat``; NaN for no samples."""
    lat = np.asarray(lat, dtype=float)
    if lat.size == 0:
        return dict.fromkeys(("p50", "p99", "p999", "max"), math.nan)
    p50, p99, p999 = np.percentile(lat, [50.0, 99.0, 99.9])
    return {"p50": float(p50), "p99": float(p99), "p999": float(p999), "max": float(lat.max())}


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
    """Per sample: attitude timestamp - last sensor frame sent (counter unwrapped in order).

    Sample 0 is left out: the runner's first sample waits for a frame of the next one (the
    assembler's start-up rule: which channels the tool sends is not known before), one sample
    period more by design, once per run."""
    out = []
    last = None
    for c, ts in tool.att:
        k = c if last is None else last + (c - last) % 256
        last = k
        if 0 < k < n and k in tool.t_sent:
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


class _Echo(can.Listener):
    """The bus's own floor: on a Notifier thread as the runner, it answers each sample's last
    sensor frame (status) with that sample's two attitude frames, made before the run."""

    def __init__(self, bus: can.BusABC, codec: Codec) -> None:
        self.bus = bus
        self.last_id = codec.roles["status"].frame_id
        self.sensor_ids = codec.sensor_ids
        est = SimpleNamespace(
            inc_rad=0.5, azi_rad=1.5, tf_rad=2.0, inc_sigma_rad=0.01, azi_sigma_rad=0.02, tf_sigma_rad=0.03
        )
        self.replies = [codec.encode_attitude(est, 0, k) for k in range(256)]
        self.status = SimpleNamespace(sensor_frames=0, samples=0)

    def on_message_received(self, msg: can.Message) -> None:
        if msg.arbitration_id not in self.sensor_ids:
            return
        self.status.sensor_frames += 1
        if msg.arbitration_id == self.last_id:
            for m in self.replies[self.status.samples % 256]:
                self.bus.send(m)
            self.status.samples += 1
            collect_young()  # as the runner does after a sample


class _EchoRunner:
    """:class:`_Echo` shaped like :class:`Runner` for :func:`run_case` (the collector handled alike:
    heap frozen for the run, young collections after a sample)."""

    def __init__(self, bus_config: dict, codec: Codec) -> None:
        self.bus_config, self.codec = bus_config, codec
        self._stop = threading.Event()

    def open(self) -> None:
        self.bus = can.Bus(**self.bus_config)
        self.echo = _Echo(self.bus, self.codec)
        self.status = self.echo.status
        self.notifier = can.Notifier(self.bus, [self.echo], timeout=0.05)

    def run(self) -> None:
        with frozen_heap():
            self._stop.wait()
            self.notifier.stop(timeout=1.0)
            self.bus.shutdown()

    def stop(self) -> None:
        self._stop.set()


def bare_loop(rate_hz: float, seconds: float) -> np.ndarray:
    """The tool's pacing loop with nothing to send: per period, how late it woke (s)."""
    n = max(1, round(rate_hz * seconds))
    dt = 1.0 / rate_hz
    late = np.empty(n)
    t0 = time.perf_counter()
    for k in range(n):
        due = t0 + k * dt
        while (delay := due - time.perf_counter()) > 0:
            time.sleep(delay if delay > 2e-4 else 0)
        late[k] = time.perf_counter() - due
    return late


class GcWatch:
    """The garbage collector's collections (generation, seconds) between :meth:`start` and
    :meth:`stop`, in any thread of this process (``gc.callbacks``)."""

    def __init__(self) -> None:
        self.collections: list[tuple[int, float]] = []
        self._t0 = 0.0

    def _cb(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._t0 = time.perf_counter()
        else:
            self.collections.append((info["generation"], time.perf_counter() - self._t0))

    def start(self) -> None:
        gc.callbacks.append(self._cb)

    def stop(self) -> None:
        gc.callbacks.remove(self._cb)

    def summary(self) -> str:
        """``count, longest ms (gen g)``."""
        if not self.collections:
            return "0"
        gen, longest = max(self.collections, key=lambda c: c[1])
        return f"{len(self.collections)}, {longest * 1e3:.2f} ms (gen {gen})"


def run_case(bus_config: dict, filter_name: str, rate_hz: float, seconds: float, tool_process: bool) -> dict:
    """One case: the runner with ``filter_name`` (``"echo"``: the bare responder instead)."""
    codec = Codec()
    dt = 1.0 / rate_hz
    n = max(1, round(rate_hz * seconds))
    if tool_process:  # fork before the runner's threads exist
        ctx = mp.get_context("fork")
        go = ctx.Event()
        parent, child = ctx.Pipe(duplex=False)
        proc = ctx.Process(target=_tool_process, args=(bus_config, rate_hz, seconds, go, child), daemon=True)
        proc.start()
    if filter_name == "echo":
        runner = _EchoRunner(bus_config, codec)
    else:
        filt = make_filter(filter_name, FilterConfig(dt_s=dt, g_mps2=9.78))
        runner = Runner(
            lambda: can.Bus(**bus_config), codec, filt, dt, report=lambda m: None, stale_periods=1e6
        )
    runner.open()
    th = threading.Thread(target=runner.run, daemon=True)
    th.start()
    time.sleep(0.3)
    watch = GcWatch()
    watch.start()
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
    watch.stop()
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
        "lat": lat,
        "gc": watch.summary(),
        **latency_stats(lat),
    }


def _ms(x: float) -> str:
    return f"{x * 1e3:.3f} ms"


def _row(cells: list) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |"


def latency_table(bus_config: dict, filters: list[str], rates: list[float], args) -> None:
    """Each (filter, rate) ``args.repeat`` times: a row per run (its collector's work and its two
    controls beside it), then the runs pooled; the count of runs that met the goal."""
    n_runs = args.repeat
    print(
        f"Latency (sensor frame sent -> attitude frame on the bus), 4 sensor frames per sample, "
        f"{args.seconds:g} s per run, {n_runs} run{'s' if n_runs > 1 else ''} per case; beside each "
        f"run the garbage collector's work while the tool sent, and the two controls measured right "
        f"after it: echo (the same bus answered by a bare responder) and bare loop (how late this "
        f"process's pacing loop wakes, no frames):\n"
    )
    head = ["filter", "sample rate", "run", "samples", "samples timed", "p50", "p99", "p99.9", "max",
            "p99 / anchor", "gc in the run: collections, longest", "echo p99 / p99.9 / max",
            "bare loop p99 / max late"]  # fmt: skip
    print(_row(head))
    print("|" + "---|" * 2 + "---:|" * (len(head) - 2))
    verdicts = []
    for f in filters:
        for rate in rates:
            pooled, met = [], 0
            for i in range(n_runs):
                r = run_case(bus_config, f, rate, args.seconds, args.tool_process)
                e = run_case(bus_config, "echo", rate, args.seconds, args.tool_process)
                b = latency_stats(bare_loop(rate, args.seconds))
                pooled.append(r["lat"])
                met += bool(r["p99"] <= GOAL_P99_S)
                echo = f"{e['p99'] * 1e3:.3f} / {e['p999'] * 1e3:.3f} / {e['max'] * 1e3:.3f} ms"
                bare = f"{b['p99'] * 1e3:.3f} / {b['max'] * 1e3:.3f} ms"
                print(_row([f, f"{rate:g} Hz", f"{i + 1} of {n_runs}", r["samples"], r["att"], _ms(r["p50"]),
                            _ms(r["p99"]), _ms(r["p999"]), _ms(r["max"]), f"{r['p99'] / ANCHOR_S:.1f}",
                            r["gc"], echo, bare]), flush=True)  # fmt: skip
            if n_runs > 1:
                lat = np.concatenate(pooled)
                s = latency_stats(lat)
                print(_row([f, f"{rate:g} Hz", f"all {n_runs} pooled", "", lat.size, _ms(s["p50"]),
                            _ms(s["p99"]), _ms(s["p999"]), _ms(s["max"]), f"{s['p99'] / ANCHOR_S:.1f}",
                            "", "", ""]), flush=True)  # fmt: skip
            verdicts.append(f"{f} at {rate:g} Hz: p99 <= {GOAL_P99_S * 1e3:g} ms in {met} of {n_runs} runs")
    print()
    for v in verdicts:
        print(v)


def throughput_table(bus_config: dict, filters: list[str], args) -> None:
    print(
        "\nThroughput (sensor frames/s offered; zero loss = every frame received and handled; "
        "one run each):\n"
    )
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


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("-i", "--interface", default="virtual")
    p.add_argument("-c", "--channel", default="rssbench-bench")
    p.add_argument("--seconds", type=float, default=2.0, help="seconds per case (default 2)")
    p.add_argument("--filters", default="raw,rss-ukf")
    p.add_argument("--rates", default="100,1000", help="latency cases' sample rates, Hz (default 100,1000)")
    p.add_argument("--repeat", type=int, default=1, help="runs of each latency case (default 1)")
    p.add_argument("--cases", default="latency,throughput", help="which tables (default latency,throughput)")
    p.add_argument(
        "--tool-process", action="store_true", help="the tool in its own process (not for virtual)"
    )
    args = p.parse_args()
    if args.tool_process and args.interface == "virtual":
        p.error("--tool-process needs a bus between processes (socketcan, udp_multicast)")
    if args.repeat < 1:
        p.error("--repeat must be at least 1")
    cases = set(args.cases.split(","))
    if not cases <= {"latency", "throughput"}:
        p.error("--cases: latency, throughput or both")
    bus_config = {"interface": args.interface, "channel": args.channel}
    filters = args.filters.split(",")
    rates = [float(r) for r in args.rates.split(",")]
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, "
        f"python {platform.python_version()}, python-can {can.__version__}; bus: {args.interface} "
        f"{args.channel}; tool {'in its own process' if args.tool_process else 'on a thread'}; "
        f"load average {load:.2f} at start; "
        f"anchor: one 8-byte frame on a full 1 Mbit/s bus = {ANCHOR_S * 1e6:.0f} us\n"
    )
    run_case(bus_config, filters[0], 1000.0, 0.5, args.tool_process)  # warm-up, not reported
    if "latency" in cases:
        latency_table(bus_config, filters, rates, args)
    if "throughput" in cases:
        throughput_table(bus_config, filters, args)


if __name__ == "__main__":
    main()
