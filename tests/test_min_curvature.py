"""Minimum curvature against closed-form arcs, an independent implementation (welleng), its own
invariances, and the station picker against time series whose angles are known functions of depth."""

import numpy as np
import pytest

from rssbench.errors import InputError
from rssbench.filter.geometry.attitude import wrap_pi
from rssbench.filter.geometry.min_curvature import (
    RF_SERIES_BELOW_RAD,
    dogleg,
    minimum_curvature,
    ratio_factor,
    station_depths,
    stations,
)
from rssbench.filter.interface.base import AttitudeStream
from rssbench.filter.metrics.surveys import position_error, survey_positions
from rssbench.sim.stream import Truth


def tangent(inc, azi):
    inc, azi = np.asarray(inc), np.asarray(azi)
    return np.stack([np.sin(inc) * np.cos(azi), np.sin(inc) * np.sin(azi), np.cos(inc)], axis=-1)


def angles(t):
    """Inclination and azimuth of unit tangents ``(..., 3)`` in NED."""
    return np.arctan2(np.hypot(t[..., 0], t[..., 1]), t[..., 2]), np.mod(
        np.arctan2(t[..., 1], t[..., 0]), 2 * np.pi
    )


# --- closed-form arcs ---------------------------------------------------------------------------


def test_quarter_circle_build_in_the_north_plane():
    r = 500.0
    rng = np.random.default_rng(1)
    md = np.sort(np.concatenate([[0.0, r * np.pi / 2], rng.uniform(0.0, r * np.pi / 2, 40)]))
    m = minimum_curvature(md, md / r, np.zeros_like(md), start=(10.0, -5.0, 100.0))
    np.testing.assert_allclose(m.north_m, 10.0 + r * (1 - np.cos(md / r)), rtol=0, atol=1e-9 * r)
    np.testing.assert_allclose(m.east_m, -5.0, rtol=0, atol=1e-9 * r)
    np.testing.assert_allclose(m.tvd_m, 100.0 + r * np.sin(md / r), rtol=0, atol=1e-9 * r)
    assert m.north_m[-1] == pytest.approx(10.0 + r, abs=1e-9 * r)
    assert m.tvd_m[-1] == pytest.approx(100.0 + r, abs=1e-9 * r)
    # DLS of a circle of radius r: 1/r rad per metre, in deg/30 m.
    np.testing.assert_allclose(m.dls_deg_per_30m[1:], np.rad2deg(30.0 / r), rtol=1e-9)
    assert m.dls_deg_per_30m[0] == 0.0
    np.testing.assert_allclose(m.dogleg_rad[1:], np.diff(md) / r, rtol=1e-9, atol=1e-15)


def test_circle_in_an_inclined_plane_build_and_turn_through_north():
    """A circle of radius r through a start point with start tangent t0 and unit normal n0:
    ``t(s) = cos(s/r) t0 + sin(s/r) n0``, ``p(s) = r sin(s/r) t0 + r (1 - cos(s/r)) n0``."""
    r = 600.0
    t0 = tangent(np.deg2rad(20.0), np.deg2rad(330.0))
    w = np.array([0.3, 1.0, -0.1])  # pulls the hole to the east and slightly up: builds and turns right
    n0 = w - (w @ t0) * t0
    n0 /= np.linalg.norm(n0)
    arc = np.deg2rad(70.0)
    rng = np.random.default_rng(2)
    s = np.sort(np.concatenate([[0.0, r * arc], rng.uniform(0.0, r * arc, 60)]))
    c, sn = np.cos(s / r)[:, None], np.sin(s / r)[:, None]
    t = c * t0 + sn * n0
    p = r * sn * t0 + r * (1 - c) * n0
    inc, azi = angles(t)
    assert np.ptp(inc) > np.deg2rad(20) and azi[0] > np.pi and azi[-1] < np.pi  # crosses north
    m = minimum_curvature(s, inc, azi)
    np.testing.assert_allclose(m.ned_m, p, rtol=0, atol=1e-9 * r)
    np.testing.assert_allclose(m.dls_deg_per_30m[1:], np.rad2deg(30.0 / r), rtol=1e-8)


def constant_build_turn(md, inc0, azi0, build, turn):
    """Exact position of a hole with constant build and turn rates (rad/m): the integrals of
    ``sin(I0 + b s) cos(A0 + k s)`` etc. by the product-to-sum identities."""

    def int_sin(a, k):  # integral of sin(a + k s) ds from 0 to md
        return (np.cos(a) - np.cos(a + k * md)) / k

    def int_cos(a, k):
        return (np.sin(a + k * md) - np.sin(a)) / k

    n = 0.5 * (int_sin(inc0 + azi0, build + turn) + int_sin(inc0 - azi0, build - turn))
    e = 0.5 * (int_cos(inc0 - azi0, build - turn) - int_cos(inc0 + azi0, build + turn))
    return np.column_stack([n, e, int_cos(inc0, build)])


def test_constant_build_and_turn_converges_at_second_order():
    """Constant build and turn is not a circle, so minimum curvature is exact only in the limit:
    halving the station spacing divides the error by four."""
    inc0, azi0 = np.deg2rad(10.0), np.deg2rad(300.0)
    build, turn = np.deg2rad(3.0) / 30.0, np.deg2rad(4.0) / 30.0
    length = 600.0
    errors = []
    for h in (30.0, 15.0, 7.5):
        md = np.arange(0.0, length + h / 2, h)
        m = minimum_curvature(md, inc0 + build * md, azi0 + turn * md)
        exact = constant_build_turn(md, inc0, azi0, build, turn)
        errors.append(np.linalg.norm(m.ned_m - exact, axis=1).max())
    assert errors[0] < 0.3
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    np.testing.assert_allclose(ratios, 4.0, rtol=0.02)


# --- straight holes and tiny doglegs --------------------------------------------------------------


def test_straight_hole_has_no_nan_and_zero_dls():
    md = np.array([0.0, 10.0, 25.0, 25.0, 100.0, 1000.0])
    inc, azi = np.full(6, np.deg2rad(40.0)), np.full(6, np.deg2rad(120.0))
    m = minimum_curvature(md, inc, azi)
    assert np.all(m.dogleg_rad == 0.0) and np.all(m.dls_deg_per_30m == 0.0)
    np.testing.assert_allclose(m.ned_m, md[:, None] * tangent(inc[0], azi[0]), rtol=1e-15, atol=1e-12)


def test_vertical_hole_with_arbitrary_azimuths_is_straight():
    md = np.linspace(0.0, 300.0, 11)
    azi = np.random.default_rng(3).uniform(0.0, 2 * np.pi, 11)  # undefined at vertical
    m = minimum_curvature(md, np.zeros(11), azi)
    assert np.all(m.dogleg_rad == 0.0) and np.all(m.dls_deg_per_30m == 0.0)
    np.testing.assert_array_equal(m.tvd_m, md)
    np.testing.assert_array_equal(m.north_m, 0.0)


def test_tiny_dogleg_equals_the_straight_line_limit():
    beta = 1e-10
    inc = np.array([0.5, 0.5 + beta])
    azi = np.array([1.0, 1.0])
    m = minimum_curvature([0.0, 30.0], inc, azi)
    # acos(t1 . t2) would give 0 or ~1.5e-8 here; the chord form keeps the relative precision.
    assert m.dogleg_rad[1] == pytest.approx(beta, rel=1e-6)
    assert m.dls_deg_per_30m[1] == pytest.approx(np.rad2deg(beta), rel=1e-6)
    chord = 15.0 * (tangent(inc[0], azi[0]) + tangent(inc[1], azi[1]))
    np.testing.assert_allclose(m.ned_m[1], chord, rtol=0, atol=1e-12)
    assert np.all(np.isfinite(m.ned_m))


def test_ratio_factor_is_continuous_across_its_series():
    assert ratio_factor(0.0) == 1.0
    b = RF_SERIES_BELOW_RAD
    below, above = ratio_factor(b * (1 - 1e-9)), ratio_factor(b * (1 + 1e-9))
    assert below == pytest.approx(above, rel=1e-15, abs=0)
    big = np.array([0.1, 1.0, 3.0])
    np.testing.assert_allclose(ratio_factor(big), 2 / big * np.tan(big / 2), rtol=1e-15)


def test_dogleg_matches_the_angle_between_tangents():
    rng = np.random.default_rng(4)
    i1, a1, i2, a2 = (
        rng.uniform(0, np.pi, 1000),
        rng.uniform(-7, 7, 1000),
        rng.uniform(0, np.pi, 1000),
        rng.uniform(-7, 7, 1000),
    )
    t1, t2 = tangent(i1, a1), tangent(i2, a2)
    exact = np.arctan2(np.linalg.norm(np.cross(t1, t2), axis=1), np.einsum("ij,ij->i", t1, t2))
    np.testing.assert_allclose(dogleg(i1, a1, i2, a2), exact, rtol=0, atol=1e-12)


# --- invariances ----------------------------------------------------------------------------------


def random_wellpath(rng, length_m=1000.0, every_m=30.0, max_dls_deg=6.0):
    md = np.append(np.arange(0.0, length_m, every_m), length_m)
    inc = np.clip(np.cumsum(rng.normal(0.0, np.deg2rad(max_dls_deg / 2), md.size)), 0.0, np.deg2rad(100.0))
    inc[0] = 0.0
    azi = np.mod(np.deg2rad(350.0) + np.cumsum(rng.normal(0.0, np.deg2rad(max_dls_deg), md.size)), 2 * np.pi)
    return md, inc, azi


def test_a_station_inserted_on_the_arc_changes_nothing():
    """Minimum curvature's own arcs: a station placed on a leg's arc (slerp of the tangents at the
    same fraction of the leg's length) leaves every other station where it was."""
    md, inc, azi = random_wellpath(np.random.default_rng(5))
    m = minimum_curvature(md, inc, azi)
    t = tangent(inc, azi)
    f = 0.37
    beta = m.dogleg_rad[1:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        mid = np.where(
            beta > 0, (np.sin((1 - f) * beta) * t[:-1] + np.sin(f * beta) * t[1:]) / np.sin(beta), t[:-1]
        )
    mid_inc, mid_azi = angles(mid)
    md2 = np.empty(2 * md.size - 1)
    md2[0::2], md2[1::2] = md, md[:-1] + f * np.diff(md)
    inc2, azi2 = md2.copy(), md2.copy()
    inc2[0::2], inc2[1::2] = inc, mid_inc
    azi2[0::2], azi2[1::2] = azi, mid_azi
    m2 = minimum_curvature(md2, inc2, azi2)
    np.testing.assert_allclose(m2.ned_m[0::2], m.ned_m, rtol=0, atol=1e-9)


def test_rotating_every_tangent_rotates_the_path():
    """Minimum curvature commutes with a rigid rotation of the tangents (about the first station)."""
    from scipy.spatial.transform import Rotation

    md, inc, azi = random_wellpath(np.random.default_rng(6))
    inc = np.clip(inc, np.deg2rad(5.0), None)  # keeps the rotated path off the vertical's azimuth
    m = minimum_curvature(md, inc, azi)
    rot = Rotation.from_rotvec([0.02, -0.03, 0.4])
    inc_r, azi_r = angles(rot.apply(tangent(inc, azi)))
    m_r = minimum_curvature(md, inc_r, azi_r)
    np.testing.assert_allclose(m_r.ned_m, rot.apply(m.ned_m), rtol=0, atol=1e-9)
    np.testing.assert_allclose(m_r.dls_deg_per_30m, m.dls_deg_per_30m, rtol=1e-9, atol=1e-12)


# --- an independent implementation ----------------------------------------------------------------


def test_against_welleng_over_1000_m_with_random_doglegs():
    welleng_survey = pytest.importorskip("welleng.survey")
    md, inc, azi = random_wellpath(np.random.default_rng(17))
    assert md[-1] == 1000.0 and np.max(np.diff(np.rad2deg(inc))) > 2.0
    ours = minimum_curvature(md, inc, azi)
    # welleng's Survey: degrees in, metres, DLS in deg/30 m for unit="meters"; convergence 0, so
    # its internal grid azimuth is the azimuth given.
    header = welleng_survey.SurveyHeader(azi_reference="true", convergence=0.0, deg=True)
    theirs = welleng_survey.Survey(
        md=md, inc=np.rad2deg(inc), azi=np.rad2deg(azi), header=header, deg=True, unit="meters"
    )
    for mine, their in ((ours.north_m, theirs.n), (ours.east_m, theirs.e), (ours.tvd_m, theirs.tvd)):
        np.testing.assert_allclose(mine, their, rtol=0, atol=1e-3)  # the spec: 1 mm over 1,000 m
        np.testing.assert_allclose(mine, their, rtol=0, atol=1e-8)  # what they actually agree to
    np.testing.assert_allclose(ours.dls_deg_per_30m, theirs.dls, rtol=1e-9, atol=1e-12)


# --- stations from a time series ------------------------------------------------------------------


def drilling_series(dt_s=0.1):
    """10 m to 210 m at 0.2 m/s, a 300 s connection at 210 m, then 0.3 m/s to 720 m."""
    t = np.arange(0.0, 3000.0 + dt_s / 2, dt_s)
    md = np.where(t < 1000.0, 10.0 + 0.2 * t, np.where(t < 1300.0, 210.0, 210.0 + 0.3 * (t - 1300.0)))
    return t, md


def md_to_time(d):
    return np.where(d <= 210.0, (d - 10.0) / 0.2, 1300.0 + (d - 210.0) / 0.3)


def test_stations_of_angles_linear_in_depth_are_exact_through_north():
    t, md = drilling_series()
    inc_of = lambda d: 0.2 + 0.001 * d  # noqa: E731
    azi_of = lambda d: np.deg2rad(350.0) + np.deg2rad(0.05) * d  # noqa: E731  crosses 360 at 200 m
    st = stations(t, md, inc_of(md), np.mod(azi_of(md), 2 * np.pi), every_m=30.0)
    expected = np.concatenate([[10.0], np.arange(30.0, 720.0 + 1e-9, 30.0)])
    np.testing.assert_allclose(st.md_m, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(st.inc_rad, inc_of(expected), rtol=0, atol=1e-12)
    np.testing.assert_allclose(wrap_pi(st.azi_rad - azi_of(expected)), 0.0, atol=1e-12)
    assert np.all((st.azi_rad >= 0) & (st.azi_rad < 2 * np.pi))
    np.testing.assert_allclose(st.t_s, md_to_time(expected), rtol=0, atol=1e-8)
    # The station at the connection's depth is the moment the bit got there, not the end of it.
    assert st.t_s[expected == 210.0][0] == pytest.approx(1000.0, abs=1e-8)


def test_stations_of_smooth_angles_and_the_end_station():
    t, md = drilling_series()
    md = md + 0.7  # the last depth, 720.7 m, is not a multiple of 30 m: an end station of its own
    inc_of = lambda d: 0.5 + 0.3 * np.sin(d / 40.0)  # noqa: E731
    azi_of = lambda d: 6.0 + 0.01 * d + 0.2 * np.cos(d / 25.0)  # noqa: E731
    st = stations(t, md, inc_of(md), np.mod(azi_of(md), 2 * np.pi), every_m=30.0)
    assert st.md_m[0] == 10.7 and st.md_m[-1] == 720.7 and st.md_m[-2] == 720.0
    np.testing.assert_allclose(st.inc_rad, inc_of(st.md_m), rtol=0, atol=1e-7)
    np.testing.assert_allclose(wrap_pi(st.azi_rad - azi_of(st.md_m)), 0.0, atol=1e-7)
    st_no_end = stations(t, md, inc_of(md), azi_of(md), every_m=30.0, include_end=False)
    assert st_no_end.md_m[-1] == 720.0


def test_station_azimuth_takes_the_short_way_round():
    st = stations([0.0, 1.0], [0.0, 2.0], [0.3, 0.3], np.deg2rad([359.0, 1.0]), every_m=0.5)
    np.testing.assert_allclose(st.md_m, [0.0, 0.5, 1.0, 1.5, 2.0])
    np.testing.assert_allclose(np.rad2deg(wrap_pi(st.azi_rad)), [-1.0, -0.5, 0.0, 0.5, 1.0], atol=1e-12)


def test_station_depths():
    np.testing.assert_allclose(station_depths(0.0, 90.0, 30.0), [0, 30, 60, 90])
    np.testing.assert_allclose(station_depths(5.0, 95.0, 30.0), [5, 30, 60, 90, 95])
    np.testing.assert_allclose(station_depths(5.0, 95.0, 30.0, include_end=False), [5, 30, 60, 90])
    np.testing.assert_allclose(station_depths(5.0, 5.0, 30.0), [5])


def test_stations_skip_samples_without_an_attitude():
    t = np.arange(6.0)
    md = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
    inc = np.array([np.nan, np.nan, 0.2, 0.3, 0.4, 0.5])
    st = stations(t, md, inc, np.zeros(6), every_m=1.0)
    np.testing.assert_allclose(st.inc_rad, [0.2, 0.2, 0.2, 0.3, 0.4, 0.5])  # held before the first


# --- positions from an attitude stream ------------------------------------------------------------


def test_survey_positions_and_position_error_of_an_inclination_bias():
    """A planar build due north with a constant inclination bias delta is the true path rotated
    by delta about the east axis through the first station: the error at a station at distance
    ``d`` from it is exactly ``2 d sin(delta / 2)``."""
    r = 400.0
    t, md = drilling_series()
    inc = (md - md[0]) / r
    truth = Truth(
        q_nb=np.zeros((t.size, 4)), inc_rad=inc, azi_rad=np.zeros_like(inc), tf_rad=np.zeros_like(inc)
    )
    delta = np.deg2rad(0.1)
    att = AttitudeStream.allocate(t.size, {"north": "true"})
    att.t_s[:], att.inc_rad[:], att.azi_rad[:] = t, inc + delta, 0.0
    true_path = survey_positions(truth, md, every_m=30.0, t_s=t)
    est_path = survey_positions(att, md, every_m=30.0)
    err = position_error(est_path, true_path)
    chord = np.linalg.norm(true_path.ned_m - true_path.ned_m[0], axis=1)
    np.testing.assert_allclose(err.distance_m, 2 * chord * np.sin(delta / 2), rtol=1e-9, atol=1e-10)
    assert err.final_m == err.distance_m[-1] and err.final_m > 0.5
    np.testing.assert_allclose(err.md_m, true_path.md_m)


def test_position_error_needs_the_same_stations():
    a = minimum_curvature([0.0, 30.0, 60.0], [0.0, 0.1, 0.2], [0.0, 0.0, 0.0])
    b = minimum_curvature([0.0, 30.0], [0.0, 0.1], [0.0, 0.0])
    with pytest.raises(InputError, match=r"position_error b\.md_m"):
        position_error(a, b)
    truth = Truth(np.zeros((2, 4)), np.zeros(2), np.zeros(2), np.zeros(2))
    with pytest.raises(InputError, match="survey_positions t_s"):
        survey_positions(truth, [0.0, 1.0])


# --- bad input ------------------------------------------------------------------------------------

BAD_MC = [
    (([0.0, 1.0], [0.0], [0.0, 0.0]), {}, r"inc_rad: 1 values, expected 2 \(as many as md_m\)"),
    (([0.0, 2.0, 1.0], [0.0] * 3, [0.0] * 3), {}, r"md_m\[2\]: 1.0 after 2.0, expected non-decreasing"),
    (([0.0, 1.0], [0.0, np.nan], [0.0, 0.0]), {}, r"inc_rad\[1\]: nan, expected finite"),
    (([0.0, 1.0], [0.0, 0.0], [np.inf, 0.0]), {}, r"azi_rad\[0\]: inf, expected finite"),
    (([np.nan, 1.0], [0.0, 0.0], [0.0, 0.0]), {}, r"md_m\[0\]: nan"),
    (([], [], []), {}, r"md_m: no stations"),
    (([[0.0, 1.0]], [[0.0, 0.0]], [[0.0, 0.0]]), {}, r"md_m: shape \(1, 2\)"),
    (([0.0, 1.0], [0.0, 0.0], [0.0, 0.0]), {"start": (0.0, 0.0)}, r"start: \(0.0, 0.0\)"),
    (([0.0, 1.0], [0.0, np.pi], [0.0, 0.0]), {}, r"inc_rad/azi_rad\[0:2\]: a 180.0+ deg dogleg"),
]


@pytest.mark.parametrize(("args", "kwargs", "match"), BAD_MC)
def test_minimum_curvature_bad_input(args, kwargs, match):
    with pytest.raises(InputError, match=match) as info:
        minimum_curvature(*args, **kwargs)
    assert "\n" not in str(info.value) and str(info.value).startswith("minimum_curvature ")


BAD_ST = [
    (([0.0, 1.0], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0], 0.0), r"every_m: 0.0, expected a finite spacing > 0"),
    (([0.0, 1.0], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0], np.nan), r"every_m: nan"),
    (([0.0], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0], 1.0), r"md_m: 2 values, expected 1 \(as many as t_s\)"),
    (([0.0, 1.0], [0.0, np.nan], [0.0, 0.0], [0.0, 0.0], 1.0), r"md_m\[1\]: nan"),
    (([0.0, 1.0], [1.0, 0.0], [0.0, 0.0], [0.0, 0.0], 1.0), r"md_m\[1\]: 0.0 after 1.0"),
    (([0.0, 1.0], [0.0, 1.0], [np.nan, np.nan], [0.0, 0.0], 1.0), r"inc_rad/azi_rad: no sample"),
    (([], [], [], [], 1.0), r"md_m: no samples"),
]


@pytest.mark.parametrize(("args", "match"), BAD_ST)
def test_stations_bad_input(args, match):
    with pytest.raises(InputError, match=match) as info:
        stations(*args)
    assert "\n" not in str(info.value) and str(info.value).startswith("stations ")
