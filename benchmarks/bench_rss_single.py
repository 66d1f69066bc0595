"""The compiled rss-ukf alone, one stream: samples/s against the same run's filterpy UKF.

    python benchmarks/bench_rss_single.py [--seconds 600] [--repeats 5]

The independent generator's hard-iron stream (``tests/foreign_gen.py``: strapdown, 120 r/min,
0.5 g of vibration, a hard iron of [150, -100, 300] nT) with the site's field and gravity given,
through ``FastRssUKF.run`` (numba's cache warmed by a first run), best of ``--repeats``; the
anchor is filterpy's UKF on the paper's model over the first 2,000 samples, measured in the same
process (``bench_speed.py``'s anchor). To time another tree's kernel, run this file with that
tree first on the import path as ``rssbench`` (docs/performance.md shows how).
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


def rate(st: SensorStream, repeats: int) -> float:
    """Samples per second of the compiled rss-ukf on ``st``, best of ``repeats``."""
    cfg = FilterConfig.from_stream(st)
    rss.FastRssUKF(cfg).run(st)  # compile or load from numba's cache
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        rss.FastRssUKF(cfg).run(st)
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
    print(f"kernel: {rss.__file__}")
    print("| filter | samples | rate | ratio |")
    print("|---|---:|---:|---:|")
    print(f"| filterpy UKF, paper's model (anchor) | 2000 | {anchor:,.0f} /s | 1.0x |")
    print(f"| rss-ukf, compiled, one stream | {len(st.t_s)} | {r:,.0f} /s | {r / anchor:,.1f}x |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
