"""The benchmark code (never its timings): ``bench_speed.py`` runs end to end on a tiny workload
and prints one table whose every ratio is its row's rate over the anchor measured in the same
run; its helpers tile and cut streams correctly."""

import re
import sys
from pathlib import Path

import numpy as np

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"
sys.path.insert(0, str(BENCH))


def _number(text: str) -> float:
    return float(re.sub(r"[^0-9.]", "", text))


def test_bench_speed_prints_every_row_with_its_ratio_to_the_same_runs_anchor(monkeypatch, capsys):
    """``main()`` in this process, not in a child: a child started with a cold numba cache compiled
    every kernel the table has (about a minute on an idle 2-core machine, ten on a loaded one) under
    a wall-clock limit. Here the kernels are the session's own (compiled once, or loaded from the
    shared cache, for every test that runs them) and nothing waits on the clock; the workload
    itself is tiny (a few seconds once compiled)."""
    import bench_speed

    argv = ["bench_speed.py", "--hours", "0.01", "--repeats", "1", "--batch", "3x200", "--sim-seconds", "0",
            "--hil-seconds", "0", "--python-samples", "100"]  # fmt: skip
    monkeypatch.setattr(sys, "argv", argv)
    bench_speed.main()
    out = capsys.readouterr().out
    rows = [line.split("|")[1:-1] for line in out.splitlines() if line.startswith("| ") and "---" not in line]
    table = {r[0].strip(): [c.strip() for c in r[1:]] for r in rows[1:]}  # rows[0]: the header
    anchor = _number(table["filterpy UKF, paper's model (anchor)"][1])
    names = set(table)
    for want in ("paper-ukf, compiled", "rss-ukf, compiled", "paper-ukf, Python (oracle)",
                 "rss-ukf, compiled, step() per frame", "white-ukf, compiled, batched"):  # fmt: skip
        assert want in names, want
    batched = [r for r in rows if r[0].strip().endswith("batched")]
    assert len(batched) == 4  # paper-ukf (fresh and reused output), white-ukf, rss-ukf
    for name, (_, rate, ratio, *_rest) in table.items():
        if ratio.endswith("x filterpy"):
            # rates are printed to the unit, ratios to 0.1: the printed ratio lies within the
            # rounding of the printed rate over the printed anchor (whatever the rates measured)
            r = _number(rate)
            lo, hi = (r - 0.5) / (anchor + 0.5), (r + 0.5) / (anchor - 0.5)
            assert lo - 0.05 - 1e-9 <= _number(ratio) <= hi + 0.05 + 1e-9, (name, rate, ratio, anchor)
    assert "machine:" in out


def test_tiled_and_head_keep_time_running_and_channels_aligned():
    from bench_speed import head, tiled

    from rssbench.sim.stream import SensorStream

    n = 7
    s = SensorStream(
        t_s=np.arange(n) * 0.01,
        accel_mps2=np.arange(3 * n, dtype=float).reshape(n, 3),
        rpm=np.arange(n, dtype=float),
    )
    t = tiled(s, 17)
    assert len(t) == 17 and np.allclose(np.diff(t.t_s), 0.01)
    np.testing.assert_array_equal(t.accel_mps2[n : 2 * n], s.accel_mps2)
    np.testing.assert_array_equal(t.rpm[14:], s.rpm[:3])
    assert t.mag_nT is None
    h = head(t, 5)
    np.testing.assert_array_equal(h.t_s, t.t_s[:5])
    np.testing.assert_array_equal(h.accel_mps2, t.accel_mps2[:5])
