"""The compiled filters against their Python oracles, and the batched and chunked paths against
the single-stream kernel.

Compiled vs oracle is a tolerance, not bit equality: both UKFs use alpha = 1e-3, so the unscented
mean sums terms of ~1e5 x the points' spread and any round-off difference in a sigma point (numpy's
SIMD atan2/exp vs libm, BLAS summation order) moves the result by ~1e-9 rad. The oracle itself
moves that much when one input sample changes by one ulp
(``test_the_oracle_itself_moves_1e_9_on_a_one_ulp_input_change``). With alpha = 1, where nothing
amplifies round-off, compiled equals oracle to 1e-12
(``test_compiled_equals_oracle_to_1e_12_with_well_conditioned_sigma_points``).
Batched, chunked and step-vs-run are the same compiled code on the same numbers: bit equal.
"""

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest
from simkit import ideal_sensors

from rssbench.filter.geometry.attitude import wrap_pi
from rssbench.filter.interface.base import AttitudeStream, FilterConfig
from rssbench.filter.kernels.batch import run_batch, run_streams
from rssbench.filter.kernels.paper import FastPaperUKF, FastWhiteUKF
from rssbench.filter.kernels.rows import O_AZI, O_INC, O_Q, O_QUAL, O_SINC, O_SIZE, rows_to_stream
from rssbench.filter.kernels.rss import S_LAR, S_MBU, S_SPINNING, S_WKMS, S_WKN, S_WKVAR, FastRssUKF
from rssbench.filter.paper_ukf import PaperUKF, PaperUKFParams, WhiteUKF
from rssbench.filter.registry import make_filter
from rssbench.filter.rss_ukf import RssUKF, RssUKFParams
from rssbench.sim.mujoco_sim import BhaSimulator
from rssbench.sim.paper_experiment import PaperExperiment, simulate
from rssbench.sim.scenario import DriveSpec, HoleSpec, Scenario, SensorSpec
from rssbench.sim.stream import Quality, SensorFrame, SensorStream

#: compiled vs oracle, absolute: radians (angles, quaternion), radians (sigmas), m/s^2. The sigmas
#: share the angles' tolerance: the alpha = 1e-3 sigma points amplify a one-ulp difference to about
#: 1e-8 rad on the spoilt, gated streams (measured: 1.8e-8 in the azimuth sigma of a 0.5 rad spread,
#: angles 1e-8), whatever the alignment
TOL_ANGLE, TOL_SIGMA, TOL_ACCEL = 1e-7, 1e-7, 1e-6
FIELDS = ("t_s", "q_nb", "inc_rad", "azi_rad", "tf_rad", "inc_sigma_rad", "azi_sigma_rad", "tf_sigma_rad")


def assert_matches_oracle(fast: AttitudeStream, ref: AttitudeStream) -> None:
    """Same NaN pattern and flags exactly; values within the round-off tolerances."""
    np.testing.assert_array_equal(fast.quality, ref.quality)
    for name in (*FIELDS, "accel_filt_mps2"):
        a, b = getattr(fast, name), getattr(ref, name)
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=name)
        tol = TOL_ACCEL if name == "accel_filt_mps2" else TOL_SIGMA if "sigma" in name else TOL_ANGLE
        if name == "t_s":
            tol = 0.0
        if name in ("azi_rad", "azi_sigma_rad", "tf_rad", "tf_sigma_rad"):
            # the azimuth's and toolface's (and their sigmas') round-off grows as 1 / sin(inc) near vertical
            # (the paper's roll-stabilised run sits at 4 deg of inclination): compared where it is
            # conditioned
            if name in ("azi_rad", "tf_rad"):  # angles: the same within a turn (0 and 2 pi - 1e-15)
                a, b = np.where(np.isnan(a), a, wrap_pi(a - b)), np.where(np.isnan(b), b, 0.0)
            a, b = a * np.minimum(np.sin(ref.inc_rad), 1.0), b * np.minimum(np.sin(ref.inc_rad), 1.0)
        np.testing.assert_allclose(a, b, rtol=0, atol=tol, err_msg=name)


def assert_bit_equal(a: AttitudeStream, b: AttitudeStream) -> None:
    for name in (*FIELDS, "accel_filt_mps2", "quality"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def cut(s: SensorStream, n: int, **channels) -> SensorStream:
    """The first ``n`` samples of ``s``, channels replaced by ``channels`` (None drops one)."""
    keep = {k: getattr(s, k) for k in ("accel_mps2", "mag_nT", "gyro_rps", "rpm")}
    keep.update(channels)
    return SensorStream(
        t_s=s.t_s[:n], meta=s.meta, **{k: None if v is None else v[:n] for k, v in keep.items()}
    )


def foreign_stream(gen, cols: dict | None = None, mag: np.ndarray | None = None, **meta) -> SensorStream:
    """The independent generator's stream ``gen`` (its columns ``cols``, generated where not given;
    ``mag`` in place of its magnetometer's) as a SensorStream with the site's meta (gravity, the
    field's total and dip, declination, latitude), ``meta`` added or overriding."""
    import foreign_gen as fg

    cols = fg.generate(gen) if cols is None else cols
    site = {"g_mps2": gen.g_mps2, "total_field_nT": gen.field_nT, "dip_deg": gen.dip_deg,
            "declination_deg": gen.declination_deg, "latitude_deg": gen.latitude_deg}  # fmt: skip
    return SensorStream(
        t_s=cols["t_s"], accel_mps2=np.column_stack([cols[k] for k in fg.ACCEL]),
        mag_nT=np.column_stack([cols[k] for k in fg.MAG]) if mag is None else mag,
        gyro_rps=np.column_stack([cols[k] for k in fg.GYRO]), meta={**site, **meta},
    )  # fmt: skip


def spoil(s: SensorStream, seed: int = 0) -> SensorStream:
    """Bad input of every kind: NaN (the first sample too), a saturated axis of each sensor, a
    0.3 s gap in time, a magnetised collar (total field +30%), a NaN rpm."""
    rng = np.random.default_rng(seed)
    n = len(s)
    keep = np.ones(n, dtype=bool)
    keep[n // 3 : n // 3 + 30] = False
    accel = s.accel_mps2.copy()
    bad = np.concatenate([[0], rng.integers(1, n, 6)])
    accel[bad, rng.integers(0, 3, bad.size)] = np.nan
    accel[rng.integers(1, n, 3), 0] = s.meta.get("accel_range_mps2", 1e3)
    mag = None if s.mag_nT is None else s.mag_nT.copy()
    if mag is not None:
        mag[n // 2 : n // 2 + 40] *= 1.3
        mag[rng.integers(1, n, 3), 1] = np.nan
        mag[rng.integers(1, n, 2), 2] = s.meta.get("mag_range_nT", 1e6)
    gyro = None if s.gyro_rps is None else s.gyro_rps.copy()
    if gyro is not None:
        gyro[rng.integers(1, n, 3), 2] = np.nan
        gyro[rng.integers(1, n, 2), 0] = s.meta.get("gyro_range_rps", 1e3)
    rpm = None if s.rpm is None else s.rpm.copy()
    if rpm is not None:
        rpm[rng.integers(1, n, 3)] = np.nan
    pick = lambda a: None if a is None else a[keep]  # noqa: E731
    return SensorStream(
        t_s=s.t_s[keep], accel_mps2=accel[keep], mag_nT=pick(mag), gyro_rps=pick(gyro), rpm=pick(rpm),
        meta=s.meta,
    )  # fmt: skip


@pytest.fixture(scope="module")
def paper_stream() -> SensorStream:
    return simulate(PaperExperiment(mounting="roll-stabilised", duration_s=36.0, seed=3))


@pytest.fixture(scope="module")
def mujoco_stream() -> SensorStream:
    """Strapdown, off axis, spinning and steering: the MuJoCo options rss-ukf reads (radial
    offset, delays, field reference, sensor ranges) are all in its meta."""
    s = Scenario(
        duration_s=8.0,
        seed=5,
        drive=DriveSpec(rpm=120.0),
        hole=HoleSpec(inc_deg=40.0, azi_deg=120.0),
        sensor=SensorSpec(mounting="strapdown", radial_offset_m=0.02),
    )
    return BhaSimulator(s).simulate()


# -- paper-ukf, white-ukf ---------------------------------------------------------------------------
def test_registry_serves_the_compiled_filters():
    cfg = FilterConfig()
    assert type(make_filter("paper-ukf", cfg)) is FastPaperUKF
    assert type(make_filter("white-ukf", cfg)) is FastWhiteUKF
    assert type(make_filter("rss-ukf", cfg)) is FastRssUKF
    assert isinstance(make_filter("rss-ukf", cfg), RssUKF)  # options and config parsing shared


@pytest.mark.parametrize(
    "params",
    [
        None,
        PaperUKFParams(redraw=True),
        PaperUKFParams(initial_inc_azi_rad=(0.17, 1.47), use_noise_model=False),
    ],
    ids=["default", "redraw", "given-start-no-noise-model"],
)
def test_paper_ukf_matches_its_oracle_on_bad_input(paper_stream, params):
    s = spoil(paper_stream)
    cfg = FilterConfig.from_stream(s)
    fast = FastPaperUKF(cfg, params).run(s)
    assert_matches_oracle(fast, PaperUKF(cfg, params).run(s))
    assert np.any(fast.quality & Quality.MISSING)
    # no attitude before the first valid sample: the guard's placeholder, flagged, never NaN
    assert fast.quality[0] & Quality.SETTLING and fast.inc_rad[0] == 0.0
    assert fast.inc_sigma_rad[0] == np.pi


def test_paper_ukf_matches_its_oracle_on_a_mujoco_stream_without_declination(mujoco_stream):
    s = spoil(cut(mujoco_stream, 500))
    cfg = replace(FilterConfig.from_stream(s), declination_rad=None)
    assert_matches_oracle(FastPaperUKF(cfg).run(s), PaperUKF(cfg).run(s))
    assert_matches_oracle(FastWhiteUKF(cfg).run(s), WhiteUKF(cfg).run(s))
    no_mag = cut(s, len(s), mag_nT=None, rpm=None)
    out = FastPaperUKF(cfg).run(no_mag)
    assert_matches_oracle(out, PaperUKF(cfg).run(no_mag))
    assert np.all(out.quality[1:] & Quality.NO_MAGNETOMETER)


def test_the_oracle_itself_moves_1e_9_on_a_one_ulp_input_change(paper_stream):
    """Why compiled vs oracle is held to 1e-7 and not 1e-12: one ulp on one accelerometer sample
    moves the oracle's own output by far more than 1e-12 (measured ~1e-9 rad)."""
    s = cut(paper_stream, 300)
    accel = s.accel_mps2.copy()
    # one axis: one ulp up on all three can leave the sample's direction bit-equal (the ulps'
    # relative sizes nearly alike), which the filter's normalised reading then cannot see
    accel[5, 0] = np.nextafter(accel[5, 0], np.inf)
    cfg = FilterConfig.from_stream(s)
    a = PaperUKF(cfg).run(s)
    b = PaperUKF(cfg).run(cut(s, 300, accel_mps2=accel))
    moved = np.nanmax(np.abs(a.azi_rad - b.azi_rad))
    assert 1e-12 < moved < TOL_ANGLE


# -- to 1e-12 where the arithmetic allows it ------------------------------------------------------
TIGHT_VARIANTS = {
    "paper-ukf": PaperUKFParams(alpha=1.0),
    "paper-ukf-redraw": PaperUKFParams(alpha=1.0, redraw=True),
    "rss-ukf": RssUKFParams(alpha=1.0),
    "rss-ukf-gate-heading-only": RssUKFParams(alpha=1.0, use_gate=True, mag_heading_only=True),
    "rss-ukf-no-gyro-align-vibration": RssUKFParams(
        alpha=1.0, use_gyro=False, align_s=0.3, use_vibration_state=True
    ),
}


@pytest.mark.parametrize("variant", list(TIGHT_VARIANTS))
def test_compiled_equals_oracle_to_1e_12_with_well_conditioned_sigma_points(
    mujoco_stream, paper_stream, variant
):
    """With alpha = 1 (weights of order 1, not 1e5) nothing amplifies round-off, and the kernels
    reproduce their oracles to 1e-12 rad (angles, quaternion, sigmas) and 1e-11 m/s^2, with
    identical flags, on the same bad input: the transcription is exact; the 1e-9 of the default
    alpha = 1e-3 is the oracle's own round-off sensitivity."""
    params = TIGHT_VARIANTS[variant]
    if variant.startswith("paper"):
        s = spoil(cut(paper_stream, 600))
        cfg = FilterConfig.from_stream(s)
        fast, ref = FastPaperUKF(cfg, params).run(s), PaperUKF(cfg, params).run(s)
    else:
        s = spoil(cut(mujoco_stream, 500), seed=2)
        cfg = FilterConfig.from_stream(s)
        fast, ref = FastRssUKF(cfg, params).run(s), RssUKF(cfg, params).run(s)
    np.testing.assert_array_equal(fast.quality, ref.quality)
    for name in (*FIELDS, "accel_filt_mps2"):
        a, b = getattr(fast, name), getattr(ref, name)
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=name)
        tol = 1e-11 if name == "accel_filt_mps2" else 1e-12
        np.testing.assert_allclose(a, b, rtol=0, atol=tol, err_msg=name)


@pytest.mark.parametrize("integral", [False, True], ids=["windowed", "velocity-integral"])
def test_the_accelerometer_bias_estimate_is_transcribed_exactly(integral):
    """The bias and lever-arm estimates (issue 13: the site's gravity given, no radius: windows
    of the vertical specific force and of the body-frame residual once the tilt is known) on 18 s
    of a biased, off-axis, stick-slipping stream from the independent generator, spoilt with bad
    input (its gaps and NaN readings break the bias's velocity integral, where that is on): with
    alpha = 1 the kernel reproduces the oracle's bias and its covariance to 1e-12 and every
    output to 1e-11 (3.5 times the samples of the 1e-12 test above, its round-off a little
    further along)."""
    import foreign_gen as fg

    gen = replace(fg.baseline(), accel_bias_g=0.01, duration_s=18.0, radius_m=0.03, stick_slip=True)
    s = spoil(foreign_stream(gen), seed=5)
    cfg = FilterConfig.from_stream(s)
    params = RssUKFParams(alpha=1.0, accel_bias_window_s=0.5, accel_bias_velocity_integral=integral)
    fast_f, ref_f = FastRssUKF(cfg, params), RssUKF(cfg, params)
    fast, ref = fast_f.run(s), ref_f.run(s)
    assert ref_f._bias_est and abs(ref_f.accel_bias[0][2]) > 0.02  # it ran, and moved
    assert ref_f._lever_est and abs(ref_f._r_est[0]) > 0.01
    np.testing.assert_allclose(fast_f.state[S_LAR : S_LAR + 3], ref_f._r_est, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast_f.accel_bias[0], ref_f.accel_bias[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast_f.accel_bias[1], ref_f.accel_bias[1], rtol=0, atol=1e-14)
    np.testing.assert_array_equal(fast.quality, ref.quality)
    for name in FIELDS:
        np.testing.assert_allclose(getattr(fast, name), getattr(ref, name), rtol=0, atol=1e-11, err_msg=name)


@pytest.mark.parametrize("case", ["returned-clean", "returned-short-gap", "flat-spoilt"])
def test_the_velocity_walk_is_transcribed_exactly(case):
    """The velocity's walk measure (``RssUKF._walk``, ``_walk_upper``) on 36 s (spoilt: 44 s) of the
    independent generator's stream: returned by the collar's lateral mode and clean, with a 5 s memory (so
    that the running mean's step and its memory reach their caps) and the measure in use (it
    sets the velocity's process noise at the end); the same with one short gap (two samples
    lost at 30.23 s, in the middle of a step, after the tilt's gate has opened: the ring and the
    step's partial sum emptied, the gate not involved); or flat to DC and spoilt with bad input (a
    gap that empties the ring, NaN readings, saturated ones). With alpha = 1 the kernel's running
    mean and scatter equal the oracle's to 1e-12 of them, its count exactly, every output to the
    round-off tolerances."""
    import foreign_gen as fg

    from rssbench.filter.rss_ukf import WALK_MIN_N

    gen = replace(fg.baseline(), duration_s=36.0 if case == "returned-clean" else 44.0, vib_white_g=0.3)
    if case.startswith("returned"):
        s = foreign_stream(fg.returned(gen))
        if case == "returned-short-gap":
            keep = ~np.isin(np.arange(len(s)), [3023, 3024])
            pick = lambda a: None if a is None else a[keep]  # noqa: E731
            s = replace(s, t_s=s.t_s[keep], accel_mps2=s.accel_mps2[keep], mag_nT=pick(s.mag_nT),
                        gyro_rps=pick(s.gyro_rps), rpm=pick(s.rpm))  # fmt: skip
        params = RssUKFParams(alpha=1.0, accel_walk_tau_s=5.0)
    else:
        s = spoil(foreign_stream(gen), seed=7)
        params = RssUKFParams(alpha=1.0)  # (alpha 1e-3 amplifies round-off to 1e-9 of the attitude)
    cfg = FilterConfig.from_stream(s)
    fast_f, ref_f = FastRssUKF(cfg, params), RssUKF(cfg, params)
    assert_matches_oracle(fast_f.run(s), ref_f.run(s))
    assert ref_f._walk_n >= WALK_MIN_N and fast_f.state[S_WKN] == ref_f._walk_n
    assert fast_f.state[S_WKMS] == pytest.approx(ref_f._walk_ms, rel=1e-12, abs=1e-15)
    assert fast_f.state[S_WKVAR] == pytest.approx(ref_f._walk_var, rel=1e-10, abs=1e-18)
    if case == "returned-clean":
        dt = cfg.dt_s
        assert ref_f._walk_n * 0.5 > 2.0 * 5.0  # past the memory's cap (and the step's)
        assert ref_f._walk_upper() * dt < ref_f._white_ms * dt * dt  # the walk sets the noise
        assert ref_f._noise(dt)[6, 6] < 0.5 * ref_f._white_ms * dt * dt


@pytest.mark.parametrize(("sigmas", "budget"), [(3.0, True), (1.0, True), (3.0, False)])
def test_the_disturbance_tolerance_is_transcribed_exactly(sigmas, budget):
    """The error-budget tolerances of the disturbance check (the total field's; the dip's, from
    the budget and the attitude covariance, or fixed) on 25 s of the independent generator's
    hard-iron stream passing a steel mass that adds 1,200 nT along the field from 12 to 20 s, and
    turns it by 2 deg about magnetic east from 20 to 22 s (under the fixed 5 deg of dip): the
    same flags, sample for sample, and the outputs to the round-off tolerance; the turn flagged
    only with the dip's budget; at 1 sigma the check also trips on the homogeneous field."""
    import foreign_gen as fg
    from scipy.spatial.transform import Rotation

    gen = replace(fg.baseline(), duration_s=25.0, mag_bias_nT=(150.0, -100.0, 300.0))
    cols = fg.generate(gen)
    angles = np.column_stack([cols["true_azi_deg"], cols["true_inc_deg"], cols["true_tf_deg"]])
    q = Rotation.from_euler("ZYZ", angles, degrees=True)  # the truth, body to NED
    dip, dec = np.deg2rad(gen.dip_deg), np.deg2rad(gen.declination_deg)
    b_n = gen.field_nT * np.array([np.cos(dip) * np.cos(dec), np.cos(dip) * np.sin(dec), np.sin(dip)])
    turned = Rotation.from_rotvec(np.deg2rad(2.0) * np.array([-np.sin(dec), np.cos(dec), 0.0])).apply(b_n)
    mag = np.column_stack([cols[k] for k in fg.MAG])
    window = (cols["t_s"] >= 12.0) & (cols["t_s"] < 22.0)
    steel = (cols["t_s"] >= 12.0) & (cols["t_s"] < 20.0)
    mag[steel] += q[steel].inv().apply(1200.0 * b_n / np.linalg.norm(b_n))
    mag[window & ~steel] += q[window & ~steel].inv().apply(turned - b_n)
    s = foreign_stream(gen, cols, mag)
    cfg = FilterConfig.from_stream(s)
    params = RssUKFParams(disturbance_sigmas=sigmas, dip_from_budget=budget)
    fast, ref = FastRssUKF(cfg, params).run(s), RssUKF(cfg, params).run(s)
    assert_matches_oracle(fast, ref)
    disturbed = (fast.quality & Quality.MAG_DISTURBED) != 0
    assert disturbed[steel].mean() > 0.9
    assert (disturbed[window & ~steel].mean() > 0.9) == budget
    assert (disturbed[~window].mean() > 0.05) == (sigmas == 1.0)


def test_the_budgets_latch_on_a_wrong_site_field_is_transcribed_exactly():
    """A site dip 2 deg off (more than its budget): flagged until ``BUDGET_PERSIST_S`` of it,
    then the fixed tolerances (the latch): the same flags, sample for sample, and the outputs to
    the round-off tolerance."""
    import foreign_gen as fg

    from rssbench.filter.rss_ukf import BUDGET_PERSIST_S

    gen = replace(fg.baseline(), duration_s=50.0)
    s = foreign_stream(gen, dip_deg=gen.dip_deg + 2.0)
    cfg = FilterConfig.from_stream(s)
    fast, ref = FastRssUKF(cfg).run(s), RssUKF(cfg).run(s)
    assert_matches_oracle(fast, ref)
    flagged = np.flatnonzero(fast.quality & Quality.MAG_DISTURBED)
    assert flagged.size and s.t_s[flagged[-1]] - s.t_s[flagged[0]] == pytest.approx(BUDGET_PERSIST_S, abs=1.0)
    assert s.t_s[flagged[-1]] < 45.0


def test_the_hard_iron_estimate_is_transcribed_exactly():
    """The magnetometer's hard-iron estimate (the site's field given: window means of the residual
    across the heading and toolface directions, where the tool turned through a whole turn) on
    25 s of the independent generator's hard iron (150, -100, 300) nT, stick-slipping and steady,
    spoilt with bad input (gyro dropouts among it, each turned by the magnetometer's toolface):
    with alpha = 1 the kernel reproduces the oracle's five states to 1e-9 nT, their covariance to
    1e-9 nT^2 and every output (and the filtered accelerometer) to 1e-11, and the oracle finds the
    lateral hard iron to 20 nT on both; the field's error along the tilt direction (the UKF's
    tenth state, freed once the tool turned) to 1e-7 nT. The sensors' full scales are in the
    stick-slip stream's meta (spoil's readings at them are then flagged, not used as a 100 g
    sample)."""
    import foreign_gen as fg

    def hard_iron(stick_slip: bool) -> SensorStream:
        gen = replace(
            fg.baseline(), mag_bias_nT=(150.0, -100.0, 300.0), duration_s=25.0, stick_slip=stick_slip
        )
        meta: dict[str, float] = {"mag_bias_nT": 230.0, "mag_noise_nT": 20.0}
        if stick_slip:
            meta.update(accel_range_mps2=196.0, mag_range_nT=1e5, gyro_range_rps=50.0)
        return spoil(foreign_stream(gen, **meta), seed=5)

    params = RssUKFParams(alpha=1.0, accel_bias_window_s=0.5)
    for stick_slip in (True, False):
        s = hard_iron(stick_slip)
        cfg = FilterConfig.from_stream(s)
        fast_f, ref_f = FastRssUKF(cfg, params), RssUKF(cfg, params)
        assert fast_f.compiled
        fast, ref = fast_f.run(s), ref_f.run(s)
        assert ref_f._mag_bias_est and ref_f._p0_mag_bias == 230.0 and ref_f._mag_white == 20.0
        assert ref_f._mb_windows > 10 and abs(ref_f._m_est[0]) > 50.0  # it ran, and moved
        np.testing.assert_allclose(ref_f._m_est[0:2], [150.0, -100.0], rtol=0, atol=20.0)  # found
        x, P = fast_f.mag_bias
        np.testing.assert_allclose(x, ref_f._m_est, rtol=0, atol=1e-9)
        np.testing.assert_allclose(P, ref_f._P_m, rtol=0, atol=1e-9)
        np.testing.assert_allclose(fast_f.state[S_MBU : S_MBU + 3], ref_f._m_used, rtol=0, atol=1e-9)
        # the field's error along w (the tenth state), freed by the spin latch in both
        _, x_ukf, P_ukf = fast_f.nominal
        assert ref_f._spinning and fast_f.state[S_SPINNING] == 1.0 and abs(ref_f.ukf.x[9]) > 1.0
        np.testing.assert_allclose(x_ukf[9], ref_f.ukf.x[9], rtol=0, atol=1e-7)
        np.testing.assert_allclose(P_ukf[9], ref_f.ukf.P[9], rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(fast.quality, ref.quality)
        for name in (*FIELDS, "accel_filt_mps2"):
            np.testing.assert_allclose(
                getattr(fast, name), getattr(ref, name), rtol=0, atol=1e-11, err_msg=f"{name} {stick_slip=}"
            )


# -- rss-ukf ----------------------------------------------------------------------------------------
RSS_VARIANTS = {
    "default": None,
    "gate": RssUKFParams(use_gate=True),
    "align-0.3s": RssUKFParams(align_s=0.3),
    "no-gyro-option": RssUKFParams(use_gyro=False),
    "vibration-state-no-delay": RssUKFParams(use_vibration_state=True, use_delay=False),
    "no-mag-option-no-lever-arm": RssUKFParams(use_mag=False, use_centripetal=False),
    "heading-only-magnetometer": RssUKFParams(mag_heading_only=True),
    "heading-only-gate": RssUKFParams(mag_heading_only=True, use_gate=True),
    "accel-bias-state": RssUKFParams(use_accel_bias=True, use_velocity_state=False),
    "accel-measured-gravity": RssUKFParams(use_velocity_state=False),
    "velocity-state-gate": RssUKFParams(use_gate=True, velocity_std_mps=0.3),
    "no-gyro-alignment-no-rate-scaling": RssUKFParams(gyro_align_s=0.0, scale_noise_with_rate=False),
    "gyro-noise-prior": RssUKFParams(gyro_white_tau_s=0.0),
    "gyro-noise-measured-over-a-low-prior": RssUKFParams(gyro_noise_rps=0.0005, gyro_white_tau_s=0.5),
    "later-rate-alone": RssUKFParams(rate_midpoint=False),
    "no-walk-measure": RssUKFParams(accel_walk_tau_s=0.0),
}


@pytest.mark.parametrize("variant", list(RSS_VARIANTS))
def test_rss_ukf_matches_its_oracle_on_bad_input(mujoco_stream, variant):
    s = spoil(cut(mujoco_stream, 400 if variant != "default" else 800), seed=len(variant))
    cfg = FilterConfig.from_stream(s)
    params = RSS_VARIANTS[variant]
    fast = FastRssUKF(cfg, params).run(s)
    assert_matches_oracle(fast, RssUKF(cfg, params).run(s))
    q = fast.quality
    assert np.any(q & Quality.MISSING) and np.any(q & Quality.SATURATED) and np.any(q & Quality.GAP)
    if variant == "default":
        assert np.any(q & Quality.MAG_DISTURBED)


def test_rss_ukf_matches_its_oracle_on_stream_variants(mujoco_stream, paper_stream):
    """No gyro in the stream (magnetometer rate), no magnetometer, no field model in the meta
    (the reference field learnt from the data), a declination override, and the paper's noise
    model in the stream."""
    base = spoil(cut(mujoco_stream, 400), seed=1)
    meta = {k: v for k, v in base.meta.items() if k not in ("total_field_nT", "dip_deg")}
    cases = [
        cut(base, 400, gyro_rps=None),
        cut(base, 400, mag_nT=None),
        replace(base, meta=meta),
        spoil(cut(paper_stream, 400), seed=2),  # meta paper_noise_model: True
    ]
    for s in cases:
        cfg = FilterConfig.from_stream(s)
        assert_matches_oracle(FastRssUKF(cfg).run(s), RssUKF(cfg).run(s))
    assert FilterConfig.from_stream(cases[3]).options["use_noise_model"] is True
    assert "field_ned_nT" not in FilterConfig.from_stream(cases[2]).options
    cfg = replace(FilterConfig.from_stream(base), declination_rad=0.3)
    assert_matches_oracle(FastRssUKF(cfg).run(base), RssUKF(cfg).run(base))


def test_rss_ukf_per_axis_full_scales_match_the_oracle(mujoco_stream):
    """Full scales per axis (x, y, z): a reading above another axis' full scale but inside its
    own is used, one at its own axis' full scale is saturated, in the kernel (three parameter
    slots per sensor) as in the oracle, and the estimates equal the oracle's; the same readings
    judged against one number (the smallest axis') are saturated. (The spinning, off-axis
    sensor reads up to 44 m/s^2 on x and y, 9 on z; 48,000 and 21,000 nT; 0.02 and 12.6 rad/s.)"""
    s = cut(mujoco_stream, 400)
    accel, mag, gyro = s.accel_mps2.copy(), s.mag_nT.copy(), s.gyro_rps.copy()
    a_rng, m_rng, g_rng = [60.0, 60.0, 20.0], [6e4, 6e4, 3e4], [20.0, 20.0, 15.0]
    used = {"accel": 100, "mag": 150, "gyro": 200}  # x above z's full scale, inside its own
    accel[used["accel"], 0] = 50.0
    mag[used["mag"], 0] = -5.5e4
    gyro[used["gyro"], 0] = 18.0
    sat = {"accel": 120, "mag": 170, "gyro": 220}  # z at its own full scale
    accel[sat["accel"], 2] = a_rng[2]
    mag[sat["mag"], 2] = -m_rng[2]
    gyro[sat["gyro"], 2] = g_rng[2]
    meta = {**s.meta, "accel_range_mps2": a_rng, "mag_range_nT": m_rng, "gyro_range_rps": g_rng}
    s = replace(s, accel_mps2=accel, mag_nT=mag, gyro_rps=gyro, meta=meta)
    cfg = FilterConfig.from_stream(s)
    fast, ref = FastRssUKF(cfg).run(s), RssUKF(cfg).run(s)
    assert_matches_oracle(fast, ref)
    q = fast.quality
    for k in used.values():
        assert not q[k] & Quality.SATURATED, k
    for k in sat.values():
        assert q[k] & Quality.SATURATED, k
    assert np.count_nonzero(q & Quality.SATURATED) == len(sat)
    one = {"accel_range_mps2": min(a_rng), "mag_range_nT": min(m_rng), "gyro_range_rps": min(g_rng)}
    scalar = replace(s, meta={**s.meta, **one})
    q1 = FastRssUKF(FilterConfig.from_stream(scalar)).run(scalar).quality
    assert all(q1[k] & Quality.SATURATED for k in (*used.values(), *sat.values()))


def test_rss_ukf_live_frames_repeated_time_and_missing_channels(mujoco_stream):
    """step() on frames a live source could send: a repeated time stamp, time running backwards,
    a frame without its magnetometer or gyro; compiled step == oracle step, and run == step."""
    s = cut(mujoco_stream, 200)
    frames = list(s.frames())
    frames.insert(50, frames[49])  # repeated
    frames.insert(80, SensorFrame(frames[78].t_s - 0.5, frames[78].accel_mps2, frames[78].mag_nT))
    f = frames[120]
    frames[120] = SensorFrame(f.t_s, f.accel_mps2, None, f.gyro_rps, f.rpm)
    frames[121] = SensorFrame(frames[121].t_s, frames[121].accel_mps2, frames[121].mag_nT, None, None)
    cfg = FilterConfig.from_stream(s)
    fast, ref = FastRssUKF(cfg), RssUKF(cfg)
    for fr in frames:
        a, b = fast.step(fr), ref.step(fr)
        assert a.quality == b.quality
        np.testing.assert_allclose(a.q_nb, b.q_nb, rtol=0, atol=TOL_ANGLE)
        np.testing.assert_allclose(
            [a.inc_rad, a.azi_rad, a.tf_rad], [b.inc_rad, b.azi_rad, b.tf_rad], rtol=0, atol=TOL_ANGLE
        )
        assert a.t_s == b.t_s
    assert a.quality == b.quality
    fast.reset()
    again = [fast.step(fr) for fr in frames]
    assert [e.quality for e in again][50] & Quality.GAP and again[80].quality & Quality.GAP


@pytest.mark.parametrize("name", ["paper-ukf", "white-ukf", "rss-ukf"])
def test_compiled_run_equals_repeated_step_on_bad_input(mujoco_stream, name):
    s = spoil(cut(mujoco_stream, 300), seed=4)
    filt = make_filter(name, FilterConfig.from_stream(s))
    offline = filt.run(s)
    filt.reset()
    live = [filt.step(fr) for fr in s.frames()]
    for field in FIELDS:
        np.testing.assert_array_equal(getattr(offline, field), [getattr(e, field) for e in live])
    np.testing.assert_array_equal(offline.accel_filt_mps2, [e.accel_filt_mps2 for e in live])
    np.testing.assert_array_equal(offline.quality, [e.quality for e in live])


# -- batched and chunked ----------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["paper-ukf", "rss-ukf"])
def test_batched_equals_single_stream(mujoco_stream, name):
    streams = [spoil(cut(mujoco_stream, 350), seed=k) for k in range(3)]
    n = min(len(s) for s in streams)
    streams = [cut(s, n) for s in streams]
    filt = make_filter(name, FilterConfig.from_stream(streams[0]))
    batched = run_streams(filt, streams)
    for s, b in zip(streams, batched, strict=True):
        assert_bit_equal(b, filt.run(s))
    # streams really differ (else equality would prove little)
    assert not np.array_equal(batched[0].inc_rad, batched[1].inc_rad)


def test_batch_arrays_without_optional_channels(paper_stream):
    s = cut(paper_stream, 200, mag_nT=None)
    filt = FastPaperUKF(FilterConfig.from_stream(s))
    rows = run_batch(filt, np.stack([s.t_s] * 2), np.stack([s.accel_mps2] * 2), rpm=np.stack([s.rpm] * 2))
    assert rows.shape == (2, 200, O_SIZE)
    assert_bit_equal(rows_to_stream(rows[1], {}), filt.run(s))


@pytest.mark.parametrize("name", ["paper-ukf", "rss-ukf"])
def test_chunked_run_into_equals_one_shot(mujoco_stream, name):
    """The state carries over between chunks: chunk by chunk equals the whole stream at once."""
    s = spoil(cut(mujoco_stream, 500), seed=7)
    filt = make_filter(name, FilterConfig.from_stream(s))
    whole = filt.run(s)
    filt.reset()
    rows = np.empty((len(s), O_SIZE))
    edges = [0, 1, 77, 200, 201, 500]
    for a, b in itertools.pairwise(edges):
        part = SensorStream(
            t_s=s.t_s[a:b], accel_mps2=s.accel_mps2[a:b], mag_nT=s.mag_nT[a:b], gyro_rps=s.gyro_rps[a:b],
            rpm=s.rpm[a:b], meta=s.meta,
        )  # fmt: skip
        filt.run_into(part, rows[a:b])
    assert_bit_equal(rows_to_stream(rows, whole.meta), whole)


def test_rss_rts_runs_compiled_and_matches_its_python_passes(monkeypatch, mujoco_stream):
    """Both passes of rss-rts (forward, and backward warm-started by ``start_from``) run the
    compiled rss-ukf; with every option reported uncompiled they run the Python oracle, and the
    smoothed outputs agree to the compiled-vs-oracle tolerances, flags exactly."""
    from rssbench.filter.kernels import rss as fast_rss
    from rssbench.filter.rss_rts import RssRTS

    s = spoil(cut(mujoco_stream, 400), seed=4)
    cfg = FilterConfig.from_stream(s)
    compiled = RssRTS(cfg).run(s)
    monkeypatch.setattr(fast_rss, "uncompiled_options", lambda params, allowed: {"everything"})
    assert not FastRssUKF(cfg).compiled
    python = RssRTS(cfg).run(s)
    assert_matches_oracle(compiled, python)
    assert np.all(np.isfinite(compiled.inc_rad[5:]))


@pytest.mark.parametrize("learnt", [False, True], ids=["site-field", "learnt-field"])
def test_the_earth_rate_state_and_its_end_at_a_late_magnetometer_are_transcribed(mujoco_stream, learnt):
    """Aligned without a magnetometer (its frames missing for the first 3 s: past ALIGN_WAIT_S and
    the gyro alignment's second), the
    tenth state is the horizontal earth rate across the azimuth (``earth_rate_state``) and the
    heading unknown; the magnetometer's first ``gyro_align_s`` give the heading
    (``_acquire_heading``), the field learnt from its first sample where none was given, and the
    tenth state is the field's error again. Compiled equals the oracle throughout, and both
    switch at the same sample."""
    s = cut(mujoco_stream, 500)
    mag = s.mag_nT.copy()
    mag[:300] = np.nan
    meta = {k: v for k, v in s.meta.items() if not (learnt and k == "total_field_nT")}
    s = replace(s, mag_nT=mag, meta=meta)
    cfg = FilterConfig.from_stream(s)
    assert ("field_ned_nT" in cfg.options) != learnt
    first = cut(s, 250)
    fast, ref = FastRssUKF(cfg), RssUKF(cfg)
    rows = np.empty((len(s), O_SIZE))
    fast.run_into(first, rows[:250])
    ests = [ref.step(f) for f in first.frames()]
    assert fast.earth_free and ref.earth_free
    assert not fast.heading_known and not ref.heading_known
    np.testing.assert_allclose(fast.nominal[1][9], ref.ukf.x[9], rtol=0, atol=1e-12)
    rest = SensorStream(
        t_s=s.t_s[250:], accel_mps2=s.accel_mps2[250:], mag_nT=s.mag_nT[250:], gyro_rps=s.gyro_rps[250:],
        rpm=s.rpm[250:], meta=s.meta,
    )  # fmt: skip
    fast.run_into(rest, rows[250:])
    ests += [ref.step(f) for f in rest.frames()]
    assert not fast.earth_free and not ref.earth_free
    assert fast.heading_known and ref.heading_known
    np.testing.assert_allclose(rows[:, O_INC], [e.inc_rad for e in ests], rtol=0, atol=TOL_ANGLE)
    np.testing.assert_allclose(rows[:, O_AZI], [e.azi_rad for e in ests], rtol=0, atol=TOL_ANGLE)
    quality = rows[:, O_QUAL].astype(int)
    np.testing.assert_array_equal(quality, [e.quality for e in ests])
    no_mag = np.flatnonzero(quality & Quality.NO_MAGNETOMETER)  # until the heading is known
    assert 300 + RssUKFParams().gyro_align_s / cfg.dt_s - 2 <= no_mag[-1] < len(s) - 1
    np.testing.assert_allclose(fast.nominal[2], ref.ukf.P, rtol=1e-6, atol=1e-12)  # (nT^2 entries too)


@pytest.mark.parametrize("channels", [{}, {"mag_nT": None}], ids=["magnetometer", "no-magnetometer"])
def test_rss_rts_without_a_magnetometer_carries_the_earth_rate_state_backward(
    monkeypatch, mujoco_stream, channels
):
    """The backward pass of rss-rts starts in the forward pass's mode: without a magnetometer
    the tenth state is the horizontal earth rate along the forward pass's direction, its sign
    flipped with time as the gyro bias's and the velocity's are (x and P's rows and columns: D x,
    D P D), compiled and Python passes agreeing."""
    from rssbench.filter.rss_rts import BACKWARD_START_INFLATION, RssRTS

    s = cut(mujoco_stream, 300, **channels)
    cfg = FilterConfig.from_stream(s)
    forward = FastRssUKF(cfg)
    forward.run(s)
    assert forward.earth_free == ("mag_nT" in channels)
    starts = []
    start_from = FastRssUKF.start_from
    monkeypatch.setattr(
        FastRssUKF, "start_from", lambda self, *a, **k: (starts.append(a), start_from(self, *a, **k))[1]
    )
    again = RssRTS(cfg)
    again.carry_calibration = False  # the ablation's "learnt again": no calibration handed on
    again.run(s)
    assert starts.pop()[6] is None
    out = RssRTS(cfg).run(s)
    assert np.all(np.isfinite(out.inc_rad[5:]))
    (_, x_b, P_b, free_b, h_b, heading_b, cal_b), (_, x_f, P_f) = starts[0], forward.nominal
    # and the forward pass's self-calibration, none of it sign-flipped (rssbench.filter.calibration)
    cal_f = forward.calibration
    # (3 s: the estimates have not started; the noise measures have)
    assert cal_f.accel_white_n > 0 and np.all(cal_f.gyro_white_ms > 0.0) and cal_b is not None
    for name in type(cal_f).__dataclass_fields__:
        np.testing.assert_array_equal(getattr(cal_b, name), getattr(cal_f, name), err_msg=name)
    assert heading_b == forward.heading_known == ("mag_nT" not in channels)
    d = np.ones(10)
    d[3:6] = -1.0
    assert forward._velocity  # the third block is the velocity: -v in reversed time
    d[6:9] = -1.0
    if free_b:
        d[9] = -1.0
    assert np.any(x_f[6:9] != 0.0)
    np.testing.assert_array_equal(x_b, d * x_f)
    np.testing.assert_allclose(P_b, BACKWARD_START_INFLATION * d[:, None] * P_f * d[None, :], rtol=1e-15)
    assert free_b == forward.earth_free and (h_b is None) == (forward.earth_direction is None)
    if free_b:
        np.testing.assert_array_equal(h_b, forward.earth_direction)
        assert np.any(P_f[9, :9] != 0.0)  # a correlation the flip must turn
    if "mag_nT" in channels:
        q, x, P = forward.nominal
        fast, ref = FastRssUKF(cfg), RssUKF(cfg)
        fast.start_from(q, x, P, earth_free=True)
        ref.start_from(q, x, P, earth_free=True)
        assert fast.earth_free and ref.earth_free
        back = cut(s, 100)
        rows = np.empty((len(back), O_SIZE))
        fast.run_into(back, rows)  # (run would reset)
        want = [e.inc_rad for e in map(ref.step, back.frames())]
        np.testing.assert_allclose(rows[:, O_INC], want, rtol=0, atol=TOL_ANGLE)
        assert fast.earth_free and ref.earth_free


@pytest.mark.parametrize("integral", [False, True], ids=["windowed", "velocity-integral"])
def test_the_compiled_calibration_and_its_warm_start_equal_the_oracle(monkeypatch, integral):
    """``calibration`` read from the kernel's state slots equals the oracle's attributes after the
    same 25 s (every field: the accelerometer bias, the lever arm (no radius given), the hard iron
    (a turning tool), the white, gyro-white and walk measures), and a warm start with it continues
    as the oracle's does (rss-rts's backward pass: its slot copy, ``write_calibration``; the
    bias's velocity integral, where on, started again in both)."""
    import foreign_gen as fg

    from rssbench.filter.calibration import Calibration

    hard_iron = (150.0, -100.0, 300.0)
    gen = fg.returned(
        replace(fg.baseline(), radius_m=0.03, accel_bias_g=0.01, mag_bias_nT=hard_iron, duration_s=29.0)
    )
    s = foreign_stream(gen)
    cfg = FilterConfig.from_stream(s)
    cfg = replace(cfg, options={**cfg.options, "accel_bias_velocity_integral": integral})
    fast, ref = FastRssUKF(cfg), RssUKF(cfg)
    assert fast.compiled and fast._lever_est and fast._bias_est and fast._mag_bias_est
    k = 2500
    first = cut(s, k)
    rest = SensorStream(
        t_s=s.t_s[k:], accel_mps2=s.accel_mps2[k:], mag_nT=s.mag_nT[k:], gyro_rps=s.gyro_rps[k:], meta=s.meta
    )
    fast.run(first)
    ref.run(first)
    c_fast, c_ref = fast.calibration, ref.calibration
    assert c_ref.accel_bias_windows >= 20 and c_ref.lever_arm_windows >= 20 and c_ref.mag_bias_windows >= 20
    assert c_ref.walk_n > 0 and c_ref.gyro_white_n > 2000
    for name in Calibration.__dataclass_fields__:
        want = getattr(c_ref, name)
        assert want is not None, name
        np.testing.assert_allclose(getattr(c_fast, name), want, rtol=1e-6, atol=1e-12, err_msg=name)
    q, x, P = ref.q.copy(), ref.ukf.x.copy(), ref.ukf.P.copy()
    fast2, ref2 = FastRssUKF(cfg), RssUKF(cfg)
    fast2.start_from(q, x, P, calibration=c_ref)
    ref2.start_from(q, x, P, calibration=c_ref)
    rows = np.empty((len(rest), O_SIZE))
    fast2.run_into(rest, rows)  # (run would reset)
    ests = [ref2.step(f) for f in rest.frames()]
    np.testing.assert_allclose(rows[:, O_INC], [e.inc_rad for e in ests], rtol=0, atol=TOL_ANGLE)
    np.testing.assert_allclose(rows[:, O_AZI], [e.azi_rad for e in ests], rtol=0, atol=TOL_ANGLE)
    np.testing.assert_allclose(rows[:, O_SINC], [e.inc_sigma_rad for e in ests], rtol=0, atol=TOL_SIGMA)
    after_fast, after_ref = fast2.calibration, ref2.calibration
    assert after_ref.accel_bias_windows > c_ref.accel_bias_windows  # it went on from there
    for name in Calibration.__dataclass_fields__:
        np.testing.assert_allclose(
            getattr(after_fast, name), getattr(after_ref, name), rtol=1e-6, atol=1e-10, err_msg=name
        )
    # rss-rts: its backward pass holds the forward pass's calibration when it starts to run
    from rssbench.filter.rss_rts import RssRTS

    held = []
    run_recording = FastRssUKF.run_recording

    def spy(self, stream):
        held.append(self.calibration)
        return run_recording(self, stream)

    monkeypatch.setattr(FastRssUKF, "run_recording", spy)
    RssRTS(cfg).run(s)
    monkeypatch.undo()
    forward = FastRssUKF(cfg)
    forward.run(s)
    want = forward.calibration
    assert held[0].accel_bias_windows == 0 and want.accel_bias_windows >= 25
    assert np.abs(want.accel_bias[2]) > 0.05 and want.mag_bias_windows >= 25  # an axial 0.01 g, found
    for name in Calibration.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(held[1], name), getattr(want, name), err_msg=name)


@pytest.mark.parametrize(
    "params", [None, RssUKFParams(gyro_noise_rps=0.0005)], ids=["default", "gyro-noise-measured"]
)
def test_compiled_start_from_equals_the_oracle(mujoco_stream, params):
    """A warm start; with a low gyro prior the measured gyro noise rules (the measure starts
    again with the warm start's first samples)."""
    s = cut(mujoco_stream, 120)
    cfg = FilterConfig.from_stream(s)
    rng = np.random.default_rng(2)
    q = np.array([-0.3, 0.5, 0.6, 0.2])  # not unit, negative scalar part: normalised and flipped
    x = rng.normal(0.0, 1e-3, 10)
    a = rng.normal(0.0, 1e-3, (10, 10))
    P = a @ a.T + 1e-6 * np.eye(10) + 1e-9 * rng.normal(size=(10, 10))  # slightly asymmetric
    fast, ref = FastRssUKF(cfg, params), RssUKF(cfg, params)
    fast.start_from(q, x, P)
    ref.start_from(q, x, P)
    qf, xf, Pf = fast.nominal
    np.testing.assert_allclose(qf, ref.q, rtol=0, atol=1e-15)
    np.testing.assert_allclose(xf, ref.ukf.x, rtol=0, atol=0)
    np.testing.assert_allclose(Pf, ref.ukf.P, rtol=0, atol=1e-18)
    assert fast.initialised
    rows, q_rec, p_rec = fast.run_recording(s)
    ests = [ref.step(f) for f in s.frames()]  # the warm-started oracle, stepped (run would reset)
    np.testing.assert_allclose(rows[:, O_INC], [e.inc_rad for e in ests], rtol=0, atol=TOL_ANGLE)
    q_out, p_out = ref.output_attitude()  # at the time stamp: carried forward by the gyro's delay
    assert ref.lead_s > 0.005  # the simulator's gyro chain is delayed like the others
    np.testing.assert_allclose(q_rec[-1], q_out, rtol=0, atol=TOL_ANGLE)
    np.testing.assert_allclose(p_rec[-1], p_out, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rows[-1, O_Q : O_Q + 4], q_out, rtol=0, atol=TOL_ANGLE)


def test_ideal_stream_fast_equals_oracle_to_the_same_tolerance():
    """Error-free sensors (the tightest case for the filter's own dynamics)."""
    s = BhaSimulator(
        Scenario(duration_s=3.0, drive=DriveSpec(rpm=150.0), sensor=ideal_sensors(mounting="strapdown"))
    ).simulate()
    cfg = FilterConfig.from_stream(s)
    assert_matches_oracle(FastRssUKF(cfg).run(s), RssUKF(cfg).run(s))


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_iter_stream_chunks_equal_the_one_shot_read(tmp_path, mujoco_stream, suffix):
    from rssbench.sim.streamio import iter_stream, read_stream, write_stream

    path = write_stream(spoil(cut(mujoco_stream, 500), seed=3), tmp_path / f"s{suffix}")
    whole = read_stream(path)
    chunks = list(iter_stream(path, rows=97))
    assert [len(c) for c in chunks[:2]] == [97, 97] and sum(len(c) for c in chunks) == len(whole)
    for name in ("t_s", "accel_mps2", "mag_nT", "gyro_rps", "rpm"):
        joined = np.concatenate([getattr(c, name) for c in chunks])
        np.testing.assert_array_equal(joined, getattr(whole, name))
    assert chunks[-1].meta == whole.meta


def test_iter_stream_errors_name_the_file_row_of_a_later_chunk(tmp_path):
    from rssbench.errors import InputError
    from rssbench.sim.streamio import iter_stream

    t = np.arange(300) * 0.01
    t[250] = t[249]  # time stands still in the third chunk
    path = tmp_path / "bad.csv"
    lines = ["t_s,ax_mps2,ay_mps2,az_mps2"] + [f"{float(v)!r},0,0,9.8" for v in t]
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"bad.csv: column t_s, row 251: .* expected strictly increasing"):
        list(iter_stream(path, rows=100))


@pytest.mark.parametrize(
    "name, suffix", [("rss-ukf", ".parquet"), ("paper-ukf", ".csv"), ("raw", ".csv"), ("raw", ".parquet")]
)
def test_cli_filter_in_chunks_equals_one_shot(tmp_path, monkeypatch, mujoco_stream, name, suffix):
    """rssbench filter reads, filters and writes chunk by chunk; the file equals the one-shot run.
    (A CSV has no site data: gravity would be the median |accel| of the first chunk, so it is given.)"""
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    from rssbench.cli import main
    from rssbench.filter.interface.output import write_attitude
    from rssbench.sim import streamio

    src = streamio.write_stream(spoil(cut(mujoco_stream, 600), seed=9), tmp_path / f"in{suffix}")
    monkeypatch.setattr(streamio, "CHUNK_ROWS", 128)
    flags = [] if suffix == ".parquet" else ["--gravity", "9.81"]
    assert main(["filter", str(src), "-f", name, "-o", str(tmp_path / f"chunked{suffix}"), *flags]) == 0
    stream = streamio.read_stream(src)
    cfg = FilterConfig.from_stream(stream, g_mps2=9.81 if flags else None)
    whole = make_filter(name, cfg).run(stream)
    write_attitude(whole, tmp_path / f"whole{suffix}")
    read = pq.read_table if suffix == ".parquet" else pacsv.read_csv
    a, b = read(tmp_path / f"chunked{suffix}"), read(tmp_path / f"whole{suffix}")
    assert a.num_rows == len(stream) and a.schema == b.schema
    for column in a.column_names:  # NaN equal to NaN (raw's missing samples), else bit-equal
        np.testing.assert_array_equal(a[column].to_numpy(), b[column].to_numpy(), err_msg=column)


def test_every_option_of_the_oracles_is_compiled():
    """Fails when an option is added to a Python filter and not to its kernel (the filter would
    then fall back to Python for it: correct, but slow)."""
    from dataclasses import fields

    from rssbench.filter.kernels import paper as fast_paper
    from rssbench.filter.kernels import rss as fast_rss

    assert {f.name for f in fields(RssUKFParams)} == fast_rss.COMPILED_OPTIONS
    assert {f.name for f in fields(PaperUKFParams)} == fast_paper.COMPILED_OPTIONS


def test_an_option_the_kernel_lacks_falls_back_to_the_oracle(monkeypatch, mujoco_stream):
    from rssbench.errors import InputError
    from rssbench.filter.kernels import rss as fast_rss

    monkeypatch.setattr(fast_rss, "COMPILED_OPTIONS", fast_rss.COMPILED_OPTIONS - {"use_gate"})
    s = spoil(cut(mujoco_stream, 200), seed=11)
    cfg = FilterConfig.from_stream(s)
    params = RssUKFParams(use_gate=True)
    assert FastRssUKF(cfg).compiled  # the option at its default: still compiled
    slow = FastRssUKF(cfg, params)
    assert not slow.compiled
    ref = RssUKF(cfg, params).run(s)
    assert_bit_equal(slow.run(s), ref)  # the oracle's own numbers, not the kernel's
    slow.reset()
    rows = np.empty((len(s), O_SIZE))
    slow.run_into(s, rows)
    assert_bit_equal(rows_to_stream(rows, ref.meta), ref)
    with pytest.raises(InputError, match="runs in Python"):
        run_batch(slow, s.t_s[None], s.accel_mps2[None])


# -- the scalar building blocks -----------------------------------------------------------------
def test_mod2pi_and_wrap_pi_fast_paths_are_bit_equal_to_numpy():
    """The in-range shortcut of :func:`mod2pi` gives numpy's floored modulo bit for bit, at the
    edges too (signed zeros, one ulp inside and outside a turn, subnormals, inf, NaN)."""
    from rssbench.filter.kernels.core import TWO_PI, mod2pi, wrap_pi

    rng = np.random.default_rng(0)
    edges = [0.0, -0.0, TWO_PI, -TWO_PI, np.pi, -np.pi, 5e-324, -5e-324, 1e-300, -1e-300, np.inf, -np.inf]
    edges += [np.nextafter(v, d) for v in (TWO_PI, -TWO_PI, np.pi, -np.pi) for d in (0.0, 10.0, -10.0)]
    xs = np.concatenate([rng.uniform(-30.0, 30.0, 20_000), rng.normal(0.0, 1e-12, 500), edges, [np.nan]])
    with np.errstate(invalid="ignore"):
        want_mod = np.mod(xs, TWO_PI)
        want_wrap = np.mod(xs + np.pi, TWO_PI) - np.pi
    got_mod = np.array([mod2pi(x) for x in xs])
    got_wrap = np.array([wrap_pi(x) for x in xs])
    # bit equality, NaN included (the views as integers compare signed zeros and NaN exactly)
    np.testing.assert_array_equal(got_mod.view(np.int64) == want_mod.view(np.int64), True)
    np.testing.assert_array_equal(got_wrap.view(np.int64) == want_wrap.view(np.int64), True)


def test_survey_angles_lie_in_one_turn_where_the_modulo_rounds_to_2pi():
    """``np.mod(-1e-17, 2 pi)`` is ``2 pi`` itself (the sum rounds), an azimuth of 360 deg; the
    survey angles' ``turn_angle`` makes that case 0 and is ``np.mod`` everywhere else (NaN stays
    NaN), the compiled one bit-equal to numpy's. A quaternion a hair west of north reads 0, never
    2 pi, in both twins' ``quat_to_survey`` (the compiled one had output 2 pi exactly where the
    oracle read 0.0 on a still stream: tests/test_bad_values.py)."""
    from rssbench.filter.geometry.attitude import quat_to_survey, survey_to_quat, turn_angle
    from rssbench.filter.kernels.core import TWO_PI
    from rssbench.filter.kernels.core import quat_to_survey as fast_survey
    from rssbench.filter.kernels.core import turn_angle as fast_turn

    rng = np.random.default_rng(1)
    edges = [np.nan, -1e-17, -0.0]
    xs = np.concatenate([rng.normal(0.0, 1e-15, 2000), rng.uniform(-20.0, 20.0, 2000), edges])
    with np.errstate(invalid="ignore"):
        want = np.mod(xs, TWO_PI)
    got = turn_angle(xs)
    assert np.all((got[~np.isnan(xs)] >= 0.0) & (got[~np.isnan(xs)] < TWO_PI))
    rounds = want == TWO_PI
    assert np.count_nonzero(rounds) > 100  # the case is common near 0, not an edge
    np.testing.assert_array_equal(got[rounds], 0.0)
    np.testing.assert_array_equal(got[~rounds], want[~rounds])  # NaN in the same place too
    fast = np.array([fast_turn(x) for x in xs])
    np.testing.assert_array_equal(fast.view(np.int64), got.view(np.int64))
    q = survey_to_quat(-1e-17 * np.arange(1, 200), 0.6, -1e-17 * np.arange(1, 200))
    for azi_tf in (quat_to_survey(q)[::2], np.array([fast_survey(*r)[::2] for r in q]).T):
        assert np.all((azi_tf[0] >= 0.0) & (azi_tf[0] < TWO_PI)) and np.all(azi_tf[1] < TWO_PI)
    one = quat_to_survey(survey_to_quat(-1e-17, 0.6, -1e-17))  # one quaternion: scalars, as np.mod's
    assert all(np.ndim(v) == 0 and 0.0 <= float(v) < TWO_PI for v in one)


def test_the_survey_equations_and_the_paper_kernel_keep_their_angles_in_one_turn():
    """The survey equations (raw, lowpass, paper-ukf's and rss-ukf's oracles read them) and
    paper-ukf's and white-ukf's kernel survey of the filtered accelerometer: each angle whose
    ``np.mod`` rounds to 2 pi itself reads in ``[0, 2 pi)``. Drawn for each way it arises: a
    gravity toolface a hair below 0; a magnetic toolface and an azimuth a hair below 0 with no
    declination, and a hair above 0 with a declination a hair larger (their sum a hair below 0:
    the old double ``np.mod`` with 0 added made the first case 0 already, not this one); near
    vertical, the toolface the magnetic one. The kernel's centre point (paper-ukf's output)
    equals the survey equations' angles bit for bit on all of them."""
    from rssbench.filter.geometry.survey import survey
    from rssbench.filter.kernels.core import TWO_PI
    from rssbench.filter.kernels.paper import _azimuth_yx, _survey_point, paper_config

    rng = np.random.default_rng(3)
    y = rng.normal(0.0, 1e-15, 1000)
    one, zero = np.ones_like(y), np.zeros_like(y)
    tilted = np.column_stack([-one, y, np.full_like(y, 0.5)])  # gravity toolface atan2(y, 1)
    vertical = np.column_stack([np.full_like(y, 1e-4), zero, one])  # inclination 0.006 deg
    b_tf = np.column_stack([one, -y, np.full_like(y, 0.3)])  # magnetic toolface atan2(y, 1)
    b_azi = np.column_stack([one, zero, np.full_like(y, 0.3)])  # azimuth atan2(-c y, .), c > 0
    with np.errstate(invalid="ignore"):
        assert np.count_nonzero(np.mod(np.arctan2(y, 1.0), TWO_PI) == TWO_PI) > 100  # the case is drawn
    m = 1e-16  # a magnetic toolface and azimuth a hair above 0, a declination a hair larger
    b_m = np.array([[1.0, -m, 0.3]])  # magnetic toolface atan2(m, 1) = m
    g_m = np.array([[-1.0, -m / 0.5, 0.5]])  # the azimuth of b_azi[0] with it: a hair above 0
    cases = [(tilted, b_tf, d) for d in (None, 0.0)] + [(tilted, b_azi, d) for d in (None, 0.0)]
    cases += [(vertical, b_tf, d) for d in (None, 0.0)]
    mtf_m = float(survey(tilted[:1], b_m).mtf_rad[0])
    azi_m = float(survey(g_m, b_azi[:1]).azi_rad[0])
    assert 0.0 < mtf_m < 1e-15 and 0.0 < azi_m < 1e-15
    for value in (mtf_m, azi_m):
        decl = -float(np.nextafter(value, np.inf))
        assert np.mod(value + decl, TWO_PI) == TWO_PI  # what the sum read before
    cases += [
        (tilted[:1], b_m, -float(np.nextafter(mtf_m, np.inf))),
        (g_m, b_azi[:1], -float(np.nextafter(azi_m, np.inf))),
    ]
    cases += [(vertical[:1], b_m, -float(np.nextafter(mtf_m, np.inf)))]
    for g, b, decl in cases:
        s = survey(g, b, declination_rad=decl)
        for name in ("gtf_rad", "mtf_rad", "azi_rad", "tf_rad"):
            v = getattr(s, name)
            assert np.all((v >= 0.0) & (v < TWO_PI)), (name, decl, v.max())
        # the compiled survey of a centre point (paper-ukf's and white-ukf's output)
        par = paper_config(PaperUKF(FilterConfig(declination_rad=decl)))
        for k in range(len(g)):
            ya, xa = _azimuth_yx(*g[k], *b[k])
            got = _survey_point(*g[k], True, ya, xa, *b[k], par)[:4]
            want = (s.inc_rad[k], s.azi_rad[k], s.gtf_rad[k], s.tf_rad[k])
            assert np.array(got).view(np.int64).tolist() == np.array(want).view(np.int64).tolist()
    assert survey(g_m, b_azi[:1], declination_rad=-float(np.nextafter(azi_m, np.inf))).azi_rad[0] == 0.0


def test_unmanaged_view_refuses_a_strided_array():
    from rssbench.filter.kernels.core import unmanaged

    a = np.arange(12.0)
    np.testing.assert_array_equal(unmanaged(a.reshape(3, 4)), a.reshape(3, 4))
    with pytest.raises(ValueError, match="not C-contiguous"):
        unmanaged(a[::2])


# -- the lane (SIMD over streams) kernel ----------------------------------------------------------
def _random_spd(rng, n, k, bad_lanes=()):
    """``k`` random ``n x n`` covariances as lanes ``(n, n, k)``; ``bad_lanes`` made indefinite."""
    a = rng.normal(size=(k, n, n))
    p = a @ a.transpose(0, 2, 1) + 0.1 * np.eye(n)
    for j in bad_lanes:
        p[j] -= 5.0 * np.abs(np.linalg.eigvalsh(p[j])).max() * np.outer(np.eye(n)[0], np.eye(n)[0])
    return np.ascontiguousarray(p.transpose(1, 2, 0))


def test_lane_algebra_is_bit_equal_to_the_scalar_functions():
    """Each lane form against its scalar twin in fast_core, lane by lane, bit for bit, an
    indefinite matrix (the eigen fallback) among them."""
    from rssbench.filter.kernels import core as fc
    from rssbench.filter.kernels import lanes as fl

    rng = np.random.default_rng(7)
    k, n, npts, m = 13, 4, 9, 3
    P = _random_spd(rng, n, k, bad_lanes=(2, 9))
    x = rng.normal(size=(n, k))
    sig, L = np.zeros((npts, n, k)), np.zeros((n, n, k))
    s, bad, one_a, one_out = np.zeros(k), np.zeros(k), np.zeros((n, n)), np.zeros((n, n))
    fl.sigma_points_lanes(x, P, 0.7, L, sig, s, bad, one_a, one_out)
    np.testing.assert_array_equal(np.flatnonzero(bad), [2, 9])
    Wm, Wc = rng.normal(size=npts), rng.normal(size=npts)
    mean, cov, r = np.zeros((n, k)), np.zeros((n, n, k)), np.zeros((npts, n, k))
    fl.ut_mean_lanes(sig, Wm, n, mean)
    fl.ut_cov_lanes(sig, mean, Wc, n, r, cov)
    z = rng.normal(size=(npts, m, k))
    zm, S, rz, pxz = np.zeros((m, k)), np.zeros((m, m, k)), np.zeros((npts, m, k)), np.zeros((n, m, k))
    fl.ut_mean_lanes(z, Wm, m, zm)
    fl.ut_cov_lanes(z, zm, np.abs(Wc), m, rz, S)
    fl.cross_cov_lanes(sig, mean, z, zm, Wc, m, pxz)
    y = rng.normal(size=(m, k))
    xu, Pu = mean.copy(), _random_spd(rng, n, k)
    P_before = Pu.copy()
    Ls, Kg, KS = np.zeros((m, m, k)), np.zeros((n, m, k)), np.zeros((n, m, k))
    fl.kalman_update_lanes(xu, Pu, S, pxz, y, m, Ls, Kg, KS, s)
    for j in range(k):
        sig1, L1 = np.zeros((npts, n)), np.zeros((n, n))
        fc.sigma_points(x[:, j].copy(), P[:, :, j].copy(), 0.7, L1, sig1)
        np.testing.assert_array_equal(sig[:, :, j], sig1)
        mean1, cov1, r1 = np.zeros(n), np.zeros((n, n)), np.zeros((npts, n))
        fc.ut_mean(sig1, Wm, n, mean1)
        fc.ut_cov(sig1, mean1, Wc, n, r1, cov1)
        np.testing.assert_array_equal(mean[:, j], mean1)
        np.testing.assert_array_equal(cov[:, :, j], cov1)
        z1 = np.ascontiguousarray(z[:, :, j])
        zm1, S1, rz1, pxz1 = np.zeros(m), np.zeros((m, m)), np.zeros((npts, m)), np.zeros((n, m))
        fc.ut_mean(z1, Wm, m, zm1)
        fc.ut_cov(z1, zm1, np.abs(Wc), m, rz1, S1)
        fc.cross_cov(sig1, mean1, z1, zm1, Wc, m, pxz1)
        np.testing.assert_array_equal(S[:, :, j], S1)
        np.testing.assert_array_equal(pxz[:, :, j], pxz1)
        xu1, Pu1 = mean1.copy(), P_before[:, :, j].copy()
        fc.kalman_update(
            xu1, Pu1, S1, pxz1, y[:, j].copy(), m, np.zeros((m, m)), np.zeros((n, m)), np.zeros((n, m))
        )
        np.testing.assert_array_equal(xu[:, j], xu1)
        np.testing.assert_array_equal(Pu[:, :, j], Pu1)


def _lane_streams(name: str) -> list[SensorStream]:
    """Streams of one kind, each spoilt differently (bad input of every kind at other samples)."""
    if name == "near-vertical":
        base = simulate(PaperExperiment(mounting="strapdown", inc_deg=3.0, duration_s=12.0, seed=4))
    else:
        base = simulate(PaperExperiment(mounting="roll-stabilised", duration_s=12.0, seed=2))
    streams = [spoil(cut(base, 380), seed=k) for k in range(70)]
    n = min(len(s) for s in streams)
    streams = [cut(s, n) for s in streams]
    if name == "no-magnetometer-no-rpm":
        streams = [cut(s, n, mag_nT=None, rpm=None) for s in streams]
    return streams


LANE_CASES = {
    "paper-ukf": (FastPaperUKF, None, "paper"),
    "white-ukf": (FastWhiteUKF, None, "paper"),
    "paper-ukf-redraw-alpha-1": (FastPaperUKF, PaperUKFParams(redraw=True, alpha=1.0), "paper"),
    "paper-ukf-near-vertical": (FastPaperUKF, None, "near-vertical"),
    "paper-ukf-no-magnetometer-no-rpm": (FastPaperUKF, None, "no-magnetometer-no-rpm"),
}


@pytest.mark.parametrize("case", list(LANE_CASES))
def test_lane_kernel_is_bit_equal_to_the_single_stream_kernel(case):
    """70 streams (more than ``batch.LANES`` = 64, so at least two lane groups on any number of
    cores), each with NaN, saturation, a gap and a magnetised collar at its own samples: every
    stream's rows from the lane kernel equal its own single-stream run bit for bit."""
    cls, params, kind = LANE_CASES[case]
    streams = _lane_streams(kind)
    filt = cls(FilterConfig.from_stream(streams[0]), params)
    batched = run_streams(filt, streams)
    for s, b in zip(streams, batched, strict=True):
        assert_bit_equal(b, filt.run(s))
    assert not np.array_equal(batched[0].inc_sigma_rad, batched[1].inc_sigma_rad, equal_nan=True)


def test_near_vertical_toolface_spread_matches_the_oracle_to_1e_12():
    """At 3 deg (the near-vertical threshold) the sigma points straddle it: some take the
    magnetic toolface and some the gravity toolface, in the compiled spread as in the oracle's.
    With alpha = 1 (see the tight test above: at 1e-3 the near-vertical azimuth spread, several
    radians, carries the oracle's own 1e-9 round-off sensitivity)."""
    s = simulate(PaperExperiment(mounting="strapdown", inc_deg=3.0, duration_s=20.0, seed=4))
    cfg = FilterConfig.from_stream(s)
    params = PaperUKFParams(alpha=1.0)
    for stream in (s, cut(s, len(s), mag_nT=None)):
        fast, ref = FastPaperUKF(cfg, params).run(stream), PaperUKF(cfg, params).run(stream)
        np.testing.assert_array_equal(fast.quality, ref.quality)
        for name in FIELDS:
            a, b = getattr(fast, name), getattr(ref, name)
            np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=name)
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12, err_msg=name)
    near = (fast.quality & Quality.NEAR_VERTICAL) != 0
    assert 0 < near.sum() < len(near)  # both sides of the threshold are visited


def test_batch_writes_into_a_given_output_array_and_checks_it(paper_stream):
    from rssbench.errors import InputError

    streams = [cut(paper_stream, 200)] * 3
    filt = FastPaperUKF(FilterConfig.from_stream(streams[0]))
    t = np.stack([s.t_s for s in streams])
    a = np.stack([s.accel_mps2 for s in streams])
    out = np.full((3, 200, O_SIZE), 7.0)
    got = run_batch(filt, t, a, out=out)
    assert got is out and not np.any(out == 7.0)
    np.testing.assert_array_equal(out, run_batch(filt, t, a))
    with pytest.raises(InputError, match="batch out: shape"):
        run_batch(filt, t, a, out=np.zeros((3, 199, O_SIZE)))


def test_small_angle_series_equals_atan2_to_round_off():
    from rssbench.filter.kernels.core import diff_angle, small_angle, small_angle_ok

    rng = np.random.default_rng(3)
    d = np.concatenate([rng.uniform(-1e-3, 1e-3, 5000), rng.normal(0.0, 1e-7, 500)])
    r = rng.uniform(0.1, 1e4, d.size)
    y, x = r * np.sin(d), r * np.cos(d)
    got = np.array([small_angle(a, b) for a, b in zip(y, x, strict=True)])
    assert all(small_angle_ok(a, b) for a, b in zip(y, x, strict=True))
    # a few ulp of libm's atan2 (a wrong series coefficient would be off by 1e-14 or more)
    want = np.array([math.atan2(a, b) for a, b in zip(y, x, strict=True)])
    np.testing.assert_allclose(got, want, rtol=1e-15, atol=0)
    # outside the series' range, and at zeros and NaN, it is atan2 itself
    for a, b in [(0.5, 1.0), (1.0, -1.0), (0.0, 0.0), (0.0, -1.0), (np.nan, 1.0), (2e-3, 1.0)]:
        assert not small_angle_ok(a, b)
        np.testing.assert_array_equal(diff_angle(a, b), np.arctan2(a, b))


def test_unmanaged_lanes_keep_every_field_in_place():
    """The reference-count-free copy of the lane arrays lists the fields by hand: each must
    land under its own name (same shape, same memory)."""
    from rssbench.filter.kernels import paper_batch as fb

    lanes = fb.make_lanes(5)
    views = fb._unmanaged_lanes(lanes)
    for name in fb.Lanes._fields:
        a, v = getattr(lanes, name), getattr(views, name)
        assert v.shape == a.shape and v.ctypes.data == a.ctypes.data, name
    del views


def test_a_dead_accelerometer_at_power_up_is_flagged_not_a_crash():
    """A logger that writes zeros for the accelerometer's first 1.5 s and then real readings
    (gravity given by the site, the independent generator's 20 s): the zeros were the gyro
    alignment's gravity, of length 0, and the kernel stopped on a NaN covariance. Now each reading
    under ``MIN_ACCEL_MPS2`` is flagged missing and not used; the alignment waits for real ones,
    the kernel equals the oracle, and the attitude is the generator's after 15 s. A stream whose
    accelerometer is all zeros gives the placeholder on every sample, flagged missing."""
    import foreign_gen as fg

    from rssbench.filter.interface.guard import MIN_ACCEL_MPS2

    gen = replace(fg.baseline(), duration_s=20.0)
    s = foreign_stream(gen)
    accel = s.accel_mps2.copy()
    accel[:150] = 0.0
    accel[150:153] = [[MIN_ACCEL_MPS2 * 0.5, 0.0, 0.0], [0.0, -0.01, 0.02], [0.0, 0.0, 0.049]]
    s = replace(s, accel_mps2=accel)
    cfg = FilterConfig.from_stream(s)
    fast, ref = FastRssUKF(cfg).run(s), RssUKF(cfg).run(s)
    assert_matches_oracle(fast, ref)
    assert np.all(fast.quality[:153] & Quality.MISSING)
    assert not np.any(fast.quality[153:] & Quality.MISSING)
    late = s.t_s >= 15.0
    truth = np.deg2rad(fg.generate(gen)["true_inc_deg"])
    err = np.rad2deg(np.abs(fast.inc_rad[late] - truth[late]))
    assert np.all(np.isfinite(fast.inc_sigma_rad)) and err.max() < 0.5
    dead = replace(s, accel_mps2=np.zeros_like(accel))
    out = FastRssUKF(cfg).run(dead)
    assert np.all(out.quality & Quality.MISSING) and np.all(out.quality & Quality.SETTLING)
    assert np.all(out.inc_sigma_rad == np.pi)


def test_a_sample_interval_longer_than_the_running_means_is_filtered():
    """A slow survey log, one sample every 5 s: longer than the 2 s over which the white-noise
    measures run, so their weight ``dt / tau`` was over 1 and they diverged (1e28 within 200
    samples) until the update's innovation covariance was singular and the kernel stopped. Each
    weight is now at most 1 (the mean is then the last term), which leaves every stream with
    ``dt < tau`` bit for bit as it was. A still sensor at inclination 35 deg from the
    independent generator, 0.2 Hz for 1,500 s: the kernel equals the oracle, and after the first
    minute the inclination's RMS error is under 0.2 deg, every error within 3 of its sigmas."""
    import foreign_gen as fg

    gen = replace(fg.baseline(), rate_hz=0.2, duration_s=1500.0, rpm=0.0, vib_3x_g=0.0, vib_white_g=0.001)
    cols = fg.generate(gen)
    s = foreign_stream(gen, cols)
    cfg = FilterConfig.from_stream(s)
    assert cfg.dt_s == pytest.approx(5.0)
    fast, ref = FastRssUKF(cfg).run(s), RssUKF(cfg).run(s)
    assert_matches_oracle(fast, ref)
    late = s.t_s >= 60.0
    err = np.rad2deg(fast.inc_rad[late]) - cols["true_inc_deg"][late]
    assert np.sqrt(np.mean(err**2)) < 0.2
    assert np.all(np.abs(err) < 3.0 * np.rad2deg(fast.inc_sigma_rad[late]))


def test_rss_rts_flags_the_dead_accelerometer_as_rss_ukf_does_under_the_noise_model():
    """With the paper's noise model on (its deterministic part taken off the readings before the
    smoother's two passes), a dead accelerometer's zeros stay zeros: rss-rts flags the same rows
    missing as rss-ukf, which judges the reading itself (before: 0 - p_k, 4-9 m/s^2 at 60 r/min,
    passed for a reading and was aligned on)."""
    import foreign_gen as fg

    from rssbench.filter.rss_rts import RssRTS

    gen = replace(fg.baseline(), duration_s=20.0, rpm=60.0)
    s = foreign_stream(gen, paper_noise_model=True)
    accel = s.accel_mps2.copy()
    accel[:150] = 0.0
    s = replace(s, accel_mps2=accel, rpm=np.full(len(s), 60.0))
    cfg = FilterConfig.from_stream(s)
    assert cfg.options["use_noise_model"] is True
    ukf, rts = FastRssUKF(cfg).run(s), RssRTS(cfg).run(s)
    dead = np.arange(len(s)) < 150
    np.testing.assert_array_equal(ukf.quality & Quality.MISSING != 0, dead)
    np.testing.assert_array_equal(rts.quality & Quality.MISSING != 0, dead)
