"""What the peer baselines (``vqf``, ``imufusion``) share: the frame and unit conversions at their
edge, and their quaternions turned into the project's estimates.

- Our inputs: accelerometer in the gravity convention (``G = C_nb^T [0, 0, g]`` at rest), magnetometer
  in nT, gyro in rad/s, all in the tool frame. The peers take the specific force (``-G``), and
  their own sensor frame is the tool frame itself (no axis remap).
- Their outputs: a quaternion rotating sensor vectors into their earth frame, referred to magnetic
  north (the horizontal part of the measured field). ``vqf``'s earth frame is ENU (z up), turned
  into NED here with :data:`Q_NED_ENU`; ``imufusion`` is run in its own NED convention.
- The estimate: ``q_nb`` turned about the NED z axis by the declination where one is known (the
  azimuth is then true, as the project's filters do), the survey angles from it, the filtered
  accelerometer ``C_nb^T [0, 0, g]`` (eq. 12), and the survey's quality flags.

Sigmas: the peers keep no covariance (no error model, ``has_sigma = False``, as ``raw`` and
``lowpass``): their inclination, azimuth and toolface sigmas are NaN on every sample, their output
meta says ``sigma: 'none'`` and output files leave the sigma columns out. What is not known is said
by the flags: ``SETTLING`` before the first finite accelerometer sample (and during a peer's own
start-up), ``NO_MAGNETOMETER`` without a magnetometer, where the azimuth is the placeholder 0 (the
quaternion's too: the peer's 6D quaternion turned about NED z to azimuth 0; inclination and
toolface are the peer's).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from rssbench.errors import InputError
from rssbench.filter.geometry.attitude import (
    gravity_body,
    quat_multiply,
    quat_normalize,
    quat_to_survey,
    turn_angle,
)
from rssbench.filter.interface.base import AttitudeEstimate, AttitudeStream, FilterConfig
from rssbench.sim.stream import GAP_FACTOR, Quality

Array = NDArray[np.float64]

#: ``q`` rotating ENU vectors into NED (x and y swapped, z negated): a half turn about (1, 1, 0)/sqrt(2)
Q_NED_ENU = np.array([0.0, np.sqrt(0.5), np.sqrt(0.5), 0.0])

#: the gyro columns, named in the refusal of a peer that cannot run without them
GYRO_COLUMNS = "wx_rps, wy_rps, wz_rps"

#: nT per microtesla
NT_PER_UT = 1000.0


def ned_from_enu(q_enu_b: Array) -> Array:
    """``q_nb`` (tool to NED) of a quaternion rotating tool vectors into ENU: ``Q_NED_ENU ⊗ q``."""
    return quat_multiply(Q_NED_ENU, q_enu_b)


def require_gyro(name: str, has_gyro: bool) -> None:
    """The refusal of a peer that integrates a gyro, on a stream or frame without one."""
    if not has_gyro:
        raise InputError(
            f"filter {name}: the stream has no gyro (columns {GYRO_COLUMNS}), expected one: "
            f"{name} integrates the angular rate and cannot run without it"
        )


class GyroHold:
    """rss-ukf's rule for a missing gyro reading (``RssUKF._rate``), so that the peers are
    compared on the same footing: a sample without a finite gyro reading within ``GAP_FACTOR``
    sample intervals of the last finite one takes that reading, held (a gyro read at a lower
    rate than the accelerometer, NaN between; a dropped frame). Without it a peer turned the
    attitude by nothing over each such sample: with the gyro on every second sample of the
    foreign baseline (120 r/min), the inclination was 34.6 deg off (VQF) and 32.7 deg (Fusion),
    measured before the hold (``benchmarks/sensor_timing.py``'s streams). The sample stays
    flagged ``MISSING``. The last reading carries over from one :meth:`fill` to the next (a
    stream read in chunks). One live reading costs about 3 us here (a peer's step: 100-180 us)."""

    def __init__(self, dt_s: float) -> None:
        self.gap_s = GAP_FACTOR * float(dt_s)
        self.reset()

    def reset(self) -> None:
        self._last: NDArray[np.float64] | None = None
        self._last_t = 0.0

    def fill(self, t_s: Array, gyro: Array) -> NDArray[np.float64]:
        """``gyro`` (``(n, 3)``, or one reading ``(3,)``) with its short gaps filled; rows left
        NaN where none applies."""
        if np.ndim(gyro) == 1:  # one live reading: no arrays built (a peer's step)
            w0, w1, w2 = (float(x) for x in gyro)
            if math.isfinite(w0) and math.isfinite(w1) and math.isfinite(w2):
                self._last, self._last_t = np.array([w0, w1, w2]), float(t_s)
                return self._last.copy()
            since = float(t_s) - self._last_t
            if self._last is not None and 0.0 < since <= self.gap_s:
                return self._last.copy()
            return np.array([w0, w1, w2])
        t = np.atleast_1d(np.asarray(t_s, dtype=np.float64))
        g = np.array(np.atleast_2d(gyro), dtype=np.float64)
        ok = np.all(np.isfinite(g), axis=1)
        n = g.shape[0]
        src = np.maximum.accumulate(np.where(ok, np.arange(n), -1)) if n else np.zeros(0, dtype=int)
        here = src >= 0
        held_t = np.where(here, t[np.maximum(src, 0)], self._last_t if self._last is not None else np.nan)
        since = t - held_t
        fill = ~ok & (since > 0.0) & (since <= self.gap_s)
        if fill.any():
            prev = np.full(3, np.nan) if self._last is None else self._last
            g[fill] = np.where(here[fill, None], g[np.maximum(src[fill], 0)], prev)
        if ok.any():
            k = int(np.flatnonzero(ok)[-1])
            self._last, self._last_t = g[k].copy(), float(t[k])
        return g if np.ndim(gyro) == 2 else g[0]


def finite_rows(v: Array | None) -> NDArray[np.bool_] | bool:
    """Rows of ``v`` (``(..., 3)``) that are all finite (True everywhere for a missing channel)."""
    if v is None:
        return True
    return np.all(np.isfinite(v), axis=-1)


def peer_columns(
    q_mag: Array,
    config: FilterConfig,
    *,
    has_mag: bool,
    quality: NDArray[np.uint16],
    settling: NDArray[np.bool_],
) -> tuple[Array, ...]:
    """The estimate columns of peer quaternions ``q_mag`` (``(N, 4)``, tool to NED, magnetic north).

    ``quality`` carries the input flags (``MISSING``, ``GAP``, ``MAG_DISTURBED``); the survey's
    flags are added here. Element-wise over the rows, so that one row (``step``) gives exactly the
    numbers of the whole stream (``run``). Returns ``q_nb, inc, azi, tf, inc_sigma, azi_sigma,
    tf_sigma, accel_filt, quality``.
    """
    c = config
    dec = 0.0 if c.declination_rad is None else float(c.declination_rad)
    q = np.asarray(q_mag, dtype=np.float64)
    if not has_mag:
        # Azimuth unknown: the placeholder 0, the quaternion turned about NED z to match it.
        a0, _, _ = quat_to_survey(q)
        dec = -a0
    half = 0.5 * np.broadcast_to(dec, q.shape[:-1])
    zero = np.zeros_like(half)
    q_dec = np.stack([np.cos(half), zero, zero, np.sin(half)], axis=-1)
    q = quat_normalize(quat_multiply(q_dec, q))
    azi, inc, gtf = quat_to_survey(q)
    if not has_mag:
        azi = np.zeros_like(inc)
        dec = 0.0
    flags = np.asarray(quality, dtype=np.uint16).copy()
    near_vertical = inc < c.vertical_threshold_rad
    # Near vertical the gravity toolface is undefined: report the toolface from north, A + T.
    tf = np.where(near_vertical, turn_angle(azi + gtf), gtf)
    flags |= np.where(near_vertical, Quality.NEAR_VERTICAL | Quality.AZIMUTH_ILL_CONDITIONED, 0).astype(
        np.uint16
    )
    ew = np.abs(np.sin(inc) * np.sin(azi - dec)) >= c.east_west_threshold
    flags |= np.where(ew, Quality.AZIMUTH_ILL_CONDITIONED, 0).astype(np.uint16)
    flags |= np.where(settling, Quality.SETTLING, 0).astype(np.uint16)
    if not has_mag:
        flags |= np.uint16(Quality.NO_MAGNETOMETER)
    nan = np.full(inc.shape, np.nan)
    return q, inc, azi, tf, nan, nan.copy(), nan.copy(), gravity_body(q, c.g_mps2), flags


def estimate_of(t_s: float, cols: tuple[Array, ...]) -> AttitudeEstimate:
    """Row 0 of :func:`peer_columns` as an :class:`AttitudeEstimate`."""
    q, inc, azi, tf, si, sa, st, g, flags = cols
    return AttitudeEstimate(
        float(t_s), q[0], float(inc[0]), float(azi[0]), float(tf[0]), float(si[0]), float(sa[0]),
        float(st[0]), g[0], int(flags[0]),
    )  # fmt: skip


def output_meta(name: str, north: str) -> dict[str, str]:
    """The meta of a peer's :class:`AttitudeStream`: its name, its north, and no sigmas."""
    return {"filter": name, "north": north, "sigma": "none"}


def stream_of(t_s: Array, cols: tuple[Array, ...], meta: dict) -> AttitudeStream:
    """:func:`peer_columns` of a whole stream as an :class:`AttitudeStream`."""
    q, inc, azi, tf, si, sa, st, g, flags = cols
    return AttitudeStream(
        t_s=np.array(t_s, dtype=np.float64), q_nb=q, inc_rad=inc, azi_rad=azi, tf_rad=tf,
        inc_sigma_rad=si, azi_sigma_rad=sa, tf_sigma_rad=st, accel_filt_mps2=g,
        quality=flags.astype(np.uint16), meta=meta,
    )  # fmt: skip


def held_estimate(last: AttitudeEstimate | None, t_s: float) -> AttitudeEstimate:
    """A sample whose time does not advance (a live source's repeat): not used; the last estimate
    at ``t_s`` flagged ``GAP | MISSING``, or, before any, a finite placeholder flagged ``SETTLING``."""
    flags = Quality.GAP | Quality.MISSING
    if last is None:
        nan = float("nan")
        return AttitudeEstimate(
            t_s, np.array([1.0, 0.0, 0.0, 0.0]), 0.0, 0.0, 0.0, nan, nan, nan, np.zeros(3),
            int(flags | Quality.SETTLING),
        )  # fmt: skip
    e = last
    return AttitudeEstimate(
        t_s, e.q_nb.copy(), e.inc_rad, e.azi_rad, e.tf_rad, e.inc_sigma_rad, e.azi_sigma_rad,
        e.tf_sigma_rad, e.accel_filt_mps2.copy(), int(flags | (e.quality & ~Quality.MISSING)),
    )  # fmt: skip
