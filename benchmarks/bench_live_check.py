"""What ``hil run``'s live sensor check costs the bus thread: its lateness at 1 kHz around the check.

The receiving thread of a live run feeds every sample to :class:`rssbench.hil.sensorcheck.LiveSensorCheck`
(four row copies) and, when the check's window is full, the check starts on a thread of its own and
holds the interpreter lock while it runs. Here one thread plays the bus thread: it wakes every
1 ms on the wall clock, hands the check one sample of a tool turning at 120 r/min and records how
late it woke. The anchor is the same loop's lateness before the window filled (the machine's own
scheduling, measured in the same run); the rows are the lateness in the 100 ms after the check
started, with the check as it ships (at most ``LIVE_CHECK_MAX_SAMPLES`` of the window checked) and
with every sample of the window checked.

    python benchmarks/bench_live_check.py            # 3 runs each, 10 s window at 1 kHz
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import rssbench.hil.sensorcheck as sensorcheck
from rssbench.sim.stream import SensorFrame

DT = 0.001
AFTER = 100  #: samples after the check starts that are scored


def tool_frames(n: int, rng: np.random.Generator) -> list[SensorFrame]:
    """A tool turning at 120 r/min about its axis, inclined 35 deg, with 0.1 g of white vibration."""
    t = np.arange(n) * DT
    w = 4.0 * np.pi
    c, s = np.cos(w * t), np.sin(w * t)
    inc = np.deg2rad(35.0)
    g_l, g_a = 9.78 * np.sin(inc), 9.78 * np.cos(inc)
    accel = np.stack([g_l * c, -g_l * s, np.full(n, g_a)], axis=1) + 0.98 * rng.standard_normal((n, 3))
    mag = np.stack([20000.0 * c, -20000.0 * s, np.full(n, 42000.0)], axis=1)
    gyro = np.zeros((n, 3))
    gyro[:, 2] = w
    return [SensorFrame(float(t[k]), accel[k], mag[k], gyro[k], 120.0) for k in range(n)]


def one_run(frames: list[SensorFrame], window_s: float, cap: int) -> tuple[np.ndarray, np.ndarray]:
    """The loop's lateness (ms) before the window filled and in the ``AFTER`` samples after."""
    check = sensorcheck.LiveSensorCheck({"g_mps2": 9.78}, DT, lambda _m: None, window_s, max_samples=cap)
    late = np.zeros(len(frames))
    due = time.perf_counter()
    for k, f in enumerate(frames):
        due += DT
        wait = due - time.perf_counter()
        if wait > 0:
            time.sleep(wait)
        late[k] = time.perf_counter() - due
        check(f)
    check.finish()
    filled = round(window_s / DT)
    return late[100:filled] * 1e3, late[filled : filled + AFTER] * 1e3


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--window", type=float, default=sensorcheck.LIVE_CHECK_S, help="check window, s")
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args(argv)
    shipped = sensorcheck.LIVE_CHECK_MAX_SAMPLES
    frames = tool_frames(round(args.window / DT) + AFTER + 50, np.random.default_rng(0))
    n = round(args.window / DT)
    print(f"# The live sensor check at 1 kHz, {args.window:g} s window ({n:,} samples)\n")
    print("| checked | run | before: p99 / max | after the check starts: p99 / max | p99 after / before |")
    print("|---|---:|---:|---:|---:|")
    for label, cap in ((f"at most {shipped:,} samples (shipped)", shipped), ("every sample", 10**9)):
        for r in range(args.runs):
            before, after = one_run(frames, args.window, cap)
            b99, a99 = np.percentile(before, 99), np.percentile(after, 99)
            print(
                f"| {label} | {r + 1} | {b99:.3f} / {before.max():.3f} ms | {a99:.3f} / {after.max():.3f} ms "
                f"| {a99 / b99:.2f} |"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
