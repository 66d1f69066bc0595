"""Survey math: G and B built from known (A, I, T) with scipy, then recovered."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rssbench.filter.geometry.attitude import wrap_pi
from rssbench.filter.geometry.survey import survey
from rssbench.sim.earth import Site
from rssbench.sim.stream import Quality

SITE = Site()
G = 9.78


def sensors(a_deg, i_deg, t_deg, site=SITE):
    rot = Rotation.from_euler("ZYZ", np.deg2rad(np.column_stack([a_deg, i_deg, t_deg])))
    return rot.inv().apply([0, 0, G]), rot.inv().apply(site.field_ned_nT())


@pytest.fixture(scope="module")
def grid():
    rng = np.random.default_rng(7)
    n = 5000
    a = rng.uniform(0, 360, n)
    i = rng.uniform(5, 175, n)
    t = rng.uniform(0, 360, n)
    return a, i, t


def test_recovers_true_azimuth_inclination_toolface(grid):
    a, i, t = grid
    g, b = sensors(a, i, t)
    s = survey(g, b, declination_rad=np.deg2rad(SITE.declination_deg))
    assert s.north == "true"
    np.testing.assert_allclose(np.rad2deg(s.inc_rad), i, atol=1e-9)
    np.testing.assert_allclose(np.rad2deg(wrap_pi(s.azi_rad - np.deg2rad(a))), 0, atol=1e-8)
    np.testing.assert_allclose(np.rad2deg(wrap_pi(s.gtf_rad - np.deg2rad(t))), 0, atol=1e-8)
    np.testing.assert_allclose(np.rad2deg(s.dip_rad), SITE.dip_deg, atol=1e-9)
    np.testing.assert_allclose(s.total_field_nT, SITE.total_field_nT, rtol=1e-12)
    np.testing.assert_allclose(s.g_total_mps2, G, rtol=1e-12)


def test_magnetic_azimuth_without_declination(grid):
    a, i, t = grid
    g, b = sensors(a, i, t)
    s = survey(g, b)
    assert s.north == "magnetic"
    np.testing.assert_allclose(
        np.rad2deg(wrap_pi(s.azi_rad - np.deg2rad(a - SITE.declination_deg))), 0, atol=1e-8
    )


def test_near_vertical_flags_and_reports_magnetic_toolface():
    a, t = np.array([10.0, 200.0]), np.array([35.0, 300.0])
    g, b = sensors(a, [0.5, 1.0], t)
    s = survey(g, b, declination_rad=np.deg2rad(SITE.declination_deg))
    assert np.all(s.quality & Quality.NEAR_VERTICAL)
    assert np.all(s.quality & Quality.AZIMUTH_ILL_CONDITIONED)
    # Near vertical the magnetic toolface (true north) is A + T.
    np.testing.assert_allclose(np.rad2deg(wrap_pi(s.tf_rad - np.deg2rad(a + t))), 0, atol=1.0)
    np.testing.assert_array_equal(s.tf_rad, s.mtf_rad)


def test_exactly_vertical_magnetic_toolface_is_azimuth_plus_toolface():
    g, b = sensors([84.0], [0.0], [30.0])
    s = survey(g, b, declination_rad=np.deg2rad(SITE.declination_deg))
    assert np.rad2deg(s.mtf_rad[0]) == pytest.approx(114.0, abs=1e-9)


def test_inclined_samples_are_not_flagged(grid):
    a, i, t = grid
    keep = (i > 5) & (np.abs(np.sin(np.deg2rad(i)) * np.sin(np.deg2rad(a))) < 0.9)
    g, b = sensors(a[keep], i[keep], t[keep])
    s = survey(g, b)
    assert not np.any(s.quality)


def test_horizontal_east_west_is_flagged_and_really_ill_conditioned():
    # east, west, and magnetic north (true azimuth = declination)
    g, b = sensors([90.0, 270.0, SITE.declination_deg], [90.0, 88.0, 90.0], [0.0, 0.0, 0.0])
    s = survey(g, b)
    assert s.quality[0] & Quality.AZIMUTH_ILL_CONDITIONED
    assert s.quality[1] & Quality.AZIMUTH_ILL_CONDITIONED
    assert not s.quality[2] & Quality.AZIMUTH_ILL_CONDITIONED  # horizontal north is fine
    # The physics behind the flag: 100 nT of axial interference moves the azimuth by the
    # reported sensitivity at east-west, and by ~nothing at north.
    b_err = b + np.array([0.0, 0.0, 100.0])
    s_err = survey(g, b_err)
    moved = np.rad2deg(np.abs(wrap_pi(s_err.azi_rad - s.azi_rad)))
    np.testing.assert_allclose(moved[0], s.azi_sensitivity_deg_per_100nT[0], rtol=0.02)
    assert moved[2] < 0.01 * moved[0]


def test_without_magnetometer():
    g, _ = sensors([30.0], [45.0], [60.0])
    s = survey(g)
    assert s.quality[0] & Quality.NO_MAGNETOMETER
    assert np.isnan(s.azi_rad[0])
    assert np.rad2deg(s.inc_rad[0]) == pytest.approx(45.0)
