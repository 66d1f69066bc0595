"""Simulator speed: real-time factor of the MuJoCo scenario runs vs bare ``mj_step`` on the same model.

    python benchmarks/bench_sim.py [--seconds 60] [--memory-hours 1]

For each scenario: the full simulator (controls, MuJoCo, sensor chains, stream assembly) over
``--seconds`` of simulated time; the wall time spent inside MuJoCo's rollout for exactly
those steps (same controls, same contacts: the anchor), so that full / MuJoCo is the
overhead of everything around MuJoCo; and bare ``mujoco.mj_step`` from the initial state
with zero controls (no rib pushing, so fewer contacts) for the same number of steps.
With ``--memory-hours H`` a child process simulates H hours of the default scenario to a
Parquet file in chunks and reports its peak RSS (memory must not grow with the run length).
With ``--breakdown`` a second run of each scenario (after the timed one, so that the table's
figures carry no timer) splits the wall time per control block between the simulator's parts:
the controls (rib timing included), MuJoCo's rollout, the divergence check, the drilling step,
the per-chunk stream assembly (sensor chains, truth) and the rest.
"""

from __future__ import annotations

import argparse
import platform
import resource
import subprocess
import sys
import tempfile
import time
from collections import defaultdict

import mujoco

from rssbench.sim.mujoco_sim import CONTROL_BLOCK_S, BhaSimulator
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


#: the simulator's parts ``--breakdown`` times: method, label
PARTS = (
    ("_controls", "controls"),
    ("_check_diverged", "check"),
    ("_drill", "drill"),
    ("_assemble", "assemble"),
    ("_site_velocity_now", "assemble"),
)


def breakdown(s: Scenario) -> dict[str, float]:
    """Wall microseconds per control block of each part of a run of ``s`` (its methods wrapped
    with a timer, which adds well under a microsecond a call); "rest" is the remainder."""
    sim = BhaSimulator(s)
    spent: dict[str, float] = defaultdict(float)

    def timed(fn, label: str):
        def run(*args):
            t0 = time.perf_counter()
            try:
                return fn(*args)
            finally:
                spent[label] += time.perf_counter() - t0

        return run

    for name, label in PARTS:
        setattr(sim, name, timed(getattr(sim, name), label))
    t0 = time.perf_counter()
    for _ in sim.chunks():
        pass
    full = time.perf_counter() - t0
    spent["rollout"] = sim.physics_time_s
    spent["rest"] = full - sum(spent.values())
    blocks = s.duration_s / CONTROL_BLOCK_S
    return {k: v / blocks * 1e6 for k, v in spent.items()}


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
    ap.add_argument("--breakdown", action="store_true", help="also time the simulator's parts")
    ap.add_argument("--memory-child", type=float, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.memory_child:
        memory_child(args.memory_child)
        return
    print(
        f"machine: {platform.machine()}, python {platform.python_version()}, mujoco {mujoco.__version__}; "
        f"{args.seconds:g} s simulated per scenario, one thread"
    )
    # the process's first simulator loads numba and the compiled per-block kernels (from numba's
    # cache, or compiles them): a one-off cost, kept out of the first scenario's figures
    t0 = time.perf_counter()
    BhaSimulator(with_overrides(Scenario(), duration_s=CONTROL_BLOCK_S)).simulate()
    print(f"start-up, once a process (numba and the simulator's kernels): {time.perf_counter() - t0:.2f} s")
    print()
    print(
        "| scenario | physics Hz | real-time factor | MuJoCo's share of it (RTF) | overhead (full / MuJoCo) "
        "| bare mj_step from rest (RTF) |"
    )
    print("|---|---:|---:|---:|---:|---:|")
    parts: dict[str, dict[str, float]] = {}
    for name in ["default (Scenario())", *builtin_names()]:
        s = Scenario() if name.startswith("default") else load_scenario(name)
        s = with_overrides(s, duration_s=args.seconds)
        full, inside, bare = bench(s)
        print(
            f"| {name} | {s.sensor.physics_rate_hz:g} | {s.duration_s / full:.0f} | "
            f"{s.duration_s / inside:.0f} | {full / inside:.2f} | {s.duration_s / bare:.0f} |"
        )
        if args.breakdown:
            parts[name] = breakdown(s)
    if parts:
        labels = ["rollout", *dict.fromkeys(label for _, label in PARTS), "rest"]
        print()
        print(f"Wall time per control block ({CONTROL_BLOCK_S * 1e3:g} ms simulated), microseconds:")
        print()
        print("| scenario | " + " | ".join(labels) + " | all but rollout |")
        print("|---|" + "---:|" * (len(labels) + 1))
        for name, us in parts.items():
            cells = " | ".join(f"{us[label]:.0f}" for label in labels)
            print(f"| {name} | {cells} | {sum(us.values()) - us['rollout']:.0f} |")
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
