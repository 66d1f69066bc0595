"""Survey math: inclination, azimuth, toolface, dip and total field from accelerometer + magnetometer.

``G`` is the accelerometer in the gravity convention (``G = C_nb^T [0, 0, g]`` at rest), ``B``
the magnetometer, both in the tool frame, arrays of shape ``(..., 3)``:

- ``I = atan2(sqrt(Gx^2 + Gy^2), Gz)``
- ``A = atan2(|G| (Gx By - Gy Bx), Bz |G|^2 - Gz (G . B))``  (magnetic azimuth)
- ``T = atan2(Gy, -Gx)``  (gravity toolface, from the high side, clockwise looking downhole)
- ``MTF = atan2(-By, Bx)`` (magnetic toolface: from the projection of B onto the tool's
  cross-section to the tool x axis, clockwise looking downhole; at ``I = 0`` it is ``A + T``)
- ``dip = asin(G . B / (|G| |B|))`` (positive down), total field ``|B|``.

Degenerate geometry is flagged rather than silently wrong: near vertical the gravity toolface and
the azimuth are undefined (the toolface returned is the magnetic toolface); near horizontal
east-west the azimuth is ill-conditioned, because an axial magnetic error ``dBz`` moves it by
``dA = dBz sin(I) sin(A) / B_h``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rssbench.filter.geometry.attitude import turn_angle
from rssbench.sim.stream import Quality

Array = NDArray[np.float64]

#: below this inclination gravity toolface is not used (typical MWD practice: 3 to 5 deg)
DEFAULT_VERTICAL_THRESHOLD_RAD = np.deg2rad(3.0)
#: ``|sin I sin A|`` above this is "near horizontal east-west" (within ~20 deg of it)
DEFAULT_EAST_WEST_THRESHOLD = float(np.sin(np.deg2rad(70.0)))


@dataclass(frozen=True)
class Survey:
    """Survey angles (radians) and field checks of each sample, with quality flags.

    ``azi_rad`` is true azimuth when ``north == "true"`` (a declination was given), else
    magnetic. ``tf_rad`` is the gravity toolface, or the magnetic toolface (referred to the same
    north as the azimuth) where the sample is flagged ``NEAR_VERTICAL``.
    """

    inc_rad: Array
    azi_rad: Array
    gtf_rad: Array
    mtf_rad: Array
    tf_rad: Array
    dip_rad: Array
    total_field_nT: Array
    g_total_mps2: Array
    azi_sensitivity_deg_per_100nT: Array
    quality: NDArray[np.uint16]
    north: str


def inclination(g: ArrayLike) -> Array:
    """``atan2(sqrt(Gx^2 + Gy^2), Gz)`` in ``[0, pi]``."""
    g = np.asarray(g, dtype=np.float64)
    return np.arctan2(np.hypot(g[..., 0], g[..., 1]), g[..., 2])


def gravity_toolface(g: ArrayLike) -> Array:
    """``atan2(Gy, -Gx)`` in ``[0, 2 pi)``."""
    g = np.asarray(g, dtype=np.float64)
    return turn_angle(np.arctan2(g[..., 1], -g[..., 0]))


def magnetic_toolface(b: ArrayLike) -> Array:
    """``atan2(-By, Bx)`` in ``[0, 2 pi)``, from magnetic north."""
    b = np.asarray(b, dtype=np.float64)
    return turn_angle(np.arctan2(-b[..., 1], b[..., 0]))


def magnetic_azimuth(g: ArrayLike, b: ArrayLike) -> Array:
    """``atan2(|G| (Gx By - Gy Bx), Bz |G|^2 - Gz (G . B))`` in ``[0, 2 pi)``."""
    g = np.asarray(g, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    gx, gy, gz = g[..., 0], g[..., 1], g[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    g2 = gx * gx + gy * gy + gz * gz
    gdotb = gx * bx + gy * by + gz * bz
    return turn_angle(np.arctan2(np.sqrt(g2) * (gx * by - gy * bx), bz * g2 - gz * gdotb))


def survey(
    g: ArrayLike,
    b: ArrayLike | None = None,
    *,
    declination_rad: float | None = None,
    vertical_threshold_rad: float = DEFAULT_VERTICAL_THRESHOLD_RAD,
    east_west_threshold: float = DEFAULT_EAST_WEST_THRESHOLD,
) -> Survey:
    """Full survey of each sample; see the module docstring for the equations.

    Parameters
    ----------
    g : (..., 3) accelerometer, gravity convention, any consistent unit.
    b : (..., 3) magnetometer, or None (then azimuth, MTF, dip, field are NaN and the samples
        are flagged ``NO_MAGNETOMETER``).
    declination_rad : east-positive declination; when given, azimuth and magnetic toolface are
        referred to true north (``north == "true"``).
    vertical_threshold_rad : inclinations below this are flagged ``NEAR_VERTICAL``.
    east_west_threshold : ``|sin I sin A|`` at or above this is flagged ill-conditioned.
    """
    g = np.asarray(g, dtype=np.float64)
    shape = g.shape[:-1]
    inc = inclination(g)
    gtf = gravity_toolface(g)
    g_total = np.linalg.norm(g, axis=-1)
    quality = np.zeros(shape, dtype=np.uint16)
    near_vertical = inc < vertical_threshold_rad
    quality |= np.where(near_vertical, Quality.NEAR_VERTICAL | Quality.AZIMUTH_ILL_CONDITIONED, 0).astype(
        np.uint16
    )
    decl = 0.0 if declination_rad is None else float(declination_rad)
    if b is None:
        nan = np.full(shape, np.nan)
        quality |= np.uint16(Quality.NO_MAGNETOMETER)
        return Survey(inc, nan, gtf, nan, gtf, nan, nan, g_total, nan, quality, "none")
    b = np.asarray(b, dtype=np.float64)
    azi_mag = magnetic_azimuth(g, b)
    mtf = turn_angle(magnetic_toolface(b) + decl)
    b_total = np.linalg.norm(b, axis=-1)
    gdotb = np.einsum("...i,...i->...", g, b)
    dip = np.arcsin(np.clip(gdotb / (g_total * b_total), -1.0, 1.0))
    b_h = b_total * np.cos(dip)
    ew = np.abs(np.sin(inc) * np.sin(azi_mag))
    sens = np.rad2deg(100.0 * ew / b_h)
    quality |= np.where(ew >= east_west_threshold, Quality.AZIMUTH_ILL_CONDITIONED, 0).astype(np.uint16)
    azi = turn_angle(azi_mag + decl)
    tf = np.where(near_vertical, mtf, gtf)
    north = "magnetic" if declination_rad is None else "true"
    return Survey(inc, azi, gtf, mtf, tf, dip, b_total, g_total, sens, quality, north)
