"""rss-ukf: the improved filter on MuJoCo streams with known answers, and its ablation switches."""

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation
from simkit import ideal_sensors, known_field

from rssbench.filter.geometry.attitude import (
    quat_multiply,
    quat_to_survey,
    rotate_to_body,
    rotate_to_nav,
    rotvec_to_quat,
    wrap_pi,
)
from rssbench.filter.interface.base import FilterConfig
from rssbench.filter.kernels.rss import FastRssUKF
from rssbench.filter.metrics.truth import attitude_errors, sigma_coverage
from rssbench.filter.registry import make_filter
from rssbench.filter.rss_ukf import RssUKF, RssUKFParams
from rssbench.sim.mujoco_sim import BhaSimulator
from rssbench.sim.scenario import (
    BitSpec,
    DriveSpec,
    HoleSpec,
    RibSpec,
    Scenario,
    SensorSpec,
)
from rssbench.sim.stream import Quality, SensorStream, Truth


@pytest.fixture(scope="module")
def spinning() -> SensorStream:
    """Strapdown, 20 mm off axis, 150 r/min, no vibration or sensor errors: only the rotation,
    the centripetal acceleration and the sensors' filter delay stand between raw and truth."""
    s = Scenario(
        duration_s=15.0,
        drive=DriveSpec(rpm=150.0),
        ribs=RibSpec(enabled=False),
        bit=BitSpec(wob_kN=0.0, mesh_axial=0.0, mesh_lateral=0.0),
        hole=HoleSpec(inc_deg=30.0, azi_deg=84.0),
        sensor=ideal_sensors(mounting="strapdown", radial_offset_m=0.02),
    )
    return BhaSimulator(known_field(s)).simulate()  # the filter's own error: the field it is handed


def errors(stream, params=None, settle=5.0, **options):
    cfg = FilterConfig.from_stream(stream)
    if options:
        cfg = FilterConfig.from_stream(stream, options={**cfg.options, **options})
    out = RssUKF(cfg, params).run(stream)
    return out, attitude_errors(out, stream.truth, stream.t_s, settle, cfg.declination_rad)


def test_tracks_a_spinning_off_axis_sensor(spinning):
    raw = make_filter("raw", FilterConfig.from_stream(spinning)).run(spinning)
    e_raw = attitude_errors(
        raw, spinning.truth, spinning.t_s, 5.0, np.deg2rad(spinning.meta["declination_deg"])
    )
    _, e = errors(spinning)
    assert e_raw["inc"].rms_deg > 10.0  # the centripetal 4.9 m/s^2 ruins the raw survey
    assert e["inc"].rms_deg < 0.1
    assert e["azi"].rms_deg < 0.2
    assert e["tf"].rms_deg < 0.1


def test_each_model_part_is_what_fixes_its_error(spinning):
    omega = 2 * np.pi * 150 / 60
    _, no_delay = errors(spinning, RssUKFParams(use_delay=False))
    # without the delay the toolface lags by exactly omega x the chain's group delay
    assert abs(no_delay["tf"].bias_deg) == pytest.approx(
        np.rad2deg(omega * spinning.meta["sensor_delay_s"]), rel=0.05
    )
    _, no_lever = errors(spinning, RssUKFParams(use_centripetal=False))
    _, full = errors(spinning)
    assert no_lever["inc"].rms_deg > 10 * full["inc"].rms_deg


def test_a_delay_every_chain_shares_only_carries_the_estimate_to_its_time_stamp(spinning):
    """A tool whose accelerometer, magnetometer and gyro share one anti-alias filter has no
    relative delay: the attitude the filter carries is the gyro's, that long ago, and only the
    estimate is carried forward, ``q ⊗ exp(w d)``. Its inclination and azimuth are then those of
    the run told of no delay at all (a turn about the tool axis leaves them alone, and the lead's
    lateral part is the earth rate's, 1e-6 rad), and that run's toolface lag, omega x d, is gone.
    Treating the gyro as undelayed (the model before ``gyro_delay_s``) predicts the readings 2 d
    apart from the attitude the gyro carried: its inclination differs from the no-delay run's."""
    d = spinning.meta["sensor_delay_s"]
    omega = 2 * np.pi * 150 / 60
    shared = dict(sensor_delay_s=d, mag_delay_s=d, gyro_delay_s=d)
    out_s, e_s = errors(spinning, **shared)
    out_n, e_n = errors(spinning, sensor_delay_s=0.0, mag_delay_s=0.0, gyro_delay_s=0.0)
    out_u, _ = errors(spinning, sensor_delay_s=d, mag_delay_s=d, gyro_delay_s=0.0)
    keep = spinning.t_s > 2.0
    np.testing.assert_allclose(out_s.inc_rad[keep], out_n.inc_rad[keep], rtol=0, atol=1e-6)
    np.testing.assert_allclose(np.angle(np.exp(1j * (out_s.azi_rad - out_n.azi_rad)))[keep], 0.0, atol=1e-6)
    assert np.max(np.abs(out_u.inc_rad - out_n.inc_rad)[keep]) > 1e-5  # 10x the tolerance above
    assert abs(e_n["tf"].bias_deg) == pytest.approx(np.rad2deg(omega * d), rel=0.05)
    assert abs(e_s["tf"].bias_deg) < 0.05 * np.rad2deg(omega * d)
    # the compiled twin carries the same lead
    fast = FastRssUKF(
        FilterConfig.from_stream(spinning, options={**FilterConfig.from_stream(spinning).options, **shared})
    )
    np.testing.assert_allclose(fast.run(spinning).q_nb, out_s.q_nb, rtol=0, atol=1e-8)


def test_the_gyros_own_delay_matters_where_the_rate_changes():
    """On a steady spin the gyro's delay is only a relabelling of time; where the rate changes it
    is not. A spin swinging 120 +- 80 r/min every 1.5 s, error-free sensors 20 mm off axis:
    - every chain 10.3 ms late: told so (the attitude carried at the gyro's time, the estimate
      led to its stamp), inclination and toolface are better than with the gyro taken as current
      (the model before ``gyro_delay_s``);
    - the accelerometer's readings one more sample (10 ms) late (shifted whole: an interpolated
      shift would shrink the turning gravity vector and bias the tilt): told its delay, the
      toolface is better than with the gyro taken as current, and both far better than with the
      10 ms not told at all."""
    s = Scenario(
        duration_s=15.0,
        drive=DriveSpec(mode="prescribed", rpm=120.0, rpm_swing=80.0, rpm_swing_period_s=1.5),
        ribs=RibSpec(enabled=False),
        bit=BitSpec(wob_kN=0.0, mesh_axial=0.0, mesh_lateral=0.0),
        hole=HoleSpec(inc_deg=30.0, azi_deg=84.0),
        sensor=ideal_sensors(mounting="strapdown", radial_offset_m=0.02),
    )
    swing = BhaSimulator(known_field(s)).simulate()
    d = swing.meta["sensor_delay_s"]
    assert swing.meta["gyro_delay_s"] == pytest.approx(d, rel=1e-3)
    _, right = errors(swing, sensor_delay_s=d, mag_delay_s=d, gyro_delay_s=d)
    _, gyro_current = errors(swing, sensor_delay_s=d, mag_delay_s=d, gyro_delay_s=0.0)
    assert right["inc"].rms_deg < 0.7 * gyro_current["inc"].rms_deg, (right["inc"], gyro_current["inc"])
    assert right["tf"].rms_deg < 0.85 * gyro_current["tf"].rms_deg, (right["tf"], gyro_current["tf"])
    extra = float(swing.t_s[1] - swing.t_s[0])
    late = replace(swing, accel_mps2=np.vstack([swing.accel_mps2[:1], swing.accel_mps2[:-1]]))
    _, right = errors(late, sensor_delay_s=d + extra, mag_delay_s=d, gyro_delay_s=d)
    _, gyro_current = errors(late, sensor_delay_s=d + extra, mag_delay_s=d, gyro_delay_s=0.0)
    _, untold = errors(late, sensor_delay_s=d, mag_delay_s=d, gyro_delay_s=d)
    assert right["tf"].rms_deg < 0.85 * gyro_current["tf"].rms_deg, (right["tf"], gyro_current["tf"])
    assert (
        right["inc"].rms_deg < 0.3 * untold["inc"].rms_deg
        and right["tf"].rms_deg < 0.3 * untold["tf"].rms_deg
    )


def test_without_a_gyro_the_rate_comes_from_the_magnetometer(spinning):
    no_gyro = SensorStream(
        t_s=spinning.t_s,
        accel_mps2=spinning.accel_mps2,
        mag_nT=spinning.mag_nT,
        rpm=spinning.rpm,
        truth=spinning.truth,
        meta=spinning.meta,
    )
    _, e = errors(no_gyro)
    # the rate is the derivative of the (delayed) magnetic toolface: coarser than a gyro
    assert e["inc"].rms_deg < 3.0 and e["tf"].rms_deg < 1.0


def test_without_a_magnetometer_inclination_and_toolface_still_work(spinning):
    no_mag = SensorStream(
        t_s=spinning.t_s,
        accel_mps2=spinning.accel_mps2,
        gyro_rps=spinning.gyro_rps,
        rpm=spinning.rpm,
        truth=spinning.truth,
        meta=spinning.meta,
    )
    out, e = errors(no_mag)
    assert e["inc"].rms_deg < 0.1 and e["tf"].rms_deg < 0.1
    assert np.all(out.quality & Quality.NO_MAGNETOMETER)


def test_missing_samples_gate_and_run_equals_step(spinning):
    """With the gate on (off by default, see the ablation) an impact spike in an accelerometer
    measurement of gravity is de-weighted; as the velocity state's input (the default) it adds
    0.8 m/s for one sample, against a velocity of 0.1 m/s spread for a second: it barely moves
    the attitude either."""
    n = 600
    accel = spinning.accel_mps2[:n].copy()
    accel[[0, 300, 301]] = np.nan
    accel[400] += 80.0  # a wall-impact spike
    s = SensorStream(
        t_s=spinning.t_s[:n],
        accel_mps2=accel,
        mag_nT=spinning.mag_nT[:n],
        gyro_rps=spinning.gyro_rps[:n],
        rpm=spinning.rpm[:n],
        meta=spinning.meta,
    )
    cfg = FilterConfig.from_stream(s)
    default = RssUKF(cfg).run(s)
    assert abs(default.inc_rad[401] - default.inc_rad[399]) < np.deg2rad(0.5)
    f = RssUKF(cfg, RssUKFParams(use_gate=True, use_velocity_state=False))
    out = f.run(s)
    assert out.quality[300] & Quality.MISSING and out.quality[301] & Quality.MISSING
    # Before the first usable sample: a finite "know nothing" estimate (sigma pi), flagged.
    assert np.all(np.isfinite(out.inc_rad)) and out.inc_sigma_rad[0] == pytest.approx(np.pi)
    assert out.quality[0] & Quality.MISSING and out.quality[0] & Quality.SETTLING
    # the coarse alignment (gyro_align_s, 1 s by default) ends at the first sample after 1 s
    first = int(np.flatnonzero(~out.quality & Quality.SETTLING)[0])
    assert s.t_s[first] - s.t_s[1] == pytest.approx(RssUKFParams().gyro_align_s, abs=0.011)
    assert np.all(out.quality[:first] & Quality.SETTLING) and out.inc_sigma_rad[first] < 0.5
    assert out.quality[400] & Quality.GATED
    assert abs(out.inc_rad[401] - out.inc_rad[399]) < np.deg2rad(0.5)  # the spike barely moved it
    f.reset()
    live = [f.step(fr) for fr in s.frames()]
    np.testing.assert_array_equal(out.inc_rad, [e.inc_rad for e in live])
    np.testing.assert_array_equal(out.q_nb, [e.q_nb for e in live])


def test_rts_smoother_beats_the_forward_filter_and_is_offline_only(spinning):
    from rssbench.errors import InputError
    from rssbench.filter.rss_rts import RssRTS

    noisy = BhaSimulator(
        known_field(
            Scenario(
                duration_s=15.0,
                drive=DriveSpec(rpm=150.0),
                hole=HoleSpec(inc_deg=30.0, azi_deg=84.0),
                sensor=SensorSpec(mounting="strapdown", radial_offset_m=0.02),
            )
        )
    ).simulate()  # ribs steering, vibration and the default sensor errors (the site's field known)
    cfg = FilterConfig.from_stream(noisy)
    decl = cfg.declination_rad
    fwd = attitude_errors(RssUKF(cfg).run(noisy), noisy.truth, noisy.t_s, 5.0, decl)
    smooth_out = RssRTS(cfg).run(noisy)
    smooth = attitude_errors(smooth_out, noisy.truth, noisy.t_s, 5.0, decl)
    assert smooth["inc"].rms_deg < fwd["inc"].rms_deg
    assert smooth["azi"].rms_deg < fwd["azi"].rms_deg
    assert np.all(np.isfinite(smooth_out.inc_sigma_rad))
    # the smoothed sigma is smaller than the forward one (two passes of information)
    fwd_out = RssUKF(cfg).run(noisy)
    assert np.median(smooth_out.inc_sigma_rad) < np.median(fwd_out.inc_sigma_rad)
    with pytest.raises(InputError, match="offline smoother"):
        RssRTS(cfg).step(noisy.frame(0))
    # on the error-free stream it is as good as the forward filter
    ideal_cfg = FilterConfig.from_stream(spinning)
    e = attitude_errors(
        RssRTS(ideal_cfg).run(spinning), spinning.truth, spinning.t_s, 5.0, ideal_cfg.declination_rad
    )
    assert e["inc"].rms_deg < 0.1 and e["tf"].rms_deg < 0.1


def test_a_disturbed_magnetometer_is_flagged_and_not_used(spinning):
    """A block of drill-string magnetisation (5,000 nT on the tool axis): flagged MAG_DISTURBED,
    the update falls back to the accelerometer and the gyro carries the azimuth through."""
    mag = spinning.mag_nT.copy()
    block = slice(800, 1100)
    mag[block, 2] += 5000.0
    s = SensorStream(
        t_s=spinning.t_s,
        accel_mps2=spinning.accel_mps2,
        mag_nT=mag,
        gyro_rps=spinning.gyro_rps,
        rpm=spinning.rpm,
        truth=spinning.truth,
        meta=spinning.meta,
    )
    cfg = FilterConfig.from_stream(s)
    out = RssUKF(cfg).run(s)
    flagged = (out.quality & Quality.MAG_DISTURBED) != 0
    assert flagged[block].mean() > 0.95
    assert flagged[:800].mean() < 0.01 and flagged[1100:].mean() < 0.01
    azi_err = np.rad2deg(np.abs(np.angle(np.exp(1j * (out.azi_rad[block] - spinning.truth.azi_rad[block])))))
    assert azi_err.max() < 0.5
    raw = make_filter("raw", cfg).run(s)
    raw_err = np.rad2deg(np.abs(np.angle(np.exp(1j * (raw.azi_rad[block] - spinning.truth.azi_rad[block])))))
    assert np.median(raw_err) > 3.0  # the disturbance really moves a plain survey


@settings(max_examples=6, deadline=None)
@given(
    inc=st.floats(2.0, 95.0),
    azi=st.floats(0.0, 359.0),
    rpm=st.floats(0.0, 200.0),
    mounting=st.sampled_from(["strapdown", "roll-stabilised"]),
    seed=st.integers(0, 1000),
)
def test_hypothesis_never_nan_and_covariance_stays_positive_definite(inc, azi, rpm, mounting, seed):
    """Random scenarios with every kind of bad input put in: non-finite samples (the first among
    them), saturated readings, a gap in time, a disturbed magnetometer. The filter keeps running,
    flags each, never emits NaN, and its covariance stays symmetric positive definite."""
    s = Scenario(
        duration_s=3.0,
        seed=seed,
        drive=DriveSpec(rpm=rpm),
        hole=HoleSpec(inc_deg=inc, azi_deg=azi),
        sensor=SensorSpec(mounting=mounting),
    )
    clean = BhaSimulator(s).simulate()
    rng = np.random.default_rng(seed)
    n = len(clean)
    keep = np.ones(n, dtype=bool)
    keep[150:180] = False  # a 0.3 s gap
    accel, mag = clean.accel_mps2.copy(), clean.mag_nT.copy()
    bad = np.unique(np.concatenate([[0], rng.integers(1, n, 5)]))
    accel[bad, rng.integers(0, 3, bad.size)] = np.nan
    sat = np.setdiff1d(rng.integers(1, n, 4), bad)
    accel[sat, 0] = clean.meta["accel_range_mps2"]  # a clipped axis
    mag[220:240] *= 1.3  # a magnetised collar passing: total field 30% high
    stream = SensorStream(
        t_s=clean.t_s[keep], accel_mps2=accel[keep], mag_nT=mag[keep], gyro_rps=clean.gyro_rps[keep],
        rpm=clean.rpm[keep], meta=clean.meta,
    )  # fmt: skip
    index = np.cumsum(keep) - 1  # original sample -> row of the stream
    f = RssUKF(FilterConfig.from_stream(stream))
    out = f.run(stream)
    for name in ("q_nb", "inc_rad", "azi_rad", "tf_rad", "inc_sigma_rad", "azi_sigma_rad", "tf_sigma_rad"):
        assert np.all(np.isfinite(getattr(out, name))), name
    q = out.quality
    assert np.all(q[index[bad[keep[bad]]]] & Quality.MISSING)
    assert np.all(q[index[sat[keep[sat]]]] & Quality.SATURATED)
    assert q[index[180]] & Quality.GAP and not np.any(q[index[181] :] & Quality.GAP)
    assert np.any(q[index[220] : index[240]] & Quality.MAG_DISTURBED)
    p = f.ukf.P
    np.testing.assert_allclose(p, p.T, atol=0)
    assert np.linalg.eigvalsh(p).min() > 0.0


def test_without_a_field_model_the_reference_is_learnt_from_attitude_free_terms(spinning):
    """A foreign file with no site data: the reference total field and dip come from |B| and
    <G . B> (independent of the attitude), so they match the simulated IGRF field closely and
    the inclination does not depend on how good the first sample's attitude was."""
    site = ("total_field_nT", "dip_deg", "declination_deg")
    meta = {k: v for k, v in spinning.meta.items() if k not in site}
    s = SensorStream(
        t_s=spinning.t_s, accel_mps2=spinning.accel_mps2, mag_nT=spinning.mag_nT,
        gyro_rps=spinning.gyro_rps, rpm=spinning.rpm, truth=spinning.truth, meta=meta,
    )  # fmt: skip
    cfg = FilterConfig.from_stream(s)
    assert "field_ned_nT" not in cfg.options
    f = RssUKF(cfg)
    out = f.run(s)
    b = f._b_n
    assert np.linalg.norm(b) == pytest.approx(spinning.meta["total_field_nT"], rel=1e-3)
    assert np.rad2deg(np.arcsin(b[2] / np.linalg.norm(b))) == pytest.approx(spinning.meta["dip_deg"], abs=0.2)
    e = attitude_errors(out, s.truth, s.t_s, 5.0, None)
    assert e["inc"].rms_deg < 0.3  # 0.1 with the field model given: the reference moves while learnt


def test_heading_only_magnetometer_keeps_its_errors_out_of_the_tilt():
    """A tool that does not turn (sliding) with a magnetometer that has the ISCWSA errors: fused
    as a full vector, the field's direction error turns the attitude about the tool axis (gravity
    toolface); fused as a heading only, it cannot. (With the accelerometer as a measurement of
    gravity: with the velocity state, the default, the full vector's pull measures the same as
    the heading's, 0.17 deg, both left to the accelerometer's own misalignment.)"""
    from rssbench.sim.scenario import load_scenario, with_overrides

    s = known_field(with_overrides(load_scenario("sliding"), duration_s=30.0))
    # without the gyro's turn-on bias (on by default since issue 17): a tool that does not turn
    # has not learnt it in 30 s, and its tilt would hide what this test compares
    s = replace(s, sensor=replace(s.sensor, gyro=replace(s.sensor.gyro, bias_rps=0.0)))
    stream = BhaSimulator(s).simulate()
    _, full = errors(stream, RssUKFParams(use_velocity_state=False), settle=10.0)
    _, heading = errors(stream, RssUKFParams(mag_heading_only=True, use_velocity_state=False), settle=10.0)
    assert heading["tf"].rms_deg < 0.7 * full["tf"].rms_deg
    assert heading["inc"].rms_deg < 0.15 and heading["azi"].rms_deg < 0.5


# -- what the filter learns by itself (issue 13), on streams from the independent generator -------


def _foreign(**changes):
    """A stream of tests/foreign_gen.py (numpy and scipy only: not the project's simulator)."""
    import foreign_gen as fg

    s = replace(fg.baseline(), **changes)
    return s, _stream_of(s)


def _stream_of(s):
    """Scenario ``s`` of tests/foreign_gen.py as a stream: the sensors, the truth, the site's
    declination and latitude."""
    import foreign_gen as fg

    cols = fg.generate(s)
    truth_q = Rotation.from_euler(
        "ZYZ",
        np.column_stack([cols["true_azi_deg"], cols["true_inc_deg"], cols["true_tf_deg"]]),
        degrees=True,
    ).as_quat(scalar_first=True)
    g = np.column_stack([cols[k] for k in fg.ACCEL])
    stream = SensorStream(
        t_s=cols["t_s"], accel_mps2=g, mag_nT=np.column_stack([cols[k] for k in fg.MAG]),
        gyro_rps=np.column_stack([cols[k] for k in fg.GYRO]),
        truth=Truth(truth_q, *(np.deg2rad(cols[k]) for k in ("true_inc_deg", "true_azi_deg", "true_tf_deg"))),
        meta={"declination_deg": s.declination_deg, "latitude_deg": s.latitude_deg},
    )  # fmt: skip
    return stream


def test_the_velocity_walk_tells_a_walking_acceleration_from_a_bounded_vibration():
    """The independent generator's white lateral vibration (0.1 g per axis, no other noise), 40 s:
    flat down to DC its velocity walks at ``2 s^2 dt / 3`` per navigation axis (two tool axes of
    variance ``s^2`` per sample, shared by three), and the walk measure finds that rate (the
    velocity's process noise stays the white measure's); through the collar's lateral mode
    (``foreign_gen.returned``) the velocity stays bounded, the walk is under a hundredth of it
    and sets the process noise, where the white measure, which cannot tell the two apart, reads
    the same as before."""
    import foreign_gen as fg

    from rssbench.filter.rss_ukf import WALK_MIN_N

    flat = replace(fg.noise_free(fg.baseline()), vib_white_g=0.1, duration_s=40.0)
    want = 2.0 * (0.1 * flat.g_mps2) ** 2 * 0.01 / 3.0
    got = {}
    for name, s in (("flat", flat), ("returned", fg.returned(flat))):
        stream = _stream_of(s)
        site = {"g_mps2": s.g_mps2, "total_field_nT": s.field_nT, "dip_deg": s.dip_deg}
        cfg = FilterConfig.from_stream(replace(stream, meta={**stream.meta, **site}))
        f = RssUKF(cfg)
        f.run(stream)
        assert f._walk_n >= WALK_MIN_N
        got[name] = (f._walk_ms, f._white_ms * cfg.dt_s, f._noise(cfg.dt_s)[6, 6] / cfg.dt_s, f._walk_upper())
    walk, white, used, _ = got["flat"]
    assert walk == pytest.approx(want, rel=0.25) and white == pytest.approx(want, rel=0.25)
    # the process noise per step over dt: the white measure's (the walk, at its upper bound, is
    # not below it)
    assert used == pytest.approx(white, rel=1e-6)
    walk_r, white_r, used_r, upper_r = got["returned"]
    assert walk_r < 0.01 * want and white_r > 0.5 * want
    assert walk_r < upper_r < 0.05 * want  # its standard error is small: the walk's upper bound sets it
    assert used_r == pytest.approx(max(upper_r, 0.05**2 * 0.01), abs=1e-9)


def test_the_walk_measure_averages_out_a_mesh_vibration():
    """A 2 g lateral vibration at three times the rotary speed (the independent generator, noise
    otherwise off, 60 s): its velocity is a bounded sinusoid of 0.5 m/s. The walk measure takes
    the velocity's mean over each step, which holds a few of its cycles, so its increments hardly
    see it and the walk's upper bound stays under the white measure's rate, which sets the
    process noise otherwise. (Point samples of the velocity, as before: 5.4 and 0.9 times the
    white rate.)"""
    import foreign_gen as fg

    from rssbench.filter.rss_ukf import WALK_MIN_N

    for rpm in (120.0, 180.0):
        s = replace(fg.noise_free(fg.baseline()), vib_3x_g=2.0, rpm=rpm, duration_s=60.0)
        stream = _stream_of(s)
        site = {"g_mps2": s.g_mps2, "total_field_nT": s.field_nT, "dip_deg": s.dip_deg}
        cfg = FilterConfig.from_stream(replace(stream, meta={**stream.meta, **site}))
        f = RssUKF(cfg)
        f.run(stream)
        white = f._white_ms * cfg.dt_s
        assert f._walk_n >= WALK_MIN_N, rpm
        assert f._walk_upper() < 0.6 * white, rpm
        assert f._noise(cfg.dt_s)[6, 6] / cfg.dt_s < 0.6 * white, rpm  # the walk sets the noise


def test_the_tilt_leak_is_the_tilt_variance_across_gravity():
    """``_tilt_leak``: ``g^2 (tr P - g_b' P g_b) step (WALK_LONG + WALK_SHORT) / 3``, with the
    attitude error's covariance ``P`` (body frame) and down in the tool frame ``g_b`` from scipy's
    rotation of the nominal attitude."""
    import foreign_gen as fg

    from rssbench.filter.rss_ukf import WALK_LONG, WALK_SHORT

    stream = _stream_of(replace(fg.noise_free(fg.baseline()), duration_s=1.0))
    f = RssUKF(FilterConfig.from_stream(stream))
    rng = np.random.default_rng(4)
    rot = Rotation.from_rotvec(rng.normal(size=3))
    f.q = rot.as_quat(scalar_first=True)
    a = rng.normal(size=(3, 3)) * 1e-3
    f.ukf.P[0:3, 0:3] = a @ a.T
    down_b = rot.inv().apply([0.0, 0.0, 1.0])
    P = a @ a.T
    across = np.trace(P) - down_b @ P @ down_b
    g = f._g_n[2]
    want = g * g * across * 0.5 * (WALK_LONG + WALK_SHORT) / 3.0
    assert f._tilt_leak(0.5) == pytest.approx(want, rel=1e-12)
    # only the tilt counts: an error about the vertical (an azimuth) leaks nothing
    f.ukf.P[0:3, 0:3] = 1e-4 * np.outer(down_b, down_b)
    assert abs(f._tilt_leak(0.5)) < 1e-15


def test_the_walk_measure_waits_for_a_known_tilt():
    """Without a magnetometer the alignment's tilt error takes seconds to settle (0.1-1 deg over
    the first 10 s), and its leak ``g d`` is a walk to the velocity: counted, it held the walk
    measure at about a third of the white measure's rate for a minute on a collar whose velocity
    returns (the independent generator's returned stream). Taken only once the filter's tilt
    variance says its leak is below the white rate, the walk reads under a tenth of that rate,
    and under half of what the ungated measure reads."""
    import foreign_gen as fg

    s = replace(fg.returned(fg.factor_matrix()["baseline"]), duration_s=60.0)
    stream = replace(_stream_of(s), mag_nT=None)  # the no-magnetometer stream's draw
    cfg = FilterConfig.from_stream(replace(stream, meta={**stream.meta, "g_mps2": s.g_mps2}))
    got = {}
    for gated in (True, False):
        f = RssUKF(cfg)
        if not gated:
            f._tilt_leak = lambda step: 0.0
        f.run(stream)
        got[gated] = (f._walk_ms, f._white_ms * cfg.dt_s, f._walk_n)
    (walk, white, n), (walk_ungated, _, n_ungated) = got[True], got[False]
    assert n > 0 and n < n_ungated  # the gate held the first terms back
    assert walk < 0.1 * white
    assert walk < 0.5 * walk_ungated


def test_gravity_is_estimated_when_nobody_gives_it():
    """No gravity in the meta or the flags: the median |accel| (the old first guess) is pushed
    up by the vibration; the filter's own estimate, the length of the accelerometer's mean in
    the navigation frame, lands on the generator's g."""
    s, stream = _foreign(duration_s=30.0)
    cfg = FilterConfig.from_stream(stream)
    assert cfg.options["estimate_gravity"] and cfg.g_mps2 > s.g_mps2 * 1.03  # the median: 3 % and more high
    f = FastRssUKF(cfg)
    f.run(stream)
    from rssbench.filter.kernels.rss import S_G

    assert f.state[S_G] == pytest.approx(s.g_mps2, rel=1e-3)
    oracle = RssUKF(cfg)
    oracle.run(stream)
    assert oracle._g_n[2] == pytest.approx(f.state[S_G], rel=1e-9)
    # given, it is not estimated
    assert "estimate_gravity" not in FilterConfig.from_stream(stream, g_mps2=9.8).options


def test_gyro_alignment_averages_the_vibration_under_any_motion():
    """A strapdown tool spinning at 120 r/min under 0.5 g of lateral vibration: one sample's
    attitude is off by ten degrees; the mean over 1 s in the frame the gyro carries along is a
    few degrees off, without the old rotation-invariant terms (which assume a spin about z). What
    is left is the vibration the window does not average out: its 3x-rotary part turns at 2x and
    4x in that frame, and 1 s of a 4 Hz tone of 0.5 g leaves about 0.5 g / (2 pi 4) = 0.2 m/s^2
    (1.1 deg), with the white part about as much again."""
    s, stream = _foreign(duration_s=3.0)
    cfg = FilterConfig.from_stream(stream, g_mps2=s.g_mps2)
    for align_s, limit in ((0.0, None), (1.0, 3.5)):
        # the first estimate after the alignment and its first update: a gravity measurement's
        # (the velocity state's first update does not move the tilt)
        # (without the gyro's window the other alignment's would apply: the first sample alone)
        params = RssUKFParams(gyro_align_s=align_s, align_s=0.0, use_velocity_state=False)
        out = RssUKF(cfg, params).run(stream)
        first = int(np.flatnonzero(~out.quality & Quality.SETTLING)[0])
        err = np.rad2deg(abs(out.inc_rad[first] - stream.truth.inc_rad[first]))
        if limit is None:
            single = err
        else:
            assert stream.t_s[first] >= 1.0 and err < limit and err < single / 3, (err, single)


def test_alignment_without_a_gyro_is_not_one_samples():
    """No gyro, a tool at 60 deg inclination spinning at 120 r/min on a collar its BHA returns
    (0.5 g at 3x rotary, 0.1 g white) and an axial shock of 0.3 g on the first sample: started
    from that sample alone (the vibration and the shock on it), the first estimate is 9 deg off
    (17 deg without the shock: one sample is at the mercy of whatever it caught); from the
    default alignment, the mean
    of the rotation-invariant terms over 1 s, about 3 deg (the shock, one sample of 100, leaves
    0.003 g in the mean, 0.2 deg; the rest is what the window and the first update leave of
    the vibration, as in the gyro's alignment above). The kernel gives the same estimates."""
    import foreign_gen as fg

    s = fg.returned(replace(fg.baseline(), duration_s=3.0, inc_deg=60.0))
    stream = _stream_of(s)
    accel = stream.accel_mps2.copy()
    accel[0, 2] += 0.3 * s.g_mps2
    stream = replace(stream, accel_mps2=accel, gyro_rps=None)
    cfg = FilterConfig.from_stream(stream, g_mps2=s.g_mps2)
    errs = {}
    for align_s in (0.0, RssUKFParams().align_s):
        out = RssUKF(cfg, RssUKFParams(align_s=align_s)).run(stream)
        first = int(np.flatnonzero(~out.quality & Quality.SETTLING)[0])
        errs[align_s] = float(np.rad2deg(abs(out.inc_rad[first] - stream.truth.inc_rad[first])))
        fast = FastRssUKF(cfg, RssUKFParams(align_s=align_s)).run(stream)
        np.testing.assert_allclose(fast.inc_rad[first:], out.inc_rad[first:], atol=1e-8)
        assert stream.t_s[first] >= align_s  # the estimate waits for its window
    assert RssUKFParams().align_s == 1.0
    assert errs[0.0] > 6.0 and errs[1.0] < 3.5, errs


def test_noise_is_scaled_to_the_sample_rate():
    """The same physics sampled at 50 and 200 Hz: with the noise given per sample at 100 Hz and
    scaled to the rate, the filter's inclination sigma after 20 s is the same (the information
    per second does not depend on how finely the coloured vibration is sampled); unscaled, the
    200 Hz filter claims to know twice as much."""
    sig = {}
    for scaled in (True, False):
        for hz in (50.0, 200.0):
            s, stream = _foreign(duration_s=20.0, rate_hz=hz)
            cfg = FilterConfig.from_stream(stream, g_mps2=s.g_mps2)
            params = RssUKFParams(scale_noise_with_rate=scaled, use_velocity_state=False)
            out = FastRssUKF(cfg, params).run(stream)
            sig[scaled, hz] = float(np.median(out.inc_sigma_rad[stream.t_s > 15.0]))
    assert sig[True, 200.0] == pytest.approx(sig[True, 50.0], rel=0.25)
    assert sig[False, 200.0] < 0.7 * sig[False, 50.0]


def test_the_accelerometer_bias_state_finds_a_bias_on_a_turning_tool():
    """0.01 g on each axis (random signs, the generator's draw): while the tool turns, gravity
    turns in the tool frame and a bias does not, so the states find it across the tool (along it
    only roughly: there it trades against g cos I). What it does to the attitude is mixed (the
    generalisation table in docs/results.md): the state is an option, off by default."""
    import foreign_gen as fg

    s, stream = _foreign(accel_bias_g=0.01, duration_s=90.0)
    rng = np.random.default_rng(s.seed)  # the generator's draws, in its order, to get the bias
    fg.vibration(s, stream.t_s, rng)
    fg._signs(rng, (3,)), fg._signs(rng, (3, 3))
    bias = s.accel_bias_g * s.g_mps2 * fg._signs(rng, (3,))
    cfg = FilterConfig.from_stream(stream, g_mps2=s.g_mps2)
    from rssbench.filter.kernels.rss import S_X

    f = FastRssUKF(cfg, RssUKFParams(use_accel_bias=True, use_velocity_state=False))
    out = f.run(stream)
    found = f.state[S_X + 6 : S_X + 9]
    # across the tool (x, y), where gravity turns, to a fifth of the 0.098 m/s^2; along it (z) the
    # bias trades against g cos I and only its sign is sure
    np.testing.assert_allclose(found[:2], bias[:2], atol=0.03)
    assert np.sign(found[2]) == np.sign(bias[2])
    assert np.all(np.isfinite(out.inc_rad)) and not np.any(out.quality[out.t_s > 2.0] & Quality.SETTLING)


def _generator_bias(s) -> np.ndarray:
    """The accelerometer bias tests/foreign_gen.py drew for scenario ``s`` (its draws, in its order)."""
    import foreign_gen as fg

    rng = np.random.default_rng(s.seed)
    fg.vibration(s, np.arange(round(s.duration_s * s.rate_hz)) / s.rate_hz, rng)
    fg._signs(rng, (3,)), fg._signs(rng, (3, 3))
    return s.accel_bias_g * s.g_mps2 * fg._signs(rng, (3,))


def test_the_accelerometer_bias_is_found_from_the_sites_gravity():
    """0.01 g on each axis (the generator's random signs) on a tool spinning at 120 r/min, with
    the site's gravity given. The axial bias is what tilts the attitude (no rotation separates it
    from gravity: it stays put in the navigation frame), and it is what the vertical specific
    force minus the known g shows: the estimate lands on the generator's to 0.02 m/s^2 (the
    0.1 g white vibration leaves 0.013 m/s^2 in 80 s of window means), with a 1-sigma that covers
    that error, and the inclination error after 60 s falls by more than half against the same
    filter without it. Across the tool the bias turns with the tool, averages out of the
    velocity, and its estimate stays near its prior's zero. Kernel and oracle agree to
    round-off on the bias and on every output."""
    s, stream = _foreign(accel_bias_g=0.01, duration_s=90.0)
    bias = _generator_bias(s)
    site = {"g_mps2": s.g_mps2, "total_field_nT": s.field_nT, "dip_deg": s.dip_deg}  # what --site gives
    stream = replace(stream, meta={**stream.meta, **site})
    cfg = FilterConfig.from_stream(stream)
    f = FastRssUKF(cfg)
    out = f.run(stream)
    found, cov = f.accel_bias
    assert abs(found[2] - bias[2]) < 0.02 and abs(found[2] - bias[2]) < 3.0 * np.sqrt(cov[2, 2])
    assert np.all(np.abs(found[:2]) < 0.03)
    without = FastRssUKF(cfg, RssUKFParams(estimate_accel_bias=False)).run(stream)
    err = attitude_errors(out, stream.truth, stream.t_s, 60.0)["inc"].rms_deg
    err_without = attitude_errors(without, stream.truth, stream.t_s, 60.0)["inc"].rms_deg
    assert err < 0.5 * err_without, (err, err_without)
    oracle = RssUKF(cfg)
    ref = oracle.run(stream)
    # (round-off: the default alpha's sigma-point weights of 1e5 amplify it to 1e-9 in the first
    # thousand samples, test_fast_filters; over 9,000 it stays under 1e-7)
    np.testing.assert_allclose(oracle.accel_bias[0], found, rtol=0, atol=1e-7)
    np.testing.assert_allclose(oracle.accel_bias[1], cov, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(ref.inc_rad, out.inc_rad, rtol=0, atol=1e-7)
    np.testing.assert_allclose(ref.azi_rad, out.azi_rad, rtol=0, atol=1e-7)
    np.testing.assert_array_equal(ref.quality, out.quality)


def _first_window_noise(cfg, accel_z: np.ndarray) -> tuple[float, float]:
    """Feed the accelerometer-bias estimate one window of level readings whose vertical specific
    force is ``g + accel_z`` and return its noise's prior before and as the window's update used it."""
    f = RssUKF(cfg)
    f.q = np.array([1.0, 0.0, 0.0, 0.0])  # level: the reading's z is the vertical
    f._w = np.zeros(3)
    used = []
    update = f._windowed_update

    def spy(x, P, h, y, noise, i, windows, floor):
        used.append(float(noise[i]))
        return update(x, P, h, y, noise, i, windows, floor)

    f._windowed_update = spy
    prior, g = f._ba_r, float(f._g_n[2])
    for k, a in enumerate(accel_z):
        f._update_accel_bias(k * cfg.dt_s, np.array([0.0, 0.0, g + a]))
    assert len(used) == 1  # the window closed on its last sample
    return prior, used[0]


def _bias_windows(integral: bool, accel_z: np.ndarray, compiled: bool = False, skip=()):
    """Feed the accelerometer-bias estimate level readings whose vertical specific force is ``g +
    accel_z`` (sample ``k`` at ``k dt``; the samples in ``skip`` missing) and return its axial
    bias, that bias's 1-sigma after each window and the integral's variance ``P_CC`` after each
    (the oracle, or its compiled twin)."""
    _, stream = _foreign(duration_s=5.0)
    cfg = FilterConfig.from_stream(replace(stream, meta={**stream.meta, "g_mps2": 9.7975}))
    params = RssUKFParams(accel_bias_velocity_integral=integral)
    f = FastRssUKF(cfg, params) if compiled else RssUKF(cfg, params)
    if compiled:
        from rssbench.filter.kernels.rss import S_BAPCC, S_BAW, S_G, _update_accel_bias

        g, st = float(f.state[S_G]), f.state  # level, at rest: the reset's attitude and rate
    else:
        f.q = np.array([1.0, 0.0, 0.0, 0.0])  # level: the reading's z is the vertical
        f._w = np.zeros(3)
        g = float(f._g_n[2])
    sigmas, pcc, windows = [], [], 0
    for k, a in enumerate(accel_z):
        if k in skip:
            continue
        if compiled:
            _update_accel_bias(f.par, st, k * cfg.dt_s, 0.0, 0.0, g + a)
            now = int(st[S_BAW])
        else:
            f._update_accel_bias(k * cfg.dt_s, np.array([0.0, 0.0, g + a]))
            now = f._ba_windows
        if now > windows:
            windows = now
            sigmas.append(float(np.sqrt(f.accel_bias[1][2, 2])))
            pcc.append(float(st[S_BAPCC]) if compiled else f._P_cc)
    return float(f.accel_bias[0][2]), np.array(sigmas), np.array(pcc)


def _bounded_velocity(rng, n: int, dt: float, amp: float = 0.3) -> np.ndarray:
    """d/dt of a vertical velocity that stays bounded: a sum of three sines of ``amp`` m/s at 2-9 Hz
    (a BHA's axial vibration: frequencies and phases drawn), plus 0.02 m/s^2 of white noise."""
    t = np.arange(n) * dt
    acc = np.zeros(n)
    for _ in range(3):
        w, phase = 2.0 * np.pi * rng.uniform(2.0, 9.0), rng.uniform(0.0, 2.0 * np.pi)
        acc += amp * w * np.cos(w * t + phase)
    return acc + 0.02 * rng.standard_normal(n)


def test_the_bias_windows_are_summed_as_one_bounded_velocity():
    """A window's mean vertical specific force less g is the bias plus ``(v_k - v_{k-1}) / T``:
    the errors of consecutive windows cancel in their sum, which a bounded velocity keeps bounded.
    Level readings, an axial bias of 0.05 m/s^2 and a vertical vibration of three 0.3 m/s sines
    (each window's mean scattered by about 0.4 m/s^2), 59 windows of 101 samples, 24 draws:

    - the first window's update is the windowed form's to 1e-4 (the same prior: the integral
      adds the walk's share and matches its noise as one velocity's, not two);
    - after them the summed form's 1-sigma is under a fifth of the windowed form's
      (``s / (T N)`` against ``s / (T sqrt(N))``), and its errors in its own sigmas are honest
      (RMS 0.5-1.5 over the draws; the injected bias is the truth), as its errors are under a third of
      the windowed form's on the RMS;
    - a stretch of 0.2 s lost (the integral's share of it gone): the velocity across it is counted
      unknown (the integral's variance after that window twice or more what it is without the
      loss; kernel and oracle equal there too), and the bias stays within 3 sigma on eight
      draws;
    - a velocity that jumps by 2 m/s for good (a shock that does not return; beyond 3 sigma of
      the innovation) moves the bias by less than 0.01 m/s^2: the integral's offset takes the
      jump (one of 0.5 m/s, within the vibration's spread, moved it by 0.012: no window can tell
      it from a bias; a BHA's velocity returns);
    - the compiled twin gives the oracle's bias and sigmas to 1e-12."""
    dt, n, bias = 0.01, 6001, 0.05
    lost_samples = range(3050, 3070)
    rng = np.random.default_rng(11)
    err_w, err_i, norm_i, lost = [], [], [], []
    for draw in range(24):
        acc = bias + _bounded_velocity(rng, n, dt)
        b_w, s_w, _ = _bias_windows(False, acc)
        b_i, s_i, c_i = _bias_windows(True, acc)
        if draw == 0:
            assert s_i[0] == pytest.approx(s_w[0], rel=1e-4)  # the first window: the same prior
            b_c, s_c, _ = _bias_windows(True, acc, compiled=True)
            assert b_c == pytest.approx(b_i, abs=1e-12) and np.allclose(s_c, s_i, rtol=0, atol=1e-12)
            b_g, s_g, c_g = _bias_windows(True, acc, skip=lost_samples)
            b_cg, _, c_cg = _bias_windows(True, acc, compiled=True, skip=lost_samples)
            assert b_cg == pytest.approx(b_g, abs=1e-12) and np.allclose(c_cg, c_g, rtol=1e-12, atol=0)
            # the window with the lost stretch: its velocity counted unknown (2 s^2 more before
            # the update), so its integral's variance is larger after it than without the loss
            k = int(np.argmax(np.abs(c_g[: len(c_i)] - c_i) > 0))
            assert 28 <= k <= 31 and c_g[k] > 2.0 * c_i[k], (k, c_g[k], c_i[k])
        assert len(s_i) >= 59 and s_i[-1] < 0.2 * s_w[-1], (s_i[-1], s_w[-1])
        err_w.append(b_w - bias)
        err_i.append(b_i - bias)
        norm_i.append((b_i - bias) / s_i[-1])
        if draw < 8:
            b_g, s_g, _ = _bias_windows(True, acc, skip=lost_samples)
            lost.append(abs(b_g - bias) / s_g[-1])
    assert 0.5 < float(np.sqrt(np.mean(np.square(norm_i)))) < 1.5
    assert np.sqrt(np.mean(np.square(err_i))) < np.sqrt(np.mean(np.square(err_w))) / 3.0
    assert max(lost) < 3.0
    acc = bias + _bounded_velocity(np.random.default_rng(5), n, dt)
    steady, _, _ = _bias_windows(True, acc)
    acc[3000:3010] += 2.0 / (10 * dt)  # 2 m/s gained over 0.1 s, and kept
    jumped, _, _ = _bias_windows(True, acc)
    assert abs(jumped - steady) < 0.01, (steady, jumped)


def test_the_bias_noise_prior_is_the_first_windows_own_velocity_where_larger():
    """A window's mean vertical specific force less g is ``(v(T) - v(0)) / T`` for a body whose
    velocity ``v`` stays bounded. A vertical vibration of 0.5 m/s at 5-7 Hz (a 2 g mesh; each
    window its own frequency and phase, so that its two ends are uncorrelated) leaves
    ``A^2 / T^2`` (0.25 (m/s^2)^2) in each mean, by the closed form of the sine's ends; the noise
    the first window's update starts from, measured from that window's own velocity about its
    line, is that within 25 % over 60 draws, where the tool's prior says 0.01. A constant
    acceleration (a bias of 1 m/s^2) is the line's slope: the prior stays the tool's (about the
    mean alone it would read 1/6 (m/s^2)^2). The compiled twin's measure equals the oracle's
    on the same sums."""
    _, stream = _foreign(duration_s=5.0)
    cfg = FilterConfig.from_stream(replace(stream, meta={**stream.meta, "g_mps2": 9.7975}))
    n = round(RssUKFParams().accel_bias_window_s / cfg.dt_s) + 1  # a window: t0 to t0 + 1 s
    rng = np.random.default_rng(3)
    t = np.arange(n) * cfg.dt_s
    amp, rows, used = 0.5, [], []
    for _ in range(60):
        w, phase = 2.0 * np.pi * rng.uniform(5.0, 7.0), rng.uniform(0.0, 2.0 * np.pi)
        rows.append(amp * w * np.cos(w * t + phase))  # dv/dt of v = A sin(w t + phase)
        prior, first = _first_window_noise(cfg, rows[-1])
        used.append(first)
    assert prior == pytest.approx(0.01)  # the tool's: (velocity_std / window)^2
    true_ms = float(np.mean(np.square(np.mean(rows, axis=1))))  # the window means' actual scatter
    assert true_ms == pytest.approx(amp**2, rel=0.3)
    assert np.mean(used) == pytest.approx(true_ms, rel=0.25)
    assert _first_window_noise(cfg, np.full(n, 1.0)) == (prior, prior)
    from rssbench.filter.kernels.rss import S_BAVEL
    from rssbench.filter.kernels.rss import _window_velocity_noise as compiled

    oracle, fast = RssUKF(cfg), FastRssUKF(cfg)
    u = np.cumsum(rows[0] * cfg.dt_s) + 0.3 * np.arange(n) * cfg.dt_s
    sums = np.array([u[-1], u.sum(), (u * u).sum(), (np.arange(1, n + 1) * u).sum()])
    oracle._ba_vel[:] = sums
    fast.state[S_BAVEL : S_BAVEL + 4] = sums
    expected = oracle._window_velocity_noise(n)
    assert expected > 0.1 and compiled(fast.par, fast.state, float(n)) == pytest.approx(expected, rel=1e-12)


def test_a_2g_mesh_no_longer_passes_for_an_axial_bias():
    """The returned witness's 2 g stream, seed 1 (the generator's narrow-band mesh vibration,
    whose frequency wanders: 1 s means of the vertical specific force scatter by 0.35 m/s^2 at
    the true attitude). Its first windows, weighed with the prior's 0.1 m/s^2, took the axial
    bias to +0.16 m/s^2 within 15 s (the truth: none) and the inclination 0.110 deg off after
    60 s. With the first window's own velocity as the noise's prior the estimate stays under
    0.1 m/s^2 in those 15 s (the oracle, window by window: at most 0.05), ends under 0.05 (2e-4)
    and the inclination is within 0.05 deg (0.019). The compiled twin ends the 15 s where the
    oracle does."""
    import foreign_gen as fg

    from rssbench.sim.describe import describe, site_from_flags

    s = replace(fg.returned_matrix()["vib-2g"], seed=1)
    site = fg.site(s)  # what a user gives: the field, the declination, the latitude
    given = site_from_flags(
        field_total_nT=site["field_nT"], dip_deg=site["dip_deg"],
        declination_deg=site["declination_deg"], latitude_deg=site["latitude_deg"],
    )  # fmt: skip
    stream = describe(None, given).apply(replace(_stream_of(s), meta={}))
    cfg = FilterConfig.from_stream(stream)
    f = FastRssUKF(cfg)
    out = f.run(stream)
    assert np.all(np.abs(f.accel_bias[0]) < 0.05)
    assert attitude_errors(out, stream.truth, stream.t_s, 60.0)["inc"].rms_deg < 0.05
    k = round(15.0 * s.rate_hz)
    early = replace(stream, t_s=stream.t_s[:k], accel_mps2=stream.accel_mps2[:k], mag_nT=stream.mag_nT[:k],
                    gyro_rps=stream.gyro_rps[:k], rpm=None, truth=None)  # fmt: skip
    oracle, seen = RssUKF(cfg), []
    update = oracle._update_accel_bias

    def spy(t_s, reading):
        update(t_s, reading)
        seen.append(np.abs(oracle._b_a).max())

    oracle._update_accel_bias = spy
    oracle.run(early)
    assert len(seen) > 500 and max(seen) < 0.1  # the estimate after each sample of the windows
    fast = FastRssUKF(cfg)
    fast.run(early)
    np.testing.assert_allclose(fast.accel_bias[0], oracle.accel_bias[0], rtol=0, atol=1e-8)


def _samples(stream, part: slice):
    """Some samples of a stream, with their truth."""
    tr = stream.truth
    return replace(
        stream, t_s=stream.t_s[part], accel_mps2=stream.accel_mps2[part], mag_nT=stream.mag_nT[part],
        gyro_rps=stream.gyro_rps[part],
        truth=replace(tr, q_nb=tr.q_nb[part], inc_rad=tr.inc_rad[part], azi_rad=tr.azi_rad[part],
                      tf_rad=tr.tf_rad[part]),
    )  # fmt: skip


def test_a_warm_start_with_the_calibration_does_not_learn_the_sensors_again():
    """``start_from(..., calibration=f.calibration)`` continues what ``f`` learnt of its sensors
    (rss-rts's backward pass, issue 13). The independent generator's returned collar with a 0.01 g
    accelerometer bias per axis, the site given (so the bias is estimated): after 35 s the oracle
    holds the axial bias (0.098 m/s^2) to 0.02 from 30 windows, and the velocity's walk and the
    white noise measured. A filter warm-started from its state and covariance alone starts the
    bias from zero with the prior's weight, and the first windows pull the estimate (and the
    tilt) away: over the next 6-10 s its inclination error grows to 0.095 deg. Warm-started with
    the calibration too, it holds the estimate (0.052 deg, the uninterrupted filter 0.032).
    ``calibration`` reads back what was given, and ``Calibration`` copies its arrays."""
    import foreign_gen as fg

    from rssbench.filter.calibration import Calibration

    s = fg.returned(replace(fg.baseline(), accel_bias_g=0.01, duration_s=45.0))
    stream = _stream_of(s)
    stream = replace(stream, meta={**stream.meta, "g_mps2": s.g_mps2, "total_field_nT": s.field_nT,
                                   "dip_deg": s.dip_deg})  # fmt: skip
    cfg = FilterConfig.from_stream(stream)
    k = round(35.0 * s.rate_hz)
    first = RssUKF(cfg)
    first.run(_samples(stream, slice(None, k)))
    c = first.calibration
    assert c.started and c.accel_bias_windows >= 30 and c.walk_n > 0 and c.accel_white_n > 3000
    assert abs(abs(c.accel_bias[2]) - 0.01 * s.g_mps2) < 0.02  # the axial bias, found
    rest = _samples(stream, slice(k, None))
    state = first.q.copy(), first.ukf.x.copy(), first.ukf.P.copy()
    late = slice(round(6.0 * s.rate_hz), None)

    def inc_rms(filt):
        est = np.array([e.inc_rad for e in map(filt.step, rest.frames())])
        return float(np.rad2deg(np.sqrt(np.mean((est - rest.truth.inc_rad)[late] ** 2))))

    again, carried = RssUKF(cfg), RssUKF(cfg)
    again.start_from(*state)
    carried.start_from(*state, calibration=c)
    back = carried.calibration
    for name in Calibration.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(back, name), getattr(c, name), err_msg=name)
    assert again.calibration.accel_bias_windows == 0 and not np.any(again.calibration.accel_bias)
    c.accel_bias[:] = 0.0  # the filter's copy is its own
    assert np.any(carried.calibration.accel_bias != 0.0)
    e_again, e_carried, e_whole = inc_rms(again), inc_rms(carried), inc_rms(first)
    assert e_carried < 0.65 * e_again, (e_carried, e_again)
    assert e_carried < 2.0 * e_whole, (e_carried, e_whole)


def test_the_reported_tilt_sigma_carries_the_bias_estimates_own_uncertainty():
    """The bias estimate lives beside the UKF, so its uncertainty is added to the reported
    attitude covariance: a bias error ``db`` leaves the tilt that cancels the horizontal part of
    ``<C_nb> db``. On a tool spinning about its axis only the axial bias survives the mean, so the
    inclination's variance grows by the closed form ``(sin I)^2 P_bz / g^2``, even though the
    lateral biases are still at their prior of 0.1 m/s^2 (which, taken sample by sample, would add
    half a degree)."""
    s, stream = _foreign(duration_s=30.0)
    site = {"g_mps2": s.g_mps2, "total_field_nT": s.field_nT, "dip_deg": s.dip_deg}
    stream = replace(stream, meta={**stream.meta, **site})
    f = RssUKF(FilterConfig.from_stream(stream))
    f.run(stream)
    from rssbench.filter.geometry.attitude import quat_multiply, quat_to_survey, rotvec_to_quat

    # the inclination's gradient with respect to the body-frame attitude error
    eps = 1e-6
    grad = np.array(
        [(quat_to_survey(quat_multiply(f.q, rotvec_to_quat(eps * e)))[1] - quat_to_survey(f.q)[1]) / eps
         for e in np.eye(3)]
    )  # fmt: skip
    extra = grad @ (f._attitude_cov() - f.ukf.P[0:3, 0:3]) @ grad
    p_b = f.accel_bias[1]
    assert p_b[0, 0] > 0.9 * 0.1**2  # across the tool: still the prior
    inc = stream.truth.inc_rad[-1]
    closed = np.sin(inc) ** 2 * p_b[2, 2] / s.g_mps2**2
    assert extra == pytest.approx(closed, rel=0.05)
    # against what the lateral prior would add sample by sample: (0.1 / g)^2, a third of a degree
    assert extra < 0.05 * (0.1 / s.g_mps2) ** 2


def test_an_unknown_lever_arm_is_found_from_the_rotation():
    """A sensor 50 mm off the axis at 120 r/min (0.8 g of centripetal acceleration), the site
    given but no radius: the body-frame residual of the reading is ``-(w x (w x r) + wdot x r)``,
    so the rotation gives the radial components of ``r``: the estimate lands on the generator's
    [0.05, 0, 0] to 3 mm, the axial component (which no spin about the axis shows) stays at its
    prior and is not used, and the inclination error after 60 s is within 0.01 deg of the same
    filter told the radius, and below the one that neither knows nor estimates it."""
    s, stream = _foreign(duration_s=120.0, radius_m=0.05)
    site = {"g_mps2": s.g_mps2, "total_field_nT": s.field_nT, "dip_deg": s.dip_deg}
    stream = replace(stream, meta={**stream.meta, **site})
    told = replace(stream, meta={**stream.meta, "radial_offset_m": 0.05})
    err = {}
    for label, st_, params in (
        ("estimated", stream, None), ("told", told, None),
        ("neither", stream, RssUKFParams(estimate_lever_arm=False)),
    ):  # fmt: skip
        cfg = FilterConfig.from_stream(st_)
        f = FastRssUKF(cfg, params)
        out = f.run(st_)
        err[label] = attitude_errors(out, st_.truth, st_.t_s, 60.0)["inc"].rms_deg
        if label == "estimated":
            from rssbench.filter.kernels.rss import S_LAP, S_LAR, S_LAU

            r, used = f.state[S_LAR : S_LAR + 3], f.state[S_LAU : S_LAU + 3]
            p_zz = f.state[S_LAP + 8]
    np.testing.assert_allclose(r[:2], [0.05, 0.0], atol=0.003)
    assert p_zz > 0.9 * 0.05**2 and abs(used[2]) < 1e-3
    assert abs(err["estimated"] - err["told"]) < 0.01 and err["estimated"] < err["neither"], err


def test_the_estimates_go_on_once_started_whatever_sigma_they_add():
    """The bias estimate starts once the reported inclination sigma is under 1 deg, and goes on:
    on a roll-stabilised sensor (it does not turn, so the bias across it is a tilt no data
    separate) with a 0.3 m/s^2 prior, the sigma the estimate adds itself is 1.7 deg, and still a
    window a second is taken until the end."""
    s, stream = _foreign(duration_s=40.0, roll_stabilised=True)
    site = {"g_mps2": s.g_mps2, "total_field_nT": s.field_nT, "dip_deg": s.dip_deg, "accel_bias_mps2": 0.3}
    stream = replace(stream, meta={**stream.meta, **site})
    f = FastRssUKF(FilterConfig.from_stream(stream))
    out = f.run(stream)
    from rssbench.filter.kernels.rss import S_BAW

    assert np.rad2deg(out.inc_sigma_rad[-1]) > 1.0
    assert f.state[S_BAW] > 30  # a window a second from the first seconds on


def test_without_gravity_the_bias_is_not_estimated_and_gravity_is():
    """Nobody gave gravity: the axial bias and g are then one unknown (both shift the vertical
    specific force), so the filter estimates g, as before, and leaves the bias at zero."""
    _, stream = _foreign(accel_bias_g=0.01, duration_s=20.0)
    cfg = FilterConfig.from_stream(stream)
    assert cfg.options["estimate_gravity"]
    f = FastRssUKF(cfg)
    f.run(stream)
    np.testing.assert_array_equal(f.accel_bias[0], np.zeros(3))
    assert f.learnt[1] != cfg.g_mps2


# -- the velocity state: a body whose velocity stays bounded (issue 13, general motion) ---------


def _rest_error_after(stream, truth_q, params: RssUKFParams, tilt_deg: float, after_s: float) -> float:
    """Warm-start the compiled filter ``tilt_deg`` off in tilt at the stream's start and return
    its inclination error (deg) ``after_s`` seconds later."""
    cfg = FilterConfig.from_stream(stream, g_mps2=9.7975)
    f = FastRssUKF(cfg, params)
    tilt = Rotation.from_rotvec([np.deg2rad(tilt_deg), 0.0, 0.0])
    q_off = Rotation.from_quat(truth_q[0], scalar_first=True) * tilt
    P = np.diag([np.deg2rad(3.0) ** 2] * 3 + [0.003**2] * 3 + [params.velocity_std_mps**2] * 3 + [290.0**2])
    f.start_from(q_off.as_quat(scalar_first=True), np.zeros(10), P)
    i_end = int(np.searchsorted(stream.t_s, stream.t_s[0] + after_s))
    for i in range(i_end + 1):
        est = f.step(stream.frame(i))
    return float(np.rad2deg(abs(est.inc_rad - stream.truth.inc_rad[i_end])))


def test_at_rest_a_tilt_error_is_corrected_in_seconds():
    """A tool at rest (the generator's with no rotation and no vibration: a survey station, a
    hand put down), started 2 deg off in tilt. With the velocity state and rest detected, the
    velocity is known to be zero to the accelerometer's noise, so a tilt error shows within a
    second as a growing velocity: 10 s later it is gone. With the accelerometer as a measurement
    of gravity under 3 m/s^2 of white vibration (the drilling prior, what the filter did before)
    a third of the error is still there (0.6 deg measured)."""
    _, stream = _foreign(duration_s=12.0, rpm=0.0, vib_3x_g=0.0, vib_white_g=0.0)
    q = stream.truth.q_nb
    fast = _rest_error_after(stream, q, RssUKFParams(), 2.0, 10.0)
    slow = _rest_error_after(stream, q, RssUKFParams(use_velocity_state=False), 2.0, 10.0)
    assert fast < 0.05, fast
    assert slow > 0.3 and slow > 10 * fast, (slow, fast)


def test_rest_is_detected_only_when_the_tool_is_still():
    """``_at_rest``: after ``rest_min_s`` of a still tool, and never on a turning one."""
    for rpm, expect in ((0.0, True), (120.0, False)):
        s, stream = _foreign(duration_s=4.0, rpm=rpm, vib_3x_g=0.0, vib_white_g=0.0)
        f = RssUKF(FilterConfig.from_stream(stream, g_mps2=s.g_mps2))
        seen = []
        for fr in stream.frames():
            f.step(fr)
            seen.append(f._rest_since is not None and fr.t_s - f._rest_since >= f.params.rest_min_s)
        assert any(seen) is expect
        if expect:  # not before the alignment (1 s) plus rest_min_s
            first = stream.t_s[seen.index(True)]
            assert 2.4 <= first <= 2.8, first


def test_white_noise_is_measured_from_second_differences_and_ignores_taps():
    """``_white_noise``: for white noise of a known sigma the estimate is sigma^2 (a closed form:
    a second difference of white noise has variance 6 sigma^2); a tone of variance V at a tenth
    of the sample rate, a real motion, adds ``(2 - 2 cos(2 pi / 10))^2 V / 18`` (its second
    difference's variance over the same 6, spread over 3 axes): 0.8 % of V, not 100 %; a 5 g tap
    every second (unclipped, 90 times the white noise's estimate) is clipped: its three second
    differences count 9 times the mean each, which leaves the estimate at most ``0.97 / (1 -
    0.27) = 1.33`` times the white noise's."""
    rng = np.random.default_rng(3)
    cfg = FilterConfig(dt_s=0.01)
    n, sigma = 4000, 0.3
    t = np.arange(n) * 0.01
    white = rng.normal(0.0, sigma, (n, 3))
    tone = np.zeros((n, 3))
    tone[:, 0] = 2 * 9.81 * np.sin(2 * np.pi * 10.0 * t)
    taps = np.zeros((n, 3))
    taps[::100, 2] = 5 * 9.81
    tone_share = (2 - 2 * np.cos(2 * np.pi / 10)) ** 2 * (2 * 9.81) ** 2 / 2 / 18
    for extra, lo, hi in ((0.0, 1.0, 1.0), (tone, 1.0 + tone_share / sigma**2, 1.0 + tone_share / sigma**2),
                          (taps, 1.0, 1.33)):  # fmt: skip
        f = RssUKF(cfg)
        for a in white + extra:
            f._white_noise(a)
        assert 0.93 * lo <= f._white_ms / sigma**2 <= 1.07 * hi, (f._white_ms / sigma**2, lo, hi)


def test_the_velocity_state_averages_an_unknown_lever_arm_over_turns():
    """A sensor 50 mm off the axis at 120 r/min (0.8 g of centripetal acceleration) and nobody
    says so (no tool file): as a measurement of gravity the reading is 0.8 g off, and only the
    rotation averages it; as the input of a velocity it adds a velocity that turns with the
    tool and is zero over each turn, so it barely tilts the attitude. (The site is given as a
    user's ``--site`` gives it: gravity and the field.)"""
    s, stream = _foreign(duration_s=120.0, radius_m=0.05)
    site = {"g_mps2": s.g_mps2, "total_field_nT": s.field_nT, "dip_deg": s.dip_deg}
    stream = replace(stream, meta={**stream.meta, **site})
    cfg = FilterConfig.from_stream(stream)
    inc = {}
    for vel in (True, False):
        out = FastRssUKF(cfg, RssUKFParams(use_velocity_state=vel)).run(stream)
        inc[vel] = attitude_errors(out, stream.truth, stream.t_s, 60.0, cfg.declination_rad)["inc"].rms_deg
    assert inc[True] < 0.1 and inc[True] < 0.7 * inc[False], inc


def test_a_hard_iron_is_found_where_the_tool_turns_and_left_alone_where_it_does_not():
    """The drill string's magnetisation, [150, -100, 300] nT in the tool frame, on the independent
    generator's spinning tool (the site's field given): the oracle's estimate finds the lateral
    part to 5 nT from the residual across heading and toolface errors, takes it off the readings
    and makes the azimuth and the inclination better than the same filter without it; the axial
    part (seen only through the site's field) is not claimed, its sigma stays above half its
    prior. On a roll-stabilised sensor (it does not turn) no window counts and the output is the
    filter's without the estimate."""
    hard = (150.0, -100.0, 300.0)
    s, stream = _foreign(duration_s=60.0, mag_bias_nT=hard)
    site = {"g_mps2": s.g_mps2, "total_field_nT": s.field_nT, "dip_deg": s.dip_deg, "declination_deg": -6.0}
    stream = replace(stream, meta={**stream.meta, **site})
    cfg = FilterConfig.from_stream(stream)
    err, filters = {}, {}
    for label, params in (("estimated", None), ("not", RssUKFParams(estimate_mag_bias=False))):
        f = RssUKF(cfg, params)
        e = attitude_errors(f.run(stream), stream.truth, stream.t_s, 30.0, cfg.declination_rad)
        err[label], filters[label] = (e["inc"].rms_deg, e["azi"].rms_deg), f
    f = filters["estimated"]
    np.testing.assert_allclose(f._m_est[:2], hard[:2], atol=5.0)
    np.testing.assert_allclose(f._m_used[:2], hard[:2], atol=5.0)
    assert np.sqrt(f._P_m[2, 2]) > 0.5 * 250.0  # the axial part: not claimed
    assert np.all(filters["not"]._m_est == 0.0) and filters["not"]._mb_windows == 0
    assert err["estimated"][0] < err["not"][0] and err["estimated"][1] < 0.85 * err["not"][1], err

    _, still = _foreign(duration_s=20.0, mag_bias_nT=hard, roll_stabilised=True)
    still = replace(still, meta={**still.meta, **site})
    cfg2 = FilterConfig.from_stream(still)
    on, off = RssUKF(cfg2), RssUKF(cfg2, RssUKFParams(estimate_mag_bias=False))
    out_on, out_off = on.run(still), off.run(still)
    assert on._mb_windows == 0 and np.all(on._m_used == 0.0)
    np.testing.assert_array_equal(out_on.q_nb, out_off.q_nb)


def _clean_and_spoilt(stream, **columns):
    """rss-ukf on ``stream`` and on it with ``columns`` replaced: the errors of each after 20 s,
    the spoilt run and the spoilt stream."""
    spoilt = replace(stream, **columns)
    cfg = FilterConfig.from_stream(stream)
    clean, bad = RssUKF(cfg).run(stream), RssUKF(cfg).run(spoilt)
    errors = (attitude_errors(out, stream.truth, stream.t_s, 20.0) for out in (clean, bad))
    return (*errors, bad, spoilt)


def test_a_gyro_dropout_on_a_spinning_tool_turns_it_by_what_the_magnetometer_saw():
    """Five single-sample gyro dropouts (NaN) on the independent generator's tool at 120 r/min
    (7.2 deg a sample), and two samples with neither gyro nor magnetometer: the rate of each is
    the gyro's last reading held (a short dropout; after a longer one, the magnetic toolface's
    turn since the last sample), so the run stays within 0.01 deg of the clean one and the
    magnetometer is never flagged disturbed. Before, the rate
    of a dropout was the toolface's turn since the previous dropout (seconds earlier) over one
    interval, or none at the first: the attitude was lost and the dip check locked the
    magnetometer out for the rest of the run."""
    s, stream = _foreign(duration_s=40.0)
    site = {"g_mps2": s.g_mps2, "total_field_nT": s.field_nT, "dip_deg": s.dip_deg}
    stream = replace(stream, meta={**stream.meta, **site})
    gyro, mag = stream.gyro_rps.copy(), stream.mag_nT.copy()
    drops = [1503, 1811, 2207, 2790, 3333]
    gyro[drops] = np.nan
    gyro[[2500, 3001]] = np.nan
    mag[[2500, 3001]] = np.nan
    e_clean, e_bad, bad, _ = _clean_and_spoilt(stream, gyro_rps=gyro, mag_nT=mag)
    assert abs(e_bad["inc"].rms_deg - e_clean["inc"].rms_deg) < 0.01
    assert abs(e_bad["tf"].rms_deg - e_clean["tf"].rms_deg) < 0.05
    assert not np.any(bad.quality[1500:] & Quality.MAG_DISTURBED)


@pytest.mark.parametrize("seed", [0, 1])
def test_a_gyro_on_every_second_sample_costs_the_toolface_nothing(seed):
    """A gyro read at half the accelerometer's rate (NaN between) on the independent generator's
    tool at 120 r/min: each gap is the gyro's last reading held, and the toolface RMS after 20 s
    stays within 0.02 deg of the run with every reading (measured 0.0017). Before, each gap took
    the magnetic toolface's turn since the previous sample, whose noise turned the attitude and
    was then used again in the same update: 0.52 and 0.72 deg against 0.056 and 0.080."""
    s, stream = _foreign(duration_s=60.0, seed=seed)
    site = {"g_mps2": s.g_mps2, "total_field_nT": s.field_nT, "dip_deg": s.dip_deg}
    stream = replace(stream, meta={**stream.meta, **site})
    gyro = stream.gyro_rps.copy()
    gyro[1::2] = np.nan
    e_clean, e_half, half, spoilt = _clean_and_spoilt(stream, gyro_rps=gyro)
    assert abs(e_half["tf"].rms_deg - e_clean["tf"].rms_deg) < 0.02
    assert abs(e_half["inc"].rms_deg - e_clean["inc"].rms_deg) < 0.02
    assert np.all(half.quality[1::2] & Quality.MISSING)
    assert not np.any(half.quality[2000::2] & Quality.MISSING)
    fast = FastRssUKF(FilterConfig.from_stream(stream)).run(spoilt)  # the kernel takes the same rate
    np.testing.assert_allclose(fast.q_nb, half.q_nb, atol=1e-7)


def test_an_axial_magnetisation_no_longer_tilts_the_inclination():
    """The drill string's axial magnetisation (300 nT along the tool, either sign) on the
    independent generator's spinning tool, the site's field given: it is a field error fixed in
    the navigation frame, which the magnetometer's full-vector update took as a tilt. As a state
    (``mag_bias_state``: the field's error along ``w``), the accelerometer separates it from the
    tilt, so the inclination error is the clean stream's (the same seed: the same vibration and
    noise): their difference after 60 s of 120, RMS, is at most 0.4 of the filter's without the
    state, which moves with the magnetisation's sign; and the state does not cost the clean
    stream (it does in the first half minute: the magnetometer no longer corrects the tilt faster
    than the field's error allows)."""
    err = {}
    for hard in ((0.0, 0.0, 300.0), (0.0, 0.0, -300.0), None):
        changes = {"duration_s": 120.0} | ({"mag_bias_nT": hard} if hard else {})
        s, stream = _foreign(**changes)
        site = {"g_mps2": s.g_mps2, "total_field_nT": s.field_nT, "dip_deg": s.dip_deg}
        stream = replace(stream, meta={**stream.meta, **site})
        cfg = FilterConfig.from_stream(stream)
        late = stream.t_s >= stream.t_s[0] + 60.0
        for on in (True, False):
            est = RssUKF(cfg, RssUKFParams(mag_bias_state=on)).run(stream)
            err[hard, on] = np.rad2deg(est.inc_rad - stream.truth.inc_rad)[late]
    moved = {
        (hard, on): float(np.sqrt(np.mean((err[hard, on] - err[None, on]) ** 2)))
        for hard in ((0.0, 0.0, 300.0), (0.0, 0.0, -300.0))
        for on in (True, False)
    }
    for hard in ((0.0, 0.0, 300.0), (0.0, 0.0, -300.0)):
        assert moved[hard, True] < 0.4 * moved[hard, False], moved
    rms = {on: float(np.sqrt(np.mean(err[None, on] ** 2))) for on in (True, False)}
    assert rms[True] < rms[False] + 0.01, rms


def test_the_fields_state_is_held_until_the_tool_turns():
    """A sensor that does not turn (the generator's roll-stabilised one, with a hard iron): the
    field's error along ``w`` stays held, unobserved, so the output is the filter's without the
    state to rounding (1e-8; 7e-10 measured: the unscented transform's cancellations leave a
    1e-16 cross covariance), as an accelerometer offset there is a tilt to the accelerometer too and only the
    magnetometer tells them apart. The spinning tool frees it after its first whole window at
    half a turn a second, and the output then differs."""
    hard = (150.0, -100.0, 300.0)
    for stabilised in (True, False):
        s, stream = _foreign(duration_s=20.0, mag_bias_nT=hard, roll_stabilised=stabilised)
        site = {"g_mps2": s.g_mps2, "total_field_nT": s.field_nT, "dip_deg": s.dip_deg}
        stream = replace(stream, meta={**stream.meta, **site})
        cfg = FilterConfig.from_stream(stream)
        on, off = RssUKF(cfg), RssUKF(cfg, RssUKFParams(mag_bias_state=False))
        out_on, out_off = on.run(stream), off.run(stream)
        assert on._spinning is not stabilised
        if stabilised:
            np.testing.assert_allclose(out_on.q_nb, out_off.q_nb, rtol=0, atol=1e-8)
            assert abs(on.ukf.x[9]) < 1e-6
        else:
            assert np.max(np.abs(out_on.q_nb - out_off.q_nb)) > 1e-5
            assert abs(on.ukf.x[9]) > 1.0  # the field's error, estimated


def test_the_fields_state_is_a_consider_state_once_the_tool_slides(monkeypatch):
    """Rotate 20 s, then slide (the independent generator's collar at rest from 21 s) with 0.02 g
    of rectified lateral vibration along tool x, a body-fixed acceleration no rotation averages
    out any more. ``FIELD_STATE_HOLD_S`` after the last window that turned, the field's error
    becomes a consider state: its estimate stays exactly what the rotation made it (the gain's
    row is zero) while its uncertainty still weighs the magnetometer, and the sliding
    inclination is better than with the state left free (the latch before it). The compiled
    twin does the same to 1e-8 rad."""
    import rssbench.filter.rss_ukf as rss

    s, stream = _foreign(duration_s=60.0, slide_after_s=20.0, slide_offset_g=0.02)
    site = {"g_mps2": s.g_mps2, "total_field_nT": s.field_nT, "dip_deg": s.dip_deg}
    stream = replace(stream, meta={**stream.meta, **site})
    cfg = FilterConfig.from_stream(stream)
    late = stream.t_s > 20.0 + rss.FIELD_STATE_HOLD_S + 5.0

    def run() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        filt = RssUKF(cfg)
        est, f, p_f, considered = [], [], [], []
        for frame in stream.frames():
            est.append(filt.step(frame).q_nb)
            f.append(filt.ukf.x[9])
            p_f.append(filt.ukf.P[9, 9])
            considered.append(filt._consider)
        return np.array(est), np.array(f), np.array(p_f), np.array(considered)

    q_held, f_held, p_held, considered = run()
    assert not considered[stream.t_s < 25.0].any() and considered[-1]
    first = int(np.argmax(considered))
    assert stream.t_s[first] > 20.0 + rss.FIELD_STATE_HOLD_S
    # not updated (the gain's row is zero): it moves only by the unscented mean's rounding
    np.testing.assert_allclose(f_held[first:], f_held[first], rtol=0, atol=1e-6)
    assert np.ptp(f_held[first - 200 : first]) > 1e-3  # free before, it moved
    # its variance: no update takes from it any more, only the random walk adds
    assert np.all(np.diff(p_held[first:]) >= -1e-9 * p_held[first])
    assert np.any(np.diff(p_held[first - 200 : first]) < 0.0)  # free, the updates did
    inc = quat_to_survey(q_held)[1]
    fast = FastRssUKF(cfg).run(stream)
    np.testing.assert_allclose(fast.q_nb, q_held, rtol=0, atol=1e-8)
    monkeypatch.setattr(rss, "FIELD_STATE_HOLD_S", np.inf)
    q_free, _, _, never = run()
    assert not never.any()
    free = quat_to_survey(q_free)[1]

    def rms(x: np.ndarray) -> float:
        return float(np.sqrt(np.mean((x - stream.truth.inc_rad)[late] ** 2)))

    assert rms(inc) < 0.97 * rms(free), (np.rad2deg(rms(inc)), np.rad2deg(rms(free)))


def test_a_shared_anti_alias_delay_on_the_independent_generator():
    """The gyro-delay model on data the project did not make: the independent generator's
    stick-slip stream with every channel through one causal 4th-order Butterworth low-pass at
    20 Hz (scipy), its group delay (scipy's ``group_delay``, 18 ms) told on all three chains. The
    filter is as accurate in inclination as told no delay at all (a shared delay only moves the
    time) and keeps the toolface at the stamp; taking the gyro as current (the model before)
    loses both where the rate changes."""
    from scipy import signal

    s, stream = _foreign(duration_s=90.0, stick_slip=True)
    sos = signal.butter(4, 20.0, fs=s.rate_hz, output="sos")
    d = float(signal.group_delay(signal.sos2tf(sos), w=[1.0], fs=s.rate_hz)[1][0]) / s.rate_hz
    site = {"g_mps2": s.g_mps2, "total_field_nT": s.field_nT, "dip_deg": s.dip_deg}
    stream = replace(
        stream,
        accel_mps2=signal.sosfilt(sos, stream.accel_mps2, axis=0),
        mag_nT=signal.sosfilt(sos, stream.mag_nT, axis=0),
        gyro_rps=signal.sosfilt(sos, stream.gyro_rps, axis=0),
        meta={**stream.meta, **site},
    )

    def run(**delays: float) -> dict:
        cfg = FilterConfig.from_stream(stream)
        cfg = FilterConfig.from_stream(stream, options={**cfg.options, **delays})
        return attitude_errors(
            FastRssUKF(cfg).run(stream), stream.truth, stream.t_s, 30.0, cfg.declination_rad
        )

    told = run(sensor_delay_s=d, mag_delay_s=d, gyro_delay_s=d)
    current = run(sensor_delay_s=d, mag_delay_s=d, gyro_delay_s=0.0)
    untold = run(sensor_delay_s=0.0, mag_delay_s=0.0, gyro_delay_s=0.0)
    assert 0.015 < d < 0.02
    assert told["inc"].rms_deg < 0.1
    assert told["inc"].rms_deg < 0.5 * current["inc"].rms_deg, (told["inc"], current["inc"])
    assert told["tf"].rms_deg < 0.5 * current["tf"].rms_deg, (told["tf"], current["tf"])
    assert told["inc"].rms_deg == pytest.approx(untold["inc"].rms_deg, abs=0.005)
    assert told["tf"].rms_deg < 0.4 * untold["tf"].rms_deg


def test_the_gyros_white_noise_is_measured_per_axis_from_second_differences():
    """``_gyro_white``: white noise of a known sigma per axis (1, 2 and 3 mrad/s) is measured as
    sigma^2 on each axis (a closed form: a second difference of white noise has variance 6
    sigma^2) under a stick-slip-like spin, 12 +- 8 rad/s at 0.2 Hz on z: the spin's second
    difference, ``(2 pi 0.2 dt)^2 8`` rad/s at most, adds 1.5 % to z's noise variance. A 1 rad/s
    kick every second (a slip's jerk, a tap) is clipped to 9 times the mean for each of its
    three second differences: at most ``0.97 / (1 - 0.27) = 1.33`` times the noise's. Over
    200 s (a plain mean of 20,000 terms: the squares of neighbouring second differences
    correlate, 1 + 2 (16 + 1) / 36 = 1.94 times the variance of independent ones, a relative
    sigma of 1.4 %) each axis is within 6 %."""
    rng = np.random.default_rng(5)
    cfg = FilterConfig(dt_s=0.01)
    n = 20000
    t = np.arange(n) * 0.01
    sigma = np.array([0.001, 0.002, 0.003])
    spin = np.zeros((n, 3))
    spin[:, 2] = 12.0 + 8.0 * np.sin(2 * np.pi * 0.2 * t)
    kicks = np.zeros((n, 3))
    kicks[50::100, 0] = 1.0  # (not the first sample: the first term is not clipped)
    for extra, hi in ((0.0, 1.0), (kicks, 1.37)):
        f = RssUKF(cfg, RssUKFParams(gyro_white_tau_s=n * cfg.dt_s))
        for w in spin + rng.normal(0.0, sigma, (n, 3)) + extra:
            f._gyro_white(w)
        ratio = f._gwhite_ms / sigma**2
        assert np.all(ratio >= 0.94) and np.all(ratio <= 1.06 * hi), ratio
    assert ratio[0] > 1.1  # the kicks' axis counted them, clipped
    # an axis whose first terms are 0 (a quantised gyro at rest) is not locked at 0 by the clip
    f = RssUKF(cfg)
    for w in [np.zeros(3)] * 3 + list(rng.normal(0.0, sigma, (2000, 3))):
        f._gyro_white(w)
    assert np.all(f._gwhite_ms / sigma**2 > 0.5), f._gwhite_ms / sigma**2


def test_the_measured_gyro_noise_is_the_generators_and_raises_the_prior():
    """On the independent generator's spinning tool the filter measures the generator's gyro
    noise (a closed-form sigma per sample: 0.05 deg/s on the baseline, 0.5 deg/s on a noisy
    gyro), and the attitude's process noise per step is the larger of the prior (MWD grade, 0.003
    rad/s at 100 Hz: ``gyro_noise_rps^2 dt^2``) and the quietest axis' measure (``sigma^2
    dt^2``): the baseline's quiet gyro keeps the prior, the noisy one raises it. Without a gyro
    sample the prior stands (a rate from the magnetic toolface knows nothing of the lateral
    rates). At 400 Hz the measure is per sample and the prior a density (four times the variance
    per sample). On the noisy gyro, three times the prior, the prior trusts it too much:
    measured, the inclination is better on average over eight draws of the stream (seeds 0-7:
    0.125 against 0.167 deg; one draw alone can go either way, the generator's vibration leaving
    each run its own mean acceleration)."""
    prior = RssUKFParams().gyro_noise_rps
    s, stream = _foreign(duration_s=10.0, rate_hz=400.0, gyro_noise_dps=0.5)
    f = RssUKF(FilterConfig.from_stream(stream))
    f.run(stream)
    dt = f.config.dt_s
    assert np.sqrt(f._gwhite_ms) == pytest.approx(np.full(3, np.deg2rad(0.5)), rel=0.1)
    assert f._noise(dt)[0, 0] == pytest.approx(float(np.min(f._gwhite_ms)) * dt**2, rel=1e-12)
    f._gyro_now = False  # the prior at 400 Hz: a density, 4 times the 100 Hz variance per sample
    assert f._noise(dt)[0, 0] == pytest.approx(prior**2 * 4.0 * dt**2, rel=1e-9)
    inc = {2.0: [], 0.0: []}
    for seed in range(8):
        for noise_dps in (0.05, 0.5):
            if seed > 0 and noise_dps == 0.05:
                continue
            s, stream = _foreign(duration_s=60.0, seed=seed, gyro_noise_dps=noise_dps)
            site = {"g_mps2": s.g_mps2, "total_field_nT": s.field_nT, "dip_deg": s.dip_deg}
            stream = replace(stream, meta={**stream.meta, **site})
            cfg = FilterConfig.from_stream(stream)
            if seed == 0:  # the oracle's measure and its process noise
                f = RssUKF(cfg)
                f.run(stream)
                sigma = np.deg2rad(noise_dps)
                assert np.sqrt(f._gwhite_ms) == pytest.approx(np.full(3, sigma), rel=0.1)
                q = f._noise(cfg.dt_s)
                want = max(prior**2 * f._rate_factor, float(np.min(f._gwhite_ms))) * cfg.dt_s**2
                assert q[0, 0] == q[1, 1] == q[2, 2] == pytest.approx(want, rel=1e-12)
                assert (want > prior**2 * f._rate_factor * cfg.dt_s**2) == (noise_dps == 0.5)
                f._gyro_now = False
                want = prior**2 * f._rate_factor * cfg.dt_s**2
                assert f._noise(cfg.dt_s)[0, 0] == pytest.approx(want, rel=1e-12)
            if noise_dps == 0.5:
                for tau in inc:
                    out = FastRssUKF(cfg, RssUKFParams(gyro_white_tau_s=tau)).run(stream)
                    e = attitude_errors(out, stream.truth, stream.t_s, 30.0, cfg.declination_rad)
                    inc[tau].append(e["inc"].rms_deg)
    assert np.mean(inc[2.0]) < 0.9 * np.mean(inc[0.0]), inc


def _no_mag(**changes):
    """A tests/foreign_gen.py stream without its magnetometer, the site's gravity and latitude
    given, and the horizontal earth rate's true component across the tool's azimuth (rad/s):
    ``e . h`` with ``e = W cos(lat)`` north and ``h = (-sin A, cos A, 0)``, ``-W cos(lat) sin A``."""
    import foreign_gen as fg

    s, stream = _foreign(**changes)
    stream = replace(stream, mag_nT=None, meta={**stream.meta, "g_mps2": s.g_mps2})
    across = -fg.EARTH_RATE_RPS * np.cos(np.deg2rad(s.latitude_deg)) * np.sin(np.deg2rad(s.azi_deg))
    return s, stream, across


def test_without_a_magnetometer_the_horizontal_earth_rate_across_the_azimuth_is_a_state():
    """Without a heading the horizontal earth rate's direction is unknown: only the vertical part
    is taken off the gyro, and state 9 is the horizontal part's component across the tool's
    azimuth at the alignment, prior ``W cos(lat) / sqrt(2)``, a constant (no process noise). On
    the independent generator's gyro-only spinning
    tool (no vibration, so that the tilt is seen well) the oracle's estimate moves from 0 to the
    physical value ``-W cos(lat) sin(A)`` (whatever the filter's free-running heading) and its
    sigma shrinks; a magnetometer, once used, makes the state the field's error again (its
    prior, the earth rate at the heading)."""
    s, stream, across = _no_mag(duration_s=150.0, rate_hz=20.0, vib_3x_g=0.0, vib_white_g=0.0)
    cfg = FilterConfig.from_stream(stream)
    f = RssUKF(cfg)
    f.run(stream)
    p0 = f._p0_earth
    assert p0 == pytest.approx(cfg.earth_rate_rps * np.cos(cfg.latitude_rad) / np.sqrt(2.0), rel=1e-12)
    assert f.earth_free and abs(across) > p0  # azimuth 120 deg: 0.87 W cos(lat)
    b, sigma = f.ukf.x[9], np.sqrt(f.ukf.P[9, 9])
    assert np.sign(b) == np.sign(across) and abs(b - across) < 0.5 * abs(across), (b, across)
    assert abs(b - across) < 1.5 * sigma and sigma < 0.75 * p0
    # its direction: across the tool's azimuth at the alignment, where the free-running heading
    # starts at 0 (so east), fixed; now (the heading has drifted 6 deg on the gyro) close to it
    np.testing.assert_allclose(f.earth_direction, [0.0, 1.0, 0.0], atol=1e-12)
    t = rotate_to_nav(f.q, np.array([0.0, 0.0, 1.0]))
    h = np.array([-t[1], t[0], 0.0]) / np.hypot(t[0], t[1])
    assert 0.0 < np.linalg.norm(h - f.earth_direction) < 0.2
    assert f._noise(f.config.dt_s)[9, 9] == 0.0
    x9 = f.ukf.x[9]
    f.q = quat_multiply(rotvec_to_quat(np.array([0.0, 0.0, 0.3])), f.q)  # the tool turns 0.3 rad
    np.testing.assert_array_equal(f._earth_direction(), f.earth_direction)
    f._fx(f.ukf.sigmas_f.copy(), f.config.dt_s)  # a step: the state's points are carried as they are
    assert f.ukf.x[9] == x9
    # a magnetometer sample (the field at the estimate): the state is the field's error again,
    # its prior, uncorrelated
    dip, dec = np.deg2rad(s.dip_deg), np.deg2rad(s.declination_deg)
    f._b_n = s.field_nT * np.array([np.cos(dip) * np.cos(dec), np.cos(dip) * np.sin(dec), np.sin(dip)])
    last = stream.frame(len(stream) - 1)
    f._gyro_now = False  # (the late heading from one sample: _acquire_heading)
    f._update(replace(last, mag_nT=rotate_to_body(f.q, f._b_n)), mag_ok=True)
    assert f.heading_known and not f.earth_free
    prior = f._p0_mag_bias**2 + f.params.p0_field_nT**2  # nT^2 (the earth rate's was 1e-9 rad^2/s^2)
    assert 0.9 * prior < f.ukf.P[9, 9] <= prior  # the prior, less what this one update told


def test_the_earth_rate_state_converges_to_the_physical_value_and_only_without_a_magnetometer():
    """The compiled filter (equal to the oracle: tests/test_fast_filters.py) over 600 s: the state
    converges within 1.5 sigma of ``-W cos(lat) sin(A)`` at azimuths 120 and 300 deg (opposite
    signs). A tool aligned without a gyro does not enter the mode (its rate is the
    magnetometer's). With a magnetometer the option changes nothing, bit for bit. Over seeds 0-3
    of the generator's no-magnetometer stream (its vibration) the inclination is better than with
    the earth rate taken off at the free-running heading (measured: 0.105 against 0.125 deg), and
    over 90 % of its errors within 2 sigma."""
    from rssbench.filter.kernels.rss import S_P, S_X, N

    for azi in (120.0, 300.0):
        _, stream, across = _no_mag(duration_s=600.0, azi_deg=azi)
        f = FastRssUKF(FilterConfig.from_stream(stream))
        f.run(stream)
        b, sigma = f.state[S_X + 9], np.sqrt(f.state[S_P + N * N - 1])
        assert f.earth_free and abs(b - across) < 1.5 * sigma and sigma < 0.4 * f._p0_earth, (azi, b, across)
    # without a gyro (and so without a magnetometer either, nothing gives a rate): not entered
    o = RssUKF(FilterConfig.from_stream(stream), RssUKFParams(use_gyro=False))
    head = slice(0, 300)
    o.run(SensorStream(t_s=stream.t_s[head], accel_mps2=stream.accel_mps2[head], meta=stream.meta))
    assert o.initialised and not o.earth_free
    # with a magnetometer: bit for bit the same
    _, mag_stream = _foreign(duration_s=20.0)
    cfg = FilterConfig.from_stream(mag_stream)
    on, off = (FastRssUKF(cfg, RssUKFParams(earth_rate_state=v)).run(mag_stream) for v in (True, False))
    np.testing.assert_array_equal(on.q_nb, off.q_nb)
    np.testing.assert_array_equal(on.inc_sigma_rad, off.inc_sigma_rad)
    inc, coverage = {True: [], False: []}, []
    for seed in range(4):
        _, stream, _ = _no_mag(seed=seed)
        cfg = FilterConfig.from_stream(stream)
        for v in inc:
            out = FastRssUKF(cfg, RssUKFParams(earth_rate_state=v)).run(stream)
            e = attitude_errors(out, stream.truth, stream.t_s, 60.0, cfg.declination_rad)
            inc[v].append(e["inc"].rms_deg)
            if v:
                coverage.append(sigma_coverage(out, stream.truth, stream.t_s, 60.0))
    assert np.mean(inc[True]) < 0.9 * np.mean(inc[False]), inc
    assert min(coverage) > 0.9, coverage


def test_the_disturbance_tolerance_is_the_homogeneous_fields_error_budget():
    """A magnetometer sample is disturbed where its total field is off by more than 3 sigma of
    what a homogeneous field shows the filter: the reference's error (a site's model: 150 nT),
    the hard iron not yet determined (its prior, 250 nT) and the white noise (10 nT),
    sqrt(150^2 + 250^2 + 10^2) = 291.7 nT; at most the fixed 5 % (``disturbance_sigmas = 0``: that
    alone). A learnt field has the larger prior hypot(150, 2 x 250). The dip's tolerance: the same
    budget as an angle and the filter's attitude covariance through the dip's gradient
    (``dip_from_budget``; without it the fixed 5 deg)."""
    s, stream = _foreign(duration_s=12.0)
    dip, dec = np.deg2rad(s.dip_deg), np.deg2rad(s.declination_deg)
    b_n = s.field_nT * np.array([np.cos(dip) * np.cos(dec), np.cos(dip) * np.sin(dec), np.sin(dip)])
    site = {"g_mps2": s.g_mps2, "total_field_nT": s.field_nT, "dip_deg": s.dip_deg}
    stream = replace(stream, meta={**stream.meta, **site})
    f = RssUKF(FilterConfig.from_stream(stream))
    f.run(stream)  # aligned, 12 s: the dip is checked too
    sigma = np.sqrt(150.0**2 + 250.0**2 + 10.0**2)
    assert np.sqrt(f._field_var) == pytest.approx(sigma, rel=1e-12)
    along = rotate_to_body(f.q, b_n / np.linalg.norm(b_n))
    field = rotate_to_body(f.q, b_n)
    t = stream.t_s[-1]
    for factor, disturbed in ((0.98, False), (1.02, True), (-0.98, False), (-1.02, True)):
        assert f._mag_disturbed(field + factor * 3 * sigma * along, t) == disturbed, factor
    # the dip: the field turned about magnetic east (its total the same) turns it by as much;
    # the tolerance is 3 sigma of the budget as an angle and the attitude's share (the dip's
    # gradient has unit length, so that share lies between 0 and P's largest eigenvalue)
    east = np.cross(np.array([0.0, 0.0, 1.0]), b_n)

    def turned(deg: float) -> np.ndarray:
        return Rotation.from_rotvec(np.deg2rad(deg) * east / np.linalg.norm(east)).apply(b_n)

    budget = np.rad2deg(sigma / s.field_nT)  # 0.315 deg
    most = np.rad2deg(np.sqrt((sigma / s.field_nT) ** 2 + np.linalg.eigvalsh(f._attitude_cov()).max()))
    assert budget < most < 0.5
    for deg, disturbed in ((0.98 * 3 * budget, False), (1.02 * 3 * most, True), (-1.02 * 3 * most, True)):
        assert f._mag_disturbed(rotate_to_body(f.q, turned(deg)), t) == disturbed, deg
    fixed = RssUKF(FilterConfig.from_stream(stream), RssUKFParams(dip_from_budget=False))
    fixed.run(stream)
    for deg, disturbed in ((4.5, False), (5.5, True)):  # the fixed 5 deg alone
        assert fixed._mag_disturbed(rotate_to_body(fixed.q, turned(deg)), t) == disturbed, deg
    # the fixed tolerance alone: 5 % lets 3 sigma through
    g = RssUKF(FilterConfig.from_stream(stream), RssUKFParams(disturbance_sigmas=0.0))
    g.run(stream)
    assert not g._mag_disturbed(rotate_to_body(g.q, b_n) * (1.0 + 0.045), t)
    assert g._mag_disturbed(rotate_to_body(g.q, b_n) * (1.0 + 0.055), t)
    # a tool whose hard iron may be 2,000 nT: 3 sigma (6,000 nT) beyond the 5 % cap, which rules
    tool = replace(stream, meta={**stream.meta, "mag_bias_nT": 2000.0})
    magnetised = RssUKF(FilterConfig.from_stream(tool))
    magnetised.run(tool)
    assert 3 * np.sqrt(magnetised._field_var) > 0.05 * s.field_nT
    m_field = rotate_to_body(magnetised.q, b_n)
    assert not magnetised._mag_disturbed(m_field * 1.045, t) and magnetised._mag_disturbed(m_field * 1.055, t)
    # a learnt field: the larger prior
    no_field = {k: v for k, v in stream.meta.items() if k != "total_field_nT"}
    learnt = RssUKF(FilterConfig.from_stream(replace(stream, meta=no_field)))
    assert learnt._field_meta is None
    assert np.sqrt(learnt._field_var) == pytest.approx(np.sqrt(150.0**2 + 500.0**2 + 250.0**2 + 10.0**2))


def test_a_steel_mass_that_adds_two_percent_is_flagged_and_the_heading_held_on_the_gyro():
    """The independent generator's spinning hard-iron tool passes a steel mass whose 2,000 nT
    point half along the field, half to magnetic east, for 10 s: the total field grows by 1,400
    nT (2.7 %: the fixed 5 % never sees it) and the field turns 2.5 deg in heading. Flagged
    through it, the heading carried by the gyro meanwhile, and no false alarm on the homogeneous
    field before and after (its 350 nT of hard iron included). Compiled equals the oracle
    (tests/test_fast_filters.py)."""
    s, stream = _foreign(duration_s=40.0, mag_bias_nT=(150.0, -100.0, 300.0))
    dip, dec = np.deg2rad(s.dip_deg), np.deg2rad(s.declination_deg)
    b_n = s.field_nT * np.array([np.cos(dip) * np.cos(dec), np.cos(dip) * np.sin(dec), np.sin(dip)])
    window = (stream.t_s >= 20.0) & (stream.t_s < 30.0)
    mag, stream_mag = stream.mag_nT.copy(), stream.mag_nT
    east = np.array([-np.sin(dec), np.cos(dec), 0.0])
    steel = 2000.0 * (b_n / np.linalg.norm(b_n) + east) / np.sqrt(2.0)
    mag[window] += rotate_to_body(stream.truth.q_nb[window], steel)
    site = {"g_mps2": s.g_mps2, "total_field_nT": s.field_nT, "dip_deg": s.dip_deg}
    stream = replace(stream, mag_nT=mag, meta={**stream.meta, **site})
    cfg = FilterConfig.from_stream(stream)
    out = {k: RssUKF(cfg, RssUKFParams(disturbance_sigmas=k)).run(stream) for k in (3.0, 0.0)}
    out["no steel"] = RssUKF(cfg).run(replace(stream, mag_nT=stream_mag))
    flagged = {k: (o.quality & Quality.MAG_DISTURBED) != 0 for k, o in out.items()}
    assert flagged[3.0][window].mean() > 0.95 and flagged[0.0][window].mean() == 0.0
    assert flagged[3.0][~window].mean() < 0.01
    azi = {  # the azimuth error through the anomaly, deg RMS (the output's north is true)
        k: float(np.sqrt(np.mean(np.rad2deg(wrap_pi(o.azi_rad - stream.truth.azi_rad))[window] ** 2)))
        for k, o in out.items()
    }
    # measured: 0.33 deg flagged, 0.37 through the fixed 5 %, 0.32 without the steel
    assert azi[3.0] < 0.95 * azi[0.0] and azi[3.0] < 1.1 * azi["no steel"], azi


def test_a_field_turned_in_dip_by_two_degrees_is_flagged_by_the_budget_and_the_heading_held():
    """The same tool passes a magnet that turns the field by 2 deg about magnetic east for 10 s,
    its total unchanged: the total check cannot see it, the fixed 5 deg dip does not, and the
    turn tilts what the magnetometer says. The dip's tolerance from the budget (3 sigma of the
    site model's, hard iron's and noise's share as an angle, and the filter's attitude
    covariance through the dip's gradient: about 1 deg on a converged tool) flags it; meanwhile
    the heading is carried by the gyro, and the homogeneous field raises no false alarm."""
    from scipy.spatial.transform import Rotation as R

    s, stream = _foreign(duration_s=40.0, mag_bias_nT=(150.0, -100.0, 300.0))
    dip, dec = np.deg2rad(s.dip_deg), np.deg2rad(s.declination_deg)
    b_n = s.field_nT * np.array([np.cos(dip) * np.cos(dec), np.cos(dip) * np.sin(dec), np.sin(dip)])
    east = np.array([-np.sin(dec), np.cos(dec), 0.0])
    turned = R.from_rotvec(np.deg2rad(2.0) * east).apply(b_n)
    window = (stream.t_s >= 20.0) & (stream.t_s < 30.0)
    mag = stream.mag_nT.copy()
    mag[window] += rotate_to_body(stream.truth.q_nb[window], turned - b_n)
    site = {"g_mps2": s.g_mps2, "total_field_nT": s.field_nT, "dip_deg": s.dip_deg}
    stream = replace(stream, mag_nT=mag, meta={**stream.meta, **site})
    cfg = FilterConfig.from_stream(stream)
    out = {b: RssUKF(cfg, RssUKFParams(dip_from_budget=b)).run(stream) for b in (True, False)}
    flagged = {b: (o.quality & Quality.MAG_DISTURBED) != 0 for b, o in out.items()}
    assert flagged[True][window].mean() > 0.9 and flagged[False][window].mean() == 0.0
    assert flagged[True][~window].mean() < 0.01
    err = {  # the attitude error through the anomaly, deg RMS (inclination, azimuth)
        b: tuple(
            float(np.sqrt(np.mean(np.rad2deg(wrap_pi(x - y))[window] ** 2)))
            for x, y in ((o.inc_rad, stream.truth.inc_rad), (o.azi_rad, stream.truth.azi_rad))
        )
        for b, o in out.items()
    }
    assert err[True][1] < 0.7 * err[False][1], err


@pytest.mark.parametrize("wrong", ["dip", "total"])
def test_a_site_field_off_by_more_than_its_budget_is_judged_by_the_fixed_tolerances_in_time(wrong):
    """The site's field as the user states it is off: its dip by 2 deg, or its total by 3 %, more
    than the error budget allows (about 1 deg, 875 nT). Every sample is then flagged, but a field
    that far off for ``BUDGET_PERSIST_S`` is the reference's error, not a passing disturbance:
    from then on the fixed 5 % / 5 deg judge it, the magnetometer is used again and the azimuth
    is known (without the latch it stayed shut out for good). A field off by less than its
    budget is never flagged."""
    from rssbench.filter.rss_ukf import BUDGET_PERSIST_S

    s, stream = _foreign(duration_s=70.0)
    dip = s.dip_deg + (2.0 if wrong == "dip" else 0.0)
    total = s.field_nT * (1.03 if wrong == "total" else 1.0)
    meta = {**stream.meta, "g_mps2": s.g_mps2, "total_field_nT": total, "dip_deg": dip}
    stream = replace(stream, meta=meta)
    f = FastRssUKF(FilterConfig.from_stream(stream))
    out = f.run(stream)
    flagged = (out.quality & Quality.MAG_DISTURBED) != 0
    t = stream.t_s
    first = t[np.flatnonzero(flagged)[0]]
    last = t[np.flatnonzero(flagged)[-1]]
    assert first < 20.0 and BUDGET_PERSIST_S - 1.0 < last - first < BUDGET_PERSIST_S + 1.0, (first, last)
    late = t > last + 5.0
    azi_err = np.rad2deg(np.abs(wrap_pi(out.azi_rad - stream.truth.azi_rad)))[late]
    assert azi_err.max() < 3.0, azi_err.max()
    assert not np.any(out.quality[late] & Quality.NO_MAGNETOMETER)
    small = replace(stream, meta={**meta, "total_field_nT": s.field_nT * 1.01, "dip_deg": s.dip_deg + 0.2})
    assert not np.any(FastRssUKF(FilterConfig.from_stream(small)).run(small).quality & Quality.MAG_DISTURBED)


# -- a magnetometer that starts late (its columns there, its values missing at first) ------------


def _late_magnetometer(late_s: float, learnt: bool, **changes):
    """A tests/foreign_gen.py stream whose magnetometer reads NaN before ``late_s``; the site's
    gravity given, and its field unless ``learnt`` (then the filter learns it from the data)."""
    import foreign_gen as fg

    s, stream = _foreign(**changes)
    mag = stream.mag_nT.copy()
    mag[stream.t_s < late_s] = np.nan
    meta = {**stream.meta, "g_mps2": s.g_mps2}
    if not learnt:  # the site's field as a user states it (FilterConfig builds field_ned_nT)
        meta.update(total_field_nT=s.field_nT, dip_deg=s.dip_deg)
    out = replace(stream, mag_nT=mag, meta=meta)
    options = FilterConfig.from_stream(out).options
    assert ("field_ned_nT" in options) != learnt
    field = fg.field_ned_nT(s)
    np.testing.assert_allclose(options.get("field_ned_nT", field), field, rtol=1e-12)
    return s, out


@pytest.mark.parametrize("learnt", [False, True], ids=["site-field", "learnt-field"])
def test_a_magnetometer_that_starts_late_gives_the_heading_and_until_then_it_is_unknown(learnt):
    """Aligned without a magnetometer (NaN for the first 6 s), the heading is the free-running
    one (0 at the start): every estimate says so (``NO_MAGNETOMETER``, azimuth sigma pi) until
    the magnetometer has given the heading, ``gyro_align_s`` after its first sample. Then the
    azimuth is the true one and the inclination is not thrown off. Before, with a site's field
    the free-running heading was reported with a sigma of 11-14 deg while 120 deg off, and the
    update on a 120 deg heading innovation tilted the inclination by 1 deg (-1.06 at 10.5 s of the
    same stream with a 10 s gap); with a learnt field the magnetometer was never used at all."""
    late = 6.0
    _, stream = _late_magnetometer(late, learnt, duration_s=20.0)
    cfg = FilterConfig.from_stream(stream)
    f = RssUKF(cfg)
    out = f.run(stream)
    t = stream.truth
    no_mag = (out.quality & Quality.NO_MAGNETOMETER) != 0
    settled = (out.quality & Quality.SETTLING) == 0
    first = int(np.flatnonzero(settled & ~no_mag)[0])  # the first estimate with a heading
    t_first = float(stream.t_s[first])
    assert late + f.params.gyro_align_s - 0.02 <= t_first <= late + f.params.gyro_align_s + 0.02
    assert settled[:first].sum() > 300  # (aligned seconds before it)
    assert np.all(no_mag[:first][settled[:first]]) and not np.any(no_mag[first:])
    np.testing.assert_array_equal(out.azi_sigma_rad[:first][settled[:first]], np.pi)
    assert f.heading_known and not f.earth_free
    after = stream.t_s >= t_first + 2.0
    azi_err = np.rad2deg(np.abs(wrap_pi(out.azi_rad - t.azi_rad)))
    assert azi_err[after].max() < 1.5, azi_err[after].max()
    assert np.all(azi_err[after] < 3.0 * np.rad2deg(out.azi_sigma_rad[after]) + 0.1)
    inc_err = np.rad2deg(np.abs(out.inc_rad - t.inc_rad))
    assert inc_err[first:].max() < 0.4, inc_err[first:].max()


def test_the_late_heading_turns_the_attitude_about_the_vertical_and_resets_only_its_variance():
    """``_acquire_heading`` against scipy's Rotation: a reading of the field at an attitude the
    filter's turned by 40 deg about the vertical turns the filter's attitude by 40 deg about the
    vertical (tilt unchanged); its covariance along the body-frame vertical ``u`` becomes the
    alignment's prior with no correlation left, and is unchanged across it (``J P J^T + p0^2 u
    u^T``)."""
    import foreign_gen as fg

    s, stream = _late_magnetometer(1e9, learnt=False, duration_s=4.0)
    f = RssUKF(FilterConfig.from_stream(stream))
    f.run(stream)
    assert f.initialised and not f.heading_known
    f._gyro_now = False  # one sample gives it
    f._w[:] = 0.0  # (no turn between the reading and the attitude)
    q_before, P_before = f.q.copy(), f.ukf.P.copy()
    true = Rotation.from_euler("z", 40.0, degrees=True) * Rotation.from_quat(q_before, scalar_first=True)
    reading = true.inv().apply(fg.field_ned_nT(s))
    assert f._acquire_heading(4.0, reading)
    before = Rotation.from_quat(q_before, scalar_first=True)
    turned = Rotation.from_quat(f.q, scalar_first=True) * before.inv()
    np.testing.assert_allclose(turned.as_rotvec(), [0.0, 0.0, np.deg2rad(40.0)], atol=1e-9)
    u = rotate_to_body(f.q, np.array([0.0, 0.0, 1.0]))
    P = f.ukf.P
    p0 = f.params.p0_attitude_rad**2
    np.testing.assert_allclose(P[0:3, 0:3] @ u, p0 * u, atol=1e-15)
    np.testing.assert_allclose(u @ P[0:3, 3:], 0.0, atol=1e-15)
    a = np.cross(u, [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(u, a)
    for v in (a, b):  # across the vertical: as before
        assert v @ P[0:3, 0:3] @ v == pytest.approx(v @ P_before[0:3, 0:3] @ v, rel=1e-12)
        np.testing.assert_allclose(v @ P[0:3, 3:], v @ P_before[0:3, 3:], rtol=1e-12, atol=1e-300)
    np.testing.assert_array_equal(P[3:, 3:], P_before[3:, 3:])
    assert f.heading_known


def test_rss_rts_carries_a_late_magnetometers_heading_back_to_the_start():
    """The backward pass starts from the forward pass's end, heading known, and carries it back
    over the seconds the forward pass had none: the smoothed azimuth there is the true one and
    not flagged ``NO_MAGNETOMETER`` (before, a 120 deg heading difference was fused as if small)."""
    from rssbench.filter.rss_rts import RssRTS

    _, stream = _late_magnetometer(6.0, learnt=False, duration_s=20.0)
    out = RssRTS(FilterConfig.from_stream(stream)).run(stream)
    early = (stream.t_s > 3.0) & (stream.t_s < 6.0)
    assert not np.any(out.quality[early] & Quality.NO_MAGNETOMETER)
    azi_err = np.rad2deg(np.abs(wrap_pi(out.azi_rad - stream.truth.azi_rad)))
    assert azi_err[early].max() < 1.0, azi_err[early].max()
    assert np.all(np.rad2deg(out.azi_sigma_rad[early]) < 1.0)
    inc_err = np.rad2deg(np.abs(out.inc_rad - stream.truth.inc_rad))
    assert inc_err[early].max() < 0.3, inc_err[early].max()
    # never a magnetometer (its columns NaN throughout), a learnt field: neither pass has a
    # heading, and where the forward pass has no attitude yet the backward pass's free-running
    # heading is no heading either: flagged, sigma pi, on every sample
    _, never = _late_magnetometer(1e9, learnt=True, duration_s=8.0)
    out = RssRTS(FilterConfig.from_stream(never)).run(never)
    assert np.all(out.quality & Quality.NO_MAGNETOMETER)
    np.testing.assert_array_equal(out.azi_sigma_rad, np.pi)


# -- the rate that turns the attitude over an interval -------------------------------------------


@pytest.mark.parametrize("midpoint", [True, False], ids=["midpoint", "later-reading"])
def test_the_attitude_turns_by_the_mean_of_the_intervals_two_rates(midpoint):
    """The independent generator's stick-slip (0 to 200 r/min at 100 Hz), its kinematics exact
    and every sensor at its time stamp, noise-free: turned by the mean of each interval's two
    gyro readings (the trapezoid rule, ``rate_midpoint``) the toolface follows to 0.25 deg; by the
    later reading alone it leads the other sensors by ``dt / 2`` of the rate, ``w dt / 2`` (a
    straight line through the toolface error against the rate has slope ``dt / 2`` to 10 %), 3
    deg and more at 200 r/min, which the updates cannot take out (the gyro carries the
    toolface)."""
    import foreign_gen as fg

    s = fg.noise_free(replace(fg.factor_matrix()["stick-slip-0-200rpm"], duration_s=20.0))
    stream = _stream_of(s)
    site = {"g_mps2": s.g_mps2, "field_ned_nT": fg.field_ned_nT(s).tolist()}
    stream = replace(stream, meta={**stream.meta, **site})
    cfg = FilterConfig.from_stream(stream)
    out = RssUKF(cfg, RssUKFParams(rate_midpoint=midpoint)).run(stream)
    late = stream.t_s > 8.0
    err = np.rad2deg(wrap_pi(out.tf_rad - stream.truth.tf_rad))[late]
    w = stream.gyro_rps[late, 2]
    assert np.abs(w).max() > 20.0  # 200 r/min reached
    slope = np.polyfit(w, err, 1)[0]  # deg per rad/s
    half_step = np.rad2deg(0.5 * cfg.dt_s)
    if midpoint:
        assert np.abs(err).max() < 0.25, np.abs(err).max()
        assert abs(slope) < 0.05 * half_step, (slope, half_step)
    else:
        assert np.abs(err).max() > 3.0, np.abs(err).max()
        assert slope == pytest.approx(half_step, rel=0.1), (slope, half_step)
