"""What the guard costs (issue 16): every filter's input screen and output finish
(filter/interface/guard.py), against the same filter without them, in the same run.

    python benchmarks/bench_guard.py [--seconds 2000] [--frames 20000] [--repeats 3]

One table on stdout. Per filter: samples/s of ``run`` (guarded) and of ``_run`` (the filter
alone, the anchor), and microseconds per live ``step`` guarded and ``_step`` alone; the ratios
are guarded over bare. The stream is the independent generator's (tests/foreign_gen.py) baseline:
a clean stream, so the guard only screens and finds nothing (its cost in the usual case).
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from rssbench.filter.interface.base import FilterConfig
from rssbench.filter.registry import make_filter

FILTERS = ("raw", "paper-ukf", "rss-ukf", "lowpass", "vqf")


def _stream(seconds: float):
    from test_rss_ukf import _foreign

    _, st = _foreign(duration_s=seconds)
    return replace(st, truth=None)


def measure(name: str, stream, frames: int, repeats: int) -> dict[str, float]:
    """Best-of-``repeats`` rates: ``run`` and ``_run`` (samples/s), ``step`` and ``_step`` (us)."""
    cfg = FilterConfig.from_stream(stream, g_mps2=9.7975)
    f = make_filter(name, cfg)
    f.run(stream)  # compiled kernels loaded, caches warm
    run = bare = step = bare_step = float("inf")
    live = list(stream.frames())[:frames]
    for _ in range(repeats):
        t0 = time.perf_counter()
        f.run(stream)
        run = min(run, time.perf_counter() - t0)
        f.reset()
        t0 = time.perf_counter()
        f._run(stream)
        bare = min(bare, time.perf_counter() - t0)
        f.reset()
        t0 = time.perf_counter()
        for fr in live:
            f.step(fr)
        step = min(step, (time.perf_counter() - t0) / len(live))
        f.reset()
        t0 = time.perf_counter()
        for fr in live:
            f._step(fr)
        bare_step = min(bare_step, (time.perf_counter() - t0) / len(live))
    n = len(stream)
    return {"run": n / run, "bare": n / bare, "step_us": step * 1e6, "bare_step_us": bare_step * 1e6}


def table(rows: dict[str, dict[str, float]], n: int, frames: int) -> str:
    out = [
        f"stream: {n:,} samples (run), {frames:,} frames (step); ratio = guarded / bare, same run",
        "",
        "| filter | run, guarded | run, bare (anchor) | ratio | step, guarded | step, bare (anchor) "
        "| ratio |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, r in rows.items():
        out.append(
            f"| {name} | {r['run']:,.0f} /s | {r['bare']:,.0f} /s | {r['run'] / r['bare']:.2f} | "
            f"{r['step_us']:.1f} us | {r['bare_step_us']:.1f} us | {r['step_us'] / r['bare_step_us']:.2f} |"
        )
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2000.0, help="stream length at 100 Hz")
    ap.add_argument("--frames", type=int, default=20000, help="frames through step")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--filters", default=",".join(FILTERS))
    args = ap.parse_args(argv)
    stream = _stream(args.seconds)
    frames = min(args.frames, len(stream))
    rows = {name: measure(name, stream, frames, args.repeats) for name in args.filters.split(",")}
    print(f"machine: {platform.machine()}, Python {platform.python_version()}")
    print(table(rows, len(stream), frames))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
