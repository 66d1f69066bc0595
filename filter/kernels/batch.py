"""Many independent streams through one compiled filter at once (Monte Carlo, tuning sweeps).

``K`` streams of ``N`` samples each, as arrays with a leading stream axis. Every stream starts
from the filter's fresh state and is independent of the others, and stream ``k`` of the result is
bit for bit ``filt.run`` of stream ``k`` alone (tested).

- ``paper-ukf`` and ``white-ukf``: the lane kernel of :mod:`rssbench.filter.kernels.paper_batch`,
  which advances up to :data:`LANES` streams together with the stream index innermost, so that
  the matrix work vectorises across streams (SIMD); groups of lanes run on a pool of threads, one
  per core (the kernels release the GIL).
- ``rss-ukf``: its single-stream kernel (``rss_run``, the function ``step`` and ``run`` call), one
  stream per call on the same pool.

Why threads and not ``numba.prange``: a ``parallel=True`` wrapper compiles the whole kernel a
second time (measured 9 s for paper-ukf and 12 s for rss-ukf from a cold cache); the thread pool
reuses the machine code as it is, at the same speed for streams of more than a few hundred samples.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from rssbench.errors import InputError
from rssbench.filter.interface.base import AttitudeStream
from rssbench.filter.interface.guard import Guard, full_scales
from rssbench.filter.kernels import paper as fast_paper
from rssbench.filter.kernels import paper_batch as fast_paper_batch
from rssbench.filter.kernels import rss as fast_rss
from rssbench.filter.kernels.rows import O_SIZE, finish_rows, rows_to_stream, stream_to_rows
from rssbench.sim.stream import SensorStream

#: most streams one lane kernel advances together (its lane arrays stay in the core's L2 cache)
LANES = 64

BatchFilter = fast_paper.FastPaperUKF | fast_paper.FastWhiteUKF | fast_rss.FastRssUKF


def _channel(name: str, a: np.ndarray | None, shape: tuple[int, ...]) -> tuple[np.ndarray, bool]:
    if a is None:
        return np.zeros((shape[0], 1, *shape[2:])), False
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.shape != shape:
        raise InputError(f"batch {name}: shape {a.shape}, expected {shape}")
    return a, True


def run_batch(
    filt: BatchFilter,
    t_s: np.ndarray,
    accel_mps2: np.ndarray,
    mag_nT: np.ndarray | None = None,
    gyro_rps: np.ndarray | None = None,
    rpm: np.ndarray | None = None,
    workers: int | None = None,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """Filter ``K`` streams: ``t_s (K, N)``, ``accel_mps2 (K, N, 3)``, optional ``mag_nT``,
    ``gyro_rps`` ``(K, N, 3)`` and ``rpm (K, N)``. Returns the output rows ``(K, N, 15)``
    (columns: :mod:`rssbench.filter.kernels.rows`); ``filt`` supplies the configuration only.
    ``workers``: threads (default: the cores this process may use). ``out``: a C-contiguous
    float64 ``(K, N, 15)`` array to write the rows into (reused across the runs of a Monte Carlo
    loop, it saves the page faults of a fresh array, which the threads would take one at a
    time)."""
    t = np.ascontiguousarray(t_s, dtype=np.float64)
    if t.ndim != 2:
        raise InputError(f"batch t_s: shape {t.shape}, expected (K, N)")
    k, n = t.shape
    accel, _ = _channel("accel_mps2", accel_mps2, (k, n, 3))
    mag, has_mag = _channel("mag_nT", mag_nT, (k, n, 3))
    gyro, has_gyro = _channel("gyro_rps", gyro_rps, (k, n, 3))
    r, has_rpm = _channel("rpm", rpm, (k, n))
    if out is None:
        out = np.empty((k, n, O_SIZE))
    elif out.shape != (k, n, O_SIZE) or out.dtype != np.float64 or not out.flags.c_contiguous:
        raise InputError(
            f"batch out: shape {out.shape} {out.dtype}, expected C-contiguous float64 {(k, n, O_SIZE)}"
        )
    if not getattr(filt, "compiled", False):
        raise InputError(f"batch: filter {filt.name} with these options runs in Python, not compiled")
    if not isinstance(filt, fast_rss.FastRssUKF | fast_paper._FastPaperMixin):
        raise InputError(f"batch: filter {type(filt).__name__} has no compiled kernel")
    # Every stream through the filter's guard, as filt.run would (filter/interface/guard.py):
    # impossible readings made non-finite (the channel copied first: the caller's arrays stay as
    # they were), flags joined and no angle left non-finite after. A stream that must restart
    # (a gap beyond RESTART_GAP_S) runs alone through filt.run, which cuts it there.
    flags = np.zeros((k, n), dtype=np.uint16)
    guards, alone, owned = [], [], set()
    chans = {"accel_mps2": accel, "mag_nT": mag if has_mag else None, "gyro_rps": gyro if has_gyro else None}
    for i in range(k):
        scales = full_scales(filt.config.options)
        g = Guard(filt.config.dt_s, filt.channels, filt.screens_itself, filt.has_sigma, scales)
        one = SensorStream(t_s=t[i], **{name: None if a is None else a[i] for name, a in chans.items()})
        screened, flags[i], restarts = g.screen(one)
        guards.append(g)
        if restarts:
            alone.append(i)
        for name, a in chans.items() if screened is not one else ():
            new = getattr(screened, name)
            if a is not None and new is not getattr(one, name):
                if name not in owned:
                    chans[name] = a = a.copy()
                    owned.add(name)
                a[i] = new
    accel = chans["accel_mps2"]
    mag, gyro = (chans["mag_nT"] if has_mag else mag), (chans["gyro_rps"] if has_gyro else gyro)
    keep = [i for i in range(k) if i not in alone]
    if alone:
        pick = lambda a, has: a[keep] if has else a  # noqa: E731
        sub = np.empty((len(keep), n, O_SIZE))
        if keep:
            _kernels(filt, t[keep], accel[keep], pick(mag, has_mag), has_mag, pick(gyro, has_gyro), has_gyro,
                     pick(r, has_rpm), has_rpm, workers, sub)  # fmt: skip
        out[keep] = sub
        for i in alone:
            given = {"accel_mps2": accel_mps2, "mag_nT": mag_nT, "gyro_rps": gyro_rps, "rpm": rpm}
            one = SensorStream(t_s=t[i], **{k_: None if a is None else a[i] for k_, a in given.items()})
            stream_to_rows(filt.run(one), out[i])
    else:
        _kernels(filt, t, accel, mag, has_mag, gyro, has_gyro, r, has_rpm, workers, out)
    for i in keep:
        finish_rows(guards[i], out[i], flags[i])
    return out


def _kernels(filt, t, accel, mag, has_mag, gyro, has_gyro, r, has_rpm, workers, out) -> None:
    """The kernels over ``K`` (screened) streams, into ``out (K, N, 15)``."""
    k = t.shape[0]
    par = filt.par
    if isinstance(filt, fast_rss.FastRssUKF):
        st = np.empty((k, fast_rss.S_SIZE))

        def one(i: int) -> None:
            fast_rss.rss_reset(par, st[i])
            fast_rss.rss_run(
                par, st[i], t[i], accel[i], mag[i], has_mag, gyro[i], has_gyro, r[i], has_rpm, out[i]
            )

        workers = workers or len(os.sched_getaffinity(0))
        with ThreadPoolExecutor(max_workers=workers) as pool:
            list(pool.map(one, range(k)))
        return
    st = np.empty((k, fast_paper.S_SIZE))
    for i in range(k):
        fast_paper.paper_reset(par, st[i])
    workers = workers or len(os.sched_getaffinity(0))
    # groups of lanes, at least one per worker, at most LANES lanes each
    groups = max(workers, -(-k // LANES))
    edges = np.linspace(0, k, groups + 1).round().astype(int)
    spans = [(int(a), int(b)) for a, b in itertools.pairwise(edges) if b > a]

    def group(span: tuple[int, int]) -> None:
        a, b = span
        lanes = fast_paper_batch.make_lanes(b - a)
        m, rr = (mag[a:b] if has_mag else mag), (r[a:b] if has_rpm else r)
        fast_paper_batch.paper_lanes_run(
            par, st[a:b], lanes, t[a:b], accel[a:b], m, has_mag, rr, has_rpm, out[a:b]
        )

    with ThreadPoolExecutor(max_workers=workers) as pool:
        list(pool.map(group, spans))


def run_streams(filt: BatchFilter, streams: Sequence[SensorStream]) -> list[AttitudeStream]:
    """:func:`run_batch` on streams of equal length with the same channels."""
    if not streams:
        return []
    n = len(streams[0])
    if any(len(s) != n for s in streams):
        raise InputError(f"batch: streams of lengths {sorted({len(s) for s in streams})}, expected equal")

    def stack(name: str) -> np.ndarray | None:
        present = [getattr(s, name) is not None for s in streams]
        if not any(present):
            return None
        if not all(present):
            raise InputError(f"batch: {name} in some streams only, expected all or none")
        return np.stack([getattr(s, name) for s in streams])

    rows = run_batch(
        filt, stack("t_s"), stack("accel_mps2"), stack("mag_nT"), stack("gyro_rps"), stack("rpm")
    )
    meta = {"filter": filt.name, "north": filt.north}
    return [rows_to_stream(rows[i], dict(meta)) for i in range(len(streams))]
