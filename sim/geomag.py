"""The geomagnetic main field at a site and date, from the IGRF (via the ``ppigrf`` package).

:func:`igrf_field` evaluates the International Geomagnetic Reference Field (IGRF-14, the
coefficient file ``ppigrf`` ships as its default) at a geodetic latitude, longitude, altitude
and date, and returns a :class:`Field`: total intensity, dip (inclination, positive down) and
declination (east positive), with :meth:`Field.ned_nT` giving the north, east, down vector in
the form :meth:`rssbench.sim.earth.Site.field_ned_nT` uses.
"""

from __future__ import annotations

import datetime
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import ppigrf
from numpy.typing import NDArray
from ppigrf import ppigrf as _ppigrf_impl

from rssbench.errors import InputError

LATITUDE_RANGE_DEG = (-90.0, 90.0)
LONGITUDE_RANGE_DEG = (-180.0, 360.0)
ALTITUDE_RANGE_M = (-12000.0, 100000.0)

# At exactly +/-90 deg the north and east directions are undefined (ppigrf divides by
# sin(colatitude) = 0 and returns NaN); a pole is evaluated this far from it, along the given
# meridian, which is the limit the north/east/down convention takes there.
_POLE_OFFSET_DEG = 1e-9


@dataclass(frozen=True)
class Field:
    """The geomagnetic field at a point: total intensity, dip and declination.

    ``dip_deg`` is the inclination below the horizontal (positive down, so positive in the
    northern magnetic hemisphere); ``declination_deg`` is the angle from true (geographic)
    north to the horizontal component, east positive.
    """

    total_nT: float
    dip_deg: float
    declination_deg: float

    def ned_nT(self) -> NDArray[np.float64]:
        """``F [cos(dip) cos(D), cos(dip) sin(D), sin(dip)]``: north, east, down components in nT."""
        dip, dec = np.deg2rad(self.dip_deg), np.deg2rad(self.declination_deg)
        return self.total_nT * np.array([np.cos(dip) * np.cos(dec), np.cos(dip) * np.sin(dec), np.sin(dip)])


@lru_cache(maxsize=1)
def model_date_range() -> tuple[datetime.date, datetime.date]:
    """The first and last dates (inclusive) the IGRF coefficient file ppigrf uses covers.

    Read from the file itself (IGRF-14: 1900-01-01 to 2030-01-01, the last five years being the
    predictive secular-variation extrapolation). ppigrf only prints a warning outside it.
    """
    g, _ = _ppigrf_impl.read_shc(_ppigrf_impl.shc_fn)
    return g.index[0].date(), g.index[-1].date()


def check_model_date(date: datetime.date, where: str) -> None:
    """Refuse a date outside :func:`model_date_range`: ``WHERE is outside the IGRF model's range
    FIRST to LAST``, ``where`` naming the flag or the file's key and the value (``--site: date
    1800-01-01``, ``FILE: site.date = '1800-01-01'``)."""
    first, last = model_date_range()
    when = _as_naive_datetime(date)
    if not (
        datetime.datetime.combine(first, datetime.time())
        <= when
        <= datetime.datetime.combine(last, datetime.time())
    ):
        raise InputError(
            f"{where} is outside the IGRF model's range {first.isoformat()} to {last.isoformat()}"
        )


def _check_range(name: str, value: float, lo: float, hi: float, unit: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}: {value!r} is not a number; expected {lo:g} to {hi:g} {unit}") from None
    if not (math.isfinite(x) and lo <= x <= hi):
        raise InputError(f"{name}: {value!r} is outside the allowed range {lo:g} to {hi:g} {unit}")
    return x


def _as_naive_datetime(date: datetime.date) -> datetime.datetime:
    """A ``datetime.datetime`` pandas can compare with ppigrf's index (naive, UTC)."""
    if isinstance(date, datetime.datetime):
        if date.tzinfo is not None:
            date = date.astimezone(datetime.UTC).replace(tzinfo=None)
        return date
    return datetime.datetime.combine(date, datetime.time())


def igrf_field(
    latitude_deg: float,
    longitude_deg: float,
    date: datetime.date,
    altitude_m: float = 0.0,
) -> Field:
    """The IGRF main field at a geodetic position and date.

    Parameters
    ----------
    latitude_deg:
        Geodetic (WGS-84) latitude, north positive, -90 to 90 deg.
    longitude_deg:
        Longitude, east positive, -180 to 360 deg.
    date:
        The epoch (a ``datetime.date``; a ``datetime.datetime`` keeps its time of day), within
        the coefficient file's range, :func:`model_date_range` (IGRF-14: 1900-01-01 to
        2030-01-01). The coefficients are interpolated linearly in time between the 5-year
        models, as ppigrf does.
    altitude_m:
        Height in metres above sea level, -12,000 to 100,000 m; a downhole depth is a negative
        altitude (2,500 m true vertical depth below a sea-level rig floor is ``-2500``). It is
        passed to ppigrf as height above the WGS-84 ellipsoid; the geoid-ellipsoid separation
        (tens of metres) changes the field by well under 1 nT. The IGRF is a model of the core
        field, valid at and near the earth's surface (and above it, outside the crust); it says
        nothing of crustal magnetisation or of the casing and drill string, and at a few km depth
        the change it gives is tiny (a few nT per km), but the altitude is passed through
        all the same.

    Returns
    -------
    Field
        Total intensity (nT), dip (deg, positive down) and declination (deg, east of true
        north). ``Field.ned_nT()`` equals ppigrf's ``[north, east, -up]``.

    Raises
    ------
    InputError
        A value outside its range: the message names the argument, the value and the range.
    """
    lat = _check_range("latitude_deg", latitude_deg, *LATITUDE_RANGE_DEG, "deg")
    lon = _check_range("longitude_deg", longitude_deg, *LONGITUDE_RANGE_DEG, "deg")
    alt = _check_range("altitude_m", altitude_m, *ALTITUDE_RANGE_M, "m")
    if not isinstance(date, datetime.date):
        raise InputError(f"date: {date!r} is not a datetime.date")
    check_model_date(date, f"date: {date.isoformat()}")
    when = _as_naive_datetime(date)

    lat = float(np.clip(lat, -90.0 + _POLE_OFFSET_DEG, 90.0 - _POLE_OFFSET_DEG))
    east, north, up = (float(np.asarray(c).ravel()[0]) for c in ppigrf.igrf(lon, lat, alt / 1000.0, when))
    horizontal = math.hypot(north, east)
    return Field(
        total_nT=math.sqrt(north**2 + east**2 + up**2),
        dip_deg=math.degrees(math.atan2(-up, horizontal)),
        declination_deg=math.degrees(math.atan2(east, north)),
    )
