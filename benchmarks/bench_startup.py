"""Start-up cost of the command line (issue 18): wall time and import time of the commands that
only print, and of ``rssbench filter -f rss-ukf`` on a 6,000-sample CSV. Never part of the tests.

    python benchmarks/bench_startup.py [--runs 5] [--stream FILE.csv]

Each command runs ``--runs`` times as a fresh ``python -m rssbench`` process; the table gives the
median wall time (``time.perf_counter`` around ``subprocess.run``) and the median, over 3 more runs
under ``python -X importtime``, of the total import time (the sum of the top-level imports'
cumulative times; importtime's own bookkeeping makes it a little larger than without). For the
filter it also gives the start-up, from the process's start to the first chunk handed to the filter
(the kernels loaded from numba's cache by then, ``AttitudeFilter.run_into`` not yet entered), and
the imports' share of the whole command. Without ``--stream``, the stream is 180 s of the paper
scenario (33.3 Hz: 6,000 samples), simulated once as CSV. Run the filter once before (``rssbench
compile``) so that the kernels come from numba's cache, as after an install.
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from machine import cpu_name

#: the command line, timing the first chunk handed to a filter (stderr: ``T_FIRST_CHUNK <clock>``)
FIRST_CHUNK = r"""
import runpy, sys, time
import rssbench.filter.interface.base as base
run_into = base.AttitudeFilter.run_into
def first(self, *args, **kw):
    if not first.seen:
        first.seen = True
        print("T_FIRST_CHUNK", time.perf_counter(), file=sys.stderr, flush=True)
    return run_into(self, *args, **kw)
first.seen = False
base.AttitudeFilter.run_into = first
sys.argv = ["rssbench", *sys.argv[1:]]
runpy.run_module("rssbench", run_name="__main__", alter_sys=True)
"""

_TOP_LEVEL = re.compile(r"import time:\s+\d+ \|\s+(\d+) \| (\S.*)$")


def _wall(argv: list[str]) -> float:
    t0 = time.perf_counter()  # CLOCK_MONOTONIC: the child's perf_counter reads the same clock
    subprocess.run(argv, capture_output=True, check=True)
    return time.perf_counter() - t0


def _imports_s(args: list[str]) -> float:
    """The total import time of one ``python -X importtime -m rssbench ARGS``, seconds."""
    argv = [sys.executable, "-X", "importtime", "-m", "rssbench", *args]
    result = subprocess.run(argv, capture_output=True, text=True, check=True)
    return sum(int(m.group(1)) for m in map(_TOP_LEVEL.match, result.stderr.splitlines()) if m) / 1e6


def _first_chunk_s(args: list[str]) -> float:
    t0 = time.perf_counter()
    argv = [sys.executable, "-c", FIRST_CHUNK, *args]
    result = subprocess.run(argv, capture_output=True, text=True, check=True)
    mark = next(line for line in result.stderr.splitlines() if line.startswith("T_FIRST_CHUNK"))
    return float(mark.split()[1]) - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5, help="runs per command, wall time (default: 5)")
    ap.add_argument("--stream", help="a CSV stream (default: 180 s of the paper scenario, simulated)")
    opts = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="rssbench-startup-") as folder:
        _measure(opts, Path(folder))


def _measure(opts: argparse.Namespace, tmp: Path) -> None:
    stream = opts.stream
    if stream is None:
        subprocess.run(
            [sys.executable, "-m", "rssbench", "sim", "paper", "-o", str(tmp / "sim"), "--duration", "180",
             "--format", "csv"],
            capture_output=True, check=True,
        )  # fmt: skip
        stream = str(tmp / "sim" / "stream.csv")
    filt = ["filter", "-f", "rss-ukf", stream, "-o", str(tmp / "att.csv")]
    commands = {
        "rssbench --help": ["--help"],
        "rssbench filter --list": ["filter", "--list"],
        "rssbench sim --list": ["sim", "--list"],
        "rssbench filter -f rss-ukf (6,000 samples)": filt,
    }
    _wall([sys.executable, "-m", "rssbench", *filt])  # once: the page cache and numba's cache warm
    load = os.getloadavg()[0]
    rows = []
    for name, args in commands.items():
        wall = statistics.median(_wall([sys.executable, "-m", "rssbench", *args]) for _ in range(opts.runs))
        imports = statistics.median(_imports_s(args) for _ in range(3))
        rows.append((name, wall, imports))
        load = max(load, os.getloadavg()[0])
    first = statistics.median(_first_chunk_s(filt) for _ in range(opts.runs))
    load = max(load, os.getloadavg()[0])
    print(
        f"machine: {cpu_name()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
        f"load average up to {load:.1f}; median of {opts.runs} runs (imports: of 3)\n"
    )
    print("| command | wall s | imports s (-X importtime) |")
    print("|---|---:|---:|")
    for name, wall, imports in rows:
        print(f"| `{name}` | {wall:.3f} | {imports:.3f} |")
    wall = rows[-1][1]
    print(
        f"\nrss-ukf: start-up to the first chunk {first:.3f} s; imports {rows[-1][2]:.3f} s, "
        f"{rows[-1][2] / wall:.0%} of the whole command ({wall:.3f} s)"
    )


if __name__ == "__main__":
    main()
