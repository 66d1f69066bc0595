"""``raw``: the survey equations on every sample, no filtering (what the sensors say)."""

from __future__ import annotations

import numpy as np

from rssbench.filter.geometry.attitude import survey_to_quat
from rssbench.filter.geometry.survey import survey
from rssbench.filter.interface.base import AttitudeEstimate, AttitudeFilter, AttitudeStream
from rssbench.sim.stream import Quality, SensorFrame, SensorStream


class RawSurvey(AttitudeFilter):
    """Survey math on each sample; non-finite samples give NaN angles flagged ``MISSING``.

    No error model: the sigmas are NaN and output files have no sigma columns (``has_sigma``).
    Without a magnetometer the azimuth cannot be known: every sample is flagged
    ``NO_MAGNETOMETER`` and its azimuth is the placeholder 0 (finite; the quaternion uses the same).
    """

    name = "raw"
    summary = "survey equations on every sample (no filtering)"
    has_sigma = False

    def _reset(self) -> None:  # stateless
        pass

    def _survey(self, accel: np.ndarray, mag: np.ndarray | None):
        c = self.config
        return survey(
            accel,
            mag,
            declination_rad=c.declination_rad,
            vertical_threshold_rad=c.vertical_threshold_rad,
            east_west_threshold=c.east_west_threshold,
        )

    def _step(self, frame: SensorFrame) -> AttitudeEstimate:
        accel = frame.accel_mps2[None, :]
        mag = None if frame.mag_nT is None else frame.mag_nT[None, :]
        out = self._columns(accel, mag)
        return AttitudeEstimate(
            frame.t_s,
            out[0][0],
            float(out[1][0]),
            float(out[2][0]),
            float(out[3][0]),
            np.nan,
            np.nan,
            np.nan,
            frame.accel_mps2.copy(),
            int(out[4][0]),
        )

    def _columns(self, accel: np.ndarray, mag: np.ndarray | None):
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):  # NaN rows: flagged
            s = self._survey(accel, mag)
        missing = ~np.all(np.isfinite(accel), axis=-1)
        if mag is not None:
            missing |= ~np.all(np.isfinite(mag), axis=-1)
        azi = np.where(np.isfinite(s.azi_rad), s.azi_rad, 0.0)
        q = survey_to_quat(azi, s.inc_rad, s.gtf_rad)
        quality = s.quality | np.where(missing, Quality.MISSING, 0).astype(np.uint16)
        if mag is None:  # azimuth unknown: the placeholder 0 where the sample has an attitude at all
            return q, s.inc_rad, np.where(np.isnan(s.inc_rad), np.nan, 0.0), s.tf_rad, quality
        return q, s.inc_rad, s.azi_rad, s.tf_rad, quality

    def _run(self, stream: SensorStream) -> AttitudeStream:
        """Vectorised over the stream; equal to repeated :meth:`step` (same element-wise math)."""
        out = AttitudeStream.allocate(len(stream), self.output_meta())
        q, inc, azi, tf, quality = self._columns(stream.accel_mps2, stream.mag_nT)
        out.t_s[:] = stream.t_s
        out.q_nb[:] = q
        out.inc_rad[:], out.azi_rad[:], out.tf_rad[:] = inc, azi, tf
        out.accel_filt_mps2[:] = stream.accel_mps2
        out.quality[:] = quality
        return out
