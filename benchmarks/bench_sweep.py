"""Sweep throughput: runs per minute locally at 1 and 2 workers and through a Dask scheduler with
2 worker processes on this machine, and the scheduler's overhead per task. Never part of the tests.

    python benchmarks/bench_sweep.py [--runs 40] [--duration 4] [--repeat 2]

Every case runs the same sweep (``--runs`` seeds of the rotating scenario, ``--duration`` s each,
raw + rss-ukf) into a fresh folder, cold: the wall time includes starting the worker processes
and their first import of rssbench (numba kernels from the on-disk cache), as a user sees it.
The Dask cluster (``LocalCluster``, 127.0.0.1, no dashboard) is started before the clock, as an
existing cluster would be; its first sweep is cold (the workers import rssbench on the first task),
a second sweep on it is warm. Overhead per task: 2,000 no-op tasks through the scheduler (submit to
result, one at a time in flight per worker thread) and through the local pool, per task; and the
Dask sweep's time minus the local 2-worker sweep's time, per run.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures import wait as cf_wait
from multiprocessing import get_context
from pathlib import Path

from machine import cpu_name

from rssbench.sweep.execute import read_results, run_sweep
from rssbench.sweep.run import noop
from rssbench.sweep.spec import sweep_from_dict


def _sweep(runs: int, duration_s: float):
    return sweep_from_dict(
        {
            "name": "bench",
            "base": "rotating-150rpm-steering",
            "filters": ["raw", "rss-ukf"],
            "settle_s": 1.0,
            "scenario": {"duration_s": duration_s},
            "vary": {"seed": {"start": 0, "stop": runs - 1, "num": runs}},
        },
        "bench",
    )


def _timed(sweep, root: Path, tag: str, **kw) -> tuple[float, float]:
    """Wall seconds of one cold sweep, and the compute seconds (sim + filters) its rows report."""
    t0 = time.perf_counter()
    s = run_sweep(sweep, root / tag, progress=False, **kw)
    wall = time.perf_counter() - t0
    assert s.ok == len(sweep), s.line()
    t = read_results(root / tag, ["run_id", "sim_s", "filter_s"]).to_pydict()
    sim = dict(zip(t["run_id"], t["sim_s"], strict=True))
    return wall, sum(sim.values()) + sum(t["filter_s"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--duration", type=float, default=4.0, help="simulated seconds per run")
    ap.add_argument("--noop", type=int, default=2000, help="no-op tasks for the overhead")
    ap.add_argument("--repeat", type=int, default=2, help="repeats of each case (the best is shown)")
    args = ap.parse_args()
    from distributed import Client, LocalCluster
    from distributed import as_completed as dask_completed

    sweep = _sweep(args.runs, args.duration)
    results: dict[str, tuple[float, float]] = {}

    def keep(name: str, value: tuple[float, float]) -> None:  # the best of the repeats
        if name not in results or value[0] < results[name][0]:
            results[name] = value

    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        for rep in range(args.repeat):
            keep("local, 1 worker", _timed(sweep, root, f"l1-{rep}", workers=1))
            keep("local, 2 workers", _timed(sweep, root, f"l2-{rep}", workers=2))
            with LocalCluster(
                n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
            ) as cluster:
                address = cluster.scheduler_address
                keep("dask, 2 workers (cold)", _timed(sweep, root, f"d2-{rep}", scheduler=address))
                keep("dask, 2 workers (warm)", _timed(sweep, root, f"d2w-{rep}", scheduler=address))
                with Client(address) as client:
                    client.gather([client.submit(noop, i, pure=False) for i in range(20)])  # warm
                    t0 = time.perf_counter()
                    futures = [client.submit(noop, i, pure=False) for i in range(args.noop)]
                    for _ in dask_completed(futures):
                        pass
                    dask_noop_ms = 1e3 * (time.perf_counter() - t0) / args.noop
        with ProcessPoolExecutor(2, mp_context=get_context("spawn")) as pool:
            cf_wait([pool.submit(noop, i) for i in range(20)])
            t0 = time.perf_counter()
            cf_wait([pool.submit(noop, i) for i in range(args.noop)])
            pool_noop_ms = 1e3 * (time.perf_counter() - t0) / args.noop
    load = max(load, os.getloadavg()[0])

    anchor = args.runs / results["local, 1 worker"][0] * 60.0
    print(
        f"machine: {cpu_name()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
        f"load average up to {load:.1f}; sweep: {args.runs} runs x {args.duration:g} s simulated, "
        f"raw + rss-ukf; best of {args.repeat}"
    )
    print()
    print("| case | wall s | runs/min | vs local 1 worker | compute s (sim + filters) |")
    print("|---|---:|---:|---:|---:|")
    for name, (wall, compute) in results.items():
        rate = args.runs / wall * 60.0
        print(f"| {name} | {wall:.1f} | {rate:.0f} | {rate / anchor:.2f}x | {compute:.1f} |")
    extra = (results["dask, 2 workers (cold)"][0] - results["local, 2 workers"][0]) / args.runs
    print()
    print(
        f"scheduler overhead per task: no-op through Dask {dask_noop_ms:.2f} ms, through the local pool "
        f"{pool_noop_ms:.2f} ms; Dask sweep (cold) minus local 2-worker sweep: {1e3 * extra:+.0f} ms per run"
    )


if __name__ == "__main__":
    main()
