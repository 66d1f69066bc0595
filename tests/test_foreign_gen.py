"""The independent stream generator (tests/foreign_gen.py) against closed-form physics: its
noise-free output gives back its truth through the survey equations (written here, not imported),
its lever-arm terms are w^2 r and w' r, its gyro is the truth's rate, and its factor matrix is
the one of issue 13."""

from __future__ import annotations

import ast
import itertools
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import pytest
from foreign_gen import (
    ACCEL,
    GYRO,
    MAG,
    ForeignScenario,
    attitude,
    baseline,
    factor_matrix,
    generate,
    noise_free,
    returned_matrix,
    returned_shocks,
    site,
    spin,
    write_csv,
)
from scipy.spatial.transform import Rotation

SHORT = 10.0  # seconds: every closed-form check holds sample by sample


def survey_deg(g: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The survey equations of ARCHITECTURE.md, written out: (I, magnetic A, T) in degrees."""
    gx, gy, gz = g.T
    bx, by, bz = b.T
    gn = np.sqrt(gx**2 + gy**2 + gz**2)
    gdotb = gx * bx + gy * by + gz * bz
    inc = np.arctan2(np.sqrt(gx**2 + gy**2), gz)
    azi = np.arctan2(gn * (gx * by - gy * bx), bz * gn**2 - gz * gdotb)
    tf = np.arctan2(gy, -gx)
    return np.rad2deg(inc), np.rad2deg(azi), np.rad2deg(tf)


def wrap_deg(x: np.ndarray) -> np.ndarray:
    return np.mod(x + 180.0, 360.0) - 180.0


def to_cross_section(b: np.ndarray, tf: np.ndarray) -> np.ndarray:
    """Tool-frame x, y turned by the toolface into the hole's cross-section: ``Rz(T) b`` (N, 2)."""
    c, s = np.cos(tf), np.sin(tf)
    return np.column_stack([c * b[:, 0] - s * b[:, 1], s * b[:, 0] + c * b[:, 1]])


def columns(cols: dict[str, np.ndarray], names: tuple[str, ...]) -> np.ndarray:
    return np.column_stack([cols[n] for n in names])


CASES = {
    "baseline": baseline(),
    "inc-1": replace(baseline(), inc_deg=1.0),
    "inc-89": replace(baseline(), inc_deg=89.0, azi_deg=10.0),
    "upside-down": replace(baseline(), inc_deg=170.0, azi_deg=300.0),
    "stick-slip": replace(baseline(), stick_slip=True),
    "roll-stabilised": replace(baseline(), roll_stabilised=True, tf0_deg=75.0),
    "build-and-walk": replace(baseline(), build_dps=0.5, walk_dps=-0.3, rate_hz=400.0),
    "33Hz-180rpm": replace(baseline(), rate_hz=33.0, rpm=180.0),
    "rotate-then-slide": replace(baseline(), slide_after_s=5.0),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_noise_free_stream_gives_back_its_truth_through_the_survey_equations(name, tmp_path):
    s = replace(noise_free(CASES[name]), duration_s=SHORT)
    cols = generate(s)
    # Through the file as well: the CSV must read back exactly.
    path = write_csv(cols, tmp_path / "s.csv")
    data = np.genfromtxt(path, delimiter=",", names=True)
    for key, v in cols.items():
        np.testing.assert_array_equal(data[key], v)
    inc, azi_mag, tf = survey_deg(columns(cols, ACCEL), columns(cols, MAG))
    tol = 1e-7
    assert np.max(np.abs(inc - cols["true_inc_deg"])) < tol
    # The truth is referred to true north: magnetic + declination (east positive).
    assert np.max(np.abs(wrap_deg(azi_mag + s.declination_deg - cols["true_azi_deg"]))) < tol
    assert np.max(np.abs(wrap_deg(tf - cols["true_tf_deg"]))) < tol


def test_truth_angles_are_the_attitude_of_c_nb_rz_ry_rz():
    s = replace(noise_free(baseline()), duration_s=1.0, build_dps=1.0, walk_dps=2.0)
    t = np.arange(100) / 100.0
    att = attitude(s, t)

    def rz(a):
        c, sn = np.cos(a), np.sin(a)
        return np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]])

    def ry(a):
        c, sn = np.cos(a), np.sin(a)
        return np.array([[c, 0.0, sn], [0.0, 1.0, 0.0], [-sn, 0.0, c]])

    for k in (0, 37, 99):
        want = rz(att["azi"][k]) @ ry(att["inc"][k]) @ rz(att["tf"][k])
        np.testing.assert_allclose(att["c_nb"][k], want, atol=1e-14)
    # and scipy agrees that the tool axis points along [sinI cosA, sinI sinA, cosI]
    axis = att["c_nb"][:, :, 2]
    i, a = att["inc"], att["azi"]
    np.testing.assert_allclose(
        axis, np.column_stack([np.sin(i) * np.cos(a), np.sin(i) * np.sin(a), np.cos(i)])
    )


def test_centripetal_term_is_w2_r_toward_the_axis():
    r = 0.05
    base = replace(noise_free(baseline()), duration_s=SHORT, rpm=150.0)
    with_r = columns(generate(replace(base, radius_m=r)), ACCEL)
    without = columns(generate(base), ACCEL)
    diff = with_r - without
    w = 150.0 * 2 * np.pi / 60.0
    np.testing.assert_allclose(np.linalg.norm(diff, axis=1), w * w * r, rtol=1e-10)
    # G = C^T g - a and the centripetal acceleration points to the axis (-x): +w^2 r on Gx
    np.testing.assert_allclose(diff[:, 0], w * w * r, rtol=1e-10)
    np.testing.assert_allclose(diff[:, 1:], 0.0, atol=1e-9)


def test_tangential_term_is_minus_alpha_r_in_stick_slip():
    r = 0.02
    base = replace(noise_free(baseline()), duration_s=SHORT, stick_slip=True)
    t = generate(base)["t_s"]
    diff = columns(generate(replace(base, radius_m=r)), ACCEL) - columns(generate(base), ACCEL)
    _, w, alpha = spin(base, t)
    np.testing.assert_allclose(diff[:, 0], w * w * r, atol=1e-12)
    np.testing.assert_allclose(diff[:, 1], -alpha * r, atol=1e-12)
    assert np.max(np.abs(alpha)) > 1.0  # the case does exercise the tangential term
    rpm = w * 60 / (2 * np.pi)
    assert rpm.min() == 0.0 and 199.0 < rpm.max() <= 200.0  # stick-slip 0-200 r/min


def test_spin_angle_is_the_integral_of_the_rate():
    s = replace(baseline(), stick_slip=True)
    t = np.linspace(0.0, 23.0, 230001)
    theta, w, alpha = spin(s, t)
    dt = t[1] - t[0]
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * dt)])
    np.testing.assert_allclose(theta, integral, atol=1e-6)
    # alpha jumps where a slip starts and ends: compare away from those samples
    edge = np.flatnonzero(np.diff(w > 0))
    keep = np.ones(t.size, dtype=bool)
    for k in (-1, 0, 1, 2):
        keep[np.clip(edge + k, 0, t.size - 1)] = False
    keep[[0, -1]] = False
    np.testing.assert_allclose(np.gradient(w, dt)[keep], alpha[keep], atol=1e-4)


def test_gyro_is_the_truths_body_rate_plus_the_earth_rate():
    s = replace(noise_free(baseline()), duration_s=SHORT, build_dps=0.5, walk_dps=0.4, rate_hz=400.0)
    cols = generate(replace(s, earth_rate=False))
    gyro = columns(cols, GYRO)
    # The body rate from the truth's attitudes: the rotation from sample k-1 to k+1, in the body,
    # over 2 dt (exact for the spin; the lateral terms turn with it, (w dt)^2/6 = 2e-4 of them).
    r = Rotation.from_euler("ZYZ", np.deg2rad(columns(cols, ("true_azi_deg", "true_inc_deg", "true_tf_deg"))))
    dt = 1.0 / s.rate_hz
    w_num = (r[:-2].inv() * r[2:]).as_rotvec() / (2 * dt)
    np.testing.assert_allclose(gyro[1:-1], w_num, rtol=0, atol=1e-5)
    # Constant spin, no build: the gyro is [0, 0, w] and the toolface advances by w dt exactly.
    steady = generate(replace(noise_free(baseline()), duration_s=SHORT, earth_rate=False))
    w = 120 * 2 * np.pi / 60
    np.testing.assert_allclose(columns(steady, GYRO), np.tile([0.0, 0.0, w], (len(steady["t_s"]), 1)))
    np.testing.assert_allclose(
        np.abs(wrap_deg(np.diff(steady["true_tf_deg"]) - np.rad2deg(w) / 100.0)), 0.0, atol=1e-9
    )
    # The earth rate, in the tool frame: |W| and its vertical part -W sin(lat) along NED z.
    with_earth = columns(generate(replace(s, rpm=0.0, build_dps=0.0, walk_dps=0.0)), GYRO)
    att = attitude(replace(s, rpm=0.0, build_dps=0.0, walk_dps=0.0), cols["t_s"])
    w_n = np.einsum("nij,nj->ni", att["c_nb"], with_earth)
    lat, earth = np.deg2rad(s.latitude_deg), 7.2921150e-5
    want = np.tile([earth * np.cos(lat), 0.0, -earth * np.sin(lat)], (len(w_n), 1))
    np.testing.assert_allclose(w_n, want, atol=1e-15)


def test_sensor_errors_and_disturbances_have_their_stated_size():
    b = replace(baseline(), duration_s=60.0)
    clean = columns(generate(noise_free(b)), ACCEL)
    g = b.g_mps2
    # Bias alone: a constant 0.01 g on each axis, either sign.
    biased = columns(generate(replace(noise_free(b), accel_bias_g=0.01)), ACCEL) - clean
    np.testing.assert_allclose(np.abs(biased), 0.01 * g, rtol=1e-9)
    # Scale factor alone: each axis times 1 +- 0.5 %.
    scaled = columns(generate(replace(noise_free(b), accel_scale=0.005)), ACCEL)
    big = np.abs(clean) > 1.0
    np.testing.assert_allclose(np.abs(scaled[big] / clean[big] - 1.0), 0.005, rtol=1e-6)
    # Misalignment alone: a reading moved by 0.2 deg-sized cross terms, the norm kept to first order.
    mis = columns(generate(replace(noise_free(b), accel_misalign_deg=0.2)), ACCEL)
    assert 0.0 < np.max(np.linalg.norm(mis - clean, axis=1)) <= np.sqrt(2) * np.deg2rad(0.2) * g * 1.0001 * 2
    # Vibration: 3x rotary at amplitude 0.5 g (RMS 0.5/sqrt 2 g per lateral axis) + 0.1 g white.
    vib = columns(generate(replace(noise_free(b), vib_3x_g=0.5, vib_white_g=0.1)), ACCEL) - clean
    rms = np.sqrt(np.mean(vib**2, axis=0)) / g
    want = np.sqrt(0.5**2 / 2 + 0.1**2)
    np.testing.assert_allclose(rms[:2], want, rtol=0.02)
    assert rms[2] == 0.0  # lateral only
    # Its narrow-band part sits at 3x the rotary frequency (120 r/min: 6 Hz).
    only3x = columns(generate(replace(noise_free(b), vib_3x_g=0.5)), ACCEL) - clean
    f = np.fft.rfftfreq(only3x.shape[0], 1 / b.rate_hz)
    spec = np.abs(np.fft.rfft(only3x[:, 0])) ** 2
    assert abs(f[np.argmax(spec)] - 6.0) < 0.5
    # Shocks: 5 g half-sines, seen near their peak at 400 Hz.
    s400 = replace(noise_free(b), rate_hz=400.0, shock_g=5.0)
    shock = columns(generate(s400), ACCEL) - columns(generate(noise_free(replace(b, rate_hz=400.0))), ACCEL)
    peak = np.max(np.linalg.norm(shock, axis=1)) / g
    assert 4.5 < peak <= 5.0 + 1e-9


def test_a_returned_shock_gives_back_its_velocity_and_rings_at_its_mode():
    """One 5 g, 20 ms push at 0.5 s, 0.3 rad in the hole's cross-section, on a tool turning at
    120 r/min, sampled at 4 kHz: taken back to the cross-section and integrated, the velocity
    and the displacement return to rest; the collar stays inside an 8.5 in hole's 22.2 mm of
    clearance; its ringing is the damped mode (``w_d = w_n sqrt(1 - zeta^2)``, the logarithmic
    decrement ``2 pi zeta / sqrt(1 - zeta^2)``). Without the return the pulse keeps its impulse."""
    s = replace(noise_free(baseline()), shock_g=5.0, shock_return_hz=5.0, lateral_damping_ratio=0.2)
    fs = 4000.0
    t = np.arange(round(3.0 * fs)) / fs
    tf = 4.0 * np.pi * t
    a = returned_shocks(s, t, np.array([0.5]), np.array([0.3]), tf)
    assert np.all(a[:, 2] == 0.0)
    h = to_cross_section(a, tf)
    v = np.cumsum((h[1:] + h[:-1]) / 2.0, axis=0) / fs
    x = np.cumsum((v[1:] + v[:-1]) / 2.0, axis=0) / fs
    impulse = 2.0 * 5.0 * s.g_mps2 * 0.02 / np.pi
    k = np.argmax(np.linalg.norm(v, axis=1))
    assert abs(np.arctan2(v[k, 1], v[k, 0]) - 0.3) < 1e-6  # along the push
    assert 0.5 * impulse < np.linalg.norm(v[k]) < impulse
    peak = np.max(np.linalg.norm(x, axis=1))
    assert 0.005 < peak < 0.0222
    # (what is left is the trapezoids' error: without the return it would be 0.6 m/s and 1.5 m)
    assert np.linalg.norm(v[-1]) < 1e-3 * impulse and np.linalg.norm(x[-1]) < 0.05 * peak
    # After the push, the ringing along it: zero crossings pi / w_d apart, peaks decaying by the
    # logarithmic decrement.
    along = (h @ np.array([np.cos(0.3), np.sin(0.3)]))[t > 0.53]
    crossings = np.flatnonzero(np.diff(np.sign(along)) != 0)[:6] / fs
    wd = 2.0 * np.pi * 5.0 * np.sqrt(1.0 - 0.2**2)
    np.testing.assert_allclose(np.diff(crossings), np.pi / wd, rtol=0.01)
    idx = np.round(crossings * fs).astype(int)
    peaks = [np.max(np.abs(along[i:j])) for i, j in itertools.pairwise(idx)]
    decrement = 2.0 * np.pi * 0.2 / np.sqrt(1.0 - 0.2**2)
    np.testing.assert_allclose(np.log(peaks[0] / peaks[2]), decrement, rtol=0.02)
    # The stress without the return: a half-sine's impulse, kept (seed 0 draws one shock: the
    # generator's first draw is the count, as here).
    s0 = replace(s, shock_return_hz=0.0, rate_hz=fs, duration_s=3.0, shock_rate_hz=0.5, seed=0)
    assert np.random.default_rng(0).poisson(0.5 * 3.0) == 1
    clean = columns(generate(replace(s0, shock_g=0.0)), ACCEL)
    pushed = clean - columns(generate(s0), ACCEL)  # G = C^T g - a: the push is -dG
    h0 = to_cross_section(pushed, np.deg2rad(generate(s0)["true_tf_deg"]))
    assert 0.98 * impulse < np.linalg.norm(np.sum(h0, axis=0) / fs) < 1.01 * impulse


def test_returned_white_vibration_keeps_its_level_and_the_collar_in_its_hole():
    """The white lateral vibration through the lateral mode: still 0.1 g RMS per axis, but its
    power below 1 Hz gone and the collar's velocity bounded, where the flat one walks."""
    b = replace(noise_free(baseline()), vib_white_g=0.1)
    out = {}
    for hz in (0.0, 5.0):
        s = replace(b, vib_white_return_hz=hz)
        cols = generate(s)
        a = columns(generate(replace(s, vib_white_g=0.0)), ACCEL) - columns(cols, ACCEL)  # -dG
        h = to_cross_section(a, np.deg2rad(cols["true_tf_deg"]))
        f = np.fft.rfftfreq(h.shape[0], 1.0 / s.rate_hz)
        low = np.mean(np.abs(np.fft.rfft(h, axis=0)[f < 1.0]) ** 2)
        v = np.cumsum(h, axis=0) / s.rate_hz
        out[hz] = (np.sqrt(np.mean(a[:, :2] ** 2, axis=0)) / s.g_mps2, low, np.max(np.abs(v)))
        assert np.all(a[:, 2] == 0.0)
    np.testing.assert_allclose(out[5.0][0], 0.1, rtol=0.03)
    assert out[5.0][1] < 1e-3 * out[0.0][1]
    assert out[5.0][2] < 0.1 < 0.5 < out[0.0][2]


def test_optional_channels_and_the_site():
    assert not any(k in generate(replace(baseline(), duration_s=1.0, gyro=False)) for k in GYRO)
    assert not any(k in generate(replace(baseline(), duration_s=1.0, mag=False)) for k in MAG)
    s = baseline()
    assert site(s) == {"field_nT": 53000.0, "dip_deg": 53.0, "declination_deg": -6.0, "latitude_deg": 36.0}
    assert (s.field_nT, s.dip_deg, s.declination_deg) == (53000.0, 53.0, -6.0)
    # Same seed, same stream; another seed, another.
    a = generate(replace(s, duration_s=2.0))
    np.testing.assert_array_equal(a["ax_mps2"], generate(replace(s, duration_s=2.0))["ax_mps2"])
    assert not np.array_equal(a["ax_mps2"], generate(replace(s, duration_s=2.0, seed=1))["ax_mps2"])


def test_a_sliding_tool_comes_to_rest_and_keeps_its_rectified_vibration():
    """Rotate, then slide: the rate ramps linearly to zero over ``slide_ramp_s`` and stays there,
    the angle is its integral (trapezoid, to 1e-6 rad), the angular acceleration its derivative;
    while sliding the accelerometer carries the rectified vibration as a mean of -offset g along
    tool x (gravity convention: the reading is gravity less the acceleration)."""
    s = replace(baseline(), slide_after_s=4.0, slide_ramp_s=1.0)
    t = np.linspace(0.0, 8.0, 80001)
    theta, w, alpha = spin(s, t)
    dt = t[1] - t[0]
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * dt)])
    np.testing.assert_allclose(theta, integral, atol=1e-6)
    w0 = 120.0 * 2.0 * np.pi / 60.0
    assert np.all(w[t < 4.0] == w0) and np.all(w[t >= 5.0] == 0.0)
    assert theta[-1] == pytest.approx(w0 * 4.0 + w0 * 0.5)
    inner = (t > 4.001) & (t < 4.999)
    np.testing.assert_allclose(np.gradient(w, dt)[inner], alpha[inner], atol=1e-6)
    quiet = replace(noise_free(s), slide_offset_g=0.05, duration_s=8.0)
    loud = generate(quiet)
    still = generate(replace(quiet, slide_offset_g=0.0))
    sliding = loud["t_s"] >= 5.0
    d = loud["ax_mps2"] - still["ax_mps2"]
    np.testing.assert_allclose(d[sliding], -0.05 * quiet.g_mps2, atol=1e-12)
    np.testing.assert_allclose(d[~sliding], 0.0, atol=0.0)


def test_factor_matrix_is_issue_13s():
    m = factor_matrix()
    b = m["baseline"]
    assert (b.roll_stabilised, b.rpm, b.inc_deg, b.rate_hz) == (False, 120.0, 35.0, 100.0)
    assert b.gyro and b.mag
    assert (b.gyro_bias_dps > 0, b.vib_3x_g, b.vib_white_g, b.duration_s >= 60.0) == (True, 0.5, 0.1, True)
    want = {
        "radius-0.02m": {"radius_m": 0.02},
        "radius-0.05m": {"radius_m": 0.05},
        "rate-33Hz": {"rate_hz": 33.0},
        "rate-400Hz": {"rate_hz": 400.0},
        "steady-60rpm": {"rpm": 60.0},
        "steady-180rpm": {"rpm": 180.0},
        "stick-slip-0-200rpm": {"stick_slip": True},
        "bias-0.01g": {"accel_bias_g": 0.01},
        "scale-0.5pct": {"accel_scale": 0.005},
        "misalign-0.2deg": {"accel_misalign_deg": 0.2},
        "no-gyro": {"gyro": False},
        "no-mag": {"mag": False},
        "vib-0.1g": {"vib_3x_g": 0.1},
        "vib-2g": {"vib_3x_g": 2.0},
        "shocks-5g": {"shock_g": 5.0},
        "inc-1deg": {"inc_deg": 1.0},
        "mag-hard-iron": {"mag_bias_nT": (150.0, -100.0, 300.0)},
        "inc-45deg": {"inc_deg": 45.0},
        "inc-89deg": {"inc_deg": 89.0},
        "roll-stabilised": {"roll_stabilised": True},
        "build-0.02dps": {"build_dps": 0.02},
        "rotate-then-slide": {"slide_after_s": 30.0, "slide_offset_g": 0.02},
    }
    assert set(m) == {"baseline", *want}
    base = asdict(b)
    for name, changed in want.items():
        diff = {k: v for k, v in asdict(m[name]).items() if base[k] != v}
        assert diff == changed, name
    assert isinstance(b, ForeignScenario)
    # the returned matrix: the same streams, the lateral mode under the white vibration and shocks
    r = returned_matrix()
    assert set(r) == set(m)
    for name, s in r.items():
        diff = {k: v for k, v in asdict(s).items() if asdict(m[name])[k] != v}
        assert diff == {"vib_white_return_hz": 5.0, "shock_return_hz": 5.0}, name


def test_generator_is_independent_of_the_project():
    tree = ast.parse(Path(__file__).with_name("foreign_gen.py").read_text())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            imported.add((node.module or "").split(".")[0])
    assert imported <= {"__future__", "dataclasses", "pathlib", "numpy", "scipy"}, imported
