import datetime
import math

import numpy as np
import ppigrf
import pytest

from rssbench.errors import InputError
from rssbench.sim.earth import Site
from rssbench.sim.geomag import Field, igrf_field, model_date_range

D = datetime.date


# Reference figures (docs: drilling-reference.md, "Earth at the paper's test site").
@pytest.mark.parametrize(
    ("lat", "lon", "date", "total", "dip", "dec"),
    [
        (37.4, 118.7, D(2014, 10, 1), 52805.0, 55.6, -6.7),
        (36.0, 118.5, D(2026, 12, 1), 52507.0, 54.4, -7.2),
    ],
)
def test_reference_figures(lat, lon, date, total, dip, dec):
    f = igrf_field(lat, lon, date)
    assert abs(f.total_nT - total) <= 60.0
    assert abs(f.dip_deg - dip) <= 0.1
    assert abs(f.declination_deg - dec) <= 0.1


def test_paper_site_defaults_agree_with_igrf():
    site = Site()
    f = igrf_field(37.4, 118.7, D(2014, 10, 1))
    assert abs(f.total_nT - site.total_field_nT) <= 60.0
    assert abs(f.dip_deg - site.dip_deg) <= 0.1
    assert abs(f.declination_deg - site.declination_deg) <= 0.1


@pytest.mark.parametrize(
    ("total", "dip", "dec"),
    [(52805.0, 55.6, -6.7), (30000.0, -40.0, 12.5), (60000.0, 89.0, 170.0), (25000.0, 0.0, -120.0)],
)
def test_ned_geometry(total, dip, dec):
    ned = Field(total, dip, dec).ned_nT()
    assert ned.shape == (3,)
    n, e, d = ned
    assert np.linalg.norm(ned) == pytest.approx(total, rel=1e-12)
    assert math.degrees(math.atan2(d, math.hypot(n, e))) == pytest.approx(dip, abs=1e-9)
    assert math.degrees(math.atan2(e, n)) == pytest.approx(dec, abs=1e-9)


def test_ned_matches_site_convention():
    site = Site()
    f = Field(site.total_field_nT, site.dip_deg, site.declination_deg)
    np.testing.assert_allclose(f.ned_nT(), site.field_ned_nT(), rtol=0, atol=1e-9)


@pytest.mark.filterwarnings("ignore:'where' used without 'out':UserWarning")
@pytest.mark.parametrize(
    ("lat", "lon", "date", "alt_m"),
    [
        (37.4, 118.7, D(2014, 10, 1), 0.0),
        (36.0, 118.5, D(2026, 12, 1), -3000.0),
        (-33.9, 18.4, D(1995, 6, 15), 1500.0),
        (64.1, -21.9, D(2020, 1, 1), 0.0),
        (-77.8, 166.7, D(1965, 3, 3), 50000.0),
    ],
)
def test_consistent_with_raw_ppigrf(lat, lon, date, alt_m):
    f = igrf_field(lat, lon, date, alt_m)
    east, north, up = (
        float(np.asarray(c).ravel()[0])
        for c in ppigrf.igrf(lon, lat, alt_m / 1000.0, datetime.datetime(date.year, date.month, date.day))
    )
    np.testing.assert_allclose(f.ned_nT(), [north, east, -up], rtol=0, atol=1e-9)
    # ppigrf's own angles: its dip is arctan(-up / H); its declination is arcsin(east / H), which
    # folds |D| > 90 deg (McMurdo, 143 deg) into [-90, 90], so only its sine is comparable.
    inc, dec = ppigrf.get_inclination_declination(east, north, up)
    assert f.dip_deg == pytest.approx(float(inc), abs=1e-9)
    assert math.sin(math.radians(f.declination_deg)) == pytest.approx(
        math.sin(math.radians(float(dec))), abs=1e-12
    )


def test_dip_sign_by_hemisphere():
    date = D(2020, 1, 1)
    for lon in (0.0, 90.0, -100.0):
        assert igrf_field(60.0, lon, date).dip_deg > 45.0
        assert igrf_field(-60.0, lon, date).dip_deg < -45.0


def test_stronger_near_poles():
    date = D(2020, 1, 1)
    for lon in (0.0, 118.7, -100.0):
        polar = igrf_field(80.0, lon, date).total_nT
        equatorial = igrf_field(0.0, lon, date).total_nT
        assert polar > 1.3 * equatorial
        assert 20000.0 < equatorial < 45000.0
        assert 50000.0 < polar < 62000.0


def test_altitude_follows_dipole_falloff():
    date = D(2020, 1, 1)
    f0 = igrf_field(36.0, 118.5, date).total_nT
    up = igrf_field(36.0, 118.5, date, 100000.0).total_nT
    down = igrf_field(36.0, 118.5, date, -3000.0).total_nT
    r0 = 6371.0
    assert up / f0 == pytest.approx((r0 / (r0 + 100.0)) ** 3, rel=0.01)
    assert down > f0
    assert down - f0 == pytest.approx(f0 * ((r0 / (r0 - 3.0)) ** 3 - 1.0), rel=0.2)


def test_longitude_wraps():
    date = D(2020, 1, 1)
    a, b = igrf_field(10.0, -60.0, date), igrf_field(10.0, 300.0, date)
    np.testing.assert_allclose(a.ned_nT(), b.ned_nT(), rtol=0, atol=1e-6)


def test_poles_are_finite():
    for lat in (90.0, -90.0):
        f = igrf_field(lat, 0.0, D(2020, 1, 1))
        assert np.all(np.isfinite(f.ned_nT()))
        # the geographic poles are far from the magnetic ones: about +87 deg at the north pole,
        # about -72 deg at the south pole
        assert abs(f.dip_deg) > 65.0
        assert math.copysign(1.0, f.dip_deg) == math.copysign(1.0, lat)


def test_accepts_datetime_and_model_range():
    first, last = model_date_range()
    assert first == D(1900, 1, 1)
    assert last == D(2030, 1, 1)
    igrf_field(0.0, 0.0, first)
    igrf_field(0.0, 0.0, last)
    a = igrf_field(37.4, 118.7, D(2014, 10, 1))
    b = igrf_field(37.4, 118.7, datetime.datetime(2014, 10, 1, tzinfo=datetime.UTC))
    assert a == b


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"latitude_deg": 95.0}, "latitude_deg"),
        ({"latitude_deg": -90.5}, "latitude_deg"),
        ({"latitude_deg": float("nan")}, "latitude_deg"),
        ({"longitude_deg": -181.0}, "longitude_deg"),
        ({"longitude_deg": 361.0}, "longitude_deg"),
        ({"altitude_m": -12001.0}, "altitude_m"),
        ({"altitude_m": 100001.0}, "altitude_m"),
        ({"date": D(1899, 12, 31)}, "date"),
        ({"date": D(2030, 1, 2)}, "date"),
        ({"date": D(2045, 6, 1)}, "date"),
        ({"date": "2020-01-01"}, "date"),
    ],
)
def test_bad_input(kwargs, field):
    args = {"latitude_deg": 37.4, "longitude_deg": 118.7, "date": D(2014, 10, 1), "altitude_m": 0.0}
    args.update(kwargs)
    with pytest.raises(InputError) as info:
        igrf_field(**args)
    msg = str(info.value)
    assert msg.startswith(field + ":")
    assert "\n" not in msg


def test_bad_input_messages_name_value_and_range():
    with pytest.raises(InputError, match=r"latitude_deg: 95\.0 .*-90 to 90 deg"):
        igrf_field(95.0, 118.7, D(2014, 10, 1))
    with pytest.raises(InputError, match=r"date: 2045-06-01 .*1900-01-01 to 2030-01-01"):
        igrf_field(37.4, 118.7, D(2045, 6, 1))
