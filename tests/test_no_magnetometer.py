"""An azimuth that cannot be known says so, the same way in every registered filter.

Without magnetometer columns every sample is flagged ``NO_MAGNETOMETER``, its azimuth is finite
(a placeholder) and, in every filter that reports sigmas, its azimuth sigma is pi (180 deg);
inclination and toolface are unaffected (finite). ``raw`` and ``lowpass`` have no error model:
no sigma at all (NaN in memory, no sigma columns in their files).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow.csv as pacsv
import pytest

from rssbench.filter.interface.base import FilterConfig
from rssbench.filter.interface.output import COLUMNS, NO_SIGMA_COLUMNS, write_attitude
from rssbench.filter.metrics.truth import attitude_errors
from rssbench.filter.registry import FILTERS, make_filter
from rssbench.sim.paper_experiment import PaperExperiment, simulate
from rssbench.sim.stream import Quality, SensorStream


@pytest.fixture(scope="module")
def no_mag() -> SensorStream:
    """12 s of the strapdown paper experiment (rpm, truth) with the magnetometer dropped, and a
    gyro made from the truth (the body rate between samples: the peers need one)."""
    from scipy.spatial.transform import Rotation

    s = simulate(PaperExperiment(mounting="strapdown", duration_s=12.0, seed=4))
    r = Rotation.from_quat(s.truth.q_nb, scalar_first=True)
    w = (r[:-1].inv() * r[1:]).as_rotvec() / np.diff(s.t_s)[:, None]
    return replace(s, mag_nT=None, gyro_rps=np.vstack([w, w[-1:]]))


def test_every_registered_filter_is_covered():
    assert list(FILTERS) == [
        "raw", "lowpass", "white-ukf", "paper-ukf", "filterpy-ukf", "rss-ukf", "rss-rts", "vqf", "imufusion"
    ]  # fmt: skip


@pytest.mark.parametrize("name", list(FILTERS))
def test_without_a_magnetometer_every_filter_flags_an_unknown_azimuth(no_mag, name, tmp_path: Path):
    cfg = FilterConfig.from_stream(no_mag)
    filt = make_filter(name, cfg)
    att = filt.run(no_mag)
    assert len(att) == len(no_mag)
    # every sample flagged, nothing NaN in the angles
    assert np.all(att.quality & Quality.NO_MAGNETOMETER), name
    for angle in ("inc_rad", "azi_rad", "tf_rad"):
        assert np.all(np.isfinite(getattr(att, angle))), (name, angle)
    if filt.has_sigma:
        # azimuth unknown: 1-sigma pi (180 deg), exactly, on every sample
        np.testing.assert_array_equal(att.azi_sigma_rad, np.pi, err_msg=name)
        assert np.all(np.isfinite(att.inc_sigma_rad)) and np.all(np.isfinite(att.tf_sigma_rad)), name
        assert np.all(att.inc_sigma_rad[len(att) // 2 :] < np.deg2rad(20.0)), name  # inc is known
    else:
        # no error model: no sigma, and its file leaves the sigma columns out
        assert name in ("raw", "lowpass", "vqf", "imufusion")
        for sig in (att.inc_sigma_rad, att.azi_sigma_rad, att.tf_sigma_rad):
            assert np.all(np.isnan(sig)), name
        np.testing.assert_array_equal(att.azi_rad, 0.0)  # the placeholder (the quaternion's too)
    # the file says the same: flag 8 on every row, azi_sigma_deg 180 where sigmas are written
    table = pacsv.read_csv(write_attitude(att, tmp_path / "att.csv"))
    assert tuple(table.column_names) == (COLUMNS if filt.has_sigma else NO_SIGMA_COLUMNS)
    assert np.all(table.column("quality").to_numpy() & int(Quality.NO_MAGNETOMETER))
    if filt.has_sigma:
        np.testing.assert_array_equal(table.column("azi_sigma_deg").to_numpy(), 180.0)
    # metrics do not score the placeholder: no azimuth samples counted
    e = attitude_errors(att, no_mag.truth, no_mag.t_s, 2.0)
    assert e["azi"].n == 0 and np.isnan(e["azi"].rms_deg)
    assert e["inc"].n > 0 and np.isfinite(e["inc"].rms_deg)


@pytest.mark.parametrize(
    ("fast", "oracle"),
    [("paper-ukf", "PaperUKF"), ("white-ukf", "WhiteUKF"), ("rss-ukf", "RssUKF")],
)
def test_compiled_twins_and_their_oracles_agree_on_the_unknown_azimuth(no_mag, fast, oracle):
    """The numba kernels implement the same rule as their Python oracles, step and run alike."""
    from rssbench.filter import paper_ukf, rss_ukf

    cls = getattr(paper_ukf if oracle != "RssUKF" else rss_ukf, oracle)
    cfg = FilterConfig.from_stream(no_mag)
    a, b = make_filter(fast, cfg).run(no_mag), cls(cfg).run(no_mag)
    np.testing.assert_array_equal(a.quality, b.quality)
    np.testing.assert_array_equal(a.azi_sigma_rad, np.pi)
    np.testing.assert_array_equal(b.azi_sigma_rad, np.pi)
    np.testing.assert_allclose(a.azi_rad, b.azi_rad, rtol=0, atol=1e-7)
    live = make_filter(fast, cfg)
    steps = [live.step(f) for f in no_mag.frames()]
    np.testing.assert_array_equal([e.azi_sigma_rad for e in steps], np.pi)
    assert all(e.quality & Quality.NO_MAGNETOMETER for e in steps)


def test_with_a_magnetometer_the_azimuth_sigma_is_the_filters_own(no_mag):
    """The rule applies only where the magnetometer is missing."""
    s = simulate(PaperExperiment(mounting="roll-stabilised", duration_s=12.0, seed=4))
    for name in ("paper-ukf", "rss-ukf"):
        att = make_filter(name, FilterConfig.from_stream(s)).run(s)
        late = slice(len(att) // 2, None)
        assert not np.any(att.quality[late] & Quality.NO_MAGNETOMETER), name
        assert np.all(att.azi_sigma_rad[late] < np.deg2rad(30.0)), name


@pytest.mark.parametrize("name", list(FILTERS))
def test_the_flag_is_on_every_sample_settling_ones_included(no_mag, name):
    """A first sample that cannot be used (NaN accelerometer): the estimate before the first
    usable sample is flagged ``NO_MAGNETOMETER`` as well, in every filter."""
    accel = no_mag.accel_mps2.copy()
    accel[0:3] = np.nan
    s = replace(no_mag, accel_mps2=accel)
    att = make_filter(name, FilterConfig.from_stream(s)).run(s)
    assert np.all(att.quality & Quality.NO_MAGNETOMETER), name
    assert np.all(att.quality[0:3] & Quality.MISSING), name
