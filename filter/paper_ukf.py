"""``paper-ukf``: the quaternion UKF of Xu, Yang and Jiang (2015), section 3, reproduced.

Model (eq. 11, with the resolutions recorded in docs/paper.md):

- state ``q = q_nb`` (4 components, additive 4x4 covariance ``P``, as in the paper);
- process ``q(k) = (I + ts A(w_b) / 2) q(k-1) + U(k)``, with ``w_b = T(q(k-1)) w_ie^n``, the earth
  rate at the latitude projected into the tool frame (eq. 10), ``U ~ N(0, Q)``;
- measurement ``Y(k) = H(q(k)) + P(k) + v``: eq. (12) plus, when enabled, the deterministic part
  ``P(k)`` of the colored-noise model of section 1 evaluated from the measured rotary speed,
  and white ``v ~ N(0, R)``;
- scaled sigma points with ``tau = 1e-3``, ``gamma = 2``, ``e = 0`` (alpha, beta, kappa), the
  propagated points reused for the measurement prediction (the paper's ``Y_i^a = H(X_i^a)``);
- the innovation is ``Y(k) - Z`` (accelerometer space); the "tracking transformation" of the
  measurement into a quaternion initialises the state;
- output: the filtered accelerometer ``H(q(k))`` of eq. (12), then the survey equations on
  ``H(q(k))`` and the raw magnetometer give inclination, azimuth and toolface, as the paper does.
  Without a magnetometer (none yet, or no magnetometer columns) the azimuth cannot be known: the
  sample is flagged ``NO_MAGNETOMETER``, its azimuth is the placeholder 0 (finite; the quaternion
  uses the same) and its azimuth sigma is pi (180 deg).

The state equation only rotates ``q`` at the earth rate, so the filter is meant for a sensor
frame that does not spin with the collar (a roll-stabilised unit); `rssbench paper` shows what
happens on a strapdown sensor.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from rssbench.errors import InputError
from rssbench.filter.geometry.attitude import (
    earth_rate_ned,
    gravity_body,
    omega_matrix,
    quat_normalize,
    rotate_to_body,
    survey_to_quat,
    wrap_pi,
)
from rssbench.filter.geometry.survey import survey
from rssbench.filter.interface.base import STREAM_OPTION_KEYS, AttitudeEstimate, AttitudeFilter, FilterConfig
from rssbench.filter.unscented.sigma_points import MerweScaledSigmaPoints
from rssbench.filter.unscented.ukf import UnscentedKalmanFilter
from rssbench.sim.noise import ColoredNoise, NoiseParams
from rssbench.sim.stream import Quality, SensorFrame


@dataclass(frozen=True)
class PaperUKFParams:
    """Tuning of the paper's UKF. The paper gives only tau, gamma, e and ts; the rest is ours.

    ``q_std`` is the random walk of each quaternion component per step (about ``2 q_std`` rad of
    attitude), ``r_std_mps2`` the white accelerometer noise left after the noise model, ``p0_std``
    the initial uncertainty of each component.
    """

    alpha: float = 1e-3  #: the paper's tau
    beta: float = 2.0  #: the paper's gamma
    kappa: float = 0.0  #: the paper's e
    q_std: float = 2.0e-4
    r_std_mps2: float = 0.5
    p0_std: float = 0.02
    use_noise_model: bool = True
    #: redraw the sigma points after the prediction (filterpy's way); the paper reuses them
    redraw: bool = False
    #: initial (inclination, azimuth) in radians, "measured with drilling stopped"; None: from the
    #: tracking transformation of the first valid sample
    initial_inc_azi_rad: tuple[float, float] | None = None

    @classmethod
    def from_options(cls, options: dict[str, Any]) -> PaperUKFParams:
        known = {f.name for f in fields(cls)}
        options = {k: v for k, v in options.items() if k not in STREAM_OPTION_KEYS}
        unknown = sorted(set(options) - known)
        if unknown:
            raise InputError(f"paper-ukf option {unknown[0]!r}: unknown, expected one of {sorted(known)}")
        return replace(cls(), **options)


#: white accelerometer noise assumed when the noise model is off (the colored noise's RMS scale)
NO_NOISE_MODEL_R_STD = 1.2


class PaperUKF(AttitudeFilter):
    """The paper's quaternion UKF on the accelerometer, with its colored-noise model."""

    name = "paper-ukf"
    summary = "the paper's 4-state quaternion UKF (earth-rate model, accelerometer + noise model)"

    def __init__(
        self,
        config: FilterConfig,
        params: PaperUKFParams | None = None,
        noise: NoiseParams | None = None,
    ) -> None:
        super().__init__(config)
        self.params = params or PaperUKFParams.from_options(config.options)
        if params is None and not self.params.use_noise_model and "r_std_mps2" not in config.options:
            # Without its noise model the colored noise is all measurement noise.
            self.params = replace(self.params, r_std_mps2=NO_NOISE_MODEL_R_STD)
        self.noise_params = noise or NoiseParams()
        p = self.params
        self.points = MerweScaledSigmaPoints(4, p.alpha, p.beta, p.kappa)
        self.ukf = UnscentedKalmanFilter(4, 3, self._fx, self._hx, self.points, redraw=p.redraw)
        # Earth rate in the state's NED frame, which is referred to magnetic north (the survey
        # equations' north): rotate the true-north vector by -declination about down.
        w_true = earth_rate_ned(config.latitude_rad, config.earth_rate_rps)
        magnetic_north = survey_to_quat(config.declination_rad or 0.0, 0.0, 0.0)  # Rz(declination)
        self._w_ie_n = rotate_to_body(magnetic_north, w_true)
        self._zero3 = np.zeros(3)
        self._noise = ColoredNoise(self.noise_params, config.dt_s)
        self._F = np.eye(4)
        self._p_k = np.zeros(3)
        self._out_sigmas = np.empty((9, 4))
        self._mag_last = np.full(3, np.nan)
        self.reset()

    # -- model ----------------------------------------------------------------------------------
    def _set_transition(self, dt: float, w_b: np.ndarray) -> None:
        """``F = I + dt A(w_b) / 2`` (eqs. 10-11), written into the preallocated ``self._F``."""
        np.multiply(omega_matrix(w_b), 0.5 * dt, out=self._F)
        self._F.flat[::5] += 1.0

    def _fx(self, sigmas: np.ndarray, dt: float) -> np.ndarray:
        return sigmas @ self._F.T

    def _hx(self, sigmas: np.ndarray) -> np.ndarray:
        return gravity_body(sigmas, self.config.g_mps2) + self._p_k

    def _reset(self) -> None:
        p = self.params
        self.ukf.x = np.array([1.0, 0.0, 0.0, 0.0])
        self.ukf.P = np.eye(4) * p.p0_std**2
        self.ukf.Q = np.eye(4) * p.q_std**2
        self.ukf.R = np.eye(3) * p.r_std_mps2**2
        self._noise.reset()
        self._t_prev: float | None = None
        self._initialised = False
        self._has_mag = False
        self.ukf.sigmas_f[:] = 0.0

    def _initialise(self, accel: np.ndarray, mag: np.ndarray | None) -> None:
        """The tracking transformation: survey the raw sample, convert to a quaternion."""
        c = self.config
        s = survey(accel, mag, declination_rad=None)
        inc = float(s.inc_rad)
        azi = float(s.azi_rad) if mag is not None else 0.0
        if self.params.initial_inc_azi_rad is not None:
            inc, azi_true = self.params.initial_inc_azi_rad
            # The state lives in the NED frame of the survey equations: magnetic north (equal to
            # true north when no declination is known).
            azi = azi_true - (c.declination_rad or 0.0)
        self.ukf.x = survey_to_quat(azi, inc, float(s.gtf_rad))
        self._initialised = True

    def _step(self, frame: SensorFrame) -> AttitudeEstimate:
        ukf = self.ukf
        accel_ok = bool(np.all(np.isfinite(frame.accel_mps2)))
        mag_ok = frame.mag_nT is not None and bool(np.all(np.isfinite(frame.mag_nT)))
        # A non-finite channel is flagged; the accelerometer update needs only the accelerometer.
        quality = 0 if accel_ok and (frame.mag_nT is None or mag_ok) else int(Quality.MISSING)
        if self.params.use_noise_model and frame.rpm is not None and np.isfinite(frame.rpm):
            self._p_k = self._noise.step(frame.t_s, frame.rpm)
        else:
            self._p_k = self._zero3
        if not self._initialised:
            if accel_ok:
                self._initialise(frame.accel_mps2, frame.mag_nT if mag_ok else None)
                # No prediction precedes the first update: its points come from the initial x, P.
                self.points.sigma_points(ukf.x, ukf.P, out=ukf.sigmas_f)
        else:
            dt = frame.t_s - self._t_prev
            w_b = rotate_to_body(ukf.x, self._w_ie_n)
            self._set_transition(dt, w_b)
            ukf.predict(dt)  # a sample without a valid accelerometer gets this prediction only
        if self._initialised and accel_ok:
            ukf.update(frame.accel_mps2)
            ukf.x = quat_normalize(ukf.x)
        self._t_prev = frame.t_s
        if mag_ok:
            np.copyto(self._mag_last, frame.mag_nT)  # frames may be views of a reused buffer
            self._has_mag = True
        if not self._initialised:
            return self._nothing_yet(frame.t_s, quality)
        return self._estimate(frame.t_s, quality)

    # -- output ---------------------------------------------------------------------------------
    def _nothing_yet(self, t_s: float, quality: int) -> AttitudeEstimate:
        """Before the first valid sample there is no attitude: NaN, flagged (``NO_MAGNETOMETER``
        too while no magnetometer sample has been seen, as every later sample without one)."""
        nan = float("nan")
        quality |= 0 if self._has_mag else int(Quality.NO_MAGNETOMETER)
        return AttitudeEstimate(t_s, np.full(4, nan), nan, nan, nan, nan, nan, nan, np.full(3, nan), quality)

    def _estimate(self, t_s: float, quality: int) -> AttitudeEstimate:
        c, ukf = self.config, self.ukf
        sig = self.points.sigma_points(ukf.x, ukf.P, out=self._out_sigmas)
        g_f = gravity_body(quat_normalize(sig), c.g_mps2)
        mag = np.broadcast_to(self._mag_last, g_f.shape) if self._has_mag else None
        s = survey(
            g_f,
            mag,
            declination_rad=c.declination_rad,
            vertical_threshold_rad=c.vertical_threshold_rad,
            east_west_threshold=c.east_west_threshold,
        )
        wc = self.points.Wc

        def sigma(angles: np.ndarray) -> float:
            r = wrap_pi(angles - angles[0])
            return float(np.sqrt(max(wc @ (r * r), 0.0)))

        # Without a magnetometer the azimuth is unknown: the placeholder 0, sigma pi.
        has_mag = mag is not None
        return AttitudeEstimate(
            t_s=t_s,
            # Consistent with the reported angles (and so with their north), not the raw state.
            q_nb=survey_to_quat(s.azi_rad[0] if has_mag else 0.0, s.inc_rad[0], s.gtf_rad[0]),
            inc_rad=float(s.inc_rad[0]),
            azi_rad=float(s.azi_rad[0]) if has_mag else 0.0,
            tf_rad=float(s.tf_rad[0]),
            inc_sigma_rad=sigma(s.inc_rad),
            azi_sigma_rad=sigma(s.azi_rad) if has_mag else float(np.pi),
            tf_sigma_rad=sigma(s.tf_rad),
            accel_filt_mps2=g_f[0].copy(),
            quality=int(quality | int(s.quality[0])),
        )


class WhiteUKF(PaperUKF):
    """``white-ukf``: the same quaternion UKF with white measurement noise only (the approach of
    the paper's ref. [1], Yang et al. 2013): no colored-noise model, R sized to the vibration."""

    name = "white-ukf"
    summary = "quaternion UKF, white accelerometer noise (the paper's ref. [1])"

    def __init__(
        self, config: FilterConfig, params: PaperUKFParams | None = None, noise: NoiseParams | None = None
    ) -> None:
        if params is None:
            base = PaperUKFParams.from_options({**config.options, "use_noise_model": False})
            params = replace(base, r_std_mps2=config.options.get("r_std_mps2", NO_NOISE_MODEL_R_STD))
        super().__init__(config, params, noise)


class FilterpyUKF(PaperUKF):
    """``filterpy-ukf``: filterpy's ``UnscentedKalmanFilter`` (the peer implementation) running the
    paper's model, with everything around it (noise model, output, flags) shared with paper-ukf.

    filterpy redraws the sigma points after each prediction, so it equals ``paper-ukf`` with
    ``redraw=True``, not the paper's reuse of the propagated points.
    """

    name = "filterpy-ukf"
    summary = "filterpy's UnscentedKalmanFilter on the paper's model (the peer)"

    def __init__(
        self, config: FilterConfig, params: PaperUKFParams | None = None, noise: NoiseParams | None = None
    ) -> None:
        from filterpy.kalman import MerweScaledSigmaPoints as FpPoints
        from filterpy.kalman import UnscentedKalmanFilter as FpUKF

        super().__init__(config, params, noise)
        p = self.params
        # filterpy calls fx(x, dt) and hx(x) one point at a time; the vectorised model functions
        # take a single point just as well.
        self.ukf = FpUKF(4, 3, config.dt_s, self._hx, self._fx, FpPoints(4, p.alpha, p.beta, p.kappa))
        self.reset()
