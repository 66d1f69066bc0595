"""Filter speed: the compiled filters, their Python oracles and filterpy's UKF, in one table.

    python benchmarks/bench_speed.py [--hours 1] [--repeats 3] [--batch 64x6000] [--sim-seconds 10] [--jit]
                                     [--hil-seconds 2] [--memory-hours 1,24]

Rows, all measured in this run on this machine:

- filterpy ``UnscentedKalmanFilter`` on the paper's 4-state model (predict + update per sample,
  the model of ``bench_paper_ukf.py``): the anchor every ratio is to;
- ``paper-ukf`` and ``rss-ukf`` as plain Python (the oracles) and compiled (the registered
  filters, ``run`` over ``--hours`` of 100 Hz data: the kinematic paper experiment for paper-ukf,
  the MuJoCo ``rotating-150rpm-steering`` scenario (tiled) for rss-ukf);
- the same filters batched: ``K x N`` independent streams at once on every core (paper-ukf and
  white-ukf by the lane kernel, SIMD over streams; rss-ukf by its single-stream kernel, one stream
  per thread);
- the MuJoCo simulator: real-time factor and its ratio to bare ``mj_step`` (see bench_sim.py
  for every scenario);
- the HIL runner (``bench_hil.py``'s case, rss-ukf over python-can ``virtual``): p99 latency at
  1 kHz against the time of one CAN frame, and the frame rate sustained when a full 1 Mbit/s
  bus of sensor frames is offered (``--hil-seconds``; ``bench_hil.py`` covers every bus);
- ``rssbench filter`` end to end (read, filter, write; issue 18), CSV in and out and Parquet in and
  out, on files as ``rssbench sim`` writes them (the MuJoCo scenario tiled, truth columns
  included): ``-f raw``, the I/O path, is the anchor of ``-f rss-ukf`` on the same format. The
  rate is the samples of the long file less the short one's over the difference of the best wall
  times (fresh processes: start-up cancels; ``--io-samples SHORT,LONG``); the rss-ukf row's note
  gives its kernel alone on the same chunks (``run_into``, in this process) and the kernel's
  share of the end-to-end time.

Each timed row is the best of ``--repeats`` runs; the spread (max - min) / best is printed beside
it. ``--jit`` also measures the numba compile time from a cold cache (a child process with an
empty ``NUMBA_CACHE_DIR``); the first call in this process (loading the cached machine code) is
reported always and kept out of the timings.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def machine() -> str:
    cpu = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import numba

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (
        f"{platform.platform()}; {cpu}; {os.cpu_count()} cores; python {platform.python_version()}, "
        f"numpy {np.__version__}, numba {numba.__version__}; load average {load:.1f} at start"
    )


def best_of(fn, repeats: int) -> tuple[float, float]:
    """Best wall time of ``repeats`` calls and the spread (max - min) / best."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times), (max(times) - min(times)) / min(times)


def paper_stream(seconds: float, dt_s: float = 0.01):
    from rssbench.sim.paper_experiment import PaperExperiment, simulate

    return simulate(PaperExperiment(mounting="roll-stabilised", duration_s=seconds, dt_s=dt_s, seed=0))


def tiled(stream, n: int):
    """``stream`` repeated to ``n`` samples, time continuing (for long runs of a short simulation)."""
    from rssbench.sim.stream import SensorStream

    reps = -(-n // len(stream))
    span = stream.t_s[-1] - stream.t_s[0] + stream.dt_s
    t = (stream.t_s[None, :] + span * np.arange(reps)[:, None]).ravel()[:n]

    def tile(a):
        return None if a is None else np.concatenate([a] * reps)[:n]

    return SensorStream(
        t_s=t, accel_mps2=tile(stream.accel_mps2), mag_nT=tile(stream.mag_nT), gyro_rps=tile(stream.gyro_rps),
        rpm=tile(stream.rpm), meta=stream.meta,
    )  # fmt: skip


def head(stream, n: int):
    """The first ``n`` samples of ``stream``."""
    from rssbench.sim.stream import SensorStream

    cut = lambda a: None if a is None else a[:n]  # noqa: E731
    return SensorStream(
        t_s=stream.t_s[:n], accel_mps2=stream.accel_mps2[:n], mag_nT=cut(stream.mag_nT),
        gyro_rps=cut(stream.gyro_rps), rpm=cut(stream.rpm), meta=stream.meta,
    )  # fmt: skip


def filterpy_rate(stream, steps: int, repeats: int) -> tuple[float, float]:
    """filterpy's UKF on the paper's model, ``steps`` predict + update (samples/s, spread)."""
    from filterpy.kalman import MerweScaledSigmaPoints as FpPoints
    from filterpy.kalman import UnscentedKalmanFilter as FpUKF

    from rssbench.filter.geometry.attitude import (
        earth_rate_ned,
        gravity_body,
        omega_matrix,
        rotate_to_body,
        survey_to_quat,
    )

    z = stream.accel_mps2[:steps]
    g, dt = 9.78, float(stream.dt_s)
    w_ie = earth_rate_ned(np.deg2rad(36.0), np.deg2rad(15.1) / 3600)

    def fx(x, dt):
        return (np.eye(4) + 0.5 * dt * omega_matrix(rotate_to_body(x, w_ie))) @ x

    def once():
        fp = FpUKF(4, 3, dt, lambda x: gravity_body(x, g), fx, FpPoints(4, 1e-3, 2.0, 0.0))
        fp.x, fp.P = survey_to_quat(*np.deg2rad([84.0, 9.6, 30.0])), np.eye(4) * 4e-4
        fp.Q, fp.R = np.eye(4) * 4e-8, np.eye(3) * 0.25
        for i in range(len(z)):
            fp.predict()
            fp.update(z[i])

    t, spread = best_of(once, repeats)
    return len(z) / t, spread


def cold_jit_seconds() -> dict[str, float]:
    """Compile time of each kernel from an empty numba cache, in a child process
    (:func:`rssbench.filter.kernels.warmup.compile_kernels`, what ``rssbench compile`` runs)."""
    code = "from rssbench.filter.kernels.warmup import compile_kernels; print(compile_kernels())"
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "NUMBA_CACHE_DIR": tmp}
        res = subprocess.run(
            [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
        )
    return eval(res.stdout.strip().splitlines()[-1])  # a dict literal printed by the child


def write_long_file(stream, hours: float, path: Path) -> int:
    """``hours`` of ``stream`` tiled (time continuing), written one hour per chunk to ``path``."""
    from rssbench.sim.streamio import StreamWriter

    per_hour = round(3600.0 / stream.dt_s)
    hour = tiled(stream, per_hour)
    total = round(hours * per_hour)
    meta = {k: v for k, v in stream.meta.items() if k != "source"}
    with StreamWriter(path, meta) as w:
        done = 0
        while done < total:
            n = min(per_hour, total - done)
            part = head(hour, n)
            shift = done * stream.dt_s
            w.write(type(part)(t_s=part.t_s + shift, accel_mps2=part.accel_mps2, mag_nT=part.mag_nT,
                               gyro_rps=part.gyro_rps, rpm=part.rpm, meta=part.meta))  # fmt: skip
            done += n
    return total


def filter_file_child(src: Path, name: str) -> tuple[float, float]:
    """``rssbench filter SRC -f NAME`` in a fresh process: (peak RSS in MB, wall seconds)."""
    code = (
        "import resource, sys, time; from rssbench.cli import main; t0 = time.perf_counter(); "
        f"rc = main([{str(src)!r}, '-f', {name!r}, '-o', {str(src.with_name('out.parquet'))!r}]); "
        "w = time.perf_counter() - t0; "
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, w); sys.exit(rc)"
    ).replace("main([", "main(['filter', ")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    mb, wall = res.stdout.strip().splitlines()[-1].split()
    return float(mb), float(wall)


def tiled_with_truth(stream, n: int):
    """:func:`tiled`, the truth tiled along (the columns ``rssbench sim`` writes)."""
    import dataclasses

    from rssbench.sim.stream import Truth

    out, tr = tiled(stream, n), stream.truth
    if tr is None:
        return out
    reps = -(-n // len(stream))

    def tile(a):
        return np.concatenate([a] * reps)[:n]

    extra = {k: tile(v) for k, v in tr.extra.items() if np.ndim(v) == 1}
    truth = Truth(q_nb=tile(tr.q_nb), inc_rad=tile(tr.inc_rad), azi_rad=tile(tr.azi_rad),
                  tf_rad=tile(tr.tf_rad), extra=extra)  # fmt: skip
    return dataclasses.replace(out, truth=truth)


def filter_wall(src: Path, name: str, out: Path) -> float:
    """Wall seconds of ``rssbench filter SRC -f NAME -o OUT`` in a fresh process."""
    argv = [sys.executable, "-m", "rssbench", "filter", str(src), "-f", name, "-o", str(out)]
    t0 = time.perf_counter()
    subprocess.run(argv, capture_output=True, check=True)
    return time.perf_counter() - t0


def kernel_rate(src: Path, name: str, repeats: int) -> float:
    """``run_into`` alone over the chunks of ``src`` (read before, as ``rssbench filter`` reads
    them, the filter configured from the first), samples/s: best of ``repeats``."""
    from rssbench.filter.interface.base import FilterConfig
    from rssbench.filter.kernels.rows import O_SIZE
    from rssbench.filter.registry import make_filter
    from rssbench.sim import streamio

    chunks = list(streamio.iter_stream(src, columns=streamio.SENSOR_COLUMNS))
    filt = make_filter(name, FilterConfig.from_stream(chunks[0]))
    rows = np.empty((max(len(c) for c in chunks), O_SIZE))

    def once():
        filt.reset()
        for c in chunks:
            filt.run_into(c, rows[: len(c)])

    t, _ = best_of(once, repeats)
    return sum(len(c) for c in chunks) / t


def end_to_end_rows(stream, short: int, long: int, repeats: int) -> tuple[list[tuple], dict[str, str]]:
    """``rssbench filter`` end to end, CSV and Parquet: ``-f raw`` (the anchor), then ``-f rss-ukf``.
    The rows of :func:`main`'s table, and each row's ratio to its anchor (same format, this run)."""
    from rssbench.sim.streamio import write_stream

    rows, ratios = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        for fmt, label in (("csv", "CSV"), ("parquet", "Parquet")):
            files = {n: Path(tmp) / f"in{n}.{fmt}" for n in (short, long)}
            for n, path in files.items():
                write_stream(tiled_with_truth(stream, n), path)
            anchor = float("nan")
            for name in ("raw", "rss-ukf"):
                walls: dict[int, list[float]] = {short: [], long: []}
                for _ in range(repeats):  # interleaved: a burst of load falls on both sizes
                    for n in (short, long):
                        walls[n].append(filter_wall(files[n], name, Path(tmp) / f"out.{fmt}"))
                dt = min(walls[long]) - min(walls[short])
                rate = (long - short) / dt if dt > 0 else float("nan")
                spread = (max(walls[long]) - min(walls[long])) / min(walls[long])
                note = (f"best wall {min(walls[long]):.2f} s ({long:,}) less {min(walls[short]):.2f} s "
                        f"({short:,}), fresh processes, best of {repeats}")  # fmt: skip
                if name == "raw":
                    anchor = rate
                    row = f"rssbench filter -f raw, {label} in and out, end to end (the I/O path; anchor)"
                else:
                    k = kernel_rate(files[long], name, repeats)
                    note += f"; the kernel alone (run_into) {k:,.0f} /s, {rate / k:.0%} of the time in it"
                    row = f"rssbench filter -f {name}, {label} in and out, end to end"
                rows.append((row, f"{long - short:,} samples", rate, spread, note))
                ratios[row] = f"{rate / anchor:.2f}x raw ({label})"
    return rows, ratios


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=1.0, help="hours of 100 Hz data for the compiled rows")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--python-samples", type=int, default=1500, help="samples for the Python rows")
    ap.add_argument("--batch", default="64x6000", help="K streams x N samples for the batched rows")
    ap.add_argument("--sim-seconds", type=float, default=10.0, help="0: no simulator row")
    ap.add_argument("--jit", action="store_true", help="also measure the cold-cache compile time")
    ap.add_argument(
        "--hil-seconds", type=float, default=2.0,
        help="seconds per HIL case (bench_hil.py's runner over python-can virtual); 0: skip",
    )  # fmt: skip
    ap.add_argument(
        "--memory-hours", default="", help="e.g. 1,24: rssbench filter on files of that many hours (peak RSS)"
    )
    ap.add_argument(
        "--io-samples", default="20000,200000",
        help="SHORT,LONG: the files of the rssbench filter end-to-end rows (0: no such rows)",
    )  # fmt: skip
    args = ap.parse_args()

    from rssbench.filter.interface.base import FilterConfig
    from rssbench.filter.kernels.batch import run_batch
    from rssbench.filter.kernels.paper import FastPaperUKF, FastWhiteUKF
    from rssbench.filter.kernels.rss import FastRssUKF
    from rssbench.filter.paper_ukf import PaperUKF
    from rssbench.filter.rss_ukf import RssUKF
    from rssbench.sim.mujoco_sim import BhaSimulator
    from rssbench.sim.scenario import load_scenario, with_overrides

    print(f"machine: {machine()}")
    n_long = round(args.hours * 3600 * 100)
    paper = paper_stream(min(args.hours * 3600, 600.0))
    paper_long = tiled(paper, n_long)
    mj = BhaSimulator(with_overrides(load_scenario("rotating-150rpm-steering"), duration_s=60.0)).simulate()
    mj_long = tiled(mj, n_long)
    k, n = (int(v) for v in args.batch.lower().split("x"))

    rows: list[tuple[str, str, float, float, str]] = []  # name, work, rate, spread, note
    fp_rate, fp_spread = filterpy_rate(paper, args.python_samples, args.repeats)
    rows.append(
        ("filterpy UKF, paper's model (anchor)", f"{args.python_samples} samples", fp_rate, fp_spread, "")
    )

    # the Python oracle on a short head, the compiled filter on the long stream (paper-ukf on the
    # kinematic paper experiment, rss-ukf on the MuJoCo scenario)
    fast, first = {}, {}
    for label, py_cls, fast_cls, src, long in (
        ("paper-ukf", PaperUKF, FastPaperUKF, paper_long, paper_long),
        ("rss-ukf", RssUKF, FastRssUKF, mj, mj_long),
    ):
        short = head(src, args.python_samples)
        py = py_cls(FilterConfig.from_stream(short))
        t, sp = best_of(lambda: py.run(short), args.repeats)  # noqa: B023
        rows.append((f"{label}, Python (oracle)", f"{len(short)} samples", len(short) / t, sp, ""))
        f = fast[label] = fast_cls(FilterConfig.from_stream(long))
        t0 = time.perf_counter()
        f.run(short)  # loads the cached machine code (or compiles it): kept out of the timings
        first[label] = time.perf_counter() - t0
        t, sp = best_of(lambda: f.run(long), args.repeats)  # noqa: B023
        rows.append(
            (f"{label}, compiled", f"{args.hours:g} h at 100 Hz", n_long / t, sp, f"{t:.2f} s for the run")
        )
    fast_p, fast_r = fast["paper-ukf"], fast["rss-ukf"]

    # live: step() one frame at a time (the HIL path), compiled
    frames = list(head(mj, 2000).frames())

    def live():
        fast_r.reset()
        for fr in frames:
            fast_r.step(fr)

    t, sp = best_of(live, args.repeats)
    rows.append(("rss-ukf, compiled, step() per frame", f"{len(frames)} frames", len(frames) / t, sp,
                 f"{t / len(frames) * 1e6:.1f} us per frame"))  # fmt: skip

    fast_w = FastWhiteUKF(FilterConfig.from_stream(paper_long))
    batched = (
        ("paper-ukf", fast_p, paper_long, False), ("paper-ukf", fast_p, paper_long, True),
        ("white-ukf", fast_w, paper_long, False), ("rss-ukf", fast_r, mj_long, False),
    )  # fmt: skip
    for label, filt, src, reuse in batched:
        # K streams: the same n samples, each stream with its own accelerometer noise
        rng = np.random.default_rng(1)
        t_b = np.stack([src.t_s[:n]] * k)
        accel = src.accel_mps2[:n][None] + rng.normal(0.0, 0.05, (k, n, 3))
        mag = None if src.mag_nT is None else np.stack([src.mag_nT[:n]] * k)
        gyro = None if src.gyro_rps is None else np.stack([src.gyro_rps[:n]] * k)
        rpm = None if src.rpm is None else np.stack([src.rpm[:n]] * k)
        run_batch(
            filt, t_b[:2, :10], accel[:2, :10], *(None if a is None else a[:2, :10] for a in (mag, gyro, rpm))
        )
        out = np.empty((k, n, 15)) if reuse else None
        t, sp = best_of(lambda: run_batch(filt, t_b, accel, mag, gyro, rpm, out=out), args.repeats)  # noqa: B023
        how = "lane kernel (SIMD over streams)" if label != "rss-ukf" else "single-stream kernel per thread"
        note = f"filter-steps/s; {how}" + ("; output array reused (Monte Carlo loop)" if reuse else "")
        rows.append((f"{label}, compiled, batched", f"{k} x {n} streams", k * n / t, sp, note))

    if args.sim_seconds > 0:
        sys.path.insert(0, str(Path(__file__).parent))
        from bench_sim import bench

        from rssbench.sim.scenario import Scenario

        sim = with_overrides(Scenario(), duration_s=args.sim_seconds)
        full, inside, bare = bench(sim)
        note = f"MuJoCo's own share {inside / full:.0%}; bare mj_step RTF {args.sim_seconds / bare:.0f}"
        rows.append(("MuJoCo simulator, default scenario, 1 kHz", f"{args.sim_seconds:g} s simulated",
                     args.sim_seconds / full, float("nan"), note))  # fmt: skip
        sim_anchor = args.sim_seconds / bare

    if args.hil_seconds > 0:
        sys.path.insert(0, str(Path(__file__).parent))
        from bench_hil import ANCHOR_S, FULL_BUS_FPS, run_case

        bus = {"interface": "virtual", "channel": "rssbench-bench-speed"}
        run_case(bus, "rss-ukf", 1000.0, 0.5, False)  # warm-up, not reported
        r = run_case(bus, "rss-ukf", 1000.0, args.hil_seconds, False)
        note = (
            f"p50 {r['p50'] * 1e3:.3f} ms, p99.9 {r['p999'] * 1e3:.3f} ms, max {r['max'] * 1e3:.3f} ms, "
            f"{r['att']} attitude frames; one run (5 runs and their controls: bench_hil.py --repeat 5)"
        )
        rows.append(("HIL runner, rss-ukf, 1 kHz (4 sensor frames a sample), python-can virtual",
                     f"{r['samples']} samples", r["p99"], float("nan"), note))  # fmt: skip
        r = run_case(bus, "rss-ukf", FULL_BUS_FPS / 4.0, args.hil_seconds, False)
        note = f"{r['lost']} of {r['sent']} sensor frames lost; p99 latency {r['p99'] * 1e3:.2f} ms"
        rows.append(("HIL runner, rss-ukf, a full 1 Mbit/s bus of sensor frames offered",
                     f"{r['sent']} frames", r["fps"], float("nan"), note))  # fmt: skip

    for hours in [float(h) for h in args.memory_hours.split(",") if h]:
        with tempfile.TemporaryDirectory() as tmp:
            src = Path(tmp) / "in.parquet"
            n_rows = write_long_file(mj, hours, src)
            for name in ("rss-ukf",) + (("raw",) if hours <= 1 else ()):
                mb, wall = filter_file_child(src, name)
                how = "chunked" if name == "rss-ukf" else "one-shot read (not compiled)"
                label = f"rssbench filter -f {name}, {hours:g} h Parquet file, {how}"
                note = f"peak RSS {mb:.0f} MB, {wall:.1f} s wall"
                rows.append((label, f"{n_rows:,} samples", n_rows / wall, float("nan"), note))

    io_ratios: dict[str, str] = {}  # the end-to-end rows' ratios to raw (their anchor)
    if args.io_samples != "0":
        short_n, long_n = (int(v) for v in args.io_samples.split(","))
        io_rows, io_ratios = end_to_end_rows(mj, short_n, long_n, args.repeats)
        rows.extend(io_rows)

    print(
        f"first call (cached machine code loaded): paper-ukf {first['paper-ukf']:.2f} s, "
        f"rss-ukf {first['rss-ukf']:.2f} s"
    )
    if args.jit:
        print("cold-cache compile (s):", {name: round(v, 1) for name, v in cold_jit_seconds().items()})
    print()
    print("| row | work | rate | ratio to its anchor (same run) | spread | note |")
    print("|---|---|---:|---:|---:|---|")
    for name, work, rate, spread, note in rows:
        if name.startswith("MuJoCo"):
            rate_s, ratio = f"RTF {rate:,.0f}", f"{rate / sim_anchor:.2f}x bare mj_step"
        elif name.startswith("HIL runner") and "1 kHz" in name:
            rate_s, ratio = f"p99 {rate * 1e3:.3f} ms", f"{rate / ANCHOR_S:.1f}x one CAN frame time"
        elif name.startswith("HIL runner"):
            rate_s, ratio = f"{rate:,.0f} frames/s", f"{rate / FULL_BUS_FPS:.2f}x a full 1 Mbit/s bus"
        elif name in io_ratios:
            rate_s, ratio = f"{rate:,.0f} /s", io_ratios[name]
        else:
            rate_s, ratio = f"{rate:,.0f} /s", f"{rate / fp_rate:,.1f}x filterpy"
        spread_s = "-" if np.isnan(spread) else f"{spread:.0%}"
        print(f"| {name} | {work} | {rate_s} | {ratio} | {spread_s} | {note} |")
    print()
    print(
        "HIL anchors: one 8-byte frame on a full 1 Mbit/s bus (143 us) and that bus's 7,000 frames/s; "
        "every bus and rate: python benchmarks/bench_hil.py"
    )


if __name__ == "__main__":
    main()
