"""``vqf``: the peer baseline VQF (D. Laidig, T. Seel, "VQF: Highly accurate IMU orientation
estimation with bias estimation and magnetic disturbance rejection", Information Fusion 2023),
through the PyPI package ``vqf`` (its C++ core), with its default parameters.

VQF is the best public result on the BROAD real-data benchmark; here it is a peer to measure the
project's filters against, on data the project did not make. Conversions (see
:mod:`rssbench.filter.peers.common`): the accelerometer goes in as specific force (``-G``, m/s^2),
the magnetometer in microtesla (VQF takes any consistent unit; microtesla is what its own data
use), the gyro in rad/s; VQF's 9D quaternion rotates tool vectors into an ENU frame whose y axis
is magnetic north, and is turned into NED (``Q_NED_ENU``), then to true north by the declination
where one is known.

- No gyro: VQF integrates the gyro and has no mode without it; the filter refuses such a stream
  with an :class:`InputError` that names the missing columns.
- No magnetometer: VQF's 6D quaternion (inclination and toolface), every sample flagged
  ``NO_MAGNETOMETER``, the azimuth the placeholder 0.
- A non-finite sample: that sensor's update is skipped (VQF's own "ignore" for the accelerometer
  and the magnetometer; a missing gyro sample within ``GAP_FACTOR`` intervals of the last reading
  takes that reading, held, as rss-ukf does (:class:`~rssbench.filter.peers.common.GyroHold`),
  after longer it rotates nothing), the estimate carries on from the others and the sample is
  flagged ``MISSING``. A time step over ``GAP_FACTOR`` intervals is
  flagged ``GAP`` by the guard every filter has (VQF assumes a fixed sample time, the config's
  ``dt_s``); time that does not advance (a live source's repeat) is not used at all and the last
  estimate is held.
- ``MAG_DISTURBED`` where VQF's magnetic disturbance detection says so.
- Sigmas: no error model (NaN, ``has_sigma`` False), see :mod:`rssbench.filter.peers.common`.

``run`` feeds the stream to VQF's ``updateBatch`` (one C++ loop), split around the samples whose
gyro is missing; ``updateBatch`` is the C++ loop over the same per-sample updates that ``step``
calls, so ``run`` equals repeated ``step`` exactly (tested). VQF parameters may be given as
``FilterConfig.options["vqf_params"]`` (a dict of VQF's keyword arguments, e.g. ``tauAcc``).
"""

from __future__ import annotations

import numpy as np
from vqf import VQF

from rssbench.filter.interface.base import AttitudeEstimate, AttitudeFilter, AttitudeStream, FilterConfig
from rssbench.filter.peers.common import (
    NT_PER_UT,
    GyroHold,
    estimate_of,
    finite_rows,
    held_estimate,
    ned_from_enu,
    output_meta,
    peer_columns,
    require_gyro,
    stream_of,
)
from rssbench.sim.stream import Quality, SensorFrame, SensorStream


class VqfPeer(AttitudeFilter):
    """VQF behind the project's filter interface; see the module docstring."""

    name = "vqf"
    summary = "peer baseline: VQF (Laidig & Seel 2023, PyPI vqf), gyro + accel + mag, no covariance"
    has_sigma = False  # no error model: NaN sigmas, no sigma columns in files
    channels = ("accel", "mag", "gyro")

    def __init__(self, config: FilterConfig) -> None:
        super().__init__(config)
        self.vqf_params = dict(config.options.get("vqf_params", {}))
        self.reset()

    def _reset(self) -> None:
        self._vqf = VQF(float(self.config.dt_s), **self.vqf_params)
        self._hold = GyroHold(self.config.dt_s)
        self._t_prev: float | None = None
        self._seen_accel = False
        self._last: AttitudeEstimate | None = None

    # -- live ------------------------------------------------------------------------------------
    def _step(self, frame: SensorFrame) -> AttitudeEstimate:
        require_gyro(self.name, frame.gyro_rps is not None)
        if self._t_prev is not None and not frame.t_s > self._t_prev:
            return held_estimate(self._last, frame.t_s)
        quality = 0
        self._t_prev = frame.t_s
        v = self._vqf
        gyr = self._hold.fill(frame.t_s, frame.gyro_rps)  # a short gap: the last reading held
        acc = np.asarray(frame.accel_mps2, dtype=np.float64)
        if not finite_rows(frame.gyro_rps):
            quality |= Quality.MISSING
        if finite_rows(gyr):
            v.updateGyr(np.ascontiguousarray(gyr))
        if finite_rows(acc):
            v.updateAcc(np.ascontiguousarray(-acc))
            self._seen_accel = True
        else:
            quality |= Quality.MISSING
        has_mag = frame.mag_nT is not None
        if has_mag:
            mag = np.asarray(frame.mag_nT, dtype=np.float64)
            if finite_rows(mag):
                v.updateMag(np.ascontiguousarray(mag / NT_PER_UT))
            else:
                quality |= Quality.MISSING
            q = v.getQuat9D()
            if v.getMagDistDetected():
                quality |= Quality.MAG_DISTURBED
        else:
            q = v.getQuat6D()
        cols = peer_columns(
            ned_from_enu(np.asarray(q, dtype=np.float64)[None, :]),
            self.config,
            has_mag=has_mag,
            quality=np.array([quality], dtype=np.uint16),
            settling=np.array([not self._seen_accel]),
        )
        self._last = estimate_of(frame.t_s, cols)
        return self._last

    # -- offline ---------------------------------------------------------------------------------
    def _run(self, stream: SensorStream) -> AttitudeStream:
        """The stream through ``updateBatch``; exactly repeated :meth:`step` (see the module doc)."""
        require_gyro(self.name, stream.gyro_rps is not None)
        n = len(stream)
        gyr = np.ascontiguousarray(self._hold.fill(stream.t_s, stream.gyro_rps))  # short gaps held
        acc = np.ascontiguousarray(-stream.accel_mps2, dtype=np.float64)
        g_ok, a_ok = finite_rows(gyr), finite_rows(acc)
        acc[~a_ok] = 0.0  # VQF skips an all-zero accelerometer sample: what step does for NaN
        has_mag = stream.mag_nT is not None
        quality = np.where(finite_rows(stream.gyro_rps) & a_ok, 0, Quality.MISSING).astype(np.uint16)
        mag = None
        if has_mag:
            mag = np.ascontiguousarray(stream.mag_nT / NT_PER_UT, dtype=np.float64)
            m_ok = finite_rows(mag)
            mag[~m_ok] = 0.0  # likewise for the magnetometer
            quality |= np.where(m_ok, 0, Quality.MISSING).astype(np.uint16)
        key = "quat9D" if has_mag else "quat6D"
        q = np.empty((n, 4))
        dist = np.zeros(n, dtype=bool)
        v, start = self._vqf, 0
        for stop in [*np.flatnonzero(~g_ok).tolist(), n]:
            if stop > start:
                m = None if mag is None else mag[start:stop]
                res = v.updateBatch(gyr[start:stop], acc[start:stop], m)
                q[start:stop] = res[key]
                if has_mag:
                    dist[start:stop] = res["magDistDetected"]
            if stop < n:  # a sample without gyro: the accelerometer and magnetometer updates only
                v.updateAcc(acc[stop])
                if mag is not None:
                    v.updateMag(mag[stop])
                    dist[stop] = v.getMagDistDetected()
                q[stop] = v.getQuat9D() if has_mag else v.getQuat6D()
            start = stop + 1
        quality |= np.where(dist, Quality.MAG_DISTURBED, 0).astype(np.uint16)
        # settling until the first accelerometer sample, this call's or an earlier chunk's
        settling = ~(np.maximum.accumulate(a_ok) | self._seen_accel) if n else np.zeros(0, dtype=bool)
        cols = peer_columns(ned_from_enu(q), self.config, has_mag=has_mag, quality=quality, settling=settling)
        # Leave the live state where repeated step would: the next step continues the stream.
        self._t_prev = float(stream.t_s[-1]) if n else None
        self._seen_accel = self._seen_accel or bool(a_ok.any())
        self._last = estimate_of(stream.t_s[-1], tuple(c[-1:] for c in cols)) if n else None
        return stream_of(stream.t_s, cols, output_meta(self.name, self.north))
