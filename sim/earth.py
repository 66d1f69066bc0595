"""The earth at a site: gravity, the geomagnetic field vector in NED, the earth rate."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class Site:
    """A site's earth model. Defaults: the paper's test site (Shengli oilfield, Dongying).

    Field: IGRF at 37.4 N 118.7 E, sea level, 2014-10 (52,805 nT, dip 55.6 deg, declination
    -6.7 deg); gravity and earth rate as the paper uses them (9.78 m/s^2, 15.1 deg/h, 36 N).
    """

    latitude_deg: float = 36.0
    g_mps2: float = 9.78
    earth_rate_deg_per_h: float = 15.1
    total_field_nT: float = 52805.0
    dip_deg: float = 55.6
    declination_deg: float = -6.7

    def field_ned_nT(self) -> NDArray[np.float64]:
        """``F [cos(dip) cos(D), cos(dip) sin(D), sin(dip)]``: north, east, down components."""
        dip, dec = np.deg2rad(self.dip_deg), np.deg2rad(self.declination_deg)
        return self.total_field_nT * np.array(
            [np.cos(dip) * np.cos(dec), np.cos(dip) * np.sin(dec), np.sin(dip)]
        )

    def as_meta(self) -> dict[str, float]:
        return {
            "latitude_deg": self.latitude_deg,
            "g_mps2": self.g_mps2,
            "earth_rate_deg_per_h": self.earth_rate_deg_per_h,
            "total_field_nT": self.total_field_nT,
            "dip_deg": self.dip_deg,
            "declination_deg": self.declination_deg,
        }
