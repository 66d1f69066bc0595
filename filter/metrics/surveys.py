"""Wellbore positions from an attitude (a filter's or the truth's) at survey stations, and their error.

An attitude error becomes a position error through the survey: the stations every ``every_m`` of
measured depth are run through minimum curvature
(:func:`rssbench.filter.geometry.min_curvature.minimum_curvature`), and the filter's path is
compared with the truth's, station by station, in 3D.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rssbench.errors import InputError
from rssbench.filter.geometry.min_curvature import MinCurvature, minimum_curvature, stations
from rssbench.filter.interface.base import AttitudeStream
from rssbench.sim.stream import Truth

Array = NDArray[np.float64]


@dataclass(frozen=True)
class PositionError:
    """3D distance between two surveyed paths at each station (metres) and at the last one."""

    md_m: Array
    distance_m: Array
    final_m: float


def survey_positions(
    att: AttitudeStream | Truth,
    md_m: ArrayLike,
    every_m: float = 30.0,
    t_s: ArrayLike | None = None,
    start: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> MinCurvature:
    """Minimum-curvature positions of ``att`` at stations every ``every_m`` of measured depth.

    Parameters
    ----------
    att : a filter's output, or the stream's :class:`Truth` (which has no times: pass ``t_s``).
    md_m : (N,) measured depth of the sensor at each sample, metres, non-decreasing.
    every_m : station spacing, metres; stations also at the first and last sample's depth.
    t_s : sample times; default ``att.t_s``.
    start : ``(north, east, tvd)`` of the first station, metres.

    The positions refer to the north of ``att``'s azimuth (``att.meta['north']`` for a filter,
    true north for the truth). Samples with a non-finite attitude are skipped; a placeholder
    azimuth (quality ``NO_MAGNETOMETER``) is used as it is, so its north and east mean nothing.
    """
    if t_s is None:
        if not hasattr(att, "t_s"):
            raise InputError("survey_positions t_s: None for a Truth, expected the sample times")
        t_s = att.t_s
    st = stations(t_s, md_m, att.inc_rad, att.azi_rad, every_m)
    return minimum_curvature(st.md_m, st.inc_rad, st.azi_rad, start=start)


def position_error(a: MinCurvature, b: MinCurvature) -> PositionError:
    """``|p_a - p_b|`` at each station of two surveys of the same stations, and at the last one."""
    if len(a) != len(b) or not np.allclose(a.md_m, b.md_m, rtol=0.0, atol=1e-9):
        raise InputError(
            f"position_error b.md_m: {len(b)} stations, expected the {len(a)} stations of a "
            "(survey both paths with the same depths and spacing)"
        )
    d = np.linalg.norm(a.ned_m - b.ned_m, axis=1)
    return PositionError(md_m=a.md_m, distance_m=d, final_m=float(d[-1]))
