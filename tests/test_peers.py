"""The peer baselines ``vqf`` and ``imufusion`` behind the filter interface: their frame, sign and
unit conversions against scipy's Rotation on closed-form cases (a static sensor at known survey
angles, a constant-rate rotation), the interface's contract (``run`` is repeated ``step``), and
their handling of missing channels and dropouts."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from foreign_gen import ACCEL, GYRO, MAG, baseline, generate
from scipy.spatial.transform import Rotation

from rssbench.errors import InputError
from rssbench.filter.interface.base import FilterConfig
from rssbench.filter.peers.common import Q_NED_ENU
from rssbench.filter.peers.imufusion_peer import ImufusionPeer
from rssbench.filter.peers.vqf_peer import VqfPeer
from rssbench.sim.stream import Quality, SensorStream

PEERS = (VqfPeer, ImufusionPeer)
G = 9.81
FIELD_NT, DIP_DEG = 50_000.0, 62.0


def field_ned(declination_deg: float) -> np.ndarray:
    dip, dec = np.deg2rad(DIP_DEG), np.deg2rad(declination_deg)
    return FIELD_NT * np.array([np.cos(dip) * np.cos(dec), np.cos(dip) * np.sin(dec), np.sin(dip)])


def sensors(rot: Rotation, declination_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Gravity-convention accelerometer ``C_nb^T [0, 0, g]`` and magnetometer ``C_nb^T B_ned``."""
    return rot.inv().apply([0.0, 0.0, G]), rot.inv().apply(field_ned(declination_deg))


def angle_deg(q_a: np.ndarray, q_b: np.ndarray) -> np.ndarray:
    """The rotation angle between two scalar-first quaternion arrays (scipy as the oracle)."""
    ra = Rotation.from_quat(q_a, scalar_first=True)
    rb = Rotation.from_quat(q_b, scalar_first=True)
    return np.rad2deg((ra * rb.inv()).magnitude())


def wrap_deg(x) -> np.ndarray:
    return np.mod(np.asarray(x) + 180.0, 360.0) - 180.0


def config(stream: SensorStream, declination_deg: float | None = None) -> FilterConfig:
    dec = None if declination_deg is None else float(np.deg2rad(declination_deg))
    return FilterConfig.from_stream(stream, g_mps2=G, declination_rad=dec)


def test_enu_to_ned_quaternion_swaps_x_y_and_negates_z():
    r = Rotation.from_quat(Q_NED_ENU, scalar_first=True)
    np.testing.assert_allclose(r.as_matrix(), [[0, 1, 0], [1, 0, 0], [0, 0, -1]], atol=1e-15)


# (azimuth true, inclination, toolface) in degrees: upright, inclined, horizontal, near vertical
# (gravity toolface undefined: the toolface reported is A + T), upside down and near it.
ATTITUDES = [
    (30.0, 40.0, 70.0),
    (300.0, 90.0, 45.0),
    (135.0, 65.0, 300.0),
    (200.0, 2.0, 10.0),
    (10.0, 0.5, 200.0),
    (100.0, 178.0, 250.0),
    (250.0, 179.5, 20.0),
    (75.0, 120.0, 160.0),
]


@pytest.mark.parametrize("peer", PEERS, ids=lambda c: c.name)
@pytest.mark.parametrize("azi,inc,tf", ATTITUDES)
@pytest.mark.parametrize("declination_deg", [None, -6.0])
def test_static_sensor_gives_its_survey_angles(peer, azi, inc, tf, declination_deg):
    """A sensor at rest at known angles: the peer returns them within 0.1 deg, azimuth magnetic
    without a declination and true with one."""
    dec = 0.0 if declination_deg is None else declination_deg
    rot = Rotation.from_euler("ZYZ", np.deg2rad([azi, inc, tf]))  # C_nb = Rz(A) Ry(I) Rz(T)
    accel, mag = sensors(rot, dec)
    n, dt = 2000, 0.01
    s = SensorStream(
        t_s=np.arange(n) * dt, accel_mps2=np.tile(accel, (n, 1)), mag_nT=np.tile(mag, (n, 1)),
        gyro_rps=np.zeros((n, 3)),
    )  # fmt: skip
    out = peer(config(s, declination_deg)).run(s)
    azi_want = azi if declination_deg is not None else azi - dec
    near_vertical = inc < 3.0
    tf_want = azi_want + tf if near_vertical else tf
    assert abs(np.rad2deg(out.inc_rad[-1]) - inc) < 0.1
    assert abs(wrap_deg(np.rad2deg(out.azi_rad[-1]) - azi_want)) < 0.1
    assert abs(wrap_deg(np.rad2deg(out.tf_rad[-1]) - tf_want)) < 0.1
    assert bool(out.quality[-1] & Quality.NEAR_VERTICAL) == near_vertical
    # The quaternion itself: C_nb of the true azimuth (or of the magnetic one, without a declination).
    q_want = Rotation.from_euler("ZYZ", np.deg2rad([azi_want, inc, tf])).as_quat(scalar_first=True)
    assert angle_deg(out.q_nb[-1:], q_want[None, :])[0] < 0.1
    assert out.meta["north"] == ("magnetic" if declination_deg is None else "true")
    # The filtered accelerometer is the gravity vector of the estimate (eq. 12).
    np.testing.assert_allclose(out.accel_filt_mps2[-1], accel, atol=G * np.deg2rad(0.1))


#: samples by which a peer's output leads the attitude at its sample's time at a steady rate:
#: Fusion's feedback compares sample k's accelerometer with its quaternion before the gyro step,
#: so its output after sample k is the attitude at t_k + dt (imufusion_peer's docstring)
LEAD_SAMPLES = {"vqf": 0, "imufusion": 1}


@pytest.mark.parametrize("peer", PEERS, ids=lambda c: c.name)
def test_constant_rate_rotation_follows_the_closed_form_attitude(peer):
    """A constant body rate from a known start: ``q(t) = q0 ⊗ exp(w t)``, the sensors consistent
    with it, the gyro reading ``w``: the estimate tracks ``q(t + lead)`` within 0.1 deg."""
    w = np.array([0.3, -0.2, 2.0])  # rad/s, mostly about the tool axis
    dt, n = 0.005, 6000
    t = np.arange(n) * dt
    q0 = Rotation.from_euler("ZYZ", np.deg2rad([50.0, 35.0, 10.0]))
    rot = q0 * Rotation.from_rotvec(t[:, None] * w[None, :])
    accel = rot.inv().apply([0.0, 0.0, G])
    mag = rot.inv().apply(field_ned(0.0))
    s = SensorStream(t_s=t, accel_mps2=accel, mag_nT=mag, gyro_rps=np.tile(w, (n, 1)))
    out = peer(config(s)).run(s)
    after = t >= 5.0
    lead = LEAD_SAMPLES[peer.name] * dt
    want = q0 * Rotation.from_rotvec((t[:, None] + lead) * w[None, :])
    err = angle_deg(out.q_nb[after], want.as_quat(scalar_first=True)[after])
    assert np.max(err) < 0.1, np.max(err)
    if lead:  # the lead is real: against q(t) itself the error is |w| dt
        err0 = angle_deg(out.q_nb[after], rot.as_quat(scalar_first=True)[after])
        assert abs(np.median(err0) - np.rad2deg(np.linalg.norm(w) * dt)) < 0.05
    # and the survey angles of the closed form
    _, i, tf = want.as_euler("ZYZ").T
    assert np.max(np.abs(np.rad2deg(out.inc_rad[after] - i[after]))) < 0.1
    assert np.max(np.abs(wrap_deg(np.rad2deg(out.tf_rad[after] - tf[after])))) < 0.2


@pytest.mark.parametrize("peer", PEERS, ids=lambda c: c.name)
def test_a_gyro_on_every_second_sample_still_follows_the_closed_form(peer):
    """The constant-rate rotation with the gyro NaN on every second sample (a gyro read at half
    the rate): each gap takes the last reading, held (``GyroHold``: rss-ukf's rule), so the
    estimate still tracks the closed form within 0.1 deg, flagged ``MISSING`` on the gaps. Before,
    a gap turned the attitude by nothing: half the rotation lost."""
    w = np.array([0.3, -0.2, 2.0])
    dt, n = 0.005, 6000
    t = np.arange(n) * dt
    q0 = Rotation.from_euler("ZYZ", np.deg2rad([50.0, 35.0, 10.0]))
    rot = q0 * Rotation.from_rotvec(t[:, None] * w[None, :])
    gyro = np.tile(w, (n, 1))
    gyro[1::2] = np.nan
    s = SensorStream(t_s=t, accel_mps2=rot.inv().apply([0.0, 0.0, G]), mag_nT=rot.inv().apply(field_ned(0.0)),
                     gyro_rps=gyro)  # fmt: skip
    out = peer(config(s)).run(s)
    after = t >= 5.0
    want = q0 * Rotation.from_rotvec((t[:, None] + LEAD_SAMPLES[peer.name] * dt) * w[None, :])
    assert np.max(angle_deg(out.q_nb[after], want.as_quat(scalar_first=True)[after])) < 0.1
    assert np.all(out.quality[1::2] & Quality.MISSING) and not np.any(out.quality[2::2] & Quality.MISSING)


def test_gyro_hold_fills_a_short_gap_only_and_carries_over_chunks():
    """Within ``GAP_FACTOR`` (3) intervals of the last finite reading, that reading; beyond, NaN;
    before any reading, NaN; the last reading carries from one call to the next. (The sample at
    exactly 3 intervals is left out: 0.05 - 0.02 is 0.030000000000000002 in floating point.)"""
    from rssbench.filter.peers.common import GyroHold

    hold = GyroHold(0.01)
    t = np.arange(10) * 0.01
    g = np.full((10, 3), np.nan)
    g[2] = [1.0, 2.0, 3.0]
    out = hold.fill(t[:8], g[:8])
    assert np.all(np.isnan(out[:2])) and np.all(out[2:5] == [1.0, 2.0, 3.0]) and np.all(np.isnan(out[6:]))
    assert np.all(np.isnan(g[3]))  # the input is left alone
    hold.reset()
    hold.fill(t[:3], g[:3])  # the reading at 0.02 s ends the first chunk
    nxt = hold.fill(t[3:8], g[3:8])
    assert np.all(nxt[:2] == [1.0, 2.0, 3.0]) and np.all(np.isnan(nxt[3:]))
    one = GyroHold(0.01)
    one.fill(0.0, np.array([0.5, 0.0, 0.0]))
    assert np.all(one.fill(0.01, np.full(3, np.nan)) == [0.5, 0.0, 0.0])  # a single reading, as step gives


def noisy_stream(mag: bool = True, nan: bool = True) -> SensorStream:
    cols = generate(replace(baseline(), duration_s=12.0, mag=mag, seed=3))
    n = cols["t_s"].size
    accel = np.column_stack([cols[k] for k in ACCEL])
    gyro = np.column_stack([cols[k] for k in GYRO])
    m = np.column_stack([cols[k] for k in MAG]) if mag else None
    if nan:
        accel[[100, 101, 700], 1] = np.nan
        gyro[[300, 301, 302, 900], 2] = np.nan
        if mag:
            m[[500, 501, 1100], 0] = np.nan
    assert n > 1100
    return SensorStream(t_s=cols["t_s"], accel_mps2=accel, mag_nT=m, gyro_rps=gyro)


@pytest.mark.parametrize("peer", PEERS, ids=lambda c: c.name)
@pytest.mark.parametrize("mag", [True, False], ids=["mag", "no-mag"])
def test_run_equals_repeated_step_exactly(peer, mag):
    s = noisy_stream(mag=mag)
    f = peer(config(s, -6.0))
    out = f.run(s)
    f.reset()
    steps = [f.step(fr) for fr in s.frames()]
    for col, get in (
        ("q_nb", lambda e: e.q_nb), ("inc_rad", lambda e: e.inc_rad), ("azi_rad", lambda e: e.azi_rad),
        ("tf_rad", lambda e: e.tf_rad), ("inc_sigma_rad", lambda e: e.inc_sigma_rad),
        ("azi_sigma_rad", lambda e: e.azi_sigma_rad), ("tf_sigma_rad", lambda e: e.tf_sigma_rad),
        ("accel_filt_mps2", lambda e: e.accel_filt_mps2), ("quality", lambda e: e.quality),
        ("t_s", lambda e: e.t_s),
    ):  # fmt: skip
        np.testing.assert_array_equal(getattr(out, col), np.array([get(e) for e in steps]), err_msg=col)


@pytest.mark.parametrize("peer", PEERS, ids=lambda c: c.name)
def test_dropouts_are_flagged_and_never_give_nan(peer):
    s = noisy_stream()
    out = peer(config(s)).run(s)
    for i in (100, 101, 700, 300, 900, 500, 1100):
        assert out.quality[i] & Quality.MISSING, i
    assert not out.quality[50] & Quality.MISSING
    for col in (out.q_nb, out.inc_rad, out.azi_rad, out.tf_rad, out.accel_filt_mps2):
        assert np.all(np.isfinite(col))


@pytest.mark.parametrize("peer", PEERS, ids=lambda c: c.name)
def test_a_dropout_holds_the_attitude_of_a_sensor_at_rest(peer):
    """At rest (zero rate), a sample with a missing accelerometer, magnetometer or gyro leaves the
    estimate where it was."""
    rot = Rotation.from_euler("ZYZ", np.deg2rad([80.0, 50.0, 120.0]))
    accel, mag = sensors(rot, 0.0)
    n = 1500
    a, m, g = np.tile(accel, (n, 1)), np.tile(mag, (n, 1)), np.zeros((n, 3))
    a[1000] = np.nan
    m[1200] = np.nan
    g[1400] = np.nan
    s = SensorStream(t_s=np.arange(n) * 0.01, accel_mps2=a, mag_nT=m, gyro_rps=g)
    out = peer(config(s)).run(s)
    for i in (1000, 1200, 1400):
        assert out.quality[i] & Quality.MISSING
        assert angle_deg(out.q_nb[i : i + 1], out.q_nb[i - 1 : i])[0] < 1e-3


@pytest.mark.parametrize("peer", PEERS, ids=lambda c: c.name)
def test_no_gyro_is_refused_naming_the_columns(peer):
    s = noisy_stream(nan=False)
    s = SensorStream(t_s=s.t_s, accel_mps2=s.accel_mps2, mag_nT=s.mag_nT)
    f = peer(config(s))
    for call in (lambda: f.run(s), lambda: f.step(s.frame(0))):
        with pytest.raises(InputError, match="wx_rps, wy_rps, wz_rps"):
            call()


@pytest.mark.parametrize("peer", PEERS, ids=lambda c: c.name)
@pytest.mark.parametrize("inc", [50.0, 1.0])
def test_no_magnetometer_gives_inclination_and_an_unknown_azimuth(peer, inc):
    """The 6D attitude: inclination and toolface; the azimuth the placeholder 0, flagged."""
    rot = Rotation.from_euler("ZYZ", np.deg2rad([80.0, inc, 120.0]))
    accel, _ = sensors(rot, 0.0)
    n = 1500
    s = SensorStream(t_s=np.arange(n) * 0.01, accel_mps2=np.tile(accel, (n, 1)), gyro_rps=np.zeros((n, 3)))
    out = peer(config(s, -6.0)).run(s)
    assert np.all(out.quality & Quality.NO_MAGNETOMETER)
    np.testing.assert_array_equal(out.azi_rad, 0.0)
    a, i, _ = Rotation.from_quat(out.q_nb, scalar_first=True).as_euler("ZYZ").T
    assert np.max(np.abs(wrap_deg(np.rad2deg(a)))) < 1e-6  # the quaternion's azimuth is 0 too
    np.testing.assert_allclose(i, out.inc_rad, atol=1e-9)
    assert abs(np.rad2deg(out.inc_rad[-1]) - inc) < 0.1
    # the toolface of a near-vertical tool is A + T, here with the placeholder A = 0
    assert abs(wrap_deg(np.rad2deg(out.tf_rad[-1]) - 120.0)) < 0.1
    assert np.all(np.isnan(out.azi_sigma_rad))


@pytest.mark.parametrize("peer", PEERS, ids=lambda c: c.name)
def test_no_error_model_no_sigmas_and_settling_flagged(peer, tmp_path):
    from rssbench.filter.interface.output import SIGMA_COLUMNS, write_attitude

    s = noisy_stream(nan=False)
    a = s.accel_mps2.copy()
    a[:5] = np.nan  # nothing usable yet: settling
    s = SensorStream(t_s=s.t_s, accel_mps2=a, mag_nT=s.mag_nT, gyro_rps=s.gyro_rps)
    f = peer(config(s))
    out = f.run(s)
    assert f.has_sigma is False and out.meta["sigma"] == "none"
    assert np.all(out.quality[:5] & Quality.SETTLING)
    late = out.t_s > 5.0  # after imufusion's 3 s start-up
    assert not np.any(out.quality[late] & Quality.SETTLING)
    for sig in (out.inc_sigma_rad, out.azi_sigma_rad, out.tf_sigma_rad):
        assert np.all(np.isnan(sig))
    header = write_attitude(out, tmp_path / "x.csv").read_text().splitlines()[0]
    assert not any(c in header for c in SIGMA_COLUMNS)


@pytest.mark.parametrize("peer", PEERS, ids=lambda c: c.name)
def test_repeated_time_is_not_used(peer):
    s = noisy_stream(nan=False)
    f = peer(config(s))
    f.reset()
    first = f.step(s.frame(0))
    again = f.step(s.frame(0))
    assert again.quality & Quality.GAP and again.quality & Quality.MISSING
    np.testing.assert_array_equal(again.q_nb, first.q_nb)


def test_peer_names_and_summaries():
    assert VqfPeer.name == "vqf" and ImufusionPeer.name == "imufusion"
    assert "VQF" in VqfPeer.summary and "Fusion" in ImufusionPeer.summary
