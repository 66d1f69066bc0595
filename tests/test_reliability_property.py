"""Every registered filter on whatever the stream reader accepts (issue 16): random finite and
non-finite cells, readings no sensor gives, dead channels, gaps from 50 ms to 1e300 s and time
steps of 1e-12 s. Hypothesis draws the damage (derandomized: the same examples on every run);
the property is the guard's promise (filter/interface/guard.py): no exception, no NaN angle,
every sample that is not nominal flagged, and chunk by chunk equal to one run.

The stream is from the independent generator (tests/foreign_gen.py), not the project's
simulator."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_rss_ukf import _foreign

from rssbench.filter.interface.base import FilterConfig
from rssbench.filter.interface.guard import MIN_FIELD_NT, PHYSICAL_LIMITS, RESTART_GAP_S
from rssbench.filter.kernels.rows import O_SIZE, rows_to_stream
from rssbench.filter.registry import FILTERS, make_filter
from rssbench.sim.stream import GAP_FACTOR, Quality, SensorStream

N = 240  # 2.4 s at 100 Hz
_, BASE = _foreign(duration_s=N / 100.0, rpm=60.0)
BASE = replace(BASE, truth=None)
CHANNELS = {"accel": "accel_mps2", "mag": "mag_nT", "gyro": "gyro_rps"}
# values the reader accepts: non-finite, beyond any sensor, and (for the magnetometer) dead
VALUES = [np.nan, np.inf, -np.inf, 1e300, -1e300, 3e4 * 9.8, 5e7, 2e3]

cells = st.lists(
    st.tuples(
        st.integers(0, N - 1), st.sampled_from(list(CHANNELS)), st.integers(0, 2), st.sampled_from(VALUES)
    ),
    max_size=12,
)  # fmt: skip
GAPS_S = [0.05, 5.0, 100.0, 3600.0, 1e6]
gaps = st.lists(st.tuples(st.integers(1, N - 1), st.sampled_from(GAPS_S)), max_size=3)
damage = st.fixed_dictionaries(
    {
        "cells": cells,
        "gaps": gaps,
        "last_t_1e300": st.booleans(),
        "tiny_dt_at": st.none() | st.integers(2, N - 2),
        "dead": st.none() | st.sampled_from(["accel", "mag", "mag-zero"]),
        "drop": st.none() | st.sampled_from(["mag_nT", "gyro_rps"]),
    }
)


def _damaged(d: dict) -> tuple[SensorStream, dict[str, np.ndarray]]:
    """The base stream with damage ``d``, and per channel the rows that are not nominal."""
    chans = {k: getattr(BASE, a).copy() for k, a in CHANNELS.items()}
    bad = {k: np.zeros(N, dtype=bool) for k in (*CHANNELS, "time")}
    for row, ch, axis, value in d["cells"]:
        chans[ch][row, axis] = value
    if d["dead"] == "accel":
        chans["accel"][:] = np.nan
    elif d["dead"] == "mag":
        chans["mag"][:] = np.nan
    elif d["dead"] == "mag-zero":
        chans["mag"][:] = 0.0
    t = BASE.t_s.copy()
    for row, gap in d["gaps"]:
        t[row:] += gap
    if d["tiny_dt_at"] is not None:  # a sample 1e-12 s after the one before it
        i = d["tiny_dt_at"]
        t[i] = max(t[i - 1] + 1e-12, np.nextafter(t[i - 1], np.inf))  # 1e-12 is lost at 1e6 s
        if t[i + 1] <= t[i]:
            t[i] = 0.5 * (t[i - 1] + t[i + 1])
    if d["last_t_1e300"]:
        t[-1] = 1e300
    for k, x in chans.items():
        with np.errstate(over="ignore", invalid="ignore"):
            beyond = np.any(np.abs(x) > PHYSICAL_LIMITS[k], axis=1)
            dead = np.sqrt(np.sum(x * x, axis=1)) < MIN_FIELD_NT if k == "mag" else False
        bad[k] = ~np.all(np.isfinite(x), axis=1) | beyond | dead
    bad["time"][1:] = np.diff(t) > GAP_FACTOR * 0.01
    if d["drop"]:
        chans[{"mag_nT": "mag", "gyro_rps": "gyro"}[d["drop"]]] = None
    s = replace(BASE, t_s=t, accel_mps2=chans["accel"], mag_nT=chans["mag"], gyro_rps=chans["gyro"])
    return s, bad


def _assert_promise(name: str, s: SensorStream, bad: dict[str, np.ndarray], out) -> None:
    for col in ("inc_rad", "azi_rad", "tf_rad"):
        assert np.all(np.isfinite(getattr(out, col))), (name, col)
    assert np.all(np.isfinite(out.q_nb)), name
    used = FILTERS[name].channels
    not_nominal = bad["time"].copy()
    for k in used:
        if getattr(s, CHANNELS[k]) is not None:
            not_nominal |= bad[k]
    unflagged = np.flatnonzero(not_nominal & (out.quality == 0))
    assert unflagged.size == 0, (name, unflagged[:5])


@pytest.mark.parametrize("name", list(FILTERS))
@settings(max_examples=30, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(d=damage)
def test_no_exception_no_nan_every_bad_sample_flagged(name, d):
    s, bad = _damaged(d)
    if s.gyro_rps is None and "gyro" in FILTERS.entry(name).needs:
        return  # the peers refuse a stream without a gyro with one line (tested in test_peers)
    cfg = FilterConfig.from_stream(s, g_mps2=9.7975)
    filt = make_filter(name, cfg)
    out = filt.run(s)
    _assert_promise(name, s, bad, out)
    if FILTERS.entry(name).chunked:  # chunk by chunk, the state carried: equal to the one run
        filt.reset()
        rows = np.empty((len(s), O_SIZE))
        for a, b in ((0, 1), (1, 97), (97, N)):
            part = SensorStream(
                t_s=s.t_s[a:b], accel_mps2=s.accel_mps2[a:b],
                mag_nT=None if s.mag_nT is None else s.mag_nT[a:b],
                gyro_rps=None if s.gyro_rps is None else s.gyro_rps[a:b],
            )  # fmt: skip
            filt.run_into(part, rows[a:b])
        chunked = rows_to_stream(rows, {})
        for col in ("inc_rad", "azi_rad", "tf_rad", "quality"):
            np.testing.assert_array_equal(getattr(chunked, col), getattr(out, col), err_msg=f"{name} {col}")


@pytest.mark.parametrize("name", [n for n in FILTERS if n != "rss-rts"])
def test_live_steps_equal_the_run_through_the_guard(name):
    """Live frames meet the same guard as a stream: a 1e300 cell, a dead magnetometer stretch,
    an hour's gap (a restart) and NaN cells give, step by step, exactly the run's output."""
    d = {
        "cells": [(30, "accel", 1, 1e300), (31, "mag", 0, np.nan), (50, "gyro", 2, -np.inf)],
        "gaps": [(120, 3600.0)], "last_t_1e300": False, "tiny_dt_at": 80, "dead": None, "drop": None,
    }  # fmt: skip
    s, bad = _damaged(d)
    s.mag_nT[60:70] = 0.0
    bad["mag"][60:70] = True
    cfg = FilterConfig.from_stream(s, g_mps2=9.7975)
    out = make_filter(name, cfg).run(s)
    _assert_promise(name, s, bad, out)
    live = make_filter(name, cfg)
    steps = [live.step(f) for f in s.frames()]
    np.testing.assert_allclose([e.inc_rad for e in steps], out.inc_rad, rtol=0, atol=1e-12)
    np.testing.assert_array_equal([e.quality for e in steps], out.quality)
    assert out.quality[120] & Quality.GAP and 3600.0 > RESTART_GAP_S


@pytest.mark.parametrize("name", ["vqf", "imufusion", "rss-ukf", "paper-ukf"])
def test_the_guards_flags_stay_on_their_own_sample(name):
    """A flagged frame (a 1e300 accelerometer) then a clean one that repeats its time: the
    repeat's estimate must not carry the flagged frame's SATURATED (the guard wrote its flags
    into the estimate object the peers keep and hand out again for a repeated time)."""
    from rssbench.sim.stream import SensorFrame

    cfg = FilterConfig.from_stream(BASE, g_mps2=9.7975)
    f = make_filter(name, cfg)
    for i in range(10):
        f.step(BASE.frame(i))
    bad = BASE.frame(10)
    f.step(SensorFrame(bad.t_s, np.array([1e300, 0.0, 9.8]), bad.mag_nT, bad.gyro_rps))
    again = f.step(BASE.frame(10))
    assert not again.quality & Quality.SATURATED, again.quality
