"""What every filter's input and output pass through: never a traceback from a value the stream
reader accepts, never a NaN angle, every sample that is not nominal flagged (issue 16).

The reader accepts any finite or non-finite number and any strictly increasing time. A filter
sees the stream only after :meth:`Guard.screen`, and its output leaves only after
:meth:`Guard.finish`:

**In** (per sample, vectorised over a stream or chunk):

- a reading beyond any sensor's range (:data:`PHYSICAL_LIMITS`: 2,000 g, 10^7 nT, 1,000 rad/s)
  is physically impossible: that channel of that sample becomes non-finite (not used) and the
  sample is flagged ``SATURATED``;
- a magnetometer reading under :data:`MIN_FIELD_NT` (the earth's field is 22,000 nT or more
  everywhere: a dead sensor) is not used, flagged ``MAG_DISTURBED``;
- a non-finite value in a channel the filter uses (:attr:`AttitudeFilter.channels`) is flagged
  ``MISSING``;
- more than ``GAP_FACTOR`` nominal intervals since the previous sample is flagged ``GAP``; more
  than :data:`RESTART_GAP_S` (no propagation bridges an hour of pumps off, and a time of 1e300
  overflows any covariance) restarts the filter from its initial state at that sample.

**Out**: an angle that is still not finite (no valid sample yet, or every channel of a sample
missing in a filter without a prediction) becomes the last finite estimate (flagged ``MISSING``),
or before any, the placeholder 0 with the quaternion of (0, 0, 0), flagged ``SETTLING``, its
sigmas pi (know nothing) in a filter that reports sigmas. An azimuth that alone is not finite (no
magnetometer) becomes the placeholder 0, flagged ``NO_MAGNETOMETER``, sigma pi.

``rss-ukf`` and ``rss-rts`` check the physical limits, the dead magnetometer and the restart
themselves, inside the kernel (``screens_itself``): for them the guard only flags gaps and holds.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from rssbench.errors import InputError
from rssbench.sim.stream import GAP_FACTOR, RANGE_KEYS, Quality, SensorFrame, SensorStream

if TYPE_CHECKING:
    from rssbench.filter.interface.base import AttitudeEstimate

Array = NDArray[np.float64]

#: beyond these no sensor reads (2,000 g; 10^7 nT, 200 times the earth's field; 1,000 rad/s,
#: 9,500 r/min): a value past them is not a measurement but a corrupt one
PHYSICAL_LIMITS = {"accel": 2000.0 * 9.80665, "mag": 1.0e7, "gyro": 1.0e3}
#: a magnetometer reading weaker than this is a dead sensor (the earth's field is 22,000 nT or
#: more everywhere): the magnetometer is not used on that sample
MIN_FIELD_NT = 1000.0
#: an accelerometer reading weaker than this is a dead or unpowered sensor, or a logger's
#: placeholder (gravity is 9.78-9.83 m/s^2 everywhere, and a body that stays in its hole reads it
#: on average): ``rss-ukf`` does not use that sample (flagged missing)
MIN_ACCEL_MPS2 = 0.05
#: a gap longer than this restarts a filter: no propagation bridges it (and a time of 1e300
#: would overflow any covariance)
RESTART_GAP_S = 60.0

_CHANNEL = {"accel": "accel_mps2", "mag": "mag_nT", "gyro": "gyro_rps"}
# RANGE_KEYS (imported: rssbench.sim.stream's): the configuration's (stream meta's) full-scale
# keys; a reading at or beyond one is saturated; each is one number (every axis) or three (x, y, z
# in tool axes: axis_full_scale)

#: the one margin of every range check: a reading at ``(1 - RANGE_MARGIN)`` of its full scale or
#: beyond is saturated (a full scale given as the decoded raw limit is met to round-off)
RANGE_MARGIN = 1e-9


def axis_full_scale(value: Any, key: str = "full scale") -> Array | None:
    """The per-axis full scale a range key's ``value`` states, ``(3,)`` in its axes, or None
    where it states none (None, 0).

    One number is every axis' full scale; three are the x, y and z axes' (an axis at 0 or
    non-finite: unknown there, ``inf``). Anything else is an
    :class:`~rssbench.errors.InputError` naming ``key`` (the readers check their input first,
    :func:`rssbench.sim.stream.range_expected`)."""
    if value is None:
        return None
    try:
        v = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        v = np.empty(0)
    if v.ndim == 0:
        return None if not v else np.full(3, float(v))  # (NaN: truthy, as before)
    if v.shape != (3,):
        raise InputError(f"filter option {key}: {value!r}, expected a number or 3 numbers (x, y, z)")
    if not np.any(v):
        return None
    return np.where(np.isfinite(v) & (v != 0.0), v, np.inf)


def full_scales(options: dict) -> dict[str, Array]:
    r"""Each sensor's full scale the configuration states (``*_range_*``, SI), per axis (x, y, z,
    tool axes; one number given: every axis), where it is given and positive: a reading at it
    (to :data:`RANGE_MARGIN`) or beyond on any axis is saturated, as ``rss-ukf`` judges it.

    Returns
    -------
    dict
        Sensor (``"accel"``, ``"mag"``, ``"gyro"``) -> ``(3,)`` limits
        :math:`L_i = r_i (1 - 10^{-9})`, :math:`r_i` the axis' full scale (``inf``: unknown); a
        reading :math:`v` is saturated where :math:`|v_i| \ge L_i` for some axis :math:`i`."""
    out = {}
    for key, name in RANGE_KEYS.items():
        value = axis_full_scale(options.get(name), name)
        if value is not None:
            out[key] = value * (1.0 - RANGE_MARGIN)
    return out


_NO_RANGE = (math.inf, math.inf, math.inf)
_PLACEHOLDER_Q = np.array([1.0, 0.0, 0.0, 0.0])  # the quaternion of inclination, azimuth, toolface 0


class Guard:
    """The screen and finish of one filter instance; carries the previous sample's time and the
    last finite estimate from call to call (a stream, its chunks, or live frames).

    Parameters
    ----------
    dt_s : the nominal sample interval (gaps are ``GAP_FACTOR`` of it).
    channels : the channels the filter uses (``"accel"``, ``"mag"``, ``"gyro"``).
    screens_itself : the filter applies the physical limits, the dead-magnetometer check and the
        restart itself (``rss-ukf``): the guard leaves those to it.
    has_sigma : the filter reports sigmas (the placeholder's are then pi).
    ranges : the sensors' full scales (:func:`full_scales` of the configuration), per axis (a
        number: every axis): a reading at or beyond its axis' one is saturated too (a HIL tool's
        DBC limit, a stream meta's range), for the filters that do not screen themselves.
    """

    def __init__(
        self, dt_s: float, channels: tuple[str, ...], screens_itself: bool, has_sigma: bool,
        ranges: dict[str, Array | float] | None = None,
    ) -> None:  # fmt: skip
        #: sensor -> ``(3,)`` per-axis limits (a number given: every axis)
        self.ranges = {
            k: np.broadcast_to(np.asarray(v, dtype=np.float64), (3,)) for k, v in (ranges or {}).items()
        }
        self._full = {k: tuple(v.tolist()) for k, v in self.ranges.items()}  # the live path's floats
        self.gap_s = GAP_FACTOR * dt_s
        self.channels = channels
        self.screens_itself = screens_itself
        self.has_sigma = has_sigma
        self._held = np.zeros(8)  # q (4), inc, azi, tf, and whether one is held
        self.reset()

    def reset(self) -> None:
        """Forget the previous time and the held estimate."""
        self.last_t: float | None = None
        self._held[:] = 0.0

    # --- in --------------------------------------------------------------------------------

    def screen(self, stream: SensorStream) -> tuple[SensorStream, NDArray[np.uint16], list[int]]:
        """``(stream, flags, restarts)``: the stream with impossible readings made non-finite (a
        copy of each channel that has any), the flags of each sample, and the indices where the
        filter must restart (a gap beyond :data:`RESTART_GAP_S` before them)."""
        n = len(stream)
        flags = np.zeros(n, dtype=np.uint16)
        if n == 0:
            return stream, flags, []
        changed = {}
        if not self.screens_itself:
            for key, attr in _CHANNEL.items():
                x = getattr(stream, attr)
                if x is None:
                    continue
                over = np.any(np.abs(x) > PHYSICAL_LIMITS[key], axis=1)
                if key in self.ranges:
                    with np.errstate(invalid="ignore"):
                        over |= np.any(np.abs(x) >= self.ranges[key], axis=1)
                flags[over] |= np.uint16(Quality.SATURATED)
                unusable = over
                if key == "mag":
                    with np.errstate(over="ignore", invalid="ignore"):
                        dead = np.sqrt(np.einsum("ij,ij->i", x, x)) < MIN_FIELD_NT
                    flags[dead & ~over] |= np.uint16(Quality.MAG_DISTURBED)
                    unusable = over | dead
                if unusable.any():
                    x = x.copy()
                    x[unusable] = np.nan
                    changed[attr] = x
        for key in self.channels:
            x = changed.get(_CHANNEL[key], getattr(stream, _CHANNEL[key]))
            if x is not None:
                flags[~np.all(np.isfinite(x), axis=1)] |= np.uint16(Quality.MISSING)
        dt = np.diff(stream.t_s, prepend=stream.t_s[0] if self.last_t is None else self.last_t)
        flags[dt > self.gap_s] |= np.uint16(Quality.GAP)
        restarts = [] if self.screens_itself else np.flatnonzero(dt > RESTART_GAP_S).tolist()
        self.last_t = float(stream.t_s[-1])
        return (replace(stream, **changed) if changed else stream), flags, restarts

    def screen_frame(self, frame: SensorFrame) -> tuple[SensorFrame, int, bool]:
        """:meth:`screen` of one live frame, the same rules in scalar arithmetic (a few
        microseconds: the live path): ``(frame, flags, restart)``."""
        flags, changed = 0, {}
        for key, attr in _CHANNEL.items():
            x = getattr(frame, attr)
            if x is None:
                continue
            a, b, c = x.tolist()
            unusable = False
            if not self.screens_itself:
                lim = PHYSICAL_LIMITS[key]
                fa, fb, fc = self._full.get(key, _NO_RANGE)
                over = abs(a) > lim or abs(b) > lim or abs(c) > lim
                if over or abs(a) >= fa or abs(b) >= fb or abs(c) >= fc:  # (NaN: neither)
                    flags |= Quality.SATURATED
                    unusable = True
                elif key == "mag" and math.sqrt(a * a + b * b + c * c) < MIN_FIELD_NT:
                    flags |= Quality.MAG_DISTURBED
                    unusable = True
                if unusable:
                    changed[attr] = np.full(3, np.nan)
            finite = math.isfinite(a) and math.isfinite(b) and math.isfinite(c)
            if key in self.channels and (unusable or not finite):
                flags |= Quality.MISSING
        dt = 0.0 if self.last_t is None else frame.t_s - self.last_t
        if dt > self.gap_s:
            flags |= Quality.GAP
        self.last_t = frame.t_s
        restart = not self.screens_itself and dt > RESTART_GAP_S
        return (replace(frame, **changed) if changed else frame), int(flags), restart

    # --- out -------------------------------------------------------------------------------

    def finish(
        self, q: Array, inc: Array, azi: Array, tf: Array, sigmas: tuple[Array, Array, Array], quality: Array,
        flags: NDArray[np.uint16],
    ) -> None:  # fmt: skip
        """In place, over one output batch (arrays or columns of the kernels' rows): the input
        ``flags`` joined to ``quality``, then no angle left non-finite (see the module)."""
        s_inc, s_azi, s_tf = sigmas
        quality[:] = quality.astype(np.uint16) | flags
        no_azi = ~np.isfinite(azi) & np.isfinite(inc)
        if no_azi.any():
            azi[no_azi] = 0.0
            s_azi[no_azi] = np.pi
            quality[no_azi] = quality[no_azi].astype(np.uint16) | np.uint16(Quality.NO_MAGNETOMETER)
        bad = ~(np.isfinite(inc) & np.isfinite(azi) & np.isfinite(tf) & np.all(np.isfinite(q), axis=1))
        if bad.any():
            n = inc.shape[0]
            last_good = np.maximum.accumulate(np.where(~bad, np.arange(n), -1))
            rows = np.flatnonzero(bad)
            src = last_good[rows]
            inside = src >= 0
            r_in, s_in = rows[inside], src[inside]
            q[r_in], inc[r_in], azi[r_in], tf[r_in] = q[s_in], inc[s_in], azi[s_in], tf[s_in]
            before = rows[~inside]
            if self._held[7]:  # the last finite estimate of an earlier batch
                q[before], inc[before] = self._held[:4], self._held[4]
                azi[before], tf[before] = self._held[5], self._held[6]
            else:  # nothing known yet: the placeholder
                q[before], inc[before], azi[before], tf[before] = _PLACEHOLDER_Q, 0.0, 0.0, 0.0
                quality[before] = quality[before].astype(np.uint16) | np.uint16(Quality.SETTLING)
                if self.has_sigma:
                    s_inc[before] = s_azi[before] = s_tf[before] = np.pi
            quality[rows] = quality[rows].astype(np.uint16) | np.uint16(Quality.MISSING)
        good = np.flatnonzero(~bad)
        if good.size:
            j = good[-1]
            self._held[:4], self._held[4:7], self._held[7] = q[j], (inc[j], azi[j], tf[j]), 1.0

    def finish_estimate(self, e: AttitudeEstimate, flags: int) -> AttitudeEstimate:
        """:meth:`finish` of one live estimate, in place: the scalar path where it is finite
        (the usual case), else the arrays' path."""
        q = e.q_nb
        q0, q1, q2, q3 = q.tolist()
        if math.isfinite(e.inc_rad + e.azi_rad + e.tf_rad + q0 + q1 + q2 + q3):
            self._held[:4] = q
            self._held[4], self._held[5], self._held[6], self._held[7] = e.inc_rad, e.azi_rad, e.tf_rad, 1.0
            # a copy where it changes: a filter may keep its estimate (the peers' held one)
            return replace(e, quality=int(e.quality) | flags) if flags else e
        e = replace(e, q_nb=q.copy())
        qa = np.array([q], dtype=np.float64)
        col = lambda v: np.array([v], dtype=np.float64)  # noqa: E731
        inc, azi, tf = col(e.inc_rad), col(e.azi_rad), col(e.tf_rad)
        sig = (col(e.inc_sigma_rad), col(e.azi_sigma_rad), col(e.tf_sigma_rad))
        quality = np.array([e.quality], dtype=np.uint16)
        self.finish(qa, inc, azi, tf, sig, quality, np.array([flags], dtype=np.uint16))
        e.q_nb, e.inc_rad, e.azi_rad, e.tf_rad = qa[0], float(inc[0]), float(azi[0]), float(tf[0])
        e.inc_sigma_rad, e.azi_sigma_rad, e.tf_sigma_rad = (float(v[0]) for v in sig)
        e.quality = int(quality[0])
        return e
