"""An independent generator of rotary-steerable sensor streams, written from the physics alone.

It imports numpy and scipy only, never ``rssbench.sim`` or the project's filter code: its streams
are data the project did not make, for measuring the filters on (issue 13). It writes the plain
CSV of the stream contract (ARCHITECTURE.md), with no simulator metadata: what a user knows
besides the file (the site's declination, latitude and gravity) is in :func:`site`.

Kinematics (NED navigation frame; tool z along the axis downhole, x to the high side at toolface
0; ``C_nb = Rz(A) Ry(I) Rz(T)``):

- the hole: inclination ``I(t) = I0 + build t``, azimuth ``A(t) = A0 + walk t`` (true north);
- the collar turns about its own axis by ``theta(t)``: steady (``rpm``) or stick-slip (at rest
  for part of each period, then a half-sine burst up to ``stick_slip_max_rpm``), optionally
  coming to rest at ``slide_after_s`` (a linear ramp down, then sliding, with the rectified
  lateral vibration ``slide_offset_g`` along tool x as a mean acceleration); a strapdown
  sensor turns with it (``T = T0 + theta``), a roll-stabilised one does not (``T = T0``);
- the sensor's body rate relative to NED, exact for constant build and walk rates:
  ``w = [I' sinT - A' sinI cosT, I' cosT + A' sinI sinT, T' + A' cosI]``, and its derivative;
- the gyro reads ``w`` plus the earth rate in the tool frame (``C_nb^T W [cos lat, 0, -sin lat]``),
  a turn-on bias drawn once per run, and white noise;
- the accelerometer at ``r = [radius, 0, 0]`` off the spin axis reads, in the gravity convention,
  ``G = C_nb^T [0, 0, g] - a`` with ``a = w x (w x r) + w' x r + a_vib + a_shock``: centripetal
  ``-w^2 r`` toward the axis (so ``+w^2 r`` on ``Gx``), tangential ``w' r``;
- lateral vibration (tool x and y): a component at 3x the rotary angle (the bit's mesh), whose
  amplitude and phase wander (narrow band, ``vib_bandwidth_hz``), scaled by the rotary speed over
  its maximum (no mesh vibration while the bit sticks), amplitude ``vib_3x_g`` per axis (RMS
  ``vib_3x_g / sqrt 2``); plus white ``vib_white_g`` RMS per axis. That white part is flat down
  to DC unless returned (``vib_white_return_hz`` 0): its velocity then walks (0.1 m/s per
  sqrt(s) at 0.1 g and 100 Hz) and each run keeps its own mean acceleration, a stress no BHA in
  its hole meets. Returned, it is the acceleration of the collar's lateral mode (below) driven by
  a white push in the hole's cross-section, ``s^2 / (s^2 + 2 zeta w_n s + w_n^2)`` (discretised
  by the bilinear transform), scaled back to ``vib_white_g`` RMS: the displacement stays bounded;
- shocks: half-sine lateral pulses of ``shock_g`` peak and ``shock_ms`` length, in random
  directions, at Poisson times (``shock_rate_hz``). Without a return (``shock_return_hz`` 0) each
  pulse is fixed in the tool frame and leaves its impulse, ``2 shock_g g shock_ms / pi``, as a
  lateral velocity for good: a stress, as no BHA in its hole moves so. With a return, the pulse is
  the wall's push on a collar held by a lateral spring and damper (the BHA's bending between its
  stabilisers, the mud), in the hole's cross-section (which the tool turns in):
  ``x'' = u - 2 zeta w_n x' - w_n^2 x``, ``x`` starting at rest, and the sensor reads ``x''``; the
  velocity and the displacement go back to zero. All signals are point-sampled (no anti-alias
  filter: a short pulse can fall between samples at 33 Hz);
- accelerometer errors: ``G_meas = (1 + S) (1 + M) G + b + noise``: scale factors ``S``
  (``accel_scale``, a fraction, random signs), misalignment ``M`` (off-diagonal, ``accel_misalign_deg``,
  random signs), bias ``b`` (``accel_bias_g``, random signs);
- magnetometer: the site field ``B_ned = F [cos dip cos dec, cos dip sin dec, sin dip]`` (true
  north NED, declination east positive) in the tool frame, plus an optional bias and white noise.

Truth columns: ``true_inc_deg``, ``true_azi_deg`` (TRUE north: the raw survey azimuth is magnetic,
and true = magnetic + declination), ``true_tf_deg`` (the gravity toolface of the sensor frame).
Every random draw comes from one ``numpy.random.Generator`` seeded by the scenario.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy import signal
from scipy.spatial.transform import Rotation

#: the earth's sidereal rotation rate
EARTH_RATE_RPS = 7.2921150e-5

ACCEL = ("ax_mps2", "ay_mps2", "az_mps2")
MAG = ("mx_nT", "my_nT", "mz_nT")
GYRO = ("wx_rps", "wy_rps", "wz_rps")
TRUTH = ("true_inc_deg", "true_azi_deg", "true_tf_deg")


@dataclass(frozen=True)
class ForeignScenario:
    """One run. Angles in degrees, rates in deg/s, accelerations in g, as a user states them."""

    duration_s: float = 120.0
    rate_hz: float = 100.0
    # rotation
    rpm: float = 120.0
    stick_slip: bool = False
    stick_slip_max_rpm: float = 200.0
    stick_slip_period_s: float = 5.0
    stick_slip_slip_fraction: float = 0.6  #: the part of each period the bit turns
    #: rotate, then slide: from this time (s; 0: never) the collar's rate ramps down to rest over
    #: ``slide_ramp_s`` and the tool slides on (a mud motor turning the bit, the collar still)
    slide_after_s: float = 0.0
    slide_ramp_s: float = 1.0
    #: while it slides, the rectified part of its lateral vibration: a mean acceleration along tool
    #: x, g (it does not average out without rotation; the paper's ``|sin|`` noise has one)
    slide_offset_g: float = 0.0
    roll_stabilised: bool = False
    # the hole
    inc_deg: float = 35.0
    azi_deg: float = 120.0  #: true north
    tf0_deg: float = 0.0
    build_dps: float = 0.0
    walk_dps: float = 0.0
    # the accelerometer and its disturbances
    radius_m: float = 0.0
    vib_3x_g: float = 0.5
    vib_white_g: float = 0.1
    vib_bandwidth_hz: float = 0.5
    shock_g: float = 0.0
    shock_rate_hz: float = 1.0
    shock_ms: float = 20.0
    #: the lateral mode that returns the collar after a shock, Hz (0: no return, the stress); 5 Hz
    #: is the first bending mode of a 6.75 in collar about 8 m between its stabilisers
    #: (``f = pi / (2 L^2) sqrt(EI / m)``, EI 8.7 MN m^2, 180 kg/m with the mud it carries)
    shock_return_hz: float = 0.0
    #: the same mode under the white lateral vibration, Hz (0: flat down to DC, the stress)
    vib_white_return_hz: float = 0.0
    lateral_damping_ratio: float = 0.2  #: of that mode (the mud's drag)
    accel_bias_g: float = 0.0
    accel_scale: float = 0.0
    accel_misalign_deg: float = 0.0
    accel_noise_g: float = 0.002
    # the magnetometer and the site
    mag: bool = True
    field_nT: float = 53000.0
    dip_deg: float = 53.0
    declination_deg: float = -6.0
    mag_bias_nT: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mag_noise_nT: float = 20.0
    latitude_deg: float = 36.0
    g_mps2: float = 9.7975
    # the gyro
    gyro: bool = True
    gyro_bias_dps: float = 0.2  #: 1-sigma turn-on bias per axis, drawn once per run
    gyro_noise_dps: float = 0.05
    earth_rate: bool = True
    seed: int = 0


def baseline() -> ForeignScenario:
    """Strapdown, 120 r/min, inclination 35 deg, 100 Hz, gyro with turn-on bias, 0.5 g lateral
    vibration at 3x rotary plus 0.1 g white, 120 s."""
    return ForeignScenario()


def noise_free(s: ForeignScenario) -> ForeignScenario:
    """The same run with no vibration, shocks, sensor errors or noise (the kinematics only)."""
    return replace(
        s, vib_3x_g=0.0, vib_white_g=0.0, shock_g=0.0, accel_bias_g=0.0, accel_scale=0.0,
        accel_misalign_deg=0.0, accel_noise_g=0.0, mag_bias_nT=(0.0, 0.0, 0.0), mag_noise_nT=0.0,
        gyro_bias_dps=0.0, gyro_noise_dps=0.0,
    )  # fmt: skip


def factor_matrix() -> dict[str, ForeignScenario]:
    """Issue 13's factor matrix: the baseline and one scenario per factor level that differs from
    it, each changing that factor alone. The baseline is the level radius 0 m, 100 Hz, 120 r/min
    steady, no sensor errors, gyro and magnetometer present, 0.5 g vibration, no shocks,
    inclination 35 deg, strapdown, no build."""
    b = baseline()
    return {
        "baseline": b,
        "radius-0.02m": replace(b, radius_m=0.02),
        "radius-0.05m": replace(b, radius_m=0.05),
        "rate-33Hz": replace(b, rate_hz=33.0),
        "rate-400Hz": replace(b, rate_hz=400.0),
        "steady-60rpm": replace(b, rpm=60.0),
        "steady-180rpm": replace(b, rpm=180.0),
        "stick-slip-0-200rpm": replace(b, stick_slip=True, stick_slip_max_rpm=200.0),
        "bias-0.01g": replace(b, accel_bias_g=0.01),
        "scale-0.5pct": replace(b, accel_scale=0.005),
        "misalign-0.2deg": replace(b, accel_misalign_deg=0.2),
        "no-gyro": replace(b, gyro=False),
        "no-mag": replace(b, mag=False),
        "vib-0.1g": replace(b, vib_3x_g=0.1),
        "vib-2g": replace(b, vib_3x_g=2.0),
        "shocks-5g": replace(b, shock_g=5.0),
        "inc-1deg": replace(b, inc_deg=1.0),
        "inc-45deg": replace(b, inc_deg=45.0),
        "inc-89deg": replace(b, inc_deg=89.0),
        "roll-stabilised": replace(b, roll_stabilised=True),
        # the drill string's magnetisation at the sensor: 300 nT along the axis (1.4 sigma of
        # ISCWSA MWD's axial interference) and 180 nT across it
        "mag-hard-iron": replace(b, mag_bias_nT=(150.0, -100.0, 300.0)),
        # 0.02 deg/s: 2.4 deg over the run, far faster than drilling builds (~0.001 deg/s), so
        # that a filter that lags shows it
        "build-0.02dps": replace(b, build_dps=0.02),
        # rotate for 30 s, then slide (the collar at rest) with 0.02 g of rectified lateral
        # vibration: what the field's state learnt while the tool turned must not let a
        # body-fixed acceleration tilt the sliding tool
        "rotate-then-slide": replace(b, slide_after_s=30.0, slide_offset_g=0.02),
    }


#: the lateral mode of :func:`returned` (Hz): see ``ForeignScenario.shock_return_hz``
LATERAL_MODE_HZ = 5.0


def returned(s: ForeignScenario, mode_hz: float = LATERAL_MODE_HZ) -> ForeignScenario:
    """The same run on a collar that its BHA returns: the white lateral vibration and the shocks
    through the lateral mode (``mode_hz``), so that the collar's motion stays bounded, as in a
    hole. The factor matrix's own streams keep both flat to DC and unreturned: a stress."""
    return replace(s, vib_white_return_hz=mode_hz, shock_return_hz=mode_hz)


def returned_matrix() -> dict[str, ForeignScenario]:
    """:func:`factor_matrix` with every stream :func:`returned`."""
    return {label: returned(s) for label, s in factor_matrix().items()}


def site(s: ForeignScenario) -> dict[str, float]:
    """What a user knows about the site besides the file (the command line's flags): the field
    (as a geomagnetic model gives it), the declination and the latitude. Not gravity: a user
    gives the site, and gravity follows from it (or is estimated)."""
    return {
        "field_nT": s.field_nT, "dip_deg": s.dip_deg, "declination_deg": s.declination_deg,
        "latitude_deg": s.latitude_deg,
    }  # fmt: skip


def field_ned_nT(s: ForeignScenario) -> np.ndarray:
    """The site field in NED, true north: ``F [cos dip cos dec, cos dip sin dec, sin dip]``."""
    dip, dec = np.deg2rad(s.dip_deg), np.deg2rad(s.declination_deg)
    return s.field_nT * np.array([np.cos(dip) * np.cos(dec), np.cos(dip) * np.sin(dec), np.sin(dip)])


def spin(s: ForeignScenario, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The collar's rotation angle (rad), rate (rad/s) and angular acceleration (rad/s^2), exact."""
    if s.slide_after_s > 0.0:
        if s.stick_slip:
            raise ValueError("slide_after_s: a slide follows a steady spin, not stick-slip")
        # steady spin, then a linear ramp to rest: theta, w, w' in closed form
        w0, ts, tr = s.rpm * 2.0 * np.pi / 60.0, s.slide_after_s, s.slide_ramp_s
        u = np.clip(t - ts, 0.0, tr)
        theta = w0 * np.minimum(t, ts) + w0 * (u - u * u / (2.0 * tr))
        w = np.where(t < ts, w0, w0 * (1.0 - u / tr))
        a = np.where((t >= ts) & (t < ts + tr), -w0 / tr, 0.0)
        return theta, w, a
    if not s.stick_slip:
        w = np.full_like(t, s.rpm * 2.0 * np.pi / 60.0)
        return w * t, w, np.zeros_like(t)
    wmax = s.stick_slip_max_rpm * 2.0 * np.pi / 60.0
    period = s.stick_slip_period_s
    slip = s.stick_slip_slip_fraction * period
    k = np.floor(t / period)
    u = t - k * period - (period - slip)  # time into the slip phase (negative: sticking)
    turning = u > 0.0
    phase = np.pi * np.clip(u, 0.0, slip) / slip
    w = np.where(turning, wmax * np.sin(phase), 0.0)
    a = np.where(turning, wmax * np.pi / slip * np.cos(phase), 0.0)
    per_period = 2.0 * wmax * slip / np.pi  # the angle of one whole slip
    theta = k * per_period + wmax * slip / np.pi * (1.0 - np.cos(phase))
    return theta, w, a


def attitude(s: ForeignScenario, t: np.ndarray) -> dict[str, np.ndarray]:
    """Survey angles (rad), ``C_nb`` (N, 3, 3), body rate ``w`` and its derivative (N, 3)."""
    theta, w_spin, a_spin = spin(s, t)
    inc = np.deg2rad(s.inc_deg + s.build_dps * t)
    azi = np.deg2rad(s.azi_deg + s.walk_dps * t)
    if s.roll_stabilised:
        tf = np.full_like(t, np.deg2rad(s.tf0_deg))
        tdot, tddot = np.zeros_like(t), np.zeros_like(t)
    else:
        tf = np.deg2rad(s.tf0_deg) + theta
        tdot, tddot = w_spin, a_spin
    idot, adot = np.deg2rad(s.build_dps), np.deg2rad(s.walk_dps)
    c_nb = Rotation.from_euler("ZYZ", np.column_stack([azi, inc, tf])).as_matrix()
    si, ci, st, ct = np.sin(inc), np.cos(inc), np.sin(tf), np.cos(tf)
    w = np.column_stack([idot * st - adot * si * ct, idot * ct + adot * si * st, tdot + adot * ci])
    wdot = np.column_stack(
        [
            idot * ct * tdot - adot * (ci * idot * ct - si * st * tdot),
            -idot * st * tdot + adot * (ci * idot * st + si * ct * tdot),
            tddot - adot * si * idot,
        ]
    )
    return {"inc": inc, "azi": azi, "tf": tf, "c_nb": c_nb, "w": w, "wdot": wdot, "w_spin": w_spin}


def _lowpass_unit(rng: np.random.Generator, n: int, fs: float, fc: float, std: float) -> np.ndarray:
    """Gaussian noise low-passed at ``fc`` (zero phase), scaled to standard deviation ``std``."""
    x = rng.standard_normal(n)
    if n > 12 and fc < 0.45 * fs:
        x = signal.sosfiltfilt(signal.butter(2, fc, fs=fs, output="sos"), x)
    sd = float(np.std(x))
    return x * (std / sd) if sd > 0 else x


def vibration(s: ForeignScenario, t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Lateral vibration and shocks, m/s^2 in the tool frame (N, 3), z = 0."""
    n, g = t.shape[0], s.g_mps2
    a = np.zeros((n, 3))
    theta, w_spin, _ = spin(s, t)
    if s.vib_3x_g > 0.0:
        wmax = float(np.max(np.abs(w_spin))) if n else 0.0
        level = np.abs(w_spin) / wmax if wmax > 0 else np.zeros(n)
        for j in range(2):
            # Quadratures of variance 1/2 each: the amplitude is vib_3x_g on average, its RMS / sqrt 2.
            c = _lowpass_unit(rng, n, s.rate_hz, s.vib_bandwidth_hz, np.sqrt(0.5))
            d = _lowpass_unit(rng, n, s.rate_hz, s.vib_bandwidth_hz, np.sqrt(0.5))
            a[:, j] += s.vib_3x_g * g * level * (c * np.cos(3.0 * theta) + d * np.sin(3.0 * theta))
    if s.vib_white_g > 0.0:
        white = s.vib_white_g * g * rng.standard_normal((n, 2))
        if s.vib_white_return_hz > 0.0 and n > 1:
            white = _through_mode(s, white)
            tf = _toolface(s, theta)
            c, sn = np.cos(tf), np.sin(tf)
            white = np.column_stack([c * white[:, 0] + sn * white[:, 1], -sn * white[:, 0] + c * white[:, 1]])
        a[:, :2] += white
    if s.slide_offset_g > 0.0 and s.slide_after_s > 0.0:
        a[:, 0] += np.where(t >= s.slide_after_s + s.slide_ramp_s, s.slide_offset_g * g, 0.0)
    if s.shock_g > 0.0 and n:
        count = rng.poisson(s.shock_rate_hz * s.duration_s)
        starts = np.sort(rng.uniform(t[0], t[-1], count))
        angles = rng.uniform(0.0, 2.0 * np.pi, count)
        width = s.shock_ms * 1e-3
        if s.shock_return_hz > 0.0:
            a += returned_shocks(s, t, starts, angles, _toolface(s, theta))
            return a
        for t0, ang in zip(starts, angles, strict=True):
            sel = (t >= t0) & (t <= t0 + width)
            pulse = s.shock_g * g * np.sin(np.pi * (t[sel] - t0) / width)
            a[sel, 0] += pulse * np.cos(ang)
            a[sel, 1] += pulse * np.sin(ang)
    return a


def _toolface(s: ForeignScenario, theta: np.ndarray) -> np.ndarray:
    """The sensor's toolface (rad) from the collar's angle: it turns with it unless roll-stabilised."""
    return np.full_like(theta, np.deg2rad(s.tf0_deg)) if s.roll_stabilised else np.deg2rad(s.tf0_deg) + theta


def _through_mode(s: ForeignScenario, push: np.ndarray) -> np.ndarray:
    """White pushes (N, 2) as the acceleration of the lateral mode they drive, the same RMS. The
    bilinear transform is not pre-warped: at 33 Hz the 5 Hz mode lands near 4.7 Hz, at 100 Hz
    within 1 %."""
    wn, zeta = 2.0 * np.pi * s.vib_white_return_hz, s.lateral_damping_ratio
    b, a = signal.bilinear([1.0, 0.0, 0.0], [1.0, 2.0 * zeta * wn, wn * wn], fs=s.rate_hz)
    out = signal.lfilter(b, a, push, axis=0)
    return out * (np.std(push, axis=0) / np.std(out, axis=0))


def _half_sines(s: ForeignScenario, t: np.ndarray, starts: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """The shocks' push, m/s^2 in the hole's cross-section (N, 2): half-sines at ``starts``."""
    u = np.zeros((t.shape[0], 2))
    width = s.shock_ms * 1e-3
    for t0, ang in zip(starts, angles, strict=True):
        sel = (t >= t0) & (t <= t0 + width)
        pulse = s.shock_g * s.g_mps2 * np.sin(np.pi * (t[sel] - t0) / width)
        u[sel] += np.outer(pulse, [np.cos(ang), np.sin(ang)])
    return u


def returned_shocks(
    s: ForeignScenario, t: np.ndarray, starts: np.ndarray, angles: np.ndarray, tf: np.ndarray
) -> np.ndarray:
    """The collar's lateral acceleration after shocks its BHA returns, m/s^2 in tool axes (N, 3).

    Each axis of the hole's cross-section is ``x'' = u - 2 zeta w_n x' - w_n^2 x`` from rest, with
    ``u`` the half-sine pushes. The state is integrated exactly for an input linear between the
    points (first-order hold) of a grid 40 times finer than a pulse and interpolated to the
    samples (``x`` and ``x'`` are smooth); the
    acceleration is then ``u`` at the sample itself minus the spring's and the damper's terms, so
    a pulse is point-sampled as before. The tool's x, y are the cross-section's turned by the
    toolface ``tf`` (``C_nb = Rz(A) Ry(I) Rz(T)``).
    """
    wn = 2.0 * np.pi * s.shock_return_hz
    zeta = s.lateral_damping_ratio
    step = min(s.shock_ms * 1e-3 / 40.0, 0.2 / s.rate_hz)
    fine = np.arange(t[0], t[-1] + step, step)
    den = [1.0, 2.0 * zeta * wn, wn * wn]
    # x / u and x' / u, discretised for an input linear between the grid's points (exact for it)
    filters = [signal.cont2discrete((num, den), step, method="foh")[:2] for num in ([1.0], [1.0, 0.0])]
    u_fine, u = _half_sines(s, fine, starts, angles), _half_sines(s, t, starts, angles)
    h = np.zeros((t.shape[0], 2))
    for j in range(2):
        pos, vel = (np.interp(t, fine, signal.lfilter(b.ravel(), a, u_fine[:, j])) for b, a in filters)
        h[:, j] = u[:, j] - 2.0 * zeta * wn * vel - wn * wn * pos
    c, sn = np.cos(tf), np.sin(tf)
    # b = Rz(T)^T h: the cross-section's vector in tool axes
    return np.column_stack([c * h[:, 0] + sn * h[:, 1], -sn * h[:, 0] + c * h[:, 1], np.zeros_like(tf)])


def lever_arm(s: ForeignScenario, w: np.ndarray, wdot: np.ndarray) -> np.ndarray:
    """The acceleration of a point at ``[radius, 0, 0]``: ``w x (w x r) + w' x r`` (N, 3)."""
    r = np.array([s.radius_m, 0.0, 0.0])
    return np.cross(w, np.cross(w, r)) + np.cross(wdot, r)


def _signs(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    return rng.choice([-1.0, 1.0], size=shape)


def generate(s: ForeignScenario) -> dict[str, np.ndarray]:
    """The stream's columns, in file order (``t_s``, accelerometer, magnetometer, gyro, truth)."""
    rng = np.random.default_rng(s.seed)
    n = round(s.duration_s * s.rate_hz)
    t = np.arange(n) / s.rate_hz
    att = attitude(s, t)
    c_nb, w, wdot = att["c_nb"], att["w"], att["wdot"]
    c_bn = np.swapaxes(c_nb, -1, -2)
    g_true = c_bn @ np.array([0.0, 0.0, s.g_mps2]) - lever_arm(s, w, wdot) - vibration(s, t, rng)
    # Sensor errors, drawn in a fixed order whether or not they are used (the same seed, the same
    # vibration, whatever the error levels).
    scale = s.accel_scale * _signs(rng, (3,))
    mis = np.deg2rad(s.accel_misalign_deg) * _signs(rng, (3, 3))
    np.fill_diagonal(mis, 0.0)
    bias = s.accel_bias_g * s.g_mps2 * _signs(rng, (3,))
    m_a = np.diag(1.0 + scale) @ (np.eye(3) + mis)
    accel = g_true @ m_a.T + bias + s.accel_noise_g * s.g_mps2 * rng.standard_normal((n, 3))
    gyro_bias = np.deg2rad(s.gyro_bias_dps) * rng.standard_normal(3)
    gyro_noise = np.deg2rad(s.gyro_noise_dps) * rng.standard_normal((n, 3))
    mag_noise = s.mag_noise_nT * rng.standard_normal((n, 3))
    cols: dict[str, np.ndarray] = {"t_s": t}
    cols.update(zip(ACCEL, accel.T, strict=True))
    if s.mag:
        mag = c_bn @ field_ned_nT(s) + np.asarray(s.mag_bias_nT) + mag_noise
        cols.update(zip(MAG, mag.T, strict=True))
    if s.gyro:
        lat = np.deg2rad(s.latitude_deg)
        w_ie = EARTH_RATE_RPS * np.array([np.cos(lat), 0.0, -np.sin(lat)]) if s.earth_rate else np.zeros(3)
        gyro = w + c_bn @ w_ie + gyro_bias + gyro_noise
        cols.update(zip(GYRO, gyro.T, strict=True))
    cols["true_inc_deg"] = np.rad2deg(att["inc"])
    cols["true_azi_deg"] = np.mod(np.rad2deg(att["azi"]), 360.0)
    cols["true_tf_deg"] = np.mod(np.rad2deg(att["tf"]), 360.0)
    return cols


def write_csv(cols: dict[str, np.ndarray], path: str | Path) -> Path:
    """A plain CSV with a header row; every value written so that it reads back exactly."""
    path = Path(path)
    names = list(cols)
    data = np.column_stack([cols[k] for k in names])
    np.savetxt(path, data, delimiter=",", header=",".join(names), comments="", fmt="%.17g")
    return path
