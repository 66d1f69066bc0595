"""The compiled filters alone, one stream: samples/s against the same run's filterpy UKF.

    python benchmarks/bench_rss_single.py [--seconds 600] [--repeats 5]

The independent generator's hard-iron stream (``tests/foreign_gen.py``: strapdown, 120 r/min,
0.5 g of vibration, a hard iron of [150, -100, 300] nT) with the site's field and gravity given,
through ``FastRssUKF.run`` (numba's cache warmed by a first run), best of ``--repeats``; the
anchor is filterpy's UKF on the paper's model over the first 2,000 samples, measured in the same
process (``bench_speed.py``'s anchor). paper-ukf's and white-ukf's kernels run the same stream
(it has no rpm column, so paper-ukf's noise model, on by default, has no rpm to run on: what is
timed is their UKF and survey path, what a change to their per-sample code costs). To time
another tree's kernels, run this file with that tree first on the import path as ``rssbench``
(docs/performance.md shows how).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import foreign_gen as fg
from bench_speed import filterpy_rate, paper_stream

import rssbench.filter.kernels.paper as paper
import rssbench.filter.kernels.rss as rss
from rssbench.filter.interface.base import FilterConfig
from rssbench.sim.stream import SensorStream


def stream(seconds: float) -> SensorStream:
    """The generator's hard-iron stream with the site's field and gravity in its meta."""
    gen = replace(fg.baseline(), duration_s=seconds, mag_bias_nT=(150.0, -100.0, 300.0))
    cols = fg.generate(gen)
    return SensorStream(
        t_s=cols["t_s"], accel_mps2=np.column_stack([cols[k] for k in fg.ACCEL]),
        mag_nT=np.column_stack([cols[k] for k in fg.MAG]),
        gyro_rps=np.column_stack([cols[k] for k in fg.GYRO]),
        meta={"g_mps2": gen.g_mps2, "total_field_nT": gen.field_nT, "dip_deg": gen.dip_deg,
              "latitude_deg": gen.latitude_deg},
    )  # fmt: skip


def rate(st: SensorStream, repeats: int, kernel=None) -> float:
    """Samples per second of a compiled filter (``kernel``, its class; default rss-ukf's) on
    ``st``, best of ``repeats``."""
    kernel = rss.FastRssUKF if kernel is None else kernel
    cfg = FilterConfig.from_stream(st)
    kernel(cfg).run(st)  # compile or load from numba's cache
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        kernel(cfg).run(st)
        best = min(best, time.perf_counter() - t0)
    return len(st.t_s) / best


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=600.0, help="the stream's length (100 Hz)")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    st = stream(args.seconds)
    anchor, _ = filterpy_rate(paper_stream(20.0), 2000, args.repeats)
    r = rate(st, args.repeats)
    kernels = {"paper": paper.FastPaperUKF, "white": paper.FastWhiteUKF}
    others = {name: rate(st, args.repeats, k) for name, k in kernels.items()}
    print(f"kernel: {rss.__file__}")
    print("| filter | samples | rate | ratio |")
    print("|---|---:|---:|---:|")
    print(f"| filterpy UKF, paper's model (anchor) | 2000 | {anchor:,.0f} /s | 1.0x |")
    print(f"| rss-ukf, compiled, one stream | {len(st.t_s)} | {r:,.0f} /s | {r / anchor:,.1f}x |")
    for name, o in others.items():
        print(f"| {name}-ukf, compiled, one stream | {len(st.t_s)} | {o:,.0f} /s | {o / anchor:,.1f}x |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
