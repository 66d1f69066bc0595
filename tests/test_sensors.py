"""The sensor-error chain: each stage against an independent oracle, and chunked == one-shot."""

import itertools
import math

import numpy as np
import pytest
from numpy.testing import assert_array_equal
from scipy import signal
from scipy.spatial.transform import Rotation

from rssbench.errors import InputError
from rssbench.sim.noise import NoiseParams, discrete_accelerometer
from rssbench.sim.sensors import AxisErrors, SensorChain

ALL_ERRORS = AxisErrors(
    bias=0.05, scale=2e-3, misalignment_deg=0.3, noise=0.01, range=12.0, quantisation=1e-3
)


NO_ERRORS = AxisErrors()


def chain(errors=NO_ERRORS, dt=1e-3, decimation=1, seed=1, **kw):
    return SensorChain(errors, dt, decimation, np.random.default_rng(seed), **kw)


def sine_fit_amplitude(t, y, f_hz):
    """Least-squares amplitude of a sinusoid of frequency f_hz sampled at t (aliases included)."""
    basis = np.column_stack([np.sin(2 * np.pi * f_hz * t), np.cos(2 * np.pi * f_hz * t), np.ones_like(t)])
    coef, *_ = np.linalg.lstsq(basis, y, rcond=None)
    return float(np.hypot(coef[0], coef[1]))


def test_zero_errors_decimation_1_is_identity():
    x = np.random.default_rng(2).normal(0.0, 10.0, (500, 3))
    values, saturated = chain().process(x)
    assert_array_equal(values, x)
    assert not saturated.any()
    assert saturated.shape == (500,) and saturated.dtype == bool


def test_bias_scale_misalignment_of_a_constant_input():
    x = np.array([3.0, -7.5, 9.81])
    c = chain(
        AxisErrors(bias=0.1, scale=1e-2, misalignment_deg=1.0),
        dt=1e-4,
        decimation=10,
        seed=7,
        dynamics=discrete_accelerometer(NoiseParams(), 1e-4),
    )
    d = c.drawn
    expected = np.diag(1.0 + d["scale"]) @ d["misalignment"] @ x + d["bias"]
    values, saturated = c.process(np.tile(x, (2000, 1)))
    # the filters start in steady state, so every sample, the first included, is the oracle's
    np.testing.assert_allclose(values, np.tile(expected, (200, 1)), rtol=0, atol=1e-12)
    assert not saturated.any()
    assert np.all(np.abs(d["bias"]) > 0) and np.all(np.abs(d["scale"]) > 0)
    assert not np.allclose(expected, x, atol=1e-3)  # the errors are not negligible


def test_draw_order_is_as_documented():
    e = AxisErrors(bias=0.2, scale=3e-3, misalignment_deg=0.5)
    c = chain(e, seed=11)
    rng = np.random.default_rng(11)
    assert_array_equal(c.drawn["bias"], 0.2 * rng.standard_normal(3))
    assert_array_equal(c.drawn["scale"], 3e-3 * rng.standard_normal(3))
    angles = np.deg2rad(0.5 * rng.standard_normal(3))
    # small-angle oracle: M = I + [angles]x to second order, an active rotation of the vector
    skew = np.array([[0, -angles[2], angles[1]], [angles[2], 0, -angles[0]], [-angles[1], angles[0], 0]])
    np.testing.assert_allclose(c.drawn["misalignment"], np.eye(3) + skew, atol=np.sum(angles**2))
    with pytest.raises(ValueError):
        c.drawn["bias"][0] = 1.0  # read-only


def test_misalignment_is_a_rotation_of_the_given_size():
    sigma_deg = 0.5
    angles = []
    for seed in range(2000):
        m = chain(AxisErrors(misalignment_deg=sigma_deg), seed=seed).drawn["misalignment"]
        np.testing.assert_allclose(m @ m.T, np.eye(3), atol=1e-14)
        assert np.linalg.det(m) == pytest.approx(1.0, abs=1e-14)
        angles.append(np.rad2deg(Rotation.from_matrix(m).as_rotvec()))
    std = np.std(np.array(angles), axis=0)
    assert np.all(np.abs(std / sigma_deg - 1.0) < 0.2), std


@pytest.mark.parametrize("decimation", [1, 10])
def test_noise_std_at_the_output_rate(decimation):
    n_out = 20_000
    x = np.tile([1.0, -2.0, 3.0], (n_out * decimation, 1))
    values, _ = chain(AxisErrors(noise=0.05), decimation=decimation, seed=3).process(x)
    err = values - x[:n_out]
    assert values.shape == (n_out, 3)
    np.testing.assert_allclose(np.std(err, axis=0), 0.05, rtol=0.03)
    assert np.std(err) == pytest.approx(0.05, rel=0.015)  # pooled: 5 standard errors
    assert np.all(np.abs(np.mean(err, axis=0)) < 4 * 0.05 / np.sqrt(n_out))
    corr = np.corrcoef(err.T)  # independent axes
    assert np.all(np.abs(corr[np.triu_indices(3, 1)]) < 0.05)


def test_saturation_clips_and_flags():
    x = np.array([[0.0, 0.0, 0.0], [4.9, -5.0, 5.0], [5.1, 0.0, 0.0], [0.0, -6.0, 0.0], [0, 0, 1e9]])
    values, saturated = chain(AxisErrors(range=5.0)).process(x)
    expected = np.array([[0.0, 0.0, 0.0], [4.9, -5.0, 5.0], [5.0, 0.0, 0.0], [0.0, -5.0, 0.0], [0, 0, 5.0]])
    assert_array_equal(values, expected)
    assert_array_equal(saturated, [False, False, True, True, True])


def test_quantisation_to_the_lsb():
    lsb = 0.0125
    e = AxisErrors(bias=0.3, scale=1e-2, misalignment_deg=0.5, noise=0.02)
    x = np.random.default_rng(4).normal(0.0, 3.0, (3000, 3))
    raw, _ = chain(e, seed=5).process(x)
    quantised, _ = chain(AxisErrors(**{**e.__dict__, "quantisation": lsb}), seed=5).process(x)
    steps = quantised / lsb
    np.testing.assert_allclose(steps, np.round(steps), rtol=0, atol=1e-9)
    assert np.max(np.abs(quantised - raw)) <= lsb / 2 + 1e-12
    assert np.max(np.abs(quantised - raw)) > 0.4 * lsb  # it did quantise


def test_decimation_keeps_the_last_sample_of_each_block():
    ramp = np.arange(60.0)[:, None] * np.array([1.0, -2.0, 0.5])
    values, _ = chain(decimation=6, anti_alias=False).process(ramp)
    assert_array_equal(values, ramp[5::6])
    assert values[0, 0] == 5.0


@pytest.mark.parametrize("f_hz", [45.0, 90.0])
def test_anti_aliasing_attenuates_as_designed(f_hz):
    # physics 1 kHz, output 100 Hz, cutoff 40 Hz. 45 Hz is just above the cutoff (the design gives
    # about -5.7 dB there); 90 Hz would alias onto 10 Hz and must lose more than 20 dB.
    dt, dec = 1e-3, 10
    t = np.arange(4000) * dt
    x = np.sin(2 * np.pi * f_hz * t)[:, None] * np.ones(3)
    t_out = t[dec - 1 :: dec]
    keep = t_out > 1.0  # past the filter's transient
    with_aa, _ = chain(decimation=dec, dt=dt).process(x)
    without, _ = chain(decimation=dec, dt=dt, anti_alias=False).process(x)
    amp = sine_fit_amplitude(t_out[keep], with_aa[keep, 0], f_hz)
    amp_ref = sine_fit_amplitude(t_out[keep], without[keep, 0], f_hz)
    assert amp_ref == pytest.approx(1.0, abs=1e-9)
    sos = signal.butter(4, 40.0, output="sos", fs=1000.0)
    _, h = signal.sosfreqz(sos, worN=[f_hz], fs=1000.0)
    assert amp / amp_ref == pytest.approx(abs(h[0]), rel=1e-6)
    if f_hz > 50.0:
        assert 20 * np.log10(amp / amp_ref) < -20.0
    else:
        assert 20 * np.log10(amp / amp_ref) < -3.0
    np.testing.assert_array_equal(with_aa[:, 0], with_aa[:, 2])


def test_anti_aliasing_passes_low_frequencies():
    dt, dec = 1e-3, 10
    t = np.arange(5000) * dt
    x = np.sin(2 * np.pi * 2.0 * t)[:, None] * np.ones(3)
    values, _ = chain(decimation=dec, dt=dt).process(x)
    t_out = t[dec - 1 :: dec]
    keep = t_out > 1.0
    amp = sine_fit_amplitude(t_out[keep], values[keep, 1], 2.0)
    assert abs(amp - 1.0) < 0.01


def test_sensor_dynamics_flat_at_3_hz():
    dt = 1e-4
    b, a = discrete_accelerometer(NoiseParams(), dt)
    t = np.arange(20_000) * dt
    x = np.column_stack([np.sin(2 * np.pi * 3.0 * t), np.cos(2 * np.pi * 3.0 * t), np.zeros_like(t)])
    values, _ = chain(dt=dt, dynamics=(b, a)).process(x)
    keep = t > 0.5
    amp = sine_fit_amplitude(t[keep], values[keep, 0], 3.0)
    assert abs(amp - 1.0) < 1e-3
    _, h = signal.freqz(b, a, worN=[3.0], fs=1.0 / dt)
    assert amp == pytest.approx(abs(h[0]), rel=1e-6)
    assert not np.array_equal(values[:, 0], x[:, 0])  # the dynamics did run


def test_constant_input_passes_the_filters_unchanged():
    x = np.tile([1.5, -9.81, 0.2], (3000, 1))
    values, _ = chain(dt=1e-4, decimation=10, dynamics=discrete_accelerometer(NoiseParams(), 1e-4)).process(x)
    np.testing.assert_allclose(values, x[:300], rtol=0, atol=1e-12)


def test_generator_draws_split_like_one_call():
    one = np.random.default_rng(9).standard_normal((1000, 3))
    rng = np.random.default_rng(9)
    two = np.concatenate([rng.standard_normal((370, 3)), rng.standard_normal((630, 3))])
    assert_array_equal(one, two)


def make_full_chain(seed=21):
    return chain(
        ALL_ERRORS, dt=1e-4, decimation=10, seed=seed, dynamics=discrete_accelerometer(NoiseParams(), 1e-4)
    )


def full_input():
    rng = np.random.default_rng(8)
    t = np.arange(10_000) * 1e-4
    return np.column_stack(
        [np.sin(2 * np.pi * 3 * t), 9.81 + np.cos(2 * np.pi * 50 * t), 13 * np.sin(2 * np.pi * t)]
    ) + (0.5 * rng.standard_normal((10_000, 3)))


@pytest.mark.parametrize(
    "sizes", [[1000] * 10, [3000, 3000, 3000, 1000], [10, 0, 2990, 4000, 3000], [10] * 1000]
)
def test_chunked_equals_one_shot(sizes):
    x = full_input()
    whole, sat_whole = make_full_chain().process(x)
    c = make_full_chain()
    edges = np.cumsum([0, *sizes])
    parts = [c.process(x[a:b]) for a, b in itertools.pairwise(edges)]
    assert_array_equal(np.concatenate([p[0] for p in parts]), whole)
    assert_array_equal(np.concatenate([p[1] for p in parts]), sat_whole)
    assert sat_whole.any() and not sat_whole.all()  # the 13 amplitude crosses the 12 range


def test_reset_replays_the_same_output():
    x = full_input()
    c = make_full_chain()
    first = [c.process(x[:4000]), c.process(x[4000:])]
    drawn = {k: v.copy() for k, v in c.drawn.items()}
    c.reset()
    second = [c.process(x[:4000]), c.process(x[4000:])]
    for (v1, s1), (v2, s2) in zip(first, second, strict=True):
        assert_array_equal(v1, v2)
        assert_array_equal(s1, s2)
    for k, v in drawn.items():
        assert_array_equal(c.drawn[k], v)


def test_chains_sharing_a_generator_do_not_depend_on_call_order():
    x = full_input()
    rng = np.random.default_rng(30)
    acc, mag = (SensorChain(ALL_ERRORS, 1e-4, 10, rng) for _ in range(2))
    a1, m1 = acc.process(x)[0], mag.process(x)[0]
    rng = np.random.default_rng(30)
    acc, mag = (SensorChain(ALL_ERRORS, 1e-4, 10, rng) for _ in range(2))
    m2, a2 = mag.process(x)[0], acc.process(x)[0]
    assert_array_equal(a1, a2)
    assert_array_equal(m1, m2)
    assert not np.array_equal(a1, m1)


def test_k_not_a_multiple_of_the_decimation():
    with pytest.raises(InputError, match=r"K=15\b.*decimation 10"):
        chain(decimation=10).process(np.zeros((15, 3)))


@pytest.mark.parametrize(
    "bad",
    [
        lambda: chain().process(np.zeros((10, 2))),
        lambda: chain().process(np.full((10, 3), np.nan)),
        lambda: chain(decimation=0),
        lambda: chain(decimation=2.0),
        lambda: chain(dt=0.0),
        lambda: AxisErrors(noise=-1.0),
        lambda: AxisErrors(range=0.0),
        lambda: AxisErrors(bias=float("nan")),
        lambda: chain(dynamics=([1.0], [1.0, -1.0])),  # an integrator has no DC steady state
    ],
)
def test_bad_input_is_an_input_error(bad):
    with pytest.raises(InputError):
        bad()


# -- the bias random walk (issue 17, item 4) -----------------------------------------------------

WALK_ERRORS = AxisErrors(**{**ALL_ERRORS.__dict__, "bias_walk": 0.02})


def test_bias_walk_variance_grows_linearly_with_time():
    """Over 3000 seeds x 3 axes the walk's variance at t is bias_walk^2 t (5% at 9000 samples is
    about 3 standard errors of a variance), and its mean stays at 0; the turn-on bias is apart."""
    walk, dt, n = 0.01, 0.01, 400
    x = np.zeros((n, 3))
    paths = np.array([chain(AxisErrors(bias_walk=walk), dt=dt, seed=s).process(x)[0] for s in range(3000)])
    t = dt * np.arange(1, n + 1)
    var = paths.reshape(-1, n, 3).transpose(0, 2, 1).reshape(-1, n).var(axis=0)
    for k in (9, 49, 199, 399):
        assert var[k] / (walk**2 * t[k]) == pytest.approx(1.0, abs=0.05), k
    slope = np.polyfit(t, var, 1)
    assert slope[0] == pytest.approx(walk**2, rel=0.05)
    assert abs(slope[1]) < 0.05 * walk**2 * t[-1]  # through the origin: no step at the start
    assert np.abs(paths[:, -1].mean(axis=0)).max() < 4 * walk * np.sqrt(t[-1] / 3000)


def test_bias_walk_draws_come_from_their_own_generator():
    """The walk's steps: bias_walk sqrt(dt_out) standard normals from
    SeedSequence(noise seed entropy, spawn_key=(1,)), summed sample by sample; the white noise and
    the next chain's draws from the shared Generator are the same with the walk on or off."""
    x = full_input()
    rng_on, rng_off = np.random.default_rng(21), np.random.default_rng(21)
    on = SensorChain(WALK_ERRORS, 1e-4, 10, rng_on)
    off = SensorChain(ALL_ERRORS, 1e-4, 10, rng_off)
    assert_array_equal(rng_on.standard_normal(5), rng_off.standard_normal(5))  # no extra shared draw
    quiet = {**ALL_ERRORS.__dict__, "range": math.inf, "quantisation": 0.0}
    rng_on, rng_off = np.random.default_rng(21), np.random.default_rng(21)
    v_on, _ = SensorChain(AxisErrors(**{**quiet, "bias_walk": 0.02}), 1e-4, 10, rng_on).process(x)
    v_off, _ = SensorChain(AxisErrors(**quiet), 1e-4, 10, rng_off).process(x)
    oracle = np.random.default_rng(21)
    oracle.standard_normal(9)  # bias, scale, misalignment
    entropy = oracle.integers(0, 2**32, size=4).tolist()
    steps = (
        0.02
        * np.sqrt(1e-3)
        * np.random.default_rng(np.random.SeedSequence(entropy, spawn_key=(1,))).standard_normal((1000, 3))
    )
    np.testing.assert_allclose(v_on - v_off, np.cumsum(steps, axis=0), rtol=0, atol=1e-12)
    assert np.abs(v_on - v_off).max() > 1e-3  # it did walk
    v, _ = on.process(x)
    assert_array_equal(on.bias_now, on.drawn["bias"] + np.cumsum(steps, axis=0)[-1])
    assert not np.array_equal(v, off.process(x)[0])


@pytest.mark.parametrize("sizes", [[1000] * 10, [10, 0, 2990, 4000, 3000], [10] * 1000])
def test_bias_walk_chunked_equals_one_shot_and_reset_replays_it(sizes):
    x = full_input()
    make = lambda: chain(WALK_ERRORS, dt=1e-4, decimation=10, seed=21)  # noqa: E731
    whole, _ = make().process(x)
    c = make()
    edges = np.cumsum([0, *sizes])
    parts = [c.process(x[a:b])[0] for a, b in itertools.pairwise(edges)]
    assert_array_equal(np.concatenate(parts), whole)
    c.reset()
    assert_array_equal(c.bias_now, c.drawn["bias"])
    assert_array_equal(c.process(x)[0], whole)
