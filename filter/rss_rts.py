"""``rss-rts``: an offline forward-backward smoother of ``rss-ukf`` (two-filter form).

The forward pass is ``rss-ukf`` on the stream. The backward pass is the same filter on the
time-reversed stream: reversed time, negated gyro, negated earth rate and negated sensor delays
(the reading at ``t`` shows the attitude at ``t - delay``, which is ``tau + delay`` in reversed
time), so that it sees the same physics running backwards; it starts from the forward pass's
final state (covariance inflated) and self-calibration (the accelerometer bias, lever arm, hard
iron and measured noises, ``rssbench.filter.calibration``, none of which changes sign with time),
so it has no start-up transient and does not learn the sensors again. At each sample the two estimates
are fused on the attitude manifold,

    d = log(q_f^-1 ⊗ q_b),  K = P_f (P_f + P_b)^-1,  q_s = q_f ⊗ exp(K d),  P_s = (I - K) P_f,

where ``P_f``, ``P_b`` are the passes' 3x3 attitude-error covariances. Where the stream carries
the paper's noise model, its deterministic part is computed once and taken off the
accelerometer before both passes. For re-processing logged data: ``step`` is not available.
Without a magnetometer it follows rss-ukf's rule: flagged ``NO_MAGNETOMETER``, the azimuth the
free-running heading (finite), its sigma pi (180 deg); where only one pass has a heading (a
magnetometer that starts late: the backward pass carries its heading back), the fused heading
is that pass's (the other's is turned to it, ``HEADING_UNKNOWN_VAR`` added to its variance). The
backward pass starts from what the forward one learnt (the reference field where the stream has
no field model, and gravity), as a warm start does not align; where neither pass has an
attitude the output is rss-ukf's "know nothing" (angles 0, sigmas pi, flagged ``SETTLING``):
never NaN.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from rssbench.errors import InputError
from rssbench.filter.geometry.attitude import (
    quat_conjugate,
    quat_multiply,
    quat_normalize,
    quat_to_rotvec,
    quat_to_survey,
    rotate_to_body,
    rotvec_to_quat,
    turn_angle,
    wrap_pi,
)
from rssbench.filter.interface.base import AttitudeEstimate, AttitudeFilter, AttitudeStream, FilterConfig
from rssbench.filter.interface.guard import MIN_ACCEL_MPS2
from rssbench.filter.kernels.rows import O_QUAL
from rssbench.filter.kernels.rss import FastRssUKF
from rssbench.filter.unscented.sigma_points import MerweScaledSigmaPoints
from rssbench.sim.noise import ColoredNoise, NoiseParams
from rssbench.sim.stream import Quality, SensorFrame, SensorStream

#: the forward pass's final covariance, times this, starts the backward pass
BACKWARD_START_INFLATION = 4.0
#: added to a pass's heading variance (rad^2) where it has no heading and the other pass has one:
#: the fusion's gain on it is then 1 to 1e-10 (the other's heading, and its variance)
HEADING_UNKNOWN_VAR = 1.0e4


class RssRTS(AttitudeFilter):
    """Forward-backward smoother of rss-ukf; see the module docstring."""

    name = "rss-rts"
    channels = ("accel", "mag", "gyro")
    screens_itself = True  # its two rss-ukf passes do
    summary = "offline forward-backward smoother of rss-ukf (logged data)"
    #: the backward pass continues the forward pass's self-calibration (its accelerometer bias,
    #: lever arm, hard iron and measured noises: ``Calibration``); off, it learns them again
    #: from the priors (the ablation's "before", benchmarks/smoother.py)
    carry_calibration: bool = True

    def _reset(self) -> None:
        pass

    def _step(self, frame: SensorFrame) -> AttitudeEstimate:
        raise InputError("rss-rts is an offline smoother: it needs the whole stream (use run, not step)")

    def _run_into(self, stream: SensorStream, rows: np.ndarray) -> None:
        raise InputError("rss-rts is an offline smoother: it needs the whole stream (use run, not run_into)")

    def _pass(
        self, cfg: FilterConfig, stream: SensorStream, start: FastRssUKF | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, FastRssUKF]:
        """One pass of the compiled rss-ukf (its Python oracle where an option is not compiled):
        the attitude, its 3x3 error covariance and the quality flags after each sample."""
        f = FastRssUKF(cfg)
        if start is not None:
            # The backward pass starts where the forward one ended, its covariance inflated so
            # that the end is not counted twice.
            q, x, P = start.nominal
            # time reversed, the gyro bias changes sign, and so do the velocity (the third block,
            # by default: d(-v)/d(-t) = dv/dt, the same accelerometer drives it) and the
            # horizontal earth rate the tenth state is without a heading: x and P's rows and
            # columns (D x, D P D)
            d = np.ones(len(x))
            d[3:6] = -1.0
            if start._velocity:
                d[6:9] = -1.0
            if start.earth_free:
                d[9] = -1.0
            x, P = d * x, d[:, None] * P * d[None, :]
            start_p = BACKWARD_START_INFLATION * P
            # and with what it learnt of its sensors, none of which changes sign with time
            # (rssbench.filter.calibration)
            cal = start.calibration if self.carry_calibration else None
            f.start_from(q, x, start_p, start.earth_free, start.earth_direction, start.heading_known, cal)
        rows, q, p = f.run_recording(stream)
        return q, p, rows[:, O_QUAL].astype(np.uint16), f

    def _run(self, stream: SensorStream) -> AttitudeStream:
        cfg = self.config
        accel = stream.accel_mps2
        if cfg.options.get("use_noise_model") is True and stream.rpm is not None:
            model = ColoredNoise(NoiseParams(), cfg.dt_s)
            p_k = np.array(
                [model.step(float(t), float(r)).copy() for t, r in zip(stream.t_s, stream.rpm, strict=True)]
            )
            # a dead reading stays one (rss-ukf judges the reading, before the model is taken off)
            with np.errstate(invalid="ignore"):
                dead = np.sqrt(np.sum(accel * accel, axis=1)) < MIN_ACCEL_MPS2
            accel = np.where(dead[:, None], accel, accel - p_k)
        opts = {**cfg.options, "use_noise_model": False}
        fwd_cfg = replace(cfg, options=opts)
        fwd_stream = replace(stream, accel_mps2=accel)
        q_f, p_f, qual_f, fwd = self._pass(fwd_cfg, fwd_stream)
        rev = slice(None, None, -1)
        back_stream = SensorStream(
            t_s=-stream.t_s[rev],  # negated, exactly (t_end - t loses the digits of a large t)
            accel_mps2=accel[rev],
            mag_nT=None if stream.mag_nT is None else stream.mag_nT[rev],
            gyro_rps=None if stream.gyro_rps is None else -stream.gyro_rps[rev],
            rpm=None if stream.rpm is None else stream.rpm[rev],
            meta=stream.meta,
        )
        back_opts = {
            **opts,
            "sensor_delay_s": -float(opts.get("sensor_delay_s", 0.0)),
            "mag_delay_s": -float(opts.get("mag_delay_s", opts.get("sensor_delay_s", 0.0))),
            "gyro_delay_s": -float(opts.get("gyro_delay_s", 0.0)),
        }
        # What the forward pass learnt, the backward one starts from: the reference field (a
        # warm start does not align, so it would never learn one: no azimuth at all) and gravity.
        field, g = fwd.learnt
        if field is not None and "field_ned_nT" not in back_opts:
            back_opts["field_ned_nT"] = field.tolist()
            back_opts["field_learnt"] = True  # its priors a learnt field's (RssUKF: p0_field)
        back_cfg = replace(cfg, earth_rate_rps=-cfg.earth_rate_rps, options=back_opts)
        if fwd.initialised and np.isfinite(g) and g > 0.0:
            back_cfg = replace(back_cfg, g_mps2=g)
        q_b, p_b, qual_b, _ = self._pass(back_cfg, back_stream, start=fwd if fwd.initialised else None)
        q_b, p_b, qual_b = q_b[rev], p_b[rev], qual_b[rev]
        return self._fuse(stream, q_f, p_f, q_b, p_b, qual_f, qual_b)

    def _fuse(self, stream, q_f, p_f, q_b, p_b, qual_f, qual_b) -> AttitudeStream:
        c = self.config
        n = len(stream)
        q_f, p_f, q_b, p_b = q_f.copy(), p_f.copy(), q_b.copy(), p_b.copy()
        # One pass without a heading where the other has one (the magnetometer came late: the
        # forward pass has none before it, the backward pass, started from the forward pass's
        # end, carries it back there): that pass's heading is the other's and unknown to it.
        no_mag = np.uint16(Quality.NO_MAGNETOMETER)
        fin_f, fin_b = np.all(np.isfinite(q_f), axis=1), np.all(np.isfinite(q_b), axis=1)
        # a pass with no attitude there (not aligned yet) has no heading either
        nm_f, nm_b = ((qual_f & no_mag) != 0) | ~fin_f, ((qual_b & no_mag) != 0) | ~fin_b
        finite = fin_f & fin_b
        for one, q_x, p_x, q_o in ((nm_f & ~nm_b, q_f, p_f, q_b), (nm_b & ~nm_f, q_b, p_b, q_f)):
            idx = np.flatnonzero(one & finite)
            if idx.size:
                # the turn about the vertical from q_x to q_o: the twist about NED z of q_o q_x^-1
                # (not the azimuths' difference, which is ill-defined near the vertical)
                r = quat_multiply(q_o[idx], quat_conjugate(q_x[idx]))
                half = np.arctan2(r[:, 3], r[:, 0])
                turn = np.zeros((idx.size, 4))
                turn[:, 0], turn[:, 3] = np.cos(half), np.sin(half)  # about the vertical
                q_x[idx] = quat_normalize(quat_multiply(turn, q_x[idx]))
                u = rotate_to_body(q_x[idx], np.array([0.0, 0.0, 1.0]))
                p_x[idx] += HEADING_UNKNOWN_VAR * u[:, :, None] * u[:, None, :]
        quality = (qual_f | qual_b) & ~np.where(nm_f & nm_b, 0, no_mag).astype(np.uint16)
        out = AttitudeStream.allocate(n, {"filter": self.name, "north": self.north})
        out.t_s[:] = stream.t_s
        ok = np.all(np.isfinite(q_f), axis=1) & np.all(np.isfinite(q_b), axis=1)
        q_s = np.where(np.all(np.isfinite(q_f), axis=1)[:, None], q_f, q_b)
        p_s = np.where(np.all(np.isfinite(p_f), axis=(1, 2))[:, None, None], p_f, p_b)
        idx = np.flatnonzero(ok)
        d = quat_to_rotvec(quat_multiply(quat_conjugate(q_f[idx]), q_b[idx]))
        gain = np.linalg.solve(p_f[idx] + p_b[idx], p_f[idx].transpose(0, 2, 1)).transpose(0, 2, 1)
        q_s[idx] = quat_normalize(quat_multiply(q_f[idx], rotvec_to_quat(np.einsum("nij,nj->ni", gain, d))))
        p_s[idx] = p_f[idx] - gain @ p_f[idx]
        finite = np.all(np.isfinite(q_s), axis=1)
        azi, inc, gtf = quat_to_survey(np.where(finite[:, None], q_s, [1.0, 0.0, 0.0, 0.0]))
        near_vertical = inc < c.vertical_threshold_rad
        tf = np.where(near_vertical, turn_angle(azi + gtf), gtf)
        pts = MerweScaledSigmaPoints(3, 1.0, 2.0, 0.0)
        sig = np.full((n, 3), np.nan)
        for i in np.flatnonzero(finite):
            s_pts = pts.sigma_points(np.zeros(3), 0.5 * (p_s[i] + p_s[i].T))
            a_i, i_i, t_i = quat_to_survey(quat_multiply(q_s[i], rotvec_to_quat(s_pts)))
            for j, v in enumerate((i_i, a_i, t_i)):
                r = wrap_pi(v - v[0])
                sig[i, j] = np.sqrt(max(pts.Wc @ (r * r), 0.0))
        # Where neither pass has an attitude (before either aligned, an all-dropout stream) the
        # estimate is rss-ukf's "know nothing": identity, angles 0, sigma pi, flagged SETTLING.
        nan = ~finite
        out.q_nb[:] = np.where(nan[:, None], [1.0, 0.0, 0.0, 0.0], q_s)
        out.inc_rad[:] = np.where(nan, 0.0, inc)
        out.azi_rad[:] = np.where(nan, 0.0, azi)
        out.tf_rad[:] = np.where(nan, 0.0, tf)
        sig[nan] = np.pi
        out.inc_sigma_rad[:], out.azi_sigma_rad[:], out.tf_sigma_rad[:] = sig.T
        # Without a magnetometer (either pass) the azimuth is unknown: sigma pi, as in rss-ukf.
        no_mag = (quality & Quality.NO_MAGNETOMETER) != 0
        out.azi_sigma_rad[no_mag & finite] = np.pi
        g = np.array([0.0, 0.0, c.g_mps2])
        out.accel_filt_mps2[:] = np.where(
            nan[:, None], 0.0, rotate_to_body(np.where(finite[:, None], q_s, [1.0, 0.0, 0.0, 0.0]), g)
        )
        flags = np.where(near_vertical, Quality.NEAR_VERTICAL | Quality.AZIMUTH_ILL_CONDITIONED, 0).astype(
            np.uint16
        )
        out.quality[:] = (quality & ~np.uint16(Quality.NEAR_VERTICAL)) | flags
        out.quality[nan] |= np.uint16(Quality.SETTLING)
        return out
