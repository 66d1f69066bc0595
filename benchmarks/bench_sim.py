"""Simulator speed: real-time factor of the MuJoCo scenario runs vs bare ``mj_step`` on the same model.

    python benchmarks/bench_sim.py [--seconds 60] [--memory-hours 1]

For each scenario: the full simulator (controls, MuJoCo, sensor chains, stream assembly) over
``--seconds`` of simulated time; the wall time spent inside MuJoCo's rollout for exactly
those steps (same controls, same contacts: the anchor), so that full / MuJoCo is the
overhead of everything around MuJoCo; and bare ``mujoco.mj_step`` from the initial state
with zero controls (no rib pushing, so fewer contacts) for the same number of steps.
With ``--memory-hours H`` a child process simulates H hours of the default scenario to a
Parquet file in chunks and reports its peak RSS (memory must not grow with the run length).
"""

from __future__ import annotations

import argparse
import platform
import resource
import subprocess
import sys
import tempfile
import time

import mujoco

from rssbench.sim.mujoco_sim import BhaSimulator
from rssbench.sim.scenario import Scenario, builtin_names, load_scenario, with_overrides


def bench(s: Scenario) -> tuple[float, float, float]:
    sim = BhaSimulator(s)
    t0 = time.perf_counter()
    for _ in sim.chunks():
        pass
    full = time.perf_counter() - t0
    inside = sim.physics_time_s
    steps = round(s.duration_s * s.sensor.physics_rate_hz)
    sim.reset()
    t0 = time.perf_counter()
    mujoco.mj_step(sim.model, sim.data, nstep=steps)
    bare = time.perf_counter() - t0
    return full, inside, bare


def memory_child(hours: float) -> None:
    from pathlib import Path

    from rssbench.simulate import simulate_to_file

    s = with_overrides(Scenario(), duration_s=hours * 3600.0)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        simulate_to_file(s, Path(tmp), "parquet", quiet=True)
        wall = time.perf_counter() - t0
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"{peak_mb:.0f} {wall:.1f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--memory-hours", type=float, default=0.0)
    ap.add_argument("--memory-child", type=float, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.memory_child:
        memory_child(args.memory_child)
        return
    print(
        f"machine: {platform.machine()}, python {platform.python_version()}, mujoco {mujoco.__version__}; "
        f"{args.seconds:g} s simulated per scenario, one thread"
    )
    print()
    print(
        "| scenario | physics Hz | real-time factor | MuJoCo's share of it (RTF) | overhead (full / MuJoCo) "
        "| bare mj_step from rest (RTF) |"
    )
    print("|---|---:|---:|---:|---:|---:|")
    for name in ["default (Scenario())", *builtin_names()]:
        s = Scenario() if name.startswith("default") else load_scenario(name)
        s = with_overrides(s, duration_s=args.seconds)
        full, inside, bare = bench(s)
        print(
            f"| {name} | {s.sensor.physics_rate_hz:g} | {s.duration_s / full:.0f} | "
            f"{s.duration_s / inside:.0f} | {full / inside:.2f} | {s.duration_s / bare:.0f} |"
        )
    if args.memory_hours:
        print()
        print("| run (default scenario, chunked to Parquet) | peak RSS | wall time | real-time factor |")
        print("|---|---:|---:|---:|")
        for hours in (args.memory_hours / 60.0, args.memory_hours):
            out = subprocess.run(
                [sys.executable, __file__, "--memory-child", str(hours)],
                capture_output=True,
                text=True,
                check=True,
            ).stdout.split()
            peak, wall = float(out[0]), float(out[1])
            print(f"| {hours * 60:g} min | {peak:.0f} MB | {wall:.1f} s | {hours * 3600 / wall:.0f} |")


if __name__ == "__main__":
    main()
