"""The paper's experiment (section 4) as a kinematic simulation.

A steering BHA at inclination 9.6 deg, azimuth 84 deg, turning at 60 r/min with fluctuation,
at latitude 36 N with g = 9.78 m/s^2, sampled every 0.03 s. The accelerometer reads gravity in
the sensor frame plus the paper's colored-noise model (:mod:`rssbench.sim.noise`), white noise
and ISCWSA-sized bias and scale errors; the magnetometer reads the site's field plus bias and
noise. The sensor frame is either roll-stabilised (held near the steering toolface by a servo,
with a small residual wobble) or strapdown (spinning with the collar).

This module uses scipy's Rotation for the truth so that it stays independent of the filter's
own attitude math (:mod:`rssbench.filter.geometry.attitude` is checked against it).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Literal

import numpy as np
from scipy import signal
from scipy.spatial.transform import Rotation

from rssbench.errors import InputError
from rssbench.sim.angles import turn_angle
from rssbench.sim.earth import Site
from rssbench.sim.noise import ColoredNoise, NoiseParams
from rssbench.sim.stream import SensorStream, Truth

Mounting = Literal["roll-stabilised", "strapdown"]


@dataclass(frozen=True)
class PaperExperiment:
    """Parameters of the kinematic paper experiment (degrees and r/min at this edge)."""

    mounting: Mounting = "roll-stabilised"
    duration_s: float = 180.0
    dt_s: float = 0.03
    inc_deg: float = 9.6
    inc_step_deg: float = 0.0  #: a step in inclination (the lag test); 0: none
    inc_step_at_s: float = 120.0
    azi_deg: float = 84.0  #: true azimuth
    steer_tf_deg: float = 30.0  #: target toolface the roll-stabilised unit is held at
    wobble_deg: float = 1.0  #: residual roll-servo wobble of the stabilised unit (amplitude)
    wobble_hz: float = 0.3
    rpm_mean: float = 60.0
    rpm_swing: float = 4.0  #: slow sinusoidal rpm fluctuation (amplitude), r/min
    rpm_swing_period_s: float = 20.0
    rpm_jitter: float = 2.0  #: random rpm fluctuation (std of a 2 s first-order process), r/min
    rpm_meas_std: float = 0.5  #: noise of the tool's reported rpm, r/min
    accel_white_std_mps2: float = 0.02
    accel_bias_std_mps2: float = 0.004  #: ISCWSA MWD
    accel_scale_std: float = 5e-4  #: ISCWSA MWD
    mag_white_std_nT: float = 20.0
    mag_bias_std_nT: float = 70.0  #: ISCWSA MWD
    colored_noise: bool = True
    seed: int = 0
    site: Site = field(default_factory=Site)
    noise: NoiseParams = field(default_factory=NoiseParams)

    def __post_init__(self) -> None:
        if self.mounting not in ("roll-stabilised", "strapdown"):
            raise InputError(f"mounting: {self.mounting!r}, expected 'roll-stabilised' or 'strapdown'")
        for name in ("duration_s", "dt_s"):
            if not getattr(self, name) > 0.0:
                raise InputError(f"{name}: {getattr(self, name)!r}, expected > 0")


def simulate(exp: PaperExperiment) -> SensorStream:
    """Simulate the experiment; returns the stream with its truth (seeded, reproducible)."""
    rng = np.random.default_rng(exp.seed)
    n = round(exp.duration_s / exp.dt_s) + 1
    t = np.arange(n) * exp.dt_s
    # Rotary speed: mean + slow swing + a first-order random process (stationary start).
    a = np.exp(-exp.dt_s / 2.0)
    e = rng.standard_normal(n) * exp.rpm_jitter * np.sqrt(1.0 - a * a)
    zi = signal.lfiltic([1.0], [1.0, -a], [rng.standard_normal() * exp.rpm_jitter])
    jitter = signal.lfilter([1.0], [1.0, -a], e, zi=zi)[0]
    rpm = exp.rpm_mean + exp.rpm_swing * np.sin(2 * np.pi * t / exp.rpm_swing_period_s) + jitter
    omega = 2 * np.pi * rpm / 60.0
    theta = np.concatenate([[0.0], np.cumsum(0.5 * (omega[1:] + omega[:-1]) * exp.dt_s)])

    tf0 = np.deg2rad(exp.steer_tf_deg)
    if exp.mounting == "roll-stabilised":
        tf = tf0 + np.deg2rad(exp.wobble_deg) * np.sin(2 * np.pi * exp.wobble_hz * t)
    else:
        tf = tf0 + theta
    inc = np.deg2rad(exp.inc_deg + np.where(t >= exp.inc_step_at_s, exp.inc_step_deg, 0.0))
    azi = np.full(n, np.deg2rad(exp.azi_deg))
    rot = Rotation.from_euler("ZYZ", np.column_stack([azi, inc, tf]))  # C_nb = Rz(A) Ry(I) Rz(T)
    q = rot.as_quat(scalar_first=True)
    q *= np.where(q[:, :1] < 0.0, -1.0, 1.0)

    g_b = rot.inv().apply([0.0, 0.0, exp.site.g_mps2])
    b_b = rot.inv().apply(exp.site.field_ned_nT())

    accel = g_b.copy()
    if exp.colored_noise:
        accel += ColoredNoise(exp.noise, exp.dt_s).generate(t, rpm)
    scale = 1.0 + rng.standard_normal(3) * exp.accel_scale_std
    bias = rng.standard_normal(3) * exp.accel_bias_std_mps2
    accel = accel * scale + bias + rng.standard_normal((n, 3)) * exp.accel_white_std_mps2
    mag = (
        b_b
        + rng.standard_normal(3) * exp.mag_bias_std_nT
        + rng.standard_normal((n, 3)) * exp.mag_white_std_nT
    )
    rpm_meas = rpm + rng.standard_normal(n) * exp.rpm_meas_std

    truth = Truth(
        q_nb=q,
        inc_rad=inc,
        azi_rad=turn_angle(azi),
        tf_rad=turn_angle(tf),
        extra={"true_rpm": rpm, "accel_error_mps2": accel - g_b},
    )
    meta = {
        "source": "paper-experiment (kinematic)",
        "scenario": f"paper/{exp.mounting}",
        "seed": exp.seed,
        "dt_s": exp.dt_s,
        "sample_rate_hz": 1.0 / exp.dt_s,
        **exp.site.as_meta(),
        "experiment": {k: v for k, v in asdict(exp).items() if k not in ("site", "noise")},
        "noise": exp.noise.as_dict(),
        "paper_noise_model": bool(exp.colored_noise),
    }
    return SensorStream(t_s=t, accel_mps2=accel, mag_nT=mag, rpm=rpm_meas, truth=truth, meta=meta)
