"""Compile every filter kernel once, into numba's on-disk cache (``rssbench compile``).

numba compiles a kernel the first time a process calls it and caches the machine code in the
user's cache folder (``~/.cache/rssbench/numba``, or ``NUMBA_CACHE_DIR``:
:mod:`rssbench.filter.kernels.jitcache`). From an empty cache that costs about 10 s (paper-ukf), 25 s
(its lane kernel for batches) and 14 s (rss-ukf, which rss-rts runs) on the project's 2-core
machine; a later process loads the cached code in a few hundredths of a second. Run this once
after installing (or in a deployment image) so that no user, test or HIL rig pays the compile on
its first sample.
"""

from __future__ import annotations

import time

import numpy as np

from rssbench.filter.interface.base import FilterConfig
from rssbench.filter.kernels.batch import run_batch
from rssbench.filter.kernels.paper import FastPaperUKF, FastWhiteUKF
from rssbench.filter.kernels.rss import FastRssUKF
from rssbench.filter.rss_rts import RssRTS
from rssbench.sim.stream import SensorStream


def _tiny_stream(n: int = 60) -> SensorStream:
    """A level, still tool: enough samples to pass initialisation and every kernel's main path."""
    t = np.arange(n) * 0.01
    accel = np.tile([0.0, 0.0, 9.8], (n, 1))
    mag = np.tile([2.0e4, 0.0, 4.0e4], (n, 1))
    return SensorStream(t_s=t, accel_mps2=accel, mag_nT=mag, gyro_rps=np.zeros((n, 3)), rpm=np.full(n, 60.0))


def compile_kernels() -> dict[str, float]:
    """Run each compiled path once on a tiny stream; the wall seconds each took (the compile
    from an empty cache, or the cache load)."""
    s = _tiny_stream()
    cfg = FilterConfig.from_stream(s)
    took: dict[str, float] = {}

    def timed(name: str, fn) -> None:
        t0 = time.perf_counter()
        fn()
        took[name] = time.perf_counter() - t0

    paper, rss = FastPaperUKF(cfg), FastRssUKF(cfg)
    timed("paper-ukf, white-ukf", lambda: (paper.run(s), FastWhiteUKF(cfg).run(s)))
    timed("rss-ukf", lambda: rss.run(s))
    timed("rss-rts", lambda: RssRTS(cfg).run(s))
    batch = (s.t_s[None], s.accel_mps2[None], s.mag_nT[None], s.gyro_rps[None], s.rpm[None])
    timed("paper-ukf batched (lane kernel)", lambda: run_batch(paper, *batch))
    timed("rss-ukf batched", lambda: run_batch(rss, *batch))
    return took
