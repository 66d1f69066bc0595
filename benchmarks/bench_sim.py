"""Simulator speed: real-time factor of the MuJoCo scenario runs vs bare ``mj_step`` on the same model.

    python benchmarks/bench_sim.py [--seconds 60] [--memory-hours 1] [--breakdown]
    python benchmarks/bench_sim.py --baseline /tmp/simbase [--repeats 5] [--scenarios default,...]
    python benchmarks/bench_sim.py --baseline /tmp/simbase --equal [--seconds 3] [--chunk 1]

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

With ``--baseline TREE`` (a checkout of another commit, ``git worktree add /tmp/simbase REV``)
the simulator of ``TREE/sim`` and this checkout's run alternately, each in a fresh process per
run (``rssbench.sim`` imported from that folder, everything else from this install), ``--repeats``
times per scenario, the order swapped every repeat: the same minutes of a shared machine for
both. It prints each side's median and best real-time factor, the median overhead ratio, and
the median of the paired ratios now / baseline. With ``--equal`` it instead runs every scenario
of ``--scenarios`` (default: all) on both sides for ``--seconds`` in chunks of ``--chunk`` seconds,
through ``rssbench sim``'s own path (the closed loop where a scenario has one), and compares every
column of the stream table and ``rib_forces_block``: bit for bit, and the largest difference
relative to the column's largest value (exit status 1 when any differs).
"""

from __future__ import annotations

import argparse
import importlib.abc
import importlib.machinery
import json
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import mujoco


class _SimFrom(importlib.abc.MetaPathFinder):
    """Imports ``rssbench.sim`` and its modules from another folder (``--baseline``'s child):
    ahead of every other finder, an editable install's included."""

    def __init__(self, folder: Path) -> None:
        self.folder = str(folder)

    def find_spec(self, fullname, path=None, target=None):
        if fullname == "rssbench.sim":
            return importlib.machinery.PathFinder.find_spec(fullname, [str(Path(self.folder).parent)])
        if fullname.startswith("rssbench.sim."):
            return importlib.machinery.PathFinder.find_spec(fullname, [self.folder])
        return None


if "--sim-from" in sys.argv:  # before the simulator is imported
    _folder = Path(sys.argv[sys.argv.index("--sim-from") + 1]).resolve()
    if _folder.name != "sim":
        raise SystemExit(f"--sim-from {_folder}: expected a folder named sim")
    sys.meta_path.insert(0, _SimFrom(_folder))

from rssbench.sim.mujoco_sim import CONTROL_BLOCK_S, BhaSimulator  # noqa: E402
from rssbench.sim.scenario import Scenario, builtin_names, load_scenario, with_overrides  # noqa: E402

#: ``--baseline``'s scenarios unless told (``--equal``: all)
SCENARIOS = "default,rotating-150rpm-steering"


def scenario_named(name: str, seconds: float) -> Scenario:
    """A built-in scenario, or ``default`` (``Scenario()``), for ``seconds`` of simulated time."""
    s = Scenario() if name.startswith("default") else load_scenario(name)
    return with_overrides(s, duration_s=seconds)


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


def run_child(name: str, seconds: float) -> None:
    """One timed run of scenario ``name`` in this process (after the one-off start-up): prints
    JSON with the file the simulator came from, full, inside-MuJoCo and bare wall seconds."""
    import rssbench.sim.mujoco_sim as simulator

    BhaSimulator(with_overrides(Scenario(), duration_s=CONTROL_BLOCK_S)).simulate()
    full, inside, bare = bench(scenario_named(name, seconds))
    print(json.dumps({"source": simulator.__file__, "full": full, "inside": inside, "bare": bare}))


def stream_child(names: list[str], seconds: float, chunk_s: float, out: str) -> None:
    """Every column of each scenario's stream table (``rssbench sim``'s path), into ``out`` (.npz)."""
    import numpy as np

    import rssbench.sim.mujoco_sim as simulator
    from rssbench.hil.closed_loop import simulate_chunks
    from rssbench.sim.streamio import stream_table

    arrays = {}
    for name in names:
        sim, chunks = simulate_chunks(scenario_named(name, seconds), chunk_s=chunk_s)
        table = stream_table(simulator.concatenate(list(chunks)))
        for col in table.column_names:
            arrays[f"{name}|{col}"] = np.asarray(
                table.column(col).to_numpy(zero_copy_only=False), dtype=float
            )
        arrays[f"{name}|rib_forces_block"] = np.array(sim.rib_forces_block, dtype=float)
    np.savez(out, **arrays)
    print(json.dumps({"source": simulator.__file__}))


def sides_of(baseline: Path) -> dict[str, Path]:
    return {"baseline": baseline.resolve() / "sim", "now": Path(__file__).resolve().parents[1] / "sim"}


def child(side: str, folder: Path, args: list[str]) -> dict:
    """Run this script with ``rssbench.sim`` from ``folder``; its last line, JSON, checked."""
    cmd = [sys.executable, __file__, "--sim-from", str(folder), *args]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    res = json.loads(out.strip().splitlines()[-1])
    if not res["source"].startswith(str(folder)):
        raise SystemExit(f"{side}: the simulator came from {res['source']}, not {folder}")
    return res


def equal(baseline: Path, names: list[str], seconds: float, chunk_s: float) -> bool:
    """``--equal``: the stream of every scenario in ``names``, old against new."""
    import numpy as np

    sides = sides_of(baseline)
    with tempfile.TemporaryDirectory() as tmp:
        files = {side: str(Path(tmp) / f"{side}.npz") for side in sides}
        for side, folder in sides.items():
            run = ["--stream-child", ",".join(names), "--seconds", str(seconds), "--chunk", str(chunk_s)]
            child(side, folder, [*run, "--out", files[side]])
        old, new = np.load(files["baseline"]), np.load(files["now"])
        if sorted(old.files) != sorted(new.files):
            print(f"different columns: {sorted(set(old.files) ^ set(new.files))}")
            return False
        identical, worst = 0, {}
        for key in old.files:
            a, b = old[key], new[key]
            same = a.shape == b.shape and np.array_equal(a, b, equal_nan=True)
            identical += same
            finite = np.isfinite(a)
            scale = float(np.max(np.abs(a[finite]))) if finite.any() else 0.0
            diff = float(np.nanmax(np.abs(a - b))) if a.shape == b.shape and a.size else 0.0
            rel = diff / scale if scale > 0.0 else diff
            name = key.split("|")[0]
            if not same and rel >= worst.get(name, ("", -1.0))[1]:
                worst[name] = (key.split("|")[1], rel)
    print(
        f"{identical} of {len(old.files)} arrays bit-identical "
        f"({len(names)} scenarios, {seconds:g} s, {chunk_s:g} s chunks)"
    )
    for name, (col, rel) in worst.items():
        print(f"  {name}: largest difference in {col}, {rel:.2e} of its largest value")
    return identical == len(old.files)


def compare(baseline: Path, names: list[str], seconds: float, repeats: int) -> None:
    """``--baseline``: this checkout's simulator against ``baseline/sim``, interleaved runs."""
    sides = sides_of(baseline)
    print(f"baseline: {sides['baseline']}; now: {sides['now']}; {repeats} runs each, interleaved")
    print()
    print(
        "| scenario | RTF baseline (median / best) | RTF now (median / best) | now / baseline "
        "(median of pairs) | overhead baseline | overhead now | MuJoCo's RTF baseline / now |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|")
    for name in names:
        runs: dict[str, list[dict]] = {"baseline": [], "now": []}
        for r in range(repeats):
            for side in ("baseline", "now") if r % 2 == 0 else ("now", "baseline"):
                runs[side].append(child(side, sides[side], ["--child", name, "--seconds", str(seconds)]))
        rtf = {k: [seconds / x["full"] for x in v] for k, v in runs.items()}
        ovh = {k: statistics.median(x["full"] / x["inside"] for x in v) for k, v in runs.items()}
        mj = {k: statistics.median(seconds / x["inside"] for x in v) for k, v in runs.items()}
        pairs = statistics.median(n / b for n, b in zip(rtf["now"], rtf["baseline"], strict=True))
        cell = {k: f"{statistics.median(v):.0f} / {max(v):.0f}" for k, v in rtf.items()}
        print(
            f"| {name} | {cell['baseline']} | {cell['now']} | {pairs:.3f} | {ovh['baseline']:.2f} | "
            f"{ovh['now']:.2f} | {mj['baseline']:.0f} / {mj['now']:.0f} |",
            flush=True,
        )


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
    ap.add_argument(
        "--baseline", type=Path, help="a checkout of another commit: its simulator against this one"
    )
    ap.add_argument("--repeats", type=int, default=5, help="--baseline: runs per side and scenario")
    ap.add_argument(
        "--scenarios",
        default=SCENARIOS,
        help="--baseline: comma-separated scenario names (default: Scenario()), or all",
    )
    ap.add_argument("--equal", action="store_true", help="--baseline: compare the streams instead of timing")
    ap.add_argument("--chunk", type=float, default=1.0, help="--equal: chunk length, seconds")
    ap.add_argument("--memory-child", type=float, help=argparse.SUPPRESS)
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--stream-child", help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    ap.add_argument("--sim-from", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.memory_child:
        memory_child(args.memory_child)
        return
    if args.child:
        run_child(args.child, args.seconds)
        return
    if args.stream_child:
        stream_child(args.stream_child.split(","), args.seconds, args.chunk, args.out)
        return
    if args.baseline and args.equal:
        every = ["default", *builtin_names()]
        names = every if args.scenarios in ("all", SCENARIOS) else args.scenarios.split(",")
        sys.exit(0 if equal(args.baseline, names, args.seconds, args.chunk) else 1)
    if args.baseline:
        py = platform.python_version()
        print(
            f"machine: {platform.machine()}, python {py}, mujoco {mujoco.__version__}; "
            f"{args.seconds:g} s simulated per run, one thread"
        )
        names = ["default", *builtin_names()] if args.scenarios == "all" else args.scenarios.split(",")
        compare(args.baseline, names, args.seconds, args.repeats)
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
        s = scenario_named(name, args.seconds)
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
