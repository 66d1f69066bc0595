"""The paper's UKF on the kinematic paper experiment: where it works, where it breaks, NaN handling."""

import copy
from dataclasses import replace

import numpy as np
import pytest

from rssbench.errors import InputError
from rssbench.filter.geometry.attitude import omega_matrix, rotate_to_body
from rssbench.filter.interface.base import FilterConfig
from rssbench.filter.metrics.truth import attitude_errors
from rssbench.filter.paper_ukf import PaperUKF, PaperUKFParams
from rssbench.filter.raw import RawSurvey
from rssbench.filter.registry import FILTERS, make_filter
from rssbench.sim.paper_experiment import PaperExperiment, simulate
from rssbench.sim.stream import Quality, SensorStream

SETTLE_S = 30.0


@pytest.fixture(scope="module")
def stabilised() -> SensorStream:
    return simulate(PaperExperiment(mounting="roll-stabilised", duration_s=90.0, seed=11))


@pytest.fixture(scope="module")
def strapdown() -> SensorStream:
    return simulate(PaperExperiment(mounting="strapdown", duration_s=60.0, seed=11))


def errors(filt, stream):
    cfg = filt.config
    return attitude_errors(filt.run(stream), stream.truth, stream.t_s, SETTLE_S, cfg.declination_rad)


def test_registry_has_raw_and_paper_ukf():
    assert {"raw", "paper-ukf"} <= set(FILTERS)
    with pytest.raises(InputError, match="filter name 'nope': unknown"):
        make_filter("nope", FilterConfig())


def test_paper_ukf_removes_the_colored_noise_on_a_stabilised_sensor(stabilised):
    cfg = FilterConfig.from_stream(stabilised)
    raw = errors(RawSurvey(cfg), stabilised)
    ukf = errors(PaperUKF(cfg), stabilised)
    assert raw["inc"].rms_deg > 2.0  # the noise really is heavy
    assert ukf["inc"].rms_deg < raw["inc"].rms_deg / 20
    assert ukf["azi"].rms_deg < raw["azi"].rms_deg / 10
    assert ukf["tf"].rms_deg < raw["tf"].rms_deg / 10
    assert ukf["inc"].rms_deg < 0.2


def test_the_noise_model_is_what_removes_the_lateral_bias(stabilised):
    """Without eq. (9)'s noise term the rectified rib term's mean biases the lateral axes."""
    cfg = FilterConfig.from_stream(stabilised)
    with_model = errors(PaperUKF(cfg), stabilised)
    without = errors(PaperUKF(cfg, PaperUKFParams(use_noise_model=False, r_std_mps2=1.2)), stabilised)
    assert abs(without["tf"].bias_deg) > 5 * abs(with_model["tf"].bias_deg)
    assert without["tf"].rms_deg > 5 * with_model["tf"].rms_deg


def test_paper_ukf_breaks_on_a_strapdown_sensor(strapdown):
    """The earth-rate-only state equation cannot follow a toolface turning at 60 r/min."""
    cfg = FilterConfig.from_stream(strapdown)
    ukf = errors(PaperUKF(cfg), strapdown)
    raw = errors(RawSurvey(cfg), strapdown)
    assert ukf["inc"].rms_deg > 2.0
    assert ukf["inc"].rms_deg > 0.5 * raw["inc"].rms_deg


def test_sigma_is_consistent_on_inclination(stabilised):
    cfg = FilterConfig.from_stream(stabilised)
    out = PaperUKF(cfg).run(stabilised)
    keep = stabilised.t_s > SETTLE_S
    assert np.all(out.inc_sigma_rad[keep] > 0)
    err = out.inc_rad[keep] - stabilised.truth.inc_rad[keep]
    # the reported 1-sigma is of the order of the actual error (not off by 10x either way)
    ratio = np.sqrt(np.mean(err**2)) / np.median(out.inc_sigma_rad[keep])
    assert 0.1 < ratio < 10


@pytest.mark.parametrize("name", ["raw", "paper-ukf"])
def test_run_equals_repeated_step(stabilised, name):
    short = SensorStream(
        t_s=stabilised.t_s[:400],
        accel_mps2=stabilised.accel_mps2[:400],
        mag_nT=stabilised.mag_nT[:400],
        rpm=stabilised.rpm[:400],
        meta=stabilised.meta,
    )
    cfg = FilterConfig.from_stream(short)
    filt = make_filter(name, cfg)
    offline = filt.run(short)
    filt.reset()
    live = [filt.step(f) for f in short.frames()]
    np.testing.assert_array_equal(offline.inc_rad, [e.inc_rad for e in live])
    np.testing.assert_array_equal(offline.azi_rad, [e.azi_rad for e in live])
    np.testing.assert_array_equal(offline.tf_rad, [e.tf_rad for e in live])
    np.testing.assert_array_equal(offline.q_nb, [e.q_nb for e in live])
    np.testing.assert_array_equal(offline.accel_filt_mps2, [e.accel_filt_mps2 for e in live])
    np.testing.assert_array_equal(offline.quality, [e.quality for e in live])


def test_nan_samples_are_predicted_through_and_flagged(stabilised):
    n = 1500
    accel = stabilised.accel_mps2[:n].copy()
    mag = stabilised.mag_nT[:n].copy()
    holes = np.array([0, 700, 701, 702, 1200])
    accel[holes[:4], 1] = np.nan
    mag[holes[4], 2] = np.nan
    s = SensorStream(
        t_s=stabilised.t_s[:n],
        accel_mps2=accel,
        mag_nT=mag,
        rpm=stabilised.rpm[:n],
        truth=None,
        meta=stabilised.meta,
    )
    cfg = FilterConfig.from_stream(s)
    filt = PaperUKF(cfg)
    out = filt.run(s)
    flagged = np.flatnonzero(out.quality & Quality.MISSING)
    np.testing.assert_array_equal(flagged, holes)
    assert np.all(np.isfinite(filt.ukf.x)) and np.all(np.isfinite(filt.ukf.P))
    assert np.all(np.isfinite(out.inc_rad[1:]))
    # nothing to report before data: the guard's placeholder (angles 0, sigma pi), flagged
    assert out.inc_rad[0] == 0.0 and out.inc_sigma_rad[0] == np.pi and out.quality[0] & Quality.SETTLING
    # an estimate carried through three missing samples stays close to its neighbours
    assert abs(out.inc_rad[703] - out.inc_rad[699]) < np.deg2rad(0.2)
    raw = RawSurvey(cfg).run(s)
    np.testing.assert_array_equal(np.flatnonzero(raw.quality & Quality.MISSING), holes)
    # a missing sample is a prediction only: the state equals a bare predict() from the state before
    f = PaperUKF(cfg)
    for i in range(700):
        f.step(s.frame(i))
    g = copy.deepcopy(f)
    f.step(s.frame(700))
    dt = s.t_s[700] - s.t_s[699]
    # the transition matrix written out here, independently of _set_transition
    g._F = np.eye(4) + 0.5 * dt * omega_matrix(rotate_to_body(g.ukf.x, g._w_ie_n))
    g.ukf.predict(dt)
    np.testing.assert_array_equal(f.ukf.x, g.ukf.x)
    np.testing.assert_array_equal(f.ukf.P, g.ukf.P)
    # and running twice gives the same answer (no state left over from the previous run)
    again = filt.run(s)
    np.testing.assert_array_equal(again.inc_rad, out.inc_rad)


def test_initial_attitude_measured_with_drilling_stopped(stabilised):
    """The paper starts from the inclination and azimuth measured with drilling stopped."""
    cfg = FilterConfig.from_stream(stabilised)
    given = PaperUKF(cfg, PaperUKFParams(initial_inc_azi_rad=(np.deg2rad(9.6), np.deg2rad(84.0))))
    given._initialise(stabilised.accel_mps2[0], stabilised.mag_nT[0])
    from rssbench.filter.geometry.attitude import quat_to_survey

    azi, inc, _ = quat_to_survey(given.ukf.x)
    assert np.rad2deg(inc) == pytest.approx(9.6, abs=1e-9)
    assert np.rad2deg(azi) == pytest.approx(84.0 + 6.7, abs=1e-9)  # the state is in magnetic north
    early = stabilised.t_s < 5.0
    err_given = np.abs(given.run(stabilised).inc_rad - stabilised.truth.inc_rad)[early].mean()
    err_tracking = np.abs(PaperUKF(cfg).run(stabilised).inc_rad - stabilised.truth.inc_rad)[early].mean()
    assert err_given < err_tracking


def test_config_reads_the_stream_meta(stabilised):
    cfg = FilterConfig.from_stream(stabilised)
    assert cfg.g_mps2 == 9.78
    assert cfg.declination_rad == pytest.approx(np.deg2rad(-6.7))
    assert cfg.dt_s == pytest.approx(0.03)
    bare = SensorStream(t_s=stabilised.t_s, accel_mps2=stabilised.accel_mps2)
    cfg2 = FilterConfig.from_stream(bare)
    assert cfg2.declination_rad is None
    assert cfg2.g_mps2 == pytest.approx(9.78, abs=0.3)  # median |accel|
    assert replace(cfg2, g_mps2=9.8).g_mps2 == 9.8


def test_earth_rate_is_expressed_in_the_states_magnetic_frame(stabilised):
    """The state is referred to magnetic north: the earth rate is turned by -declination (scipy)."""
    from scipy.spatial.transform import Rotation

    from rssbench.filter.geometry.attitude import earth_rate_ned

    cfg = FilterConfig.from_stream(stabilised)
    w_true = earth_rate_ned(cfg.latitude_rad, cfg.earth_rate_rps)
    expected = Rotation.from_euler("z", -cfg.declination_rad).apply(w_true)
    np.testing.assert_allclose(PaperUKF(cfg)._w_ie_n, expected, rtol=0, atol=1e-20)
    assert PaperUKF(cfg)._w_ie_n[1] != 0.0  # a non-zero declination really moves it


def test_the_streams_noise_model_flag_switches_the_filters_copy(stabilised):
    from rssbench.filter.paper_ukf import NO_NOISE_MODEL_R_STD

    on = PaperUKF(FilterConfig.from_stream(stabilised))
    assert on.params.use_noise_model
    off_meta = {**stabilised.meta, "paper_noise_model": False}
    off = PaperUKF(FilterConfig.from_stream(replace(stabilised, meta=off_meta)))
    assert not off.params.use_noise_model
    assert off.params.r_std_mps2 == NO_NOISE_MODEL_R_STD
    assert on.params.r_std_mps2 != NO_NOISE_MODEL_R_STD
