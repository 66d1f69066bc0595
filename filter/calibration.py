"""What ``rss-ukf`` has learnt about its sensors, as one value a warm start can carry.

``rss-ukf`` calibrates itself while it runs: the accelerometer's bias and the lever arm (the
sensor's offset from the rotation axis), the magnetometer's hard iron, each a windowed Kalman
estimate with its covariance, matched noise and window count; and the noise it measures from the
readings (the accelerometer's and the gyro's white noise, the velocity input's walk). None of
that is in the UKF's state ``(q, x, P)``, so a filter warm-started from ``(q, x, P)`` alone (the
backward pass of ``rss-rts``) learns it all again, from its prior, at the one end of the stream
where the forward pass already knew it.

:class:`Calibration` is that knowledge, read from a filter (``RssUKF.calibration``, the compiled
twin's the same from its state slots) and handed to ``start_from``. Every part is a property of
the sensor, not of the motion, and none changes sign when time runs backwards: a bias, a lever
arm and a hard iron are fixed in the tool frame (the centripetal term ``w x (w x r)`` is even in
``w``, and the tangential one ``w' x r`` keeps its sign, as ``d(-w(-t))/dt = w'(-t)``); a noise's
mean square and a walk's rate are the same read either way. The gyro bias, which does flip, is in
the UKF's state and is negated there by ``rss-rts``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Calibration:
    """An ``rss-ukf``'s self-calibration (see the module docstring); arrays are copies.

    Tool frame, SI units (m/s^2, m, nT). Each windowed estimate carries its estimate, the part of
    it the data determined (what is taken off the readings), its covariance, its matched noise
    (per window) and how many windows it has seen (the matching's weight)."""

    #: the estimates have started (the tilt was known: ``ACCEL_BIAS_TILT_SIGMA``)
    started: bool
    accel_bias: np.ndarray  # (3,)
    accel_bias_used: np.ndarray  # (3,)
    accel_bias_cov: np.ndarray  # (3, 3)
    #: the window means' matched noise, (m/s^2)^2; with ``accel_bias_velocity_integral`` the
    #: velocity's spread, (m/s)^2 (a calibration is for a filter of the same options: rss-rts)
    accel_bias_noise: float
    accel_bias_windows: int
    #: the last whole window's mean C_nb (how a bias error reaches the tilt: the reported sigma);
    #: None before the first window
    accel_bias_mean_dcm: np.ndarray | None
    lever_arm: np.ndarray  # (3,)
    lever_arm_used: np.ndarray  # (3,)
    lever_arm_cov: np.ndarray  # (3, 3)
    lever_arm_noise: np.ndarray  # (3,), per axis
    lever_arm_windows: int
    #: the hard iron (3) and the reference field's vertical and horizontal errors (2)
    mag_bias: np.ndarray  # (5,)
    mag_bias_used: np.ndarray  # (3,)
    mag_bias_cov: np.ndarray  # (5, 5)
    #: the reference field (NED, nT) the estimate is against; None before its first window
    mag_bias_reference: np.ndarray | None
    mag_bias_noise: np.ndarray  # (3,), per axis
    mag_bias_windows: int
    #: the accelerometer's white noise: its second differences' mean square per axis over 6
    #: ((m/s^2)^2) and how many samples it holds
    accel_white_ms: float
    accel_white_n: int
    #: the gyro's, per axis ((rad/s)^2)
    gyro_white_ms: np.ndarray  # (3,)
    gyro_white_n: int
    #: the velocity input's walk: its rate per axis ((m/s)^2/s), its terms' scatter, their number
    walk_ms: float
    walk_var: float
    walk_n: int

    def __post_init__(self) -> None:
        shapes = {
            "accel_bias": (3,), "accel_bias_used": (3,), "accel_bias_cov": (3, 3), "lever_arm": (3,),
            "lever_arm_used": (3,), "lever_arm_cov": (3, 3), "lever_arm_noise": (3,), "mag_bias": (5,),
            "mag_bias_used": (3,), "mag_bias_cov": (5, 5), "mag_bias_noise": (3,), "gyro_white_ms": (3,),
        }  # fmt: skip
        optional = {"accel_bias_mean_dcm": (3, 3), "mag_bias_reference": (3,)}
        for name, shape in (*shapes.items(), *optional.items()):
            value = getattr(self, name)
            if value is None and name in optional:
                continue
            arr = np.array(value, dtype=float)  # a copy: the filter's arrays stay its own
            if arr.shape != shape:
                raise ValueError(f"Calibration.{name}: shape {arr.shape}, expected {shape}")
            object.__setattr__(self, name, arr)
