"""Baselines behind the filter interface: lowpass vs scipy, white-ukf, filterpy-ukf vs our core."""

import numpy as np
import pytest
from scipy import signal

from rssbench.filter.geometry.survey import survey
from rssbench.filter.interface.base import FilterConfig
from rssbench.filter.lowpass import LowpassSurvey
from rssbench.filter.metrics.truth import attitude_errors
from rssbench.filter.paper_ukf import FilterpyUKF, PaperUKF, PaperUKFParams, WhiteUKF
from rssbench.filter.registry import FILTERS, make_filter
from rssbench.sim.paper_experiment import PaperExperiment, simulate
from rssbench.sim.stream import Quality, SensorStream


@pytest.fixture(scope="module")
def stream() -> SensorStream:
    return simulate(PaperExperiment(duration_s=90.0, seed=5))


def test_registry_has_the_baselines():
    assert {"raw", "lowpass", "white-ukf", "paper-ukf", "filterpy-ukf"} <= set(FILTERS)


def test_lowpass_equals_scipy_sosfilt_then_survey(stream):
    cfg = FilterConfig.from_stream(stream, options={"cutoff_hz": 0.3, "order": 3})
    out = LowpassSurvey(cfg).run(stream)
    sos = signal.butter(3, 0.3, fs=1 / cfg.dt_s, output="sos")
    zi = signal.sosfilt_zi(sos)
    g = np.column_stack(
        [signal.sosfilt(sos, stream.accel_mps2[:, i], zi=zi * stream.accel_mps2[0, i])[0] for i in range(3)]
    )
    b = np.column_stack(
        [signal.sosfilt(sos, stream.mag_nT[:, i], zi=zi * stream.mag_nT[0, i])[0] for i in range(3)]
    )
    ref = survey(g, b, declination_rad=cfg.declination_rad)
    np.testing.assert_allclose(out.inc_rad, ref.inc_rad, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out.azi_rad, ref.azi_rad, rtol=0, atol=1e-9)
    np.testing.assert_allclose(out.accel_filt_mps2, g, rtol=0, atol=1e-12)


def test_lowpass_holds_through_missing_samples(stream):
    n = 600
    accel = stream.accel_mps2[:n].copy()
    accel[300, 0] = np.nan
    s = SensorStream(t_s=stream.t_s[:n], accel_mps2=accel, mag_nT=stream.mag_nT[:n], meta=stream.meta)
    out = LowpassSurvey(FilterConfig.from_stream(s)).run(s)
    assert out.quality[300] & Quality.MISSING
    assert out.inc_rad[300] == out.inc_rad[299]
    assert np.all(np.isfinite(out.inc_rad))


def test_lowpass_beats_raw_and_the_paper_ukf_beats_lowpass(stream):
    cfg = FilterConfig.from_stream(stream)
    err = {
        name: attitude_errors(
            make_filter(name, cfg).run(stream), stream.truth, stream.t_s, 30.0, cfg.declination_rad
        )
        for name in ("raw", "lowpass", "paper-ukf")
    }
    assert err["lowpass"]["inc"].rms_deg < err["raw"]["inc"].rms_deg / 5
    assert err["paper-ukf"]["tf"].rms_deg < err["lowpass"]["tf"].rms_deg


def test_white_ukf_is_the_paper_ukf_without_the_noise_model(stream):
    cfg = FilterConfig.from_stream(stream)
    white = WhiteUKF(cfg)
    assert not white.params.use_noise_model
    e_white = attitude_errors(white.run(stream), stream.truth, stream.t_s, 30.0, cfg.declination_rad)
    e_paper = attitude_errors(PaperUKF(cfg).run(stream), stream.truth, stream.t_s, 30.0, cfg.declination_rad)
    assert abs(e_white["tf"].bias_deg) > 5 * abs(e_paper["tf"].bias_deg)


def test_filterpy_ukf_equals_our_core_with_redrawn_points(stream):
    n = 800
    s = SensorStream(
        t_s=stream.t_s[:n],
        accel_mps2=stream.accel_mps2[:n],
        mag_nT=stream.mag_nT[:n],
        rpm=stream.rpm[:n],
        meta=stream.meta,
    )
    cfg = FilterConfig.from_stream(s)
    peer = FilterpyUKF(cfg).run(s)
    ours = PaperUKF(cfg, PaperUKFParams(redraw=True)).run(s)
    np.testing.assert_allclose(peer.inc_rad, ours.inc_rad, rtol=0, atol=1e-8)
    np.testing.assert_allclose(peer.tf_rad, ours.tf_rad, rtol=0, atol=1e-7)
    reused = PaperUKF(cfg).run(s)  # the paper's reuse of the points really is different
    assert np.abs(reused.inc_rad - ours.inc_rad).max() > 1e-6
