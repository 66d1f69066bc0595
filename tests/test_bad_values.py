"""Values the stream reader accepts but no sensor can give (issue 16, defects 3 and 4), through
rss-ukf (the compiled kernel against its Python oracle) and rss-rts: no exception, no NaN, every
such sample flagged. Streams from the independent generator (tests/foreign_gen.py)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from test_rss_ukf import _foreign

from rssbench.filter.geometry.attitude import wrap_pi
from rssbench.filter.interface.base import FilterConfig
from rssbench.filter.kernels.rss import FastRssUKF
from rssbench.filter.metrics.truth import attitude_errors
from rssbench.filter.rss_rts import RssRTS
from rssbench.filter.rss_ukf import MIN_FIELD_NT, RESTART_GAP_S, RssUKF
from rssbench.sim.stream import Quality, SensorStream


def _still(seconds: float = 20.0) -> SensorStream:
    """A still tool (no rotation, no vibration): the generator's with rpm 0."""
    return _foreign(duration_s=seconds, rpm=0.0, vib_3x_g=0.0, vib_white_g=0.0)[1]


def _assert_finite_and_equal(stream: SensorStream):
    """rss-ukf compiled and as its oracle: finite everywhere, equal, and the compiled output."""
    cfg = FilterConfig.from_stream(stream, g_mps2=9.7975)
    fast = FastRssUKF(cfg).run(stream)
    oracle = RssUKF(cfg).run(stream)
    for name in ("inc_rad", "azi_rad", "tf_rad", "inc_sigma_rad", "azi_sigma_rad", "tf_sigma_rad"):
        a, b = getattr(fast, name), getattr(oracle, name)
        assert np.all(np.isfinite(a)), name
        if name in ("azi_rad", "tf_rad"):  # angles: the same within a turn (0 and 2 pi - 1e-15)
            a, b = wrap_pi(a - b), np.zeros_like(b)
        np.testing.assert_allclose(a, b, atol=1e-7, err_msg=name)
    np.testing.assert_array_equal(fast.quality, oracle.quality)
    return fast


def test_a_reading_beyond_any_sensor_is_flagged_not_used():
    """One 1e300 accelerometer cell (and a 1e9 nT magnetometer, a 1e6 rad/s gyro): finite,
    physically impossible, no range in the stream's meta. Before: a LinAlgError traceback (the
    squares overflow). Now: that sample is not used and flagged SATURATED; the next second's
    inclination is as good as without it."""
    clean = _still()
    accel, mag, gyro = clean.accel_mps2.copy(), clean.mag_nT.copy(), clean.gyro_rps.copy()
    accel[500, 1], mag[700, 0], gyro[900, 2] = 1e300, 1e9, 1e6
    bad = replace(clean, accel_mps2=accel, mag_nT=mag, gyro_rps=gyro)
    out = _assert_finite_and_equal(bad)
    for i in (500, 700, 900):
        assert out.quality[i] & Quality.SATURATED, i
    assert np.count_nonzero(out.quality & Quality.SATURATED) == 3
    ref = FastRssUKF(FilterConfig.from_stream(clean, g_mps2=9.7975)).run(clean)
    later = slice(1000, 1100)
    np.testing.assert_allclose(out.inc_rad[later], ref.inc_rad[later], atol=np.deg2rad(0.02))


def test_a_dead_magnetometer_is_flagged_and_the_tilt_still_measured():
    """An all-zero magnetometer (a dead sensor: the earth's field is 22,000 nT or more):
    before, a traceback (0/0 in the learnt field's dip). Now every sample is flagged
    MAG_DISTURBED, the azimuth is unknown (NO_MAGNETOMETER, sigma pi) and the inclination is
    the accelerometer's, as without a magnetometer."""
    clean = _still()
    dead = replace(clean, mag_nT=np.zeros_like(clean.mag_nT))
    out = _assert_finite_and_equal(dead)
    assert np.all(out.quality & Quality.MAG_DISTURBED)
    settled = ~(out.quality & Quality.SETTLING).astype(bool)
    assert np.all(out.quality[settled] & Quality.NO_MAGNETOMETER)
    assert np.all(out.azi_sigma_rad[settled] == np.pi)
    e = attitude_errors(out, dead.truth, dead.t_s, 5.0, None)
    assert e["inc"].rms_deg < 0.05
    assert MIN_FIELD_NT < 22000.0


@pytest.mark.parametrize("gap_s", [3600.0, 1e300])
def test_a_gap_no_propagation_can_bridge_restarts_the_filter(gap_s):
    """An hour's gap (a connection with the pumps off) or a time of 1e300: before, 1e300 gave a
    traceback (the covariance overflows). Now a gap beyond RESTART_GAP_S restarts the filter:
    that sample is flagged GAP, the next second SETTLING (the know-nothing estimate, sigma pi)
    while it aligns again, and after it the attitude is as good as at the start."""
    s = _still(30.0)
    t = s.t_s.copy()
    t[1500:] += gap_s if gap_s < 1e299 else 0.0
    if gap_s >= 1e299:
        t[-1] = 1e300
    out = _assert_finite_and_equal(replace(s, t_s=t))
    jump = 1500 if gap_s < 1e299 else len(t) - 1
    assert gap_s > RESTART_GAP_S and out.quality[jump] & Quality.GAP
    assert out.quality[jump] & Quality.SETTLING and out.inc_sigma_rad[jump] == pytest.approx(np.pi)
    if gap_s < 1e299:
        realigned = slice(1500 + 150, 2900)  # after the 1 s alignment
        assert not np.any(out.quality[realigned] & Quality.SETTLING)
        err = np.rad2deg(np.abs(out.inc_rad[realigned] - s.truth.inc_rad[realigned]))
        assert err.max() < 0.2


def test_rts_has_an_azimuth_without_a_field_model():
    """rss-rts on a stream that carries no field model (a plain CSV): its backward pass, warm
    started, never aligned and so never learnt a field, and every sample came out flagged
    NO_MAGNETOMETER with an azimuth sigma of pi. Now it starts from the field the forward pass
    learnt: the azimuth is known and as accurate as rss-ukf's."""
    s, stream = _foreign(duration_s=40.0)
    cfg = FilterConfig.from_stream(stream, g_mps2=s.g_mps2)
    assert "field_ned_nT" not in cfg.options
    rts = RssRTS(cfg).run(stream)
    fwd = FastRssUKF(cfg).run(stream)
    late = stream.t_s > 20.0
    assert not np.any(rts.quality[late] & Quality.NO_MAGNETOMETER)
    assert np.all(rts.azi_sigma_rad[late] < np.deg2rad(5.0))
    e_rts = attitude_errors(rts, stream.truth, stream.t_s, 20.0, cfg.declination_rad)
    e_fwd = attitude_errors(fwd, stream.truth, stream.t_s, 20.0, cfg.declination_rad)
    assert e_rts["azi"].rms_deg < 1.5 * e_fwd["azi"].rms_deg + 0.05


def test_rts_survives_a_time_of_1e300():
    """The smoother reverses time; ``t_end - t`` loses every digit of a 1e300 time and the
    reversed stream was refused as not increasing. Time is now negated, exactly."""
    s = _still(10.0)
    t = s.t_s.copy()
    t[-1] = 1e300
    out = RssRTS(FilterConfig.from_stream(s, g_mps2=9.7975)).run(replace(s, t_s=t))
    assert np.all(np.isfinite(out.inc_rad)) and out.quality[-1] & Quality.GAP
    # where neither pass has an attitude: the know-nothing estimate, flagged
    assert out.quality[-1] & Quality.SETTLING and out.inc_sigma_rad[-1] == pytest.approx(np.pi)


def test_a_dead_accelerometer_names_the_file():
    """An all-zero accelerometer and no gravity given: the median |accel| is 0, which no filter
    can use; the error names the stream and says why (before: 'filter config g_mps2: 0.0')."""
    from rssbench.errors import InputError

    s = _still(2.0)
    dead = replace(s, accel_mps2=np.zeros_like(s.accel_mps2), meta={"source": "dead.csv"})
    with pytest.raises(InputError, match=r"^dead\.csv: filter config g_mps2: 0\.0 \(the median \|accel\|"):
        FilterConfig.from_stream(dead)


def test_the_first_sample_without_magnetometer_and_gyro_does_not_lose_the_azimuth():
    """A live tool's first sample often lacks its magnetometer and gyro frames (NaN). Aligned on
    it, rss-ukf learnt no field and flagged NO_MAGNETOMETER for the whole run (issue 15, defect
    5). The alignment now waits, ALIGN_WAIT_S at most, for a sample with every channel: the
    azimuth is known, kernel and oracle alike."""
    from rssbench.filter.rss_ukf import ALIGN_WAIT_S

    s = _still(20.0)
    mag, gyro = s.mag_nT.copy(), s.gyro_rps.copy()
    mag[0], gyro[0] = np.nan, np.nan
    out = _assert_finite_and_equal(replace(s, mag_nT=mag, gyro_rps=gyro))
    assert not np.any(out.quality[1:] & Quality.NO_MAGNETOMETER)
    e = attitude_errors(out, s.truth, s.t_s, 5.0, FilterConfig.from_stream(s).declination_rad)
    assert e["azi"].rms_deg < 0.5
    # a magnetometer that never comes: aligned without it after ALIGN_WAIT_S, as before
    none = np.full_like(mag, np.nan)
    out = _assert_finite_and_equal(replace(s, mag_nT=none))
    aligned = np.flatnonzero(~(out.quality & Quality.SETTLING).astype(bool))
    assert aligned.size and s.t_s[aligned[0]] >= ALIGN_WAIT_S
