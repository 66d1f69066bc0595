"""What a user knows about where the tool is: the site, and the earth there.

A user gives latitude, longitude, a date and the true vertical depth (``--site LAT,LON[,DATE[,TVD_M]]``)
or the field and gravity themselves (``--field-total NT --dip DEG --declination DEG --gravity
M_S2``). From the site come

- the geomagnetic main field, total, dip and declination, from the IGRF
  (:func:`rssbench.sim.geomag.igrf_field`, at altitude ``-TVD``);
- normal gravity, :func:`normal_gravity`: WGS-84 (Somigliana) at the latitude, plus the free-air
  and Bouguer terms for the depth.

:class:`SiteDescription` holds what was given, each value with where it came from, and
:meth:`SiteDescription.meta` turns it into the stream meta keys a filter reads
(:meth:`rssbench.filter.interface.base.FilterConfig.from_stream`). Explicit values win over those derived
from the site.
"""

from __future__ import annotations

import datetime
import math
from dataclasses import dataclass, field
from typing import Any

from rssbench.errors import InputError

#: WGS-84 normal gravity (Somigliana): equatorial gravity, the normal gravity constant k and e^2
_G_EQUATOR = 9.7803253359
_K_SOMIGLIANA = 0.00193185265241
_E2 = 0.00669437999013
#: the free-air gradient (m/s^2 per m; gravity grows going down) and 2 pi G for the Bouguer slab
_FREE_AIR_PER_M = 0.3086e-5
_TWO_PI_G = 2.0 * math.pi * 6.674e-11
#: the mean density of crustal rock (kg/m^3) the Bouguer term assumes
ROCK_DENSITY = 2670.0
#: the date used when a site names none (the IGRF is evaluated at it; say so)
DEFAULT_DATE = datetime.date(2026, 12, 1)
#: the range of a local gravity a user gives (``[site] g_mps2``, ``--gravity``, a Parquet stream's
#: metadata ``g_mps2``), m/s^2: normal gravity is 9.780 (equator) to 9.832 (poles) at the surface;
#: 12 km down (the deepest well) adds about 0.01, and anomalies are well under 0.1 %: 9.7 to 9.9
#: holds any real site, with room
GRAVITY_RANGE_MPS2 = (9.7, 9.9)


def normal_gravity(latitude_deg: float, tvd_m: float = 0.0, rock_density: float = ROCK_DENSITY) -> float:
    """Gravity at a geodetic latitude and a depth below the ellipsoid, m/s^2.

    ``g(phi) = 9.7803253359 (1 + k sin^2 phi) / sqrt(1 - e^2 sin^2 phi)`` (WGS-84, Somigliana)
    at the surface; going down by ``d`` metres of rock of density ``rho`` it changes by
    ``(0.3086e-5 - 4 pi G rho) d``: the free-air gradient minus twice the Bouguer slab (the
    rock above now pulls up instead of down), about +0.085 mGal/m for 2,670 kg/m^3.
    """
    s2 = math.sin(math.radians(latitude_deg)) ** 2
    surface = _G_EQUATOR * (1.0 + _K_SOMIGLIANA * s2) / math.sqrt(1.0 - _E2 * s2)
    return surface + (_FREE_AIR_PER_M - 2.0 * _TWO_PI_G * rock_density) * tvd_m


def _number(text: Any, what: str, lo: float, hi: float, unit: str, source: str) -> float:
    """``text`` (a string or a TOML number) as a float within ``[lo, hi]``, else a one-line error."""
    if isinstance(text, bool):
        text = repr(text)
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise InputError(f"{source} {what}: {text!r}, expected a number ({lo:g} to {hi:g} {unit})") from None
    if not (math.isfinite(value) and lo <= value <= hi):
        raise InputError(f"{source} {what}: {text!r}, expected {lo:g} to {hi:g} {unit}")
    return value


def _date(text: str, source: str) -> datetime.date:
    try:
        return datetime.date.fromisoformat(str(text).strip())
    except ValueError:
        raise InputError(f"{source} date: {text!r}, expected an ISO date such as 2026-12-01") from None


def _table_date(value: Any, source: str) -> datetime.date:
    """``site.date`` of a TOML table: an ISO date (a string or a TOML date) the IGRF covers."""
    from rssbench.sim.geomag import check_model_date

    shown = repr(value) if isinstance(value, str) else str(value)  # a TOML date: as written
    where = f"{source}: site.date = {shown}"
    try:
        date = datetime.date.fromisoformat(str(value).strip())
    except ValueError:
        raise InputError(f"{where}, expected an ISO date such as 2026-12-01") from None
    check_model_date(date, where)
    return date


@dataclass(frozen=True)
class SiteDescription:
    """The site as given: any of latitude, longitude, date and depth, and any explicit earth values.

    ``origin`` says, for each value given, where it came from (``"--site"``, a file name, ...).
    """

    latitude_deg: float | None = None
    longitude_deg: float | None = None
    date: datetime.date | None = None
    tvd_m: float | None = None
    total_field_nT: float | None = None
    dip_deg: float | None = None
    declination_deg: float | None = None
    g_mps2: float | None = None
    origin: dict[str, str] = field(default_factory=dict, compare=False)

    @classmethod
    def parse(cls, text: str, source: str = "--site") -> SiteDescription:
        """``LAT,LON[,DATE[,TVD_M]]``: degrees north and east, an ISO date, metres of true vertical depth."""
        parts = [p.strip() for p in str(text).split(",")]
        if not 2 <= len(parts) <= 4 or any(p == "" for p in parts):
            raise InputError(
                f"{source}: {text!r}, expected LAT,LON[,DATE[,TVD_M]] (e.g. 36.0,118.5,2026-12-01,2500)"
            )
        lat = _number(parts[0], "latitude", -90.0, 90.0, "deg", source)
        lon = _number(parts[1], "longitude", -180.0, 360.0, "deg", source)
        date = _date(parts[2], source) if len(parts) > 2 else None
        if date is not None:  # the IGRF's, at this latitude and longitude: checked now
            from rssbench.sim.geomag import check_model_date

            check_model_date(date, f"{source}: date {date.isoformat()}")
        tvd = _number(parts[3], "TVD", 0.0, 12000.0, "m", source) if len(parts) > 3 else None
        given = {"latitude_deg": lat, "longitude_deg": lon, "date": date, "tvd_m": tvd}
        return cls(**given, origin={k: source for k, v in given.items() if v is not None})

    @classmethod
    def from_table(cls, table: dict[str, Any], source: str) -> SiteDescription:
        """A ``[site]`` table of a TOML file (a tool's sidecar): the same names as the fields."""
        limits = {
            "latitude_deg": (-90.0, 90.0, "deg"),
            "longitude_deg": (-180.0, 360.0, "deg"),
            "tvd_m": (0.0, 12000.0, "m"),
            "total_field_nT": (1000.0, 100000.0, "nT"),
            "dip_deg": (-90.0, 90.0, "deg"),
            "declination_deg": (-180.0, 180.0, "deg"),
            "g_mps2": (*GRAVITY_RANGE_MPS2, "m/s^2"),
        }
        given: dict[str, Any] = {}
        for key, value in table.items():
            if key == "date":
                given["date"] = _table_date(value, source)
            elif key in limits:
                if not isinstance(value, (int, float)) or isinstance(value, bool):  # even "36"
                    lo, hi, unit = limits[key]
                    raise InputError(
                        f"{source}: site.{key}: {value!r}, expected a number ({lo:g} to {hi:g} {unit})"
                    )
                given[key] = _number(value, f"site.{key}", *limits[key], f"{source}:")
            else:
                raise InputError(
                    f"{source}: site.{key}: unknown key, expected one of {sorted([*limits, 'date'])}"
                )
        return cls(**given, origin={k: source for k in given})

    def merged(self, other: SiteDescription) -> SiteDescription:
        """This description with every value ``other`` gives replaced by ``other``'s (it wins)."""
        values = {k: getattr(self, k) for k in _VALUE_FIELDS}
        origin = dict(self.origin)
        for k in _VALUE_FIELDS:
            v = getattr(other, k)
            if v is not None:
                values[k] = v
                origin[k] = other.origin.get(k, "given")
        return SiteDescription(**values, origin=origin)

    @property
    def empty(self) -> bool:
        return all(getattr(self, k) is None for k in _VALUE_FIELDS)

    def meta(self) -> dict[str, Any]:
        """Stream meta keys: ``latitude_deg``, ``g_mps2``, ``total_field_nT``, ``dip_deg``,
        ``declination_deg`` where known, the IGRF and normal gravity filling what the site gives.

        A field value given explicitly wins over the IGRF's, one by one (``--declination`` alone
        with ``--site`` keeps the IGRF's total and dip).
        """
        out: dict[str, Any] = {}
        if self.latitude_deg is not None:
            out["latitude_deg"] = self.latitude_deg
            out["g_mps2"] = normal_gravity(self.latitude_deg, self.tvd_m or 0.0)
        if self.latitude_deg is not None and self.longitude_deg is not None:
            from rssbench.sim.geomag import igrf_field

            f = igrf_field(
                self.latitude_deg,
                self.longitude_deg,
                self.date or DEFAULT_DATE,
                altitude_m=-(self.tvd_m or 0.0),
            )
            out.update(total_field_nT=f.total_nT, dip_deg=f.dip_deg, declination_deg=f.declination_deg)
            out["field_source"] = "IGRF"
        for key in ("total_field_nT", "dip_deg", "declination_deg", "g_mps2"):
            value = getattr(self, key)
            if value is not None:
                out[key] = value
        return out

    def summary(self) -> str:
        """One line: what was given and what it gave (for the command's report)."""
        m = self.meta()
        parts = []
        if self.latitude_deg is not None:
            where = f"{self.latitude_deg:.4g} N"
            if self.longitude_deg is not None:
                date = self.date.isoformat() if self.date else f"{DEFAULT_DATE.isoformat()} (default date)"
                where += f" {self.longitude_deg:.4g} E {date}"
            where += f" TVD {self.tvd_m or 0.0:g} m"
            parts.append(where)
        if "total_field_nT" in m and "dip_deg" in m:
            src = "IGRF" if self.total_field_nT is None and self.longitude_deg is not None else "given"
            parts.append(f"field {m['total_field_nT']:,.0f} nT dip {m['dip_deg']:.2f} ({src})")
        if "declination_deg" in m:
            parts.append(f"declination {m['declination_deg']:+.2f}")
        if "g_mps2" in m:
            src = "normal gravity" if self.g_mps2 is None else "given"
            parts.append(f"g {m['g_mps2']:.5f} m/s^2 ({src})")
        return ", ".join(parts) if parts else "nothing given"


_VALUE_FIELDS = (
    "latitude_deg",
    "longitude_deg",
    "date",
    "tvd_m",
    "total_field_nT",
    "dip_deg",
    "declination_deg",
    "g_mps2",
)
