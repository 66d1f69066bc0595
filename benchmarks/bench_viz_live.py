"""Overhead of the live Rerun view on a filter loop: ``filter.step`` alone vs step + ``LiveView.push``.

    python benchmarks/bench_viz_live.py [--filter rss-ukf] [--seconds 20] [--repeats 5]

The loop is what the HIL runner does per sample: step the filter on a frame, hand the frame, the
estimate and a status object to the live view. It runs unpaced (as fast as the filter goes, the
worst case for the logging thread competing for the interpreter), on frames of the
``rotating-150rpm-steering`` MuJoCo scenario. Sinks: a ``.rrd`` file (``--save``) and a web
viewer + gRPC server on 127.0.0.1 started like ``--serve`` (its process shares this machine's cores).
Repeats are interleaved (baseline, file, served, baseline, ...); the best and the median pass of
each are compared (the best is the least disturbed by other load on a shared machine).
"""

from __future__ import annotations

import argparse
import platform
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import rerun as rr

from rssbench.filter.interface.base import FilterConfig
from rssbench.filter.registry import make_filter
from rssbench.sim.mujoco_sim import BhaSimulator
from rssbench.sim.scenario import load_scenario, with_overrides
from rssbench.viz.rerun_cli import (
    Viewer,
    free_port,
    grpc_url,
    open_recording,
    private_config_env,
    start_viewer,
    stop_process,
)
from rssbench.viz.rerun_live import LiveView


def loop(filt, frames, view: LiveView | None) -> float:
    """Seconds for one pass of step (+ push) over ``frames``."""
    filt.reset()
    status = {"frames": 0, "losses": 0, "checksum_errors": 0, "stale": 0}
    t0 = time.perf_counter()
    if view is None:
        for frame in frames:
            filt.step(frame)
            status["frames"] += 1
    else:
        for frame in frames:
            e = filt.step(frame)
            status["frames"] += 1
            view.push(frame, e, status)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--filter", default="rss-ukf")
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds of frames")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--rate", type=float, default=25.0, help="live view logging rate, Hz")
    args = ap.parse_args()
    s = with_overrides(load_scenario("rotating-150rpm-steering"), duration_s=args.seconds)
    sim = BhaSimulator(s)
    stream = sim.simulate()
    frames = list(stream.frames())
    filt = make_filter(args.filter, FilterConfig.from_stream(stream))
    loop(filt, frames[:200], None)  # warm up

    n_frames = len(frames)
    times: dict[str, list[float]] = {"baseline": [], "file": [], "served": []}
    pushes: dict[str, tuple[int, int, int]] = {}
    with tempfile.TemporaryDirectory(prefix="bench-viz-live-") as tmp:
        env = private_config_env(Path(tmp) / "rerun-config")
        grpc_port, web_port = free_port(), free_port()
        server = start_viewer(web_port=web_port, grpc_port=grpc_port, env=env)
        try:
            for r in range(args.repeats):
                times["baseline"].append(loop(filt, frames, None))
                for mode in ("file", "served"):
                    if mode == "file":
                        ns = argparse.Namespace(
                            save=str(Path(tmp) / f"live{r}.rrd"),
                            spawn=False,
                            serve=False,
                            connect=False,
                            stdout=False,
                            url=None,
                        )
                        viewer = open_recording(ns)
                    else:
                        rec = rr.RecordingStream("rssbench-bench", recording_id=f"bench{r}")
                        rec.connect_grpc(grpc_url(grpc_port))
                        viewer = Viewer(rec)
                    view = LiveView(viewer, rate_hz=args.rate, model=sim.model)
                    viewer.rec.flush()  # the static geometry and blueprint go out before the run starts
                    times[mode].append(loop(filt, frames, view))
                    view.close()
                    pushes[mode] = (view.pushed, view.logged, view.dropped)
            # The cost of push itself, per call, at the same rate (most calls find no slot due).
            ns = argparse.Namespace(
                save=str(Path(tmp) / "push.rrd"),
                spawn=False,
                serve=False,
                connect=False,
                stdout=False,
                url=None,
            )
            view = LiveView(open_recording(ns), rate_hz=args.rate)
            e = filt.step(frames[0])
            k = 200_000
            t0 = time.perf_counter()
            for i in range(k):
                view.push(frames[i % n_frames], e, None)
            t_push = (time.perf_counter() - t0) / k
            view.close()
        finally:
            stop_process(server)

    n = len(frames)
    base = statistics.median(times["baseline"])
    print(
        f"machine: {platform.machine()}, {platform.python_version()}, rerun-sdk {rr.__version__}; "
        f"filter {args.filter}, {n} frames per pass "
        f"({args.seconds:g} s at {stream.meta['sample_rate_hz']:g} Hz), "
        f"live view at {args.rate:g} Hz, {args.repeats} interleaved passes each"
    )
    print()
    best = min(times["baseline"])
    print(
        "| loop | us/step (best) | overhead (best vs best) | us/step (median) | overhead (median) "
        "| frames logged / pushed | dropped |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|")
    print(f"| filter.step alone | {best / n * 1e6:.1f} | - | {base / n * 1e6:.1f} | - | - | - |")
    for mode, label in (
        ("file", "step + push, --save .rrd"),
        ("served", "step + push, --serve (gRPC, web viewer)"),
    ):
        t, tb = statistics.median(times[mode]), min(times[mode])
        pushed, logged, dropped = pushes[mode]
        print(
            f"| {label} | {tb / n * 1e6:.1f} | {100 * (tb / best - 1):+.1f}% | {t / n * 1e6:.1f} | "
            f"{100 * (t / base - 1):+.1f}% | {logged} / {pushed} | {dropped} |"
        )
    spread = {k: f"{100 * (max(v) - min(v)) / np.median(v):.0f}%" for k, v in times.items()}
    print()
    print(
        f"push() alone, {k:,} calls at {args.rate:g} Hz (a slot due only every 1/{args.rate:g} s): "
        f"{t_push * 1e6:.2f} us per call"
    )
    print(f"spread (max - min) / median of the passes: {spread}")


if __name__ == "__main__":
    main()
