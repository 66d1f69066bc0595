"""Minimum-curvature wellbore positions from survey stations, and the stations from a time series.

The minimum-curvature method (SPE-84246-PA, Sawaryn and Thorogood 2005, "A Compendium of
Directional Calculations Based on the Minimum Curvature Method"; the method the ISCWSA error
models and the industry's survey listings use) takes the hole between two stations to be the
circular arc of length ``dMD`` that joins their unit tangents

    t = [sin I cos A, sin I sin A, cos I]          (NED: north, east, down)

For stations 1 and 2 the dogleg ``beta`` is the angle between ``t1`` and ``t2``, the ratio factor
``RF = (2 / beta) tan(beta / 2)`` and the step is

    [dN, dE, dTVD] = dMD / 2 (t1 + t2) RF

which is the classic ``dN = dMD/2 (sin I1 cos A1 + sin I2 cos A2) RF`` etc. Because each leg is
an exact circular arc, a hole that is one circle (constant build in any plane) is reproduced
exactly, whatever the station spacing.

Numerical choices:

- The dogleg is ``beta = 2 asin(|t2 - t1| / 2)``, the chord form, with the half chord evaluated
  from the angles as ``(|t2 - t1| / 2)^2 = sin^2((I2 - I1) / 2) + sin I1 sin I2 sin^2((A2 - A1) / 2)``
  (an identity, valid for any real angles). The textbook ``acos(t1 . t2)`` is unstable for small
  doglegs: ``cos beta = 1 - beta^2 / 2`` rounds to 1 below ``beta ~ 1e-8`` rad, so it returns 0
  or ~1.5e-8 rad instead of, say, 1e-10, and for stations 30 m apart it quantises DLS near zero.
  The chord form keeps full relative precision down to ``beta = 0``. Its own weak spot is near
  ``beta = pi``, where the arc is undefined anyway (a 180 deg reversal between stations is
  rejected as bad input).
- ``RF`` at ``beta -> 0`` is ``0 / 0`` in the closed form; below ``beta = 1e-4`` the series
  ``RF = 1 + beta^2 / 12 + beta^4 / 120`` is used (its truncation error, 17 beta^6 / 20160, is far
  below one ulp there), so a straight hole (``beta = 0`` exactly) gives ``RF = 1``, no NaN.
- Dogleg severity is in deg/30 m, the project's unit (the drilling reference notes quote DLS so):
  ``DLS = beta / dMD * 30 m``, reported at the station that ends each leg; 0 at the first
  station; ``inf`` on a zero-length leg with a non-zero dogleg (a kink), 0 on one without.

Angles are radians and depths metres, as everywhere inside the code.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rssbench.errors import InputError
from rssbench.filter.geometry.attitude import turn_angle, wrap_pi

Array = NDArray[np.float64]

#: the dogleg severity's length unit: degrees per this many metres
DLS_PER_M = 30.0
#: below this dogleg (rad) the ratio factor comes from its series
RF_SERIES_BELOW_RAD = 1e-4
#: doglegs within this of pi (rad) between two stations are rejected: the arc is undefined
MAX_DOGLEG_MARGIN_RAD = 1e-6


@dataclass(frozen=True)
class MinCurvature:
    """Positions of survey stations by minimum curvature (arrays of shape ``(n,)``).

    ``north_m, east_m, tvd_m`` are NED coordinates of each station (relative to the north
    ``azi_rad`` referred to; TVD positive down); ``dogleg_rad`` and ``dls_deg_per_30m`` belong to
    the leg that ends at each station (0 at the first).
    """

    md_m: Array
    north_m: Array
    east_m: Array
    tvd_m: Array
    dls_deg_per_30m: Array
    dogleg_rad: Array

    def __len__(self) -> int:
        return int(self.md_m.shape[0])

    @property
    def ned_m(self) -> Array:
        """``(n, 3)`` stacked ``[north, east, tvd]``."""
        return np.column_stack([self.north_m, self.east_m, self.tvd_m])


@dataclass(frozen=True)
class Stations:
    """Survey stations picked from a time series: when each was reached, its depth and angles."""

    t_s: Array
    md_m: Array
    inc_rad: Array
    azi_rad: Array

    def __len__(self) -> int:
        return int(self.md_m.shape[0])


def _vector(name: str, x: ArrayLike, where: str) -> Array:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 1:
        raise InputError(f"{where} {name}: shape {a.shape}, expected one value per station (1-D)")
    return a


def _check_finite(name: str, a: Array, where: str) -> None:
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise InputError(f"{where} {name}[{bad[0]}]: {float(a[bad[0]])!r}, expected finite")


def _check_non_decreasing(name: str, a: Array, where: str) -> None:
    bad = np.flatnonzero(np.diff(a) < 0.0)
    if bad.size:
        i = int(bad[0]) + 1
        raise InputError(
            f"{where} {name}[{i}]: {float(a[i])!r} after {float(a[i - 1])!r}, expected non-decreasing"
        )


def _check_lengths(where: str, **arrays: Array) -> None:
    (first, ref), *rest = ((k, v.shape[0]) for k, v in arrays.items())
    for name, n in rest:
        if n != ref:
            raise InputError(f"{where} {name}: {n} values, expected {ref} (as many as {first})")


def dogleg(inc1: ArrayLike, azi1: ArrayLike, inc2: ArrayLike, azi2: ArrayLike) -> Array:
    """Angle between the hole directions ``(inc1, azi1)`` and ``(inc2, azi2)``, in ``[0, pi]``.

    ``2 asin(|t2 - t1| / 2)`` with the half chord written in the angles (see the module
    docstring for why this and not ``acos``).
    """
    inc1, azi1, inc2, azi2 = (np.asarray(v, dtype=np.float64) for v in (inc1, azi1, inc2, azi2))
    half_chord2 = np.sin(0.5 * (inc2 - inc1)) ** 2
    half_chord2 += np.sin(inc1) * np.sin(inc2) * np.sin(0.5 * (azi2 - azi1)) ** 2
    return 2.0 * np.arcsin(np.sqrt(np.clip(half_chord2, 0.0, 1.0)))


def ratio_factor(beta: ArrayLike) -> Array:
    """``RF = (2 / beta) tan(beta / 2)``; its series ``1 + beta^2/12 + beta^4/120`` for small beta."""
    beta = np.asarray(beta, dtype=np.float64)
    small = beta < RF_SERIES_BELOW_RAD
    b = np.where(small, 1.0, beta)  # keeps the closed form away from 0/0 where it is not used
    b2 = beta * beta
    return np.where(small, 1.0 + b2 / 12.0 + b2 * b2 / 120.0, 2.0 / b * np.tan(0.5 * b))


def minimum_curvature(
    md_m: ArrayLike,
    inc_rad: ArrayLike,
    azi_rad: ArrayLike,
    start: Sequence[float] = (0.0, 0.0, 0.0),
) -> MinCurvature:
    """Minimum-curvature positions and dogleg severity of survey stations.

    Parameters
    ----------
    md_m : (n,) measured depth of each station, metres, non-decreasing.
    inc_rad : (n,) inclination from vertical, radians.
    azi_rad : (n,) azimuth from north (clockwise seen from above), radians, any branch.
    start : ``(north, east, tvd)`` of the first station, metres.

    Returns
    -------
    MinCurvature with the station positions, the dogleg of each leg and its severity in
    deg/30 m (first station: 0).

    Raises
    ------
    InputError
        Empty or unequal-length inputs, a non-finite value, ``md_m`` decreasing, ``start`` not
        three finite numbers, or two consecutive stations pointing in opposite directions.
    """
    where = "minimum_curvature"
    md = _vector("md_m", md_m, where)
    inc = _vector("inc_rad", inc_rad, where)
    azi = _vector("azi_rad", azi_rad, where)
    _check_lengths(where, md_m=md, inc_rad=inc, azi_rad=azi)
    if md.size == 0:
        raise InputError(f"{where} md_m: no stations, expected at least one")
    for name, a in (("md_m", md), ("inc_rad", inc), ("azi_rad", azi)):
        _check_finite(name, a, where)
    _check_non_decreasing("md_m", md, where)
    origin = np.asarray(start, dtype=np.float64)
    if origin.shape != (3,) or not np.all(np.isfinite(origin)):
        raise InputError(f"{where} start: {start!r}, expected three finite numbers (north, east, tvd)")

    beta = dogleg(inc[:-1], azi[:-1], inc[1:], azi[1:])
    near_pi = np.flatnonzero(beta > np.pi - MAX_DOGLEG_MARGIN_RAD)
    if near_pi.size:
        i = int(near_pi[0])
        raise InputError(
            f"{where} inc_rad/azi_rad[{i}:{i + 2}]: a {np.rad2deg(beta[i]):.6f} deg dogleg, "
            "expected < 180 (opposite directions: the arc is undefined)"
        )
    si, ci = np.sin(inc), np.cos(inc)
    t = np.column_stack([si * np.cos(azi), si * np.sin(azi), ci])
    dmd = np.diff(md)
    step = (0.5 * dmd * ratio_factor(beta))[:, None] * (t[:-1] + t[1:])
    ned = np.vstack([origin, origin + np.cumsum(step, axis=0)])

    dls = np.zeros(md.size)
    with np.errstate(divide="ignore", invalid="ignore"):
        leg = np.where(dmd > 0.0, np.rad2deg(beta) / dmd * DLS_PER_M, np.where(beta > 0.0, np.inf, 0.0))
    dls[1:] = leg
    return MinCurvature(
        md_m=md,
        north_m=ned[:, 0],
        east_m=ned[:, 1],
        tvd_m=ned[:, 2],
        dls_deg_per_30m=dls,
        dogleg_rad=np.concatenate([[0.0], beta]),
    )


def station_depths(md_first_m: float, md_last_m: float, every_m: float, include_end: bool = True) -> Array:
    """``md_first_m``, every multiple of ``every_m`` after it up to ``md_last_m``, then (``include_end``)
    ``md_last_m`` itself if it is not one of them."""
    k = np.arange(np.floor(md_first_m / every_m) + 1.0, np.floor(md_last_m / every_m) + 1.0)
    inner = k * every_m
    inner = inner[(inner > md_first_m) & (inner <= md_last_m)]
    depths = np.concatenate([[md_first_m], inner])
    if include_end and depths[-1] < md_last_m:
        depths = np.append(depths, md_last_m)
    return depths


def stations(
    t_s: ArrayLike,
    md_m: ArrayLike,
    inc_rad: ArrayLike,
    azi_rad: ArrayLike,
    every_m: float,
    *,
    include_end: bool = True,
) -> Stations:
    """Survey stations every ``every_m`` of measured depth, picked from a time series.

    The stations are the first sample's depth (the tie-in), every multiple of ``every_m``
    beyond it, and (``include_end``) the last sample's depth. Each station takes the attitude of
    the moment the depth was first reached: between the two samples that bracket that depth,
    inclination is interpolated linearly and azimuth along the shorter way round the circle
    (so 359 deg and 1 deg give 0 deg, not 180), the result in ``[0, 2 pi)``. Where the hole
    stands still (connections: equal depths) the first sample at the depth is used.

    Samples whose inclination or azimuth is not finite (a filter before its first estimate) are
    left out; a station outside the depths of the finite samples holds the nearest one.

    Parameters
    ----------
    t_s : (N,) sample times, seconds.
    md_m : (N,) measured depth of the sensor at each sample, metres, finite and non-decreasing.
    inc_rad, azi_rad : (N,) the attitude at each sample, radians.
    every_m : station spacing in measured depth, metres (> 0).
    include_end : add a station at the last sample's depth.

    Raises
    ------
    InputError
        Unequal lengths, no samples, ``md_m`` or ``t_s`` not finite, ``md_m`` decreasing,
        ``every_m`` not positive, or no sample with a finite attitude.
    """
    where = "stations"
    t = _vector("t_s", t_s, where)
    md = _vector("md_m", md_m, where)
    inc = _vector("inc_rad", inc_rad, where)
    azi = _vector("azi_rad", azi_rad, where)
    _check_lengths(where, t_s=t, md_m=md, inc_rad=inc, azi_rad=azi)
    if md.size == 0:
        raise InputError(f"{where} md_m: no samples, expected at least one")
    _check_finite("t_s", t, where)
    _check_finite("md_m", md, where)
    _check_non_decreasing("md_m", md, where)
    if not (np.isfinite(every_m) and every_m > 0.0):
        raise InputError(f"{where} every_m: {every_m!r}, expected a finite spacing > 0")
    depths = station_depths(float(md[0]), float(md[-1]), float(every_m), include_end)

    ok = np.isfinite(inc) & np.isfinite(azi)
    if not ok.any():
        raise InputError(f"{where} inc_rad/azi_rad: no sample has a finite attitude, expected at least one")
    t, md, inc, azi = t[ok], md[ok], inc[ok], azi[ok]
    if md.size == 1:
        one = np.ones_like(depths)
        return Stations(t[0] * one, depths, inc[0] * one, turn_angle(azi[0]) * one)
    hi = np.clip(np.searchsorted(md, depths, side="left"), 1, md.size - 1)
    lo = hi - 1
    dmd = md[hi] - md[lo]
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(dmd > 0.0, (depths - md[lo]) / dmd, np.where(depths > md[lo], 1.0, 0.0))
    f = np.clip(f, 0.0, 1.0)
    return Stations(
        t_s=t[lo] + f * (t[hi] - t[lo]),
        md_m=depths,
        inc_rad=inc[lo] + f * (inc[hi] - inc[lo]),
        azi_rad=turn_angle(azi[lo] + f * wrap_pi(azi[hi] - azi[lo])),
    )
