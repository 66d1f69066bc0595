"""``imufusion``: the peer baseline x-io Technologies' Fusion AHRS (S. Madgwick's revised
complementary filter), through the PyPI package ``imufusion`` (its C core, single precision).

Settings: Fusion's NED convention (set as an attribute: the 1.3.3 constructor drops it), so its
quaternion rotates tool vectors into NED directly; gain 0.5, acceleration and magnetic rejection
10 deg, rejection timeout 5 s (the settings of Fusion's own "advanced" example); gyroscope range
from the stream's ``gyro_range_rps`` where known (per axis: the smallest axis'; else off); its
gyroscope ``Bias`` (offset) estimator in front, as in that example. Option keys
(``FilterConfig.options``):
``imufusion_gain``, ``imufusion_acceleration_rejection_deg``, ``imufusion_magnetic_rejection_deg``,
``imufusion_rejection_timeout_s``, ``imufusion_bias``.

Units at its edge (see :mod:`rssbench.filter.peers.common`): gyro in deg/s, accelerometer as
specific force in g (``-G / g``), magnetometer in microtesla ("any calibrated unit": Fusion uses
only its direction). Each sample's period is its own time step (``set_sample_period``), so a gap
is integrated over its length (and flagged ``GAP`` by the filters' guard).

- No gyro: refused with an :class:`InputError` naming the missing columns (Fusion without a gyro
  is a complementary filter holding a zero rate, useless on a rotating tool).
- No magnetometer: Fusion's ``update_no_magnetometer`` (inclination and toolface), every sample
  flagged ``NO_MAGNETOMETER``, the azimuth the placeholder 0.
- A non-finite sample: that sensor enters as zeros, which Fusion skips for the accelerometer and
  magnetometer; a missing gyro sample within ``GAP_FACTOR`` intervals of the last reading takes
  that reading, held, as rss-ukf does (:class:`~rssbench.filter.peers.common.GyroHold`), after
  longer it is a zero rate (the attitude held but for the feedback); flagged ``MISSING``. Time
  that does not advance is not used; the last estimate is held.
- Flags from Fusion's own state: ``SETTLING`` during its 3 s start-up gain ramp, ``GATED`` where it
  rejects the accelerometer, ``MAG_DISTURBED`` where it rejects the magnetometer.
- Sigmas: no error model (NaN, ``has_sigma`` False), see :mod:`rssbench.filter.peers.common`.

A property of Fusion's algorithm, measured and kept (the peer reports Fusion's output as it is):
its feedback compares sample k's accelerometer and magnetometer with the quaternion from before
that sample's gyro step, so at a steady rate its output after sample k is the attitude at
``t_k + dt``, a lead of ``|w| dt`` (7 deg of toolface at 120 r/min and 100 Hz; a spin about the
tool axis leaves inclination and azimuth unchanged by it).

There is no batch call: ``run`` is the loop of the per-sample update that ``step`` makes, and one
vectorised conversion of the quaternions (element-wise, so ``run`` equals repeated ``step`` exactly).
"""

from __future__ import annotations

import imufusion
import numpy as np

from rssbench.filter.interface.base import AttitudeEstimate, AttitudeFilter, AttitudeStream, FilterConfig
from rssbench.filter.interface.guard import axis_full_scale
from rssbench.filter.peers.common import (
    NT_PER_UT,
    GyroHold,
    estimate_of,
    finite_rows,
    held_estimate,
    output_meta,
    peer_columns,
    require_gyro,
    stream_of,
)
from rssbench.sim.stream import Quality, SensorFrame, SensorStream

RAD_TO_DEG = 180.0 / np.pi


class ImufusionPeer(AttitudeFilter):
    """Fusion AHRS behind the project's filter interface; see the module docstring."""

    name = "imufusion"
    summary = "peer baseline: Fusion AHRS (x-io, PyPI imufusion), gyro + accel + mag, no covariance"
    has_sigma = False  # no error model: NaN sigmas, no sigma columns in files
    channels = ("accel", "mag", "gyro")

    def __init__(self, config: FilterConfig) -> None:
        super().__init__(config)
        o = config.options
        rate = 1.0 / float(config.dt_s)
        # Fusion's one gyroscope range: the smallest axis' (per-axis full scales: the guard makes a
        # reading at its own axis' full scale NaN before Fusion sees it)
        axes = axis_full_scale(o.get("gyro_range_rps"), "gyro_range_rps")
        gyro_range = float(np.min(axes)) if axes is not None and np.isfinite(np.min(axes)) else 0.0
        self._settings = dict(
            sample_rate=rate,
            gain=float(o.get("imufusion_gain", 0.5)),
            gyroscope_range=float(gyro_range) * RAD_TO_DEG if gyro_range else 0.0,
            acceleration_rejection=float(o.get("imufusion_acceleration_rejection_deg", 10.0)),
            magnetic_rejection=float(o.get("imufusion_magnetic_rejection_deg", 10.0)),
            rejection_timeout=float(o.get("imufusion_rejection_timeout_s", 5.0)),
        )
        self.use_bias = bool(o.get("imufusion_bias", True))
        self._rate = rate
        self.reset()

    def _reset(self) -> None:
        settings = imufusion.AhrsSettings(**self._settings)
        # imufusion 1.3.3's AhrsSettings constructor ignores its convention argument (measured: it
        # stays NWU); the attribute takes it.
        settings.convention = imufusion.CONVENTION_NED
        if settings.convention != imufusion.CONVENTION_NED:
            raise RuntimeError("imufusion: could not set the NED convention")
        self._ahrs = imufusion.Ahrs()
        self._ahrs.set_settings(settings)
        self._bias = imufusion.Bias()
        self._bias.set_settings(imufusion.BiasSettings(sample_rate=self._rate))
        self._hold = GyroHold(self.config.dt_s)
        self._t_prev: float | None = None
        self._seen_accel = False
        self._last: AttitudeEstimate | None = None

    def _advance(
        self, t_s: float, gyro: np.ndarray, accel: np.ndarray, mag: np.ndarray | None
    ) -> tuple[np.ndarray, int, bool]:
        """One Fusion update: its quaternion (float64), the input flags, and whether it is settling."""
        a = self._ahrs
        quality = 0
        dt = float(self.config.dt_s) if self._t_prev is None else t_s - self._t_prev
        self._t_prev = t_s
        a.set_sample_period(dt)
        zero = np.zeros(3)
        if not finite_rows(gyro):
            quality |= Quality.MISSING
        gyro = self._hold.fill(t_s, gyro)  # a short gap: the last reading held
        if finite_rows(gyro):
            w = np.asarray(gyro, dtype=np.float64) * RAD_TO_DEG
            if self.use_bias:
                w = np.asarray(self._bias.update(w), dtype=np.float64)
        else:
            w = zero
        acc_ok = bool(finite_rows(accel))
        if acc_ok:
            f = -np.asarray(accel, dtype=np.float64) / self.config.g_mps2
            self._seen_accel = True
        else:
            f = zero
            quality |= Quality.MISSING
        if mag is None:
            a.update_no_magnetometer(w, f)
        else:
            mag_ok = bool(finite_rows(mag))
            b = np.asarray(mag, dtype=np.float64) / NT_PER_UT if mag_ok else zero
            quality |= 0 if mag_ok else Quality.MISSING
            a.update(w, f, b)
        states = a.get_internal_states()
        if acc_ok and states.accelerometer_ignored:
            quality |= Quality.GATED
        if mag is not None and mag_ok and states.magnetometer_ignored:
            quality |= Quality.MAG_DISTURBED
        settling = bool(a.get_flags().startup) or not self._seen_accel
        return np.asarray(a.get_quaternion(), dtype=np.float64), quality, settling

    # -- live ------------------------------------------------------------------------------------
    def _step(self, frame: SensorFrame) -> AttitudeEstimate:
        require_gyro(self.name, frame.gyro_rps is not None)
        if self._t_prev is not None and not frame.t_s > self._t_prev:
            return held_estimate(self._last, frame.t_s)
        q, quality, settling = self._advance(frame.t_s, frame.gyro_rps, frame.accel_mps2, frame.mag_nT)
        cols = peer_columns(
            q[None, :],
            self.config,
            has_mag=frame.mag_nT is not None,
            quality=np.array([quality], dtype=np.uint16),
            settling=np.array([settling]),
        )
        self._last = estimate_of(frame.t_s, cols)
        return self._last

    # -- offline ---------------------------------------------------------------------------------
    def _run(self, stream: SensorStream) -> AttitudeStream:
        """The per-sample updates of :meth:`step`, then one vectorised conversion (equal to step)."""
        require_gyro(self.name, stream.gyro_rps is not None)
        n = len(stream)
        q = np.empty((n, 4))
        quality = np.zeros(n, dtype=np.uint16)
        settling = np.zeros(n, dtype=bool)
        t, gyro, accel, mag = stream.t_s, stream.gyro_rps, stream.accel_mps2, stream.mag_nT
        for i in range(n):
            m = None if mag is None else mag[i]
            q[i], quality[i], settling[i] = self._advance(float(t[i]), gyro[i], accel[i], m)
        cols = peer_columns(q, self.config, has_mag=mag is not None, quality=quality, settling=settling)
        self._last = estimate_of(stream.t_s[-1], tuple(c[-1:] for c in cols)) if n else None
        return stream_of(stream.t_s, cols, output_meta(self.name, self.north))
