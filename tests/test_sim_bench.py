"""``benchmarks/bench_sim.py --baseline``: the simulator of another checkout against this one, in
child processes that import ``rssbench.sim`` from the folder they are given. Here the checkout
is its own baseline: the streams are bit-identical and the timing table has its row."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks" / "bench_sim.py"


def bench(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(BENCH), "--baseline", str(ROOT), *args],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )


def test_a_checkout_against_itself_is_bit_identical_and_timed():
    out = bench("--equal", "--seconds", "0.2", "--scenarios", "default,stick-slip")
    assert out.returncode == 0, out.stderr
    assert "arrays bit-identical (2 scenarios, 0.2 s, 1 s chunks)" in out.stdout
    n, of = out.stdout.split(" arrays")[0].split(" of ")
    assert int(n) == int(of) > 60
    out = bench("--repeats", "1", "--seconds", "0.2", "--scenarios", "default")
    assert out.returncode == 0, out.stderr
    row = next(line for line in out.stdout.splitlines() if line.startswith("| default |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert len(cells) == 7 and float(cells[3]) > 0.0  # now / baseline


def test_a_child_refuses_a_folder_that_is_not_a_sim_package(tmp_path):
    out = subprocess.run(
        [sys.executable, str(BENCH), "--sim-from", str(tmp_path), "--child", "default", "--seconds", "0.1"],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert out.returncode != 0 and "expected a folder named sim" in out.stderr
