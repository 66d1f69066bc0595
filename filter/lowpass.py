"""``lowpass``: the "hardware filter" of practice: a causal Butterworth low-pass on the
accelerometer and magnetometer (scipy.signal), then the survey equations on every sample."""

from __future__ import annotations

import numpy as np
from scipy import signal

from rssbench.filter.geometry.attitude import survey_to_quat
from rssbench.filter.geometry.survey import survey
from rssbench.filter.interface.base import AttitudeEstimate, AttitudeFilter, FilterConfig
from rssbench.sim.stream import Quality, SensorFrame

#: defaults: 2nd order at 0.5 Hz, below the mesh vibration (>= 1 Hz above 20 r/min)
DEFAULT_CUTOFF_HZ = 0.5
DEFAULT_ORDER = 2


class LowpassSurvey(AttitudeFilter):
    """Butterworth low-pass (``cutoff_hz``, ``order`` options) per axis, started in steady state
    on the first valid sample; a non-finite sample leaves the filter untouched and is flagged.

    No error model: the sigmas are NaN and output files have no sigma columns (``has_sigma``).
    Without a magnetometer the azimuth cannot be known: every sample is flagged
    ``NO_MAGNETOMETER`` and its azimuth is the placeholder 0 (finite; the quaternion uses the same).
    """

    name = "lowpass"
    summary = "Butterworth low-pass on accelerometer and magnetometer, then survey math"
    has_sigma = False

    def __init__(self, config: FilterConfig) -> None:
        super().__init__(config)
        cutoff = float(config.options.get("cutoff_hz", DEFAULT_CUTOFF_HZ))
        order = int(config.options.get("order", DEFAULT_ORDER))
        nyquist = 0.5 / config.dt_s
        self.sos = signal.butter(order, min(cutoff, 0.9 * nyquist), fs=1.0 / config.dt_s, output="sos")
        self._zi_unit = signal.sosfilt_zi(self.sos)  # (sections, 2) for a unit step
        self._zi = np.zeros((2, self.sos.shape[0], 2, 3))  # [accel, mag] x sections x 2 x axes
        self._last = np.full((2, 3), np.nan)
        self.reset()

    def _reset(self) -> None:
        self._started = False
        self._zi[:] = 0.0
        self._last[:] = np.nan

    def _step(self, frame: SensorFrame) -> AttitudeEstimate:
        accel = frame.accel_mps2
        mag = frame.mag_nT
        ok = bool(np.all(np.isfinite(accel))) and (mag is None or bool(np.all(np.isfinite(mag))))
        quality = 0
        if ok:
            x = np.stack([accel, mag if mag is not None else np.zeros(3)])
            if not self._started:
                self._zi[:] = self._zi_unit[None, :, :, None] * x[:, None, None, :]
                self._started = True
            for i in range(2):
                y, self._zi[i] = signal.sosfilt(self.sos, x[i][None, :], axis=0, zi=self._zi[i])
                self._last[i] = y[0]
        else:
            quality |= Quality.MISSING
        c = self.config
        g = self._last[0]
        b = self._last[1] if mag is not None else None
        s = survey(
            g,
            b,
            declination_rad=c.declination_rad,
            vertical_threshold_rad=c.vertical_threshold_rad,
            east_west_threshold=c.east_west_threshold,
        )
        inc = float(s.inc_rad)
        # Without a magnetometer the azimuth is unknown: the placeholder 0 (NaN before any sample).
        azi = float(s.azi_rad) if b is not None else (0.0 if inc == inc else np.nan)
        return AttitudeEstimate(
            frame.t_s,
            survey_to_quat(0.0 if b is None else azi, inc, float(s.gtf_rad)),
            inc,
            azi,
            float(s.tf_rad),
            np.nan,
            np.nan,
            np.nan,
            g.copy(),
            int(quality | int(s.quality)),
        )
